"""Jittable shortest paths on a cost map: an Eikonal distance field and its descent.

:func:`distance_field` solves ``|grad D| = cost`` with ``D = 0`` at the goal on the map's
cells (first-order upwind scheme, the fast-marching stencil), by Jacobi iterations: every
cell at once, in a ``lax.while_loop``, no Python loop over cells or environments. Unlike
an 8-neighbour wavefront (whose octile metric is 8 % long off the axes and makes
staircase paths), the Eikonal field's descent runs straight in open space, so the path
follows the geodesic to within a cell. Starting from infinity, the iterates decrease
monotonically to the solution, and after ``k`` iterations every cell whose upwind
dependency chain is at most ``k`` cells long is final. A path of length ``L`` crosses at
most ``sqrt(2) L / res`` cells, so the loop stops once it has run
``1.5 (D(robot) + margin) / res`` iterations (with ``D(robot)`` the current upper bound)
or the field stops changing, rather than converging the whole map: replanning costs
iterations in proportion to the robot's remaining path, not to the map.

:func:`trace_path` follows the field's descent from a point; :func:`lookahead_point`
is the point a fixed distance along it, which the heading controller steers at.

Grids follow ``legnav_jax.scenes.grid``'s convention (row = y, column = x).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

FAR = 1.0e4
"""Distance of cells the goal cannot reach (same value as the task's ``UNREACHABLE``), m."""


def _shift(field: jax.Array, d_row: int, d_col: int) -> jax.Array:
    """out[i, j] = field[i + d_row, j + d_col], FAR outside the grid."""
    padded = jnp.pad(field, 1, constant_values=FAR)
    rows, cols = field.shape
    return jax.lax.dynamic_slice(padded, (1 + d_row, 1 + d_col), (rows, cols))


def _upwind(a: jax.Array, b: jax.Array, step: jax.Array) -> jax.Array:
    """Upwind solution at a cell from the smaller neighbour value of each of two
    orthogonal directions (``a``, ``b``) at spacing ``step`` (m of cost)."""
    gap = jnp.abs(a - b)
    both = 0.5 * (a + b + jnp.sqrt(jnp.maximum(2.0 * step**2 - gap**2, 0.0)))
    return jnp.where(gap < step, both, jnp.minimum(a, b) + step)


def eikonal_update(field: jax.Array, cost: jax.Array, resolution: float) -> jax.Array:
    """One Jacobi sweep of the upwind Eikonal update on every cell.

    Two stencils, the axis-aligned one (neighbours at one cell) and the diagonal one
    (at sqrt(2) cells), each solved on its own and the smaller kept (the multi-stencil
    scheme): a single stencil errs most half-way between its axes, the pair halves that
    error. Off the grid reads as FAR.

    Args:
      field: [H, W] current distances, m (FAR where unknown).
      cost: [H, W] traversal cost per m (inf: blocked).
      resolution: cell size, m.

    Returns:
      [H, W] the local solution at each cell from its neighbours' values.
    """
    step = resolution * jnp.where(jnp.isfinite(cost), cost, 0.0)
    axes = _upwind(
        jnp.minimum(_shift(field, 0, -1), _shift(field, 0, 1)),
        jnp.minimum(_shift(field, -1, 0), _shift(field, 1, 0)),
        step,
    )
    # A diagonal neighbour counts only when neither cell beside the diagonal is blocked,
    # so the field never leaks between two obstacle cells that touch at a corner.
    wall = jnp.where(jnp.isfinite(cost), 0.0, FAR)

    def diagonal(d_row, d_col):
        beside = jnp.maximum(_shift(wall, d_row, 0), _shift(wall, 0, d_col))
        return jnp.maximum(_shift(field, d_row, d_col), beside)

    diagonals = _upwind(
        jnp.minimum(diagonal(-1, -1), diagonal(1, 1)),
        jnp.minimum(diagonal(-1, 1), diagonal(1, -1)),
        math.sqrt(2.0) * step,
    )
    solved = jnp.minimum(axes, diagonals)
    return jnp.where(jnp.isfinite(cost), jnp.minimum(solved, FAR), FAR)


def goal_seeds(shape: tuple[int, int], resolution: float, goal: jax.Array) -> jax.Array:
    """[H, W] exact distances from the goal ([2], m) at the 3 x 3 cells around it, FAR
    elsewhere: the boundary condition that keeps the field Euclidean near the goal."""
    rows, cols = shape
    x = (jnp.arange(cols) + 0.5) * resolution
    y = (jnp.arange(rows) + 0.5) * resolution
    dist = jnp.hypot(x[None, :] - goal[0], y[:, None] - goal[1])
    gi = jnp.floor(goal[1] / resolution)
    gj = jnp.floor(goal[0] / resolution)
    near = (jnp.abs(jnp.arange(rows)[:, None] - gi) <= 1) & (
        jnp.abs(jnp.arange(cols)[None, :] - gj) <= 1
    )
    return jnp.where(near, dist, FAR).astype(jnp.float32)


def distance_field(
    cost: jax.Array,
    goal: jax.Array,
    resolution: float,
    near: jax.Array | None = None,
    margin: float = 1.0,
    max_iterations: int | None = None,
    tolerance: float = 1e-4,
) -> tuple[jax.Array, jax.Array]:
    """Cost-weighted distance to ``goal`` from every cell (jittable, vmappable).

    Args:
      cost: [H, W] traversal cost per m, >= 1 (inf: blocked).
      goal: [2] goal (x, y), m. Its 3 x 3 cells are seeded with their exact distance
        whatever their cost, so a goal next to a wall stays reachable.
      resolution: cell size, m.
      near: [P, 2] points whose distances the caller needs (the robot and its
        lookahead); the loop stops once they are final (None: converge everywhere).
      margin: distance beyond the nearest point's that must be final too, m.
      max_iterations: hard cap (default ``4 (H + W)``).
      tolerance: the field counts as converged when no cell moves by more, m.

    Returns:
      (field, iterations): [H, W] float32 distances in m (FAR where unreachable), and
      the number of sweeps run.
    """
    rows, cols = cost.shape
    cap = max_iterations or 4 * (rows + cols)
    seeds = goal_seeds(cost.shape, resolution, goal)
    seeded = seeds < FAR

    def sweep(field):
        return jnp.where(seeded, seeds, eikonal_update(field, cost, resolution))

    def needed(field):
        if near is None:
            return jnp.int32(cap)
        bound = jnp.min(jax.vmap(lambda p: bilinear(field, resolution, p))(near))
        sweeps = jnp.ceil(1.5 * (bound + margin) / resolution) + 4
        return jnp.where(bound < 0.5 * FAR, sweeps, cap).astype(jnp.int32)

    def running(loop):
        k, field, changed = loop
        return (k < cap) & changed & (k < needed(field))

    def body(loop):
        k, field, _ = loop
        new = sweep(field)
        return k + 1, new, jnp.max(jnp.abs(new - field)) > tolerance

    k, field, _ = jax.lax.while_loop(running, body, (jnp.int32(0), seeds, jnp.bool_(True)))
    return field, k


def bilinear(field: jax.Array, resolution: float, xy: jax.Array) -> jax.Array:
    """[] the field interpolated bilinearly between cell centres at ``xy`` ([2], m).

    A corner that the goal cannot reach (FAR: a wall) reads as the largest reachable
    corner plus one cell, so the interpolation next to a wall ramps up over a cell
    instead of jumping to FAR, and the descent can slide along the wall. Points off the
    grid read its border.
    """
    rows, cols = field.shape
    u = jnp.clip(xy[0] / resolution - 0.5, 0.0, cols - 1.0)
    v = jnp.clip(xy[1] / resolution - 0.5, 0.0, rows - 1.0)
    j0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, cols - 2)
    i0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, rows - 2)
    fu, fv = u - j0, v - i0
    corners = jnp.stack(
        [field[i0, j0], field[i0, j0 + 1], field[i0 + 1, j0], field[i0 + 1, j0 + 1]]
    )
    reachable = corners < 0.5 * FAR
    fill = jnp.max(jnp.where(reachable, corners, -FAR)) + resolution
    corners = jnp.where(reachable | ~jnp.any(reachable), corners, fill)
    weights = jnp.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv])
    return jnp.sum(weights * corners)


def _gradient(field: jax.Array, resolution: float, xy: jax.Array) -> jax.Array:
    """[2] central-difference gradient of the field's bilinear interpolation at ``xy``."""
    h = 0.5 * resolution

    def at(p):
        return bilinear(field, resolution, p)

    dx = at(xy + jnp.array([h, 0.0])) - at(xy - jnp.array([h, 0.0]))
    dy = at(xy + jnp.array([0.0, h])) - at(xy - jnp.array([0.0, h]))
    return jnp.stack([dx, dy]) / (2 * h)


def trace_path(field: jax.Array, resolution: float, start: jax.Array, steps: int) -> jax.Array:
    """[steps + 1, 2] points down the field's steepest descent from ``start``, each
    half a cell from the last; it stops where the field stops descending (the goal)."""
    step = 0.5 * resolution

    def advance(p, _):
        g = _gradient(field, resolution, p)
        norm = jnp.linalg.norm(g)
        nxt = p - step * g / jnp.maximum(norm, 1e-9)
        here = bilinear(field, resolution, p)
        there = bilinear(field, resolution, nxt)
        nxt = jnp.where((norm > 1e-6) & (there < here), nxt, p)
        return nxt, nxt

    _, points = jax.lax.scan(advance, start, None, length=steps)
    return jnp.concatenate([start[None], points], axis=0)


def lookahead_point(
    field: jax.Array, resolution: float, start: jax.Array, distance: float
) -> jax.Array:
    """[2] the point ``distance`` m (in half-cell steps) down the path from ``start``."""
    steps = max(1, math.ceil(distance / (0.5 * resolution)))
    return trace_path(field, resolution, start, steps)[-1]
