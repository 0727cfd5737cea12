"""Self-supervised labels of the safety advisor from a rollout's per-step flags.

Seed 001, section 2: the collision detector predicts "whether the robot collides with an
obstacle" at step t; the fall predictor "if the robot falls at time t + 100 (one
simulation step is 0.01 s)". Here, for one episode of T steps of 0.01 s:

- ``collided[t]``: some part of the robot (trunk or legs) touches an obstacle during step
  t (the MJX contact sensors of the obstacle slots).
- ``fell[t]``: the robot is fallen after step t (the backend's fall test: the trunk 0.1 m
  lower over the floor than at the start, or tilted past 0.8 rad); the episode's fall
  step f is the first such step.
- ``invalid[t]``: the simulator produced a non-finite state at step t.

The collision label is ``collided[t]``. The fall label at t is 1 when f exists and
``t <= f <= t + horizon``: the 100 steps before the fall and the fall step itself. A step
is *known* (usable for training and scoring) while the robot has not fallen before it and
the simulator has stayed finite up to it; a fall label is also unknown at steps without a
fall within the episode that are closer than ``horizon`` to its end (a fall just after
the rollout would have made them positive: censored). Every function is pure and works on
one episode; ``jax.vmap`` batches them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

FALL_HORIZON = 100
"""Steps ahead within which a fall makes a positive fall label (1 s at 0.01 s)."""


@struct.dataclass
class Labels:
    """Labels of one episode's steps.

    Attributes:
      collision: [T] bool, the robot touched an obstacle at this step.
      fall: [T] bool, the robot falls within ``horizon`` steps of this one.
      collision_known: [T] bool, the step counts for the collision head.
      fall_known: [T] bool, the step counts for the fall head.
      fall_step: [] int32 the first fallen step (T when the robot never fell).
      end_step: [] int32 the first step with a non-finite state (T when none).
    """

    collision: jax.Array
    fall: jax.Array
    collision_known: jax.Array
    fall_known: jax.Array
    fall_step: jax.Array
    end_step: jax.Array


def first_index(flags: jax.Array) -> jax.Array:
    """[] int32 index of the first True of ``flags`` [T], or T when none is."""
    flags = jnp.asarray(flags, bool)
    return jnp.where(jnp.any(flags), jnp.argmax(flags), flags.shape[0]).astype(jnp.int32)


def label_episode(
    collided: jax.Array, fell: jax.Array, invalid: jax.Array, horizon: int = FALL_HORIZON
) -> Labels:
    """Labels of one episode.

    Args:
      collided: [T] bool, contact with an obstacle during each step.
      fell: [T] bool, fallen after each step.
      invalid: [T] bool, non-finite simulator state at each step.
      horizon: steps ahead of a fall label (static).

    Returns:
      The episode's :class:`Labels`.
    """
    t = jnp.arange(fell.shape[0], dtype=jnp.int32)
    end = first_index(invalid)
    # A fall at or after the simulator failed is not a fall the physics made.
    fall_step = jnp.where(first_index(fell) < end, first_index(fell), fell.shape[0])
    fell_in_episode = fall_step < fell.shape[0]
    alive = (t <= fall_step) & (t < end)
    fall = fell_in_episode & (t <= fall_step) & (fall_step - t <= horizon)
    uncensored = fell_in_episode | (t + horizon < end)
    return Labels(
        collision=jnp.asarray(collided, bool) & alive,
        fall=fall & alive,
        collision_known=alive,
        fall_known=alive & uncensored,
        fall_step=fall_step.astype(jnp.int32),
        end_step=end,
    )


def label_batch(
    collided: jax.Array, fell: jax.Array, invalid: jax.Array, horizon: int = FALL_HORIZON
) -> Labels:
    """:func:`label_episode` of a rollout's [T, B] flags (time first): [T, B] labels,
    [B] steps."""
    fn = jax.vmap(lambda c, f, i: label_episode(c, f, i, horizon), in_axes=1)
    out = fn(collided, fell, invalid)
    per_step = ("collision", "fall", "collision_known", "fall_known")
    return out.replace(**{name: getattr(out, name).T for name in per_step})
