"""Exact geometry against a scene's boxes: footprint collision and ray-cast depth.

All functions work on one robot; ``jax.vmap`` batches them. Boxes are [N, 4] arrays of
(x_min, y_min, x_max, y_max) in m, extruded from the floor to ``WALL_HEIGHT``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from legnav_jax.robots import Camera, Footprint
from legnav_jax.scenes.types import WALL_HEIGHT


def footprint_overlaps(boxes: jax.Array, pose: jax.Array, footprint: Footprint) -> jax.Array:
    """Whether the robot's rectangle at ``pose`` overlaps any box (separating axes).

    Args:
      boxes: [N, 4] scene boxes, m.
      pose: [3] (x, y, yaw) of the body centre; m, m, rad.
      footprint: the robot's rectangle.

    Returns:
      [] bool, True when the interiors intersect (touching edges do not count).
    """
    half_len, half_wid = 0.5 * footprint.length, 0.5 * footprint.width
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    ac, as_ = jnp.abs(c), jnp.abs(s)
    centre = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    half = 0.5 * (boxes[:, 2:] - boxes[:, :2])
    d = centre - pose[:2]
    # Projections on the world axes (the box's own axes) ...
    sep_x = jnp.abs(d[:, 0]) >= half[:, 0] + half_len * ac + half_wid * as_
    sep_y = jnp.abs(d[:, 1]) >= half[:, 1] + half_len * as_ + half_wid * ac
    # ... and on the body axes.
    sep_u = jnp.abs(d[:, 0] * c + d[:, 1] * s) >= half_len + half[:, 0] * ac + half[:, 1] * as_
    sep_v = jnp.abs(-d[:, 0] * s + d[:, 1] * c) >= half_wid + half[:, 0] * as_ + half[:, 1] * ac
    return jnp.any(~(sep_x | sep_y | sep_u | sep_v))


def disc_overlaps(boxes: jax.Array, pose: jax.Array, footprint: Footprint) -> jax.Array:
    """Whether the disc of the footprint's inscribed radius at ``pose`` overlaps any box.

    A navmesh agent's cylinder (Habitat's): the body's ends beyond the radius may pass
    into walls, and the yaw never matters.

    Args:
      boxes: [N, 4] scene boxes, m.
      pose: [3] (x, y, yaw) of the body centre; m, m, rad.
      footprint: the robot's rectangle, of which only the inscribed radius is used.

    Returns:
      [] bool, True when the disc's interior meets a box's interior.
    """
    nearest = jnp.clip(pose[None, :2], boxes[:, :2], boxes[:, 2:])
    gap = jnp.sum((nearest - pose[None, :2]) ** 2, axis=-1)
    return jnp.any(gap < footprint.inscribed_radius**2)


FOOTPRINT_SHAPES = {"box": footprint_overlaps, "disc": disc_overlaps}
"""Collision shapes of the body on the floor: ``box`` (the robot's rectangle, as iGibson
collides the robot's own geometry) or ``disc`` (its inscribed circle, Habitat's navmesh
agent)."""


def swept_overlaps(
    boxes: jax.Array, poses: jax.Array, footprint: Footprint, shape: str = "box"
) -> jax.Array:
    """Whether the footprint (as ``shape``, :data:`FOOTPRINT_SHAPES`) overlaps any box at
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
    """Planar (z-buffer) depth to the nearest box along each column, m.

    Args:
      boxes: [N, 4] scene boxes.
      cam: [3] camera (x, y, yaw).
      tan_cols: [W] column tangents from :func:`column_tangents`.

    Returns:
      [W] forward distance to the first box hit; inf where none is hit, 0 inside a box.
    """
    c, s = jnp.cos(cam[2]), jnp.sin(cam[2])
    # Ray direction for forward component 1: the ray parameter is the z-buffer depth.
    dx = c + tan_cols * s  # image right is the body's -y
    dy = s - tan_cols * c
    tiny = 1e-9
    inv_dx = 1.0 / jnp.where(jnp.abs(dx) < tiny, tiny, dx)
    inv_dy = 1.0 / jnp.where(jnp.abs(dy) < tiny, tiny, dy)
    tx0 = (boxes[None, :, 0] - cam[0]) * inv_dx[:, None]
    tx1 = (boxes[None, :, 2] - cam[0]) * inv_dx[:, None]
    ty0 = (boxes[None, :, 1] - cam[1]) * inv_dy[:, None]
    ty1 = (boxes[None, :, 3] - cam[1]) * inv_dy[:, None]
    t_enter = jnp.maximum(jnp.minimum(tx0, tx1), jnp.minimum(ty0, ty1))
    t_exit = jnp.minimum(jnp.maximum(tx0, tx1), jnp.maximum(ty0, ty1))
    hit = t_exit >= jnp.maximum(t_enter, 0.0)
    t = jnp.where(hit, jnp.maximum(t_enter, 0.0), jnp.inf)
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
      boxes: [N, 4] scene boxes.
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
