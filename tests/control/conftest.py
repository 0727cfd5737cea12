"""Shared MJX walks: one compiled rollout per robot, reused by every tracking test."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.envs import command_rollout, dynamic

# The controller bars assert in a helper module; rewrite it so failures show values.
pytest.register_assert_rewrite("controller_bars")

WALK_STEPS = 20  # navigation steps of 1 s
NUM_RANDOM = 3  # random commands next to one zero command


@functools.cache
def walk(robot: str):
    """(commands [B, S, 3], Rollout) of a zero and NUM_RANDOM random commands on flat ground."""
    backend = dynamic.make(robot, "raibert", dynamic.DynamicConfig(walls=False))
    params = backend.default_params()
    boxes = command_rollout.flat_ground_boxes()
    limits = robots.load(robot).velocity_limits
    random = command_rollout.random_commands(jax.random.key(7), limits, NUM_RANDOM, WALK_STEPS)
    commands = jnp.concatenate([jnp.zeros((1, WALK_STEPS, 3), jnp.float32), random], 0)
    run = jax.jit(lambda c: command_rollout.rollout(backend, params, boxes, c))
    return np.asarray(commands), jax.device_get(run(commands))


@pytest.fixture(scope="session")
def walks():
    return walk
