"""Blind diagnosis: hide effects in synthetic logs and require the analysis to find them.

For each effect: a seeded log with random axis and parameters (PARAM_RANGES) is analysed
without telling it what is hidden; it must name that effect on that axis and nothing
else, recover the parameter within the tolerance below, and gain on held-out episodes.
"""

import math

import numpy as np
import pytest
from conftest import make_log, random_effects

from legnav_jax.discrepancy import AXES, EFFECTS, analyze, base_model, holm

TOLERANCE = {
    "bias": ("offset", 0.015),
    "scale": ("gain", 0.05),
    "heteroscedastic": ("slope", 0.06),
    "latency": ("steps", 0),
    "lag": ("alpha", 0.05),
    "deadband": ("threshold", 0.02),
    "saturation": ("limit", 0.03),
}
"""Absolute tolerance on the recovered parameter (axis units; steps exact). coupling:
0.05 on the hidden coefficient, the other three |c| < 0.05; heavy_tail: dof within a
factor of 2. About twice the largest error seen over 25 seeds per effect."""

MEAN_EFFECTS = {"bias", "scale", "coupling", "latency", "lag", "deadband", "saturation"}
"""Effects that change the mean response (so RMSE must drop too)."""


def assert_recovered(spec, found):
    """The found effect's parameters match the hidden spec within TOLERANCE."""
    if spec.name == "coupling":
        ((hidden_key, value),) = spec.params.items()
        assert found.params[hidden_key] == pytest.approx(value, abs=0.05)
        assert len(found.params) == 4
        assert all(abs(v) < 0.05 for k, v in found.params.items() if k != hidden_key)
    elif spec.name == "heavy_tail":
        assert 0.5 < found.params["dof"] / spec.params["dof"] < 2.0
    else:
        key, tol = TOLERANCE[spec.name]
        assert found.params[key] == pytest.approx(spec.params[key], abs=tol + 1e-9)


def check_blind(names, seed, coupled):
    specs = random_effects(names, seed)
    log, _ = make_log(specs, seed)
    result = analyze(log, coupled)
    found = {(e.name, e.axis): e for e in result.diagnosis.effects}
    hidden = {(s.name, AXES[s.axis]) for s in specs}
    assert set(found) == hidden, f"hidden {specs}, found {list(found)}"
    for s in specs:
        e = found[(s.name, AXES[s.axis])]
        assert_recovered(s, e)
        assert e.evidence["p_holm"] < 0.01 and e.evidence["cv_nll_gain_per_step"] > 0
    h = result.heldout
    assert h["extended_nll"] < h["base_nll"]
    if MEAN_EFFECTS & set(names):
        assert h["extended_rmse"] < h["base_rmse"]
    if {"bias", "scale", "latency", "lag"} & set(names):
        assert h["extended_pose_error_m"] < h["base_pose_error_m"]
    return result


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", EFFECTS)
def test_each_effect_is_found_blind(name, seed, coupled):
    check_blind([name], seed=seed, coupled=coupled)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(2, 8))
@pytest.mark.parametrize("name", EFFECTS)
def test_each_effect_more_seeds(name, seed, coupled):
    check_blind([name], seed=seed, coupled=coupled)


@pytest.mark.parametrize(
    "names",
    [
        ("latency", "heteroscedastic"),
        ("saturation", "bias"),
        ("coupling", "lag"),
        ("deadband", "heavy_tail"),
    ],
)
def test_two_effects_on_different_axes(names, coupled):
    check_blind(list(names), seed=3, coupled=coupled)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_random_pairs_of_effects(seed, coupled):
    """Two distinct effects drawn at random, on two distinct random axes."""
    rng = np.random.default_rng(seed)
    names = [str(n) for n in rng.choice(EFFECTS, 2, replace=False)]
    check_blind(names, seed=20 + seed, coupled=coupled)


@pytest.mark.slow
def test_two_effects_on_one_axis(coupled):
    """A deadband and a gain error on the same axis, both found with their parameters."""
    from legnav_jax.discrepancy import EffectSpec

    specs = [EffectSpec("deadband", 2, {"threshold": 0.15}), EffectSpec("scale", 2, {"gain": 0.8})]
    log, _ = make_log(specs, seed=4)
    result = analyze(log, coupled)
    found = {(e.name, e.axis): e for e in result.diagnosis.effects}
    assert set(found) == {("deadband", "wz"), ("scale", "wz")}
    for s in specs:
        assert_recovered(s, found[(s.name, "wz")])


def test_null_data_claims_nothing_in_19_of_20_seeds(coupled):
    """Table 2 (coupled) noise only: at most one seed of 20 may claim any effect."""
    claims = []
    for seed in range(20):
        log, _ = make_log([], seed=100 + seed)
        result = analyze(log, coupled)
        claims.append(len(result.diagnosis.effects))
        h = result.heldout
        # Nothing found: the extended model is the base with its noise scale refitted.
        if not result.diagnosis.effects:
            assert abs(h["extended_nll"] - h["base_nll"]) < 0.02
    assert sum(c > 0 for c in claims) <= 1, claims


def test_wrong_noise_level_is_refitted_not_claimed_as_an_effect():
    """Coupled-noise data against the decoupled base: no effect, but the extended model
    carries the measured noise scale (Table 2: 0.054, 0.065 m/s, 2.599 deg/s)."""
    log, _ = make_log([], seed=7)
    result = analyze(log, base_model("decoupled"))
    assert result.diagnosis.effects == ()
    fitted = [p.std0 for p in result.diagnosis.model.axes]
    np.testing.assert_allclose(fitted, [0.054, 0.065, math.radians(2.599)], rtol=0.1)
    assert result.heldout["extended_nll"] < result.heldout["base_nll"]


def test_effects_are_ordered_by_what_they_explain(coupled):
    result = check_blind(["lag", "bias"], seed=5, coupled=coupled)
    gains = [e.evidence["nll_gain_per_step"] for e in result.diagnosis.effects]
    assert gains == sorted(gains, reverse=True)
    # Every first-round test is reported, one per effect and axis.
    first = [t for t in result.diagnosis.tests if t.round == 0]
    assert {(t.name, t.axis) for t in first} == {(n, a) for n in EFFECTS for a in AXES}


def test_holm_matches_hand_computation():
    # Sorted p = 0.01, 0.02, 0.04 with m = 3: 3 * 0.01 = 0.03, max(0.03, 2 * 0.02) = 0.04,
    # max(0.04, 1 * 0.04) = 0.04; returned in input order.
    np.testing.assert_allclose(holm(np.array([0.04, 0.01, 0.02])), [0.04, 0.03, 0.04])
    np.testing.assert_allclose(holm(np.array([0.5, 0.9])), [1.0, 1.0])


def test_too_few_episodes_is_a_clear_error(coupled):
    log, _ = make_log([], seed=0, episodes=3)
    with pytest.raises(ValueError, match="at least 4 episodes"):
        analyze(log, coupled)


def test_residual_logpdf_matches_scipy():
    from scipy import stats

    from legnav_jax.discrepancy.fit import residual_logpdf

    r, s = np.linspace(-1.0, 1.0, 9), np.full(9, 0.2)
    np.testing.assert_allclose(residual_logpdf(r, s, math.inf), stats.norm.logpdf(r, scale=s))
    np.testing.assert_allclose(residual_logpdf(r, s, 2.5), stats.t.logpdf(r, 2.5, scale=s))


def test_episodes_of_different_lengths(tmp_path, coupled):
    """Episodes end early (5..60 steps) and go through the CSV: lag still found."""
    from legnav_jax.discrepancy import EffectSpec, read_log, synth, write_log

    cmd, vel, _ = synth(coupled, [EffectSpec.parse("lag:vy:alpha=0.5")], 20, 60, seed=3)
    lengths = np.random.default_rng(0).integers(5, 61, 20)
    mask = np.arange(60)[None] < lengths[:, None]
    log = read_log(write_log(tmp_path / "log.csv", cmd, vel, 1.0, mask))
    result = analyze(log, coupled)
    (effect,) = result.diagnosis.effects
    assert (effect.name, effect.axis) == ("lag", "vy")
    assert effect.params["alpha"] == pytest.approx(0.5, abs=0.05)
    assert result.heldout["pose_windows"] > 0


def test_an_axis_never_commanded(coupled):
    """Forward-only navigation: cmd_vy is always 0; a gain error on vx is still found."""
    from legnav_jax.discrepancy import EffectSpec, commands, log_from_arrays, sample
    from legnav_jax.discrepancy.synth import hidden_model

    rng = np.random.default_rng(0)
    cmd = commands(rng, 16, 50)
    cmd[..., 1] = 0.0
    vel = sample(hidden_model(coupled, [EffectSpec.parse("scale:vx:gain=0.8")]), cmd, rng)
    result = analyze(log_from_arrays(cmd, vel, 1.0), coupled)
    assert [(e.name, e.axis) for e in result.diagnosis.effects] == [("scale", "vx")]


def test_indistinguishable_effects_are_reported_as_alternatives(coupled):
    """vx always commanded 0.5 m/s: a bias and a gain error fit the same; both are named."""
    from legnav_jax.discrepancy import EffectSpec, commands, log_from_arrays, sample
    from legnav_jax.discrepancy.synth import hidden_model

    rng = np.random.default_rng(0)
    cmd = commands(rng, 16, 50)
    cmd[..., 0] = 0.5
    vel = sample(hidden_model(coupled, [EffectSpec.parse("bias:vx:offset=-0.05")]), cmd, rng)
    (effect,) = analyze(log_from_arrays(cmd, vel, 1.0), coupled).diagnosis.effects
    assert {effect.name, *effect.evidence["alternatives"]} >= {"bias", "scale"}
