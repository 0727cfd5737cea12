"""Actuation models: Table 2 presets reproduce their means and stds; every kind loads from
JSON; loading a fitted model needs no analysis code; loading errors."""

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import actuation
from legnav_jax.actuation import residual

DEG = math.pi / 180


@pytest.mark.parametrize(
    "name, mean, std",
    [
        # Rethinking Sim2Real appendix, Table 2 (deg/s converted to rad/s).
        ("coupled", (0.002, -0.004, 0.081 * DEG), (0.054, 0.065, 2.599 * DEG)),
        ("decoupled", (0.002, -0.001, -0.029 * DEG), (0.036, 0.044, 1.468 * DEG)),
        ("none", (0, 0, 0), (0, 0, 0)),
    ],
)
def test_preset_statistics(name, mean, std):
    model = actuation.load(name)
    v_cmd = jnp.array([0.3, -0.1, 0.2])
    keys = jax.random.split(jax.random.key(0), 200_000)
    _, v = jax.vmap(lambda k: model.apply(model.init(), v_cmd, k))(keys)
    err = np.asarray(v - v_cmd)
    # Standard error of the mean at n = 2e5 is std / 447: 5 standard errors + float32 slack.
    np.testing.assert_allclose(err.mean(0), mean, atol=5 * max(std) / 447 + 1e-6)
    np.testing.assert_allclose(err.std(0), std, rtol=0.01, atol=1e-6)


def test_json_round_trip(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps(actuation.PRESETS["coupled"].to_dict()))
    assert actuation.load(str(path)) == actuation.PRESETS["coupled"]


def test_bad_specs(tmp_path):
    with pytest.raises(ValueError, match="unknown noise model 'cuppled'"):
        actuation.load("cuppled")
    with pytest.raises(ValueError, match="does not exist"):
        actuation.load(str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        actuation.load(str(bad))
    with pytest.raises(ValueError, match="std must be finite"):
        actuation.GaussianNoise(std=(-1.0, 0.0, 0.0))
    spline = tmp_path / "spline.json"
    spline.write_text(json.dumps({"kind": "spline"}))
    with pytest.raises(ValueError, match="unknown kind 'spline'"):
        actuation.load(spline)
    short = tmp_path / "short.json"
    short.write_text(json.dumps({"kind": "gaussian", "mean": [0.0]}))
    with pytest.raises(ValueError, match="of kind 'gaussian' is malformed"):
        actuation.load(short)


def test_every_registered_kind_loads_back_from_its_json(tmp_path):
    extended = actuation.ExtendedModel(
        vx=actuation.AxisParams(delay=1, gain=0.8, std0=0.05),
        wz=actuation.AxisParams(alpha=0.5, dof=4.0, coupling=(0.1, 0.0, 0.0)),
        dt=0.5,
    )
    mlp = residual.ResidualMLP((4,))
    params = mlp.init(jax.random.key(1), jnp.ones(residual.NUM_FEATURES))["params"]
    params = jax.tree.map(lambda a: a + 0.01, params)  # nonzero output layers
    learned = residual.ResidualModel(
        base=extended,
        params=params,
        feature_scale=np.linspace(0.5, 2.0, residual.NUM_FEATURES).astype(np.float32),
        noise_factor=np.array([0.9, 1.0, 1.1], np.float32),
        hidden=(4,),
    )
    models = {
        "gaussian": actuation.PRESETS["decoupled"],
        "extended_actuation": extended,
        "residual_mlp": learned,
    }
    assert set(models) == set(actuation.KINDS)
    for kind, model in models.items():
        path = tmp_path / f"{kind}.json"
        path.write_text(json.dumps(model.to_dict()))
        loaded = actuation.load(path)
        if kind == "residual_mlp":  # arrays inside: compared by what they hold
            assert loaded.to_dict() == model.to_dict()
            state, v = loaded.apply(loaded.init(), jnp.array([0.3, 0.0, 0.1]), jax.random.key(0))
            _, v_model = model.apply(model.init(), jnp.array([0.3, 0.0, 0.1]), jax.random.key(0))
            np.testing.assert_allclose(v, v_model, rtol=1e-6)
        else:
            assert loaded == model
    # A discrepancy report holds its model under "extended_model".
    report = tmp_path / "report.json"
    report.write_text(json.dumps({"effects": [], "extended_model": extended.to_dict()}))
    assert actuation.load(report) == extended


def test_loading_a_fitted_model_imports_no_analysis_code_and_no_scipy(tmp_path):
    # A fitted model as `discrepancy analyze` writes it, loaded in a fresh interpreter.
    model = actuation.ExtendedModel(vy=actuation.AxisParams(deadband=0.02, slope=0.1))
    path = tmp_path / "model.json"
    path.write_text(json.dumps(model.to_dict()))
    code = (
        "import sys; from legnav_jax import actuation; "
        f"m = actuation.load({str(path)!r}); "
        "print(type(m).__name__); "
        "print(sorted(n for n in sys.modules if n.startswith(('scipy', 'legnav_jax.discrepancy'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split("\n")
    assert out[0] == "ExtendedModel"
    assert out[1] == "[]", f"loading a model imported {out[1]}"
