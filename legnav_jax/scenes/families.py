"""Layout families: scene generators that differ in topology and obstacle shape.

A policy trained on one kind of scene learns that kind's shortcuts (Manhattan rooms, one
doorway per wall), so training samples a mixture of families, each a function
``generate(seed, config) -> Layout`` registered in :data:`FAMILIES`:

- ``rooms``: :func:`legnav_jax.scenes.layout.generate` (rooms by recursive splitting).
- ``pillars``: an open hall, rectangular, L- or U-shaped (a solid block fills the cut-out),
  with a grid of round columns and scattered round and turned clutter.
- ``angled``: a hall cut by straight partition walls at oblique angles (turned thin
  boxes, each with one or two doorways) and furnished with turned boxes and round tables.
- ``maze``: a perfect grid maze (a random spanning tree of cells, depth first): corridors
  at least 1.1 m wide, many dead ends, winding geodesic paths.
- ``aisles``: a warehouse: rows of shelves with cross aisles, the whole shelf grid turned
  by a random yaw inside the hall.
- ``loop``: a ring corridor around one or two solid cores (a cylinder, a turned box, a
  star of turned squares or a turned stadium), narrowed by wall stubs and clutter, so
  every goal has two ways round.

Every layout of the new families has the outer walls as four boxes (as ``layout.generate``
does), at most ``MAX_BOXES`` rows inside ``[0, extent]`` and sides in
``extent_range`` (within [6, 12.8] m), and, checked while it is built:

- two obstacles either touch (wall joints, a block against a wall) or stand at least
  ``min_gap`` apart, so every passage between them is at least that wide;
- no square of half-side ``cylinder_window`` (the MJX backend's 1.5 m window) meets more
  than ``max_cylinders`` (its 4 pillar slots) cylinders;
- the free space inflated by each of ``clearance_radii`` is one connected region, and the
  one of the largest radius covers at least ``min_free_fraction`` of the floor.

A try that fails draws again from the same generator, so a layout is deterministic from
its seed; ``max_attempts`` failed tries raise ValueError.

Seeds: family ``f`` (with ``FAMILIES[f].seed_offset``, index times
:data:`FAMILY_SEED_STRIDE`) gives scene ``k`` of split ``s`` seed ``seed_offset +
SPLIT_FIRST_SEEDS[s] + k`` (:func:`family_seed`), so no two families or splits share a
seed; ``rooms`` has offset 0, so its splits are the shipped ones
(``legnav_jax.scenes.dataset.SPLITS``). :func:`mixture` picks the family round-robin:
scene ``k`` of a split's mixture of ``F`` families is family ``k % F``'s scene ``k // F``
of that split.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy import ndimage

from legnav_jax.scenes import grid, layout
from legnav_jax.scenes import workers as workers_lib
from legnav_jax.scenes.layout import MAX_BOXES, Layout, LayoutConfig
from legnav_jax.scenes.types import KIND_CYLINDER, as_rows, bounds, cylinder, turned_box

MIN_EXTENT = 6.0
"""Shortest side of a family's scene, m."""
FAMILY_SEED_STRIDE = 10_000_000
"""Seeds per family: family ``i`` owns ``[i * stride, (i + 1) * stride)``."""
SPLIT_FIRST_SEEDS = {"train": 0, "val": 1_000_000, "test": 2_000_000}
"""First seed of each split within a family (``dataset.SPLITS``' ``first_seed``)."""
SPLIT_SIZE = 1_000_000
"""Most scenes of one split of one family."""
CORE_SHAPES = ("round", "box", "star", "stadium")
"""Shapes of a ``loop`` core."""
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


@dataclasses.dataclass(frozen=True)
class PillarsConfig(FamilyConfig):
    """An open hall with round columns. Lengths in m.

    Attributes:
      shape_probabilities: chances of a rectangular, an L- and a U-shaped hall.
      cutout_fraction_range: an L's or U's cut-out side as a fraction of the hall's side.
      column_radius_range: radius of the columns (one per layout).
      column_spacing_range: spacing of the column grid along each axis (at least
        ``cylinder_window + max radius`` keeps 4 per window).
      column_keep_probability: chance that each grid column is built.
      clutter_range: (fewest, most) clutter pieces tried.
      clutter_radius_range: radius of round clutter (bins, plant pots).
      clutter_size_range: side range of turned box clutter (crates, benches).
      round_clutter_probability: chance that a clutter piece is round.
    """

    shape_probabilities: tuple[float, float, float] = (0.3, 0.35, 0.35)
    cutout_fraction_range: tuple[float, float] = (0.3, 0.5)
    column_radius_range: tuple[float, float] = (0.15, 0.35)
    column_spacing_range: tuple[float, float] = (2.0, 3.2)
    column_keep_probability: float = 0.85
    clutter_range: tuple[int, int] = (3, 10)
    clutter_radius_range: tuple[float, float] = (0.15, 0.3)
    clutter_size_range: tuple[float, float] = (0.3, 1.0)
    round_clutter_probability: float = 0.5


@dataclasses.dataclass(frozen=True)
class AngledConfig(FamilyConfig):
    """Oblique partitions and turned furniture. Lengths in m, angles in rad.

    Attributes:
      partition_range: (fewest, most) partition walls tried; at least one is built.
      min_axis_angle: a partition keeps at least this angle from both axes.
      doors_range: (fewest, most) doorways per partition.
      door_width_range: doorway width.
      door_margin: a doorway keeps this far (along its wall) from the wall's ends.
      door_clearance: a doorway's centre keeps this far from every other obstacle.
      furniture_range: (fewest, most) furniture pieces tried.
      furniture_length_range: long side of a turned box (sofas, tables, desks).
      furniture_width_range: short side of a turned box.
      round_table_probability: chance that a piece is a round table.
      round_table_radius_range: its radius.
    """

    partition_range: tuple[int, int] = (1, 3)
    min_axis_angle: float = math.radians(20.0)
    doors_range: tuple[int, int] = (1, 2)
    door_width_range: tuple[float, float] = (0.9, 1.2)
    door_margin: float = 1.0
    door_clearance: float = 1.0
    furniture_range: tuple[int, int] = (3, 9)
    furniture_length_range: tuple[float, float] = (0.6, 1.8)
    furniture_width_range: tuple[float, float] = (0.4, 0.9)
    round_table_probability: float = 0.2
    round_table_radius_range: tuple[float, float] = (0.3, 0.5)


@dataclasses.dataclass(frozen=True)
class MazeConfig(FamilyConfig):
    """A perfect grid maze. Lengths in m.

    Attributes:
      cell_range: pitch of the maze's cells (a corridor is the pitch less one wall
        thickness wide); walls merged collinear must fit ``MAX_BOXES``, which small
        pitches in large scenes exceed.
    """

    cell_range: tuple[float, float] = (1.2, 1.8)


@dataclasses.dataclass(frozen=True)
class AislesConfig(FamilyConfig):
    """A warehouse of shelf rows. Lengths in m, angles in rad.

    Attributes:
      shelf_depth_range: depth of a shelf (across its row).
      shelf_length_range: length of a shelf (along its row).
      aisle_width_range: width of the aisles between rows.
      cross_aisle_width_range: width of the cross aisles between shelves of a row.
      perimeter_gap: shelves keep this far from the outer walls (a ring aisle).
      axis_aligned_probability: chance that the grid is not turned.
      shelf_drop_probability: chance that a shelf is left out (an opening).
      min_shelf_length: a shelf cut back at the ring aisle shorter than this is left out.
      min_shelves: fewer shelves than this fail the try.
    """

    shelf_depth_range: tuple[float, float] = (0.6, 1.0)
    shelf_length_range: tuple[float, float] = (2.5, 5.0)
    aisle_width_range: tuple[float, float] = (1.0, 1.3)
    cross_aisle_width_range: tuple[float, float] = (1.2, 1.6)
    perimeter_gap: float = 1.0
    axis_aligned_probability: float = 0.25
    shelf_drop_probability: float = 0.1
    min_shelf_length: float = 1.0
    min_shelves: int = 4


@dataclasses.dataclass(frozen=True)
class LoopConfig(FamilyConfig):
    """A ring corridor around solid cores. Lengths in m.

    Attributes:
      corridor_width_range: width of the ring between the cores and the outer walls (and
        between two cores).
      core_shapes: shapes a core is drawn from: "round" (a cylinder), "box" (a turned
        rectangle), "star" (2 or 3 turned squares about one centre), "stadium" (a turned
        box capped by two cylinders).
      two_core_aspect: a hall at least this elongated gets two cores (two loops) ...
      two_core_probability: ... with this chance.
      stub_range: (fewest, most) wall stubs tried from the outer walls into the ring.
      stub_length_range: length of a stub.
      clutter_range: (fewest, most) clutter pieces tried in the ring.
      clutter_size_range: side of a turned box, or diameter of a round piece.
    """

    corridor_width_range: tuple[float, float] = (1.2, 2.4)
    core_shapes: tuple[str, ...] = CORE_SHAPES
    two_core_aspect: float = 1.4
    two_core_probability: float = 0.7
    stub_range: tuple[int, int] = (1, 4)
    stub_length_range: tuple[float, float] = (0.4, 1.5)
    clutter_range: tuple[int, int] = (1, 5)
    clutter_size_range: tuple[float, float] = (0.3, 0.8)

    def __post_init__(self):
        super().__post_init__()
        unknown = set(self.core_shapes) - set(CORE_SHAPES)
        if unknown or not self.core_shapes:
            raise ValueError(
                f"core_shapes {self.core_shapes} must be a non-empty choice of {CORE_SHAPES}"
            )


def _snap(v: float) -> float:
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


class _Scene:
    """The obstacles of one attempt, and the checks every new one must pass.

    Each row belongs to a group (``"outer"``, ``"core0"``, ...); a new row may touch
    rows of the groups it names and must otherwise keep ``min_gap`` from every row.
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


def _clutter(
    rng: np.random.Generator,
    round_probability: float,
    radius_range: tuple[float, float],
    length_range: tuple[float, float],
    width_range: tuple[float, float],
) -> Callable[[float, float], np.ndarray]:
    """A random piece's shape as a function of its centre: a cylinder, or a box of
    random sides turned by a random yaw."""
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


def _extent(rng: np.random.Generator, config: FamilyConfig) -> tuple[float, float]:
    lo, hi = config.extent_range
    return tuple(min(max(_snap(rng.uniform(lo, hi)), lo), hi) for _ in range(2))


def _retry(
    name: str, attempt: Callable[[np.random.Generator, Any], _Scene | None], seed: int, config
) -> Layout:
    """The first of ``config.max_attempts`` tries of ``attempt`` that passes every check."""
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


def _row_of_columns(rng: np.random.Generator, lo: float, hi: float, spacing: float) -> np.ndarray:
    """Positions ``spacing`` apart in [lo, hi], as many as fit, shifted by a random part
    of the slack."""
    if hi < lo:
        return np.zeros(0)
    count = int((hi - lo) // spacing) + 1
    return lo + rng.uniform(0.0, hi - lo - (count - 1) * spacing) + spacing * np.arange(count)


def _pillars_try(rng: np.random.Generator, cfg: PillarsConfig) -> _Scene:
    scene = _Scene(_extent(rng, cfg), cfg)
    ex, ey = scene.extent
    shape = rng.choice(3, p=np.asarray(cfg.shape_probabilities) / sum(cfg.shape_probabilities))
    fx, fy = (_snap(rng.uniform(*cfg.cutout_fraction_range) * e) for e in (ex, ey))
    if shape == 1:  # L: a block fills one corner
        x0 = 0.0 if rng.random() < 0.5 else ex - fx
        y0 = 0.0 if rng.random() < 0.5 else ey - fy
        scene.place(as_rows(np.array([x0, y0, x0 + fx, y0 + fy], np.float32)), "block", ("outer",))
    elif shape == 2:  # U: a block fills the middle part of one side
        side = int(rng.integers(4))
        along, depth = (ex, fy) if side < 2 else (ey, fx)
        length = _snap(rng.uniform(*cfg.cutout_fraction_range) * along)
        s0 = _snap((along - length) * rng.uniform(0.35, 0.65))
        lo = 0.0 if side % 2 == 0 else (ey if side < 2 else ex) - depth
        box = (s0, lo, s0 + length, lo + depth) if side < 2 else (lo, s0, lo + depth, s0 + length)
        scene.place(as_rows(np.array(box, np.float32)), "block", ("outer",))
    radius = _snap(rng.uniform(*cfg.column_radius_range))
    sx, sy = (_snap(rng.uniform(*cfg.column_spacing_range)) for _ in range(2))
    margin = cfg.wall_thickness + cfg.min_gap + radius + grid.RESOLUTION
    for x in _row_of_columns(rng, margin, ex - margin, sx):
        for y in _row_of_columns(rng, margin, ey - margin, sy):
            if rng.random() < cfg.column_keep_probability:
                scene.place(cylinder(_snap(x), _snap(y), radius), "column")
    size = cfg.clutter_size_range
    for _ in range(rng.integers(cfg.clutter_range[0], cfg.clutter_range[1] + 1)):
        shape = _clutter(rng, cfg.round_clutter_probability, cfg.clutter_radius_range, size, size)
        scene.scatter(rng, shape, "clutter")
    return scene


def _clip(
    p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[float, float] | None:
    """(t0, t1): the part ``p + t d`` (t0 <= t <= t1) of a line inside the rectangle
    [lo, hi] (Liang-Barsky); None when it misses."""
    t0, t1 = -np.inf, np.inf
    for k in range(2):
        if abs(d[k]) < 1e-12:
            if not lo[k] <= p[k] <= hi[k]:
                return None
            continue
        a, b = (lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return (float(t0), float(t1)) if t1 > t0 else None


def _partition(scene: _Scene, rng: np.random.Generator, cfg: AngledConfig, group: str) -> bool:
    """Tries one oblique wall from outer wall to outer wall with doorways; returns
    whether it was built."""
    ex, ey, t = scene.extent[0], scene.extent[1], cfg.wall_thickness
    yaw = rng.uniform(cfg.min_axis_angle, 0.5 * np.pi - cfg.min_axis_angle)
    yaw += 0.5 * np.pi * rng.integers(2)
    d = np.array([np.cos(yaw), np.sin(yaw)])
    # Ends on the outer walls' mid-lines: the end faces lie inside the walls.
    p = rng.uniform([t, t], [ex - t, ey - t])
    clipped = _clip(p, d, np.array([0.5 * t, 0.5 * t]), np.array([ex - 0.5 * t, ey - 0.5 * t]))
    if clipped is None:
        return False
    start, length = p + clipped[0] * d, clipped[1] - clipped[0]
    doors = int(rng.integers(cfg.doors_range[0], cfg.doors_range[1] + 1))
    widths = rng.uniform(*cfg.door_width_range, size=doors)
    room = length - 2 * cfg.door_margin - widths.sum() - (doors - 1) * cfg.min_gap
    if room < 0:
        return False
    # Door starts: sorted slack split, each door at least min_gap after the last.
    slack = np.sort(rng.uniform(0.0, room, size=doors))
    edges, pos = [0.0], cfg.door_margin
    for k in range(doors):
        s = pos + slack[k] - (slack[k - 1] if k else 0.0)
        edges += [s, s + widths[k]]
        pos = s + widths[k] + cfg.min_gap
    edges.append(length)
    pieces = [
        turned_box(*(start + 0.5 * (a + b) * d), 0.5 * (b - a), 0.5 * t, yaw)
        for a, b in zip(edges[0::2], edges[1::2], strict=True)
    ]
    centres = [start + 0.5 * (a + b) * d for a, b in zip(edges[1:-1:2], edges[2:-1:2], strict=True)]
    rows = np.stack(scene.rows).astype(np.float64)
    for c in centres:
        if (
            min(grid.shape_distance(r, np.array(c[0]), np.array(c[1])) for r in rows)
            < cfg.door_clearance
        ):
            return False
    if not all(scene.fits(p, ("outer",)) for p in pieces):
        return False
    for p in pieces:
        scene.add(p, group)
    scene.keep_out += [(float(c[0]), float(c[1]), cfg.door_clearance) for c in centres]
    return True


def _angled_try(rng: np.random.Generator, cfg: AngledConfig) -> _Scene | None:
    scene = _Scene(_extent(rng, cfg), cfg)
    built = 0
    for k in range(rng.integers(cfg.partition_range[0], cfg.partition_range[1] + 1)):
        built += any(_partition(scene, rng, cfg, f"partition{k}") for _ in range(10))
    if built == 0:
        return None
    for _ in range(rng.integers(cfg.furniture_range[0], cfg.furniture_range[1] + 1)):
        shape = _clutter(
            rng,
            cfg.round_table_probability,
            cfg.round_table_radius_range,
            cfg.furniture_length_range,
            cfg.furniture_width_range,
        )
        scene.scatter(rng, shape, "furniture")
    return scene


def _maze_try(rng: np.random.Generator, cfg: MazeConfig) -> _Scene | None:
    t = cfg.wall_thickness
    cell = _snap(rng.uniform(*cfg.cell_range))
    lo, hi = cfg.extent_range
    counts = []
    for _ in range(2):
        fewest, most = math.ceil((lo - t) / cell - 1e-9), math.floor((hi - t) / cell + 1e-9)
        if most < max(fewest, 2):
            return None
        counts.append(int(rng.integers(max(fewest, 2), most + 1)))
    nx, ny = counts
    scene = _Scene((_snap(nx * cell + t), _snap(ny * cell + t)), cfg)
    # Depth-first spanning tree: long winding corridors and many dead ends.
    opened: set[tuple[tuple[int, int], tuple[int, int]]] = set()
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    seen, stack = {start}, [start]
    while stack:
        i, j = stack[-1]
        nexts = [
            (i + di, j + dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < nx and 0 <= j + dj < ny and (i + di, j + dj) not in seen
        ]
        if not nexts:
            stack.pop()
            continue
        nxt = nexts[rng.integers(len(nexts))]
        opened.add(tuple(sorted(((i, j), nxt))))
        seen.add(nxt)
        stack.append(nxt)
    walls = []
    for i in range(nx):
        for j in range(ny):
            if j + 1 < ny and ((i, j), (i, j + 1)) not in opened:
                y = (j + 1) * cell
                walls.append((i * cell, y, (i + 1) * cell + t, y + t))
            if i + 1 < nx and ((i, j), (i + 1, j)) not in opened:
                x = (i + 1) * cell
                walls.append((x, j * cell, x + t, (j + 1) * cell + t))
    merged = layout.merge_collinear(np.round(np.asarray(walls) / grid.RESOLUTION) * grid.RESOLUTION)
    if len(merged) + len(scene.rows) > MAX_BOXES:
        return None
    for row in as_rows(merged):
        scene.add(row, "maze")
    return scene


def _aisles_try(rng: np.random.Generator, cfg: AislesConfig) -> _Scene | None:
    scene = _Scene(_extent(rng, cfg), cfg)
    ex, ey, t = scene.extent[0], scene.extent[1], cfg.wall_thickness
    depth, length = rng.uniform(*cfg.shelf_depth_range), rng.uniform(*cfg.shelf_length_range)
    pitch_v = depth + rng.uniform(*cfg.aisle_width_range)
    pitch_u = length + rng.uniform(*cfg.cross_aisle_width_range)
    yaw = (
        0.0
        if rng.random() < cfg.axis_aligned_probability
        else rng.uniform(-0.5 * np.pi, 0.5 * np.pi)
    )
    u, v = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    origin = np.array([0.5 * ex, 0.5 * ey]) + rng.uniform(-0.5, 0.5) * pitch_u * u
    origin += rng.uniform(-0.5, 0.5) * pitch_v * v
    reach = 0.5 * math.hypot(ex, ey)
    inner_lo = np.full(2, t + cfg.perimeter_gap)
    inner_hi = np.array([ex, ey]) - t - cfg.perimeter_gap
    shelves = 0
    for a in range(-math.ceil(reach / pitch_u), math.ceil(reach / pitch_u) + 1):
        for b in range(-math.ceil(reach / pitch_v), math.ceil(reach / pitch_v) + 1):
            centre = origin + a * pitch_u * u + b * pitch_v * v
            # A shelf crossing the ring aisle is cut back to the part whose long edges
            # both lie inside it.
            lo, hi = -0.5 * length, 0.5 * length
            for side in (-0.5 * depth, 0.5 * depth):
                part = _clip(centre + side * v, u, inner_lo, inner_hi)
                lo, hi = (lo, -np.inf) if part is None else (max(lo, part[0]), min(hi, part[1]))
            if hi - lo < cfg.min_shelf_length or rng.random() < cfg.shelf_drop_probability:
                continue
            mid = centre + 0.5 * (lo + hi) * u
            row = turned_box(mid[0], mid[1], 0.5 * (hi - lo), 0.5 * depth, yaw)
            if len(scene.rows) < MAX_BOXES:
                shelves += scene.place(row, "shelf")
    return scene if shelves >= cfg.min_shelves else None


def _core(
    rng: np.random.Generator, shape: str, centre: np.ndarray, half: np.ndarray
) -> list[np.ndarray]:
    """Rows of one solid core of ``shape`` inside the rectangle ``centre`` +- ``half``."""
    (cx, cy), (hx, hy) = centre, half
    yaw = rng.uniform(0.0, 0.5 * np.pi)
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    if shape == "box":
        a, b = hx * rng.uniform(0.5, 1.0), hy * rng.uniform(0.5, 1.0)
        scale = min(hx / (a * c + b * s), hy / (a * s + b * c))
        return [turned_box(cx, cy, a * scale, b * scale, yaw)]
    if shape == "star":
        count = int(rng.integers(2, 4))
        turns = yaw + 0.5 * np.pi * np.arange(count) / count
        side = min(hx, hy) / max(abs(np.cos(q)) + abs(np.sin(q)) for q in turns)
        return [turned_box(cx, cy, side, side, q) for q in turns]
    if shape == "stadium":
        radius = min(hx, hy) * rng.uniform(0.35, 0.6)
        along = min((hx - radius) / max(c, 1e-6), (hy - radius) / max(s, 1e-6))
        if along > 0.2:
            ends = [
                np.array([cx, cy]) + sign * along * np.array([np.cos(yaw), np.sin(yaw)])
                for sign in (-1, 1)
            ]
            return [turned_box(cx, cy, along, radius, yaw)] + [cylinder(*e, radius) for e in ends]
    return [cylinder(cx, cy, min(hx, hy))]


def _loop_try(rng: np.random.Generator, cfg: LoopConfig) -> _Scene | None:
    scene = _Scene(_extent(rng, cfg), cfg)
    ex, ey, t = scene.extent[0], scene.extent[1], cfg.wall_thickness
    width = rng.uniform(*cfg.corridor_width_range)
    lo, hi = np.array([t + width] * 2), np.array([ex, ey]) - t - width
    long_axis = int(ey > ex)
    regions = [(lo, hi)]
    if max(ex, ey) >= cfg.two_core_aspect * min(ex, ey) and rng.random() < cfg.two_core_probability:
        mid = 0.5 * (lo[long_axis] + hi[long_axis])
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[long_axis], right_lo[long_axis] = mid - 0.5 * width, mid + 0.5 * width
        regions = [(lo, left_hi), (right_lo, hi)]
    for k, (a, b) in enumerate(regions):
        if np.any(b - a < 0.6):
            return None
        shape = cfg.core_shapes[rng.integers(len(cfg.core_shapes))]
        for row in _core(rng, shape, 0.5 * (a + b), 0.5 * (b - a) - 1e-3):
            if not scene.place(row, f"core{k}", (f"core{k}",)):
                return None
    for _ in range(rng.integers(cfg.stub_range[0], cfg.stub_range[1] + 1)):
        side, length = rng.integers(4), _snap(rng.uniform(*cfg.stub_length_range))
        x, y = _snap(rng.uniform(t, ex - 2 * t)), _snap(rng.uniform(t, ey - 2 * t))
        box = {
            0: (x, t, x + t, t + length),
            1: (x, ey - t - length, x + t, ey - t),
            2: (t, y, t + length, y + t),
            3: (ex - t - length, y, ex - t, y + t),
        }[int(side)]
        scene.place(as_rows(np.array(box, np.float32)), "stub", ("outer",))
    size, radius = cfg.clutter_size_range, tuple(0.5 * v for v in cfg.clutter_size_range)
    for _ in range(rng.integers(cfg.clutter_range[0], cfg.clutter_range[1] + 1)):
        scene.scatter(rng, _clutter(rng, 0.5, radius, size, size), "clutter")
    return scene


def _rooms(seed: int, config: LayoutConfig) -> Layout:
    try:
        return layout.generate(seed, config)
    except RuntimeError as err:
        raise ValueError(f"family 'rooms': {err}") from err


def generate_pillars(seed: int, config: PillarsConfig = PillarsConfig()) -> Layout:
    """The ``pillars`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return _retry("pillars", _pillars_try, seed, config)


def generate_angled(seed: int, config: AngledConfig = AngledConfig()) -> Layout:
    """The ``angled`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return _retry("angled", _angled_try, seed, config)


def generate_maze(seed: int, config: MazeConfig = MazeConfig()) -> Layout:
    """The ``maze`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return _retry("maze", _maze_try, seed, config)


def generate_aisles(seed: int, config: AislesConfig = AislesConfig()) -> Layout:
    """The ``aisles`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return _retry("aisles", _aisles_try, seed, config)


def generate_loop(seed: int, config: LoopConfig = LoopConfig()) -> Layout:
    """The ``loop`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return _retry("loop", _loop_try, seed, config)


@dataclasses.dataclass(frozen=True)
class Family:
    """One layout generator.

    Attributes:
      name: the registry key.
      description: one line on what its scenes look like.
      generate: ``generate(seed, config) -> Layout``, deterministic from the seed;
        ValueError when no valid layout is found.
      config: its default config (a frozen dataclass).
      seed_offset: first seed of the family's range (index x ``FAMILY_SEED_STRIDE``).
    """

    name: str
    description: str
    generate: Callable[[int, Any], Layout]
    config: Any
    seed_offset: int


_SPECS = (
    (
        "rooms",
        "rooms by recursive splitting, doorways, corridors, furniture",
        _rooms,
        LayoutConfig(),
    ),
    (
        "pillars",
        "open hall (rectangle, L or U) with a grid of round columns and round/turned clutter",
        generate_pillars,
        PillarsConfig(),
    ),
    (
        "angled",
        "hall cut by oblique partition walls with doorways; turned furniture, round tables",
        generate_angled,
        AngledConfig(),
    ),
    (
        "maze",
        "perfect grid maze: corridors >= 1.1 m wide, dead ends, winding paths",
        generate_maze,
        MazeConfig(),
    ),
    (
        "aisles",
        "warehouse: parallel shelf rows with cross aisles, the grid turned by a random yaw",
        generate_aisles,
        AislesConfig(),
    ),
    (
        "loop",
        "ring corridor around one or two solid cores (round, box, star, stadium)",
        generate_loop,
        LoopConfig(),
    ),
)
FAMILIES: dict[str, Family] = {
    name: Family(name, description, gen, config, index * FAMILY_SEED_STRIDE)
    for index, (name, description, gen, config) in enumerate(_SPECS)
}
"""The layout families by name; a family's index (its seed range) never changes, so new
families go at the end."""


def get_family(name: str) -> Family:
    """The family ``name``; ValueError listing the known ones otherwise."""
    if name not in FAMILIES:
        raise ValueError(f"unknown layout family {name!r}; known families: {', '.join(FAMILIES)}")
    return FAMILIES[name]


def generate(family: str, seed: int) -> Layout:
    """The layout of ``seed`` in ``family`` under its default config (deterministic).

    Raises:
      ValueError: an unknown family, a negative seed, or no valid layout.
    """
    fam = get_family(family)
    return fam.generate(seed, fam.config)


def family_seed(family: str, split: str, index: int) -> int:
    """Seed of scene ``index`` of ``split`` in ``family``: its offset plus the split's
    first seed plus ``index``; unique over families, splits and indices."""
    fam = get_family(family)
    if split not in SPLIT_FIRST_SEEDS:
        raise ValueError(f"unknown split {split!r}; known splits: {', '.join(SPLIT_FIRST_SEEDS)}")
    if not 0 <= index < SPLIT_SIZE:
        raise ValueError(f"scene index must be in [0, {SPLIT_SIZE}), got {index}")
    return fam.seed_offset + SPLIT_FIRST_SEEDS[split] + index


def family_split(family: str, split: str, num_scenes: int) -> list[Layout]:
    """The first ``num_scenes`` layouts of ``split`` in ``family`` (seeds :func:`family_seed`)."""
    if num_scenes < 1:
        raise ValueError(f"num_scenes must be >= 1, got {num_scenes}")
    return [generate(family, family_seed(family, split, k)) for k in range(num_scenes)]


def mixture(seed: int, families: Sequence[str]) -> Layout:
    """The layout of ``seed`` in a round-robin mixture of ``families``.

    ``seed = base + k`` with ``base`` a multiple of ``SPLIT_SIZE`` (a split's first seed)
    and ``k < SPLIT_SIZE``: family ``families[k % F]``'s scene ``k // F`` of that range,
    i.e. seed ``seed_offset + base + k // F``. So the mixture of a split is the first
    scenes of each family's split, interleaved, and the splits stay apart.

    Raises:
      ValueError: no or unknown families, a seed outside [0, FAMILY_SEED_STRIDE), or no
        valid layout.
    """
    if not families:
        raise ValueError(
            f"mixture needs at least one family; known families: {', '.join(FAMILIES)}"
        )
    for name in families:
        get_family(name)
    if not 0 <= int(seed) < FAMILY_SEED_STRIDE:
        raise ValueError(f"seed must be in [0, {FAMILY_SEED_STRIDE}), got {seed}")
    k = int(seed) % SPLIT_SIZE
    name = families[k % len(families)]
    return generate(name, FAMILIES[name].seed_offset + int(seed) - k + k // len(families))


def mixture_split(
    families: Sequence[str], split: str, num_scenes: int, workers: int | None = None
) -> list[Layout]:
    """The first ``num_scenes`` layouts of ``split`` of the mixture of ``families``,
    generated on ``workers`` CPU processes (:func:`legnav_jax.scenes.workers.map_scenes`;
    the same layouts for any count)."""
    if split not in SPLIT_FIRST_SEEDS:
        raise ValueError(f"unknown split {split!r}; known splits: {', '.join(SPLIT_FIRST_SEEDS)}")
    for name in families:  # named errors here rather than from a worker
        get_family(name)
    seeds = [SPLIT_FIRST_SEEDS[split] + k for k in range(num_scenes)]
    make = functools.partial(mixture, families=tuple(families))
    return workers_lib.map_scenes(make, seeds, workers)
