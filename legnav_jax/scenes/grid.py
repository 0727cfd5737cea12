"""Occupancy grids of scenes: rasterisation and exact inflation.

Every scene uses the same grid: ``GRID_SHAPE`` cells of ``RESOLUTION`` m, anchored at
the world origin. Cell ``(i, j)`` (row ``i``, column ``j``) covers
``x in [j * res, (j + 1) * res)`` and ``y in [i * res, (i + 1) * res)``; its centre is
``((j + 0.5) * res, (i + 0.5) * res)``. So rows grow with y and columns with x, and
``grid[i, j]`` is the cell holding the point ``(x, y)`` with ``i = floor(y / res)``,
``j = floor(x / res)``. Cells outside the scene's extent count as occupied.

Obstacles are the [N, 6] rows of :mod:`legnav_jax.scenes.types` (turned boxes and
upright cylinders; [N, 4] axis-aligned boxes are accepted). Inflation uses the exact
Euclidean distance from each cell centre to each obstacle (closed form in the obstacle's
frame: ``hypot`` of a box's per-axis gaps, a cylinder's centre distance less its radius),
evaluated only on the cells near the obstacle's bounding rectangle: no approximation of
the inflation disk by a kernel and no sub-cell error at corners.
"""

from __future__ import annotations

import numpy as np

from legnav_jax.scenes.types import KIND_CYLINDER, bounds, check_rows

GRID_SHAPE = (256, 256)
"""(rows along y, columns along x) of every scene's grid."""
RESOLUTION = 0.05
"""Cell size, m."""
MAX_EXTENT = GRID_SHAPE[1] * RESOLUTION
"""Largest scene side the grid covers, m (12.8)."""


def cell_centres(
    resolution: float = RESOLUTION, shape: tuple[int, int] = GRID_SHAPE
) -> tuple[np.ndarray, np.ndarray]:
    """World coordinates of every cell centre.

    Returns:
      (x, y): each [H, W] float64, m.
    """
    rows, cols = shape
    x = (np.arange(cols) + 0.5) * resolution
    y = (np.arange(rows) + 0.5) * resolution
    return np.meshgrid(x, y)


def _check_boxes(boxes: np.ndarray) -> np.ndarray:
    """[N, 6] float64 rows from [N, 6] rows or [N, 4] boxes (checked by
    :func:`~legnav_jax.scenes.types.check_rows`); the input's own precision is kept, so a
    box edge on a cell border stays on it."""
    check_rows(boxes)
    boxes = np.asarray(boxes, np.float64)
    if boxes.shape[-1] == 4:
        boxes = np.concatenate([boxes, np.zeros((len(boxes), 2))], -1)
    return boxes


def _window(row: np.ndarray, margin: float, resolution: float, shape: tuple[int, int]):
    """(rows slice, columns slice) of the cells within ``margin`` of the obstacle's
    bounding rectangle (one cell more on each side); None when none lies in the grid."""
    x0, y0, x1, y1 = bounds(row)
    j0 = max(int(np.floor((x0 - margin) / resolution)) - 1, 0)
    j1 = min(int(np.ceil((x1 + margin) / resolution)) + 1, shape[1])
    i0 = max(int(np.floor((y0 - margin) / resolution)) - 1, 0)
    i1 = min(int(np.ceil((y1 + margin) / resolution)) + 1, shape[0])
    if j0 >= j1 or i0 >= i1:
        return None
    return slice(i0, i1), slice(j0, j1)


def _local(row: np.ndarray, x: np.ndarray, y: np.ndarray):
    """(lx, ly, half_x, half_y, c, s, round): points in the obstacle's frame (centre at
    the origin, axes its own), its half-sizes, its yaw's cosine and sine, and whether it is
    a cylinder."""
    cx, cy = 0.5 * (row[0] + row[2]), 0.5 * (row[1] + row[3])
    hx, hy = 0.5 * (row[2] - row[0]), 0.5 * (row[3] - row[1])
    c, s = np.cos(row[4]), np.sin(row[4])
    dx, dy = x - cx, y - cy
    return dx * c + dy * s, -dx * s + dy * c, hx, hy, c, s, row[5] == KIND_CYLINDER


def shape_distance(row: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Euclidean distance from points (x, y) to one obstacle row ([6]); 0 inside, m."""
    lx, ly, hx, hy, _, _, round_ = _local(row, x, y)
    if round_:
        return np.maximum(np.hypot(lx, ly) - hx, 0.0)
    return np.hypot(np.maximum(np.abs(lx) - hx, 0.0), np.maximum(np.abs(ly) - hy, 0.0))


def box_distance(boxes: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Euclidean distance from points to the nearest obstacle (0 inside one).

    Args:
      boxes: [N, 6] obstacle rows or [N, 4] axis-aligned boxes, m.
      x, y: point coordinates of any common shape, m.

    Returns:
      Distance of the same shape as ``x``, m; inf when there are no obstacles.
    """
    boxes = _check_boxes(boxes)
    best = np.full(np.shape(x), np.inf)
    for row in boxes:
        np.minimum(best, shape_distance(row, x, y), out=best)
    return best


def _square_overlaps(row: np.ndarray, x: np.ndarray, y: np.ndarray, half: float) -> np.ndarray:
    """Whether the axis-aligned squares of half-side ``half`` centred at (x, y) overlap
    the obstacle's interior (separating axes for a box; the square's nearest point to the
    axis for a cylinder)."""
    if row[4] == 0.0 and row[5] != KIND_CYLINDER:  # axis-aligned: exact interval tests
        return (x - half < row[2]) & (x + half > row[0]) & (y - half < row[3]) & (y + half > row[1])
    lx, ly, hx, hy, c, s, round_ = _local(row, x, y)
    if round_:
        dx = np.maximum(np.abs(lx * c - ly * s) - half, 0.0)  # back to world axes
        dy = np.maximum(np.abs(lx * s + ly * c) - half, 0.0)
        return dx**2 + dy**2 < hx**2
    ac, as_ = abs(c), abs(s)
    wx, wy = lx * c - ly * s, lx * s + ly * c  # the offset on the world axes
    return (
        (np.abs(wx) < half + hx * ac + hy * as_)
        & (np.abs(wy) < half + hx * as_ + hy * ac)
        & (np.abs(lx) < hx + half * (ac + as_))
        & (np.abs(ly) < hy + half * (as_ + ac))
    )


def occupancy(
    boxes: np.ndarray,
    extent: tuple[float, float],
    resolution: float = RESOLUTION,
    shape: tuple[int, int] = GRID_SHAPE,
) -> np.ndarray:
    """Rasterises obstacles: a cell is occupied when its square overlaps one's interior.

    Args:
      boxes: [N, 6] obstacle rows or [N, 4] axis-aligned boxes, m.
      extent: (width along x, depth along y) of the scene, m.
      resolution: cell size, m.
      shape: grid (rows, columns).

    Returns:
      [H, W] bool, True where occupied (including every cell not fully inside the extent).
    """
    boxes = _check_boxes(boxes)
    rows, cols = shape
    x, y = cell_centres(resolution, shape)
    occ = np.zeros(shape, bool)
    for row in boxes:
        window = _window(row, 0.0, resolution, shape)
        if window is not None:
            occ[window] |= _square_overlaps(row, x[window], y[window], 0.5 * resolution)
    lo_x = np.arange(cols) * resolution
    lo_y = np.arange(rows) * resolution
    eps = 1e-9 * resolution
    outside_x = lo_x + resolution > extent[0] + eps
    outside_y = lo_y + resolution > extent[1] + eps
    return occ | outside_y[:, None] | outside_x[None, :]


def inflated_free(
    boxes: np.ndarray,
    extent: tuple[float, float],
    radius: float,
    resolution: float = RESOLUTION,
    shape: tuple[int, int] = GRID_SHAPE,
) -> np.ndarray:
    """Free space for a disk robot of ``radius``: cells whose centre is clear of every obstacle.

    A cell is blocked when its centre lies within ``radius`` of a box or of the scene's
    border (the outside counts as an obstacle), or outside the extent.

    Args:
      boxes: [N, 6] obstacle rows or [N, 4] axis-aligned boxes, m.
      extent: (width along x, depth along y) of the scene, m.
      radius: inflation radius, m, >= 0 (the robot's inscribed radius).
      resolution: cell size, m.
      shape: grid (rows, columns).

    Returns:
      [H, W] bool, True where the robot's centre may be.
    """
    if not np.isfinite(radius) or radius < 0:
        raise ValueError(f"inflation radius must be finite and >= 0 m, got {radius}")
    boxes = _check_boxes(boxes)
    rows, cols = shape
    x, y = cell_centres(resolution, shape)
    to_border = np.minimum(np.minimum(x, extent[0] - x), np.minimum(y, extent[1] - y))
    free = to_border > 0.0 if radius == 0.0 else to_border >= radius
    # Only cells within ``radius`` of an obstacle's bounding rectangle can be blocked by
    # it, so each obstacle is tested on that window alone.
    for row in boxes:
        window = _window(row, radius, resolution, shape)
        if window is None:
            continue
        dist = shape_distance(row, x[window], y[window])
        free[window] &= dist > 0.0 if radius == 0.0 else dist >= radius
    return free


def point_to_cell(xy: np.ndarray, resolution: float = RESOLUTION) -> np.ndarray:
    """(row, column) of the cell holding each point; [..., 2] int64 (unclamped)."""
    xy = np.asarray(xy, np.float64)
    return np.stack(
        [np.floor(xy[..., 1] / resolution), np.floor(xy[..., 0] / resolution)], axis=-1
    ).astype(np.int64)
