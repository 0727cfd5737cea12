"""Scene obstacles in an MJX model's slot geoms, placed anew at every navigation step.

A robot's model (:func:`legnav_jax.envs.mjx_robot.make_robot`) has ``K`` wall slots, box
geoms ``wall0 ..``, and ``P`` pillar slots, upright capsules ``pillar0 ..``
(:func:`legnav_jax.robot_model.add_pillar_slots`), all in the world body and extruded from
the floor to ``WALL_HEIGHT``. For the robot at ``centre``:

* **boxes** (kind box, any yaw) are clipped, each in its own frame, to the square of
  half-size ``window`` around the robot, and the ``K`` nearest go into the wall slots
  with their yaw (:func:`nearest_walls`);
* **cylinders** whose discs meet the window go into the pillar slots whole, the ``P``
  nearest first (:func:`nearest_pillars`): MJX has no box-cylinder collision, and a
  capsule whose segment runs from the floor to ``WALL_HEIGHT`` is the cylinder exactly
  between the two (its round ends lie under the floor and above the walls). MJX collides
  capsules with spheres, capsules, boxes and meshes, every geom type that a robot's wall
  colliders have (:data:`legnav_jax.robot_model.MJX_BOX_COLLIDERS`);
* unused slots are parked beyond every scene (:func:`legnav_jax.robot_model.parked_xy`).

:func:`place_slots` writes both into a model (position, orientation, size and the
bounding radius MJX's broadphase ranks pairs by).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from legnav_jax import robot_model
from legnav_jax.scenes.types import KIND_BOX, KIND_CYLINDER, WALL_HEIGHT, as_rows


class SlotPlacement(NamedTuple):
    """Where slot geoms stand for one navigation step.

    Attributes:
      pos: [S, 3] geom centres, m (world frame).
      quat: [S, 4] geom orientations, unit quaternions (w, x, y, z): turns about z.
      size: [S, 3] geom sizes as MuJoCo reads them, m: a box's half-sizes, a capsule's
        (radius, half-length of its segment, 0).
      rbound: [S] bounding-sphere radii, m (MJX's broadphase ranks pairs by them).
    """

    pos: jax.Array
    quat: jax.Array
    size: jax.Array
    rbound: jax.Array


def _turn(xy: jax.Array, cos: jax.Array, sin: jax.Array) -> jax.Array:
    """[..., 2] points ``xy`` turned about the origin by the angle of (``cos``, ``sin``)."""
    x, y = xy[..., 0], xy[..., 1]
    return jnp.stack([cos * x - sin * y, sin * x + cos * y], -1)


def _yaw_quat(yaw: jax.Array) -> jax.Array:
    """[..., 4] unit quaternions (w, x, y, z) of turns by ``yaw`` [...] (rad) about z."""
    zero = jnp.zeros_like(yaw)
    return jnp.stack([jnp.cos(0.5 * yaw), zero, zero, jnp.sin(0.5 * yaw)], -1)


def _nearest(dist: jax.Array, num_slots: int) -> tuple[jax.Array, jax.Array]:
    """([S] indices of the ``num_slots`` smallest of ``dist`` [N], nearest first; [S]
    bool: finite, so a slot is used); with fewer than S rows the rest are unused."""
    n = dist.shape[0]
    if n < num_slots:
        dist = jnp.concatenate([dist, jnp.full(num_slots - n, jnp.inf, dist.dtype)])
    neg_dist, idx = jax.lax.top_k(-dist, num_slots)
    return jnp.minimum(idx, n - 1), jnp.isfinite(neg_dist)


def _parked(num_slots: int, row: int, size: tuple[float, ...], rbound: float) -> SlotPlacement:
    """Unused slots in row ``row`` of :func:`legnav_jax.robot_model.parked_xy`, upright,
    of geom size ``size`` [3] and bounding radius ``rbound`` (m), on the floor like the
    used ones."""
    xy = jnp.asarray(robot_model.parked_xy(num_slots, row))
    return SlotPlacement(
        pos=jnp.concatenate([xy, jnp.full((num_slots, 1), 0.5 * WALL_HEIGHT)], -1),
        quat=jnp.broadcast_to(jnp.array([1.0, 0.0, 0.0, 0.0]), (num_slots, 4)),
        size=jnp.broadcast_to(jnp.asarray(size, jnp.float32), (num_slots, 3)),
        rbound=jnp.full(num_slots, rbound, jnp.float32),
    )


def _choose(used: jax.Array, placed: SlotPlacement, parked: SlotPlacement) -> SlotPlacement:
    return jax.tree_util.tree_map(
        lambda a, b: jnp.where(used.reshape(used.shape + (1,) * (a.ndim - 1)), a, b),
        placed,
        parked,
    )


def nearest_walls(
    boxes: jax.Array, centre: jax.Array, window: float, num_slots: int
) -> SlotPlacement:
    """The scene's boxes clipped to a window around ``centre``, nearest first.

    Each box is clipped in its own frame (the world turned by its yaw): the window there
    is the square of half-size ``window`` around ``centre`` with the box's axes, so the
    clipped part is again a box of that yaw (for yaw 0 the world's window, exactly).
    Cylinder rows are left to :func:`nearest_pillars`.

    Args:
      boxes: [N, 6] obstacle rows (x_min, y_min, x_max, y_max, yaw, kind), m and rad, or
        [N, 4] axis-aligned boxes (:func:`legnav_jax.scenes.types.as_rows`).
      centre: [2] robot (x, y), m.
      window: half-size of the square window, m.
      num_slots: K, the number of wall slots (static).

    Returns:
      The [K] box geoms (half-height ``WALL_HEIGHT / 2`` on the floor); slots with no box
      in the window are parked beyond every scene.
    """
    rows = as_rows(boxes)
    lo, hi, yaw = rows[:, 0:2], rows[:, 2:4], rows[:, 4]
    cos, sin = jnp.cos(yaw), jnp.sin(yaw)
    # In the box's frame (the world turned by -yaw about the origin) the box is axis-
    # aligned with its centre moved by this shift; for yaw 0 the shift is exactly 0.
    mid = 0.5 * (lo + hi)
    shift = _turn(mid, cos, -sin) - mid
    here = _turn(centre, cos, -sin)  # [N, 2] the robot in each box's frame
    lo = jnp.maximum(lo + shift, here - window)
    hi = jnp.minimum(hi + shift, here + window)
    inside = jnp.all(hi > lo, axis=-1) & (rows[:, 5] == KIND_BOX)
    gap = jnp.maximum(jnp.maximum(lo - here, here - hi), 0.0)
    idx, used = _nearest(jnp.where(inside, jnp.linalg.norm(gap, axis=-1), jnp.inf), num_slots)
    half_height = jnp.full((num_slots, 1), 0.5 * WALL_HEIGHT)
    xy = _turn(0.5 * (lo[idx] + hi[idx]), cos[idx], sin[idx])
    size = jnp.concatenate([0.5 * (hi[idx] - lo[idx]), half_height], -1)
    placed = SlotPlacement(
        pos=jnp.concatenate([xy, half_height], -1),
        quat=_yaw_quat(yaw[idx]),
        size=size,
        rbound=jnp.linalg.norm(size, axis=-1),
    )
    parked_size = (0.1, 0.1, 0.5 * WALL_HEIGHT)
    parked = _parked(num_slots, 0, parked_size, float(np.linalg.norm(parked_size)))
    return _choose(used, placed, parked)


def nearest_pillars(
    boxes: jax.Array, centre: jax.Array, window: float, num_slots: int
) -> SlotPlacement:
    """The scene's cylinders whose discs meet a window around ``centre``, nearest first,
    as upright capsules whose segments run from the floor to ``WALL_HEIGHT``: between
    the two, each is its cylinder exactly (the round ends lie under the floor and above
    the walls). Cylinders are not clipped; box rows are left to :func:`nearest_walls`.

    Args:
      boxes: [N, 6] obstacle rows (x_min, y_min, x_max, y_max, yaw, kind), m and rad, or
        [N, 4] axis-aligned boxes (none of them a cylinder).
      centre: [2] robot (x, y), m.
      window: half-size of the square window, m.
      num_slots: P, the number of pillar slots (static).

    Returns:
      The [P] capsule geoms; slots with no cylinder in the window are parked beyond every
      scene.
    """
    rows = as_rows(boxes)
    mid = 0.5 * (rows[:, 0:2] + rows[:, 2:4])
    radius = 0.5 * (rows[:, 2] - rows[:, 0])
    beyond = jnp.maximum(jnp.abs(mid - centre) - window, 0.0)  # disc centre to the window
    meets = (jnp.linalg.norm(beyond, axis=-1) < radius) & (rows[:, 5] == KIND_CYLINDER)
    gap = jnp.maximum(jnp.linalg.norm(mid - centre, axis=-1) - radius, 0.0)
    idx, used = _nearest(jnp.where(meets, gap, jnp.inf), num_slots)
    half_height = 0.5 * WALL_HEIGHT
    placed = SlotPlacement(
        pos=jnp.concatenate([mid[idx], jnp.full((num_slots, 1), half_height)], -1),
        quat=_yaw_quat(jnp.zeros(num_slots)),
        size=jnp.stack([radius[idx], jnp.full(num_slots, half_height), jnp.zeros(num_slots)], -1),
        rbound=radius[idx] + half_height,
    )
    thin = robot_model.PARKED_PILLAR_RADIUS
    parked = _parked(num_slots, 1, (thin, half_height, 0.0), thin + half_height)
    return _choose(used, placed, parked)


def place_slots(
    model: mjx.Model,
    wall_ids: np.ndarray,
    pillar_ids: np.ndarray,
    boxes: jax.Array,
    centre: jax.Array,
    window: float,
) -> mjx.Model:
    """``model`` with its wall slots ([K] geom ids) on the boxes and its pillar slots ([P]
    geom ids, P may be 0) on the cylinders nearest ``centre`` ([2], m) within ``window``
    (m): :func:`nearest_walls`, :func:`nearest_pillars`. ``boxes``: [N, 6] or [N, 4]."""
    placements = [nearest_walls(boxes, centre, window, len(wall_ids))]
    if len(pillar_ids):
        placements.append(nearest_pillars(boxes, centre, window, len(pillar_ids)))
    ids = jnp.asarray(np.concatenate([wall_ids, pillar_ids]))
    slots = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *placements)
    return model.replace(
        geom_pos=model.geom_pos.at[ids].set(slots.pos),
        geom_quat=model.geom_quat.at[ids].set(slots.quat),
        geom_size=model.geom_size.at[ids].set(slots.size),
        geom_rbound=model.geom_rbound.at[ids].set(slots.rbound),
    )
