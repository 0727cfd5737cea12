"""A scripted oracle for PointNav that follows the geodesic distance field.

It shows that episodes are solvable within the robots' limits, and is the scripted
policy of the dynamic-backend tests. It is a policy function like a learned policy's
(:func:`make_policy`), reading the simulator's truth (``obs.privileged``: the true pose
and the episode, hence its scene and field) where a learned policy reads depth, so the
same episode loop (:func:`legnav_jax.agents.acting.evaluate`) runs both.

Each step it simulates a grid of candidate actions one step ahead with the noise-free
kinematic model, discards those whose swept footprint hits a box, and picks the one that
ends closest to the goal along a guide field, with a cost for not facing down the field
(so the long body turns into corridors before it enters them). The guide is the task's
geodesic field, or one computed with a clearance margin (:func:`guide_fields`) that
keeps a long body such as Spot's out of gaps it cannot turn in.
"""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax.agents import acting
from legnav_jax.agents.policy import Act, Agent, PolicyCarry, PolicyStep, memoryless_carry
from legnav_jax.envs.kinematic import integrate_twist
from legnav_jax.scenes import geodesic, grid
from legnav_jax.scenes.geometry import swept_overlaps
from legnav_jax.scenes.types import UNREACHABLE, is_padding
from legnav_jax.tasks.pointnav import NavMetrics, NavObs, NavParams, PointNav

_LEVELS = (-1.0, -0.5, 0.0, 0.5, 1.0)
CANDIDATES = np.array(list(itertools.product(_LEVELS, _LEVELS, _LEVELS)), np.float32)
"""[125, 3] candidate actions in [-1, 1]^3."""

GUIDE_MARGINS = {"spot": 0.1}
"""Extra clearance of the guide field over the footprint's inscribed radius, m, per robot
(others: 0, the task's field). Spot's 1.1 m body cannot turn in every gap its 0.25 m
inscribed radius fits through."""

_PROBE_ANGLES = np.linspace(-np.pi, np.pi, 32, endpoint=False, dtype=np.float32)


def guide_fields(params: NavParams, radius: float) -> np.ndarray:
    """Per-episode guide fields on the map inflated by ``radius`` (host side, cached).

    Where an episode's goal or start is not reachable on that map, its guide is the
    task's own field.

    Args:
      params: the environment's params (scenes and episodes).
      radius: inflation radius, m (e.g. the footprint's inscribed radius + 0.1 m).

    Returns:
      [E, H, W] float32 fields, m.
    """
    eps = jax.tree_util.tree_map(np.asarray, params.episodes)
    task_fields = np.asarray(params.scenes.geodesic)
    guides = task_fields[eps.field].copy()
    boxes_all = np.asarray(params.scenes.boxes)
    extents = np.asarray(params.scenes.extent)
    res = params.scenes.resolution
    for s in np.unique(eps.scene):
        boxes = boxes_all[s][~is_padding(boxes_all[s])]
        free = grid.inflated_free(boxes, tuple(extents[s]), radius, res)
        members = np.nonzero(eps.scene == s)[0]
        cells = grid.point_to_cell(eps.goal[members], res)
        members = members[free[cells[:, 0], cells[:, 1]]]
        if members.size == 0:
            continue
        fields = geodesic.cached_distance_fields(
            boxes, tuple(extents[s]), radius, eps.goal[members], res
        )
        start_cells = grid.point_to_cell(eps.start[members, :2], res)
        at_start = fields[np.arange(members.size), start_cells[:, 0], start_cells[:, 1]]
        ok = at_start < 0.5 * UNREACHABLE
        guides[members[ok]] = fields[ok]
    return guides


def oracle_action(
    env: PointNav,
    params: NavParams,
    obs: NavObs,
    guide: jax.Array | None = None,
    heading_weight: float = 2.0,
    substeps: int = 8,
) -> jax.Array:
    """The oracle's action [3] for one environment's observation (jittable, vmappable).

    Args:
      env, params: the PointNav environment and its params.
      obs: one environment's observation; the oracle reads its ``privileged`` truth.
      guide: [E, H, W] per-episode guide fields (:func:`guide_fields`); None follows
        the task's geodesic field.
      heading_weight: cost per unit of (1 - cos) between the heading and the field's
        descent direction, m.
      substeps: footprint checks along each candidate's arc.
    """
    truth = obs.privileged
    scenes, episodes = params.scenes, params.episodes
    field = (
        scenes.geodesic[episodes.field[truth.episode]] if guide is None else guide[truth.episode]
    )
    boxes = scenes.boxes[episodes.scene[truth.episode]]
    pose = truth.pose

    def geo(xy):
        return geodesic.lookup(field, scenes.resolution, xy)

    turn_radius = env.robot.footprint.circumscribed_radius
    # Direction of steepest descent of the field, probed at the radius the body needs to
    # turn, so the robot faces down corridors and doorways before it enters them.
    probes = pose[:2] + turn_radius * jnp.stack(
        [jnp.cos(_PROBE_ANGLES), jnp.sin(_PROBE_ANGLES)], -1
    )
    descent = jnp.asarray(_PROBE_ANGLES)[jnp.argmin(jax.vmap(geo)(probes))]

    limits = env.limits
    times = env.config.control_dt * jnp.arange(1, substeps + 1) / substeps

    def score(action):
        path = jax.vmap(integrate_twist, (None, None, 0))(pose, action * limits, times)
        end = path[-1]
        hit = swept_overlaps(boxes, path, env.robot.footprint)
        facing = 1.0 - jnp.cos(end[2] - descent)
        return jnp.where(hit, jnp.inf, geo(end[:2]) + heading_weight * facing)

    scores = jax.vmap(score)(jnp.asarray(CANDIDATES))
    return jnp.asarray(CANDIDATES)[jnp.argmin(scores)]


def make_policy(env: PointNav, params: NavParams, guide: jax.Array | None = None) -> Act:
    """The oracle as a policy function ``act(obs, carry, keys, deterministic)``.

    It has no memory (``carry.core`` is ``()``), never samples (its action is the same
    deterministic or not), and reports a log-probability and value of 0.
    """

    def act(obs: NavObs, carry: PolicyCarry, keys, deterministic: bool = False):
        del keys, deterministic
        action = jax.vmap(lambda o: oracle_action(env, params, o, guide))(obs)
        return carry.replace(start=jnp.zeros_like(carry.start)), PolicyStep.scripted(action)

    return act


def make_planner(env: PointNav, params: NavParams) -> Agent:
    """The oracle with its robot's guide margin (:data:`GUIDE_MARGINS`), for the planner
    registry; its params are the guide fields (None: the task's own)."""
    margin = GUIDE_MARGINS.get(env.robot.name, 0.0)
    guide = None
    if margin > 0:
        guide = jnp.asarray(guide_fields(params, env.robot.footprint.inscribed_radius + margin))
    return Agent(
        params=guide,
        make_policy=functools.partial(make_policy, env),
        initial_carry=memoryless_carry,
    )


def run_episodes(
    env: PointNav, params: NavParams, episodes: jax.Array, guide: jax.Array | None = None
) -> NavMetrics:
    """Runs ``episodes`` ([E] int32 indices of ``params.episodes``) once with the oracle.

    The evaluation loop of learned policies (:func:`legnav_jax.agents.acting.evaluate`):
    all episodes step together until every one has ended (at most the robot's step
    limit, which ends any PointNav episode), each episode's reset key folded from its
    index, so an episode runs the same in any subset. Jittable with ``env`` static.

    Returns:
      NavMetrics with [E] leaves: each episode's metrics at its end.
    """
    act = make_policy(env, params, guide)
    carry = memoryless_carry(episodes.shape[0])
    return acting.evaluate(env, params, act, carry, episodes, jax.random.key(0), True)
