"""Running observation statistics merged batch by batch equal those of all the data."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import normalize
from legnav_jax.envs import toy


def _obs(rng, n):
    return toy.ToyObs(
        depth=jnp.asarray(rng.random((n, 2, 3)), jnp.float32),
        goal=jnp.asarray(rng.normal(3.0, 2.0, (n, 3)), jnp.float32),
        prev_action=jnp.asarray(rng.uniform(-1, 1, (n, 3)), jnp.float32),
    )


def test_merged_stats_equal_whole_data_stats_and_depth_is_untouched():
    rng = np.random.default_rng(0)
    a, b = _obs(rng, 50), _obs(rng, 70)
    stats = normalize.init_stats(
        toy.ToyObs(depth=a.depth[0], goal=a.goal[0], prev_action=a.prev_action[0]), ("goal",)
    )
    stats = normalize.update_stats(normalize.update_stats(stats, a), b)
    goal = np.concatenate([a.goal, b.goal])
    np.testing.assert_allclose(stats.mean["goal"], goal.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats.var["goal"], goal.var(0), rtol=1e-4)
    assert float(stats.count) == 120.0

    out = normalize.normalize(stats, b)
    np.testing.assert_array_equal(out.depth, b.depth)
    np.testing.assert_array_equal(out.prev_action, b.prev_action)
    expected = (np.asarray(b.goal) - goal.mean(0)) / np.sqrt(goal.var(0))
    np.testing.assert_allclose(out.goal, np.clip(expected, -5, 5), rtol=1e-4, atol=1e-5)


def test_unknown_field_raises():
    rng = np.random.default_rng(1)
    with pytest.raises(ValueError, match="normalize_fields"):
        normalize.init_stats(_obs(rng, 1), ("velocity",))
