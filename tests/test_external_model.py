"""A user's MJCF (MuJoCo Menagerie's A1 and Spot, ../shared/external_robots) mapped onto
the project's layout: the same robot afterwards, in the project's order and names."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

from legnav_jax import robot_model
from legnav_jax.robot_model import external

# The lab's models live outside the project (../shared/external_robots beside the repo, or
# wherever LEGNAV_EXTERNAL_ROBOTS points); the tests skip, saying so, where they are absent.
EXTERNAL = Path(
    os.environ.get(
        "LEGNAV_EXTERNAL_ROBOTS", Path(__file__).resolve().parents[2] / "shared" / "external_robots"
    )
)
A1 = EXTERNAL / "unitree_a1" / "scene.xml"
SPOT = EXTERNAL / "boston_dynamics_spot" / "scene.xml"
# Leg k of the converted model is leg ORDER[k] of the file (A1: FR FL RR RL; Spot: fl fr hl hr).
CASES = {"a1": (A1, (0, 1, 2, 3)), "spot": (SPOT, (1, 0, 3, 2))}

pytestmark = pytest.mark.skipif(
    not A1.exists(), reason=f"{EXTERNAL} is absent (set LEGNAV_EXTERNAL_ROBOTS)"
)


def _joint_index(order):
    return np.concatenate([np.arange(3 * k, 3 * k + 3) for k in order])


def _start_both(original, converted, order, sign=None):
    """MjData of both models in the original's home keyframe (joints permuted/flipped)."""
    d_orig, d_conv = mujoco.MjData(original), mujoco.MjData(converted)
    mujoco.mj_resetDataKeyframe(original, d_orig, 0)
    idx = _joint_index(order)
    sign = np.ones(12) if sign is None else sign
    d_conv.qpos[:7] = d_orig.qpos[:7]
    d_conv.qpos[7:] = sign * d_orig.qpos[7:][idx]
    return d_orig, d_conv, idx, sign


@pytest.mark.parametrize("robot", ["a1", "spot"])
def test_mapping_names_orders_and_measures_the_legs(robot):
    path, order = CASES[robot]
    model = external.load(path, robot)
    compiled = model.spec.copy().compile()
    names = [compiled.joint(i).name for i in range(1, compiled.njnt)]
    assert names == [
        f"{leg}_{kind}" for leg in robot_model.LEG_NAMES for kind in robot_model.JOINT_KINDS
    ]
    assert list(compiled.actuator_trnid[:, 0]) == list(range(1, 13))
    assert (compiled.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED).all()
    assert (compiled.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE).all()
    original = mujoco.MjModel.from_xml_path(str(path))
    assert compiled.body_mass.sum() == pytest.approx(original.body_mass.sum(), rel=1e-9)
    leg = robot_model.leg_geometry(compiled)
    # Menagerie's numbers, read from the files by hand.
    expected = {
        "a1": (0.183, 0.047, 0.08505, 0.0, 0.2, 0.2, 0.02),
        "spot": (0.29785, 0.055, 0.1108, 0.025, 0.32, 0.3365, 0.036),
    }[robot]
    got = (leg.hip_x, leg.hip_y, leg.abduction_offset, leg.knee_forward, leg.thigh, leg.calf)
    np.testing.assert_allclose(got + (leg.foot_radius,), expected, atol=1e-9)
    mapping = model.mapping
    assert mapping.standing_joints == pytest.approx(
        {"a1": (0, 0.9, -1.8), "spot": (0, 1.04, -1.8)}[robot]
    )
    assert set(mapping.torque_limit) == {{"a1": 33.5, "spot": 1000.0}[robot]}
    assert mapping.servo_gains[0] == {"a1": (100.0, 0.0), "spot": (500.0, 40.0)}[robot]
    assert not any(mapping.flipped)
    # The wall slots are the project's and touch the robot's colliding geoms only.
    walls = robot_model.wall_geom_ids(compiled)
    assert len(walls) == len(robot_model.wall_geom_ids(robot_model.load_mj_model(robot)))
    trunk = mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_BODY, robot_model.TRUNK_BODY)
    parts = robot_model.robot_collision_geoms(compiled, trunk)
    wall_bit = compiled.geom_conaffinity[walls[0]]
    boxable = np.isin(compiled.geom_type[parts], robot_model.MJX_BOX_COLLIDERS)
    assert (compiled.geom_contype[parts[boxable]] & wall_bit).all()
    # MJX has no cylinder-box collision: A1's hip cylinders are left out of the walls'.
    assert not (compiled.geom_contype[parts[~boxable]] & wall_bit).any()
    assert (~boxable).sum() == {"a1": 7, "spot": 0}[robot]  # trunk 2, hips 5
    floor = robot_model.geom_ids(compiled, (robot_model.FLOOR_GEOM,))
    assert not (compiled.geom_contype[floor] & wall_bit).any()


@pytest.mark.parametrize("robot", ["a1", "spot"])
def test_converted_model_is_the_same_robot_falling_passively(robot):
    """Actuation off, from the home pose: the converted model moves exactly as the file's
    (mass, inertia, joints, damping, contacts and the leg reordering all agree)."""
    path, order = CASES[robot]
    converted = external.load(path, robot).spec.copy().compile()
    original = mujoco.MjModel.from_xml_path(str(path))
    for m in (original, converted):
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    d_orig, d_conv, idx, _ = _start_both(original, converted, order)
    for _ in range(250):
        mujoco.mj_step(original, d_orig)
        mujoco.mj_step(converted, d_conv)
    assert d_orig.qpos[2] < 0.8 * original.key_qpos[0][2]  # it did fall
    np.testing.assert_allclose(d_conv.qpos[:7], d_orig.qpos[:7], atol=1e-9)
    np.testing.assert_allclose(d_conv.qpos[7:], d_orig.qpos[7:][idx], atol=1e-9)


def test_motors_with_the_servo_law_reproduce_the_a1_servos():
    """A1's servos (kp 100, force limit 33.5 N m, explicit Euler) are the motors driven
    with kp (q* - q), clipped: standing 1 s, the trajectories agree to round-off."""
    path, order = CASES["a1"]
    model = external.load(path, "a1")
    converted = model.spec.copy().compile()
    original = mujoco.MjModel.from_xml_path(str(path))
    d_orig, d_conv, idx, _ = _start_both(original, converted, order)
    kp, kd = model.mapping.servo_gains[0]
    target = original.key_ctrl[0]
    for _ in range(500):
        d_orig.ctrl[:] = target
        d_conv.ctrl[:] = kp * (target[idx] - d_conv.qpos[7:]) - kd * d_conv.qvel[6:]
        mujoco.mj_step(original, d_orig)
        mujoco.mj_step(converted, d_conv)
    np.testing.assert_allclose(d_conv.qpos[7:], d_orig.qpos[7:][idx], atol=1e-9)
    np.testing.assert_allclose(d_conv.qpos[:7], d_orig.qpos[:7], atol=1e-9)


def _write_variant(tmp_path: Path, edit) -> Path:
    """A copy of Menagerie's A1 edited by ``edit(spec)``, written where it can compile."""
    spec = mujoco.MjSpec.from_file(str(A1))
    spec.meshdir = spec.texturedir = str(A1.parent / "assets")
    edit(spec)
    out = tmp_path / "variant.xml"
    out.write_text(spec.to_xml())
    return out


def test_a_reversed_joint_axis_is_flipped_back(tmp_path):
    """A knee turning about -y (as some vendors' files have it) reads as the project's
    +y knee: flipped, with its range, and the same motion with the angle's sign reversed."""

    def reverse_fr_knee(spec):
        joint = spec.joint("FR_calf_joint")
        joint.axis = [0, -1, 0]
        lo, hi = joint.range
        joint.range = [-hi, -lo]
        key = spec.keys[0]
        qpos = np.array(key.qpos)
        qpos[7 + 2] *= -1
        key.qpos = qpos
        ctrl = np.array(key.ctrl)
        ctrl[2] *= -1
        key.ctrl = ctrl
        actuator = spec.actuator("FR_calf")
        lo, hi = actuator.ctrlrange
        actuator.ctrlrange = [-hi, -lo]

    path = _write_variant(tmp_path, reverse_fr_knee)
    model = external.load(path, "a1")
    assert model.mapping.flipped == (False, False, True) + (False,) * 9
    assert model.mapping.standing_joints == pytest.approx((0.0, 0.9, -1.8))
    converted = model.spec.copy().compile()
    original = mujoco.MjModel.from_xml_path(str(path))
    for m in (original, converted):
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    sign = np.ones(12)
    sign[2] = -1
    d_orig, d_conv, idx, sign = _start_both(original, converted, (0, 1, 2, 3), sign)
    for _ in range(200):
        mujoco.mj_step(original, d_orig)
        mujoco.mj_step(converted, d_conv)
    np.testing.assert_allclose(d_conv.qpos[7:], sign * d_orig.qpos[7:], atol=1e-9)
    lo, hi = converted.jnt_range[3]
    assert lo < -1.8 < hi < 0  # a knee range of the project's sign, around its standing angle


def test_a_mapping_file_names_what_inference_would_and_overrides_the_pose(tmp_path):
    mapping = tmp_path / "spot.toml"
    mapping.write_text(
        'trunk = "body"\nstanding_joints = [0.0, 0.9, -1.6]\ntorque_limit = [45.0, 45.0, 115.0]\n'
        "[legs]\n"
        'FR = ["fr_hx", "fr_hy", "fr_kn"]\nFL = ["fl_hx", "fl_hy", "fl_kn"]\n'
        'RR = ["hr_hx", "hr_hy", "hr_kn"]\nRL = ["hl_hx", "hl_hy", "hl_kn"]\n'
        '[feet]\nFR = "FR"\n'
    )
    inferred = external.load(SPOT, "spot").mapping
    given = external.load(SPOT, "spot", mapping).mapping
    assert given.joints == inferred.joints and given.feet == inferred.feet
    assert given.standing_joints == (0.0, 0.9, -1.6)
    assert given.torque_limit == (45.0, 45.0, 115.0) * 4
    compiled = external.load(SPOT, "spot", mapping).spec.copy().compile()
    np.testing.assert_allclose(compiled.actuator_ctrlrange[2], [-115.0, 115.0])


def _drop_keys(spec) -> None:
    for key in list(spec.keys):
        spec.delete(key)


def _drop_actuators(spec) -> None:
    """No actuators (those of deleted joints would not compile), nor their keyframe ctrl."""
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for key in spec.keys:
        key.ctrl = []


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: _drop_keys(s) or s.delete(s.body("trunk").first_joint()), "free joints"),
        (lambda s: _drop_keys(s) or s.delete(s.body("RL_hip")), "not the four"),
        (_drop_keys, "not a standing one"),
        (lambda s: setattr(s.joint("FL_thigh_joint"), "axis", [1, 0, 0]), "turns about"),
    ],
    ids=["fixed-base", "three-legs", "no-pose", "wrong-axis"],
)
def test_models_that_cannot_be_mapped_get_named_errors(tmp_path, edit, message):
    path = _write_variant(tmp_path, lambda spec: _drop_actuators(spec) or edit(spec))
    with pytest.raises(ValueError, match=message):
        external.load(path, "a1", _torque_mapping(tmp_path))


def _torque_mapping(tmp_path: Path) -> Path:
    path = tmp_path / "torque.toml"
    path.write_text("torque_limit = [33.5, 33.5, 33.5]\n")
    return path


def test_bad_files_and_mappings_get_named_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        external.load(tmp_path / "nowhere.xml", "a1")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match="MuJoCo cannot load"):
        external.load(broken, "a1")
    bad = tmp_path / "bad.toml"
    bad.write_text('trunk = "trunk"\nlegz = 1\n')
    with pytest.raises(ValueError, match="unknown keys"):
        external.load(A1, "a1", bad)
    bad.write_text('[legs]\nFX = ["a", "b", "c"]\n')
    with pytest.raises(ValueError, match="names leg 'FX'"):
        external.load(A1, "a1", bad)
    bad.write_text('[feet]\nFR = "no_such_geom"\n')
    with pytest.raises(ValueError, match="no geom named 'no_such_geom'"):
        external.load(A1, "a1", bad)
    no_limits = _write_variant(tmp_path, _drop_actuators)
    with pytest.raises(ValueError, match="no torque limit"):
        external.load(no_limits, "a1")
