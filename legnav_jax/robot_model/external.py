"""A user's own MJCF quadruped, mapped onto the project's conventions.

The project's models (``robots/<name>/robot.xml``) follow one layout: a floating trunk
named ``trunk``, legs in the order FR, FL, RR, RL with bodies ``<leg>_hip``,
``<leg>_thigh``, ``<leg>_calf``, joints (abduction, hip, knee) about +x, +y, +y, a foot
sphere ``<leg>_foot``, torque motors with the torque limits as control ranges, a floor
plane ``floor``, scene wall slots ``wall0 ..`` and MJX's broadphase numerics. A lab's
model of its robot (MuJoCo Menagerie's A1 or Spot, a vendor's URDF converted to MJCF)
follows none of it. :func:`load` reads such a file and returns a model that does, so the
MJX backend, the controllers and the task code run on it unchanged:

* **What maps to what** is inferred from the kinematic tree (:func:`infer_mapping`): the
  body of the free joint is the trunk; each of its four leg subtrees holds a chain of
  three hinges (abduction, hip, knee, proximal first), its quadrant in the trunk frame
  names the leg, and its foot is the sphere geom farthest from the knee. A small mapping
  file (TOML, :func:`load_mapping`) names any of these when inference cannot.
* **Physics stays theirs**: masses, inertias, joint damping, armature, friction loss,
  joint ranges, contact settings, solver options and timestep are kept as written.
* **Actuators are replaced by torque motors**: a controller here computes the joint PD
  and feed-forward torques at the physics rate itself (what a position servo's firmware
  does on the robot), so each of the model's actuators (position servos in Menagerie's
  models) gives way to a motor on the same joint whose control range is that actuator's
  force range (else the joint's actuator force range, else the mapping's
  ``torque_limit``). The servo gains are reported, not used.
* **Order and signs**: the legs' bodies are reordered in the XML to the project's leg
  order (qpos, qvel and ctrl then follow it); a joint whose axis points the other way
  (-x or -y) is flipped, with its range, so that joint angles mean what they mean here.
* **Scene parts are added**: the floor plane is renamed ``floor`` (or one is added), the
  wall slots are copied from the project's model of the same robot (so scenes load into
  either alike) and collide with the robot's geoms through a contype bit that the model
  does not use (its cylinders and ellipsoids excepted: MJX has no box collision for
  them, so walls cannot touch them; and with elliptic cones, where MJX has no frictionless
  contact, the walls get a friction of :data:`WALL_FRICTION`); the pillar slots that
  :func:`legnav_jax.envs.mjx_robot.make_robot` adds copy wall slot 0's contact settings,
  so they touch the same geoms; keyframes and the model's own sensors go (their layout
  no longer holds).

The standing pose is the model's keyframe (``home`` or the only one), per joint kind,
unless the mapping gives ``standing_joints``.

**Leg shape** is measured, not assumed: with every joint at 0, in the trunk frame (so the
file's bodies may carry frames of their own), each leg's joints and foot must lie where
the project's leg model (:func:`legnav_jax.robot_model.leg_points`) puts them, the legs
mirror images of each other. A model whose legs do not (the knees-inward stance of
ANYmal, a foot ahead of its knee at zero joint angles) is refused with the leg, the part
and the distance: no mapping file makes the controllers' kinematics fit it.
"""

from __future__ import annotations

import dataclasses
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from legnav_jax import robot_model

AXES = {"abduction": 0, "hip": 1, "knee": 1}
"""The trunk-frame axis each joint kind turns about (0: x, 1: y), positive direction."""
AXIS_TOLERANCE = 0.05
"""Largest off-axis component of a unit joint axis that still counts as along the axis."""
BODY_OF_JOINT = {"abduction": "hip", "hip": "thigh", "knee": "calf"}
"""The project's name (after the leg's) of the body each joint kind moves."""
WALL_FRICTION = 0.01
"""Sliding friction of the walls of a model with elliptic friction cones, where MJX has no
frictionless contact (the project's walls are condim 1, frictionless)."""
MAPPING_KEYS = ("trunk", "legs", "feet", "standing_joints", "torque_limit", "floor")


@dataclasses.dataclass(frozen=True)
class ModelMapping:
    """What each part of a user's model is, in the project's terms.

    Attributes:
      trunk: name of the floating body.
      joints: 12 joint names in the project's joint order, (FR, FL, RR, RL) x
        (abduction, hip, knee).
      feet: 4 foot geom names (FR, FL, RR, RL).
      flipped: 12 bools: the joint's axis points the negative way and is flipped.
      standing_joints: (abduction, hip, knee) of the standing pose, rad (after flips).
      torque_limit: [12] symmetric torque limit of each joint's motor, Nm.
      servo_gains: [12, 2] (kp, kd) of the actuators that were replaced (0 where the
        actuator was not a position servo), reported only.
      floor: name of the floor plane geom ("" when the model has none: one is added).
    """

    trunk: str
    joints: tuple[str, ...]
    feet: tuple[str, ...]
    flipped: tuple[bool, ...]
    standing_joints: tuple[float, float, float]
    torque_limit: tuple[float, ...]
    servo_gains: tuple[tuple[float, float], ...]
    floor: str

    def describe(self) -> dict[str, Any]:
        """The mapping as JSON-ready values, for reports and logs."""
        return {
            "trunk": self.trunk,
            "joints": dict(zip(_project_joint_names(), self.joints, strict=True)),
            "feet": dict(zip(robot_model.FOOT_GEOMS, self.feet, strict=True)),
            "flipped_axes": [j for j, f in zip(self.joints, self.flipped, strict=True) if f],
            "standing_joints": list(self.standing_joints),
            "torque_limit": list(self.torque_limit),
            "actuators": "replaced by torque motors (the controller's PD runs at the physics "
            "rate); replaced servo gains (kp, kd) listed",
            "servo_gains": [list(g) for g in self.servo_gains],
            "floor": self.floor or "(added)",
        }


@dataclasses.dataclass(frozen=True)
class ExternalModel:
    """A user's model in the project's layout.

    Attributes:
      path: the MJCF file it was read from.
      spec: the converted model (compile it, or edit it further as the MJX backend does).
      mapping: what was mapped to what.
    """

    path: Path
    spec: mujoco.MjSpec
    mapping: ModelMapping


def _project_joint_names() -> tuple[str, ...]:
    return tuple(
        f"{leg}_{kind}" for leg in robot_model.LEG_NAMES for kind in robot_model.JOINT_KINDS
    )


def load_mapping(path: str | Path) -> dict[str, Any]:
    """The overrides of a mapping file (TOML). Every key is optional:

    .. code-block:: toml

        trunk = "body"
        floor = "ground"
        standing_joints = [0.0, 1.04, -1.8]   # abduction, hip, knee, rad
        torque_limit = [45.0, 45.0, 60.0]     # per joint kind (3) or per joint (12), Nm
        [legs]                                 # (abduction, hip, knee) joint names
        FR = ["fr_hx", "fr_hy", "fr_kn"]
        FL = ["fl_hx", "fl_hy", "fl_kn"]
        RR = ["hr_hx", "hr_hy", "hr_kn"]
        RL = ["hl_hx", "hl_hy", "hl_kn"]
        [feet]                                 # foot geom names
        FR = "FR"

    Raises:
      ValueError: a missing file, bad TOML, an unknown key or leg, or a wrong length.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"mapping file {path} does not exist")
    try:
        table = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"mapping file {path} is not valid TOML: {err}") from err
    unknown = set(table) - set(MAPPING_KEYS)
    if unknown:
        raise ValueError(
            f"mapping file {path} has unknown keys {sorted(unknown)}; known: {list(MAPPING_KEYS)}"
        )
    for section, size in (("legs", 3), ("feet", None)):
        for leg, value in table.get(section, {}).items():
            if leg not in robot_model.LEG_NAMES:
                raise ValueError(
                    f"mapping file {path} [{section}] names leg {leg!r}; legs are "
                    f"{list(robot_model.LEG_NAMES)}"
                )
            if size and (not isinstance(value, list) or len(value) != size):
                raise ValueError(
                    f"mapping file {path} [{section}] {leg} needs {size} joint names "
                    "(abduction, hip, knee)"
                )
    if "standing_joints" in table and len(table["standing_joints"]) != 3:
        raise ValueError(
            f"mapping file {path}: standing_joints needs 3 angles (abduction, hip, knee)"
        )
    if "torque_limit" in table and len(table["torque_limit"]) not in (3, 12):
        raise ValueError(f"mapping file {path}: torque_limit needs 3 (per kind) or 12 values, Nm")
    return table


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, kind, i) or ""


def _name_everything(spec: mujoco.MjSpec) -> None:
    """Gives every unnamed body, joint and geom a unique name, so that the compiled
    model's ids can be traced back to spec elements by name."""
    for prefix, items in (("body", spec.bodies), ("joint", spec.joints), ("geom", spec.geoms)):
        taken = {item.name for item in items}
        for k, item in enumerate(items):
            if not item.name:
                name = f"external_{prefix}{k}"
                while name in taken:
                    name += "_"
                item.name = name
                taken.add(name)


def _frame_rotation(data: mujoco.MjData, body: int, trunk: int) -> np.ndarray:
    """[3, 3] rotation of ``body``'s frame in the trunk frame (``data`` at qpos0)."""
    return data.xmat[trunk].reshape(3, 3).T @ data.xmat[body].reshape(3, 3)


def _trunk(model: mujoco.MjModel, overrides: dict[str, Any], path: Path) -> int:
    if "trunk" in overrides:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, overrides["trunk"])
        if body < 0:
            raise ValueError(f"{path} has no body named {overrides['trunk']!r} (mapping: trunk)")
        return body
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if len(free) != 1:
        raise ValueError(
            f"{path} has {len(free)} free joints; the robot's trunk needs exactly one "
            "(add <freejoint/> to it, or name the trunk in a mapping file)"
        )
    return int(model.jnt_bodyid[free[0]])


def _leg_chains(
    model: mujoco.MjModel, data: mujoco.MjData, trunk: int, path: Path
) -> dict[str, list[int]]:
    """Leg name -> its 3 hinge joint ids (proximal first), by the quadrant of the leg
    (``data``: the model's kinematics at qpos0)."""
    robot = set(robot_model.subtree_bodies(model, trunk))
    hinges = [
        j
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and int(model.jnt_bodyid[j]) in robot
    ]
    children = [
        b for b in range(model.nbody) if int(model.body_parentid[b]) == trunk and b != trunk
    ]
    legs: dict[str, list[int]] = {}
    rot = data.xmat[trunk].reshape(3, 3)
    for child in children:
        inside = set(robot_model.subtree_bodies(model, child))
        joints = sorted(j for j in hinges if int(model.jnt_bodyid[j]) in inside)
        if not joints:
            continue
        if len(joints) != 3:
            raise ValueError(
                f"{path}: the subtree of body {_name(model, mujoco.mjtObj.mjOBJ_BODY, child)!r} "
                f"has {len(joints)} hinge joints; a leg here has 3 (abduction, hip, knee). "
                "Name the legs' joints in a mapping file ([legs])"
            )
        first = int(model.jnt_bodyid[joints[0]])
        offset = rot.T @ (data.xpos[first] - data.xpos[trunk])
        leg = ("F" if offset[0] > 0 else "R") + ("L" if offset[1] > 0 else "R")
        if leg in legs:
            raise ValueError(
                f"{path}: two legs lie in the {leg} quadrant of the trunk frame; name the legs' "
                "joints in a mapping file ([legs])"
            )
        legs[leg] = joints
    if sorted(legs) != sorted(robot_model.LEG_NAMES):
        raise ValueError(
            f"{path}: found legs {sorted(legs)} under the trunk, not the four of a quadruped "
            f"{list(robot_model.LEG_NAMES)}; name the legs' joints in a mapping file ([legs])"
        )
    return legs


def _foot(model: mujoco.MjModel, data: mujoco.MjData, knee: int, leg: str, path: Path) -> int:
    """The sphere geom of the knee's subtree farthest from the knee (``data`` at qpos0)."""
    bodies = set(robot_model.subtree_bodies(model, int(model.jnt_bodyid[knee])))
    spheres = [
        g
        for g in range(model.ngeom)
        if int(model.geom_bodyid[g]) in bodies
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]
    if not spheres:
        raise ValueError(
            f"{path}: leg {leg} has no colliding sphere geom below its knee to be its foot; "
            "name the foot geom in a mapping file ([feet])"
        )
    anchor = data.xanchor[knee]
    return max(spheres, key=lambda g: float(np.linalg.norm(data.geom_xpos[g] - anchor)))


def _torque_limits(model: mujoco.MjModel, joints: list[int], overrides, path: Path) -> np.ndarray:
    if "torque_limit" in overrides:
        values = np.asarray(overrides["torque_limit"], np.float64)
        return np.tile(values, 4) if values.size == 3 else values
    limits = np.zeros(len(joints))
    for k, j in enumerate(joints):
        actuators = np.flatnonzero(
            (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
            & (model.actuator_trnid[:, 0] == j)
        )
        for a in actuators:
            if model.actuator_forcelimited[a]:
                limits[k] = max(limits[k], float(np.max(np.abs(model.actuator_forcerange[a]))))
        if not limits[k] and model.jnt_actfrclimited[j]:
            limits[k] = float(np.max(np.abs(model.jnt_actfrcrange[j])))
        if not limits[k]:
            name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            raise ValueError(
                f"{path}: joint {name!r} has no torque limit (no actuator forcerange, no joint "
                "actuatorfrcrange); give torque_limit in a mapping file"
            )
    return limits


def _servo_gains(model: mujoco.MjModel, joints: list[int]) -> list[tuple[float, float]]:
    gains = []
    for j in joints:
        kp = kd = 0.0
        for a in np.flatnonzero(model.actuator_trnid[:, 0] == j):
            if model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE:
                kp, kd = (abs(float(x)) for x in model.actuator_biasprm[a, 1:3])
        gains.append((kp, kd))
    return gains


def _standing_joints(
    model: mujoco.MjModel, joints: list[int], flipped: np.ndarray, overrides, path: Path
) -> tuple[float, float, float]:
    if "standing_joints" in overrides:
        return tuple(float(x) for x in overrides["standing_joints"])
    if model.nkey == 0:
        raise ValueError(
            f"{path} has no keyframe to stand in; add a keyframe 'home' or give "
            "standing_joints in a mapping file"
        )
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key < 0:
        if model.nkey > 1:
            raise ValueError(
                f"{path} has {model.nkey} keyframes and none named 'home'; name the standing "
                "one 'home' or give standing_joints in a mapping file"
            )
        key = 0
    qpos = model.key_qpos[key][model.jnt_qposadr[joints]]
    if np.allclose(qpos, model.qpos0[model.jnt_qposadr[joints]]):
        raise ValueError(
            f"{path}: keyframe {key} is the model's reference pose (an empty keyframe, e.g. "
            "from <size nkey>), not a standing one; write a keyframe 'home' or give "
            "standing_joints in a mapping file"
        )
    qpos = qpos * np.where(flipped, -1.0, 1.0)
    per_leg = qpos.reshape(robot_model.NUM_LEGS, robot_model.JOINTS_PER_LEG)
    if np.max(np.ptp(per_leg, axis=0)) > 1e-3:
        raise ValueError(
            f"{path}: the legs of keyframe {key} stand in different poses "
            f"{per_leg.round(3).tolist()}; "
            "the controllers need one (abduction, hip, knee) for all legs: give standing_joints "
            "in a mapping file"
        )
    return tuple(float(x) for x in per_leg[0])


def infer_mapping(
    model: mujoco.MjModel, overrides: dict[str, Any] | None = None, path: Path | str = "model"
) -> ModelMapping:
    """What each part of ``model`` is (see the module docstring), with the mapping
    file's ``overrides`` taking precedence.

    Raises:
      ValueError: naming what could not be mapped and the mapping key that would fix it.
    """
    overrides = overrides or {}
    path = Path(path)
    trunk = _trunk(model, overrides, path)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # the frames at qpos0, read by every inference below
    jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
    if len(overrides.get("legs", {})) == robot_model.NUM_LEGS:
        chains = {}
        for leg, names in overrides["legs"].items():
            ids = [jid(n) for n in names]
            missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
            if missing:
                raise ValueError(f"{path} has no joints named {missing} (mapping: [legs] {leg})")
            chains[leg] = ids
    else:
        chains = _leg_chains(model, data, trunk, path)
        for leg, names in overrides.get("legs", {}).items():
            chains[leg] = [jid(n) for n in names]
    joints: list[int] = []
    flipped: list[bool] = []
    for leg in robot_model.LEG_NAMES:
        for kind, j in zip(robot_model.JOINT_KINDS, chains[leg], strict=True):
            name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"{path}: joint {name!r} ({leg} {kind}) is not a hinge")
            body = int(model.jnt_bodyid[j])
            axis = _frame_rotation(data, body, trunk) @ model.jnt_axis[j]
            along = AXES[kind]
            off = np.delete(axis, along)
            if np.max(np.abs(off)) > AXIS_TOLERANCE:
                raise ValueError(
                    f"{path}: joint {name!r} ({leg} {kind}) turns about {axis.round(3).tolist()} "
                    f"in the trunk frame; a {kind} joint here turns about {'xyz'[along]}. Name the "
                    "legs' joints in a mapping file ([legs]) if the inferred order is wrong"
                )
            joints.append(j)
            flipped.append(bool(axis[along] < 0))
    feet = []
    for k, leg in enumerate(robot_model.LEG_NAMES):
        if leg in overrides.get("feet", {}):
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, overrides["feet"][leg])
            if g < 0:
                raise ValueError(
                    f"{path} has no geom named {overrides['feet'][leg]!r} (mapping: [feet])"
                )
        else:
            g = _foot(model, data, joints[3 * k + 2], leg, path)
        feet.append(_name(model, mujoco.mjtObj.mjOBJ_GEOM, g))
    floor = overrides.get("floor", "")
    if not floor:
        planes = [
            g
            for g in range(model.ngeom)
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_bodyid[g] == 0
        ]
        floor = _name(model, mujoco.mjtObj.mjOBJ_GEOM, planes[0]) if planes else ""
    elif mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, floor) < 0:
        raise ValueError(f"{path} has no geom named {floor!r} (mapping: floor)")
    flips = np.asarray(flipped)
    return ModelMapping(
        trunk=_name(model, mujoco.mjtObj.mjOBJ_BODY, trunk),
        joints=tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints),
        feet=tuple(feet),
        flipped=tuple(flipped),
        standing_joints=_standing_joints(model, joints, flips, overrides, path),
        torque_limit=tuple(float(x) for x in _torque_limits(model, joints, overrides, path)),
        servo_gains=tuple(_servo_gains(model, joints)),
        floor=floor,
    )


def _unused_bit(model: mujoco.MjModel) -> int:
    used = int(np.bitwise_or.reduce(np.concatenate([model.geom_contype, model.geom_conaffinity])))
    for bit in range(1, 31):
        if not used & (1 << bit):
            return 1 << bit
    raise ValueError("the model uses every contype / conaffinity bit; free one for the scene walls")


def _project_walls(robot: str) -> list[dict[str, Any]]:
    """The wall slots of the project's model of ``robot``: what a scene loads into."""
    model = robot_model.load_mj_model(robot)
    return [
        {
            "pos": np.array(model.geom_pos[g]),
            "size": np.array(model.geom_size[g]),
            "condim": int(model.geom_condim[g]),
            "priority": int(model.geom_priority[g]),
            "friction": np.array(model.geom_friction[g]),
            "rgba": np.array(model.geom_rgba[g]),
        }
        for g in robot_model.wall_geom_ids(model)
    ]


def _rename(items, renames: dict[str, str]) -> None:
    """Renames in two passes, so that swapped names never collide."""
    moved = []
    for item in items:
        if item.name in renames:
            target = renames[item.name]
            item.name = f"__renaming_{target}"
            moved.append((item, target))
    for item, target in moved:
        item.name = target


def _rename_references(
    spec: mujoco.MjSpec, bodies: dict[str, str], joints: dict[str, str], geoms: dict[str, str]
) -> None:
    """Points what refers to renamed elements by name (light and camera targets, contact
    excludes and pairs, equality constraints) at the new names."""
    for item in (*spec.lights, *spec.cameras):
        item.targetbody = bodies.get(item.targetbody, item.targetbody)
    for exclude in spec.excludes:
        exclude.bodyname1 = bodies.get(exclude.bodyname1, exclude.bodyname1)
        exclude.bodyname2 = bodies.get(exclude.bodyname2, exclude.bodyname2)
    for pair in spec.pairs:
        pair.geomname1 = geoms.get(pair.geomname1, pair.geomname1)
        pair.geomname2 = geoms.get(pair.geomname2, pair.geomname2)
    by_kind = {
        mujoco.mjtObj.mjOBJ_BODY: bodies,
        mujoco.mjtObj.mjOBJ_XBODY: bodies,
        mujoco.mjtObj.mjOBJ_JOINT: joints,
        mujoco.mjtObj.mjOBJ_GEOM: geoms,
    }
    for equality in spec.equalities:
        names = by_kind.get(equality.objtype, {})
        equality.name1 = names.get(equality.name1, equality.name1)
        equality.name2 = names.get(equality.name2, equality.name2)


def _reorder_legs(xml: str, trunk: str, roots: list[str]) -> str:
    """The XML with the trunk's leg subtrees (``roots``, direct children of the trunk,
    in the project's leg order) reordered, so that qpos follows the project's order."""
    tree = ET.ElementTree(ET.fromstring(xml))
    trunk_el = next((b for b in tree.iter("body") if b.get("name") == trunk), None)
    if trunk_el is None:
        raise ValueError(f"the converted XML has no body {trunk!r}")
    children = list(trunk_el)
    slots = [k for k, el in enumerate(children) if el.tag == "body" and el.get("name") in roots]
    by_name = {el.get("name"): el for el in children if el.tag == "body"}
    for slot, name in zip(slots, roots, strict=True):
        trunk_el[slot] = by_name[name]
    return ET.tostring(tree.getroot(), encoding="unicode")


def load(path: str | Path, robot: str, mapping: str | Path | None = None) -> ExternalModel:
    """The MJCF at ``path`` in the project's layout (see the module docstring).

    Args:
      path: the user's MJCF file (a scene with its robot, or the robot alone).
      robot: the project's robot it stands for (its wall slots are copied; its
        controllers, tuned on the project's model, drive it).
      mapping: optional mapping file (:func:`load_mapping`).

    Raises:
      ValueError: a missing or unreadable file, a model that cannot be mapped (the
        message names the part and the mapping key that fixes it), or legs of a shape
        the controllers' kinematics do not describe (:func:`robot_model.leg_geometry`).
    """
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise ValueError(f"measured model {path} does not exist; pass the path of an MJCF file")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as err:  # noqa: BLE001  (MuJoCo raises ValueError or its own errors)
        raise ValueError(f"MuJoCo cannot load {path}: {err}") from err
    overrides = load_mapping(mapping) if mapping else {}
    # Asset folders become absolute, so that the converted XML compiles from a string.
    for attr in ("meshdir", "texturedir"):
        folder = getattr(spec, attr) or ""
        setattr(spec, attr, str((path.parent / folder).resolve()))
    _name_everything(spec)
    model = spec.compile()
    found = infer_mapping(model, overrides, path)
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, found.trunk)

    # Names: trunk, leg bodies, joints, feet and floor get the project's.
    body_names, joint_names, geom_names = {found.trunk: robot_model.TRUNK_BODY}, {}, {}
    for k, (joint, project) in enumerate(zip(found.joints, _project_joint_names(), strict=True)):
        leg, kind = robot_model.LEG_NAMES[k // 3], robot_model.JOINT_KINDS[k % 3]
        joint_names[joint] = project
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        body = _name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[j]))
        body_names[body] = f"{leg}_{BODY_OF_JOINT[kind]}"
    for leg, foot in zip(robot_model.LEG_NAMES, found.feet, strict=True):
        geom_names[foot] = f"{leg}_foot"
    if found.floor:
        geom_names[found.floor] = robot_model.FLOOR_GEOM
    for names, items in (
        (body_names, spec.bodies),
        (joint_names, spec.joints),
        (geom_names, spec.geoms),
    ):
        clash = set(names.values()) & {item.name for item in items if item.name not in names}
        if clash:
            raise ValueError(f"{path} already uses the names {sorted(clash)} for other elements")
        _rename(items, names)
    _rename_references(spec, body_names, joint_names, geom_names)
    if len(spec.tendons):
        raise ValueError(
            f"{path} has tendons; mapping a model with tendons is not supported (remove them "
            "or model the coupling as an equality constraint)"
        )

    for joint, flip in zip(_project_joint_names(), found.flipped, strict=True):
        if flip:
            element = spec.joint(joint)
            element.axis = -np.asarray(element.axis)
            lo, hi = element.range
            element.range = [-hi, -lo]

    # Actuators: torque motors on the 12 joints in the project's order.
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    for key in list(spec.keys):
        spec.delete(key)
    for joint, limit in zip(_project_joint_names(), found.torque_limit, strict=True):
        motor = spec.add_actuator(name=joint, target=joint)
        motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
        motor.set_to_motor()
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-limit, limit]

    # Scene parts: floor, wall slots on a free collision bit, MJX numerics.
    wall_bit = _unused_bit(model)
    robot_bodies = {
        _name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in robot_model.subtree_bodies(model, trunk)
    }
    renamed_bodies = {body_names.get(b, b) for b in robot_bodies}
    for geom in spec.geoms:
        if geom.parent.name in renamed_bodies and (geom.contype or geom.conaffinity):
            if int(geom.type) in robot_model.MJX_BOX_COLLIDERS:
                geom.contype = geom.contype | wall_bit
    if not found.floor:
        spec.worldbody.add_geom(
            name=robot_model.FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05]
        )
    elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    for k, wall in enumerate(_project_walls(robot)):
        if elliptic and wall["condim"] == 1:
            # MJX has no frictionless (condim 1) contact with elliptic cones: nearly so.
            wall["condim"], wall["friction"] = 3, np.array([WALL_FRICTION, 0.0, 0.0])
        spec.worldbody.add_geom(
            name=f"{robot_model.WALL_GEOM_PREFIX}{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=wall["pos"],
            size=wall["size"],
            contype=0,
            conaffinity=wall_bit,
            condim=wall["condim"],
            priority=wall["priority"],
            friction=wall["friction"],
            rgba=wall["rgba"],
        )
    present = {n.name for n in spec.numerics}
    for name in ("max_geom_pairs", "max_contact_points"):
        if name not in present:
            spec.add_numeric(name=name, data=[0.0])

    # Leg order: the legs' root bodies (the trunk's children) in the project's order.
    roots = []
    for k in range(robot_model.NUM_LEGS):
        body = int(
            model.jnt_bodyid[
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, found.joints[3 * k])
            ]
        )
        while int(model.body_parentid[body]) != trunk:
            body = int(model.body_parentid[body])
        name = _name(model, mujoco.mjtObj.mjOBJ_BODY, body)
        roots.append(body_names.get(name, name))
    xml = _reorder_legs(spec.to_xml(), robot_model.TRUNK_BODY, roots)
    converted = mujoco.MjSpec.from_string(xml)
    check = converted.copy().compile()
    ids = [mujoco.mj_name2id(check, mujoco.mjtObj.mjOBJ_JOINT, n) for n in _project_joint_names()]
    if (
        ids != list(range(1, 1 + robot_model.NUM_JOINTS))
        or check.njnt != 1 + robot_model.NUM_JOINTS
    ):
        raise ValueError(
            f"{path}: after mapping, the model has {check.njnt} joints, the legs' at ids {ids}; "
            "the MJX backend needs the free joint and exactly the 12 leg joints"
        )
    try:
        robot_model.leg_geometry(check)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err
    return ExternalModel(path=path, spec=converted, mapping=found)
