"""Exact geometry against a scene's obstacles: footprint collision and ray-cast depth.

All functions work on one robot; ``jax.vmap`` batches them. Obstacles are [N, 6] rows
(x_min, y_min, x_max, y_max, yaw, kind) of :mod:`legnav_jax.scenes.types` (turned boxes
and upright cylinders, extruded from the floor to ``WALL_HEIGHT``); [N, 4] axis-aligned
boxes are accepted too. Every test runs in the obstacle's own frame, where a turned box is
axis-aligned and centred at the origin, so each shape costs a rotation more than an
axis-aligned box and no approximation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from legnav_jax.robots import Camera, Footprint
from legnav_jax.scenes.types import KIND_CYLINDER, WALL_HEIGHT, as_rows


def _frames(boxes: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """(centre [N, 2], half [N, 2], cos yaw [N], sin yaw [N], is_cylinder [N]) of the rows."""
    rows = as_rows(jnp.asarray(boxes))
    centre = 0.5 * (rows[:, 0:2] + rows[:, 2:4])
    half = 0.5 * (rows[:, 2:4] - rows[:, 0:2])
    return centre, half, jnp.cos(rows[:, 4]), jnp.sin(rows[:, 4]), rows[:, 5] == KIND_CYLINDER


def _to_frame(v: jax.Array, c: jax.Array, s: jax.Array) -> jax.Array:
    """[N, 2] world vectors ``v`` ([N, 2] or [2]) in the frames turned by (c, s) ([N])."""
    return jnp.stack([v[..., 0] * c + v[..., 1] * s, -v[..., 0] * s + v[..., 1] * c], -1)


def footprint_overlaps(boxes: jax.Array, pose: jax.Array, footprint: Footprint) -> jax.Array:
    """Whether the robot's rectangle at ``pose`` overlaps any obstacle.

    Boxes by separating axes (the box's two axes and the body's two); cylinders by the
    distance from the cylinder's axis to the nearest point of the rectangle.

    Args:
      boxes: [N, 6] obstacle rows (or [N, 4] axis-aligned boxes), m.
      pose: [3] (x, y, yaw) of the body centre; m, m, rad.
      footprint: the robot's rectangle.

    Returns:
      [] bool, True when the interiors intersect (touching edges do not count).
    """
    half_len, half_wid = 0.5 * footprint.length, 0.5 * footprint.width
    centre, half, cb, sb, round_ = _frames(boxes)
    # The body relative to each box: its centre offset and yaw in the box's frame.
    d = _to_frame(centre - pose[:2], cb, sb)
    c = jnp.cos(pose[2]) * cb + jnp.sin(pose[2]) * sb  # cos(yaw - box yaw)
    s = jnp.sin(pose[2]) * cb - jnp.cos(pose[2]) * sb  # sin(yaw - box yaw)
    ac, as_ = jnp.abs(c), jnp.abs(s)
    # Projections on the box's axes ...
    sep_x = jnp.abs(d[:, 0]) >= half[:, 0] + half_len * ac + half_wid * as_
    sep_y = jnp.abs(d[:, 1]) >= half[:, 1] + half_len * as_ + half_wid * ac
    # ... and on the body's axes.
    sep_u = jnp.abs(d[:, 0] * c + d[:, 1] * s) >= half_len + half[:, 0] * ac + half[:, 1] * as_
    sep_v = jnp.abs(-d[:, 0] * s + d[:, 1] * c) >= half_wid + half[:, 0] * as_ + half[:, 1] * ac
    box_hit = ~(sep_x | sep_y | sep_u | sep_v)
    # A cylinder's axis in the body frame, and its gap to the rectangle.
    axis = _to_frame(centre - pose[:2], jnp.cos(pose[2]), jnp.sin(pose[2]))
    body_half = jnp.array([half_len, half_wid])
    gap = jnp.sum((axis - jnp.clip(axis, -body_half, body_half)) ** 2, axis=-1)
    cylinder_hit = gap < half[:, 0] ** 2
    return jnp.any(jnp.where(round_, cylinder_hit, box_hit))


def disc_overlaps(boxes: jax.Array, pose: jax.Array, footprint: Footprint) -> jax.Array:
    """Whether the disc of the footprint's inscribed radius at ``pose`` overlaps any obstacle.

    A navmesh agent's cylinder (Habitat's): the body's ends beyond the radius may pass
    into walls, and the yaw never matters.

    Args:
      boxes: [N, 6] obstacle rows (or [N, 4] axis-aligned boxes), m.
      pose: [3] (x, y, yaw) of the body centre; m, m, rad.
      footprint: the robot's rectangle, of which only the inscribed radius is used.

    Returns:
      [] bool, True when the disc's interior meets an obstacle's interior.
    """
    centre, half, cb, sb, round_ = _frames(boxes)
    radius = footprint.inscribed_radius
    local = _to_frame(pose[:2] - centre, cb, sb)
    box_hit = jnp.sum((local - jnp.clip(local, -half, half)) ** 2, axis=-1) < radius**2
    cylinder_hit = jnp.sum((pose[:2] - centre) ** 2, axis=-1) < (radius + half[:, 0]) ** 2
    return jnp.any(jnp.where(round_, cylinder_hit, box_hit))


FOOTPRINT_SHAPES = {"box": footprint_overlaps, "disc": disc_overlaps}
"""Collision shapes of the body on the floor: ``box`` (the robot's rectangle, as iGibson
collides the robot's own geometry) or ``disc`` (its inscribed circle, Habitat's navmesh
agent)."""


def swept_overlaps(
    boxes: jax.Array, poses: jax.Array, footprint: Footprint, shape: str = "box"
) -> jax.Array:
    """Whether the footprint (as ``shape``, :data:`FOOTPRINT_SHAPES`) overlaps any obstacle at
    any of ``poses`` ([K, 3]); [] bool."""
    overlaps = FOOTPRINT_SHAPES[shape]
    return jnp.any(jax.vmap(overlaps, (None, 0, None))(boxes, poses, footprint))


def camera_pose(pose: jax.Array, camera: Camera) -> jax.Array:
    """World (x, y, yaw) of the camera mounted ``camera.forward`` ahead of the body centre."""
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    return jnp.stack([pose[0] + camera.forward * c, pose[1] + camera.forward * s, pose[2]])


def column_tangents(width: int, hfov_deg: float) -> jax.Array:
    """[W] tangent of each pixel column's azimuth, positive to the image's right."""
    tan_half = jnp.tan(jnp.deg2rad(hfov_deg) / 2)
    return ((2.0 * (jnp.arange(width) + 0.5) / width) - 1.0) * tan_half


def row_tangents(height: int, width: int, hfov_deg: float) -> jax.Array:
    """[H] tangent of each pixel row's elevation, positive up (square pixels)."""
    tan_half_v = jnp.tan(jnp.deg2rad(hfov_deg) / 2) * height / width
    return (1.0 - 2.0 * (jnp.arange(height) + 0.5) / height) * tan_half_v


def wall_depth(boxes: jax.Array, cam: jax.Array, tan_cols: jax.Array) -> jax.Array:
    """Planar (z-buffer) depth to the nearest obstacle along each column, m.

    Each ray is scaled to forward component 1, so its parameter is the z-buffer depth; a
    box is a slab test in its own frame, a cylinder the smaller root of the ray-circle
    quadratic.

    Args:
      boxes: [N, 6] obstacle rows (or [N, 4] axis-aligned boxes).
      cam: [3] camera (x, y, yaw).
      tan_cols: [W] column tangents from :func:`column_tangents`.

    Returns:
      [W] forward distance to the first obstacle hit; inf where none is hit, 0 inside one.
    """
    centre, half, cb, sb, round_ = _frames(boxes)
    c, s = jnp.cos(cam[2]), jnp.sin(cam[2])
    ray = jnp.stack([c + tan_cols * s, s - tan_cols * c], -1)  # [W, 2]; image right is -y
    # Box: origin and directions in each box's frame, [N, 2] and [W, N, 2].
    origin = _to_frame(cam[:2] - centre, cb, sb)
    direction = _to_frame(ray[:, None, :], cb, sb)
    tiny = 1e-9
    inv = 1.0 / jnp.where(jnp.abs(direction) < tiny, tiny, direction)
    t0 = (-half - origin) * inv
    t1 = (half - origin) * inv
    t_enter = jnp.max(jnp.minimum(t0, t1), axis=-1)
    t_exit = jnp.min(jnp.maximum(t0, t1), axis=-1)
    box_hit = t_exit >= jnp.maximum(t_enter, 0.0)
    box_t = jnp.maximum(t_enter, 0.0)
    # Cylinder: |o + t d|^2 = r^2 with o the camera relative to the axis.
    rel = cam[:2] - centre  # [N, 2]
    a = jnp.sum(ray**2, axis=-1)[:, None]  # [W, 1]
    b = ray @ rel.T  # [W, N]
    cc = jnp.sum(rel**2, axis=-1) - half[:, 0] ** 2  # [N]
    disc = b**2 - a * cc
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    cyl_enter, cyl_exit = (-b - root) / a, (-b + root) / a
    cyl_hit = (disc >= 0.0) & (cyl_exit >= 0.0)
    cyl_t = jnp.maximum(cyl_enter, 0.0)
    hit = jnp.where(round_, cyl_hit, box_hit)
    t = jnp.where(hit, jnp.where(round_, cyl_t, box_t), jnp.inf)
    return jnp.min(t, axis=-1)


def plane_depth(tan_rows: jax.Array, camera_height: float) -> jax.Array:
    """[H] z-buffer depth to the floor (rows below the horizon) or ceiling (above), m."""
    floor = camera_height / jnp.maximum(-tan_rows, 1e-9)
    ceiling = (WALL_HEIGHT - camera_height) / jnp.maximum(tan_rows, 1e-9)
    return jnp.where(tan_rows < 0, floor, ceiling)


def render_depth(
    boxes: jax.Array, pose: jax.Array, camera: Camera, width: int, height: int
) -> jax.Array:
    """Normalised depth image seen from the robot at ``pose``.

    A level pinhole camera, so a box face has the same z-buffer depth in every row of a
    column; floor and ceiling planes bound it. Depth is clipped to the camera's
    [min_depth, max_depth] and mapped to [0, 1] (Habitat's normalised depth).

    Args:
      boxes: [N, 6] obstacle rows (or [N, 4] axis-aligned boxes).
      pose: [3] body (x, y, yaw).
      camera: the robot's camera.
      width, height: image size in pixels (static).

    Returns:
      [height, width] float32 in [0, 1].
    """
    cam = camera_pose(pose, camera)
    walls = wall_depth(boxes, cam, column_tangents(width, camera.hfov_deg))
    planes = plane_depth(row_tangents(height, width, camera.hfov_deg), camera.height)
    depth = jnp.minimum(walls[None, :], planes[:, None])
    depth = jnp.clip(depth, camera.min_depth, camera.max_depth)
    return (depth - camera.min_depth) / (camera.max_depth - camera.min_depth)
