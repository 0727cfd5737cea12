"""Building one layout family scene: obstacles placed one by one under the families' checks.

:class:`SceneBuilder` holds the obstacle rows of one try of a generator (the outer walls
first) and admits a new row only when it keeps the invariants that
:mod:`legnav_jax.scenes.families` states (inside the scene, ``min_gap`` between obstacles
that do not touch, at most ``max_cylinders`` cylinders per window);
:func:`first_valid_layout` repeats tries until one's free space also passes (one connected
region per clearance radius, enough floor). Rows are [6] obstacle rows (x_min, y_min,
x_max, y_max, yaw, kind) of :mod:`legnav_jax.scenes.types`, m and rad. The generators of
:mod:`legnav_jax.scenes.family_generators` are written against this module.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy import ndimage

from legnav_jax.scenes import grid
from legnav_jax.scenes.layout import MAX_BOXES, Layout, LayoutConfig
from legnav_jax.scenes.types import KIND_CYLINDER, as_rows, bounds, cylinder, turned_box

MIN_EXTENT = 6.0
"""Shortest side of a family's scene, m."""
_SCATTER_TRIES = 20  # random positions tried per clutter piece
_EPS = 1e-4  # m; float32 rows: a gap this small is a touch, a gap this far short is met


@dataclasses.dataclass(frozen=True)
class FamilyConfig:
    """Settings every new family shares. Lengths in m.

    Attributes:
      extent_range: range of each side of the scene, sampled uniformly (within
        [MIN_EXTENT, grid.MAX_EXTENT]).
      wall_thickness: thickness of outer walls and partitions.
      min_gap: smallest distance between two obstacles that do not touch, so the
        narrowest passage (Spot is 0.5 m wide and 1.1 m long).
      max_cylinders: most cylinders any square of half-side ``cylinder_window`` may meet
        (the MJX backend's pillar slots).
      cylinder_window: half-side of that square (the MJX backend's ``wall_window``).
      clearance_radii: the free space inflated by each radius must be one connected
        region (A1 0.15, Aliengo 0.155, Spot 0.25 m and a margin).
      min_free_fraction: the free space of the largest radius covers at least this
        fraction of the floor.
      max_attempts: layouts tried before giving up.
    """

    extent_range: tuple[float, float] = (MIN_EXTENT, grid.MAX_EXTENT)
    wall_thickness: float = 0.1
    min_gap: float = 0.9
    max_cylinders: int = 4
    cylinder_window: float = 1.5
    clearance_radii: tuple[float, ...] = LayoutConfig().clearance_radii
    min_free_fraction: float = 0.25
    max_attempts: int = 50

    def __post_init__(self):
        lo, hi = self.extent_range
        if not MIN_EXTENT - 1e-9 <= lo <= hi <= grid.MAX_EXTENT + 1e-9:
            raise ValueError(
                f"extent_range {self.extent_range} must be increasing within "
                f"[{MIN_EXTENT}, {grid.MAX_EXTENT}] m"
            )
        if self.min_gap < 2 * max(self.clearance_radii):
            raise ValueError(
                f"min_gap {self.min_gap} m is narrower than the widest robot "
                f"(2 x {max(self.clearance_radii)} m)"
            )


def snap(v: float) -> float:
    """``v`` (m) rounded to the nearest multiple of the grid's cell size, m."""
    return round(v / grid.RESOLUTION) * grid.RESOLUTION


def _corners(row: np.ndarray) -> np.ndarray:
    """[4, 2] corners of a box row, counter-clockwise, m."""
    centre = 0.5 * (row[0:2] + row[2:4])
    hx, hy = 0.5 * (row[2:4] - row[0:2])
    c, s = np.cos(row[4]), np.sin(row[4])
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return centre + local @ np.array([[c, s], [-s, c]])


def _separated(p: np.ndarray, q: np.ndarray) -> bool:
    """Whether two convex quadrilaterals ([4, 2] corners) have a separating axis."""
    for poly in (p, q):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            normal = np.array([-edge[1], edge[0]])
            a, b = p @ normal, q @ normal
            if a.max() < b.min() or b.max() < a.min():
                return True
    return False


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between the shapes of two obstacle rows ([6] each), m; 0 when
    they touch or overlap. Exact: boxes are convex, so the nearest points of two apart
    include a corner of one."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if b[5] == KIND_CYLINDER and a[5] != KIND_CYLINDER:
        a, b = b, a  # a cylinder first
    if a[5] == KIND_CYLINDER:
        cx, cy = 0.5 * (a[0] + a[2]), 0.5 * (a[1] + a[3])
        radius = 0.5 * (a[2] - a[0])
        if b[5] == KIND_CYLINDER:
            far = np.hypot(cx - 0.5 * (b[0] + b[2]), cy - 0.5 * (b[1] + b[3]))
            return max(far - radius - 0.5 * (b[2] - b[0]), 0.0)
        return max(float(grid.shape_distance(b, np.array(cx), np.array(cy))) - radius, 0.0)
    p, q = _corners(a), _corners(b)
    if not _separated(p, q):
        return 0.0
    return float(
        min(
            grid.shape_distance(b, p[:, 0], p[:, 1]).min(),
            grid.shape_distance(a, q[:, 0], q[:, 1]).min(),
        )
    )


_CELL_X, _CELL_Y = grid.cell_centres()


def _meets(row: np.ndarray, half: float) -> np.ndarray:
    """[H, W] bool: the square of half-side ``half`` about each cell centre meets the
    disc of cylinder ``row``."""
    cx, cy, radius = 0.5 * (row[0] + row[2]), 0.5 * (row[1] + row[3]), 0.5 * (row[2] - row[0])
    dx = np.maximum(np.abs(_CELL_X - cx) - half, 0.0)
    dy = np.maximum(np.abs(_CELL_Y - cy) - half, 0.0)
    return dx * dx + dy * dy < radius * radius


class SceneBuilder:
    """The obstacles of one attempt, and the checks every new one must pass.

    Each row belongs to a group (``"outer"``, ``"core0"``, ...); a new row may touch
    rows of the groups it names and must otherwise keep ``min_gap`` from every row.
    Built with the four outer walls (group ``"outer"``).

    Attributes:
      extent: (width along x, depth along y) of the scene, m.
      config: the family's config, whose checks every row must pass.
      rows: the [6] float32 obstacle rows placed so far, in order.
      groups: the group of each row.
      keep_out: (x, y, radius) discs, m, that no later row may reach into (doorways).
      window: half-side of the square in which cylinders are counted, m.
      cylinders: [H, W] int32 count of cylinders meeting the square about each grid cell.
    """

    def __init__(self, extent: tuple[float, float], config: FamilyConfig):
        self.extent, self.config = extent, config
        self.rows: list[np.ndarray] = []
        self.groups: list[str] = []
        self.keep_out: list[tuple[float, float, float]] = []  # (x, y, radius) m
        # A slightly larger window than the backend's, so the grid of window centres
        # misses no spot where one more cylinder would break the limit.
        self.window = config.cylinder_window + grid.RESOLUTION
        self.cylinders = np.zeros(grid.GRID_SHAPE, np.int32)
        ex, ey, t = extent[0], extent[1], config.wall_thickness
        for box in ((0, 0, ex, t), (0, ey - t, ex, ey), (0, t, t, ey - t), (ex - t, t, ex, ey - t)):
            self.add(as_rows(np.asarray(box, np.float32)), "outer")

    def fits(self, row: np.ndarray, touch: Sequence[str] = ()) -> bool:
        """Whether ``row`` lies inside the scene, keeps clear of the doorways, keeps
        ``min_gap`` from every row (or touches one of a group in ``touch``) and keeps
        every window within ``max_cylinders``."""
        cfg, (ex, ey) = self.config, self.extent
        lo = bounds(row)
        if lo[0] < -_EPS or lo[1] < -_EPS or lo[2] > ex + _EPS or lo[3] > ey + _EPS:
            return False
        if any(
            grid.shape_distance(np.asarray(row, np.float64), np.array(x), np.array(y)) < r
            for x, y, r in self.keep_out
        ):
            return False
        if self.rows:
            others = bounds(np.stack(self.rows))
            box_gap = np.maximum(
                np.maximum(others[:, 0] - lo[2], lo[0] - others[:, 2]),
                np.maximum(others[:, 1] - lo[3], lo[1] - others[:, 3]),
            )
            for k in np.flatnonzero(box_gap < cfg.min_gap):
                gap = _gap(row, self.rows[k])
                if gap < cfg.min_gap - _EPS and not (gap < _EPS and self.groups[k] in touch):
                    return False
        if row[5] == KIND_CYLINDER:
            return not np.any(_meets(row, self.window) & (self.cylinders >= cfg.max_cylinders))
        return True

    def add(self, row: np.ndarray, group: str) -> None:
        """Adds the [6] ``row`` to ``group`` unchecked (outer walls, a checked batch)."""
        self.rows.append(np.asarray(row, np.float32))
        self.groups.append(group)
        if row[5] == KIND_CYLINDER:
            self.cylinders += _meets(row, self.window)

    def place(self, row: np.ndarray, group: str, touch: Sequence[str] = ()) -> bool:
        """Adds ``row`` when it fits; returns whether it did."""
        if not self.fits(row, touch):
            return False
        self.add(row, group)
        return True

    def scatter(
        self, rng: np.random.Generator, shape: Callable[[float, float], np.ndarray], group: str
    ) -> bool:
        """Places ``shape(x, y)`` at the first of ``_SCATTER_TRIES`` random points where it
        fits (free-standing); returns whether one did."""
        t = self.config.wall_thickness
        for _ in range(_SCATTER_TRIES):
            x, y = rng.uniform(t, self.extent[0] - t), rng.uniform(t, self.extent[1] - t)
            if self.place(shape(x, y), group):
                return True
        return False


def clutter_shape(
    rng: np.random.Generator,
    round_probability: float,
    radius_range: tuple[float, float],
    length_range: tuple[float, float],
    width_range: tuple[float, float],
) -> Callable[[float, float], np.ndarray]:
    """A random piece's shape as a function of its centre: a cylinder, or a box of
    random sides turned by a random yaw.

    Args:
      rng: draws the kind, the sizes and the yaw (in this order).
      round_probability: chance of a cylinder.
      radius_range: radius range of a cylinder, m.
      length_range: range of a box's side along its yaw, m.
      width_range: range of its other side, m.

    Returns:
      ``shape(x, y)``: the [6] row of the piece centred at (x, y), m.
    """
    if rng.random() < round_probability:
        radius = rng.uniform(*radius_range)
        return lambda x, y: cylinder(x, y, radius)
    hx, hy = 0.5 * rng.uniform(*length_range), 0.5 * rng.uniform(*width_range)
    yaw = rng.uniform(0.0, np.pi)
    return lambda x, y: turned_box(x, y, hx, hy, yaw)


def _free_ok(rows: np.ndarray, extent: tuple[float, float], config: FamilyConfig) -> bool:
    """Whether the free space of every clearance radius is one 4-connected region and
    that of the largest covers ``min_free_fraction`` of the floor."""
    ex, ey = extent
    margin = max(config.clearance_radii) + 2 * grid.RESOLUTION
    clear = np.minimum(np.minimum(_CELL_X, ex - _CELL_X), np.minimum(_CELL_Y, ey - _CELL_Y))
    res, (h, w) = grid.RESOLUTION, grid.GRID_SHAPE
    for row, box in zip(rows.astype(np.float64), bounds(rows), strict=True):
        i0, j0 = max(int((box[1] - margin) / res), 0), max(int((box[0] - margin) / res), 0)
        i1, j1 = min(int((box[3] + margin) / res) + 2, h), min(int((box[2] + margin) / res) + 2, w)
        if i0 < i1 and j0 < j1:
            win = (slice(i0, i1), slice(j0, j1))
            clear[win] = np.minimum(
                clear[win], grid.shape_distance(row, _CELL_X[win], _CELL_Y[win])
            )
    for r in config.clearance_radii:
        _, count = ndimage.label(clear >= r)
        if count != 1:
            return False
    area = np.count_nonzero(clear >= max(config.clearance_radii)) * res * res
    return area >= config.min_free_fraction * ex * ey


def draw_extent(rng: np.random.Generator, config: FamilyConfig) -> tuple[float, float]:
    """(width along x, depth along y) of a scene, m: each drawn from
    ``config.extent_range`` and snapped to the grid within it."""
    lo, hi = config.extent_range
    return tuple(min(max(snap(rng.uniform(lo, hi)), lo), hi) for _ in range(2))


def first_valid_layout(
    name: str, attempt: Callable[[np.random.Generator, Any], SceneBuilder | None], seed: int, config
) -> Layout:
    """The first of ``config.max_attempts`` tries of ``attempt`` that passes every check.

    Args:
      name: the family's name, for the error.
      attempt: ``attempt(rng, config)``: one try, or None when it failed while building;
        every try draws on from one generator seeded by ``seed``.
      seed: the layout's seed, >= 0.
      config: the family's config (a :class:`FamilyConfig`).

    Returns:
      The layout: [n, 6] float32 rows, n <= MAX_BOXES, and the try's extent, m.

    Raises:
      ValueError: a negative seed, or no try passed in ``config.max_attempts``.
    """
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng(int(seed))
    for _ in range(config.max_attempts):
        scene = attempt(rng, config)
        if scene is None or len(scene.rows) > MAX_BOXES:
            continue
        rows = np.stack(scene.rows)
        if _free_ok(rows, scene.extent, config):
            return Layout(rows, scene.extent, int(seed))
    raise ValueError(
        f"family {name!r}: no valid layout for seed {seed} in {config.max_attempts} "
        "attempts; raise max_attempts or loosen the config (fewer obstacles, lower "
        "min_free_fraction)"
    )
