"""An occupancy map built online from depth images and poses, and its cost map.

The map is a log-odds grid in the scene frame (the frame of the robot's pose), with the
scene grid's cell convention (``legnav_jax.scenes.grid``: row ``i`` holds
``y in [i res, (i + 1) res)``, column ``j`` holds ``x in [j res, (j + 1) res)``). Each
depth image is back-projected through the camera's pinhole model: a pixel whose 3D point
lies between ``obstacle_min_height`` and ``obstacle_max_height`` above the floor is a hit
in its cell; along each image column, the floor-plane ray from the camera to the nearest
hit (or to the farthest point the column saw, when nothing was hit) is free. A frame adds
``hit_log_odds`` to every cell it hit and ``miss_log_odds`` to every other cell it saw
free (each cell counted once per frame), clamped to ``[-clamp, clamp]``; a cell is
occupied when its log-odds are above 0. Unseen cells stay at 0 (unknown) and plan as
free, as exploration planners do.

An obstacle the camera cannot see (below the image, or a glass pane that casts no depth)
never reaches the map from depth; the safety advisor's collision detector inserts it
(:func:`insert_box`).

All functions work on one robot's map; ``jax.vmap`` batches them.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax.robots import Camera
from legnav_jax.scenes.geometry import camera_pose, column_tangents, row_tangents
from legnav_jax.scenes.grid import MAX_EXTENT

BLOCKED = jnp.inf
"""Cost of a cell the robot's centre can never be in (an observed obstacle)."""


@dataclasses.dataclass(frozen=True)
class MapConfig:
    """The map's grid, its sensor model and its cost map.

    Attributes:
      resolution: cell size, m.
      shape: (rows along y, columns along x); the default covers the scene grid's
        12.8 m x 12.8 m (``legnav_jax.scenes.grid.MAX_EXTENT``) at 0.1 m.
      hit_log_odds: added to a cell a frame hit (p = 0.70).
      miss_log_odds: added to a cell a frame saw free (p = 0.40).
      clamp: log-odds bound, so a cell can change its mind within a few frames.
      obstacle_min_height: points higher above the floor are obstacles, m (below: floor).
      obstacle_max_height: points higher are above the robot (ceiling), m.
      inflation_cost: traversal cost per m of a cell within the robot's inscribed radius
        of an obstacle (the body would touch it): high, but finite, so a robot pushed
        into the band can still plan its way out.
      clearance: width of a band beyond the inscribed radius that costs
        ``clearance_cost`` per m, m: it keeps paths off walls.
      clearance_cost: traversal cost per m in the clearance band (free space: 1).
      join_gap: neighbouring image columns whose nearest hits are at most this far
        apart saw one surface: the cells between them are hits too, m (0: off).
    """

    resolution: float = 0.1
    shape: tuple[int, int] = (
        round(MAX_EXTENT / 0.1),
        round(MAX_EXTENT / 0.1),
    )
    hit_log_odds: float = 0.85
    miss_log_odds: float = -0.4
    clamp: float = 4.0
    obstacle_min_height: float = 0.05
    obstacle_max_height: float = 1.5
    inflation_cost: float = 20.0
    clearance: float = 0.15
    clearance_cost: float = 3.0
    join_gap: float = 0.3

    def __post_init__(self):
        if self.resolution <= 0 or min(self.shape) < 3:
            raise ValueError(
                f"map needs a positive resolution and at least 3x3 cells, got "
                f"{self.resolution} m and {self.shape}"
            )
        if not self.hit_log_odds > 0 > self.miss_log_odds:
            raise ValueError(
                "hit_log_odds must be > 0 and miss_log_odds < 0, got "
                f"{self.hit_log_odds} and {self.miss_log_odds}"
            )


def empty_map(config: MapConfig) -> jax.Array:
    """[H, W] float32 log-odds of a map that has seen nothing (all unknown)."""
    return jnp.zeros(config.shape, jnp.float32)


def depth_points(depth: jax.Array, pose: jax.Array, camera: Camera) -> tuple[jax.Array, ...]:
    """Back-projects a normalised depth image to the scene frame.

    Args:
      depth: [H, W] normalised depth in [0, 1] (``legnav_jax.scenes.geometry.render_depth``).
      pose: [3] body (x, y, yaw); m, m, rad.
      camera: the camera that took the image.

    Returns:
      (xy, height, ground_range, returned):
        xy: [H, W, 2] each pixel's point on the scene plane, m.
        height: [H, W] its height above the floor, m.
        ground_range: [H, W] its horizontal distance from the camera along the pixel's
          column direction, m.
        returned: [H, W] bool, the pixel saw something within the camera's range (False
          at the far clip, where it saw nothing). A pixel at the near clip saw
          something closer than ``min_depth``; its point is put at the camera.
    """
    rows, cols = depth.shape
    metres = camera.min_depth + depth * (camera.max_depth - camera.min_depth)
    # A pixel at the near clip saw something closer than min_depth: put it at the
    # camera (the nearest it can be; ``observe`` keeps it off the camera's own cell).
    metres = jnp.where(depth <= 1e-6, 0.0, metres)
    tan_cols = column_tangents(cols, camera.hfov_deg)
    tan_rows = row_tangents(rows, cols, camera.hfov_deg)
    cam = camera_pose(pose, camera)
    c, s = jnp.cos(cam[2]), jnp.sin(cam[2])
    forward = metres
    left = -tan_cols[None, :] * metres  # image right is the body's -y
    xy = jnp.stack(
        [cam[0] + forward * c - left * s, cam[1] + forward * s + left * c],
        axis=-1,
    )
    height = camera.height + tan_rows[:, None] * metres
    ground_range = metres * jnp.sqrt(1.0 + tan_cols[None, :] ** 2)
    returned = depth < 1.0 - 1e-6
    return xy, height, ground_range, returned


def cell_index(xy: jax.Array, resolution: float, shape: tuple[int, int]) -> jax.Array:
    """Flat index of the cell holding each point [..., 2] (m) of a grid of ``shape``
    (rows along y, columns along x) and cell size ``resolution``; ``H * W`` off the grid."""
    rows, cols = shape
    i = jnp.floor(xy[..., 1] / resolution).astype(jnp.int32)
    j = jnp.floor(xy[..., 0] / resolution).astype(jnp.int32)
    inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols) & jnp.all(jnp.isfinite(xy), -1)
    return jnp.where(inside, i * cols + j, rows * cols)


def _cell_index(xy: jax.Array, config: MapConfig) -> jax.Array:
    """:func:`cell_index` on the map's grid (``H * W``: dropped)."""
    return cell_index(xy, config.resolution, config.shape)


def _mark(index: jax.Array, valid: jax.Array, config: MapConfig) -> jax.Array:
    """[H, W] bool: the cells that any valid flat index names."""
    rows, cols = config.shape
    index = jnp.where(valid, index, rows * cols).reshape(-1)
    flat = jnp.zeros(rows * cols, bool).at[index].set(True, mode="drop")
    return flat.reshape(rows, cols)


def observe(
    log_odds: jax.Array,
    depth: jax.Array,
    pose: jax.Array,
    camera: Camera,
    config: MapConfig,
) -> jax.Array:
    """The map after one depth frame taken at ``pose``.

    Args:
      log_odds: [H, W] the map before the frame.
      depth: [h, w] normalised depth image.
      pose: [3] body pose when the image was taken.
      camera: the robot's camera.
      config: the map's config.

    Returns:
      [H, W] float32 log-odds after the frame.
    """
    xy, height, ground_range, returned = depth_points(depth, pose, camera)
    # Near-clip pixels: something is closer than min_depth, where exactly is unknown.
    # Mark it a quarter cell ahead of the camera (the conservative end: later frames
    # from farther away clear it) and mark nothing free along that column.
    too_near = depth <= 1e-6
    cam = camera_pose(pose, camera)
    ahead = 0.25 * config.resolution * jnp.stack([jnp.cos(cam[2]), jnp.sin(cam[2])])
    xy = jnp.where(too_near[..., None], cam[:2] + ahead, xy)
    height = jnp.where(too_near, camera.height, height)
    obstacle = (
        returned & (height > config.obstacle_min_height) & (height < config.obstacle_max_height)
    )
    hits = _mark(_cell_index(xy, config), obstacle, config)
    hits = hits | _join_columns(xy, ground_range, obstacle, config)

    # Free space along each column's floor-plane ray: up to the nearest hit, or up to the
    # farthest point the column saw (a floor point, or the far clip) when nothing was hit.
    seen = jnp.where(obstacle, 0.0, ground_range)
    nearest_hit = jnp.min(jnp.where(obstacle, ground_range, jnp.inf), axis=0)
    free_range = jnp.where(jnp.isfinite(nearest_hit), nearest_hit, jnp.max(seen, axis=0))
    free_range = jnp.where(jnp.any(too_near, axis=0), 0.0, free_range)
    step = 0.5 * config.resolution
    widest = camera.max_depth / math.cos(math.radians(camera.hfov_deg) / 2)
    samples = math.ceil(widest / step)
    along = step * (jnp.arange(samples) + 0.5)  # [K] distance from the camera, m
    tan_cols = column_tangents(depth.shape[1], camera.hfov_deg)
    azimuth = cam[2] - jnp.arctan(tan_cols)  # [w] world direction of each column
    ray_xy = cam[:2] + along[:, None, None] * jnp.stack(
        [jnp.cos(azimuth), jnp.sin(azimuth)], -1
    )  # [K, w, 2]
    free_sample = along[:, None] < free_range[None, :] - step
    free = _mark(_cell_index(ray_xy, config), free_sample, config) & ~hits

    updated = log_odds + config.hit_log_odds * hits + config.miss_log_odds * free
    return jnp.clip(updated, -config.clamp, config.clamp)


def _join_columns(
    xy: jax.Array, ground_range: jax.Array, obstacle: jax.Array, config: MapConfig
) -> jax.Array:
    """[H, W] bool: cells on the segments between neighbouring columns' nearest hits.

    Far from the camera the image's columns fall more than a cell apart (32 columns over
    70 degrees: beyond 2.3 m), leaving holes in a wall that a planner would steer into.
    Two neighbouring columns whose nearest hits lie within ``join_gap`` of each other saw
    the same surface; the cells between them are marked as hits too.
    """
    nearest = jnp.argmin(jnp.where(obstacle, ground_range, jnp.inf), axis=0)  # [w]
    columns = jnp.arange(xy.shape[1])
    points = xy[nearest, columns]  # [w, 2]
    valid = jnp.any(obstacle, axis=0)
    a, b = points[:-1], points[1:]
    joined = valid[:-1] & valid[1:] & (jnp.linalg.norm(b - a, axis=-1) <= config.join_gap)
    steps = max(2, math.ceil(config.join_gap / (0.5 * config.resolution)) + 1)
    t = jnp.linspace(0.0, 1.0, steps)[:, None, None]
    samples = a[None] + t * (b - a)[None]  # [S, w - 1, 2]
    return _mark(_cell_index(samples, config), jnp.broadcast_to(joined, samples.shape[:2]), config)


def occupied(log_odds: jax.Array) -> jax.Array:
    """[H, W] bool: cells more likely occupied than free."""
    return log_odds > 0.0


def insert_box(
    log_odds: jax.Array,
    centre: jax.Array,
    yaw: jax.Array,
    size: tuple[float, float],
    config: MapConfig,
) -> jax.Array:
    """Marks a rectangle of ``size`` (length along ``yaw``, width; m) centred at
    ``centre`` ([2], m) as certainly occupied (the clamp's log-odds), e.g. an obstacle
    that a collision detector felt and the camera cannot see."""
    rows, cols = config.shape
    x = (jnp.arange(cols) + 0.5) * config.resolution
    y = (jnp.arange(rows) + 0.5) * config.resolution
    dx, dy = x[None, :] - centre[0], y[:, None] - centre[1]
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    along, across = dx * c + dy * s, -dx * s + dy * c
    # Half a cell of slack, so a box thinner than a cell still marks the cells it crosses.
    half = 0.5 * config.resolution
    inside = (jnp.abs(along) <= 0.5 * size[0] + half) & (jnp.abs(across) <= 0.5 * size[1] + half)
    return jnp.where(inside, config.clamp, log_odds)


def _disk(radius: float, resolution: float) -> np.ndarray:
    """[2R + 1, 2R + 1] float32 disk of cell centres within ``radius`` of the centre cell."""
    reach = math.ceil(radius / resolution)
    offsets = np.arange(-reach, reach + 1) * resolution
    return (np.hypot(*np.meshgrid(offsets, offsets)) <= radius + 1e-6).astype(np.float32)


def _dilate(mask: jax.Array, radius: float, resolution: float) -> jax.Array:
    """Cells within ``radius`` (cell centre to cell centre) of a True cell."""
    if radius <= 0:
        return mask
    kernel = jnp.asarray(_disk(radius, resolution))
    return jax.scipy.signal.convolve2d(mask.astype(jnp.float32), kernel, mode="same") > 0.5


def cost_map(log_odds: jax.Array, radius: float, config: MapConfig) -> jax.Array:
    """Traversal cost per m of each cell for a robot of inscribed ``radius`` (m).

    Observed obstacles are :data:`BLOCKED`; cells within ``radius`` of one cost
    ``inflation_cost``, those within ``radius + clearance`` cost ``clearance_cost``, the
    rest (free or unknown) 1.

    Returns:
      [H, W] float32 cost, inf on obstacles.
    """
    obstacles = occupied(log_odds)
    inflated = _dilate(obstacles, radius, config.resolution)
    near = _dilate(obstacles, radius + config.clearance, config.resolution)
    cost = jnp.where(near, config.clearance_cost, 1.0)
    cost = jnp.where(inflated, config.inflation_cost, cost)
    return jnp.where(obstacles, BLOCKED, cost).astype(jnp.float32)


def footprint_outline(length: float, width: float, spacing: float) -> np.ndarray:
    """[P, 2] points on a rectangle's outline (body frame, centred), at most ``spacing``
    apart: what :func:`footprint_hits` checks."""
    n_len = max(2, math.ceil(length / spacing) + 1)
    n_wid = max(2, math.ceil(width / spacing) + 1)
    xs = np.linspace(-0.5 * length, 0.5 * length, n_len)
    ys = np.linspace(-0.5 * width, 0.5 * width, n_wid)
    sides = [
        np.stack([xs, np.full_like(xs, ys[0])], -1),
        np.stack([xs, np.full_like(xs, ys[-1])], -1),
        np.stack([np.full_like(ys, xs[0]), ys], -1),
        np.stack([np.full_like(ys, xs[-1]), ys], -1),
    ]
    return np.concatenate(sides).astype(np.float32)


def footprint_hits(log_odds: jax.Array, poses: jax.Array, outline: np.ndarray, config: MapConfig):
    """[] bool: the footprint's outline at any of ``poses`` ([K, 3]) lies in an occupied
    cell of the map. A body sweeping in steps shorter than a cell cannot pass over an
    occupied cell without its outline entering it, so the outline is enough."""
    outline = jnp.asarray(outline)
    # Flat occupancy with one free cell past the end, where _cell_index sends off-map points.
    flat = jnp.append(occupied(log_odds).reshape(-1), False)

    def at(pose):
        c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
        xy = pose[:2] + jnp.stack(
            [outline[:, 0] * c - outline[:, 1] * s, outline[:, 0] * s + outline[:, 1] * c], -1
        )
        return jnp.any(flat[_cell_index(xy, config)])

    return jnp.any(jax.vmap(at)(poses))
