"""The MJX motion backend: a full rigid-body robot walking under a low-level controller.

One navigation step (``DynamicConfig.nav_dt``, 1 s) is a ``lax.scan`` over controller
ticks, each holding its JointCommand over the MJX physics substeps of one tick; the
backend turns the command into motor torques (PD plus feed-forward, times each motor's
strength, clipped to the torque limits) at every physics step. The robot itself (model
preparation, environment factors, standing, torques, contacts, falls) is
:mod:`legnav_jax.envs.mjx_robot`, which a locomotion task uses without navigation.

Walls: colliding every scene obstacle with every robot geom is too slow in MJX, so the
model has a few slot geoms: ``K`` wall slots (boxes) and ``P`` pillar slots (upright
capsules). At the start of each navigation step the backend writes the obstacles nearest
the robot into that environment's model (``model.replace``, :mod:`.slots`): the scene's
(turned) boxes clipped to a square window around the robot (the body moves at most about
0.5 m in one step) into the wall slots, its cylinders into the pillar slots; unused
slots are parked far away. MJX's own broadphase (``max_geom_pairs``) then keeps only the
nearest robot-slot pairs per collision function; contact sensors on the slots say when
the robot touches one.

Environment factors (friction, a payload and its position, motor strengths, terrain
roughness) are drawn at every ``init`` (so at every PointNav reset) from the params'
randomisation, kept in the state, and applied to that environment's model every step;
:meth:`DynamicBackend.factors` reports them as the privileged observation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from legnav_jax import robot_model
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import mjx_robot
from legnav_jax.envs import physics as physics_variants
from legnav_jax.envs.factors import Factors
from legnav_jax.envs.mjx_robot import MjxRobot, PhysicsConfig, PhysicsParams
from legnav_jax.envs.slots import place_slots
from legnav_jax.envs.types import Motion, MotionOptions
from legnav_jax.robots import Robot
from legnav_jax.scenes.types import as_rows


@dataclasses.dataclass(frozen=True)
class DynamicConfig:
    """Static settings of the MJX backend (defaults: the paper's dynamic mode).

    Attributes:
      nav_dt: seconds of motion per navigation step (the 1 Hz policy), s.
      fall_height_drop: the robot fell when the trunk sinks this far below its start
        height over the floor under it, m (the paper: 0.1).
      fall_tilt: ... or when |roll| or |pitch| exceeds this, rad.
      wall_window: half-size of the square around the robot whose obstacles go into the
        wall and pillar slots, m (a turned box's square is turned with it); must exceed
        the robot's reach plus one step of motion.
      max_wall_pairs: robot-wall geom pairs kept per collision function by MJX's
        bounding-sphere broadphase (``max_geom_pairs``).
      max_wall_contacts: contacts kept per condim group (``max_contact_points``).
      solver_iterations: MJX constraint-solver iterations (Playground uses 1; speed
        against contact accuracy).
      ls_iterations: line-search iterations of the solver (Playground: 5).
      terrain_cells: rows and columns of a height-field floor that replaces the flat
        plane (0: flat plane); its unit heights are in the params, its height scale is
        an environment factor.
      terrain_size: side of the square height field, m; it covers [0, size]^2, where
        the scenes lie.
      terrain_max_height: the largest terrain scale, m.
      pillar_slots: P, the slots for the scene's cylinders nearest the robot
        (:data:`legnav_jax.robot_model.PILLAR_SLOTS` says why 4); 0: cylinders collide
        with nothing.
      walls: False leaves the wall and pillar slots out of collision (open ground: tracking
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
      timestep: the physics step, s (None: the model's, or the controller's own
        ``physics_dt`` when it has one: a walking policy runs at the step it learnt at).
      model_file: a user's MJCF of the robot (the "measured" robot) instead of the
        project's model; see :class:`~legnav_jax.envs.mjx_robot.PhysicsConfig`.
      model_mapping: its mapping file (TOML), or None to infer the mapping.
      self_collisions: False: the robot's parts never collide with each other (see
        :class:`~legnav_jax.envs.mjx_robot.PhysicsConfig`).
      linesearch: how MJX's line search runs (``auto``, ``scan``, ``early_exit``; see
        :class:`~legnav_jax.envs.mjx_robot.PhysicsConfig`).
      timestep_scale: the physics step is ``timestep`` (or the model's) times this; a
        named implementation of :mod:`legnav_jax.envs.physics` sets it.
      frames_per_move: joint configurations kept from each navigation step, evenly spaced
        over its controller ticks and ending with its last (a video of the episode,
        :mod:`legnav_jax.video`); 0 keeps none and costs nothing.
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
    pillar_slots: int = robot_model.PILLAR_SLOTS
    walls: bool = True
    max_accel: tuple[float, float, float] = (1.0, 1.0, 1.0)
    timestep: float | None = None
    model_file: str | None = None
    model_mapping: str | None = None
    self_collisions: bool = True
    linesearch: str = "auto"
    timestep_scale: float = 1.0
    frames_per_move: int = 0

    @property
    def physics(self) -> PhysicsConfig:
        """The simulated robot's settings (:class:`~legnav_jax.envs.mjx_robot.PhysicsConfig`)."""
        names = {f.name for f in dataclasses.fields(PhysicsConfig)}
        return PhysicsConfig(**{n: getattr(self, n) for n in names})


@struct.dataclass
class DynamicParams:
    """The backend's arrays, shared by a batch of environments.

    Attributes:
      physics: the robot's model, floor heights and factor ranges.
      controller: the controller's params pytree.
    """

    physics: PhysicsParams
    controller: Any


@struct.dataclass
class DynamicState:
    """Backend state of one robot.

    Attributes:
      data: the mjx.Data.
      controller: the controller state.
      boxes: [N, 6] the scene's obstacle rows (x_min, y_min, x_max, y_max, yaw, kind), m
        and rad (:mod:`legnav_jax.scenes.types`).
      factors: the environment factors of this episode (drawn at ``init``).
      start_clearance: [] trunk height over the floor at ``init``, m (the fall reference).
      last_pose: [3] last finite (x, y, yaw).
      command: [3] the rate-limited command the controller tracks now (m/s, m/s, rad/s).
      frames: [F, nq] qpos at F evenly spaced ticks of the last move (F =
        ``frames_per_move``, 0 by default; after ``init``, the standing pose).
    """

    data: mjx.Data
    controller: Any
    boxes: jax.Array
    factors: Factors
    start_clearance: jax.Array
    last_pose: jax.Array
    command: jax.Array
    frames: jax.Array


def ramp_command(v_now: jax.Array, v_cmd: jax.Array, max_change: jax.Array) -> jax.Array:
    """[3] ``v_now`` moved towards ``v_cmd`` by at most ``max_change`` per axis ([3] each)."""
    return v_now + jnp.clip(v_cmd - v_now, -max_change, max_change)


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicBackend:
    """MotionBackend of one robot in MJX; build it with :func:`make`.

    Attributes:
      robot: the simulated robot (:class:`~legnav_jax.envs.mjx_robot.MjxRobot`).
      controller: the low-level controller (see ``legnav_jax.control.base``).
      config: static settings.
      substeps: physics steps per controller tick.
      ticks: controller ticks per navigation step.
    """

    robot: MjxRobot
    controller: Any
    config: DynamicConfig
    substeps: int
    ticks: int

    @property
    def mj_model(self):
        """The C MuJoCo model (host side)."""
        return self.robot.mj_model

    @property
    def physics_dt(self) -> float:
        """Seconds of one MJX physics step, s."""
        return self.robot.physics_dt

    @property
    def physics_steps_per_move(self) -> int:
        """Physics steps in one navigation step."""
        return self.substeps * self.ticks

    def default_params(self, randomization: str = "none") -> DynamicParams:
        """The robot's model, its controller's numbers and the named factor randomisation
        (:data:`~legnav_jax.envs.factors.RANDOMIZATIONS`) that every ``init`` draws from
        (default: the model as written).

        A controller that plans with a model of the robot (``params_for_model(mj_model,
        qpos)``, MPC's) gets a measured model's own mass properties; the others, and every
        controller on the project's models, their ``default_params()``."""
        for_model = getattr(self.controller, "params_for_model", None)
        if self.robot.config.model_file and for_model is not None:
            controller = for_model(self.robot.mj_model, self.robot.standing_qpos)
        else:
            controller = self.controller.default_params()
        return DynamicParams(
            physics=self.robot.default_params(factors_lib.get_randomization(randomization)),
            controller=controller,
        )

    def _model(
        self, params: DynamicParams, factors: Factors, boxes: jax.Array, centre: jax.Array
    ) -> mjx.Model:
        """The model of this env for one step: its factors applied, and the wall and
        pillar slots placed on the obstacles ([N, 6] rows) nearest ``centre`` ([2] m)
        when the config has walls (:func:`place_slots`)."""
        model = mjx_robot.apply_factors(self.robot, params.physics, factors)
        if not self.config.walls:
            # The slots collide with nothing (``make`` cleared their contype and
            # conaffinity), so where they stand cannot change the physics.
            return model
        robot = self.robot
        return place_slots(
            model, robot.wall_ids, robot.pillar_ids, boxes, centre, self.config.wall_window
        )

    def _standing_qpos(self, params: DynamicParams, factors: Factors, pose: jax.Array):
        """[19] qpos of the robot standing at ``pose`` ([3] x, y, yaw) on its floor."""
        floor = mjx_robot.feet_floor_height(self.robot, params.physics, factors, pose)
        return mjx_robot.standing_qpos(self.robot, pose, floor)

    def _restart_data(
        self, params: DynamicParams, factors: Factors, data: mjx.Data, pose: jax.Array
    ) -> mjx.Data:
        """``data`` (the finite state at the start of a step, at ``pose``) standing at rest.

        Only qpos and qvel are set, and any non-finite field is zeroed: the derived fields
        (body positions, bias forces, contacts) stay those of ``data``, at the same x, y and
        yaw, until the first ``mjx.step`` recomputes all of them from qpos and qvel. A full
        ``mjx.forward`` here would cost a fifth of the program's trace and compile time for
        a state that only the controller's first tick after a restart reads (PointNav ends
        the episode instead, and its reset runs ``init``).
        """
        data = data.replace(
            qpos=self._standing_qpos(params, factors, pose), qvel=jnp.zeros_like(data.qvel)
        )
        return jax.tree_util.tree_map(
            lambda x: (
                jnp.where(jnp.isfinite(x), x, 0.0) if jnp.issubdtype(x.dtype, jnp.floating) else x
            ),
            data,
        )

    def init(
        self, params: DynamicParams, key: jax.Array, boxes: jax.Array, pose: jax.Array
    ) -> DynamicState:
        """A robot standing at ``pose`` ([3] x, y, yaw) among ``boxes`` ([N, 6] obstacle
        rows, or [N, 4] axis-aligned boxes), with environment factors drawn from ``key``."""
        return self.init_with(params, mjx_robot.randomize(params.physics, key), boxes, pose)

    def init_with(
        self, params: DynamicParams, factors: Factors, boxes: jax.Array, pose: jax.Array
    ) -> DynamicState:
        """:meth:`init` with the given environment factors (benchmarks fix them)."""
        mjx_robot.check_boxes(boxes, self.config.pillar_slots)
        boxes = as_rows(jnp.asarray(boxes))
        pose = jnp.asarray(pose, jnp.float32)
        model = self._model(params, factors, boxes, pose[:2])
        data = mjx.make_data(model).replace(qpos=self._standing_qpos(params, factors, pose))
        data = mjx.forward(model, data)
        return DynamicState(
            data=data,
            controller=self.controller.init(params.controller),
            boxes=boxes,
            factors=factors,
            start_clearance=mjx_robot.clearance(self.robot, params.physics, factors, data.qpos),
            last_pose=pose,
            command=jnp.zeros(3, jnp.float32),
            frames=jnp.tile(data.qpos, (self.config.frames_per_move, 1)),
        )

    def pose(self, bstate: DynamicState) -> jax.Array:
        """[3] trunk (x, y, yaw) of the current state."""
        return mjx_robot.base_pose(bstate.data.qpos)

    def factors(self, params: DynamicParams, bstate: DynamicState) -> jax.Array:
        """[17] the episode's environment factors as RMA's e_t (the privileged
        observation; :func:`legnav_jax.envs.mjx_robot.privileged_factors`)."""
        xy = bstate.data.qpos[robot_model.ROOT_POS][:2]
        floor = mjx_robot.terrain_height(self.robot, params.physics, bstate.factors, xy)
        return factors_lib.privileged_factors(bstate.factors, floor)

    def move(
        self, params: DynamicParams, bstate: DynamicState, v_cmd: jax.Array, key: jax.Array
    ) -> tuple[DynamicState, Motion]:
        """Walks for ``nav_dt`` seconds under body velocity ``v_cmd`` ([3] vx, vy, wz), which
        the controller tracks through the ``max_accel`` rate limit."""
        del key
        robot, factors = self.robot, bstate.factors
        v_cmd = jnp.asarray(v_cmd, jnp.float32)
        model = self._model(params, factors, bstate.boxes, bstate.last_pose[:2])
        max_change = jnp.asarray(self.config.max_accel, jnp.float32) * (
            self.config.nav_dt / self.ticks
        )

        def control_tick(carry, _):
            data, cstate, v_now, collided, fell = carry
            v_now = ramp_command(v_now, v_cmd, max_change)
            cstate, command = self.controller.act(params.controller, cstate, data, v_now)
            data, touched = mjx_robot.hold_command(
                robot, model, factors, data, command, self.substeps
            )
            height = mjx_robot.clearance(robot, params.physics, factors, data.qpos)
            fell = fell | mjx_robot.fallen(robot, data, height, bstate.start_clearance)
            frame = data.qpos if self.config.frames_per_move else None
            return (data, cstate, v_now, collided | touched, fell), frame

        false = jnp.zeros((), bool)
        (data, cstate, v_now, collided, fell), qpos_ticks = jax.lax.scan(
            control_tick,
            (bstate.data, bstate.controller, bstate.command, false, false),
            None,
            length=self.ticks,
        )
        invalid = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
        # A diverged env restarts standing at its last valid pose, so its arrays stay
        # finite and vmapped neighbours never see a NaN.
        reset = self._restart_data(params, factors, bstate.data, bstate.last_pose)
        data = jax.tree_util.tree_map(lambda r, d: jnp.where(invalid, r, d), reset, data)
        cstate = jax.tree_util.tree_map(
            lambda r, c: jnp.where(invalid, r, c), self.controller.init(params.controller), cstate
        )
        pose = jnp.where(invalid, bstate.last_pose, mjx_robot.base_pose(data.qpos))
        v_now = jnp.where(invalid, 0.0, v_now)
        frames = bstate.frames
        if self.config.frames_per_move:
            count = self.config.frames_per_move
            kept = (jnp.arange(1, count + 1) * self.ticks) // count - 1
            frames = jnp.where(invalid, jnp.tile(data.qpos, (count, 1)), qpos_ticks[kept])
        state = bstate.replace(
            data=data, controller=cstate, last_pose=pose, command=v_now, frames=frames
        )
        return state, Motion(
            pose=pose, collided=collided & ~invalid, fell=fell & ~invalid, invalid=invalid
        )


def make(
    robot: str, controller: Any | str = "raibert", config: DynamicConfig | None = None
) -> DynamicBackend:
    """The MJX backend of ``robot`` driven by ``controller`` (an object or a registry name).

    Raises:
      ValueError: unknown robot or controller, a controller rate that is not a whole
        number of physics steps (or does not divide the navigation step), or a
        controller that reads the foot contacts where the simulated model has none.
    """
    from legnav_jax.control import registry

    config = config or DynamicConfig()
    if isinstance(controller, str):
        controller = registry.make(controller, robot)
    wanted = getattr(controller, "physics_dt", None)
    if config.timestep is None and wanted is not None:
        config = dataclasses.replace(config, timestep=wanted)
    sim = mjx_robot.make_robot(robot, config.physics)
    if config.timestep_scale != 1.0:
        config = dataclasses.replace(
            config, timestep=sim.physics_dt * config.timestep_scale, timestep_scale=1.0
        )
        sim = mjx_robot.make_robot(robot, config.physics)
    feet, simulated = getattr(controller, "foot_sensors", None), tuple(map(int, sim.foot_sensors))
    if feet is not None and tuple(feet) != simulated:
        raise ValueError(
            f"the {type(controller).__name__} controller reads the foot contacts at "
            f"sensordata {tuple(feet)}, but the simulated model of {robot!r} has them at "
            f"{simulated}; make the controller for the robot "
            "it drives (robot_model.foot_sensor_addresses of the simulated model)"
        )
    dt = sim.physics_dt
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
    if not 0 <= config.frames_per_move <= ticks:
        raise ValueError(
            f"frames_per_move must be in [0, {ticks}] (the controller ticks of one "
            f"navigation step), got {config.frames_per_move}"
        )
    return DynamicBackend(
        robot=sim, controller=controller, config=config, substeps=substeps, ticks=ticks
    )


TERRAIN_CELLS = 128
"""Height-field resolution when a randomisation asks for rough ground and the config has
none: 128 x 128 over the 12 m square, about 9 cm per cell."""


def make_backend(
    robot: Robot, options: MotionOptions, cylinders: bool = True
) -> tuple[DynamicBackend, DynamicParams]:
    """The MJX backend of ``robot`` and its params (registry factory).

    Reads ``options.controller`` (a registered low-level controller),
    ``options.control_dt`` (seconds of motion per navigation action), ``options.physics``
    (a named implementation, :data:`legnav_jax.envs.physics.PHYSICS`),
    ``options.measured_model`` / ``model_mapping`` (a user's MJCF instead of the
    project's model) and ``options.randomization`` (a named factor randomisation; one
    with rough ground gives the floor a height field of :data:`TERRAIN_CELLS` cells).
    Without ``cylinders`` in the scenes the model has no pillar slots.
    """
    randomization = factors_lib.get_randomization(options.randomization)
    config = DynamicConfig(
        nav_dt=options.control_dt,
        model_file=options.measured_model or None,
        model_mapping=options.model_mapping or None,
        self_collisions=options.self_collisions,
        pillar_slots=robot_model.PILLAR_SLOTS if cylinders else 0,
    )
    variant = physics_variants.get(options.physics)
    config = dataclasses.replace(
        config,
        timestep_scale=variant.timestep_scale,
        solver_iterations=variant.solver_iterations or config.solver_iterations,
        ls_iterations=variant.ls_iterations or config.ls_iterations,
    )
    if randomization.rough:
        config = dataclasses.replace(
            config, terrain_cells=TERRAIN_CELLS, terrain_max_height=randomization.terrain_scale[1]
        )
    backend = make(robot.name, options.controller, config)
    return backend, backend.default_params(options.randomization)
