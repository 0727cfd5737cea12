"""The extended actuation model: validation, JSON round trip, JAX apply under jit + vmap."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from legnav_jax import actuation
from legnav_jax.bench.discrepancy import full_model
from legnav_jax.discrepancy import AxisParams, ExtendedModel, predict_mean, predict_scale

BATCH, STEPS = 256, 40


def quiet(model: ExtendedModel) -> ExtendedModel:
    """``model`` with its noise off (its mean response only)."""
    return ExtendedModel.from_axes(
        tuple(dataclasses.replace(p, std0=0.0, slope=0.0) for p in model.axes), model.dt
    )


def run_batch(model, cmds, seed=0):
    """Velocities [B, T, 3] from a jitted vmap over robots of a loop of ``apply`` calls."""

    def one(cmd_seq, k):
        def body(mstate, xs):
            return model.apply(mstate, *xs)

        return jax.lax.scan(body, model.init(), (cmd_seq, jax.random.split(k, len(cmd_seq))))[1]

    keys = jax.random.split(jax.random.key(seed), cmds.shape[0])
    return np.asarray(jax.jit(jax.vmap(one))(jnp.asarray(cmds, jnp.float32), keys))


@pytest.fixture(scope="module")
def cmds():
    rng = np.random.default_rng(0)
    return rng.uniform(-0.5, 0.5, (BATCH, STEPS, 3))


def test_json_round_trip_and_noise_load(tmp_path):
    model = dataclasses.replace(full_model(), dt=0.5)
    text = json.dumps(model.to_dict())
    assert ExtendedModel.from_dict(json.loads(text)) == model
    (tmp_path / "model.json").write_text(text)
    assert actuation.load(tmp_path / "model.json") == model
    # A report.json holds the model under "extended_model".
    (tmp_path / "report.json").write_text(json.dumps({"extended_model": model.to_dict()}))
    assert actuation.load(str(tmp_path / "report.json")) == model
    # inf (no saturation, Gaussian noise) is written as JSON null, not Infinity.
    plain = ExtendedModel()
    assert "Infinity" not in json.dumps(plain.to_dict())
    assert ExtendedModel.from_dict(plain.to_dict()) == plain


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="alpha"):
        AxisParams(alpha=0.0)
    with pytest.raises(ValueError, match="delay"):
        AxisParams(delay=9)
    with pytest.raises(ValueError, match="own command"):
        ExtendedModel(vx=AxisParams(coupling=(0.5, 0.0, 0.0)))
    with pytest.raises(ValueError, match="unknown axis parameters"):
        AxisParams.from_dict({"gian": 1.0})


def test_default_is_the_table2_gaussian(cmds):
    """Every effect off: v = v_cmd + N(mean, std^2) with the coupled preset's numbers."""
    preset = actuation.PRESETS["coupled"]
    v = run_batch(ExtendedModel.from_gaussian(preset), cmds)
    err = (v - cmds).reshape(-1, 3)
    se = np.asarray(preset.std) / math.sqrt(len(err))
    assert np.all(np.abs(err.mean(0) - np.asarray(preset.mean)) < 4 * se)
    np.testing.assert_allclose(err.std(0), preset.std, rtol=0.03)


def test_latency_reproduces_the_delayed_command(cmds):
    model = ExtendedModel(vy=AxisParams(delay=3))
    v = run_batch(model, cmds)
    np.testing.assert_allclose(v[:, 3:, 1], cmds[:, :-3, 1], atol=1e-6)
    np.testing.assert_allclose(v[:, :3, 1], 0.0)  # at rest before the first command arrives
    np.testing.assert_allclose(v[:, :, [0, 2]], cmds[:, :, [0, 2]], atol=1e-6)


def test_lag_is_a_first_order_response():
    """A step command of 1 reaches 1 - (1 - alpha)^(t + 1) after t + 1 steps."""
    model = ExtendedModel(vx=AxisParams(alpha=0.25))
    v = run_batch(model, np.tile([1.0, 0.0, 0.0], (1, 10, 1)))
    np.testing.assert_allclose(v[0, :, 0], 1.0 - 0.75 ** np.arange(1, 11), rtol=1e-5)


def test_jax_apply_matches_numpy_mean_with_every_effect(cmds):
    """The JAX step loop and the NumPy log predictor compute the same mean response."""
    model = quiet(full_model())
    np.testing.assert_allclose(run_batch(model, cmds), predict_mean(model, cmds), atol=1e-5)


def test_noise_statistics_heteroscedastic_and_heavy_tail(cmds):
    model = ExtendedModel(
        vx=AxisParams(std0=0.05, slope=0.4),
        wz=AxisParams(std0=0.05, dof=3.0),
    )
    big = np.tile(cmds, (8, 1, 1))
    err = (run_batch(model, big) - big).reshape(-1, 3)
    speed = np.abs(big.reshape(-1, 3))
    slow, fast = speed[:, 0] < 0.1, speed[:, 0] > 0.4
    # std = 0.05 + 0.4 |cmd|: about 0.06 for |cmd| < 0.1, about 0.23 for |cmd| > 0.4.
    np.testing.assert_allclose(err[slow, 0].std(), 0.05 + 0.4 * speed[slow, 0].mean(), rtol=0.1)
    np.testing.assert_allclose(err[fast, 0].std(), 0.05 + 0.4 * speed[fast, 0].mean(), rtol=0.1)
    # Scaled by the model's own noise scale the errors are unit Gaussian.
    np.testing.assert_allclose(
        (err[:, 0] / predict_scale(model, big).reshape(-1, 3)[:, 0]).std(), 1.0, rtol=0.03
    )
    # t(3) has excess kurtosis (infinite in theory); a Gaussian has 0.
    z = err[:, 2] / 0.05
    assert np.mean(z**4) / np.mean(z**2) ** 2 - 3.0 > 2.0
    assert np.mean(np.abs(z) > 5.0) > 100 * 5.7e-7  # Gaussian tail mass beyond 5 sigma


def test_kinematic_backend_runs_the_extended_model():
    from legnav_jax.envs.kinematic import KinematicBackend
    from legnav_jax.robots import Footprint

    model = ExtendedModel(vx=AxisParams(gain=0.5, delay=1))
    backend = KinematicBackend(footprint=Footprint(0.5, 0.3), actuation=model)
    boxes = jnp.zeros((1, 4), jnp.float32) + jnp.array([50.0, 50.0, 51.0, 51.0])
    step = jax.jit(backend.move)
    st = backend.init(None, jax.random.key(0), boxes, jnp.zeros(3))
    poses = []
    for k in range(3):
        st, motion = step(None, st, jnp.array([0.4, 0.0, 0.0]), jax.random.key(k))
        poses.append(float(motion.pose[0]))
    # One step late at half gain: 0, then 0.2 m per 1 s step.
    np.testing.assert_allclose(poses, [0.0, 0.2, 0.4], atol=1e-5)


finite = st.floats(-2.0, 2.0, allow_nan=False)
axis_params = st.builds(
    AxisParams,
    delay=st.integers(0, 4),
    deadband=st.floats(0.0, 1.0),
    saturation=st.one_of(st.just(math.inf), st.floats(0.01, 2.0)),
    gain=finite,
    bias=finite,
    alpha=st.floats(0.01, 1.0),
    std0=st.floats(0.0, 1.0),
    slope=st.floats(0.0, 1.0),
    dof=st.one_of(st.just(math.inf), st.floats(0.5, 100.0)),
)


@settings(max_examples=40, deadline=None)
@given(axes=st.tuples(axis_params, axis_params, axis_params), c=st.tuples(finite, finite))
def test_any_model_survives_a_json_round_trip(axes, c):
    axes = tuple(
        dataclasses.replace(p, coupling=tuple(0.0 if b == a else c[b > a] for b in range(3)))
        for a, p in enumerate(axes)
    )
    model = ExtendedModel.from_axes(axes, 1.0)
    assert ExtendedModel.from_dict(json.loads(json.dumps(model.to_dict()))) == model
