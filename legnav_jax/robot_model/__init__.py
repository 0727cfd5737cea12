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
PILLAR_GEOM_PREFIX = "pillar"
FOOT_GEOMS = tuple(f"{leg}_foot" for leg in LEG_NAMES)

WALL_SENSOR_PREFIX = "wall_contact_"
FOOT_SENSOR_PREFIX = "foot_contact_"

PARK_DISTANCE = 1.0e4
"""Where unused wall and pillar slots wait, m from the origin: beyond any scene (like
PAD_BOX)."""
PARK_SPACING = 10.0
"""Distance between neighbouring parked slots, m (no two parked slots touch)."""

PILLAR_SLOTS = 4
"""Pillar slots (upright capsules that carry a scene's cylinders) a simulated robot gets
by default: as many as its wall slots. Only cylinders within the robot's reach plus one
navigation step (about 1 m) can touch it in a step, and columns a robot can walk between
stand at least its width apart, so more than four within that reach is a thicket it cannot
enter. Any pillar slot brings MJX's capsule collision functions (for the project's legged
robots sphere-capsule and capsule-capsule: about 11% more operations in a navigation
step, some 5% more compile and run time on a CPU); more slots than that cost only
broadphase candidates, as MJX collides ``max_wall_pairs`` pairs per function whatever
their number."""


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


def _slot_number(name: str, prefix: str) -> int | None:
    """The number of slot geom ``name`` (``<prefix>0``, ``<prefix>1``, ...), or None."""
    suffix = name.removeprefix(prefix)
    return int(suffix) if suffix != name and suffix.isdigit() else None


def _slot_names(names, prefix: str) -> list[str]:
    """The slot names among ``names`` in slot order."""
    slots = [n for n in names if _slot_number(n, prefix) is not None]
    return sorted(slots, key=lambda n: _slot_number(n, prefix))


def wall_geom_ids(mj_model: mujoco.MjModel) -> np.ndarray:
    """[K] geom ids of the wall slots ``wall0 .. wall{K-1}`` in slot order."""
    names = [mj_model.geom(i).name for i in range(mj_model.ngeom)]
    walls = _slot_names(names, WALL_GEOM_PREFIX)
    if not walls:
        raise ValueError("the model has no wall slots; add box geoms named wall0, wall1, ...")
    return geom_ids(mj_model, tuple(walls))


def pillar_geom_ids(mj_model: mujoco.MjModel) -> np.ndarray:
    """[P] geom ids of the pillar slots ``pillar0 .. pillar{P-1}`` in slot order (P may be
    0: :func:`add_pillar_slots`)."""
    names = [mj_model.geom(i).name for i in range(mj_model.ngeom)]
    return geom_ids(mj_model, tuple(_slot_names(names, PILLAR_GEOM_PREFIX)))


def parked_xy(num_slots: int, row: int) -> np.ndarray:
    """[num_slots, 2] float32 (x, y) where slots wait unused, m: a row of points
    :data:`PARK_SPACING` apart, beyond every scene; row 0 for wall slots, 1 for pillars."""
    x = PARK_DISTANCE + PARK_SPACING * np.arange(num_slots, dtype=np.float32)
    return np.stack([x, np.full_like(x, PARK_DISTANCE + PARK_SPACING * row)], -1)


PARKED_PILLAR_RADIUS = 0.1
"""Radius of a parked pillar slot, m (the parked wall slots' half-width)."""
WALL_CONTACT_ATTRS = (
    "contype",
    "conaffinity",
    "condim",
    "priority",
    "friction",
    "solmix",
    "solref",
    "solimp",
    "margin",
    "gap",
    "rgba",
)
"""The contact settings (and colour) a pillar slot copies from wall slot 0."""


def add_pillar_slots(spec: mujoco.MjSpec, count: int) -> None:
    """Adds ``count`` pillar slots ``pillar0 ..``: upright capsules in the world body whose
    segment runs from the floor (z = 0) to the top of wall slot 0 (the scenes' wall
    height, twice its half-height), so that their part between the floor and the top of
    the walls is a cylinder of their radius (the backend writes a
    scene's cylinders into them; MJX has no box-cylinder collision, but collides capsules
    with every geom type a wall collides with). They collide as wall slot 0 does (its
    contact settings are copied) and wait parked, like unused wall slots, in row 1 of
    :func:`parked_xy`.

    Raises:
      ValueError: a negative count, a model without wall slots or one that already has
        pillar slots.
    """
    if count < 0:
        raise ValueError(f"pillar_slots must be >= 0, got {count}")
    names = [g.name for g in spec.geoms]
    if _slot_names(names, PILLAR_GEOM_PREFIX):
        raise ValueError("the model already has pillar slots (geoms named pillar0, ...)")
    walls = _slot_names(names, WALL_GEOM_PREFIX)
    if not walls:
        raise ValueError("the model has no wall slots; add box geoms named wall0, wall1, ...")
    wall = spec.geom(walls[0])
    half_height = float(wall.size[2])
    for k, (x, y) in enumerate(parked_xy(count, row=1)):
        pillar = spec.worldbody.add_geom(
            name=f"{PILLAR_GEOM_PREFIX}{k}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            pos=[float(x), float(y), half_height],
            size=[PARKED_PILLAR_RADIUS, half_height, 0.0],
        )
        for attr in WALL_CONTACT_ATTRS:
            setattr(pillar, attr, getattr(wall, attr))


def add_contact_sensors(spec: mujoco.MjSpec, feet: bool = True) -> None:
    """Adds a contact-count sensor (``data="found"``, one slot) per wall slot, touching
    any geom, (``feet``) per foot, touching the floor, and per pillar slot, touching any
    geom: how the simulated robot and the walking policy's foot contacts are read from
    ``mjx.Data.sensordata`` (MJX's public API). The pillars' come last, so the feet's
    addresses do not depend on the number of pillar slots. A robot without feet (a
    wheeled base) passes ``feet=False``."""
    names = [g.name for g in spec.geoms]
    walls = _slot_names(names, WALL_GEOM_PREFIX)
    pairs = [(WALL_SENSOR_PREFIX + w, w, None) for w in walls]
    if feet:
        pairs += [(FOOT_SENSOR_PREFIX + f, f, FLOOR_GEOM) for f in FOOT_GEOMS]
    pairs += [(WALL_SENSOR_PREFIX + p, p, None) for p in _slot_names(names, PILLAR_GEOM_PREFIX)]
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


def pillar_sensor_addresses(mj_model: mujoco.MjModel) -> np.ndarray:
    """[P] ``sensordata`` addresses of the pillar slots' contact counts, in slot order."""
    names = [mj_model.geom(int(i)).name for i in pillar_geom_ids(mj_model)]
    return _sensor_addresses(mj_model, [WALL_SENSOR_PREFIX + n for n in names])


def foot_sensor_addresses(mj_model: mujoco.MjModel) -> np.ndarray:
    """[4] ``sensordata`` addresses of the feet's floor-contact counts (FR, FL, RR, RL)."""
    return _sensor_addresses(mj_model, [FOOT_SENSOR_PREFIX + f for f in FOOT_GEOMS])


def sensed_foot_addresses(name: str) -> tuple[int, ...]:
    """[4] ``sensordata`` addresses of robot ``name``'s foot contacts (FR, FL, RR, RL) in
    its simulated model's sensor layout (:func:`load_sensed_model`): where a controller
    that reads the feet finds them."""
    return tuple(int(a) for a in foot_sensor_addresses(load_sensed_model(name)))


def load_sensed_model(name: str) -> mujoco.MjModel:
    """Robot ``name``'s model with its :data:`PILLAR_SLOTS` pillar slots and its contact
    sensors (:func:`add_contact_sensors`): the sensor layout of the simulated robot, for
    code that reads its ``sensordata``."""
    spec = mujoco.MjSpec.from_file(str(model_path(name)))
    add_pillar_slots(spec, PILLAR_SLOTS)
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
        return leg_points(self)[:, 0].astype(np.float32)


GEOMETRY_TOLERANCE = 0.01
"""Largest distance (m) by which a leg's joints or foot may stand from where the project's
leg model puts them (:func:`leg_geometry`): a foot sphere set a few millimetres off its
knee's line (2 mm behind it in MuJoCo Menagerie's Go2) is kept; ANYmal's feet, 88 mm
ahead of their knees and mirrored front to back, are not."""


def zero_pose_points(mj_model: mujoco.MjModel) -> np.ndarray:
    """[4, 4, 3] each leg's abduction, hip and knee joint anchors and foot centre (legs in
    joint order), in the trunk frame with every leg joint at 0, m."""
    data = mujoco.MjData(mj_model)
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0  # the trunk upright, whatever orientation the file starts it in
    mujoco.mj_kinematics(mj_model, data)
    trunk = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY)
    if trunk < 0:
        raise ValueError(f"the model has no body named {TRUNK_BODY!r}")
    rotation, origin = data.xmat[trunk].reshape(3, 3), data.xpos[trunk]
    legs = []
    for leg in LEG_NAMES:
        points = []
        for part in ("hip", "thigh", "calf"):
            body = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_{part}")
            if body < 0 or mj_model.body_jntnum[body] != 1:
                raise ValueError(f"the model has no body {leg}_{part} moved by one joint")
            points.append(data.xanchor[mj_model.body_jntadr[body]])
        points.append(data.geom_xpos[geom_ids(mj_model, (f"{leg}_foot",))[0]])
        legs.append((np.asarray(points) - origin) @ rotation)
    return np.asarray(legs)


def leg_points(geometry: LegGeometry) -> np.ndarray:
    """[4, 4, 3] where the project's leg model puts :func:`zero_pose_points`: the abduction
    axis at (±hip_x, ±hip_y, 0), the hip joint on it, the knee ``knee_forward`` ahead of
    the hip (on every leg) and ``thigh`` below it, the foot ``calf`` below the knee, all
    ``abduction_offset`` outboard."""
    side, front = LEG_SIDE[:, None], LEG_FRONT[:, None]
    outboard = geometry.hip_y + np.array([0.0, 1.0, 1.0, 1.0]) * geometry.abduction_offset
    x = front * geometry.hip_x + np.array([0.0, 0.0, 1.0, 1.0]) * geometry.knee_forward
    z = np.broadcast_to(
        np.array([0.0, 0.0, -geometry.thigh, -(geometry.thigh + geometry.calf)]), x.shape
    )
    return np.stack([x, side * outboard, z], -1)


def leg_geometry(mj_model: mujoco.MjModel) -> LegGeometry:
    """The leg dimensions of a model, measured on its front-left leg with every joint at 0
    (in the trunk frame, so bodies may carry frames of their own); checks that every leg
    has the shape of the project's leg model (:func:`leg_points`).

    Raises:
      ValueError: a leg whose joints or foot stand more than :data:`GEOMETRY_TOLERANCE`
        from where that model puts them (a hip pitch axis off the abduction axis's
        height, a foot not straight below its knee, legs that are not mirror images, as
        in knees-inward "X" stances): the controllers' kinematics would be wrong for it.
    """
    points = zero_pose_points(mj_model)
    abduction, hip, knee, foot_centre = points[LEG_NAMES.index("FL")]
    foot = geom_ids(mj_model, ("FL_foot",))[0]
    geometry = LegGeometry(
        hip_x=float(hip[0]),  # the pitch plane's x: the abduction axis runs along x
        hip_y=float(abduction[1]),
        abduction_offset=float(foot_centre[1] - abduction[1]),
        knee_forward=float(knee[0] - hip[0]),
        thigh=float(hip[2] - knee[2]),
        calf=float(knee[2] - foot_centre[2]),
        foot_radius=float(mj_model.geom_size[foot][0]),
    )
    expected = leg_points(geometry)
    # The abduction joint may sit anywhere along its own axis (x), the hip and knee joints
    # anywhere along theirs (y): of those, only the foot's lateral offset matters.
    names_and_axes = (
        ("abduction joint", [1, 2]),
        ("hip joint", [0, 2]),
        ("knee joint", [0, 2]),
        ("foot", [0, 1, 2]),
    )
    for k, leg in enumerate(LEG_NAMES):
        for i, (name, axes) in enumerate(names_and_axes):
            error = np.abs(points[k, i, axes] - expected[k, i, axes]).max()
            if error > GEOMETRY_TOLERANCE:
                raise ValueError(
                    f"leg {leg}'s {name} stands {error:.3f} m from where the project's leg "
                    f"model puts it with every joint at 0 (at {np.round(points[k, i], 4).tolist()}"
                    f", expected {np.round(expected[k, i], 4).tolist()} in the trunk frame): "
                    "the controllers assume legs that mirror each other, the hip pitch axis "
                    "at the abduction axis's height and the foot straight below the knee at "
                    "zero joint angles; a model of another leg shape cannot be driven by them"
                )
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
