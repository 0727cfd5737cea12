"""Geodesic distance: host-side shortest-path fields and a jittable continuous lookup.

Host: :func:`distance_fields` runs Dijkstra (``scipy.sparse.csgraph``) on a 16-neighbour
graph over the free cells of an inflated occupancy grid (see ``grid.py`` for the cell
convention). Moves are the 4 orthogonal, 4 diagonal and 8 knight moves; a diagonal or
knight move is allowed only when both cells its segment crosses are free too, so paths
never cut a blocked corner. In open space a 16-neighbour path overestimates the Euclidean
length by at most ``1 / cos(atan(1/2) / 2) - 1 = 2.75 %`` (the worst direction lies
half-way between the (1, 0) and (2, 1) moves), which :data:`METRICATION_BOUND` states.

The goal is a continuous point: a source node connects to the free cells around the
goal's cell with edges of their exact Euclidean length, so fields are close to Euclidean
near the goal. Fields are cached on disk (see :func:`cached_distance_fields`).

Device: :func:`lookup` evaluates a field at a continuous position (continuous, exact at
cell centres).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from legnav_jax.scenes import grid
from legnav_jax.scenes.types import UNREACHABLE, SceneBank, as_rows

METRICATION_BOUND = 1.0 / np.cos(np.arctan(0.5) / 2.0) - 1.0
"""Largest relative overestimate of a 16-neighbour path in open space (about 0.0275)."""

CACHE_FORMAT = 1
"""Bumped whenever the field computation changes, so stale cache files are not reused."""

# (d_row, d_col) of one direction of each undirected move, and the cells (relative to
# the move's start) that its segment crosses.
_MOVES: tuple[tuple[tuple[int, int], tuple[tuple[int, int], ...]], ...] = (
    ((0, 1), ()),
    ((1, 0), ()),
    ((1, 1), ((0, 1), (1, 0))),
    ((1, -1), ((0, -1), (1, 0))),
    ((1, 2), ((0, 1), (1, 1))),
    ((2, 1), ((1, 0), (1, 1))),
    ((1, -2), ((0, -1), (1, -1))),
    ((2, -1), ((1, 0), (1, -1))),
)


def _shifted(free: np.ndarray, d_row: int, d_col: int) -> np.ndarray:
    """out[i, j] = free[i + d_row, j + d_col], False outside the grid."""
    rows, cols = free.shape
    out = np.zeros_like(free)
    src_r = slice(max(d_row, 0), rows + min(d_row, 0))
    dst_r = slice(max(-d_row, 0), rows + min(-d_row, 0))
    src_c = slice(max(d_col, 0), cols + min(d_col, 0))
    dst_c = slice(max(-d_col, 0), cols + min(-d_col, 0))
    out[dst_r, dst_c] = free[src_r, src_c]
    return out


def _cell_edges(free: np.ndarray, resolution: float) -> tuple[np.ndarray, ...]:
    """Undirected edges of the 16-neighbour graph as (source, target, length) arrays."""
    rows, cols = free.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    src, dst, length = [], [], []
    for (dr, dc), crossed in _MOVES:
        ok = free & _shifted(free, dr, dc)
        for cr, cc in crossed:
            ok &= _shifted(free, cr, cc)
        a = index[ok]
        src.append(a)
        dst.append(a + dr * cols + dc)
        length.append(np.full(a.shape, resolution * np.hypot(dr, dc)))
    return np.concatenate(src), np.concatenate(dst), np.concatenate(length)


def _goal_edges(
    free: np.ndarray, goal_xy: np.ndarray, resolution: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cells a goal connects to (its own and free neighbours reachable without corner
    cutting) and the exact Euclidean distance from the goal to their centres."""
    rows, cols = free.shape
    gi, gj = grid.point_to_cell(goal_xy, resolution)
    if not (0 <= gi < rows and 0 <= gj < cols):
        raise ValueError(
            f"goal {tuple(goal_xy)} lies outside the grid [0, {cols * resolution}] x "
            f"[0, {rows * resolution}] m"
        )
    if not free[gi, gj]:
        raise ValueError(
            f"goal {tuple(goal_xy)} lies in a blocked cell ({gi}, {gj}) of the inflated map; "
            "sample goals from the free cells"
        )
    cells, dists = [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r, c = gi + dr, gj + dc
            if not (0 <= r < rows and 0 <= c < cols) or not free[r, c]:
                continue
            if dr and dc and not (free[gi, c] and free[r, gj]):
                continue
            cells.append(r * cols + c)
            centre = ((c + 0.5) * resolution, (r + 0.5) * resolution)
            dists.append(np.hypot(goal_xy[0] - centre[0], goal_xy[1] - centre[1]))
    return np.asarray(cells, np.int64), np.asarray(dists, np.float64)


def distance_fields(free: np.ndarray, goals_xy: np.ndarray, resolution: float) -> np.ndarray:
    """Shortest-path distance from every free cell centre to each goal.

    Args:
      free: [H, W] bool, True where the robot's centre may be (an inflated map).
      goals_xy: [G, 2] goal positions (x, y), m; each must lie in a free cell.
      resolution: cell size, m.

    Returns:
      [G, H, W] float32 geodesic distance, m; ``UNREACHABLE`` for blocked cells and cells
      with no path to the goal.

    Raises:
      ValueError: bad shapes, or a goal outside the grid or in a blocked cell.
    """
    free = np.asarray(free, bool)
    goals_xy = np.asarray(goals_xy, np.float64)
    if free.ndim != 2:
        raise ValueError(f"free must be a 2-D [H, W] grid, got shape {free.shape}")
    if goals_xy.ndim != 2 or goals_xy.shape[1] != 2:
        raise ValueError(f"goals_xy must have shape [G, 2], got {goals_xy.shape}")
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0 m, got {resolution}")
    rows, cols = free.shape
    num_cells, num_goals = rows * cols, goals_xy.shape[0]
    src, dst, length = _cell_edges(free, resolution)
    # Cell edges go both ways; goal edges only leave the goal's source node, so the other
    # goals' source nodes never shortcut a path.
    parts_src, parts_dst, parts_len = [src, dst], [dst, src], [length, length]
    for g, goal in enumerate(goals_xy):
        cells, dists = _goal_edges(free, goal, resolution)
        parts_src.append(np.full(cells.shape, num_cells + g))
        parts_dst.append(cells)
        parts_len.append(dists)
    n = num_cells + num_goals
    graph = sparse.csr_matrix(
        (np.concatenate(parts_len), (np.concatenate(parts_src), np.concatenate(parts_dst))),
        shape=(n, n),
    )
    dist = csgraph.dijkstra(graph, directed=True, indices=np.arange(num_cells, n))
    dist = dist[:, :num_cells].reshape(num_goals, rows, cols)
    dist[~np.isfinite(dist)] = UNREACHABLE
    dist[:, ~free] = UNREACHABLE
    return dist.astype(np.float32)


def distance_field(free: np.ndarray, goal_xy: np.ndarray, resolution: float) -> np.ndarray:
    """One goal's field: :func:`distance_fields` for ``goal_xy`` ([2], m); [H, W] float32."""
    return distance_fields(free, np.asarray(goal_xy, np.float64)[None], resolution)[0]


def cache_dir() -> Path:
    """Folder of cached fields: ``$LEGNAV_CACHE`` or ``~/.cache/legnav_jax``, + ``geodesic``."""
    root = os.environ.get("LEGNAV_CACHE") or Path.home() / ".cache" / "legnav_jax"
    return Path(root) / "geodesic"


def cache_key(
    boxes: np.ndarray,
    extent: tuple[float, float],
    radius: float,
    resolution: float,
    shape: tuple[int, int],
    goals_xy: np.ndarray,
) -> str:
    """Hex digest identifying one scene's fields for a set of goals."""
    h = hashlib.sha256()
    h.update(f"geodesic-v{CACHE_FORMAT};{shape};{resolution!r};{radius!r};".encode())
    h.update(np.asarray(extent, np.float64).tobytes())
    rows = as_rows(np.asarray(boxes, np.float32))
    if np.all(rows[:, 4:] == 0.0):  # axis-aligned boxes only: the key they always had
        rows = rows[:, :4]
    h.update(np.ascontiguousarray(rows).tobytes())
    h.update(np.ascontiguousarray(goals_xy, np.float32).tobytes())
    return h.hexdigest()


def _read_cache(path: Path, key: str, expected_shape: tuple[int, ...]) -> np.ndarray | None:
    """The cached fields, or None when the file is missing, corrupt or not for ``key``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            fields = data["fields"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    ok = fields.shape == expected_shape and fields.dtype == np.float32
    if not ok or not np.all(np.isfinite(fields)) or np.any(fields < 0):
        return None
    return fields


def _write_cache(path: Path, key: str, fields: np.ndarray) -> None:
    """Writes atomically: a temporary file in the same folder, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, key=np.array(key), fields=fields)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cached_distance_fields(
    boxes: np.ndarray,
    extent: tuple[float, float],
    radius: float,
    goals_xy: np.ndarray,
    resolution: float = grid.RESOLUTION,
    shape: tuple[int, int] = grid.GRID_SHAPE,
) -> np.ndarray:
    """Fields of ``goals_xy`` on the scene inflated by ``radius``, through the disk cache.

    The cache file is keyed by a hash of (boxes, extent, radius, resolution, grid shape,
    goals). A missing, unreadable or inconsistent file is recomputed and rewritten.

    Args:
      boxes: [N, 6] the scene's obstacle rows (or [N, 4] boxes), without padding, m.
      extent: (width, depth) of the scene, m.
      radius: inflation radius, m (the robot's inscribed radius).
      goals_xy: [G, 2] goals, m.
      resolution: cell size, m.
      shape: grid (rows, columns).

    Returns:
      [G, H, W] float32, as :func:`distance_fields`.
    """
    goals_xy = np.asarray(goals_xy, np.float32)
    key = cache_key(boxes, extent, radius, resolution, shape, goals_xy)
    path = cache_dir() / f"{key}.npz"
    expected = (goals_xy.shape[0], *shape)
    fields = _read_cache(path, key, expected)
    if fields is None:
        free = grid.inflated_free(boxes, extent, radius, resolution, shape)
        fields = distance_fields(free, goals_xy.astype(np.float64), resolution)
        _write_cache(path, key, fields)
    return fields


WINDOW_RAMP = 10.0
"""Slope of the penalty on the outer ring of the lookup window (m per m past one cell)."""


def _lookup(read, shape: tuple[int, int], resolution: float, xy: jax.Array) -> jax.Array:
    """Shared body of the lookups; ``read(rows [4, 1], cols [1, 4])`` gives [4, 4] values."""
    rows, cols = shape
    x = jnp.clip(xy[0], 0.0, cols * resolution)
    y = jnp.clip(xy[1], 0.0, rows * resolution)
    # The 2 x 2 cell centres around the point, and one ring of cells around those.
    i = jnp.floor(y / resolution - 0.5).astype(jnp.int32)
    j = jnp.floor(x / resolution - 0.5).astype(jnp.int32)
    offsets = jnp.arange(-1, 3, dtype=jnp.int32)
    ii = jnp.clip(i + offsets, 0, rows - 1)
    jj = jnp.clip(j + offsets, 0, cols - 1)
    dx = jnp.abs(x - (jj.astype(jnp.float32) + 0.5) * resolution)[None, :]
    dy = jnp.abs(y - (ii.astype(jnp.float32) + 0.5) * resolution)[:, None]
    gap = jnp.sqrt(dx**2 + dy**2)
    # Cells more than one cell away on an axis pay a steep penalty that reaches
    # WINDOW_RAMP * resolution where they leave the window, so the minimum never jumps.
    ramp = WINDOW_RAMP * jnp.maximum(jnp.maximum(dx, dy) - resolution, 0.0)
    return jnp.min(read(ii[:, None], jj[None, :]) + gap + ramp)


def lookup(field: jax.Array, resolution: float, xy: jax.Array) -> jax.Array:
    """Geodesic distance at a continuous point (jittable, vmappable).

    The minimum over the cells ``c`` whose centres lie within one cell of the point on
    both axes of ``field[c] + |xy - centre(c)|``; at a cell centre these are its 3 x 3
    neighbours. A plain 3 x 3 window around the point's cell jumps by up to a few cm
    where the window moves (a new cell enters whose value is lower); here the next ring
    of cells enters with a penalty rising from 0 to ``WINDOW_RAMP * resolution``, so the
    result is continuous in free space. It is exact at free cell centres (the field
    satisfies the triangle inequality over neighbour moves) and equals the Euclidean
    distance to within one cell diagonal near the goal. Points outside the grid are
    clamped to its border.

    Args:
      field: [H, W] geodesic field, m.
      resolution: cell size, m (static).
      xy: [2] position (x, y), m.

    Returns:
      [] float32 distance, m; about ``UNREACHABLE`` or more when no cell near the point
      is reachable.
    """
    return _lookup(lambda r, c: field[r, c], field.shape, resolution, xy)


def lookup_bank(bank: SceneBank, field_index: jax.Array, xy: jax.Array) -> jax.Array:
    """:func:`lookup` in field ``field_index`` ([] int) of ``bank``, reading only 16 cells.

    Under ``vmap`` this gathers 16 values per point instead of copying a whole field.
    """
    return _lookup(
        lambda r, c: bank.geodesic[field_index, r, c],
        bank.geodesic.shape[-2:],
        bank.resolution,
        xy,
    )
