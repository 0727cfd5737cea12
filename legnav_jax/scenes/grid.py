"""Occupancy grids of box scenes: rasterisation and exact inflation.

Every scene uses the same grid: ``GRID_SHAPE`` cells of ``RESOLUTION`` m, anchored at
the world origin. Cell ``(i, j)`` (row ``i``, column ``j``) covers
``x in [j * res, (j + 1) * res)`` and ``y in [i * res, (i + 1) * res)``; its centre is
``((j + 0.5) * res, (i + 0.5) * res)``. So rows grow with y and columns with x, and
``grid[i, j]`` is the cell holding the point ``(x, y)`` with ``i = floor(y / res)``,
``j = floor(x / res)``. Cells outside the scene's extent count as occupied.

Inflation uses the exact Euclidean distance from each cell centre to each axis-aligned
box (closed form, ``hypot`` of the per-axis gaps). A scene has at most 48 boxes, so this
costs 48 x 65,536 distance evaluations: a few milliseconds, with no approximation of
the inflation disk by a kernel and no sub-cell error at box corners.
"""

from __future__ import annotations

import numpy as np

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
    boxes = np.asarray(boxes, np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(
            f"boxes must have shape [N, 4] (x_min, y_min, x_max, y_max), got {boxes.shape}"
        )
    return boxes


def box_distance(boxes: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Euclidean distance from points to the nearest box (0 inside a box).

    Args:
      boxes: [N, 4] (x_min, y_min, x_max, y_max), m.
      x, y: point coordinates of any common shape, m.

    Returns:
      Distance of the same shape as ``x``, m; inf when there are no boxes.
    """
    boxes = _check_boxes(boxes)
    best = np.full(np.shape(x), np.inf)
    for x0, y0, x1, y1 in boxes:
        gx = np.maximum(np.maximum(x0 - x, x - x1), 0.0)
        gy = np.maximum(np.maximum(y0 - y, y - y1), 0.0)
        np.minimum(best, np.hypot(gx, gy), out=best)
    return best


def occupancy(
    boxes: np.ndarray,
    extent: tuple[float, float],
    resolution: float = RESOLUTION,
    shape: tuple[int, int] = GRID_SHAPE,
) -> np.ndarray:
    """Rasterises boxes: a cell is occupied when its square overlaps a box's interior.

    Args:
      boxes: [N, 4] scene boxes, m.
      extent: (width along x, depth along y) of the scene, m.
      resolution: cell size, m.
      shape: grid (rows, columns).

    Returns:
      [H, W] bool, True where occupied (including every cell not fully inside the extent).
    """
    boxes = _check_boxes(boxes)
    rows, cols = shape
    lo_x = np.arange(cols) * resolution
    lo_y = np.arange(rows) * resolution
    occ = np.zeros(shape, bool)
    for x0, y0, x1, y1 in boxes:
        in_x = (lo_x < x1) & (lo_x + resolution > x0)
        in_y = (lo_y < y1) & (lo_y + resolution > y0)
        occ |= in_y[:, None] & in_x[None, :]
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
    """Free space for a disk robot of ``radius``: cells whose centre is clear of every box.

    A cell is blocked when its centre lies within ``radius`` of a box or of the scene's
    border (the outside counts as an obstacle), or outside the extent.

    Args:
      boxes: [N, 4] scene boxes, m.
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
    # Only cells within ``radius`` of a box's bounding rectangle can be blocked by it, so
    # each box is tested on that window alone.
    for x0, y0, x1, y1 in boxes:
        j0 = max(int(np.floor((x0 - radius) / resolution)) - 1, 0)
        j1 = min(int(np.ceil((x1 + radius) / resolution)) + 1, cols)
        i0 = max(int(np.floor((y0 - radius) / resolution)) - 1, 0)
        i1 = min(int(np.ceil((y1 + radius) / resolution)) + 1, rows)
        if j0 >= j1 or i0 >= i1:
            continue
        wx, wy = x[i0:i1, j0:j1], y[i0:i1, j0:j1]
        gx = np.maximum(np.maximum(x0 - wx, wx - x1), 0.0)
        gy = np.maximum(np.maximum(y0 - wy, wy - y1), 0.0)
        dist = np.hypot(gx, gy)
        free[i0:i1, j0:j1] &= dist > 0.0 if radius == 0.0 else dist >= radius
    return free


def point_to_cell(xy: np.ndarray, resolution: float = RESOLUTION) -> np.ndarray:
    """(row, column) of the cell holding each point; [..., 2] int64 (unclamped)."""
    xy = np.asarray(xy, np.float64)
    return np.stack(
        [np.floor(xy[..., 1] / resolution), np.floor(xy[..., 0] / resolution)], axis=-1
    ).astype(np.int64)
