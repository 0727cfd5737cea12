"""The locomotion task: x_t and e_t are what the simulator holds and applies, the reward is
the seed's by hand, commands follow the seed's ranges, falls and NaNs end episodes."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robot_model, robots
from legnav_jax.control import kinematics
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import mjx_robot
from legnav_jax.envs.wrappers import AutoReset, VmapEnv
from legnav_jax.tasks import locomotion

BATCH = 4
"""Every test steps the same batch size, so reset and step compile once."""

RANGES = factors_lib.Randomization(
    friction=(0.3, 1.8),
    payload=(1.0, 5.0),
    payload_x=(-0.1, 0.1),
    payload_y=(-0.1, 0.1),
    motor_strength=(0.85, 1.15),
)


@pytest.fixture(scope="module")
def a1():
    """A1 on flat ground with randomised friction, payload and motors; jitted batch."""
    env, params = locomotion.make_env(locomotion.LocomotionConfig(robot="a1", randomization="none"))
    params = params.replace(physics=params.physics.replace(randomization=RANGES))
    batch = VmapEnv(AutoReset(env))
    return env, params, jax.jit(batch.reset), jax.jit(batch.step)


def test_the_seeds_command_ranges_scaled_by_froude_number():
    assert locomotion.speed_scale(robots.load("a1")) == 1.0
    assert locomotion.speed_scale(robots.load("spot")) == pytest.approx(math.sqrt(2.2))
    ranges = locomotion.CommandRanges()
    commands = jax.vmap(lambda k: locomotion.sample_command(ranges, 1.5, k))(
        jax.random.split(jax.random.key(0), 4000)
    )
    vx, wz = np.asarray(commands[:, 0]), np.asarray(commands[:, 1])
    turning = vx < 1.5 * 0.15
    # Half in-place turning (vx in [0, 0.15] x 1.5, |wz| <= 0.6), half curve following.
    assert 0.45 < turning.mean() < 0.55
    assert vx.min() >= 0 and vx.max() <= 1.5 * 1.0
    assert np.abs(wz[turning]).max() <= 0.6 and np.abs(wz[~turning]).max() <= 0.4
    assert np.abs(wz[turning]).max() > 0.55 and vx[~turning].max() > 1.4


def test_x_t_and_e_t_are_what_the_simulator_holds_and_applies(a1):
    env, params, reset, step = a1
    state = reset(params, jax.random.split(jax.random.key(1), BATCH))
    state = step(params, state, 0.1 * jnp.ones((BATCH, 12)))
    data, factors = state.sim.data, state.sim.factors
    obs = state.obs
    np.testing.assert_allclose(obs.state[:, :12], data.qpos[:, robot_model.JOINT_QPOS])
    np.testing.assert_allclose(obs.state[:, 12:24], data.qvel[:, robot_model.JOINT_QVEL])
    contacts = np.asarray(data.sensordata[:, env.robot.foot_sensors] > 0, np.float32)
    np.testing.assert_array_equal(obs.state[:, 26:], contacts)
    e = np.asarray(obs.privileged)
    base = params.physics.model
    trunk = env.robot.trunk_id
    for i in range(BATCH):
        f = jax.tree_util.tree_map(lambda x, i=i: x[i], factors)
        model = mjx_robot.apply_factors(env.robot, params.physics, f)
        np.testing.assert_allclose(
            model.body_mass[trunk] - base.body_mass[trunk], e[i, 0], rtol=1e-5
        )
        ids = env.robot.friction_ids
        np.testing.assert_allclose(
            model.geom_friction[ids, 0] / base.geom_friction[ids, 0], e[i, 15], rtol=1e-5
        )
    np.testing.assert_allclose(e[:, 1:3], factors.payload_pos)
    np.testing.assert_allclose(e[:, 3:15], factors.motor_strength)
    np.testing.assert_array_equal(e[:, 16], 0.0)  # a flat floor
    # Every factor is drawn anew per episode and per slot.
    assert np.unique(e[:, 0]).size == BATCH and np.unique(e[:, 15]).size == BATCH


def test_the_reward_is_the_seeds_terms_by_hand(a1):
    env, params, reset, step = a1
    state = reset(params, jax.random.split(jax.random.key(2), BATCH))
    action = jax.random.uniform(jax.random.key(3), (BATCH, 12), minval=-0.3, maxval=0.3)
    new = step(params, state, action)
    data = new.sim.data
    frame = jax.vmap(kinematics.heading_frame)(data.qpos, data.qvel)
    command = state.sim.command  # the command of the step (it may change after it)
    dt = env.config.policy_dt
    t = new.metrics.reward_terms
    vx, vy, wz = frame.velocity[:, 0], frame.velocity[:, 1], frame.yaw_rate
    np.testing.assert_allclose(
        t.velocity,
        -20 * dt * (np.abs(vx - command[:, 0]) + np.abs(wz - command[:, 1])),
        rtol=1e-4,
        atol=1e-6,
    )
    np.testing.assert_allclose(t.lateral, -1.0 * dt * vy**2, rtol=1e-4, atol=1e-7)
    abduction = data.qpos[:, robot_model.JOINT_QPOS][:, ::3]
    np.testing.assert_allclose(t.hip, -0.2 * dt * np.sum(abduction**2, -1), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(
        t.survival, dt * (10 + 20 * (command[:, 0] + np.abs(command[:, 1]))), rtol=1e-5
    )
    assert np.all(np.asarray(t.energy) <= 0)  # consumption is paid for, never earned
    np.testing.assert_allclose(
        new.reward,
        t.velocity + t.energy + t.lateral + t.hip + t.survival,
        rtol=1e-5,
        atol=1e-6,
    )


def test_commands_change_with_the_seeds_probability(a1):
    env, params, reset, step = a1
    state = reset(params, jax.random.split(jax.random.key(4), BATCH))
    changes, steps = 0, 0
    for _ in range(320):
        new = step(params, state, jnp.zeros((BATCH, 12)))
        live = ~np.asarray(new.done)
        changes += int(np.any(np.asarray(new.obs.command != state.obs.command), -1)[live].sum())
        steps += int(live.sum())
        state = new
    # 0.004 per step: about 5 changes in 1280 steps; a rate 5x off would be ~25 or ~1.
    assert steps > 800 and 0 < changes < 15, (changes, steps)


def test_a_tilted_robot_falls_and_a_non_finite_state_is_flagged(a1):
    env, params, reset, step = a1
    state = reset(params, jax.random.split(jax.random.key(5), BATCH))
    data = state.sim.data
    tilt = jnp.array([math.cos(0.6), math.sin(0.6), 0.0, 0.0])  # 1.2 rad of roll
    qpos = data.qpos.at[0, robot_model.ROOT_QUAT].set(tilt)
    qvel = data.qvel.at[1].set(jnp.nan)
    sim = state.sim.replace(data=data.replace(qpos=qpos, qvel=qvel))
    new = step(params, state.replace(sim=sim), jnp.zeros((BATCH, 12)))
    assert bool(new.done[0]) and float(new.metrics.fell[0]) == 1
    assert float(new.metrics.success[0]) == 0 and not bool(new.truncated[0])
    assert bool(new.done[1]) and float(new.metrics.sim_invalid[1]) == 1
    assert float(new.reward[1]) == 0 and float(new.metrics.fell[1]) == 0
    for leaf in jax.tree_util.tree_leaves(new.obs):
        assert np.all(np.isfinite(np.asarray(leaf)))


def test_rough_ground_needs_its_height_field_and_reports_the_floor_height():
    env, params = locomotion.make_env(locomotion.LocomotionConfig(robot="a1"))
    cells, size = env.robot.config.terrain_cells, env.robot.config.terrain_size
    # The floor holds the longest straight walk: 1 m spawn + 1.0 m/s x 10 s, 1 m margin.
    assert size == pytest.approx(2 * (1.0 + 10.0) + 2.0) and cells == math.ceil(size / 0.15) + 1
    state = jax.jit(env.reset)(params, jax.random.key(6))
    xy = state.sim.data.qpos[:2]
    floor = mjx_robot.terrain_height(env.robot, params.physics, state.sim.factors, xy)
    assert float(state.obs.privileged[16]) == pytest.approx(float(floor), abs=1e-6)
    assert 0.01 <= float(state.sim.factors.terrain_scale) <= 0.23
    with pytest.raises(ValueError, match="unknown randomization"):
        locomotion.make_env(dataclasses.replace(locomotion.LocomotionConfig(), randomization="x"))
    with pytest.raises(ValueError, match="whole number of physics steps"):
        locomotion.LocomotionConfig(physics_dt=0.003)
