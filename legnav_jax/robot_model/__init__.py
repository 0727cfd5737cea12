"""The MJCF robot models: loading, names, index ranges and the leg geometry.

This is the constants module of the dynamic side: every index into ``qpos``, ``qvel``,
``ctrl`` or the geom arrays used elsewhere is named here, and the leg dimensions the
controllers need are read from ``robots/<name>/robot.xml`` itself, so the model file is
the single source of the numbers.

Joint order (every [12] array): legs (FR, FL, RR, RL) x joints (abduction, hip, knee).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from legnav_jax import robots

LEG_NAMES = ("FR", "FL", "RR", "RL")
"""Legs in joint order: front right, front left, rear right, rear left."""
JOINT_KINDS = ("abduction", "hip", "knee")
"""Joints of one leg, proximal first."""
NUM_LEGS = len(LEG_NAMES)
JOINTS_PER_LEG = len(JOINT_KINDS)
NUM_JOINTS = NUM_LEGS * JOINTS_PER_LEG

LEG_SIDE = np.array([-1.0, 1.0, -1.0, 1.0], np.float32)
"""[4] +1 for a left leg, -1 for a right leg (the sign of its hip's y)."""
LEG_FRONT = np.array([1.0, 1.0, -1.0, -1.0], np.float32)
"""[4] +1 for a front leg, -1 for a rear leg (the sign of its hip's x)."""

# Free joint of the trunk: qpos = (position, unit quaternion w-first, 12 joint angles),
# qvel = (world linear velocity, body-frame angular velocity, 12 joint velocities).
ROOT_POS = slice(0, 3)
ROOT_QUAT = slice(3, 7)
JOINT_QPOS = slice(7, 7 + NUM_JOINTS)
ROOT_LINVEL = slice(0, 3)
ROOT_ANGVEL = slice(3, 6)
JOINT_QVEL = slice(6, 6 + NUM_JOINTS)

TRUNK_BODY = "trunk"
FLOOR_GEOM = "floor"
WALL_GEOM_PREFIX = "wall"
FOOT_GEOMS = tuple(f"{leg}_foot" for leg in LEG_NAMES)

WALL_SENSOR_PREFIX = "wall_contact_"
FOOT_SENSOR_PREFIX = "foot_contact_"

PARK_DISTANCE = 1.0e4
"""Where unused wall slots wait, m from the origin: beyond any scene (like PAD_BOX)."""


def model_path(name: str) -> Path:
    """Path of ``robots/<name>/robot.xml``; raises ValueError for an unknown robot."""
    robot = robots.load(name)
    path = robot.directory / "robot.xml"
    if not path.exists():
        raise ValueError(f"robot {name!r} has no MJCF model; write {path} to use it in MJX")
    return path


def load_mj_model(name: str) -> mujoco.MjModel:
    """The C MuJoCo model of robot ``name`` (convert with ``mjx.put_model``)."""
    return mujoco.MjModel.from_xml_path(str(model_path(name)))


def geom_ids(mj_model: mujoco.MjModel, names: tuple[str, ...]) -> np.ndarray:
    """[len(names)] int32 geom ids, raising ValueError for a missing name."""
    ids = []
    for n in names:
        i = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, n)
        if i < 0:
            raise ValueError(f"the model has no geom named {n!r}")
        ids.append(i)
    return np.asarray(ids, np.int32)


MJX_BOX_COLLIDERS = tuple(
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_MESH,
    )
)
"""Geom types that MJX collides with a box (a wall slot) and with a height field; it has
no cylinder-box, ellipsoid-box or cylinder-hfield collision."""


def subtree_bodies(mj_model: mujoco.MjModel, root: int) -> list[int]:
    """Body ids of the subtree of ``root`` (itself included), in id order."""
    inside = {root}
    for b in range(root + 1, mj_model.nbody):  # a parent's id precedes its children's
        if int(mj_model.body_parentid[b]) in inside:
            inside.add(b)
    return sorted(inside)


def robot_collision_geoms(mj_model: mujoco.MjModel, trunk: int) -> np.ndarray:
    """[n] int32 ids of the colliding geoms (contype or conaffinity set) of the trunk's
    subtree: the robot's parts that walls can touch."""
    colliding = (mj_model.geom_contype != 0) | (mj_model.geom_conaffinity != 0)
    on_robot = np.isin(mj_model.geom_bodyid, subtree_bodies(mj_model, trunk))
    return np.flatnonzero(colliding & on_robot).astype(np.int32)


def is_wall_slot(name: str) -> bool:
    """The geom name ``name`` is a wall slot (``wall0``, ``wall1``, ...)."""
    suffix = name.removeprefix(WALL_GEOM_PREFIX)
    return suffix != name and suffix.isdigit()


def wall_slot_index(name: str) -> int:
    """The slot number of wall-slot geom ``name``."""
    return int(name.removeprefix(WALL_GEOM_PREFIX))


def wall_geom_ids(mj_model: mujoco.MjModel) -> np.ndarray:
    """[K] geom ids of the wall slots ``wall0 .. wall{K-1}`` in slot order."""
    names = [mj_model.geom(i).name for i in range(mj_model.ngeom)]
    walls = sorted((n for n in names if is_wall_slot(n)), key=wall_slot_index)
    if not walls:
        raise ValueError("the model has no wall slots; add box geoms named wall0, wall1, ...")
    return geom_ids(mj_model, tuple(walls))


def add_contact_sensors(spec: mujoco.MjSpec, feet: bool = True) -> None:
    """Adds a contact-count sensor (``data="found"``, one slot) per wall slot, touching
    any geom, and (``feet``) per foot, touching the floor: how the simulated robot and the
    walking policy's foot contacts are read from ``mjx.Data.sensordata`` (MJX's public
    API). A robot without feet (a wheeled base) passes ``feet=False``."""
    walls = sorted((g.name for g in spec.geoms if is_wall_slot(g.name)), key=wall_slot_index)
    pairs = [(WALL_SENSOR_PREFIX + w, w, None) for w in walls]
    if feet:
        pairs += [(FOOT_SENSOR_PREFIX + f, f, FLOOR_GEOM) for f in FOOT_GEOMS]
    for name, geom, other in pairs:
        sensor = spec.add_sensor(
            name=name,
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=geom,
        )
        if other is not None:
            sensor.reftype = mujoco.mjtObj.mjOBJ_GEOM
            sensor.refname = other
        sensor.intprm[:3] = [1, 0, 1]  # data "found", no reduction, one slot
        sensor.dim = 1


def _sensor_addresses(mj_model: mujoco.MjModel, names: list[str]) -> np.ndarray:
    ids = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"the model has no sensors {missing}; prepare it with add_contact_sensors")
    return np.asarray(mj_model.sensor_adr[ids], np.int32)


def wall_sensor_addresses(mj_model: mujoco.MjModel) -> np.ndarray:
    """[K] ``sensordata`` addresses of the wall slots' contact counts, in slot order."""
    names = [mj_model.geom(int(i)).name for i in wall_geom_ids(mj_model)]
    return _sensor_addresses(mj_model, [WALL_SENSOR_PREFIX + n for n in names])


def foot_sensor_addresses(mj_model: mujoco.MjModel) -> np.ndarray:
    """[4] ``sensordata`` addresses of the feet's floor-contact counts (FR, FL, RR, RL)."""
    return _sensor_addresses(mj_model, [FOOT_SENSOR_PREFIX + f for f in FOOT_GEOMS])


def load_sensed_model(name: str) -> mujoco.MjModel:
    """Robot ``name``'s model with its contact sensors (:func:`add_contact_sensors`): the
    sensor layout of the simulated robot, for code that reads its ``sensordata``."""
    spec = mujoco.MjSpec.from_file(str(model_path(name)))
    add_contact_sensors(spec)
    return spec.compile()


@dataclasses.dataclass(frozen=True)
class LegGeometry:
    """Dimensions of the (mirror-symmetric) legs, read from the MJCF model.

    Attributes:
      hip_x: |x| of the abduction joints in the trunk frame, m.
      hip_y: |y| of the abduction joints in the trunk frame, m.
      abduction_offset: lateral offset from the abduction axis to the thigh, m.
      knee_forward: forward offset of the knee in the thigh frame, m (Spot 0.025).
      thigh: vertical hip-to-knee length in the thigh frame, m.
      calf: knee-to-foot-centre length, m.
      foot_radius: radius of the foot sphere, m.
    """

    hip_x: float
    hip_y: float
    abduction_offset: float
    knee_forward: float
    thigh: float
    calf: float
    foot_radius: float

    def hip_positions(self) -> np.ndarray:
        """[4, 3] abduction-joint positions in the trunk frame, m (joint order)."""
        return np.stack(
            [LEG_FRONT * self.hip_x, LEG_SIDE * self.hip_y, np.zeros(NUM_LEGS, np.float32)], -1
        ).astype(np.float32)


def _body_pos(mj_model: mujoco.MjModel, name: str) -> np.ndarray:
    i = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
    if i < 0:
        raise ValueError(f"the model has no body named {name!r}")
    return np.asarray(mj_model.body_pos[i], np.float64)


def leg_geometry(mj_model: mujoco.MjModel) -> LegGeometry:
    """Reads the leg dimensions from the front-left leg of a model; checks the mirror legs."""
    leg = "FL"
    hip = _body_pos(mj_model, f"{leg}_hip")
    thigh = _body_pos(mj_model, f"{leg}_thigh")
    calf = _body_pos(mj_model, f"{leg}_calf")
    foot = geom_ids(mj_model, (f"{leg}_foot",))[0]
    geometry = LegGeometry(
        hip_x=float(hip[0]),
        hip_y=float(hip[1]),
        abduction_offset=float(thigh[1]),
        knee_forward=float(calf[0]),
        thigh=float(-calf[2]),
        calf=float(-mj_model.geom_pos[foot][2]),
        foot_radius=float(mj_model.geom_size[foot][0]),
    )
    expected = geometry.hip_positions()
    for k, name in enumerate(LEG_NAMES):
        if not np.allclose(_body_pos(mj_model, f"{name}_hip"), expected[k], atol=1e-6):
            raise ValueError(f"leg {name} is not the mirror image of FL in the model")
    return geometry


@dataclasses.dataclass(frozen=True)
class StandingPose:
    """The pose a robot starts in (``[dynamic]`` of ``params.toml``).

    Attributes:
      joints: (abduction, hip, knee) of every leg, rad.
      height: trunk height over the floor that the pose gives with feet on the floor, m
        (the published value, checked against the model's kinematics in the tests).
    """

    joints: tuple[float, float, float]
    height: float

    def joint_vector(self) -> np.ndarray:
        """[12] standing joint angles in joint order, rad."""
        return np.tile(np.asarray(self.joints, np.float32), NUM_LEGS)


def standing_pose(name: str) -> StandingPose:
    """The standing pose of robot ``name`` from ``robots/<name>/params.toml``."""
    table = robots.load_section(name, "dynamic")
    joints = tuple(float(x) for x in table["standing_joints"])
    if len(joints) != JOINTS_PER_LEG:
        raise ValueError(
            f"robots/{name}/params.toml [dynamic] standing_joints needs {JOINTS_PER_LEG} "
            f"angles (abduction, hip, knee), got {len(joints)}"
        )
    return StandingPose(joints=joints, height=float(table["standing_height"]))
