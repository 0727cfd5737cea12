"""Leg dimensions measured by kinematics (robot_model.leg_geometry): the same numbers
whatever frames a file's bodies carry, and a clear refusal of legs of another shape."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from legnav_jax import robot_model
from legnav_jax.robot_model import external

HIP, OFFSET, THIGH, CALF = (0.2, 0.05), 0.08, 0.21, 0.22


def _leg(name: str, x: float, y: float, calf_frame: float, foot_ahead: float) -> str:
    """One leg in the project's names; its calf body's frame turned ``calf_frame`` rad about
    y (the foot's position given in that frame), its foot ``foot_ahead`` m ahead of the
    knee with every joint at 0."""
    side = 1.0 if y > 0 else -1.0
    c, s = np.cos(calf_frame / 2), np.sin(calf_frame / 2)
    # The foot at (foot_ahead, 0, -CALF) in the thigh's axes, written in the turned frame.
    fx = np.cos(calf_frame) * foot_ahead + np.sin(calf_frame) * CALF
    fz = np.sin(calf_frame) * foot_ahead - np.cos(calf_frame) * CALF
    return f"""
      <body name="{name}_hip" pos="{x} {y} 0">
        <inertial pos="0 0 0" mass="0.5" diaginertia="1e-3 1e-3 1e-3"/>
        <joint name="{name}_abduction" axis="1 0 0"/>
        <body name="{name}_thigh" pos="0 {side * OFFSET} 0">
          <inertial pos="0 0 -0.1" mass="0.8" diaginertia="1e-3 1e-3 1e-3"/>
          <joint name="{name}_hip" axis="0 1 0"/>
          <body name="{name}_calf" pos="0 0 {-THIGH}" quat="{c} 0 {s} 0">
            <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
            <joint name="{name}_knee" axis="0 1 0"/>
            <geom name="{name}_foot" type="sphere" size="0.02" pos="{fx} 0 {fz}"/>
          </body>
        </body>
      </body>"""


def _quadruped(
    calf_frame: float = 0.0, foot_ahead: float = 0.0, hind_foot_ahead: float | None = None
) -> str:
    hind = foot_ahead if hind_foot_ahead is None else hind_foot_ahead
    legs = "".join(
        _leg(name, front * HIP[0], side * HIP[1], calf_frame, foot_ahead if front > 0 else hind)
        for name, front, side in (("FR", 1, -1), ("FL", 1, 1), ("RR", -1, -1), ("RL", -1, 1))
    )
    motors = "".join(
        f'<motor joint="{leg}_{kind}" forcerange="-30 30"/>'
        for leg in robot_model.LEG_NAMES
        for kind in robot_model.JOINT_KINDS
    )
    return f"""<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="trunk" pos="0 0 0.5">
      <freejoint/>
      <geom type="box" size="0.25 0.08 0.05" mass="5"/>{legs}
    </body>
  </worldbody>
  <actuator>{motors}</actuator>
  <keyframe><key name="home" qpos="0 0 0.4 1 0 0 0 {" ".join(["0 0.8 -1.6"] * 4)}"/></keyframe>
</mujoco>"""


def test_dimensions_are_read_in_the_trunk_frame_whatever_the_bodies_frames():
    plain = robot_model.leg_geometry(mujoco.MjModel.from_xml_string(_quadruped()))
    turned = robot_model.leg_geometry(mujoco.MjModel.from_xml_string(_quadruped(calf_frame=0.7)))
    expected = (HIP[0], HIP[1], OFFSET, 0.0, THIGH, CALF)
    for geometry in (plain, turned):
        got = (
            geometry.hip_x,
            geometry.hip_y,
            geometry.abduction_offset,
            geometry.knee_forward,
            geometry.thigh,
            geometry.calf,
        )
        np.testing.assert_allclose(got, expected, atol=1e-9)
    points = robot_model.zero_pose_points(mujoco.MjModel.from_xml_string(_quadruped(0.7)))
    np.testing.assert_allclose(points, robot_model.leg_points(turned), atol=1e-9)


def test_a_foot_a_few_millimetres_off_its_knee_line_is_kept():
    # as Menagerie's Go2, whose foot sphere sits 2 mm behind the knee
    geometry = robot_model.leg_geometry(
        mujoco.MjModel.from_xml_string(_quadruped(foot_ahead=-0.002))
    )
    assert geometry.calf == pytest.approx(CALF) and geometry.knee_forward == 0.0


def test_the_project_robots_fit_their_own_leg_model():
    for name in ("a1", "aliengo", "spot"):
        model = robot_model.load_mj_model(name)
        geometry = robot_model.leg_geometry(model)
        np.testing.assert_allclose(
            robot_model.zero_pose_points(model), robot_model.leg_points(geometry), atol=1e-6
        )


@pytest.mark.parametrize(
    "shape, leg",
    [
        ({"foot_ahead": 0.09}, "FR"),  # every foot ahead of its knee at zero angles
        ({"hind_foot_ahead": -0.09}, "RR"),  # hind legs mirrored: a knees-inward stance
    ],
)
def test_legs_of_another_shape_are_refused_naming_the_leg_and_part(shape, leg):
    model = mujoco.MjModel.from_xml_string(_quadruped(**shape))
    with pytest.raises(ValueError, match=rf"leg {leg}'s foot stands 0\.090 m from"):
        robot_model.leg_geometry(model)


def test_a_users_model_of_another_leg_shape_is_refused_when_it_is_loaded(tmp_path):
    path = tmp_path / "x_stance.xml"
    path.write_text(_quadruped(hind_foot_ahead=-0.09))
    with pytest.raises(ValueError, match=r"x_stance\.xml: leg RR's foot .* cannot be driven"):
        external.load(path, "a1")
    path.write_text(_quadruped(calf_frame=0.7))
    external.load(path, "a1")  # the same shape in other frames maps
