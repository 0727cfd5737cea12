"""The toy env's metrics on their unhappy paths: a timeout scores no SPL, a wall hit is
counted and reverted."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.envs import toy


@pytest.fixture(scope="module")
def toy_env():
    env, params = toy.make_env()
    return env, params, jax.jit(env.reset_to), jax.jit(env.step)


def test_a_timeout_standing_still_scores_no_success_and_no_spl(toy_env):
    env, params, reset_to, step = toy_env
    state = reset_to(params, jax.random.key(0), jnp.int32(3))
    for _ in range(env.max_steps):
        state = step(params, state, jnp.zeros(3))
    m = state.metrics
    assert bool(state.done) and bool(state.truncated)
    assert float(m.success) == 0 and float(m.path_length) == 0
    assert float(m.spl) == 0  # l / max(l, 0) would be 1 without the success factor
    assert float(m.episode_length) == env.max_steps


def test_a_straight_success_scores_spl_one(toy_env):
    env, params, reset_to, step = toy_env
    state = reset_to(params, jax.random.key(0), jnp.int32(5))
    start = float(state.sim.start_distance)
    # Turn on the spot until the goal is dead ahead (at most pi / 0.6 rad/s: 6 steps),
    # then drive at it: the path is shorter than the start distance, so SPL = 1.
    for _ in range(8):
        bearing = float(np.arctan2(state.obs.goal[2], state.obs.goal[1]))
        if abs(bearing) < 1e-4:
            break
        turn = np.clip(bearing / env.config.max_angular_velocity, -1.0, 1.0)
        state = step(params, state, jnp.array([0.0, 0.0, turn], jnp.float32))
    assert abs(bearing) < 1e-4 and float(state.metrics.path_length) == 0
    while not bool(state.done):
        state = step(params, state, jnp.array([1.0, 0.0, 0.0]))
    m = state.metrics
    assert float(m.success) == 1 and not bool(state.truncated)
    assert start - env.config.success_radius <= float(m.path_length) < start
    assert float(m.spl) == pytest.approx(1.0)


def test_a_wall_hit_is_counted_and_reverted(toy_env):
    env, params, reset_to, step = toy_env
    state = reset_to(params, jax.random.key(0), jnp.int32(0))
    sim = state.sim.replace(pose=jnp.array([1.9, 0.0, 0.0], jnp.float32))
    state = step(params, state.replace(sim=sim), jnp.array([1.0, 0.0, 0.0]))
    assert float(state.metrics.collisions) == 1
    np.testing.assert_allclose(np.asarray(state.sim.pose[:2]), [1.9, 0.0])
    assert float(state.metrics.path_length) == 0
