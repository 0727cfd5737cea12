"""The visual planner's velocity law: PD heading control with the walking policy's clips.

Seed 001, section 3: ``w = Kp (theta_target - theta) + Kd (w_target - w)`` with
``Kp = 1``, ``Kd = 0.02`` and ``w_target = 0``, clipped to the command range; and, because
the walking policy cannot turn in place for small commands, ``|w|`` is raised to at least
0.4 rad/s whenever the forward command is below 0.1 m/s. The seed does not say how the
forward speed is chosen; here it is the speed limit scaled by the cosine of the heading
error, zero beyond 90 degrees, so the robot turns towards the path before it walks.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class HeadingConfig:
    """Gains and clips of the heading law (the seed's values).

    Attributes:
      kp: heading gain, (rad/s) per rad.
      kd: yaw-rate damping gain, (rad/s) per (rad/s).
      target_rate: the yaw rate the damping term aims at, rad/s.
      min_turn_rate: smallest |w| while walking slower than ``slow_speed``, rad/s
        (capped at the robot's own limit).
      slow_speed: forward speed below which ``min_turn_rate`` applies, m/s.
    """

    kp: float = 1.0
    kd: float = 0.02
    target_rate: float = 0.0
    min_turn_rate: float = 0.4
    slow_speed: float = 0.1


def wrap_angle(angle: jax.Array) -> jax.Array:
    """The angle in [-pi, pi)."""
    return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi


def forward_speed(heading_error: jax.Array, speed_limit: jax.Array) -> jax.Array:
    """Forward command, m/s: ``speed_limit * max(cos(error), 0)``."""
    return speed_limit * jnp.maximum(jnp.cos(heading_error), 0.0)


def turn_rate(
    target_heading: jax.Array,
    heading: jax.Array,
    yaw_rate: jax.Array,
    forward: jax.Array,
    max_rate: float,
    config: HeadingConfig = HeadingConfig(),
) -> jax.Array:
    """The yaw-rate command, rad/s.

    Args:
      target_heading: where the path points, rad.
      heading: the robot's yaw, rad.
      yaw_rate: its measured yaw rate, rad/s.
      forward: the forward command it is given with, m/s.
      max_rate: the robot's yaw-rate limit, rad/s.
      config: gains and clips.
    """
    w = config.kp * wrap_angle(target_heading - heading) + config.kd * (
        config.target_rate - yaw_rate
    )
    w = jnp.clip(w, -max_rate, max_rate)
    floor = min(config.min_turn_rate, max_rate)
    direction = jnp.where(w < 0, -1.0, 1.0)
    raised = direction * jnp.maximum(jnp.abs(w), floor)
    return jnp.where(jnp.abs(forward) < config.slow_speed, raised, w)
