"""The MPC controller in the MJX backend: the Raibert bars for every robot plus a push.

One compiled rollout per robot: a zero command, three random commands within the Table 1
limits and one walk at half the forward limit that gets a lateral push, 10 s each: every
bar falls within them (standing 5 s, tracking after a 2 s warm-up, the push at 3 s and
the walk on from 6 s), and an MPC second runs about six times slower than a Raibert one on
a CPU (A1, 5 x 20 s on two cores: about 15 s of running after 22 s of tracing and
compiling). Each 1 s navigation step runs as SPLIT moves of the backend, so the push's
effect can be seen right after the impulse: within the same second the MPC, which holds
its reference pose, walks most of the sideways displacement back (A1: 5 cm after 0.2 s,
1 cm after 1 s), so the mean velocity of the whole step says little about the push.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from controller_bars import check_never_falls, check_stands_still, check_tracks

from legnav_jax import robots
from legnav_jax.envs import command_rollout, dynamic

ROBOTS = ("a1", "aliengo", "spot")
WALK_STEPS = 10  # navigation steps of 1 s
NUM_RANDOM = 3
PUSH_STEP = 3  # the push hits at the start of this navigation step
PUSH_SPEED = 0.8  # m/s added to the trunk's lateral velocity
SPLIT = 5  # backend moves per navigation step: poses every 0.2 s (10 MPC ticks)


class Walk(NamedTuple):
    """The batch of one robot.

    Attributes:
      commands: [B, S, 3] body-frame commands of every 1 s step.
      run: the rollout at 1 s steps.
      early: [B, S, 3] pose (x, y, yaw) a 1 / SPLIT of a step after each step's start.
    """

    commands: np.ndarray
    run: command_rollout.Rollout
    early: np.ndarray


def rollout(backend, params, boxes, commands, pushes):
    """Like ``command_rollout.rollout``, plus a lateral velocity impulse [B] m/s at PUSH_STEP.

    Returns:
      (Rollout at 1 s steps, [B, S, 3] poses 1 / SPLIT s into each step).
    """
    batch, steps = commands.shape[:2]
    start = command_rollout.batched_start(backend, params, boxes, batch)
    move = command_rollout.batched_move(backend, params)

    def step(state, inputs):
        i, v = inputs
        yaw = state.last_pose[:, 2]
        push = (pushes * (i == PUSH_STEP))[:, None]
        lateral = jnp.stack([-jnp.sin(yaw), jnp.cos(yaw)], -1) * push
        data = state.data.replace(qvel=state.data.qvel.at[:, 0:2].add(lateral))
        state, parts = jax.lax.scan(move, state.replace(data=data), jnp.stack([v] * SPLIT))
        motion = parts.replace(
            pose=parts.pose[-1],
            fell=parts.fell.any(0),
            collided=parts.collided.any(0),
            invalid=parts.invalid.any(0),
        )
        return state, (motion, parts.pose[0])

    inputs = (jnp.arange(steps), jnp.swapaxes(commands, 0, 1))
    _, (motion, early) = jax.lax.scan(step, start, inputs)
    motion, early = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), (motion, early))
    poses = jnp.concatenate([jnp.zeros((batch, 1, 3), jnp.float32), motion.pose], 1)
    return command_rollout.Rollout(poses, motion.fell, motion.collided, motion.invalid), early


@functools.cache
def walk(robot: str) -> Walk:
    """The batch described in the module docstring."""
    backend = dynamic.make(robot, "mpc", dynamic.DynamicConfig(nav_dt=1.0 / SPLIT, walls=False))
    params = backend.default_params()
    boxes = command_rollout.flat_ground_boxes()
    limits = robots.load(robot).velocity_limits
    random = command_rollout.random_commands(jax.random.key(7), limits, NUM_RANDOM, WALK_STEPS)
    forward = jnp.zeros((1, WALK_STEPS, 3), jnp.float32).at[..., 0].set(0.5 * limits[0])
    commands = jnp.concatenate([jnp.zeros((1, WALK_STEPS, 3), jnp.float32), random, forward])
    pushes = jnp.zeros(commands.shape[0]).at[-1].set(PUSH_SPEED)
    run = jax.jit(lambda c, p: rollout(backend, params, boxes, c, p))
    rolled, early = jax.device_get(run(commands, pushes))
    return Walk(np.asarray(commands), rolled, np.asarray(early))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_stands_still_for_5_s(robot):
    check_stands_still(robot, walk(robot).run)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_tracks_random_commands_within_limits(robot):
    commands, run, _ = walk(robot)
    check_tracks(robot, commands, run, slice(1, 1 + NUM_RANDOM))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_never_falls_on_flat_ground_in_10_s(robot):
    check_never_falls(robot, walk(robot).run, rows=slice(0, 1 + NUM_RANDOM), seconds=WALK_STEPS)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_survives_a_lateral_push_and_walks_on(robot):
    commands, run, early = walk(robot)
    assert not run.fell[-1].any(), f"{robot} fell after a {PUSH_SPEED} m/s lateral push"
    # The push moved it sideways (mean lateral velocity over the first 1 / SPLIT s after
    # the impulse), and it walks forward again afterwards.
    window = np.stack([run.poses[-1, PUSH_STEP], early[-1, PUSH_STEP]])
    sideways = command_rollout.body_velocity(window, 1.0 / SPLIT)[0, 1]
    assert abs(sideways) > 0.05, f"{robot}: {sideways:.3f} m/s sideways after the push"
    velocity = command_rollout.body_velocity(run.poses[-1:], 1.0)[0]
    after = velocity[PUSH_STEP + 3 :, 0].mean()
    target = commands[-1, 0, 0]
    assert abs(after - target) < 0.25 * target + 0.02, f"{robot}: {after:.3f} m/s vs {target}"
