"""Effects outside the named vocabulary: a gain that drifts over the log and a
speed-history dependence, alone and with a named effect; the residual tests stay quiet
on null logs; the learned residual model is measured and runs as a NOISE model."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import actuation
from legnav_jax.actuation.residual import ResidualModel
from legnav_jax.discrepancy import residual
from legnav_jax.discrepancy.analyze import analyze, base_model, write_report
from legnav_jax.discrepancy.synth import EffectSpec, synth
from legnav_jax.velocity_log import log_from_arrays

BASE = base_model("coupled", 1.0)
EPISODES, STEPS = 40, 40


def _log(effects: list[str], seed: int, episodes: int = EPISODES):
    cmd, vel, _ = synth(BASE, [EffectSpec.parse(e) for e in effects], episodes, STEPS, seed)
    return log_from_arrays(cmd, vel, 1.0)


@pytest.fixture(scope="module")
def history():
    log = _log(["speed_history:vx:k=1.2"], seed=0)
    return log, analyze(log, BASE)


def test_null_logs_claim_no_structure_and_no_drift_in_19_of_20_seeds():
    """The true model's residuals on pure base-noise logs: every test Holm-adjusted at
    the diagnosis's level (1%)."""
    claims = 0
    for seed in range(20):
        found = residual.structure(BASE, _log([], seed=100 + seed), alpha=0.01)
        claims += bool(found["structure_left"] or found["drift"])
    assert claims <= 1


def test_a_draining_gain_is_found_and_measured():
    log = _log(["drift:vx:end=0.7"], seed=1)
    a = analyze(log, BASE)
    (found,) = a.structure["drift"]
    assert found["axis"] == "vx"
    # The training episodes span most of the log, so the ends are close to 1 and 0.7.
    assert found["gain_start"] == pytest.approx(1.0, abs=0.06)
    assert found["gain_end"] == pytest.approx(0.7, abs=0.06)
    assert not a.structure["structure_left"] and a.residual is None


def test_speed_history_is_caught_by_the_residual_model_with_a_held_out_gain(history):
    log, a = history
    assert a.structure["structure_left"] and not a.structure["drift"]
    significant = {(t["test"], t["axis"]) for t in a.structure["tests"] if t["significant"]}
    assert ("predictability", "vx") in significant
    assert not {axis for _, axis in significant} - {"vx"}
    h = a.structure["heldout"]
    assert h["residual_nll"] < h["extended_nll"] - 0.01
    assert h["residual_rmse_axes"]["vx"] < 0.97 * h["extended_rmse_axes"]["vx"]
    # Axes without structure stay uncorrected (their MLP kept at its zero start or close).
    assert h["residual_rmse_axes"]["vy"] == pytest.approx(h["extended_rmse_axes"]["vy"], rel=0.02)


def test_the_residual_model_runs_as_a_noise_model_and_keeps_the_state_dependence(history, tmp_path):
    """Loaded from report's residual_model.json, jitted in a scan: under a held 0.4 m/s
    command it settles where the hidden robot does (v = 0.4 (1 - 1.2 v) -> 0.27 m/s),
    not where the extended model's gain puts it."""
    log, a = history
    write_report(a, log, tmp_path / "report", "synthetic", "coupled")
    model = actuation.load(tmp_path / "report" / "residual_model.json")
    assert isinstance(model, ResidualModel)

    @jax.jit
    def settle(key):
        def step(state, k):
            state, v = model.apply(state, jnp.array([0.4, 0.0, 0.0]), k)
            return state, v

        return jax.lax.scan(step, model.init(), jax.random.split(key, 400))[1]

    v = np.asarray(settle(jax.random.key(0)))
    truth = 0.4 / (1 + 1.2 * 0.4)
    assert v[50:, 0].mean() == pytest.approx(truth, abs=0.03)
    extended = a.diagnosis.model.axes[0]
    assert abs(extended.gain * 0.4 - truth) > 0.02  # the named effects alone miss it
    assert "learned residual model" in (tmp_path / "report" / "report.md").read_text()


def test_three_effects_at_once_named_drift_and_history():
    log = _log(
        ["latency:wz:steps=2", "drift:vx:end=0.7", "speed_history:vy:k=1.2"], seed=2, episodes=60
    )
    a = analyze(log, BASE)
    assert ("latency", "wz") in {(e.name, e.axis) for e in a.diagnosis.effects}
    assert [t["axis"] for t in a.structure["drift"]] == ["vx"]
    significant = {(t["test"], t["axis"]) for t in a.structure["tests"] if t["significant"]}
    assert ("predictability", "vy") in significant
    assert (
        a.structure["heldout"]["residual_rmse_axes"]["vy"]
        < a.structure["heldout"]["extended_rmse_axes"]["vy"]
    )


def test_a_malformed_residual_model_is_refused(history, tmp_path):
    _, a = history
    data = json.loads(json.dumps(a.residual.to_dict()))
    data["noise_factor"] = [1.0, -1.0, 1.0]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="noise_factor"):
        actuation.load(bad)
    data = json.loads(json.dumps(a.residual.to_dict()))
    data["hidden"] = [8]
    bad.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="shapes"):
        actuation.load(bad)


def test_a_gain_that_depends_on_a_logged_condition_is_found_through_the_csv(tmp_path):
    """A payload column (0-6 kg per episode, as the seed's range) and a forward gain that
    falls 4% per kg: found as a condition, with its gain at the lightest and heaviest."""
    from legnav_jax.velocity_log import read_log, write_log

    cmd, vel, _ = synth(BASE, [], EPISODES, STEPS, seed=4)
    payload = np.random.default_rng(4).uniform(0.0, 6.0, EPISODES)[:, None] * np.ones((1, STEPS))
    vel[..., 0] -= 0.04 * payload * cmd[..., 0]
    path = write_log(tmp_path / "log.csv", cmd, vel, 1.0, extras={"payload_kg": payload})
    log = read_log(path)
    np.testing.assert_allclose(log.extras["payload_kg"], payload, atol=1e-5)
    a = analyze(log, BASE)
    (found,) = a.structure["conditions"]
    assert found["test"] == "gain vs payload_kg" and found["axis"] == "vx"
    assert found["gain_per_unit"] == pytest.approx(-0.04, abs=0.01)
    lo, hi = found["range"]
    assert found["gain_start"] - found["gain_end"] == pytest.approx(0.04 * (hi - lo), abs=0.05)
    assert not a.structure["drift"]
