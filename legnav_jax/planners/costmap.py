"""A greedy cost-map descent planner: the kind whose local minima seed 001 shows.

Seed 001's supplementary Figure 1 shows a robot stuck in a local minimum of its cost map:
the lowest-cost neighbour lies where the velocity law commands no forward speed, so the
robot turns towards it and stays. The project's :mod:`.visual` planner cannot get stuck
that way, because it descends an Eikonal distance field, which has no local minima. This
planner reproduces the seed's failure for a measured comparison: every action it builds the
same depth map and cost map as :mod:`.visual`, scores each cell by a potential (the
straight-line distance to the goal, blind to walls, plus the cost map's traversal cost
above 1 times ``obstacle_weight``), looks at eight points ``reach`` m around the robot,
and steers at the lowest. Where none is lower than the robot's own cell it still turns
towards the lowest but commands no forward speed (the heading law's 0.4 rad/s floor then
keeps it turning on the spot): a wheeled base, whose motion is exact, stays there; a legged
robot, whose gait sways and slips, may drift out. Registered as ``--planner costmap``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from legnav_jax.agents.policy import Agent
from legnav_jax.planners import mapping, visual
from legnav_jax.tasks.pointnav import NavParams, PointNav

CONTROL_DT = visual.CONTROL_DT
"""Seconds per planner action: the seed's 10 Hz."""


@dataclasses.dataclass(frozen=True)
class CostmapConfig:
    """The greedy planner's settings.

    Attributes:
      planner: the map, the heading law (the seed's) and the footprint check (off: the
        seed's planner had none, and its fallbacks would hide the minima).
      obstacle_weight: metres of goal distance that one unit of traversal cost above 1
        weighs (inflation 20 -> 1.9 m, the clearance band 3 -> 0.2 m).
      reach: distance of the eight points compared around the robot, m.
    """

    planner: visual.VisualPlannerConfig = visual.VisualPlannerConfig(footprint_check=False)
    obstacle_weight: float = 0.1
    reach: float = 0.3


def potential(cost: jax.Array, goal: jax.Array, resolution: float, weight: float) -> jax.Array:
    """[H, W] the greedy planner's score of each cell: straight-line distance from the
    cell's centre to ``goal`` ([2], m) plus ``weight`` (cost - 1); inf on obstacles."""
    h, w = cost.shape
    ys = (jnp.arange(h) + 0.5) * resolution
    xs = (jnp.arange(w) + 0.5) * resolution
    distance = jnp.hypot(xs[None, :] - goal[0], ys[:, None] - goal[1])
    return distance + weight * (cost - 1.0)


def sample(field: jax.Array, points: jax.Array, resolution: float) -> jax.Array:
    """[K] the field's value at the cells holding ``points`` ([K, 2], m); inf outside."""
    flat = jnp.append(field.ravel(), jnp.inf)  # the off-grid index reads inf
    return flat[mapping.cell_index(points, resolution, field.shape)]


def descent(
    field: jax.Array, position: jax.Array, reach: float, resolution: float
) -> tuple[jax.Array, jax.Array]:
    """(target [2], go []): the lowest of eight points ``reach`` m around ``position``,
    and 1 where it is lower than the robot's own cell (0: a local minimum)."""
    angles = jnp.arange(8) * (jnp.pi / 4)
    ring = position[None, :] + reach * jnp.stack([jnp.cos(angles), jnp.sin(angles)], -1)
    values = sample(field, ring, resolution)
    here = sample(field, position[None, :], resolution)[0]
    best = jnp.argmin(values)
    return ring[best], (values[best] < here).astype(jnp.float32)


def plan_greedy(
    config: CostmapConfig,
    env: PointNav,
    planner: visual.VisualPlannerConfig,
    log_odds: jax.Array,
    depth: jax.Array,
    obs_goal: jax.Array,
    pose: jax.Array,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One robot's map update and greedy step (signature of :func:`.visual.plan_one`
    after ``config``): (log_odds [H, W], target [2], go [])."""
    log_odds = mapping.observe(log_odds, depth, pose, env.robot.camera, planner.map)
    radius = env.robot.footprint.inscribed_radius + planner.margin
    cost = mapping.cost_map(log_odds, radius, planner.map)
    goal = visual.goal_position(obs_goal, pose)
    res = planner.map.resolution
    field = potential(cost, goal, res, config.obstacle_weight)
    target, go = descent(field, pose[:2], config.reach, res)
    near_goal = jnp.linalg.norm(goal - pose[:2]) < config.reach
    return log_odds, jnp.where(near_goal, goal, target), jnp.where(near_goal, 1.0, go)


def make_planner(
    env: PointNav, params: NavParams, config: CostmapConfig = CostmapConfig()
) -> Agent:
    """The greedy planner for the planner registry (it has no arrays of its own)."""
    del params
    plan = functools.partial(plan_greedy, config)
    return Agent(
        params=(),
        make_policy=lambda env_params, _: visual.make_policy(
            env, config.planner, env_params, plan=plan
        ),
        initial_carry=functools.partial(visual.initial_carry, env, config.planner),
    )
