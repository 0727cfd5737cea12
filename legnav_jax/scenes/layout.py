"""Procedural indoor layouts: rooms by recursive splitting, doorways, corridors, clutter.

A layout is a small set of axis-aligned boxes inside ``[0, extent_x] x [0, extent_y]``:
four outer walls, interior walls (``wall_thickness`` thick) that each leave one doorway,
optional corridors (a strip between two parallel walls, each with a doorway) and
furniture boxes inside the rooms. The split tree with one doorway per wall connects every
room; later walls and furniture keep clear of doorways, and a furniture box is kept only when
the free space, inflated by each of ``clearance_radii``, stays one connected region. Every
coordinate is snapped to ``snap`` m (the grid's cell size), so walls lie on cell borders.
Generation is deterministic from the seed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from legnav_jax.scenes import grid
from legnav_jax.scenes.types import BOX_COLUMNS, PAD_BOX, check_rows

MAX_BOXES = 48
"""Most boxes in one scene (the MJX backend places each as a geom)."""


@dataclasses.dataclass(frozen=True)
class LayoutConfig:
    """How indoor layouts are generated. Lengths in m.

    Attributes:
      extent_range: range of each side of the scene, sampled uniformly.
      wall_thickness: thickness of outer and interior walls.
      door_width_range: doorway width range (Spot is 0.5 m wide and must pass).
      min_room: smallest side of a room made by a split.
      room_area_range: a region stops splitting below an area drawn from this range, m^2.
      corridor_probability: chance that a split makes a corridor instead of one wall.
      corridor_width_range: corridor width range.
      door_margin: smallest distance from a doorway to the end of its wall, so a long
        robot (Spot, 1.1 m) can line up with it away from the perpendicular wall.
      door_clearance: a later wall keeps at least this far from an earlier doorway.
      clutter_door_clearance: furniture keeps at least this far from every doorway.
      clutter_range: (fewest, most) furniture boxes tried per room.
      clutter_size_range: side length range of a furniture box.
      clearance_radii: the free space inflated by each of these radii must be one
        connected region: the robots' inscribed radii (A1 0.15, Aliengo 0.155, Spot
        0.25 m) and a margin above the largest.
      max_wall_boxes: splitting stops before walls exceed this many boxes, leaving the
        rest of ``MAX_BOXES`` to furniture.
      snap: every coordinate is a multiple of this (the grid's cell size).
      max_attempts: layouts tried before giving up (a failed try redraws everything).
    """

    extent_range: tuple[float, float] = (6.0, grid.MAX_EXTENT)
    wall_thickness: float = 0.1
    door_width_range: tuple[float, float] = (0.9, 1.2)
    min_room: float = 2.0
    room_area_range: tuple[float, float] = (8.0, 30.0)
    corridor_probability: float = 0.25
    corridor_width_range: tuple[float, float] = (1.2, 1.8)
    door_margin: float = 0.5
    door_clearance: float = 0.8
    clutter_door_clearance: float = 1.0
    clutter_range: tuple[int, int] = (0, 4)
    clutter_size_range: tuple[float, float] = (0.3, 1.0)
    clearance_radii: tuple[float, ...] = (0.15, 0.155, 0.25, 0.3)
    max_wall_boxes: int = 30
    snap: float = grid.RESOLUTION
    max_attempts: int = 50

    def __post_init__(self):
        if not grid.RESOLUTION * 4 < self.extent_range[0] <= self.extent_range[1]:
            raise ValueError(f"extent_range must be increasing and positive: {self.extent_range}")
        if self.extent_range[1] > grid.MAX_EXTENT + 1e-9:
            raise ValueError(
                f"extent_range {self.extent_range} exceeds the grid's {grid.MAX_EXTENT} m; "
                "lower its upper bound"
            )
        if self.max_wall_boxes > MAX_BOXES:
            raise ValueError(f"max_wall_boxes must be <= MAX_BOXES ({MAX_BOXES})")


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """One scene's geometry.

    Attributes:
      boxes: [n, 6] float32 obstacle rows (x_min, y_min, x_max, y_max, yaw, kind) of
        :mod:`legnav_jax.scenes.types`, m and rad, n <= MAX_BOXES; no padding. [n, 4]
        axis-aligned boxes are accepted and widened.
      extent: (width along x, depth along y), m.
      seed: the seed it was generated from (or any id for hand-made layouts).
    """

    boxes: np.ndarray
    extent: tuple[float, float]
    seed: int

    def __post_init__(self):
        boxes = np.asarray(self.boxes, np.float32)
        if boxes.ndim != 2 or boxes.shape[1] not in (4, BOX_COLUMNS):
            raise ValueError(f"Layout boxes must have shape [n, 4] or [n, 6], got {boxes.shape}")
        if boxes.shape[0] > MAX_BOXES:
            raise ValueError(f"Layout has {boxes.shape[0]} boxes; at most {MAX_BOXES} fit")
        boxes = check_rows(boxes)
        # float32 like the saved files, so a loaded layout equals the generated one.
        ex, ey = (float(np.float32(v)) for v in self.extent)
        if not (0 < ex <= grid.MAX_EXTENT + 1e-6 and 0 < ey <= grid.MAX_EXTENT + 1e-6):
            raise ValueError(f"Layout extent {self.extent} must lie in (0, {grid.MAX_EXTENT}] m")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "extent", (ex, ey))
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def num_boxes(self) -> int:
        return self.boxes.shape[0]

    def padded(self, num: int = MAX_BOXES) -> np.ndarray:
        """[num, 6] float32 obstacle rows, rows past the real ones set to PAD_BOX."""
        out = np.tile(PAD_BOX, (num, 1))
        out[: self.num_boxes] = self.boxes
        return out


@dataclasses.dataclass(frozen=True)
class _Region:
    """A free rectangle between walls, and the doorways that later walls must avoid.

    ``doors_x`` are x-intervals of doorways in horizontal walls (they forbid vertical
    walls there); ``doors_y`` are y-intervals of doorways in vertical walls.
    """

    x0: float
    y0: float
    x1: float
    y1: float
    doors_x: tuple[tuple[float, float], ...] = ()
    doors_y: tuple[tuple[float, float], ...] = ()


def merge_collinear(boxes: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Merges boxes that share one span and touch or overlap along the other axis.

    Two wall pieces on the same line that meet (or a box inside another) become one box,
    so the same geometry costs fewer boxes. Returns [m, 4] float32, m <= n.
    """
    items = [tuple(float(v) for v in b) for b in np.asarray(boxes)]
    merged = True
    while merged:
        merged = False
        for a in range(len(items)):
            for b in range(a + 1, len(items)):
                p, q = items[a], items[b]
                same_y = abs(p[1] - q[1]) < tol and abs(p[3] - q[3]) < tol
                same_x = abs(p[0] - q[0]) < tol and abs(p[2] - q[2]) < tol
                touch_x = q[0] <= p[2] + tol and p[0] <= q[2] + tol
                touch_y = q[1] <= p[3] + tol and p[1] <= q[3] + tol
                p_in_q = all(q[k] <= p[k] + tol and p[k + 2] <= q[k + 2] + tol for k in (0, 1))
                q_in_p = all(p[k] <= q[k] + tol and q[k + 2] <= p[k + 2] + tol for k in (0, 1))
                inside = p_in_q or q_in_p
                if (same_y and touch_x) or (same_x and touch_y) or inside:
                    items[a] = (min(p[0], q[0]), min(p[1], q[1]), max(p[2], q[2]), max(p[3], q[3]))
                    del items[b]
                    merged = True
                    break
            if merged:
                break
    return np.asarray(items, np.float32).reshape(-1, 4)


class _Builder:
    """State of one generation attempt (walls, rooms) driven by one random generator."""

    def __init__(self, rng: np.random.Generator, config: LayoutConfig):
        self.rng = rng
        self.cfg = config
        self.walls: list[tuple[float, float, float, float]] = []
        self.doorways: list[tuple[float, float, float, float]] = []
        self.rooms: list[_Region] = []

    def snap(self, v: float) -> float:
        return round(v / self.cfg.snap) * self.cfg.snap

    def uniform(self, lo: float, hi: float) -> float:
        return self.snap(self.rng.uniform(lo, hi))

    def split_position(self, lo: float, hi: float, width: float, doors) -> float | None:
        """Start in [lo, hi] of a strip ``width`` wide that keeps clear of ``doors``.

        Returns None when 20 draws find no such position.
        """
        if hi < lo:
            return None
        m = self.cfg.door_clearance
        for _ in range(20):
            s = self.uniform(lo, hi)
            in_range = lo - 1e-9 <= s <= hi + 1e-9
            if in_range and all(s + width < d0 - m or s > d1 + m for d0, d1 in doors):
                return s
        return None

    def wall_with_door(self, vertical: bool, s: float, a: float, b: float) -> tuple[float, float]:
        """Adds a wall at ``s`` spanning [a, b] with one doorway; returns the doorway."""
        cfg, t = self.cfg, self.cfg.wall_thickness
        width = self.uniform(*cfg.door_width_range)
        lo, hi = a + cfg.door_margin, b - cfg.door_margin - width
        # A wall too short for both margins gets its doorway in the middle.
        if hi >= lo:
            d0 = min(max(self.uniform(lo, hi), lo), hi)
        else:
            d0 = self.snap(0.5 * (a + b - width))
        d1 = d0 + width
        for lo, hi in ((a, d0), (d1, b)):
            if hi - lo > 1e-6:
                self.walls.append((s, lo, s + t, hi) if vertical else (lo, s, hi, s + t))
        self.doorways.append((s, d0, s + t, d1) if vertical else (d0, s, d1, s + t))
        return (d0, d1)

    def split(self, region: _Region) -> None:
        cfg, t = self.cfg, self.cfg.wall_thickness
        w, h = region.x1 - region.x0, region.y1 - region.y0
        vertical = w >= h  # the wall runs across the longer side
        length = w if vertical else h
        lo_edge = region.x0 if vertical else region.y0
        hi_edge = region.x1 if vertical else region.y1
        doors = region.doors_x if vertical else region.doors_y
        corridor = self.rng.random() < cfg.corridor_probability
        corridor_w = self.uniform(*cfg.corridor_width_range)
        span = corridor_w + 2 * t if corridor else t
        room_budget = len(self.walls) + (4 if corridor else 2) <= cfg.max_wall_boxes
        big = length >= 2 * cfg.min_room + span
        if not room_budget or not big or w * h < self.rng.uniform(*cfg.room_area_range):
            self.rooms.append(region)
            return
        s = self.split_position(lo_edge + cfg.min_room, hi_edge - cfg.min_room - span, span, doors)
        if s is None:
            self.rooms.append(region)
            return
        a, b = (region.y0, region.y1) if vertical else (region.x0, region.x1)
        new_doors = [self.wall_with_door(vertical, s, a, b)]
        if corridor:
            new_doors.append(self.wall_with_door(vertical, s + t + corridor_w, a, b))
        low_end, high_start = s, s + span
        for part_lo, part_hi in ((lo_edge, low_end), (high_start, hi_edge)):
            if vertical:
                child = _Region(
                    part_lo,
                    region.y0,
                    part_hi,
                    region.y1,
                    region.doors_x,
                    region.doors_y + tuple(new_doors),
                )
            else:
                child = _Region(
                    region.x0,
                    part_lo,
                    region.x1,
                    part_hi,
                    region.doors_x + tuple(new_doors),
                    region.doors_y,
                )
            self.split(child)


def _box_gap(box: tuple[float, ...], others: list[tuple[float, ...]]) -> float:
    """Smallest Euclidean distance from ``box`` to any of ``others`` (inf when none), m."""
    gaps = [
        np.hypot(max(0.0, o[0] - box[2], box[0] - o[2]), max(0.0, o[1] - box[3], box[1] - o[3]))
        for o in others
    ]
    return min(gaps, default=np.inf)


def _connected(clear: np.ndarray, to_border: np.ndarray, radii: tuple[float, ...]) -> bool:
    """Whether, for every radius, the cells at least that far from every box and from
    the border form exactly one 4-connected region."""
    for r in radii:
        _, count = ndimage.label((clear >= r) & (to_border >= r))
        if count != 1:
            return False
    return True


def _try_layout(rng: np.random.Generator, config: LayoutConfig, seed: int) -> Layout | None:
    """One generation attempt; None when its free space is not connected."""
    b = _Builder(rng, config)
    ex, ey = b.uniform(*config.extent_range), b.uniform(*config.extent_range)
    ex, ey = min(ex, grid.MAX_EXTENT), min(ey, grid.MAX_EXTENT)
    t = config.wall_thickness
    b.walls += [(0, 0, ex, t), (0, ey - t, ex, ey), (0, t, t, ey - t), (ex - t, t, ex, ey - t)]
    b.split(_Region(t, t, ex - t, ey - t))
    walls = merge_collinear(np.asarray(b.walls, np.float32))
    if walls.shape[0] > config.max_wall_boxes:
        return None
    x, y = grid.cell_centres()
    radii = config.clearance_radii
    to_border = np.minimum(np.minimum(x, ex - x), np.minimum(y, ey - y))
    clear = grid.box_distance(walls, x, y)
    if not _connected(clear, to_border, radii):
        return None
    boxes = [tuple(w) for w in walls]
    lo_s, hi_s = config.clutter_size_range
    for room in b.rooms:
        for _ in range(rng.integers(config.clutter_range[0], config.clutter_range[1] + 1)):
            if len(boxes) >= MAX_BOXES:
                break
            sx, sy = b.uniform(lo_s, hi_s), b.uniform(lo_s, hi_s)
            if sx > room.x1 - room.x0 or sy > room.y1 - room.y0:
                continue
            cx = b.uniform(room.x0, room.x1 - sx)
            cy = b.uniform(room.y0, room.y1 - sy)
            cx, cy = min(max(cx, room.x0), room.x1 - sx), min(max(cy, room.y0), room.y1 - sy)
            box = (cx, cy, cx + sx, cy + sy)
            if _box_gap(box, b.doorways) < config.clutter_door_clearance:
                continue
            new_clear = np.minimum(clear, grid.box_distance(np.asarray([box]), x, y))
            if _connected(new_clear, to_border, radii):
                boxes.append(box)
                clear = new_clear
    return Layout(np.asarray(boxes, np.float32), (ex, ey), seed)


def generate(seed: int, config: LayoutConfig = LayoutConfig()) -> Layout:
    """Generates the indoor layout of ``seed`` (deterministic).

    Args:
      seed: non-negative integer; the same seed always gives the same layout.
      config: generation settings.

    Returns:
      A layout with at most MAX_BOXES boxes whose free space, inflated by each of
      ``config.clearance_radii``, is one connected region.

    Raises:
      ValueError: a negative seed.
      RuntimeError: no valid layout within ``config.max_attempts`` tries (loosen config).
    """
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng(int(seed))
    for _ in range(config.max_attempts):
        layout = _try_layout(rng, config, int(seed))
        if layout is not None:
            return layout
    raise RuntimeError(
        f"no connected layout for seed {seed} in {config.max_attempts} attempts; "
        "raise max_attempts or lower clearance_radii / clutter"
    )
