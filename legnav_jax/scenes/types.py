"""Scene and episode pytrees shared by every backend, and the row format of obstacles.

A scene's geometry is a fixed-size set of obstacles extruded from the floor to
``WALL_HEIGHT``: the kinematic backend collides the footprint with them, the depth camera
ray-casts them, and the MJX backend places them as geoms, so every simulator sees the
same world. Every obstacle is one row of :data:`BOX_COLUMNS` numbers,

    (x_min, y_min, x_max, y_max, yaw, kind),

the rectangle ``[x_min, x_max] x [y_min, y_max]`` (m, world frame) turned by ``yaw`` (rad,
counter-clockwise) about its centre; ``kind`` :data:`KIND_BOX` is that rectangle, and
:data:`KIND_CYLINDER` the disc inscribed in it (a square: its side is the diameter). An
axis-aligned box therefore keeps the four numbers it always had, followed by (0, 0), and
:func:`as_rows` widens a ``[..., 4]`` array of axis-aligned boxes.

A set of obstacles that holds axis-aligned boxes only travels as ``[..., 4]``
(:func:`compact`): the geometry reads the static last dimension and takes its
axis-aligned path, about ten times cheaper per ray and per collision test than the general
one (no rotation, and one division per ray instead of one per ray and obstacle). Scenes
with fewer obstacles are padded with :data:`PAD_BOX`, which lies far outside every scene
and so never collides and is never seen.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

WALL_HEIGHT = 2.5  # m; obstacles and walls are extruded to this height, so is the ceiling
BOX_COLUMNS = 6
"""Numbers per obstacle row: (x_min, y_min, x_max, y_max, yaw, kind)."""
KIND_BOX = 0.0
"""``kind`` of a (possibly turned) box."""
KIND_CYLINDER = 1.0
"""``kind`` of an upright cylinder: the disc inscribed in the row's square."""
KINDS = {"box": KIND_BOX, "cylinder": KIND_CYLINDER}
PAD_BOX = np.array([1.0e4, 1.0e4, 1.0e4 + 0.1, 1.0e4 + 0.1, 0.0, KIND_BOX], np.float32)
"""A padding row: an axis-aligned box far beyond any scene and depth range."""


def as_rows(boxes):
    """Obstacle rows ``[..., 6]`` from ``[..., 4]`` axis-aligned boxes (yaw 0, kind box) or
    from rows already ``[..., 6]`` (returned as they are); numpy in, numpy out."""
    xp = jnp if isinstance(boxes, jax.Array) else np
    boxes = xp.asarray(boxes, xp.float32)
    if boxes.shape[-1] == BOX_COLUMNS:
        return boxes
    if boxes.shape[-1] != 4:
        raise ValueError(
            "obstacles must be [..., 4] axis-aligned boxes (x_min, y_min, x_max, y_max) or "
            f"[..., 6] rows (x_min, y_min, x_max, y_max, yaw, kind); got shape {boxes.shape}"
        )
    return xp.concatenate([boxes, xp.zeros(boxes.shape[:-1] + (2,), xp.float32)], -1)


def compact(rows):
    """``rows`` as ``[..., 4]`` when every row is an axis-aligned box (yaw 0, kind box),
    else as ``[..., 6]`` rows (see the module docstring); numpy in, numpy out."""
    xp = jnp if isinstance(rows, jax.Array) else np
    rows = as_rows(rows)
    if bool(xp.all(rows[..., 4:] == 0.0)):
        return rows[..., :4]
    return rows


def cylinder(x: float, y: float, radius: float) -> np.ndarray:
    """[6] the row of an upright cylinder of ``radius`` (m) centred at (x, y)."""
    return np.array(
        [x - radius, y - radius, x + radius, y + radius, 0.0, KIND_CYLINDER], np.float32
    )


def turned_box(x: float, y: float, half_x: float, half_y: float, yaw: float) -> np.ndarray:
    """[6] the row of a box of half-sizes (half_x, half_y) (m, along its own axes), centred
    at (x, y) and turned by ``yaw`` (rad)."""
    return np.array([x - half_x, y - half_y, x + half_x, y + half_y, yaw, KIND_BOX], np.float32)


def check_rows(rows: np.ndarray) -> np.ndarray:
    """``rows`` as float32 ``[N, 6]``, or ValueError naming what is wrong: a shape other
    than [N, 4] / [N, 6], non-finite numbers, an empty or inverted rectangle, an unknown
    kind, or a cylinder whose rectangle is not a square."""
    rows = as_rows(np.asarray(rows, np.float32))
    if rows.ndim != 2:
        raise ValueError(f"obstacles must be [N, 6] rows, got shape {rows.shape}")
    if not np.all(np.isfinite(rows)):
        raise ValueError("obstacle rows hold NaN or inf; every number must be finite")
    if np.any(rows[:, 2:4] <= rows[:, 0:2]):
        bad = int(np.flatnonzero(np.any(rows[:, 2:4] <= rows[:, 0:2], axis=1))[0])
        raise ValueError(f"obstacle {bad} has x_max <= x_min or y_max <= y_min: {rows[bad]}")
    kinds = rows[:, 5]
    if not np.all(np.isin(kinds, list(KINDS.values()))):
        raise ValueError(f"obstacle kinds must be {KINDS}, got {sorted(set(kinds.tolist()))}")
    side = rows[:, 2:4] - rows[:, 0:2]
    close = np.isclose(side[:, 0], side[:, 1], rtol=1e-4, atol=1e-5)
    unequal = (kinds == KIND_CYLINDER) & ~close
    if np.any(unequal):
        bad = int(np.flatnonzero(unequal)[0])
        raise ValueError(
            f"cylinder {bad} is not inscribed in a square ({side[bad]} m); give equal sides"
        )
    return rows


def is_padding(rows) -> np.ndarray:
    """[...] bool: the rows (``[..., 4]`` or ``[..., 6]``) that are :data:`PAD_BOX`."""
    return np.all(np.asarray(as_rows(np.asarray(rows))) == PAD_BOX, axis=-1)


def bounds(rows) -> np.ndarray:
    """[..., 4] the axis-aligned bounding rectangle (x_min, y_min, x_max, y_max) of each
    obstacle, m (a turned box's rotated corners; a cylinder's own square)."""
    rows = np.asarray(as_rows(np.asarray(rows)), np.float64)
    centre = 0.5 * (rows[..., 0:2] + rows[..., 2:4])
    half = 0.5 * (rows[..., 2:4] - rows[..., 0:2])
    yaw = np.where(rows[..., 5] == KIND_CYLINDER, 0.0, rows[..., 4])
    c, s = np.abs(np.cos(yaw)), np.abs(np.sin(yaw))
    ext = np.stack([half[..., 0] * c + half[..., 1] * s, half[..., 0] * s + half[..., 1] * c], -1)
    return np.concatenate([centre - ext, centre + ext], -1)


@struct.dataclass
class SceneBank:
    """All scenes of a split on device, with the geodesic fields of their goals.

    Attributes:
      boxes: [S, N, 6] float32 obstacle rows (x_min, y_min, x_max, y_max, yaw, kind), m
        and rad, world frame (the module's format), or [S, N, 4] when every row is an
        axis-aligned box (:func:`compact`); rows past a scene's real obstacles are PAD_BOX.
      extent: [S, 2] float32, the scene's (width along x, depth along y), m; the scene lies
        in [0, extent] and the grid covers [0, grid_shape * resolution].
      geodesic: [G, H, W] float32, geodesic distance in m from each cell centre to goal g on
        the map inflated by the robot's footprint; ``UNREACHABLE`` where no path exists.
      field_scene: [G] int32, the scene each geodesic field belongs to.
      resolution: cell size of the geodesic grid, m (static).
      transparent: [S, N] bool, boxes that collide but cast no depth (glass panes,
        :mod:`legnav_jax.scenes.glass`); None: every box is seen.
    """

    boxes: jax.Array
    extent: jax.Array
    geodesic: jax.Array
    field_scene: jax.Array
    resolution: float = struct.field(pytree_node=False, default=0.05)
    transparent: jax.Array | None = None

    def seen_boxes(self, scene: jax.Array) -> jax.Array:
        """[N, 6] (or [N, 4]) the obstacles of scene ``scene`` that the depth camera
        sees: transparent ones replaced by :data:`PAD_BOX`."""
        boxes = self.boxes[scene]
        if self.transparent is None:
            return boxes
        pad = jnp.asarray(PAD_BOX[: boxes.shape[-1]])
        return jnp.where(self.transparent[scene][:, None], pad, boxes)

    @property
    def num_scenes(self) -> int:
        return self.boxes.shape[-3]

    @property
    def num_fields(self) -> int:
        return self.geodesic.shape[-3]


UNREACHABLE = 1.0e4
"""Geodesic distance stored for cells with no path to the goal (or inside obstacles), m."""


@struct.dataclass
class EpisodeSet:
    """PointNav episodes (Habitat style): start pose, goal and the start's geodesic distance.

    Attributes:
      scene: [E] int32, index into SceneBank.boxes.
      field: [E] int32, index into SceneBank.geodesic of this episode's goal field.
      start: [E, 3] float32, start pose (x, y, yaw); m, m, rad.
      goal: [E, 2] float32, goal position (x, y), m.
      start_geodesic: [E] float32, geodesic distance from start to goal, m.
    """

    scene: jax.Array
    field: jax.Array
    start: jax.Array
    goal: jax.Array
    start_geodesic: jax.Array

    @property
    def num_episodes(self) -> int:
        return self.scene.shape[-1]
