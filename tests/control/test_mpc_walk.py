"""The MPC controller in the MJX backend: the Raibert bars for every robot plus a push.

One compiled rollout per robot: a zero command, three random commands within the Table 1
limits and one walk at half the forward limit that gets a lateral push, 20 s each.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.control import tracking
from legnav_jax.envs import dynamic
from legnav_jax.scenes.types import PAD_BOX

ROBOTS = ("a1", "aliengo", "spot")
WALK_STEPS = 20  # navigation steps of 1 s
NUM_RANDOM = 3
PUSH_STEP = 3  # the push hits at the start of this navigation step
PUSH_SPEED = 0.8  # m/s added to the trunk's lateral velocity


def rollout(backend, params, boxes, commands, pushes):
    """Like ``tracking.rollout``, plus a lateral velocity impulse [B] m/s at PUSH_STEP."""

    def one(cmds, push):
        key = jax.random.key(0)
        state = backend.init(params, key, boxes, jnp.zeros(3, jnp.float32))

        def step(state, inputs):
            i, v = inputs
            yaw = state.last_pose[2]
            lateral = jnp.stack([-jnp.sin(yaw), jnp.cos(yaw)]) * push * (i == PUSH_STEP)
            data = state.data.replace(qvel=state.data.qvel.at[0:2].add(lateral))
            state, motion = backend.move(params, state.replace(data=data), v, key)
            return state, motion

        steps = jnp.arange(cmds.shape[0])
        _, motion = jax.lax.scan(step, state, (steps, cmds))
        poses = jnp.concatenate([jnp.zeros((1, 3), jnp.float32), motion.pose], 0)
        return tracking.Rollout(poses, motion.fell, motion.collided, motion.invalid)

    return jax.vmap(one)(commands, pushes)


@functools.cache
def walk(robot: str):
    """(commands [B, S, 3], Rollout) of the batch described in the module docstring."""
    backend = dynamic.make(robot, "mpc")
    params = backend.default_params()
    boxes = jnp.asarray(np.tile(PAD_BOX, (48, 1)))
    limits = robots.load(robot).velocity_limits
    random = tracking.random_commands(jax.random.key(7), limits, NUM_RANDOM, WALK_STEPS)
    forward = jnp.zeros((1, WALK_STEPS, 3), jnp.float32).at[..., 0].set(0.5 * limits[0])
    commands = jnp.concatenate([jnp.zeros((1, WALK_STEPS, 3), jnp.float32), random, forward])
    pushes = jnp.zeros(commands.shape[0]).at[-1].set(PUSH_SPEED)
    run = jax.jit(lambda c, p: rollout(backend, params, boxes, c, p))
    return np.asarray(commands), jax.device_get(run(commands, pushes))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_stands_still_for_5_s(robot):
    _, run = walk(robot)
    poses = run.poses[0, : 5 + 1]
    assert not run.fell[0, :5].any() and not run.invalid[0, :5].any()
    drift = np.hypot(poses[:, 0], poses[:, 1]).max()
    assert drift < 0.02, f"{robot} drifted {drift:.3f} m standing"
    assert np.abs(poses[:, 2]).max() < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_tracks_random_commands_within_limits(robot):
    commands, run = walk(robot)
    random = slice(1, 1 + NUM_RANDOM)
    velocity = tracking.body_velocity(run.poses[random], 1.0)
    err = np.abs(tracking.tracking_errors(commands[random], velocity, warmup=2)).mean(0)
    limits = np.asarray(robots.load(robot).velocity_limits)
    assert np.all(err < 0.25 * limits), f"{robot}: mean |error| {err} vs limits {limits}"
    assert np.abs(velocity[:, 2:, :2]).mean() > 0.2 * limits[0]


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_never_falls_on_flat_ground_in_20_s(robot):
    _, run = walk(robot)
    unpushed = slice(0, 1 + NUM_RANDOM)
    assert run.poses.shape[1] == WALK_STEPS + 1
    assert not run.fell[unpushed].any(), f"{robot} fell"
    assert not run.invalid.any()
    assert not run.collided.any()


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_survives_a_lateral_push_and_walks_on(robot):
    commands, run = walk(robot)
    assert not run.fell[-1].any(), f"{robot} fell after a {PUSH_SPEED} m/s lateral push"
    # The push moved it sideways, and it walks forward again afterwards.
    velocity = tracking.body_velocity(run.poses[-1:], 1.0)[0]
    assert abs(velocity[PUSH_STEP, 1]) > 0.05
    after = velocity[PUSH_STEP + 3 :, 0].mean()
    target = commands[-1, 0, 0]
    assert abs(after - target) < 0.25 * target + 0.02, f"{robot}: {after:.3f} m/s vs {target}"
