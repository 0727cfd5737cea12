"""The MJX wheeled backend: a differential-drive robot (PyRobot's LoCoBot) under wheel PD.

The wheeled baseline of *Coupling Vision and Proprioception* (seed 001, supplement
section 4): the same navigation policies and planners drive it through the same
:class:`~legnav_jax.envs.types.MotionBackend` API as the legged robots. One navigation
step (``WheeledConfig.nav_dt``) is a ``lax.scan`` over 100 Hz control ticks; each tick
turns the rate-limited body command (vx, wz) into wheel speeds by the differential-drive
kinematics,

    omega_left  = (vx - wz L / 2) / r,    omega_right = (vx + wz L / 2) / r,

(r the wheel radius, L the wheel separation; a differential drive has no sideways motion,
so the command's vy is not used), and at every physics step a PD law on each wheel's
angle against its integrated speed target gives the wheel torque,

    tau = strength * (Kp (theta* - theta) + Kd (omega* - omega)),  clipped to the limit.

The seed gives the gains (Kp 10, Kd 0.05) but not the law; a PD on wheel speed with
Kp 10 Nm s/rad would have a time constant of a third of a millisecond against the
wheel's inertia, under the 2 ms physics step, so the gains are read as angle and speed
gains. The target angle is kept within the torque limit's reach of the wheel
(``|theta* - theta| <= limit / Kp``), so a wheel held by a wall does not wind up a
target that would jerk the robot when it frees.

Walls, environment factors (friction, payload, motor strengths of the two wheels,
rough ground) and NaN handling are those of the legged backend (:mod:`.dynamic`,
:mod:`.mjx_robot`), whose helpers this module reuses: the robot object has the fields
:func:`~legnav_jax.envs.mjx_robot.apply_factors` and
:func:`~legnav_jax.envs.mjx_robot.terrain_height` read. A fall is a tip-over: the base
tilted past ``fall_tilt``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from legnav_jax import robot_model, robots
from legnav_jax.control import kinematics
from legnav_jax.envs import dynamic, mjx_linesearch, mjx_robot, slots
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs.factors import Factors
from legnav_jax.envs.mjx_robot import PhysicsParams
from legnav_jax.envs.types import Motion, MotionOptions
from legnav_jax.robots import Robot
from legnav_jax.scenes.types import as_rows

WHEEL_JOINTS = ("wheel_left", "wheel_right")
"""The wheel hinges in qpos / ctrl order (each turns about the body's +y: forward)."""
ROOT_QPOS = 7
"""qpos entries of the free joint (position, unit quaternion w-first); the wheels follow."""
ROOT_QVEL = 6
"""qvel entries of the free joint (world linear, body angular velocity)."""
CONTACT_GEOMS = ("wheel_left", "wheel_right", "caster_front", "caster_back")
"""The geoms that stand on the floor (whose floor heights lift the robot at ``init``)."""


@dataclasses.dataclass(frozen=True)
class WheelParams:
    """The wheels and their controller, from ``[wheeled]`` of the robot's ``params.toml``.

    Attributes:
      wheel_radius: m.
      wheel_separation: distance between the wheels' contact points, m.
      kp: wheel angle gain, Nm/rad.
      kd: wheel speed gain, Nm s/rad.
      control_dt: seconds per control tick (the rate wheel targets are set at), s.
    """

    wheel_radius: float
    wheel_separation: float
    kp: float
    kd: float
    control_dt: float

    def wheel_speeds(self, command: jax.Array) -> jax.Array:
        """[2] (left, right) wheel speed targets, rad/s, of a body command [3] (vx m/s,
        vy unused, wz rad/s)."""
        half_track = 0.5 * self.wheel_separation * command[2]
        return jnp.stack([command[0] - half_track, command[0] + half_track]) / self.wheel_radius


def wheel_params(name: str) -> WheelParams:
    """The ``[wheeled]`` table of robot ``name``.

    Raises:
      ValueError: the robot has no ``[wheeled]`` table (it is not a wheeled robot) or the
        table lacks a field.
    """
    table = robots.load_section(name, "wheeled")
    fields = [f.name for f in dataclasses.fields(WheelParams)]
    missing = [f for f in fields if f not in table]
    if missing:
        raise ValueError(f"robots/{name}/params.toml [wheeled] is missing {', '.join(missing)}")
    return WheelParams(**{f: float(table[f]) for f in fields})


@dataclasses.dataclass(frozen=True)
class WheeledConfig:
    """Static settings of the wheeled backend.

    Attributes:
      nav_dt: seconds of motion per navigation step, s.
      fall_tilt: the robot tipped over when its base tilts past this, rad.
      wall_window, max_wall_pairs, max_wall_contacts: as :class:`.dynamic.DynamicConfig`.
      solver_iterations, ls_iterations: MJX constraint-solver and line-search iterations.
      terrain_cells, terrain_size, terrain_max_height: a height-field floor, as
        :class:`.dynamic.DynamicConfig` (0 cells: the flat plane).
      pillar_slots: P, the slots for the scene's cylinders nearest the robot, as
        :class:`.dynamic.DynamicConfig`.
      walls: False leaves the wall and pillar slots out of collision (open ground).
      max_accel: rate limit of the command the wheels track, per axis (m/s^2, m/s^2,
        rad/s^2), as the legged backend's, with a faster yaw (a wheeled base turns at
        up to 3 rad/s).
    """

    nav_dt: float = 1.0
    fall_tilt: float = 0.8
    wall_window: float = 1.5
    max_wall_pairs: int = 8
    max_wall_contacts: int = 16
    solver_iterations: int = 4
    ls_iterations: int = 6
    terrain_cells: int = 0
    terrain_size: float = 12.0
    terrain_max_height: float = 0.1
    pillar_slots: int = robot_model.PILLAR_SLOTS
    walls: bool = True
    max_accel: tuple[float, float, float] = (1.0, 1.0, 2.0)


@dataclasses.dataclass(frozen=True, eq=False)
class WheeledRobot:
    """A wheeled robot's MJX model and the indices the backend needs; build it with
    :func:`make_robot`. Its ``trunk_id``, ``trunk_path``, ``friction_ids`` and ``config``
    are what :func:`~legnav_jax.envs.mjx_robot.apply_factors` and
    :func:`~legnav_jax.envs.mjx_robot.terrain_height` read.

    Attributes:
      name: robot name.
      config: static settings.
      mj_model: the C MuJoCo model (host side).
      wheels: the wheels and their PD gains.
      wall_ids: [K] geom ids of the wall slots (boxes).
      pillar_ids: [P] geom ids of the pillar slots (upright capsules).
      wall_sensors: [K] sensordata addresses of the wall slots' contact counts.
      pillar_sensors: [P] sensordata addresses of the pillar slots' contact counts.
      friction_ids: geom ids whose friction the friction factor scales (floor, wheels).
      trunk_id: body id of the base.
      trunk_path: body ids of the base and its ancestors, up to the world.
      torque_limit: [2, 2] wheel torque ranges, Nm.
      contact_points: [4, 2] (x, y) of the floor contacts in the base frame, m.
    """

    name: str
    config: WheeledConfig
    mj_model: mujoco.MjModel
    wheels: WheelParams
    wall_ids: np.ndarray
    pillar_ids: np.ndarray
    wall_sensors: np.ndarray
    pillar_sensors: np.ndarray
    friction_ids: np.ndarray
    trunk_id: int
    trunk_path: tuple[int, ...]
    torque_limit: np.ndarray
    contact_points: np.ndarray

    @property
    def physics_dt(self) -> float:
        """Seconds of one MJX physics step, s."""
        return float(self.mj_model.opt.timestep)


def make_robot(name: str, config: WheeledConfig | None = None) -> WheeledRobot:
    """The MJX model of wheeled robot ``name`` (``robots/<name>/robot.xml`` with a
    ``[wheeled]`` table) prepared for batched simulation.

    Raises:
      ValueError: not a wheeled robot, a model without the wheel joints, motors, wall
        slots or contact geoms named in this module, or bad terrain settings.
    """
    config = config or WheeledConfig()
    wheels = wheel_params(name)
    spec = mujoco.MjSpec.from_file(str(robot_model.model_path(name)))
    if config.terrain_cells:
        mjx_robot.add_terrain(spec, config)
    mjx_robot.set_numeric(spec, "max_geom_pairs", config.max_wall_pairs)
    mjx_robot.set_numeric(spec, "max_contact_points", config.max_wall_contacts)
    robot_model.add_pillar_slots(spec, config.pillar_slots)
    robot_model.add_contact_sensors(spec, feet=False)
    mj_model = spec.compile()
    mj_model.opt.iterations = config.solver_iterations
    mj_model.opt.ls_iterations = config.ls_iterations
    wall_ids, pillar_ids = mjx_robot.slot_ids(mj_model, config.walls)
    joints = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in WHEEL_JOINTS]
    if (
        mj_model.nq != ROOT_QPOS + len(WHEEL_JOINTS)
        or min(joints) < 0
        or list(mj_model.actuator_trnid[:, 0]) != joints
    ):
        raise ValueError(
            f"robots/{name}/robot.xml must be a free base with hinges {WHEEL_JOINTS} and one "
            "motor on each, in that order"
        )
    trunk = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, robot_model.TRUNK_BODY)
    if trunk < 0:
        raise ValueError(f"robots/{name}/robot.xml has no body {robot_model.TRUNK_BODY!r}")
    floor = robot_model.geom_ids(mj_model, (robot_model.FLOOR_GEOM,))
    contacts = robot_model.geom_ids(mj_model, CONTACT_GEOMS)
    mj_data = mujoco.MjData(mj_model)
    mujoco.mj_kinematics(mj_model, mj_data)
    path = [trunk]
    while path[-1] != 0:
        path.append(int(mj_model.body_parentid[path[-1]]))
    return WheeledRobot(
        name=name,
        config=config,
        mj_model=mj_model,
        wheels=wheels,
        wall_ids=wall_ids,
        pillar_ids=pillar_ids,
        wall_sensors=robot_model.wall_sensor_addresses(mj_model),
        pillar_sensors=robot_model.pillar_sensor_addresses(mj_model),
        friction_ids=np.concatenate([floor, contacts[: len(WHEEL_JOINTS)]]),
        trunk_id=trunk,
        trunk_path=tuple(path),
        torque_limit=np.asarray(mj_model.actuator_ctrlrange, np.float32),
        contact_points=np.asarray(mj_data.geom_xpos[contacts, :2], np.float32),
    )


@struct.dataclass
class WheeledState:
    """Backend state of one robot.

    Attributes:
      data: the mjx.Data.
      target: [2] the wheels' target angles, rad.
      boxes: [N, 6] the scene's obstacle rows (x_min, y_min, x_max, y_max, yaw, kind), m
        and rad (:mod:`legnav_jax.scenes.types`).
      factors: the environment factors of this episode (the first two motor strengths
        are the wheels').
      last_pose: [3] last finite (x, y, yaw).
      command: [3] the rate-limited command the wheels track now (m/s, m/s, rad/s).
    """

    data: mjx.Data
    target: jax.Array
    boxes: jax.Array
    factors: Factors
    last_pose: jax.Array
    command: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class WheeledBackend:
    """MotionBackend of a differential-drive robot in MJX; build it with :func:`make`.

    Attributes:
      robot: the simulated robot.
      config: static settings.
      substeps: physics steps per control tick.
      ticks: control ticks per navigation step.
    """

    robot: WheeledRobot
    config: WheeledConfig
    substeps: int
    ticks: int

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The C MuJoCo model (host side)."""
        return self.robot.mj_model

    @property
    def physics_dt(self) -> float:
        """Seconds of one MJX physics step, s."""
        return self.robot.physics_dt

    def default_params(self, randomization: str = "none") -> PhysicsParams:
        """The model as written, its floor and the named factor randomisation
        (:data:`~legnav_jax.envs.factors.RANDOMIZATIONS`) that every ``init`` draws from."""
        ranges = factors_lib.get_randomization(randomization)
        if ranges.rough and not self.config.terrain_cells:
            raise ValueError(
                f"randomization {randomization!r} has rough ground: set terrain_cells > 0"
            )
        if ranges.terrain_scale[1] > self.config.terrain_max_height + 1e-9:
            raise ValueError(
                f"randomization {randomization!r} has terrain up to {ranges.terrain_scale[1]} "
                f"m, over the height field's terrain_max_height {self.config.terrain_max_height}"
            )
        cells, size = self.config.terrain_cells, self.config.terrain_size
        terrain = mjx_robot.terrain_pattern(cells, size) if cells else np.zeros((1, 1), np.float32)
        return PhysicsParams(
            model=mjx.put_model(self.robot.mj_model),
            terrain=jnp.asarray(terrain),
            randomization=ranges,
        )

    def _model(
        self, params: PhysicsParams, factors: Factors, boxes: jax.Array, centre: jax.Array
    ) -> mjx.Model:
        """The model of this env for one step: factors applied, wall and pillar slots
        placed on the obstacles ([N, 6] rows) nearest ``centre`` ([2] m)."""
        model = mjx_robot.apply_factors(self.robot, params, factors)
        if not self.config.walls:
            return model
        robot = self.robot
        return slots.place_slots(
            model, robot.wall_ids, robot.pillar_ids, boxes, centre, self.config.wall_window
        )

    def _rest_qpos(self, params: PhysicsParams, factors: Factors, pose: jax.Array) -> jax.Array:
        """[9] qpos at rest at ``pose`` ([3] x, y, yaw), lifted onto the highest floor
        under its wheels and casters, wheels at angle 0."""
        c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
        points = pose[:2] + jnp.asarray(self.robot.contact_points) @ jnp.array([[c, s], [-s, c]])
        floor = jnp.max(mjx_robot.terrain_height(self.robot, params, factors, points))
        quat = jnp.stack([jnp.cos(0.5 * pose[2]), 0.0 * c, 0.0 * c, jnp.sin(0.5 * pose[2])])
        return jnp.concatenate([pose[:2], floor[None], quat, jnp.zeros(len(WHEEL_JOINTS))])

    def init(
        self, params: PhysicsParams, key: jax.Array, boxes: jax.Array, pose: jax.Array
    ) -> WheeledState:
        """A robot at rest at ``pose`` ([3] x, y, yaw) among ``boxes`` ([N, 6] obstacle
        rows, or [N, 4] axis-aligned boxes), with environment factors drawn from ``key``."""
        return self.init_with(params, mjx_robot.randomize(params, key), boxes, pose)

    def init_with(
        self, params: PhysicsParams, factors: Factors, boxes: jax.Array, pose: jax.Array
    ) -> WheeledState:
        """:meth:`init` with the given environment factors."""
        mjx_robot.check_boxes(boxes, self.config.pillar_slots)
        boxes = as_rows(jnp.asarray(boxes))
        pose = jnp.asarray(pose, jnp.float32)
        model = self._model(params, factors, boxes, pose[:2])
        data = mjx.make_data(model).replace(qpos=self._rest_qpos(params, factors, pose))
        data = mjx.forward(model, data)
        return WheeledState(
            data=data,
            target=jnp.zeros(len(WHEEL_JOINTS), jnp.float32),
            boxes=boxes,
            factors=factors,
            last_pose=pose,
            command=jnp.zeros(3, jnp.float32),
        )

    def pose(self, bstate: WheeledState) -> jax.Array:
        """[3] base (x, y, yaw) of the current state."""
        return mjx_robot.base_pose(bstate.data.qpos)

    def factors(self, params: PhysicsParams, bstate: WheeledState) -> jax.Array:
        """[17] the episode's factors in RMA's e_t layout (the two wheels' strengths in the
        first two motor entries; the other ten are drawn but drive nothing)."""
        xy = bstate.data.qpos[:2]
        floor = mjx_robot.terrain_height(self.robot, params, bstate.factors, xy)
        return factors_lib.privileged_factors(bstate.factors, floor)

    def move(
        self, params: PhysicsParams, bstate: WheeledState, v_cmd: jax.Array, key: jax.Array
    ) -> tuple[WheeledState, Motion]:
        """Drives for ``nav_dt`` seconds under body velocity ``v_cmd`` ([3] vx, vy, wz; vy is
        not used), tracked through the ``max_accel`` rate limit and the wheel PD."""
        del key
        robot, factors, wheels = self.robot, bstate.factors, self.robot.wheels
        v_cmd = jnp.asarray(v_cmd, jnp.float32)
        model = self._model(params, factors, bstate.boxes, bstate.last_pose[:2])
        max_change = jnp.asarray(self.config.max_accel, jnp.float32) * wheels.control_dt
        strength = factors.motor_strength[: len(WHEEL_JOINTS)]
        lo, hi = jnp.asarray(robot.torque_limit[:, 0]), jnp.asarray(robot.torque_limit[:, 1])
        reach = jnp.maximum(jnp.abs(lo), jnp.abs(hi)) / wheels.kp
        dt = self.physics_dt
        cos_tilt = jnp.cos(self.config.fall_tilt)

        def physics_step(carry, _):
            data, target, speed = carry
            angle, rate = data.qpos[ROOT_QPOS:], data.qvel[ROOT_QVEL:]
            target = angle + jnp.clip(target + speed * dt - angle, -reach, reach)
            tau = strength * (wheels.kp * (target - angle) + wheels.kd * (speed - rate))
            data = mjx_linesearch.step(model, data.replace(ctrl=jnp.clip(tau, lo, hi)))
            return (data, target, speed), mjx_robot.wall_contact(robot, data)

        def control_tick(carry, _):
            data, target, v_now, collided, fell = carry
            v_now = dynamic.ramp_command(v_now, v_cmd, max_change)
            (data, target, _), touched = jax.lax.scan(
                physics_step, (data, target, wheels.wheel_speeds(v_now)), None, self.substeps
            )
            up = kinematics.quat_to_matrix(data.qpos[3:ROOT_QPOS])[2, 2]
            return (data, target, v_now, collided | jnp.any(touched), fell | (up < cos_tilt)), None

        false = jnp.zeros((), bool)
        (data, target, v_now, collided, fell), _ = jax.lax.scan(
            control_tick,
            (bstate.data, bstate.target, bstate.command, false, false),
            None,
            length=self.ticks,
        )
        invalid = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
        # A diverged env restarts at rest at its last valid pose, so its arrays stay
        # finite and vmapped neighbours never see a NaN (the legged backend's rule).
        rest = bstate.data.replace(
            qpos=self._rest_qpos(params, factors, bstate.last_pose),
            qvel=jnp.zeros_like(bstate.data.qvel),
        )
        rest = jax.tree_util.tree_map(
            lambda x: (
                jnp.where(jnp.isfinite(x), x, 0.0) if jnp.issubdtype(x.dtype, jnp.floating) else x
            ),
            rest,
        )
        data = jax.tree_util.tree_map(lambda r, d: jnp.where(invalid, r, d), rest, data)
        target = jnp.where(invalid, 0.0, target)
        pose = jnp.where(invalid, bstate.last_pose, mjx_robot.base_pose(data.qpos))
        v_now = jnp.where(invalid, 0.0, v_now)
        state = bstate.replace(data=data, target=target, last_pose=pose, command=v_now)
        return state, Motion(
            pose=pose, collided=collided & ~invalid, fell=fell & ~invalid, invalid=invalid
        )


def make(robot: str, config: WheeledConfig | None = None) -> WheeledBackend:
    """The MJX wheeled backend of ``robot``.

    Raises:
      ValueError: not a wheeled robot, or a control rate that is not a whole number of
        physics steps (or does not divide the navigation step).
    """
    config = config or WheeledConfig()
    sim = make_robot(robot, config)
    dt, control_dt = sim.physics_dt, sim.wheels.control_dt
    substeps = round(control_dt / dt)
    ticks = round(config.nav_dt / control_dt)
    if substeps < 1 or abs(substeps * dt - control_dt) > 1e-9:
        raise ValueError(
            f"robots/{robot}/params.toml [wheeled] control_dt={control_dt} s is not a whole "
            f"number of physics steps ({dt} s)"
        )
    if ticks < 1 or abs(ticks * control_dt - config.nav_dt) > 1e-6:
        raise ValueError(
            f"nav_dt={config.nav_dt} s is not a whole number of control ticks ({control_dt} s)"
        )
    return WheeledBackend(robot=sim, config=config, substeps=substeps, ticks=ticks)


def make_backend(
    robot: Robot, options: MotionOptions, cylinders: bool = True
) -> tuple[WheeledBackend, PhysicsParams]:
    """The wheeled backend of ``robot`` and its params (registry factory).

    Reads ``options.control_dt`` and ``options.randomization`` (rough ground gives the
    floor a height field of :data:`.dynamic.TERRAIN_CELLS` cells). The wheels have their
    own PD, so ``options.controller`` (a legged robot's controller) is not read. Without
    ``cylinders`` in the scenes the model has no pillar slots.

    Raises:
      ValueError: a measured model (only legged robots can be mapped from a user's MJCF).
    """
    if options.measured_model:
        raise ValueError(
            f"measured model {options.measured_model!r}: the wheeled backend simulates the "
            f"project's robots/{robot.name}/robot.xml only; use --sim dynamic for a user's "
            "legged MJCF"
        )
    ranges = factors_lib.get_randomization(options.randomization)
    config = WheeledConfig(
        nav_dt=options.control_dt, pillar_slots=robot_model.PILLAR_SLOTS if cylinders else 0
    )
    if ranges.rough:
        config = dataclasses.replace(
            config,
            terrain_cells=dynamic.TERRAIN_CELLS,
            terrain_max_height=ranges.terrain_scale[1],
        )
    backend = make(robot.name, config)
    return backend, backend.default_params(options.randomization)
