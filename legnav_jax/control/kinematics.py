"""Closed-form kinematics of a 3-DoF quadruped leg (abduction, hip, knee); jittable.

Conventions (Unitree and Spot alike): the abduction joint turns about the trunk's x axis,
hip and knee about the thigh's y axis; positive hip angles swing the foot backwards and
the knee bends with negative angles. The thigh sits ``side * abduction_offset`` beside the
abduction axis; the knee is at (``knee_forward``, 0, -``thigh``) in the thigh frame and
the foot centre ``calf`` below the knee. Positions are relative to the abduction joint,
in the trunk frame, m.

The planar part treats the thigh as one link of length ``L2 = hypot(knee_forward,
thigh)`` turned by ``delta = atan2(knee_forward, thigh)``, so the same formulas cover
Spot's forward knee and the Unitree legs (``delta = 0``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax import robot_model
from legnav_jax.robot_model import LegGeometry

_EPS = 1e-9


def foot_position(q: jax.Array, side: jax.Array, leg: LegGeometry) -> jax.Array:
    """Forward kinematics of one leg.

    Args:
      q: [3] (abduction, hip, knee) angles, rad.
      side: [] +1 for a left leg, -1 for a right leg.
      leg: the leg dimensions.

    Returns:
      [3] foot-centre position relative to the abduction joint, trunk frame, m.
    """
    q0, q1, q2 = q[0], q[1], q[2]
    x = leg.knee_forward * jnp.cos(q1) - leg.thigh * jnp.sin(q1) - leg.calf * jnp.sin(q1 + q2)
    z = -leg.knee_forward * jnp.sin(q1) - leg.thigh * jnp.cos(q1) - leg.calf * jnp.cos(q1 + q2)
    l1 = side * leg.abduction_offset
    c0, s0 = jnp.cos(q0), jnp.sin(q0)
    return jnp.stack([x, l1 * c0 - z * s0, l1 * s0 + z * c0])


def leg_ik(p: jax.Array, side: jax.Array, leg: LegGeometry) -> jax.Array:
    """Inverse kinematics of one leg (knee-backward branch, foot below the hip).

    Unreachable targets give the nearest stretched or folded pose: the acos argument is
    clamped to [-1, 1], so the result stays finite under jit.

    Args:
      p: [3] foot-centre target relative to the abduction joint, trunk frame, m.
      side: [] +1 for a left leg, -1 for a right leg.
      leg: the leg dimensions.

    Returns:
      [3] (abduction, hip, knee) angles, rad.
    """
    l1 = side * leg.abduction_offset
    px, py, pz = p[0], p[1], p[2]
    # Abduction: (py, pz) is the planar leg's (l1, z) turned by q0 about x.
    z = -jnp.sqrt(jnp.maximum(py**2 + pz**2 - l1**2, _EPS))
    q0 = jnp.arctan2(pz, py) - jnp.arctan2(z, l1)
    q0 = jnp.arctan2(jnp.sin(q0), jnp.cos(q0))
    # Planar two-link in the thigh plane, with the thigh turned by delta.
    l2 = jnp.hypot(leg.knee_forward, leg.thigh)
    l3 = leg.calf
    delta = jnp.arctan2(leg.knee_forward, leg.thigh)
    cos_knee = (px**2 + z**2 - l2**2 - l3**2) / (2.0 * l2 * l3)
    knee = -jnp.arccos(jnp.clip(cos_knee, -1.0, 1.0))
    hip = jnp.arctan2(-px, -z) - jnp.arctan2(l3 * jnp.sin(knee), l2 + l3 * jnp.cos(knee))
    return jnp.stack([q0, hip + delta, knee - delta])


def foot_jacobian(q: jax.Array, side: jax.Array, leg: LegGeometry) -> jax.Array:
    """[3, 3] d foot_position / d q of one leg, m/rad (rows x, y, z; columns joints)."""
    return jax.jacfwd(foot_position)(q, side, leg)


def legs_fk(q: jax.Array, sides: jax.Array, leg: LegGeometry) -> jax.Array:
    """[4, 3] foot positions relative to each abduction joint for q [4, 3]."""
    return jax.vmap(foot_position, (0, 0, None))(q, sides, leg)


def legs_ik(p: jax.Array, sides: jax.Array, leg: LegGeometry) -> jax.Array:
    """[4, 3] joint angles for foot targets p [4, 3] relative to each abduction joint."""
    return jax.vmap(leg_ik, (0, 0, None))(p, sides, leg)


def legs_jacobian(q: jax.Array, sides: jax.Array, leg: LegGeometry) -> jax.Array:
    """[4, 3, 3] foot Jacobians for q [4, 3]."""
    return jax.vmap(foot_jacobian, (0, 0, None))(q, sides, leg)


@struct.dataclass
class HeadingFrame:
    """The trunk's state in its heading frame (yaw-aligned, level, at the trunk).

    Attributes:
      yaw: [] trunk yaw in the world, rad.
      tilt: [3, 3] rotation from the trunk frame to the heading frame (roll and pitch).
      velocity: [3] trunk linear velocity in the heading frame, m/s.
      yaw_rate: [] yaw rate about the world's z axis, rad/s.
      roll: [] rad.
      pitch: [] rad.
    """

    yaw: jax.Array
    tilt: jax.Array
    velocity: jax.Array
    yaw_rate: jax.Array
    roll: jax.Array
    pitch: jax.Array


def quat_to_matrix(quat: jax.Array) -> jax.Array:
    """[3, 3] rotation matrix of a unit quaternion [4] (w, x, y, z)."""
    w, x, y, z = quat / jnp.linalg.norm(quat)
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def yaw_matrix(yaw: jax.Array) -> jax.Array:
    """[3, 3] rotation about z by ``yaw`` rad."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero, one = jnp.zeros_like(yaw), jnp.ones_like(yaw)
    return jnp.array([[c, -s, zero], [s, c, zero], [zero, zero, one]])


def heading_frame(qpos: jax.Array, qvel: jax.Array) -> HeadingFrame:
    """Trunk yaw, tilt and velocities from a floating-base ``qpos`` [19] and ``qvel`` [18]."""
    rot = quat_to_matrix(qpos[robot_model.ROOT_QUAT])
    yaw = jnp.arctan2(rot[1, 0], rot[0, 0])
    to_heading = yaw_matrix(yaw).T
    tilt = to_heading @ rot
    omega_world = rot @ qvel[robot_model.ROOT_ANGVEL]
    return HeadingFrame(
        yaw=yaw,
        tilt=tilt,
        velocity=to_heading @ qvel[robot_model.ROOT_LINVEL],
        yaw_rate=omega_world[2],
        roll=jnp.arctan2(tilt[2, 1], tilt[2, 2]),
        pitch=jnp.arcsin(jnp.clip(-tilt[2, 0], -1.0, 1.0)),
    )


def standing_height(joints: tuple[float, float, float], leg: LegGeometry) -> float:
    """Trunk height over a flat floor with every leg at ``joints`` and the feet on it, m."""
    foot = foot_position(jnp.asarray(joints, jnp.float32), jnp.float32(1.0), leg)
    return float(-foot[2]) + leg.foot_radius
