"""Exact geometry against a scene's obstacles: footprint collision and ray-cast depth.

All functions work on one robot; ``jax.vmap`` batches them. Obstacles are [N, 6] rows
(x_min, y_min, x_max, y_max, yaw, kind) of :mod:`legnav_jax.scenes.types` (turned boxes
and upright cylinders, extruded from the floor to ``WALL_HEIGHT``), or [N, 4] axis-aligned
boxes. The static last dimension picks the path: [N, 4] boxes are tested directly in the
world frame (the fast path of every axis-aligned scene, :func:`~legnav_jax.scenes.types.
compact`); [N, 6] rows are tested in each obstacle's own frame, where a turned box is
axis-aligned and centred at the origin: a rotation and a division per ray and obstacle
more, and no approximation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from legnav_jax.robots import Camera, Footprint
from legnav_jax.scenes.types import KIND_CYLINDER, WALL_HEIGHT, as_rows


def _frames(boxes: jax.Array):
    """(cx, cy, hx, hy, cos yaw, sin yaw, is_cylinder), each [N], of obstacle rows: centre,
    half-sizes along the obstacle's own axes, its yaw's cosine and sine. Separate arrays
    rather than trailing axes of 2, which vectorise poorly."""
    rows = as_rows(jnp.asarray(boxes))
    cx, cy = 0.5 * (rows[:, 0] + rows[:, 2]), 0.5 * (rows[:, 1] + rows[:, 3])
    hx, hy = 0.5 * (rows[:, 2] - rows[:, 0]), 0.5 * (rows[:, 3] - rows[:, 1])
    return cx, cy, hx, hy, jnp.cos(rows[:, 4]), jnp.sin(rows[:, 4]), rows[:, 5] == KIND_CYLINDER


def _footprint_overlaps_boxes(boxes: jax.Array, pose: jax.Array, footprint: Footprint) -> jax.Array:
    """:func:`footprint_overlaps` for [N, 4] axis-aligned boxes (world-frame separating
    axes)."""
    half_len, half_wid = 0.5 * footprint.length, 0.5 * footprint.width
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    ac, as_ = jnp.abs(c), jnp.abs(s)
    centre = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    half = 0.5 * (boxes[:, 2:] - boxes[:, :2])
    d = centre - pose[:2]
    sep_x = jnp.abs(d[:, 0]) >= half[:, 0] + half_len * ac + half_wid * as_
    sep_y = jnp.abs(d[:, 1]) >= half[:, 1] + half_len * as_ + half_wid * ac
    sep_u = jnp.abs(d[:, 0] * c + d[:, 1] * s) >= half_len + half[:, 0] * ac + half[:, 1] * as_
    sep_v = jnp.abs(-d[:, 0] * s + d[:, 1] * c) >= half_wid + half[:, 0] * as_ + half[:, 1] * ac
    return jnp.any(~(sep_x | sep_y | sep_u | sep_v))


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
    if boxes.shape[-1] == 4:
        return _footprint_overlaps_boxes(boxes, pose, footprint)
    half_len, half_wid = 0.5 * footprint.length, 0.5 * footprint.width
    cx, cy, hx, hy, cb, sb, round_ = _frames(boxes)
    cp, sp = jnp.cos(pose[2]), jnp.sin(pose[2])
    px, py = cx - pose[0], cy - pose[1]  # each obstacle's centre from the body's
    # Box: the offset and the body's yaw in the box's frame, then separating axes.
    dx, dy = px * cb + py * sb, py * cb - px * sb
    c, s = cp * cb + sp * sb, sp * cb - cp * sb  # cos and sin of (yaw - box yaw)
    ac, as_ = jnp.abs(c), jnp.abs(s)
    sep_x = jnp.abs(dx) >= hx + half_len * ac + half_wid * as_  # the box's axes ...
    sep_y = jnp.abs(dy) >= hy + half_len * as_ + half_wid * ac
    sep_u = jnp.abs(dx * c + dy * s) >= half_len + hx * ac + hy * as_  # ... the body's
    sep_v = jnp.abs(dy * c - dx * s) >= half_wid + hx * as_ + hy * ac
    box_hit = ~(sep_x | sep_y | sep_u | sep_v)
    # Cylinder: its axis in the body frame, and the gap to the rectangle.
    ux, uy = px * cp + py * sp, py * cp - px * sp
    gx = jnp.maximum(jnp.abs(ux) - half_len, 0.0)
    gy = jnp.maximum(jnp.abs(uy) - half_wid, 0.0)
    cylinder_hit = gx**2 + gy**2 < hx**2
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
    radius = footprint.inscribed_radius
    if boxes.shape[-1] == 4:
        nearest = jnp.clip(pose[None, :2], boxes[:, :2], boxes[:, 2:])
        return jnp.any(jnp.sum((nearest - pose[None, :2]) ** 2, axis=-1) < radius**2)
    cx, cy, hx, hy, cb, sb, round_ = _frames(boxes)
    px, py = pose[0] - cx, pose[1] - cy
    lx, ly = px * cb + py * sb, py * cb - px * sb  # the body's centre in each frame
    gx, gy = jnp.maximum(jnp.abs(lx) - hx, 0.0), jnp.maximum(jnp.abs(ly) - hy, 0.0)
    box_hit = gx**2 + gy**2 < radius**2
    cylinder_hit = px**2 + py**2 < (radius + hx) ** 2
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


def _wall_depth_boxes(boxes: jax.Array, cam: jax.Array, tan_cols: jax.Array) -> jax.Array:
    """:func:`wall_depth` for [N, 4] axis-aligned boxes: world-frame slabs, one division
    per ray."""
    c, s = jnp.cos(cam[2]), jnp.sin(cam[2])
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
    return jnp.min(jnp.where(hit, jnp.maximum(t_enter, 0.0), jnp.inf), axis=-1)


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
    if boxes.shape[-1] == 4:
        return _wall_depth_boxes(boxes, cam, tan_cols)
    cx, cy, hx, hy, cb, sb, round_ = _frames(boxes)
    c, s = jnp.cos(cam[2]), jnp.sin(cam[2])
    # Ray directions [W] (image right is -y), then in each obstacle's frame [W, N]; the
    # x and y parts stay separate arrays (a trailing axis of 2 vectorises poorly).
    rx, ry = (c + tan_cols * s)[:, None], (s - tan_cols * c)[:, None]
    dx, dy = rx * cb + ry * sb, ry * cb - rx * sb
    px, py = cam[0] - cx, cam[1] - cy
    ox, oy = px * cb + py * sb, py * cb - px * sb  # the camera in each frame, [N]
    # Box: slabs [-h, h] in its frame.
    tiny = 1e-9
    inv_x = 1.0 / jnp.where(jnp.abs(dx) < tiny, tiny, dx)
    inv_y = 1.0 / jnp.where(jnp.abs(dy) < tiny, tiny, dy)
    tx0, tx1 = (-hx - ox) * inv_x, (hx - ox) * inv_x
    ty0, ty1 = (-hy - oy) * inv_y, (hy - oy) * inv_y
    t_enter = jnp.maximum(jnp.minimum(tx0, tx1), jnp.minimum(ty0, ty1))
    t_exit = jnp.minimum(jnp.maximum(tx0, tx1), jnp.maximum(ty0, ty1))
    box_hit = t_exit >= jnp.maximum(t_enter, 0.0)
    # Cylinder: |o + t d|^2 = r^2 (a rotation keeps lengths, so the frame's o and d do).
    a = rx**2 + ry**2  # [W, 1]
    b = ox * dx + oy * dy
    disc = b**2 - a * (ox**2 + oy**2 - hx**2)
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    inv_a = 1.0 / a
    cyl_enter, cyl_exit = (-b - root) * inv_a, (-b + root) * inv_a
    cyl_hit = (disc >= 0.0) & (cyl_exit >= 0.0)
    hit = jnp.where(round_, cyl_hit, box_hit)
    t = jnp.maximum(jnp.where(round_, cyl_enter, t_enter), 0.0)
    return jnp.min(jnp.where(hit, t, jnp.inf), axis=-1)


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
