"""GAE against a plain NumPy loop, with terminations and truncations mixed."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from legnav_jax.agents import losses


def reference_gae(reward, value, last_value, done, truncated, bootstrap, gamma, lam):
    """Textbook backward loop, one environment at a time."""
    steps, envs = reward.shape
    advantage = np.zeros((steps, envs))
    for b in range(envs):
        running = 0.0
        for t in reversed(range(steps)):
            if done[t, b] and not truncated[t, b]:
                next_value, running = 0.0, 0.0
            elif truncated[t, b]:
                next_value, running = bootstrap[t, b], 0.0
            else:
                next_value = value[t + 1, b] if t + 1 < steps else last_value[b]
            delta = reward[t, b] + gamma * next_value - value[t, b]
            running = delta + gamma * lam * running
            advantage[t, b] = running
    return advantage


def test_gae_matches_numpy_reference_with_mixed_episode_ends():
    rng = np.random.default_rng(0)
    steps, envs = 17, 6
    reward = rng.normal(size=(steps, envs)).astype(np.float32)
    value = rng.normal(size=(steps, envs)).astype(np.float32)
    last_value = rng.normal(size=envs).astype(np.float32)
    bootstrap = rng.normal(size=(steps, envs)).astype(np.float32)
    done = rng.random((steps, envs)) < 0.25
    truncated = done & (rng.random((steps, envs)) < 0.5)
    assert done.any() and truncated.any() and (done & ~truncated).any()

    advantage, target = losses.gae(
        jnp.asarray(reward),
        jnp.asarray(value),
        jnp.asarray(last_value),
        jnp.asarray(done),
        jnp.asarray(truncated),
        jnp.asarray(bootstrap),
        0.99,
        0.95,
    )
    expected = reference_gae(reward, value, last_value, done, truncated, bootstrap, 0.99, 0.95)
    np.testing.assert_allclose(advantage, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(target, expected + value, rtol=1e-5, atol=1e-5)


def test_truncation_bootstraps_from_final_obs_not_the_reset_state():
    # One env, two steps, the first truncated. Hand-derived with gamma = 0.5, lambda = 1:
    # step 0: delta = r0 + 0.5 * V(final_obs_0) - V0 = 1 + 0.5 * 4 - 0 = 3, and the
    # recursion stops there; V(obs_1) = 100 (the reset state) must not leak into it.
    reward = jnp.array([[1.0], [0.0]])
    value = jnp.array([[0.0], [100.0]])
    advantage, _ = losses.gae(
        reward,
        value,
        jnp.array([100.0]),
        jnp.array([[True], [False]]),
        jnp.array([[True], [False]]),
        jnp.array([[4.0], [0.0]]),
        0.5,
        1.0,
    )
    # step 1: delta = 0 + 0.5 * 100 - 100 = -50.
    np.testing.assert_allclose(advantage[:, 0], [3.0, -50.0])


def test_termination_is_not_bootstrapped():
    advantage, _ = losses.gae(
        jnp.array([[1.0]]),
        jnp.array([[0.5]]),
        jnp.array([7.0]),
        jnp.array([[True]]),
        jnp.array([[False]]),
        jnp.array([[9.0]]),
        0.99,
        0.95,
    )
    # delta = 1 + 0 - 0.5: neither last_value (7) nor the bootstrap value (9) enter.
    np.testing.assert_allclose(advantage, [[0.5]])
