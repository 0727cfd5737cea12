"""Episode metrics are means over the episodes that ended, under namespaced keys."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from flax import struct

from legnav_jax.agents import rollout


@struct.dataclass
class _Terms:
    progress: jnp.ndarray


@struct.dataclass
class _Metrics:
    episode_return: jnp.ndarray
    success: jnp.ndarray
    reward: _Terms


def test_means_over_finished_episodes_only():
    # [T=2, B=3]; episodes end at (0, 1), (1, 0) and (1, 2). The other entries are
    # mid-episode running values and must not count.
    done = jnp.array([[False, True, False], [True, False, True]])
    metrics = _Metrics(
        episode_return=jnp.array([[99.0, 2.0, 99.0], [4.0, 99.0, 6.0]]),
        success=jnp.array([[True, True, True], [False, True, True]]),
        reward=_Terms(progress=jnp.array([[99.0, 1.0, 99.0], [2.0, 99.0, 0.0]])),
    )
    out = {k: float(v) for k, v in rollout.episode_metrics(metrics, done).items()}
    assert out["episode/count"] == 3.0
    assert np.isclose(out["episode/return"], (2.0 + 4.0 + 6.0) / 3)  # renamed field
    assert np.isclose(out["episode/success"], 2.0 / 3)  # bools averaged as 0 / 1
    assert np.isclose(out["episode/reward/progress"], 1.0)  # nested names joined by "/"
    assert set(out) == {
        "episode/count",
        "episode/return",
        "episode/success",
        "episode/reward/progress",
    }


def test_no_finished_episode_gives_zeros_not_nans():
    done = jnp.zeros((2, 3), bool)
    metrics = _Metrics(
        episode_return=jnp.ones((2, 3)),
        success=jnp.ones((2, 3), bool),
        reward=_Terms(progress=jnp.ones((2, 3))),
    )
    out = rollout.episode_metrics(metrics, done)
    assert float(out["episode/count"]) == 0.0
    assert all(float(v) == 0.0 for v in out.values())
