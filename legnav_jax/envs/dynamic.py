"""The MJX motion backend: a full rigid-body robot walking under a low-level controller.

One navigation step (``DynamicConfig.nav_dt``, 1 s) is a ``lax.scan`` over controller
ticks, each holding its JointCommand over the MJX physics substeps of one tick; the
backend turns the command into motor torques (PD plus feed-forward, clipped to the torque
limits) at every physics step.

Walls: colliding every scene box with every robot geom is too slow in MJX, so the model
has a few wall-slot box geoms. At the start of each navigation step the backend clips the
scene boxes to a square window around the robot (the body moves at most about 0.5 m in
one step), keeps the ``K`` nearest and writes their position and size into that
environment's model (``model.replace``); unused slots are parked far away. MJX's own
broadphase (``max_geom_pairs``) then keeps only the nearest robot-wall pairs per
collision function.

Randomisation hooks (per-environment params fields): foot-floor friction scale, a
payload on the trunk and, with ``DynamicConfig.terrain_cells``, the heights of a
height-field floor (rough terrain).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from legnav_jax import robot_model
from legnav_jax.control import kinematics
from legnav_jax.envs.types import Motion
from legnav_jax.scenes.types import WALL_HEIGHT


@dataclasses.dataclass(frozen=True)
class DynamicConfig:
    """Static settings of the MJX backend (defaults: the paper's dynamic mode).

    Attributes:
      nav_dt: seconds of motion per navigation step (the 1 Hz policy), s.
      fall_height_drop: the robot fell when the trunk sinks this far below its start
        height, m (the paper: 0.1).
      fall_tilt: ... or when |roll| or |pitch| exceeds this, rad.
      wall_window: half-size of the square around the robot whose walls go into the wall
        slots, m; must exceed the robot's reach plus one step of motion.
      max_wall_pairs: robot-wall geom pairs kept per collision function by MJX's
        bounding-sphere broadphase (``max_geom_pairs``).
      max_wall_contacts: contacts kept per condim group (``max_contact_points``).
      solver_iterations: MJX constraint-solver iterations (Playground uses 1; speed
        against contact accuracy).
      ls_iterations: line-search iterations of the solver (Playground: 5).
      terrain_cells: rows and columns of a height-field floor that replaces the flat
        plane (0: flat plane); ``DynamicParams.terrain`` holds its heights.
      terrain_size: side of the square height field, m; it covers [0, size]^2, where
        the scenes lie.
      terrain_max_height: height of a terrain value of 1, m.
      walls: False leaves the wall slots out of collision (open ground: tracking
        statistics, discrepancy logs, controller tests). The motion is the same as with
        all slots parked (poses agree to 2e-6 m after 20 s), the scene boxes given to
        ``init`` and ``move`` are ignored and ``collided`` is never set; MJX then has no
        robot-wall collision functions to trace, compile and run (A1 + Raibert, 4 x 20 s
        on a 2-core CPU: compile 17.5 s -> 13.4 s, run 3.5 s -> 1.9 s).
      max_accel: rate limit of the command the controller tracks, per axis (m/s^2, m/s^2,
        rad/s^2): each controller tick moves it towards the policy's command by at most
        this times the tick. A jump in command (the policy may go from full forward to
        full reverse between two 1 s steps) otherwise asks a trotting controller for an
        instant change of momentum, and Spot's Raibert trot tips over in about half of 30 s
        episodes of piecewise-random commands; real robots' velocity interfaces ramp
        commands the same way. With 1 m/s^2, Spot's full-range reversal takes 1 s.
    """

    nav_dt: float = 1.0
    fall_height_drop: float = 0.1
    fall_tilt: float = 0.8
    wall_window: float = 1.5
    max_wall_pairs: int = 8
    max_wall_contacts: int = 16
    solver_iterations: int = 4
    ls_iterations: int = 6
    terrain_cells: int = 0
    terrain_size: float = 12.0
    terrain_max_height: float = 0.1
    walls: bool = True
    max_accel: tuple[float, float, float] = (1.0, 1.0, 1.0)


@struct.dataclass
class DynamicParams:
    """Per-environment (possibly randomised) physics and controller numbers.

    Attributes:
      model: the mjx.Model (wall slots are overwritten in every step, never here).
      controller: the controller's params pytree.
      friction: [] scale of the foot and floor sliding friction (1 = the model's).
      payload: [] extra mass on the trunk at its centre of mass, kg.
      terrain: [C, C] height-field values in [0, 1] (x along rows' columns as MuJoCo
        stores them) times ``terrain_max_height``; [0, 0] with a flat floor.
    """

    model: mjx.Model
    controller: Any
    friction: jax.Array
    payload: jax.Array
    terrain: jax.Array


@struct.dataclass
class DynamicState:
    """Backend state of one robot.

    Attributes:
      data: the mjx.Data.
      controller: the controller state.
      boxes: [N, 4] the scene's boxes, m.
      start_height: [] trunk height at ``init``, m (the fall reference).
      last_pose: [3] last finite (x, y, yaw).
      command: [3] the rate-limited command the controller tracks now (m/s, m/s, rad/s).
    """

    data: mjx.Data
    controller: Any
    boxes: jax.Array
    start_height: jax.Array
    last_pose: jax.Array
    command: jax.Array


def ramp_command(v_now: jax.Array, v_cmd: jax.Array, max_change: jax.Array) -> jax.Array:
    """[3] ``v_now`` moved towards ``v_cmd`` by at most ``max_change`` per axis ([3] each)."""
    return v_now + jnp.clip(v_cmd - v_now, -max_change, max_change)


def nearest_walls(
    boxes: jax.Array, centre: jax.Array, window: float, num_slots: int
) -> tuple[jax.Array, jax.Array]:
    """The scene boxes clipped to a window around ``centre``, nearest first.

    Args:
      boxes: [N, 4] (x_min, y_min, x_max, y_max), m.
      centre: [2] robot (x, y), m.
      window: half-size of the square window, m.
      num_slots: K, the number of wall slots (static).

    Returns:
      (pos, size): [K, 3] box centres and half-sizes, m, for the wall geoms; slots with no
      box in the window are parked beyond every scene.
    """
    lo = jnp.maximum(boxes[:, :2], centre - window)
    hi = jnp.minimum(boxes[:, 2:], centre + window)
    inside = jnp.all(hi > lo, axis=-1)
    gap = jnp.maximum(jnp.maximum(lo - centre, centre - hi), 0.0)
    dist = jnp.where(inside, jnp.linalg.norm(gap, axis=-1), jnp.inf)
    neg_dist, idx = jax.lax.top_k(-dist, num_slots)
    used = jnp.isfinite(neg_dist)
    half_height = 0.5 * WALL_HEIGHT
    pos = jnp.concatenate([0.5 * (lo[idx] + hi[idx]), jnp.full((num_slots, 1), half_height)], -1)
    size = jnp.concatenate([0.5 * (hi[idx] - lo[idx]), jnp.full((num_slots, 1), half_height)], -1)
    slot = jnp.arange(num_slots, dtype=jnp.float32)
    parked_pos = jnp.stack(
        [
            robot_model.PARK_DISTANCE + 10.0 * slot,
            jnp.full_like(slot, robot_model.PARK_DISTANCE),
            jnp.full_like(slot, half_height),
        ],
        -1,
    )
    parked_size = jnp.broadcast_to(jnp.array([0.1, 0.1, half_height]), (num_slots, 3))
    return (
        jnp.where(used[:, None], pos, parked_pos),
        jnp.where(used[:, None], size, parked_size),
    )


def _yaw_quat(yaw: jax.Array) -> jax.Array:
    return jnp.stack([jnp.cos(0.5 * yaw), 0.0 * yaw, 0.0 * yaw, jnp.sin(0.5 * yaw)])


def _set_numeric(mj_model: mujoco.MjModel, name: str, value: int) -> None:
    i = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if i < 0:
        raise ValueError(f"the MJCF model has no <numeric name={name!r}>; add it under <custom>")
    mj_model.numeric_data[mj_model.numeric_adr[i]] = value


def _with_terrain(robot: str, config: DynamicConfig) -> mujoco.MjModel:
    """The robot's model with its floor plane turned into a (flat) height field."""
    if config.terrain_cells < 2 or config.terrain_size <= 0 or config.terrain_max_height <= 0:
        raise ValueError(
            "a height-field floor needs terrain_cells >= 2 and positive terrain_size and "
            f"terrain_max_height; got {config.terrain_cells}, {config.terrain_size}, "
            f"{config.terrain_max_height}"
        )
    spec = mujoco.MjSpec.from_file(str(robot_model.model_path(robot)))
    half = 0.5 * config.terrain_size
    field = spec.add_hfield()
    field.name = "terrain"
    field.nrow = field.ncol = config.terrain_cells
    field.size = [half, half, config.terrain_max_height, 0.1]
    field.userdata = [0.0] * (config.terrain_cells * config.terrain_cells)
    floor = spec.geom(robot_model.FLOOR_GEOM)
    floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
    floor.hfieldname = "terrain"
    floor.pos = [half, half, 0.0]
    return spec.compile()


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicBackend:
    """MotionBackend of one robot in MJX; build it with :func:`make`.

    Attributes:
      robot: robot name.
      controller: the low-level controller (see ``legnav_jax.control.base``).
      config: static settings.
      mj_model: the C MuJoCo model (host side; ``default_params`` converts it).
      standing_qpos: [19] standing qpos at the origin, yaw 0.
      wall_ids: [K] geom ids of the wall slots.
      robot_ids: geom ids of the robot's wall colliders.
      friction_ids: geom ids whose friction ``DynamicParams.friction`` scales.
      trunk_id: body id of the trunk.
      torque_limit: [12, 2] actuator torque range, Nm.
      substeps: physics steps per controller tick.
      ticks: controller ticks per navigation step.
    """

    robot: str
    controller: Any
    config: DynamicConfig
    mj_model: mujoco.MjModel
    standing_qpos: np.ndarray
    wall_ids: np.ndarray
    robot_ids: np.ndarray
    friction_ids: np.ndarray
    trunk_id: int
    torque_limit: np.ndarray
    substeps: int
    ticks: int

    @property
    def physics_dt(self) -> float:
        """Seconds of one MJX physics step, s."""
        return float(self.mj_model.opt.timestep)

    @property
    def physics_steps_per_move(self) -> int:
        """Physics steps in one navigation step."""
        return self.substeps * self.ticks

    def default_params(self) -> DynamicParams:
        """Unrandomised params: the robot's model and its controller's numbers."""
        cells = self.config.terrain_cells
        return DynamicParams(
            model=mjx.put_model(self.mj_model),
            controller=self.controller.default_params(),
            friction=jnp.ones((), jnp.float32),
            payload=jnp.zeros((), jnp.float32),
            terrain=jnp.zeros((cells, cells), jnp.float32),
        )

    def _model(self, params: DynamicParams, boxes: jax.Array, centre: jax.Array) -> mjx.Model:
        """The model of this env for one step: terrain (when the config has terrain cells),
        friction and payload applied, and the wall slots placed on the boxes nearest
        ``centre`` ([2] m) when the config has walls."""
        model = params.model
        friction = model.geom_friction.at[self.friction_ids, 0].multiply(params.friction)
        if self.config.terrain_cells:
            model = model.replace(hfield_data=params.terrain.reshape(-1))
        model = model.replace(
            geom_friction=friction,
            body_mass=model.body_mass.at[self.trunk_id].add(params.payload),
        )
        if not self.config.walls:
            # The wall slots collide with nothing (``make`` cleared their contype and
            # conaffinity), so where they stand cannot change the physics.
            return model
        pos, size = nearest_walls(boxes, centre, self.config.wall_window, len(self.wall_ids))
        return model.replace(
            geom_pos=model.geom_pos.at[self.wall_ids].set(pos),
            geom_size=model.geom_size.at[self.wall_ids].set(size),
            geom_rbound=model.geom_rbound.at[self.wall_ids].set(jnp.linalg.norm(size, axis=-1)),
        )

    def _standing_qpos(self, pose: jax.Array) -> jax.Array:
        """[19] qpos of the robot standing at ``pose`` ([3] x, y, yaw)."""
        qpos = jnp.asarray(self.standing_qpos)
        qpos = qpos.at[robot_model.ROOT_POS].set(
            jnp.stack([pose[0], pose[1], qpos[robot_model.ROOT_POS][2]])
        )
        return qpos.at[robot_model.ROOT_QUAT].set(_yaw_quat(pose[2]))

    def _standing_data(self, model: mjx.Model, pose: jax.Array) -> mjx.Data:
        data = mjx.make_data(model).replace(qpos=self._standing_qpos(pose))
        return mjx.forward(model, data)

    def _restart_data(self, data: mjx.Data, pose: jax.Array) -> mjx.Data:
        """``data`` (the finite state at the start of a step, at ``pose``) standing at rest.

        Only qpos and qvel are set, and any non-finite field is zeroed: the derived fields
        (body positions, bias forces, contacts) stay those of ``data``, at the same x, y and
        yaw, until the first ``mjx.step`` recomputes all of them from qpos and qvel. A full
        ``mjx.forward`` here would cost a fifth of the program's trace and compile time for
        a state that only the controller's first tick after a restart reads (PointNav ends
        the episode instead, and its reset runs ``init``).
        """
        data = data.replace(qpos=self._standing_qpos(pose), qvel=jnp.zeros_like(data.qvel))
        return jax.tree_util.tree_map(
            lambda x: (
                jnp.where(jnp.isfinite(x), x, 0.0) if jnp.issubdtype(x.dtype, jnp.floating) else x
            ),
            data,
        )

    def init(
        self, params: DynamicParams, key: jax.Array, boxes: jax.Array, pose: jax.Array
    ) -> DynamicState:
        """A robot standing at ``pose`` ([3] x, y, yaw) among ``boxes`` ([N, 4])."""
        del key
        if boxes.ndim != 2 or boxes.shape[-1] != 4:
            raise ValueError(
                f"boxes must be [N, 4] (x_min, y_min, x_max, y_max), got {boxes.shape}"
            )
        pose = jnp.asarray(pose, jnp.float32)
        data = self._standing_data(self._model(params, boxes, pose[:2]), pose)
        return DynamicState(
            data=data,
            controller=self.controller.init(params.controller),
            boxes=boxes,
            start_height=data.qpos[robot_model.ROOT_POS][2],
            last_pose=pose,
            command=jnp.zeros(3, jnp.float32),
        )

    def pose(self, bstate: DynamicState) -> jax.Array:
        """[3] trunk (x, y, yaw) of the current state."""
        return _pose(bstate.data.qpos)

    def _wall_contact(self, data: mjx.Data) -> jax.Array:
        """[] bool: a wall slot penetrates some geom in ``data``'s contacts."""
        if not self.config.walls:
            return jnp.zeros((), bool)
        contact = data._impl.contact
        with_wall = jnp.any(jnp.isin(contact.geom, jnp.asarray(self.wall_ids)), axis=-1)
        return jnp.any(with_wall & (contact.dist < 0.0))

    def _fallen(self, data: mjx.Data, start_height: jax.Array) -> jax.Array:
        frame = kinematics.heading_frame(data.qpos, data.qvel)
        low = data.qpos[robot_model.ROOT_POS][2] < start_height - self.config.fall_height_drop
        tilted = jnp.maximum(jnp.abs(frame.roll), jnp.abs(frame.pitch)) > self.config.fall_tilt
        return low | tilted

    def move(
        self, params: DynamicParams, bstate: DynamicState, v_cmd: jax.Array, key: jax.Array
    ) -> tuple[DynamicState, Motion]:
        """Walks for ``nav_dt`` seconds under body velocity ``v_cmd`` ([3] vx, vy, wz), which
        the controller tracks through the ``max_accel`` rate limit."""
        del key
        v_cmd = jnp.asarray(v_cmd, jnp.float32)
        model = self._model(params, bstate.boxes, bstate.last_pose[:2])
        lo, hi = jnp.asarray(self.torque_limit[:, 0]), jnp.asarray(self.torque_limit[:, 1])
        max_change = jnp.asarray(self.config.max_accel, jnp.float32) * (
            self.config.nav_dt / self.ticks
        )

        def physics_step(carry, _):
            data, command = carry
            q = data.qpos[robot_model.JOINT_QPOS]
            qd = data.qvel[robot_model.JOINT_QVEL]
            data = mjx.step(model, data.replace(ctrl=jnp.clip(command.torque(q, qd), lo, hi)))
            return (data, command), self._wall_contact(data)

        def control_tick(carry, _):
            data, cstate, v_now, collided, fell = carry
            v_now = ramp_command(v_now, v_cmd, max_change)
            cstate, command = self.controller.act(params.controller, cstate, data, v_now)
            (data, _), touched = jax.lax.scan(
                physics_step, (data, command), None, length=self.substeps
            )
            fell = fell | self._fallen(data, bstate.start_height)
            return (data, cstate, v_now, collided | jnp.any(touched), fell), None

        false = jnp.zeros((), bool)
        (data, cstate, v_now, collided, fell), _ = jax.lax.scan(
            control_tick,
            (bstate.data, bstate.controller, bstate.command, false, false),
            None,
            length=self.ticks,
        )
        invalid = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
        # A diverged env restarts standing at its last valid pose, so its arrays stay
        # finite and vmapped neighbours never see a NaN.
        reset = self._restart_data(bstate.data, bstate.last_pose)
        data = jax.tree_util.tree_map(lambda r, d: jnp.where(invalid, r, d), reset, data)
        cstate = jax.tree_util.tree_map(
            lambda r, c: jnp.where(invalid, r, c), self.controller.init(params.controller), cstate
        )
        pose = jnp.where(invalid, bstate.last_pose, _pose(data.qpos))
        v_now = jnp.where(invalid, 0.0, v_now)
        state = bstate.replace(data=data, controller=cstate, last_pose=pose, command=v_now)
        return state, Motion(
            pose=pose, collided=collided & ~invalid, fell=fell & ~invalid, invalid=invalid
        )


def _pose(qpos: jax.Array) -> jax.Array:
    rot = kinematics.quat_to_matrix(qpos[robot_model.ROOT_QUAT])
    xy = qpos[robot_model.ROOT_POS][:2]
    return jnp.concatenate([xy, jnp.arctan2(rot[1, 0], rot[0, 0])[None]])


def make(
    robot: str, controller: Any | str = "raibert", config: DynamicConfig | None = None
) -> DynamicBackend:
    """The MJX backend of ``robot`` driven by ``controller`` (an object or a registry name).

    Raises:
      ValueError: unknown robot or controller, or a controller rate that is not a whole
        number of physics steps (or does not divide the navigation step).
    """
    from legnav_jax.control import registry

    config = config or DynamicConfig()
    if isinstance(controller, str):
        controller = registry.make(controller, robot)
    mj_model = robot_model.load_mj_model(robot)
    if config.terrain_cells:
        mj_model = _with_terrain(robot, config)
    _set_numeric(mj_model, "max_geom_pairs", config.max_wall_pairs)
    _set_numeric(mj_model, "max_contact_points", config.max_wall_contacts)
    if config.solver_iterations < 1 or config.ls_iterations < 1:
        raise ValueError("solver_iterations and ls_iterations must be at least 1")
    wall_ids = robot_model.wall_geom_ids(mj_model)
    if not config.walls:
        mj_model.geom_contype[wall_ids] = 0
        mj_model.geom_conaffinity[wall_ids] = 0
    mj_model.opt.iterations = config.solver_iterations
    mj_model.opt.ls_iterations = config.ls_iterations

    dt = float(mj_model.opt.timestep)
    substeps = round(controller.control_dt / dt)
    ticks = round(config.nav_dt / controller.control_dt)
    if substeps < 1 or abs(substeps * dt - controller.control_dt) > 1e-9:
        raise ValueError(
            f"controller control_dt={controller.control_dt} s is not a whole number of "
            f"physics steps ({dt} s); pick a multiple of the model's timestep"
        )
    if abs(ticks * controller.control_dt - config.nav_dt) > 1e-6:
        raise ValueError(
            f"nav_dt={config.nav_dt} s is not a whole number of controller ticks "
            f"({controller.control_dt} s)"
        )
    joint_ids = mj_model.actuator_trnid[:, 0]
    if list(joint_ids) != list(range(1, 1 + robot_model.NUM_JOINTS)):
        raise ValueError("robot.xml's motors must drive the 12 leg joints in joint order")

    leg = robot_model.leg_geometry(mj_model)
    pose = robot_model.standing_pose(robot)
    joints = pose.joint_vector()
    height = kinematics.standing_height(pose.joints, leg)
    standing = np.zeros(mj_model.nq, np.float32)
    standing[robot_model.ROOT_POS] = (0.0, 0.0, height)
    standing[robot_model.ROOT_QUAT] = (1.0, 0.0, 0.0, 0.0)
    standing[robot_model.JOINT_QPOS] = joints

    floor = robot_model.geom_ids(mj_model, (robot_model.FLOOR_GEOM,))
    feet_ids = robot_model.geom_ids(mj_model, robot_model.FOOT_GEOMS)
    return DynamicBackend(
        robot=robot,
        controller=controller,
        config=config,
        mj_model=mj_model,
        standing_qpos=standing,
        wall_ids=wall_ids,
        robot_ids=robot_model.geom_ids(mj_model, robot_model.ROBOT_COLLISION_GEOMS),
        friction_ids=np.concatenate([floor, feet_ids]),
        trunk_id=mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, robot_model.TRUNK_BODY),
        torque_limit=np.asarray(mj_model.actuator_ctrlrange, np.float32),
        substeps=substeps,
        ticks=ticks,
    )


def make_backend(
    robot: Any, controller: str = "raibert", control_dt: float = 1.0
) -> tuple[DynamicBackend, DynamicParams]:
    """The backend and its default params, as PointNav's ``make_backend`` asks for them.

    Args:
      robot: a ``legnav_jax.robots.Robot`` or a robot name.
      controller: registered low-level controller name.
      control_dt: seconds of motion per navigation action, s.
    """
    name = robot if isinstance(robot, str) else robot.name
    backend = make(name, controller, DynamicConfig(nav_dt=control_dt))
    return backend, backend.default_params()
