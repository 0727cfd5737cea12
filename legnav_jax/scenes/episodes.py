"""PointNav episode sampling in the style of Habitat's episode generator.

For one layout and one robot: goals are drawn on the largest connected region of the
free space inflated by the robot's inscribed radius, where the robot's rectangle, grown
by ``clearance``, fits at yaw 0 or 90 deg; starts are drawn on the same region with a
random yaw and kept when

- the robot's rectangle at the start pose, grown by ``clearance`` on every side, overlaps
  no box (exact, ``footprint_overlaps``), so no episode starts pressed against furniture,
- the goal is reachable and the start's geodesic distance lies in
  ``[min_geodesic, max_geodesic(robot)]``, where the maximum is what the robot covers in
  half its step limit at full speed, capped at ``max_geodesic``,
- Habitat's ratio filter: a start whose geodesic / Euclidean ratio is below
  ``ratio_threshold`` (a nearly straight path) is rejected with probability
  ``ratio_reject_probability``.

Geodesic distances of starts are :func:`geodesic.lookup` of the goal's field, the same
function the environment uses, evaluated on the CPU so episodes do not depend on the
accelerator. Sampling is deterministic from the seed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from collections.abc import Sequence

import jax
import numpy as np
from scipy import ndimage

from legnav_jax.robots import Footprint, Robot
from legnav_jax.scenes import geodesic, grid
from legnav_jax.scenes.geometry import footprint_overlaps
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import UNREACHABLE


@dataclasses.dataclass(frozen=True)
class EpisodeConfig:
    """Episode filters (Habitat's PointNav generator) and sampling effort.

    Attributes:
      min_geodesic: shortest start-to-goal geodesic distance, m.
      max_geodesic: longest start-to-goal geodesic distance, m.
      step_budget_fraction: the longest distance is also at most this fraction of
        ``max_steps * max_linear_velocity`` (what the robot covers at full speed).
      ratio_threshold: geodesic / Euclidean ratio below which a start is "too easy".
      ratio_reject_probability: chance that a too-easy start is rejected.
      clearance: room the robot's rectangle must leave to every box at the start pose
        and at the goal, m (no start or goal wedged between furniture and a wall).
      candidates: starts drawn per round for one goal.
      max_rounds: rounds of candidates before a goal is replaced.
      max_goal_draws: goals drawn per requested goal before giving up.
    """

    min_geodesic: float = 1.0
    max_geodesic: float = 15.0
    step_budget_fraction: float = 0.5
    ratio_threshold: float = 1.1
    ratio_reject_probability: float = 0.95
    clearance: float = 0.1
    candidates: int = 256
    max_rounds: int = 20
    max_goal_draws: int = 20


def max_geodesic(robot: Robot, config: EpisodeConfig = EpisodeConfig()) -> float:
    """Longest start geodesic distance for ``robot``, m."""
    budget = config.step_budget_fraction * robot.nav.max_steps * robot.nav.max_linear_velocity
    return min(config.max_geodesic, budget)


@dataclasses.dataclass(frozen=True, eq=False)
class SceneEpisodes:
    """Episodes of one scene, grouped by goal so one field serves several episodes.

    Attributes:
      goals: [G, 2] float32 goal positions, m.
      fields: [G, H, W] float32 geodesic field of each goal, m.
      goal_index: [E] int32, each episode's goal (row of ``goals``).
      start: [E, 3] float32 start poses (x, y, yaw); m, m, rad.
      start_geodesic: [E] float32 geodesic distance from start to goal, m.
    """

    goals: np.ndarray
    fields: np.ndarray
    goal_index: np.ndarray
    start: np.ndarray
    start_geodesic: np.ndarray


@functools.partial(jax.jit, static_argnames=("footprint", "resolution"))
def _start_checks(field, boxes, starts, footprint: Footprint, resolution: float):
    """Geodesic distance ([K]) and footprint overlap ([K] bool) of candidate starts."""
    dist = jax.vmap(geodesic.lookup, (None, None, 0))(field, resolution, starts[:, :2])
    hit = jax.vmap(footprint_overlaps, (None, 0, None))(boxes, starts, footprint)
    return dist, hit


def _grown(footprint: Footprint, margin: float) -> Footprint:
    """The footprint grown by ``margin`` on every side."""
    if margin < 0:
        raise ValueError(f"EpisodeConfig.clearance must be >= 0 m, got {margin}")
    return Footprint(length=footprint.length + 2 * margin, width=footprint.width + 2 * margin)


def _largest_region(free: np.ndarray) -> np.ndarray:
    """[H, W] bool mask of the largest 4-connected free region."""
    labels, count = ndimage.label(free)
    if count == 0:
        raise ValueError("the inflated map has no free cell: the robot fits nowhere")
    sizes = np.bincount(labels.ravel())[1:]
    return labels == 1 + int(np.argmax(sizes))


def _draw_points(rng: np.random.Generator, cells: np.ndarray, n: int) -> np.ndarray:
    """[n, 2] points uniformly inside randomly chosen cells ([C, 2] (row, col))."""
    pick = cells[rng.integers(0, len(cells), n)]
    jitter = rng.uniform(0.0, 1.0, (n, 2))
    return ((pick[:, ::-1] + jitter) * grid.RESOLUTION).astype(np.float32)


def _on_cpu(fn, *args, **kwargs):
    """Runs ``fn`` on the CPU when the CPU backend is enabled (the same episodes on every
    machine), else on the default device; returns host arrays."""
    try:
        device = jax.devices("cpu")[0]
    except RuntimeError:
        device = None
    with contextlib.nullcontext() if device is None else jax.default_device(device):
        return jax.device_get(fn(*args, **kwargs))


def _draw_goals(rng, cells, boxes, footprint, n: int) -> np.ndarray:
    """[n, 2] goals where the robot can stand at yaw 0 or 90 deg."""
    goals: list[np.ndarray] = []
    zeros = np.zeros((grid.GRID_SHAPE[0], grid.GRID_SHAPE[1]), np.float32)
    for _ in range(100):
        pts = _draw_points(rng, cells, 4 * n)
        stand = np.zeros(len(pts), bool)
        for yaw in (0.0, 0.5 * np.pi):
            poses = np.concatenate([pts, np.full((len(pts), 1), yaw, np.float32)], axis=1)
            _, hit = _on_cpu(_start_checks, zeros, boxes, poses, footprint, grid.RESOLUTION)
            stand |= ~hit
        goals.extend(pts[stand])
        if len(goals) >= n:
            return np.asarray(goals[:n], np.float32)
    raise RuntimeError("found no goal where the robot can stand; is the scene too cramped?")


def _draw_starts(rng, cells, boxes, field, goal, robot, body, count, config) -> np.ndarray | None:
    """[count, 4] accepted (x, y, yaw, geodesic) starts for one goal, or None; ``body`` is
    the footprint that must fit at the start."""
    lo, hi = config.min_geodesic, max_geodesic(robot, config)
    accepted: list[np.ndarray] = []
    for _ in range(config.max_rounds):
        pts = _draw_points(rng, cells, config.candidates)
        yaw = rng.uniform(-np.pi, np.pi, (config.candidates, 1)).astype(np.float32)
        starts = np.concatenate([pts, yaw], axis=1)
        dist, hit = _on_cpu(_start_checks, field, boxes, starts, body, grid.RESOLUTION)
        euclid = np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1])
        easy = dist < config.ratio_threshold * euclid
        keep_easy = rng.uniform(size=config.candidates) >= config.ratio_reject_probability
        ok = (~hit) & (dist >= lo) & (dist <= hi) & (dist < 0.5 * UNREACHABLE)
        ok &= ~easy | keep_easy
        accepted.extend(np.concatenate([starts, dist[:, None]], axis=1)[ok])
        if len(accepted) >= count:
            return np.asarray(accepted[:count], np.float32)
    return None


def sample_episodes(
    layout: Layout,
    robot: Robot,
    num_goals: int,
    starts_per_goal: int,
    seed: int | Sequence[int],
    config: EpisodeConfig = EpisodeConfig(),
) -> SceneEpisodes:
    """Samples ``num_goals * starts_per_goal`` PointNav episodes in one scene.

    Args:
      layout: the scene.
      robot: the robot (footprint, inflation radius, speed and step limits).
      num_goals: distinct goals, each with its own geodesic field.
      starts_per_goal: episodes per goal.
      seed: seed of ``np.random.default_rng`` (an int or a sequence of ints).
      config: episode filters.

    Returns:
      The episodes, ordered goal by goal, and the goals' fields (cached on disk).

    Raises:
      ValueError: non-positive counts, or no free space for the robot.
      RuntimeError: no goal admits enough starts (the scene is too small for the filters).
    """
    if num_goals < 1 or starts_per_goal < 1:
        raise ValueError(
            f"num_goals and starts_per_goal must be >= 1, got {num_goals}, {starts_per_goal}"
        )
    rng = np.random.default_rng(seed)
    radius = robot.footprint.inscribed_radius
    free = grid.inflated_free(layout.boxes, layout.extent, radius)
    cells = np.argwhere(_largest_region(free))
    boxes = layout.padded(MAX_BOXES)
    body = _grown(robot.footprint, config.clearance)
    goals = _draw_goals(rng, cells, boxes, body, num_goals)
    fields = geodesic.cached_distance_fields(layout.boxes, layout.extent, radius, goals)
    starts = []
    for g in range(num_goals):
        found = None
        for _ in range(config.max_goal_draws):
            found = _draw_starts(
                rng, cells, boxes, fields[g], goals[g], robot, body, starts_per_goal, config
            )
            if found is not None:
                break
            goals[g] = _draw_goals(rng, cells, boxes, body, 1)[0]
            fields[g] = geodesic.cached_distance_fields(
                layout.boxes, layout.extent, radius, goals[g : g + 1]
            )[0]
        if found is None:
            raise RuntimeError(
                f"scene {layout.seed}: no goal with {starts_per_goal} valid starts after "
                f"{config.max_goal_draws} goals; relax EpisodeConfig or use a larger scene"
            )
        starts.append(found)
    rows = np.concatenate(starts, axis=0)
    return SceneEpisodes(
        goals=goals,
        fields=fields,
        goal_index=np.repeat(np.arange(num_goals, dtype=np.int32), starts_per_goal),
        start=rows[:, :3].copy(),
        start_geodesic=rows[:, 3].copy(),
    )
