"""The generated layout families' configs and generators (all but ``rooms``).

Each family ``f`` has a frozen ``<F>Config`` (a :class:`~legnav_jax.scenes.family_geometry.
FamilyConfig` plus its own shape settings) and ``generate_<f>(seed, config) -> Layout``:
retries of one try function that draws a scene on a
:class:`~legnav_jax.scenes.family_geometry.SceneBuilder`, which enforces the invariants of
:mod:`legnav_jax.scenes.families` (the registry these generators are used through).
Lengths in m, angles in rad.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from legnav_jax.scenes import grid, layout
from legnav_jax.scenes.family_geometry import (
    FamilyConfig,
    SceneBuilder,
    clutter_shape,
    draw_extent,
    first_valid_layout,
    snap,
)
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import as_rows, cylinder, turned_box

CORE_SHAPES = ("round", "box", "star", "stadium")
"""Shapes of a ``loop`` core."""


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


def _row_of_columns(rng: np.random.Generator, lo: float, hi: float, spacing: float) -> np.ndarray:
    """Positions ``spacing`` apart in [lo, hi], as many as fit, shifted by a random part
    of the slack."""
    if hi < lo:
        return np.zeros(0)
    count = int((hi - lo) // spacing) + 1
    return lo + rng.uniform(0.0, hi - lo - (count - 1) * spacing) + spacing * np.arange(count)


def _pillars_try(rng: np.random.Generator, cfg: PillarsConfig) -> SceneBuilder:
    scene = SceneBuilder(draw_extent(rng, cfg), cfg)
    ex, ey = scene.extent
    shape = rng.choice(3, p=np.asarray(cfg.shape_probabilities) / sum(cfg.shape_probabilities))
    fx, fy = (snap(rng.uniform(*cfg.cutout_fraction_range) * e) for e in (ex, ey))
    if shape == 1:  # L: a block fills one corner
        x0 = 0.0 if rng.random() < 0.5 else ex - fx
        y0 = 0.0 if rng.random() < 0.5 else ey - fy
        scene.place(as_rows(np.array([x0, y0, x0 + fx, y0 + fy], np.float32)), "block", ("outer",))
    elif shape == 2:  # U: a block fills the middle part of one side
        side = int(rng.integers(4))
        along, depth = (ex, fy) if side < 2 else (ey, fx)
        length = snap(rng.uniform(*cfg.cutout_fraction_range) * along)
        s0 = snap((along - length) * rng.uniform(0.35, 0.65))
        lo = 0.0 if side % 2 == 0 else (ey if side < 2 else ex) - depth
        box = (s0, lo, s0 + length, lo + depth) if side < 2 else (lo, s0, lo + depth, s0 + length)
        scene.place(as_rows(np.array(box, np.float32)), "block", ("outer",))
    radius = snap(rng.uniform(*cfg.column_radius_range))
    sx, sy = (snap(rng.uniform(*cfg.column_spacing_range)) for _ in range(2))
    margin = cfg.wall_thickness + cfg.min_gap + radius + grid.RESOLUTION
    for x in _row_of_columns(rng, margin, ex - margin, sx):
        for y in _row_of_columns(rng, margin, ey - margin, sy):
            if rng.random() < cfg.column_keep_probability:
                scene.place(cylinder(snap(x), snap(y), radius), "column")
    size = cfg.clutter_size_range
    for _ in range(rng.integers(cfg.clutter_range[0], cfg.clutter_range[1] + 1)):
        shape = clutter_shape(
            rng, cfg.round_clutter_probability, cfg.clutter_radius_range, size, size
        )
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


def _partition(
    scene: SceneBuilder, rng: np.random.Generator, cfg: AngledConfig, group: str
) -> bool:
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


def _angled_try(rng: np.random.Generator, cfg: AngledConfig) -> SceneBuilder | None:
    scene = SceneBuilder(draw_extent(rng, cfg), cfg)
    built = 0
    for k in range(rng.integers(cfg.partition_range[0], cfg.partition_range[1] + 1)):
        built += any(_partition(scene, rng, cfg, f"partition{k}") for _ in range(10))
    if built == 0:
        return None
    for _ in range(rng.integers(cfg.furniture_range[0], cfg.furniture_range[1] + 1)):
        shape = clutter_shape(
            rng,
            cfg.round_table_probability,
            cfg.round_table_radius_range,
            cfg.furniture_length_range,
            cfg.furniture_width_range,
        )
        scene.scatter(rng, shape, "furniture")
    return scene


def _maze_try(rng: np.random.Generator, cfg: MazeConfig) -> SceneBuilder | None:
    t = cfg.wall_thickness
    cell = snap(rng.uniform(*cfg.cell_range))
    lo, hi = cfg.extent_range
    counts = []
    for _ in range(2):
        fewest, most = math.ceil((lo - t) / cell - 1e-9), math.floor((hi - t) / cell + 1e-9)
        if most < max(fewest, 2):
            return None
        counts.append(int(rng.integers(max(fewest, 2), most + 1)))
    nx, ny = counts
    scene = SceneBuilder((snap(nx * cell + t), snap(ny * cell + t)), cfg)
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


def _aisles_try(rng: np.random.Generator, cfg: AislesConfig) -> SceneBuilder | None:
    scene = SceneBuilder(draw_extent(rng, cfg), cfg)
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


def _loop_try(rng: np.random.Generator, cfg: LoopConfig) -> SceneBuilder | None:
    scene = SceneBuilder(draw_extent(rng, cfg), cfg)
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
        side, length = rng.integers(4), snap(rng.uniform(*cfg.stub_length_range))
        x, y = snap(rng.uniform(t, ex - 2 * t)), snap(rng.uniform(t, ey - 2 * t))
        box = {
            0: (x, t, x + t, t + length),
            1: (x, ey - t - length, x + t, ey - t),
            2: (t, y, t + length, y + t),
            3: (ex - t - length, y, ex - t, y + t),
        }[int(side)]
        scene.place(as_rows(np.array(box, np.float32)), "stub", ("outer",))
    size, radius = cfg.clutter_size_range, tuple(0.5 * v for v in cfg.clutter_size_range)
    for _ in range(rng.integers(cfg.clutter_range[0], cfg.clutter_range[1] + 1)):
        scene.scatter(rng, clutter_shape(rng, 0.5, radius, size, size), "clutter")
    return scene


def generate_pillars(seed: int, config: PillarsConfig = PillarsConfig()) -> Layout:
    """The ``pillars`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return first_valid_layout("pillars", _pillars_try, seed, config)


def generate_angled(seed: int, config: AngledConfig = AngledConfig()) -> Layout:
    """The ``angled`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return first_valid_layout("angled", _angled_try, seed, config)


def generate_maze(seed: int, config: MazeConfig = MazeConfig()) -> Layout:
    """The ``maze`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return first_valid_layout("maze", _maze_try, seed, config)


def generate_aisles(seed: int, config: AislesConfig = AislesConfig()) -> Layout:
    """The ``aisles`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return first_valid_layout("aisles", _aisles_try, seed, config)


def generate_loop(seed: int, config: LoopConfig = LoopConfig()) -> Layout:
    """The ``loop`` layout of ``seed`` (deterministic); ValueError when none is found."""
    return first_valid_layout("loop", _loop_try, seed, config)
