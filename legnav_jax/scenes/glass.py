"""Glass panes: obstacles the robot collides with and the depth camera cannot see.

Seed 001 motivates the collision detector with obstacles that vision misses. A glass pane
here is a thin box across an episode's shortest path, ``distance`` m from the start along
it: every simulator collides with it (the kinematic footprint, the MJX box geoms) and the
geodesic field and SPL count it, but :meth:`SceneBank.seen_boxes` leaves it out of the
depth image, so a planner that maps from depth walks into it unless something else (the
safety advisor's collision detector) puts it on the map.

:func:`add_glass_panes` gives each episode its own scene (its scene's boxes plus its
pane) and its own geodesic field on that scene. The pane lies across the path's local
direction, axis-aligned like every box: across x where the path runs mostly along x, and
across y otherwise. An episode whose pane would cover its start or goal, leave its goal
unreachable or exceed the box budget keeps its scene without a pane (``has_pane``
False), so the episodes stay solvable.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from legnav_jax.robots import Robot
from legnav_jax.scenes import geodesic, grid
from legnav_jax.scenes.types import (
    UNREACHABLE,
    EpisodeSet,
    SceneBank,
    as_rows,
    compact,
    is_padding,
)


@dataclasses.dataclass(frozen=True)
class GlassConfig:
    """Where and how large the panes are. Lengths in m.

    Attributes:
      distance: how far along the shortest path from the start the pane stands.
      width: the pane's length across the path.
      thickness: its thickness along the path.
      clearance: the least distance from the pane to the start or the goal, beyond the
        robot's circumradius.
    """

    distance: float = 1.0
    width: float = 1.0
    thickness: float = 0.02
    clearance: float = 0.1

    def __post_init__(self):
        for name in ("distance", "width", "thickness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"GlassConfig {name} must be > 0 m, got {getattr(self, name)}")
        if self.clearance < 0:
            raise ValueError(f"GlassConfig clearance must be >= 0 m, got {self.clearance}")


def path_point(field: np.ndarray, start_xy: np.ndarray, distance: float, resolution: float):
    """The point ``distance`` m along the steepest descent of ``field`` from ``start_xy``
    and the path's direction there.

    Args:
      field: [H, W] geodesic field to the goal, m.
      start_xy: [2] start, m.
      distance: metres of path to walk.
      resolution: cell size, m.

    Returns:
      (xy [2], direction [2] unit) of the cell reached, or None when the path ends (the
      goal, or a cell with no lower neighbour) first.
    """
    rows, cols = field.shape
    cell = np.asarray(grid.point_to_cell(np.asarray(start_xy)[None], resolution)[0])
    start_value = field[cell[0], cell[1]]
    if start_value >= UNREACHABLE:
        return None
    trail = [cell]
    while start_value - field[cell[0], cell[1]] < distance:
        best, best_value = None, field[cell[0], cell[1]]
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                i, j = cell[0] + di, cell[1] + dj
                if (di or dj) and 0 <= i < rows and 0 <= j < cols and field[i, j] < best_value:
                    best, best_value = np.array([i, j]), field[i, j]
        if best is None or best_value <= 0.0:
            return None
        cell = best
        trail.append(cell)
    back = trail[max(0, len(trail) - 6)]
    step = (cell - back)[::-1].astype(np.float64)  # (row, col) -> (x, y)
    norm = np.linalg.norm(step)
    if norm == 0:
        return None
    xy = (cell[::-1] + 0.5) * resolution
    return xy, step / norm


def pane_box(centre: np.ndarray, direction: np.ndarray, config: GlassConfig) -> np.ndarray:
    """[6] the obstacle row of the pane across ``direction`` at ``centre``: an axis-aligned
    box, thin along the direction's larger axis."""
    half_t, half_w = config.thickness / 2, config.width / 2
    if abs(direction[0]) >= abs(direction[1]):
        hx, hy = half_t, half_w
    else:
        hx, hy = half_w, half_t
    x, y = centre
    return as_rows(np.array([x - hx, y - hy, x + hx, y + hy], np.float32))


def _clear_of(box: np.ndarray, xy: np.ndarray, radius: float) -> bool:
    gx = max(box[0] - xy[0], xy[0] - box[2], 0.0)
    gy = max(box[1] - xy[1], xy[1] - box[3], 0.0)
    return float(np.hypot(gx, gy)) > radius


def add_glass_panes(
    bank: SceneBank, episodes: EpisodeSet, robot: Robot, config: GlassConfig = GlassConfig()
) -> tuple[SceneBank, EpisodeSet, np.ndarray]:
    """Every episode in its own scene with a glass pane across its path.

    Args:
      bank: the scenes.
      episodes: their episodes [E].
      robot: the robot (its footprint inflates the map, as the episodes' fields do).
      config: the panes' placement and size.

    Returns:
      (bank, episodes, has_pane): a bank of E scenes (scene e is episode e's) with E
      fields and ``transparent`` marking the panes; the episodes pointing at them, with
      start geodesics on the new fields; [E] bool, which episodes got a pane.
    """
    boxes = as_rows(np.asarray(bank.boxes))
    extent = np.asarray(bank.extent)
    fields = np.asarray(bank.geodesic)
    seen = None if bank.transparent is None else np.asarray(bank.transparent)
    scene = np.asarray(episodes.scene)
    field = np.asarray(episodes.field)
    start = np.asarray(episodes.start)
    goal = np.asarray(episodes.goal)
    start_geo = np.asarray(episodes.start_geodesic).copy()
    radius = robot.footprint.inscribed_radius
    keep_out = robot.footprint.circumscribed_radius + config.clearance
    res = bank.resolution
    num = scene.shape[0]
    new_boxes = boxes[scene].copy()
    transparent = np.zeros(new_boxes.shape[:2], bool) if seen is None else seen[scene].copy()
    new_fields = fields[field].copy()
    has_pane = np.zeros(num, bool)
    for e in range(num):
        real = ~is_padding(new_boxes[e])
        if real.all():  # no slot left for the pane
            continue
        found = path_point(fields[field[e]], start[e, :2], config.distance, res)
        if found is None:
            continue
        pane = pane_box(*found, config)
        if not (_clear_of(pane, start[e, :2], keep_out) and _clear_of(pane, goal[e], keep_out)):
            continue
        with_pane = np.concatenate([new_boxes[e][real], pane[None]])
        ext = (float(extent[scene[e], 0]), float(extent[scene[e], 1]))
        f = geodesic.cached_distance_fields(with_pane, ext, radius, goal[e][None], res)[0]
        geo = float(geodesic.lookup(jnp.asarray(f), res, jnp.asarray(start[e, :2])))
        if not geo < UNREACHABLE / 2:
            continue
        slot = int(np.argmin(real))  # the first padding row
        new_boxes[e, slot] = pane
        transparent[e, slot] = True
        new_fields[e] = f
        start_geo[e] = geo
        has_pane[e] = True
    out_bank = SceneBank(
        boxes=jnp.asarray(compact(new_boxes)),
        extent=jnp.asarray(extent[scene]),
        geodesic=jnp.asarray(new_fields),
        field_scene=jnp.arange(num, dtype=jnp.int32),
        resolution=res,
        transparent=jnp.asarray(transparent),
    )
    out_episodes = EpisodeSet(
        scene=jnp.arange(num, dtype=jnp.int32),
        field=jnp.arange(num, dtype=jnp.int32),
        start=jnp.asarray(start),
        goal=jnp.asarray(goal),
        start_geodesic=jnp.asarray(start_geo, jnp.float32),
    )
    return out_bank, out_episodes, has_pane
