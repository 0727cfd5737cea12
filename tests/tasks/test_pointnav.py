"""PointNav: reward terms by hand, SPL, termination and truncation, bad actions, shapes."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.envs.wrappers import AutoReset, VmapEnv
from legnav_jax.tasks.pointnav import PointNavConfig, make_env, sanitize_action


@pytest.fixture(scope="module")
def jitted(corridor_env):
    env, params = corridor_env
    reset_to = jax.jit(env.reset_to)
    step = jax.jit(env.step)
    return env, params, reset_to, step


def test_reset_observation(jitted):
    env, params, reset_to, _ = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    assert state.obs.depth.shape == (24, 32)
    assert float(state.obs.depth.min()) >= 0 and float(state.obs.depth.max()) <= 1
    # Goal 4 m straight ahead: polar (4, cos 0, sin 0).
    np.testing.assert_allclose(state.obs.goal, [4.0, 1.0, 0.0], atol=1e-5)
    np.testing.assert_array_equal(state.obs.prev_action, 0)
    assert not state.done and float(state.reward) == 0


def test_forward_step_rewards(jitted):
    env, params, reset_to, step = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    before = float(state.sim.geodesic)
    state = step(params, state, jnp.array([1.0, 0.0, 0.0]))
    # Full forward speed for 1 s: Spot moves 0.5 m straight at the goal.
    np.testing.assert_allclose(state.sim.backend.pose, [3.0, 1.5, 0.0], atol=1e-5)
    progress = before - float(state.sim.geodesic)
    assert progress == pytest.approx(0.5, abs=0.01)  # grid geodesic ~ euclidean in the open
    terms = state.metrics.reward_terms
    assert float(terms.geodesic_progress) == pytest.approx(progress, abs=1e-6)
    assert float(terms.slack) == pytest.approx(-0.002)
    assert float(terms.collision) == 0 and float(terms.backward) == 0
    assert float(state.reward) == pytest.approx(progress - 0.002, abs=1e-6)
    assert float(state.metrics.path_length) == pytest.approx(0.5, abs=1e-5)
    np.testing.assert_allclose(state.obs.prev_action, [1, 0, 0])


def test_collision_and_backward_penalties(jitted):
    env, params, reset_to, step = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(1))  # facing the wall at x = 0.1
    start_pose = np.asarray(state.sim.backend.pose)
    state = step(params, state, jnp.array([1.0, 0.0, 0.0]))
    assert float(state.metrics.collisions) == 1
    np.testing.assert_allclose(state.sim.backend.pose, start_pose, atol=1e-6)  # reverted
    assert float(state.reward) == pytest.approx(-0.03 - 0.002, abs=1e-6)
    # Backing away from the wall towards the goal: progress, but the backward penalty.
    state = step(params, state, jnp.array([-1.0, 0.0, 0.0]))
    assert float(state.metrics.reward_terms.backward) == pytest.approx(-0.03)
    assert float(state.metrics.collisions) == 1


def test_success_and_spl(jitted):
    env, params, reset_to, step = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    # 4 m at 0.5 m/s: after 7 steps the robot is 0.5 m away, after 8 it is within the
    # 0.425 m success radius (geodesic ~ 0), on a straight path: SPL = 4 / max(4, 4) ~ 1.
    for _ in range(7):
        state = step(params, state, jnp.array([1.0, 0.0, 0.0]))
        assert not state.done
    state = step(params, state, jnp.array([1.0, 0.0, 0.0]))
    assert state.done and not state.truncated
    assert float(state.metrics.success) == 1
    assert float(state.metrics.reward_terms.success) == pytest.approx(10.0)
    assert float(state.metrics.spl) == pytest.approx(1.0, abs=0.01)


def test_spl_of_a_detour(jitted):
    env, params, reset_to, step = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    # 2 steps sideways (1 m), 2 back (1 m), then 8 forward (4 m): p = 6, l = 4.
    for a in [[0, 1, 0]] * 2 + [[0, -1, 0]] * 2 + [[1, 0, 0]] * 8:
        state = step(params, state, jnp.asarray(a, jnp.float32))
    assert float(state.metrics.success) == 1
    assert float(state.metrics.path_length) == pytest.approx(6.0, abs=1e-4)
    assert float(state.metrics.spl) == pytest.approx(4.0 / 6.0, abs=1e-3)


def test_timeout_truncates(jitted):
    env, params, reset_to, step = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    for t in range(env.robot.nav.max_steps):
        state = step(params, state, jnp.zeros(3))
        assert bool(state.done) == (t == env.robot.nav.max_steps - 1)
    assert state.truncated and float(state.metrics.success) == 0
    # Standing still until the limit: no path, so SPL's path term alone would be
    # l / max(l, 0) = 1; the success factor makes it 0.
    m = state.metrics
    assert float(m.path_length) == 0 and float(m.spl) == 0
    assert float(m.episode_length) == env.robot.nav.max_steps
    assert float(m.reward_terms.success) == 0 and float(m.collisions) == 0
    assert float(m.episode_return) == pytest.approx(-0.002 * env.robot.nav.max_steps, rel=1e-5)


def test_an_episode_that_ends_without_success_scores_no_spl(jitted):
    env, params, reset_to, step = jitted
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    # 3 m straight at the goal (SPL's path term 4 / max(4, 3) = 1), then standing: 1 m short.
    for t in range(env.robot.nav.max_steps):
        state = step(params, state, jnp.array([1.0 if t < 6 else 0.0, 0.0, 0.0]))
    m = state.metrics
    assert bool(state.truncated) and float(m.success) == 0
    assert float(m.path_length) == pytest.approx(3.0, abs=1e-4)
    assert float(m.distance_to_goal) == pytest.approx(1.0, abs=0.05)
    assert float(m.spl) == 0


def test_a_fall_ends_the_episode_as_a_failure_with_its_penalty(corridor_env):
    env, params = corridor_env
    falling, _ = make_env(
        dataclasses.replace(env.config, collision_fall_prob=1.0), params.scenes, params.episodes
    )
    state = falling.reset_to(params, jax.random.key(0), jnp.asarray(1))  # facing the wall
    state = jax.jit(falling.step)(params, state, jnp.array([1.0, 0.0, 0.0]))
    m = state.metrics
    assert bool(state.done) and not bool(state.truncated)
    assert float(m.fell) == 1 and float(m.success) == 0 and float(m.spl) == 0
    assert float(m.reward_terms.fall) == pytest.approx(-5.0)
    assert float(state.reward) == pytest.approx(-5.0 - 0.03 - 0.002, abs=1e-6)


class _NanActuation:
    """An actuation model whose simulator goes non-finite on every step."""

    def init(self):
        return ()

    def apply(self, mstate, v_cmd, key):
        del key
        return mstate, v_cmd * jnp.nan

    def to_dict(self):
        return {"kind": "nan"}


def test_a_non_finite_simulator_ends_the_episode_flagged_with_a_finite_reward(corridor_env):
    env, params = corridor_env
    broken = dataclasses.replace(
        env, backend=dataclasses.replace(env.backend, actuation=_NanActuation())
    )
    state = broken.reset_to(params, jax.random.key(0), jnp.asarray(0))
    start = np.asarray(state.sim.backend.pose)
    state = jax.jit(broken.step)(params, state, jnp.array([1.0, 0.0, 0.0]))
    m = state.metrics
    assert bool(state.done) and not bool(state.truncated)
    assert float(m.sim_invalid) == 1 and float(m.success) == 0 and float(m.spl) == 0
    assert np.isfinite(float(state.reward))
    # No progress is rewarded for a step the simulator could not take.
    assert float(m.reward_terms.geodesic_progress) == 0
    np.testing.assert_array_equal(np.asarray(state.sim.backend.pose), start)
    for leaf in jax.tree_util.tree_leaves(state.obs):
        assert np.all(np.isfinite(np.asarray(leaf)))


def test_bad_actions_are_sanitised_and_flagged(jitted):
    env, params, reset_to, step = jitted
    action, flagged = sanitize_action(jnp.array([jnp.nan, 3.0, -0.5]))
    np.testing.assert_array_equal(action, [0.0, 1.0, -0.5])
    assert flagged
    state = reset_to(params, jax.random.key(0), jnp.asarray(0))
    state = step(params, state, jnp.array([jnp.nan, jnp.inf, 0.0]))
    assert np.isfinite(float(state.reward))
    assert float(state.metrics.invalid_action) == 1
    np.testing.assert_allclose(state.sim.backend.pose, [2.5, 1.5, 0.0], atol=1e-6)
    state = step(params, state, jnp.array([0.5, 0.0, 0.0]))
    assert float(state.metrics.invalid_action) == 1  # a clean action is not flagged


def test_step_does_not_mutate_and_is_deterministic(corridor_env):
    env, params = corridor_env
    state = env.reset_to(params, jax.random.key(0), jnp.asarray(0))
    leaves = lambda t: [  # noqa: E731
        np.asarray(jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x)
        for x in jax.tree_util.tree_leaves(t)
    ]
    copy = leaves(state)
    a = env.step(params, state, jnp.array([0.3, 0.1, -0.2]))
    b = env.step(params, state, jnp.array([0.3, 0.1, -0.2]))
    for x, y in zip(copy, leaves(state), strict=True):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(leaves(a), leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


def test_vmapped_autoreset_keeps_final_obs_and_metrics(corridor_env):
    env, params = corridor_env
    batched = VmapEnv(AutoReset(env))
    state = jax.jit(batched.reset)(params, jax.random.split(jax.random.key(0), 4))
    step = jax.jit(batched.step)
    assert state.obs.depth.shape == (4, 24, 32)
    for _ in range(env.robot.nav.max_steps):
        state = step(params, state, jnp.zeros((4, 3)))
    assert bool(jnp.all(state.done & state.truncated))
    np.testing.assert_array_equal(state.metrics.episode_length, env.robot.nav.max_steps)
    # The robot never moved, so final_obs is still at its episode's start (4 m or 5.75 m
    # from the goal), while obs starts a new episode: step count and path reset.
    finished = state.final_obs.goal[:, 0]
    assert np.all(np.isclose(finished, 4.0, atol=1e-4) | np.isclose(finished, 5.75, atol=1e-4))
    np.testing.assert_array_equal(state.sim.steps, 0)
    np.testing.assert_array_equal(state.sim.metrics.path_length, 0)
    state = step(params, state, jnp.zeros((4, 3)))
    assert not bool(jnp.any(state.done))
    np.testing.assert_array_equal(state.metrics.episode_length, 1)


def test_config_errors(corridor_env):
    _, params = corridor_env
    with pytest.raises(ValueError, match="unknown sim"):
        make_env(PointNavConfig(sim="bullet"), params.scenes, params.episodes)
    with pytest.raises(ValueError, match="depth resolution"):
        make_env(PointNavConfig(depth_width=0), params.scenes, params.episodes)
    with pytest.raises(ValueError, match="unknown robot"):
        make_env(dataclasses.replace(PointNavConfig(), robot="go1"), params.scenes, params.episodes)
    with pytest.raises(ValueError, match="unknown collision_response"):
        make_env(PointNavConfig(collision_response="bounce"), params.scenes, params.episodes)
