"""The LoCoBot baseline's discrete planner: turn in place to the path, then go straight.

Seed 001, supplement section 4: the wheeled baseline is driven "by the same continuous
planner and by a discrete planner", whose forward action is 0.6 m/s (the continuous
planner's measured average speed). The same map, cost map, distance field and
footprint check as :mod:`.visual`; only the velocity law differs: while the heading error
to the path exceeds ``tolerance`` the robot turns in place at ``turn_rate`` towards it,
otherwise it drives straight at ``forward_speed`` (capped by the robot's limit and the
advisor's speed limit). The seed gives the forward speed only; the turn rate and the
tolerance here are Habitat's discrete turn (10 degrees) spread over the 10 Hz actions.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from legnav_jax.agents.policy import Agent
from legnav_jax.planners import visual
from legnav_jax.tasks.pointnav import NavParams, PointNav

CONTROL_DT = visual.CONTROL_DT
"""Seconds per action: the seed's 10 Hz planning, as the continuous planner."""


@dataclasses.dataclass(frozen=True)
class DiscreteLaw:
    """The turn-then-go law.

    Attributes:
      forward_speed: speed of the forward action, m/s (the seed's 0.6).
      turn_rate: yaw rate of the turn actions, rad/s (10 degrees per 0.1 s action would
        be 1.75; half of it, so that a turn stops within the tolerance).
      tolerance: heading error under which the robot goes straight, rad (10 degrees).
    """

    forward_speed: float = 0.6
    turn_rate: float = 0.87
    tolerance: float = 0.1745

    def __call__(
        self,
        env: PointNav,
        config: visual.VisualPlannerConfig,
        error: jax.Array,
        target_heading: jax.Array,
        pose: jax.Array,
        yaw_rate: jax.Array,
        speed_limit: jax.Array,
    ) -> tuple[jax.Array, jax.Array]:
        """(forward m/s, turn rad/s), [B] each, from the heading error [B] (the
        signature of :func:`.visual.pd_law`)."""
        del config, target_heading, pose, yaw_rate
        aligned = jnp.abs(error) < self.tolerance
        forward = jnp.where(aligned, jnp.minimum(self.forward_speed, speed_limit), 0.0)
        rate = min(self.turn_rate, float(env.robot.velocity_limits[2]))
        turn = jnp.where(aligned, 0.0, jnp.where(error < 0, -rate, rate))
        return forward, turn


DEFAULT_CONFIG = visual.VisualPlannerConfig()
"""The continuous planner's map, path and footprint settings, shared."""


def make_planner(
    env: PointNav,
    params: NavParams,
    config: visual.VisualPlannerConfig = DEFAULT_CONFIG,
    law: DiscreteLaw = DiscreteLaw(),
) -> Agent:
    """The discrete planner for the planner registry (it has no arrays of its own)."""
    del params
    return Agent(
        params=(),
        make_policy=lambda env_params, _: visual.make_policy(env, config, env_params, law),
        initial_carry=functools.partial(visual.initial_carry, env, config),
    )
