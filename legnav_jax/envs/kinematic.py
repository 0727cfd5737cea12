"""The kinematic backend of *Rethinking Sim2Real*: the body moves by the command.

One control step (1 s by default) integrates the achieved body twist exactly over SE(2)
(constant (vx, vy, wz) over the step: the closed-form arc, which Euler integration
``pose += R(yaw) v dt`` approaches with small steps), checks the robot's footprint at
``substeps`` poses along the arc against the scene's boxes, and on contact applies a
collision response: by default it reverts to the previous pose and counts a collision
(no sliding), as the paper's Habitat setup does. The body collides as its footprint's
rectangle or, as a navmesh agent, as the rectangle's inscribed disc; revert-and-box and
slide-and-disc are the two kinematic implementations of the transfer study
(:mod:`legnav_jax.study.transfer`), as the paper crosses Habitat and iGibson.

The paper's kinematic simulator never falls. ``fall_on_collision`` adds the one effect of
contact that a legged robot shows and a navmesh does not: a step with a collision ends in
a fall with that probability (``experiments/fall_contact.py`` measures it in the MJX
backend, where every fall of a kinematic policy followed a wall contact).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax import actuation
from legnav_jax.actuation import PRESETS, ActuationModel
from legnav_jax.envs.factors import NOMINAL_PRIVILEGED
from legnav_jax.envs.types import Motion, MotionOptions
from legnav_jax.robots import Footprint, Robot
from legnav_jax.scenes.geometry import FOOTPRINT_SHAPES, swept_overlaps


@struct.dataclass
class KinematicState:
    """Backend state of one robot.

    Attributes:
      pose: [3] body (x, y, yaw); m, m, rad.
      boxes: [N, 6] the scene's obstacle rows, or [N, 4] axis-aligned boxes
        (:mod:`legnav_jax.scenes.types`), m.
      actuation: the actuation model's state.
    """

    pose: jax.Array
    boxes: jax.Array
    actuation: object


def _sinc(x: jax.Array) -> jax.Array:
    """sin(x) / x, smooth at 0."""
    return jnp.sinc(x / jnp.pi)


def integrate_twist(pose: jax.Array, twist: jax.Array, t: jax.Array) -> jax.Array:
    """Pose after moving with constant body twist for time ``t``.

    Args:
      pose: [3] start (x, y, yaw); m, m, rad.
      twist: [3] body-frame (vx, vy, wz); m/s, m/s, rad/s.
      t: [...] durations, s.

    Returns:
      [..., 3] poses; yaw is wrapped to [-pi, pi).
    """
    vx, vy, wz = twist[0], twist[1], twist[2]
    a = wz * t
    s = t * _sinc(a)  # sin(a) / wz
    c = t * 0.5 * a * _sinc(0.5 * a) ** 2  # (1 - cos a) / wz
    dx_b = vx * s - vy * c
    dy_b = vx * c + vy * s
    cy, sy = jnp.cos(pose[2]), jnp.sin(pose[2])
    yaw = jnp.mod(pose[2] + a + jnp.pi, 2 * jnp.pi) - jnp.pi
    return jnp.stack([pose[0] + cy * dx_b - sy * dy_b, pose[1] + sy * dx_b + cy * dy_b, yaw], -1)


Overlaps = Callable[[jax.Array, jax.Array], jax.Array]
"""(boxes [N, 6], poses [K, 3]) -> [] bool: whether the body meets an obstacle at any pose."""

CollisionResponse = Callable[[jax.Array, jax.Array, jax.Array, Overlaps, jax.Array], jax.Array]
"""(boxes [N, 6], pose [3], twist [3], overlaps, times [K]) -> pose after a collision."""


def revert(boxes, pose, twist, overlaps, times):
    """On contact the robot stays where it was (the paper's setting)."""
    del boxes, twist, overlaps, times
    return pose


def slide(boxes, pose, twist, overlaps, times):
    """On contact the robot keeps the world-x or the world-y part of the motion if either is free.

    Habitat's navmesh ``try_step`` slides along walls in the same spirit; the yaw change
    is kept when it is free of contact too, otherwise dropped.
    """
    end = integrate_twist(pose, twist, times[-1])
    candidates = jnp.stack(
        [
            jnp.stack([end[0], pose[1], end[2]]),
            jnp.stack([pose[0], end[1], end[2]]),
            jnp.stack([end[0], pose[1], pose[2]]),
            jnp.stack([pose[0], end[1], pose[2]]),
        ]
    )
    frac = (times / times[-1])[:, None]

    def free(target):
        path = pose + frac * jnp.concatenate([target[:2] - pose[:2], target[2:] - pose[2:]])
        return ~overlaps(boxes, path)

    ok = jax.vmap(free)(candidates)
    first = jnp.argmax(ok)
    return jnp.where(jnp.any(ok), candidates[first], pose)


COLLISION_RESPONSES: dict[str, CollisionResponse] = {"revert": revert, "slide": slide}


@dataclasses.dataclass(frozen=True)
class KinematicBackend:
    """Kinematic motion backend (implements :class:`legnav_jax.envs.types.MotionBackend`).

    Attributes:
      footprint: the robot's rectangle used for collision.
      actuation: actuation model applied once per control step to the command.
      control_dt: duration of one control step, s (the paper's policy runs at 1 Hz).
      substeps: poses along the step at which the footprint is checked; at 0.5 m/s and
        8 substeps the body advances at most 6.25 cm between checks, less than any wall.
      response: what happens on contact (:func:`revert` or :func:`slide`).
      shape: the body's collision shape, ``box`` (the footprint's rectangle) or ``disc``
        (its inscribed circle, a navmesh agent's cylinder); see
        :data:`~legnav_jax.scenes.geometry.FOOTPRINT_SHAPES`.
      fall_on_collision: probability in [0, 1] that a step with a collision ends in a fall
        (0: the paper's simulator, which never falls).
    """

    footprint: Footprint
    actuation: ActuationModel = PRESETS["none"]
    control_dt: float = 1.0
    substeps: int = 8
    response: CollisionResponse = revert
    fall_on_collision: float = 0.0
    shape: str = "box"

    def __post_init__(self):
        if self.shape not in FOOTPRINT_SHAPES:
            raise ValueError(
                f"unknown footprint shape {self.shape!r}; use one of {', '.join(FOOTPRINT_SHAPES)}"
            )
        if not 0.0 <= self.fall_on_collision <= 1.0:
            raise ValueError(
                f"fall_on_collision is a probability in [0, 1], got {self.fall_on_collision}"
            )

    def _overlaps(self, boxes: jax.Array, poses: jax.Array) -> jax.Array:
        return swept_overlaps(boxes, poses, self.footprint, self.shape)

    def init(self, params, key, boxes, pose) -> KinematicState:
        del params, key
        return KinematicState(
            pose=jnp.asarray(pose, jnp.float32),
            boxes=jnp.asarray(boxes, jnp.float32),
            actuation=self.actuation.init(),
        )

    def pose(self, bstate: KinematicState) -> jax.Array:
        return bstate.pose

    def factors(self, params, bstate: KinematicState) -> jax.Array:
        """[17] the nominal environment factors: a kinematic body has no physics to vary."""
        del params, bstate
        return jnp.asarray(NOMINAL_PRIVILEGED, jnp.float32)

    def move(self, params, bstate: KinematicState, v_cmd, key):
        del params
        actuation, twist = self.actuation.apply(bstate.actuation, v_cmd, key)
        invalid = ~jnp.all(jnp.isfinite(twist))
        twist = jnp.where(invalid, 0.0, twist)
        times = self.control_dt * (jnp.arange(1, self.substeps + 1) / self.substeps)
        path = jax.vmap(integrate_twist, (None, None, 0))(bstate.pose, twist, times)
        collided = self._overlaps(bstate.boxes, path)
        after_contact = self.response(bstate.boxes, bstate.pose, twist, self._overlaps, times)
        pose = jnp.where(collided, after_contact, path[-1])
        fell = jnp.zeros((), bool)
        if self.fall_on_collision > 0.0:
            # A key of its own, so the actuation model's draws are those of a run without it.
            draw = jax.random.uniform(jax.random.fold_in(key, 1))
            fell = collided & (draw < self.fall_on_collision)
        motion = Motion(pose=pose, collided=collided, fell=fell, invalid=invalid)
        return bstate.replace(pose=pose, actuation=actuation), motion


def make_backend(
    robot: Robot, options: MotionOptions, cylinders: bool = True
) -> tuple[KinematicBackend, None]:
    """The kinematic backend of ``robot`` (registry factory; it has no params pytree).

    Reads ``options.noise``, ``control_dt``, ``collision_response``,
    ``footprint_shape``, ``collision_fall_prob``, ``randomization`` (which must be
    ``none``) and ``measured_model`` (which must be empty); the dynamic backend's
    ``physics`` does not concern it.

    Raises:
      ValueError: an unknown collision response or noise model, or a randomisation of
        physical factors, which a kinematic body does not have.
    """
    if options.randomization != "none":
        raise ValueError(
            f"randomization {options.randomization!r} varies physical factors (friction, "
            "payload, motors, terrain) that the kinematic backend does not simulate; use "
            "--sim dynamic, or --noise for the kinematic backend's actuation noise"
        )
    if options.measured_model:
        raise ValueError(
            f"measured model {options.measured_model!r} is a rigid-body model that only the "
            "dynamic backend simulates; use --sim dynamic"
        )
    if options.noise != "none" and abs(options.control_dt - 1.0) > 1e-9:
        raise ValueError(
            f"actuation noise {options.noise!r} is a model of 1 s navigation steps; "
            f"control_dt={options.control_dt} s would apply it once per shorter step. Use "
            "--noise none (or the dynamic backend) at other control rates"
        )
    if options.collision_response not in COLLISION_RESPONSES:
        raise ValueError(
            f"unknown collision_response {options.collision_response!r}; "
            f"use one of {', '.join(COLLISION_RESPONSES)}"
        )
    backend = KinematicBackend(
        footprint=robot.footprint,
        actuation=actuation.load(options.noise),
        control_dt=options.control_dt,
        response=COLLISION_RESPONSES[options.collision_response],
        fall_on_collision=options.collision_fall_prob,
        shape=options.footprint_shape,
    )
    return backend, None
