"""Closed-form leg kinematics against C MuJoCo, and IK(FK(q)) = q."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from legnav_jax import robot_model
from legnav_jax.control import kinematics

ROBOTS = ("a1", "aliengo", "spot")


@pytest.fixture(scope="module", params=ROBOTS)
def model(request):
    mj_model = robot_model.load_mj_model(request.param)
    return request.param, mj_model, robot_model.leg_geometry(mj_model)


def _random_joints(mj_model, n, seed):
    limits = mj_model.jnt_range[1 : 1 + robot_model.JOINTS_PER_LEG]
    rng = np.random.default_rng(seed)
    return rng.uniform(limits[:, 0], limits[:, 1], (n, robot_model.JOINTS_PER_LEG)).astype(
        np.float32
    )


def test_fk_matches_mujoco(model):
    _, mj_model, leg = model
    data = mujoco.MjData(mj_model)
    q = _random_joints(mj_model, robot_model.NUM_LEGS, seed=1)
    data.qpos[robot_model.ROOT_POS] = 0.0
    data.qpos[robot_model.ROOT_QUAT] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[robot_model.JOINT_QPOS] = q.reshape(-1)
    mujoco.mj_kinematics(mj_model, data)
    feet = data.geom_xpos[robot_model.geom_ids(mj_model, robot_model.FOOT_GEOMS)]
    fk = kinematics.legs_fk(jnp.asarray(q), jnp.asarray(robot_model.LEG_SIDE), leg)
    np.testing.assert_allclose(np.asarray(fk) + leg.hip_positions(), feet, atol=1e-5)


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_ik_inverts_fk_within_range(model, side):
    _, mj_model, leg = model
    q = _random_joints(mj_model, 2000, seed=2)
    sides = jnp.full(q.shape[0], side)
    p = jax.vmap(kinematics.foot_position, (0, 0, None))(jnp.asarray(q), sides, leg)
    # The IK's branch: the foot below the abduction axis (in the thigh plane). Half the
    # hip range of the Unitree legs (up to 4.19 rad) puts the foot above it instead.
    thigh_plane_z = (
        -leg.knee_forward * np.sin(q[:, 1])
        - leg.thigh * np.cos(q[:, 1])
        - leg.calf * np.cos(q[:, 1] + q[:, 2])
    )
    below = thigh_plane_z < -1e-3
    assert below.sum() > 500
    q_ik = jax.jit(jax.vmap(kinematics.leg_ik, (0, 0, None)), static_argnums=2)(p, sides, leg)
    np.testing.assert_allclose(np.asarray(q_ik)[below], q[below], atol=2e-3)


def test_standing_pose_gives_published_height(model):
    name, _, leg = model
    pose = robot_model.standing_pose(name)
    q = jnp.asarray(pose.joint_vector().reshape(robot_model.NUM_LEGS, -1))
    feet = kinematics.legs_fk(q, jnp.asarray(robot_model.LEG_SIDE), leg)
    height = -np.asarray(feet[:, 2]) + leg.foot_radius
    # DESIGN.md's table rounds to 0.01 m: A1 0.269, Aliengo 0.336, Spot 0.464 by FK.
    np.testing.assert_allclose(height, pose.height, atol=0.01)


def test_ik_is_finite_for_unreachable_targets(model):
    _, _, leg = model
    far = jnp.array([0.0, 0.0, -5.0])  # beyond the stretched leg
    near = jnp.array([0.0, 0.0, 0.0])  # at the hip
    for p in (far, near):
        q = kinematics.leg_ik(p, jnp.float32(1.0), leg)
        assert np.all(np.isfinite(np.asarray(q)))
    # Stretched straight down: knee at 0 (its clamp), foot under the thigh.
    q = kinematics.leg_ik(far, jnp.float32(1.0), leg)
    assert abs(float(q[2]) + np.arctan2(leg.knee_forward, leg.thigh)) < 1e-3


def test_jacobian_matches_finite_differences(model):
    _, mj_model, leg = model
    q = jnp.asarray(_random_joints(mj_model, 1, seed=3)[0], jnp.float32)
    side = jnp.float32(-1.0)
    jac = np.asarray(kinematics.foot_jacobian(q, side, leg))
    eps = 1e-3
    for j in range(3):
        dq = jnp.zeros(3).at[j].set(eps)
        fd = (
            kinematics.foot_position(q + dq, side, leg)
            - kinematics.foot_position(q - dq, side, leg)
        ) / (2 * eps)
        np.testing.assert_allclose(jac[:, j], np.asarray(fd), atol=2e-3)


def test_heading_frame_of_a_tilted_turned_trunk():
    yaw, pitch = 0.7, 0.2
    # Quaternion of R = Rz(yaw) Ry(pitch), w first.
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    qy = np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])
    w1, x1, y1, z1 = qz
    w2, x2, y2, z2 = qy
    quat = np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )
    qpos = np.zeros(19, np.float32)
    qpos[robot_model.ROOT_QUAT] = quat
    qvel = np.zeros(18, np.float32)
    qvel[robot_model.ROOT_LINVEL] = (np.cos(yaw), np.sin(yaw), 0.0)  # 1 m/s along the heading
    frame = kinematics.heading_frame(jnp.asarray(qpos), jnp.asarray(qvel))
    assert abs(float(frame.yaw) - yaw) < 1e-5
    assert abs(float(frame.pitch) - pitch) < 1e-5
    assert abs(float(frame.roll)) < 1e-5
    np.testing.assert_allclose(np.asarray(frame.velocity), [1.0, 0.0, 0.0], atol=1e-5)
