"""Shared fixtures of the discrepancy tests: base model and small synthetic logs."""

import numpy as np
import pytest

from legnav_jax.discrepancy import AXES, EffectSpec, base_model, log_from_arrays, synth

EPISODES, STEPS = 16, 50
"""Size of the logs analysed blind: 800 steps at 1 Hz, 30 % held out."""


def make_log(effects, seed, episodes=EPISODES, steps=STEPS, base="coupled"):
    """A synthetic Log (and its hidden model) with ``effects`` (EffectSpecs)."""
    cmd, vel, hidden = synth(base_model(base), list(effects), episodes, steps, seed)
    return log_from_arrays(cmd, vel, 1.0), hidden


def random_effects(names, seed):
    """EffectSpecs with random axes (distinct) and parameters, seeded."""
    rng = np.random.default_rng(10_000 + seed)
    axes = rng.permutation(len(AXES))
    return [EffectSpec.random(n, int(a), rng) for n, a in zip(names, axes, strict=False)]


@pytest.fixture(scope="session")
def coupled():
    return base_model("coupled")
