"""A legged robot in MJX, apart from any task: model preparation, the environment factors
it is simulated with, standing, torques, contacts and falls.

The navigation backend (:mod:`legnav_jax.envs.dynamic`) walks it with a low-level
controller among scene walls; a locomotion task can drive it with joint targets of its
own. Everything here is a pure function of an :class:`MjxRobot` (static: the C model,
ids, limits) and pytrees.

**Environment factors** (:class:`~legnav_jax.envs.factors.Factors`) are what an episode
is simulated with beyond the model: foot-floor friction scale, a payload on the trunk and
where it sits, the strength of each motor, and the height scale of a rough height-field
floor. A :class:`~legnav_jax.envs.factors.Randomization` gives each a range;
:func:`randomize` draws them, which the navigation backend does at every episode's reset,
so every episode of an environment slot gets new ones;
:func:`~legnav_jax.envs.factors.privileged_factors` lays them out as RMA's e_t (17
values), the privileged observation that a critic or an environment-factor encoder may
read.

**Scene obstacles** go into slots of the model: box geoms ``wall0 ..`` (the project's
models declare them) for boxes, and upright capsules ``pillar0 ..`` (added by
:func:`make_robot`, :func:`legnav_jax.robot_model.add_pillar_slots`) for cylinders, which
MJX cannot collide as cylinders with the robots' box colliders.

**Contacts** are read through MJX's public API: :func:`make_robot` adds a MuJoCo contact
sensor (``data="found"``: the number of contacts) for every wall and pillar slot and for
every foot against the floor (:func:`legnav_jax.robot_model.add_contact_sensors`), and
:func:`contact_counts` reads ``data.sensordata``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from legnav_jax import robot_model
from legnav_jax.control import kinematics
from legnav_jax.control.base import JointCommand
from legnav_jax.envs import mjx_linesearch
from legnav_jax.envs.factors import Factors, Randomization
from legnav_jax.robot_model import external
from legnav_jax.scenes.types import BOX_COLUMNS, KIND_CYLINDER

RESUME_FIELDS = (
    # MuJoCo's integration state (mjSTATE_INTEGRATION): what mjx.step reads.
    "time",
    "qpos",
    "qvel",
    "act",
    "history",
    "qacc_warmstart",
    "plugin_state",
    "ctrl",
    "qfrc_applied",
    "xfrc_applied",
    "eq_active",
    "mocap_pos",
    "mocap_quat",
    "userdata",
    # Outputs of the last step read before the next one: contact sensors
    # (contact_counts), and the MPC controller's centroidal model (legnav_jax.control.mpc).
    "sensordata",
    "xipos",
    "ximat",
    "subtree_com",
    "qfrc_bias",
)
"""The fields of an ``mjx.Data`` that decide what happens next: everything else (the
constraint rows, contacts, mass matrix, most kinematics) ``mjx.step`` computes afresh
from these before it reads it, so a Data restored with only these, the rest zero, steps
bit for bit as the original (``tests/envs/test_dynamic.py`` checks it for every
controller). An evaluation's saved progress keeps only these
(:mod:`legnav_jax.agents.progress`): 1,320 environments of a lab's A1 hold 14.5 MB of Data
in full. A controller or task that reads another output of the last step between steps
adds it here."""


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Static settings of the simulated robot (defaults: the paper's dynamic mode).

    Attributes:
      fall_height_drop: the robot fell when the trunk sinks this far below its start
        clearance over the floor under it, m (the paper: 0.1 below its start height).
      fall_tilt: ... or when |roll| or |pitch| exceeds this, rad.
      max_wall_pairs: robot-wall geom pairs kept per collision function by MJX's
        bounding-sphere broadphase (``max_geom_pairs``).
      max_wall_contacts: contacts kept per condim group (``max_contact_points``).
      solver_iterations: MJX constraint-solver iterations (Playground uses 1; speed
        against contact accuracy).
      ls_iterations: line-search iterations of the solver (Playground: 5).
      terrain_cells: rows and columns of a height-field floor that replaces the flat
        plane (0: flat plane); :attr:`PhysicsParams.terrain` holds its unit heights.
      terrain_size: side of the square height field, m; it covers [0, size]^2, where
        the scenes lie.
      terrain_max_height: the largest terrain scale, m (MuJoCo's height-field z size).
      walls: False leaves the wall and pillar slots out of collision (open ground).
      pillar_slots: P, the pillar slots that carry the scene's cylinders nearest the
        robot (:data:`legnav_jax.robot_model.PILLAR_SLOTS` says why 4); 0: cylinders
        collide with nothing.
      timestep: the physics step, s (None: the model's own; a walking policy trained
        at another one sets its own).
      model_file: a user's MJCF of the robot to simulate instead of the project's
        ``robots/<name>/robot.xml`` (the "measured" robot: mapped onto the project's
        layout by :func:`legnav_jax.robot_model.external.load`); None: the project's.
      model_mapping: the mapping file (TOML) for ``model_file``, where inference
        cannot tell which part is which; None: inferred.
      self_collisions: False stops the robot's parts from colliding with each other
        (they still touch the floor and walls). The project's models have none; a
        measured model keeps its own unless told: Menagerie's A1 has 667 candidate
        part pairs, which double MJX's trace and run time (a Raibert walk's velocities
        agree to 1e-3 m/s with and without them).
      linesearch: how MJX's line search runs (:mod:`legnav_jax.envs.mjx_linesearch`):
        ``auto`` (early exit when the model allows more than 10 steps), ``scan`` (MJX's
        own) or ``early_exit``; the states are the same, only the time differs.
    """

    fall_height_drop: float = 0.1
    fall_tilt: float = 0.8
    max_wall_pairs: int = 8
    max_wall_contacts: int = 16
    solver_iterations: int = 4
    ls_iterations: int = 6
    terrain_cells: int = 0
    terrain_size: float = 12.0
    terrain_max_height: float = 0.1
    walls: bool = True
    pillar_slots: int = robot_model.PILLAR_SLOTS
    timestep: float | None = None
    model_file: str | None = None
    model_mapping: str | None = None
    self_collisions: bool = True
    linesearch: str = "auto"


@struct.dataclass
class PhysicsParams:
    """The simulated robot's arrays, shared by a batch of environments.

    Attributes:
      model: the mjx.Model as written (factors are applied per step, never here).
      terrain: [C, C] unit heights in [0, 1] of the height-field floor (row: y, column:
        x, as MuJoCo stores them); [1, 1] zeros with a flat floor.
      randomization: the factor ranges drawn at every reset (static).
    """

    model: mjx.Model
    terrain: jax.Array
    randomization: Randomization = struct.field(pytree_node=False, default=Randomization())


def randomize(params: PhysicsParams, key: jax.Array) -> Factors:
    """The factors of one episode, drawn uniformly from ``params.randomization``.

    A factor whose range is a single value is that value exactly (no draw), so the
    default randomisation costs nothing and reproduces the model as written.
    """
    ranges = params.randomization
    keys = iter(jax.random.split(key, 6))

    def draw(bounds: tuple[float, float], shape: tuple[int, ...] = ()) -> jax.Array:
        low, high = bounds
        k = next(keys)  # every factor has its own key, drawn or not
        if low == high:
            return jnp.full(shape, low, jnp.float32)
        return jax.random.uniform(k, shape, jnp.float32, low, high)

    return Factors(
        friction=draw(ranges.friction),
        payload=draw(ranges.payload),
        payload_pos=jnp.stack([draw(ranges.payload_x), draw(ranges.payload_y)]),
        motor_strength=draw(ranges.motor_strength, (robot_model.NUM_JOINTS,)),
        terrain_scale=draw(ranges.terrain_scale),
    )


TERRAIN_OCTAVES = ((2.0, 0.5), (0.8, 0.3), (0.3, 0.2))
"""Rough-floor value noise: (wavelength m, share of the height) per octave. Mounds of a
few metres, bumps under a metre and stones of a foot's size; a terrain scale is the
largest height difference, so slopes stay walkable at the seed's 0.23 m."""


def terrain_pattern(cells: int, size: float, seed: int = 0) -> np.ndarray:
    """[cells, cells] float32 unit heights in [0, 1] of a rough floor of side ``size`` m:
    octaves of value noise (random heights on a grid of each octave's wavelength,
    interpolated bilinearly), summed with the shares of :data:`TERRAIN_OCTAVES` and
    stretched to [0, 1]; from a fixed seed, so every run sees the same ground."""
    rng = np.random.default_rng(seed)
    coords = np.linspace(0.0, size, cells)
    total = np.zeros((cells, cells))
    for wavelength, share in TERRAIN_OCTAVES:
        knots = max(2, int(np.ceil(size / wavelength)) + 1)
        values = rng.uniform(0.0, 1.0, (knots, knots))
        grid = coords / size * (knots - 1)
        lo = np.minimum(np.floor(grid).astype(int), knots - 2)
        f = grid - lo
        rows = values[lo] * (1 - f)[:, None] + values[lo + 1] * f[:, None]  # along y
        layer = rows[:, lo] * (1 - f)[None, :] + rows[:, lo + 1] * f[None, :]  # along x
        total += share * layer
    total -= total.min()
    return (total / max(total.max(), 1e-9)).astype(np.float32)


@dataclasses.dataclass(frozen=True, eq=False)
class MjxRobot:
    """A robot's MJX model and what the functions here need to know of it; build it with
    :func:`make_robot`.

    Attributes:
      name: robot name.
      config: static settings.
      mj_model: the C MuJoCo model (host side).
      standing_qpos: [19] standing qpos at the origin on flat ground, yaw 0.
      leg: the leg dimensions (from the model).
      wall_ids: [K] geom ids of the wall slots (boxes).
      pillar_ids: [P] geom ids of the pillar slots (upright capsules).
      robot_ids: geom ids of the robot's wall colliders.
      friction_ids: geom ids whose friction :attr:`Factors.friction` scales.
      trunk_id: body id of the trunk.
      trunk_path: body ids of the trunk and its ancestors, up to the world.
      torque_limit: [12, 2] actuator torque range, Nm.
      wall_sensors: [K] sensordata addresses of the wall-slot contact counts.
      pillar_sensors: [P] sensordata addresses of the pillar-slot contact counts.
      foot_sensors: [4] sensordata addresses of the foot-floor contact counts.
    """

    name: str
    config: PhysicsConfig
    mj_model: mujoco.MjModel
    standing_qpos: np.ndarray
    leg: robot_model.LegGeometry
    wall_ids: np.ndarray
    pillar_ids: np.ndarray
    robot_ids: np.ndarray
    friction_ids: np.ndarray
    trunk_id: int
    trunk_path: tuple[int, ...]
    torque_limit: np.ndarray
    wall_sensors: np.ndarray
    pillar_sensors: np.ndarray
    foot_sensors: np.ndarray

    @property
    def physics_dt(self) -> float:
        """Seconds of one MJX physics step, s."""
        return float(self.mj_model.opt.timestep)

    def default_params(self, randomization: Randomization | None = None) -> PhysicsParams:
        """The model as written, its floor's unit heights, and the factor ranges (default:
        none, the model as written)."""
        randomization = randomization or Randomization()
        cells = self.config.terrain_cells
        if randomization.rough and not cells:
            raise ValueError(
                f"randomization with terrain_scale {randomization.terrain_scale} needs a "
                "height-field floor: set terrain_cells > 0"
            )
        if randomization.terrain_scale[1] > self.config.terrain_max_height + 1e-9:
            raise ValueError(
                f"randomization terrain_scale up to {randomization.terrain_scale[1]} m exceeds "
                f"the height field's terrain_max_height {self.config.terrain_max_height} m"
            )
        size = self.config.terrain_size
        terrain = terrain_pattern(cells, size) if cells else np.zeros((1, 1), np.float32)
        return PhysicsParams(
            model=mjx.put_model(self.mj_model),
            terrain=jnp.asarray(terrain),
            randomization=randomization,
        )


def set_numeric(spec: mujoco.MjSpec, name: str, value: int) -> None:
    for numeric in spec.numerics:
        if numeric.name == name:
            numeric.data = [float(value)]
            return
    raise ValueError(f"the MJCF model has no <numeric name={name!r}>; add it under <custom>")


def add_terrain(spec: mujoco.MjSpec, config: PhysicsConfig) -> None:
    """Turns the floor plane into a (flat until written) height field."""
    if config.terrain_cells < 2 or config.terrain_size <= 0 or config.terrain_max_height <= 0:
        raise ValueError(
            "a height-field floor needs terrain_cells >= 2 and positive terrain_size and "
            f"terrain_max_height; got {config.terrain_cells}, {config.terrain_size}, "
            f"{config.terrain_max_height}"
        )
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


def slot_ids(mj_model: mujoco.MjModel, walls: bool) -> tuple[np.ndarray, np.ndarray]:
    """([K] wall, [P] pillar) slot geom ids of a compiled model; without ``walls`` the
    slots' contype and conaffinity are cleared in ``mj_model``, so they collide with
    nothing (and MJX traces no robot-slot collision functions)."""
    wall_ids = robot_model.wall_geom_ids(mj_model)
    pillar_ids = robot_model.pillar_geom_ids(mj_model)
    if not walls:
        slots = np.concatenate([wall_ids, pillar_ids])
        mj_model.geom_contype[slots] = 0
        mj_model.geom_conaffinity[slots] = 0
    return wall_ids, pillar_ids


def make_robot(name: str, config: PhysicsConfig | None = None) -> MjxRobot:
    """The MJX model of robot ``name`` prepared for batched simulation.

    Sets MJX's broadphase limits and solver iterations, the height-field floor when the
    config has terrain cells, the pillar slots, the wall and pillar slots' collisions
    (off without walls) and the contact sensors; reads the leg geometry and the standing
    pose.

    Raises:
      ValueError: an unknown robot, a model without the names the project's models
        have, bad terrain settings or iteration counts.
    """
    config = config or PhysicsConfig()
    if config.solver_iterations < 1 or config.ls_iterations < 1:
        raise ValueError("solver_iterations and ls_iterations must be at least 1")
    if config.model_file:
        measured = external.load(config.model_file, name, config.model_mapping)
        spec, standing_joints = measured.spec, measured.mapping.standing_joints
    else:
        spec = mujoco.MjSpec.from_file(str(robot_model.model_path(name)))
        standing_joints = robot_model.standing_pose(name).joints
    if config.terrain_cells:
        add_terrain(spec, config)
    set_numeric(spec, "max_geom_pairs", config.max_wall_pairs)
    set_numeric(spec, "max_contact_points", config.max_wall_contacts)
    robot_model.add_pillar_slots(spec, config.pillar_slots)
    robot_model.add_contact_sensors(spec)
    mj_model = spec.compile()
    wall_ids, pillar_ids = slot_ids(mj_model, config.walls)
    if not config.model_file:  # a measured model keeps its own solver, as it keeps its physics
        mj_model.opt.iterations = config.solver_iterations
        mj_model.opt.ls_iterations = config.ls_iterations
    mjx_linesearch.resolve(config.linesearch, int(mj_model.opt.ls_iterations))  # checks it
    if config.timestep is not None:
        if not config.timestep > 0:
            raise ValueError(f"timestep must be > 0 s, got {config.timestep}")
        mj_model.opt.timestep = config.timestep
    joint_ids = mj_model.actuator_trnid[:, 0]
    if list(joint_ids) != list(range(1, 1 + robot_model.NUM_JOINTS)):
        raise ValueError("robot.xml's motors must drive the 12 leg joints in joint order")

    leg = robot_model.leg_geometry(mj_model)
    standing = np.zeros(mj_model.nq, np.float32)
    standing[robot_model.ROOT_POS] = (0.0, 0.0, kinematics.standing_height(standing_joints, leg))
    standing[robot_model.ROOT_QUAT] = (1.0, 0.0, 0.0, 0.0)
    standing[robot_model.JOINT_QPOS] = np.tile(np.asarray(standing_joints), robot_model.NUM_LEGS)

    floor = robot_model.geom_ids(mj_model, (robot_model.FLOOR_GEOM,))
    feet = robot_model.geom_ids(mj_model, robot_model.FOOT_GEOMS)
    trunk = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, robot_model.TRUNK_BODY)
    parts = robot_model.robot_collision_geoms(mj_model, trunk)
    if config.terrain_cells:
        # MJX has no height-field collision for cylinders and ellipsoids (a measured
        # model's hip cylinders): they stop colliding at all on rough ground; nor
        # contact margins against a height field (Menagerie's A1 has 1 mm): none there.
        odd = parts[~np.isin(mj_model.geom_type[parts], robot_model.MJX_BOX_COLLIDERS)]
        mj_model.geom_contype[odd] = 0
        mj_model.geom_conaffinity[odd] = 0
        mj_model.geom_margin[parts] = 0.0
        mj_model.geom_gap[parts] = 0.0
    if not config.self_collisions:
        mj_model.geom_conaffinity[parts] = 0  # parts then meet only what has conaffinity
    feet_touch = (mj_model.geom_contype[feet] & mj_model.geom_conaffinity[floor]) | (
        mj_model.geom_conaffinity[feet] & mj_model.geom_contype[floor]
    )
    if not feet_touch.all():
        raise ValueError(
            f"the feet of {name}'s model do not collide with its floor (contype/conaffinity)"
            + (
                "; the floor needs conaffinity to keep self_collisions off"
                if not config.self_collisions
                else ""
            )
        )
    path = [trunk]
    while path[-1] != 0:
        path.append(int(mj_model.body_parentid[path[-1]]))
    return MjxRobot(
        name=name,
        config=config,
        mj_model=mj_model,
        standing_qpos=standing,
        leg=leg,
        wall_ids=wall_ids,
        pillar_ids=pillar_ids,
        robot_ids=parts,
        friction_ids=np.concatenate([floor, feet]),
        trunk_id=trunk,
        trunk_path=tuple(path),
        torque_limit=np.asarray(mj_model.actuator_ctrlrange, np.float32),
        wall_sensors=robot_model.wall_sensor_addresses(mj_model),
        pillar_sensors=robot_model.pillar_sensor_addresses(mj_model),
        foot_sensors=robot_model.foot_sensor_addresses(mj_model),
    )


def terrain_height(robot: MjxRobot, params: PhysicsParams, factors: Factors, xy: jax.Array):
    """[...] floor height at world points ``xy`` [..., 2], m (0 with a flat floor).

    The surface MuJoCo collides with: the height field covers [0, terrain_size]^2 with its
    C x C values at the cell corners (row: y, column: x), and each cell is two triangles
    split along the diagonal from its (x0, y0) corner to its (x1, y1) corner, interpolated
    linearly; points outside clamp to the edge.
    """
    cells = robot.config.terrain_cells
    if not cells:
        return jnp.zeros(xy.shape[:-1], jnp.float32)
    grid = (cells - 1) * jnp.clip(xy / robot.config.terrain_size, 0.0, 1.0)
    lo = jnp.clip(jnp.floor(grid), 0, cells - 2).astype(jnp.int32)
    fx, fy = (grid - lo)[..., 0], (grid - lo)[..., 1]
    field = params.terrain

    def at(dx, dy):
        return field[lo[..., 1] + dy, lo[..., 0] + dx]

    h00, h10, h01, h11 = at(0, 0), at(1, 0), at(0, 1), at(1, 1)
    below = h00 + fx * (h10 - h00) + fy * (h11 - h10)  # triangle (x0 y0, x1 y0, x1 y1)
    above = h00 + fy * (h01 - h00) + fx * (h11 - h01)  # triangle (x0 y0, x0 y1, x1 y1)
    return jnp.where(fx >= fy, below, above) * factors.terrain_scale


def apply_factors(robot: MjxRobot, params: PhysicsParams, factors: Factors) -> mjx.Model:
    """The model of one episode: friction, payload and terrain applied.

    The payload is a point mass at (x, y) in the trunk frame at the height of the
    trunk's centre of mass: the trunk's mass, centre of mass and (the diagonal of) its
    inertia change accordingly (the products of inertia a lateral offset adds are
    dropped; they are at most m x y, under 6 kg x 0.01 m^2).
    """
    model = params.model
    trunk = robot.trunk_id
    friction = model.geom_friction.at[robot.friction_ids, 0].multiply(factors.friction)
    mass = model.body_mass[trunk]
    total = mass + factors.payload
    offset = jnp.concatenate([factors.payload_pos, jnp.zeros(1, jnp.float32)])
    # The centre of mass moves towards the payload by m_p / (m + m_p) of its offset;
    # written as a shift so that no payload leaves the model exactly as it was.
    shift = factors.payload * offset / total
    # Parallel-axis terms of the trunk and the payload about the new centre of mass.
    diagonal = lambda r: jnp.sum(r * r) - r * r  # noqa: E731
    inertia = (
        model.body_inertia[trunk]
        + mass * diagonal(-shift)
        + factors.payload * diagonal(offset - shift)
    )
    model = model.replace(
        geom_friction=friction,
        body_mass=model.body_mass.at[trunk].set(total),
        body_ipos=model.body_ipos.at[trunk].add(shift),
        body_inertia=model.body_inertia.at[trunk].set(inertia),
        # The trunk and the world above it carry the payload in their subtrees.
        body_subtreemass=model.body_subtreemass.at[jnp.asarray(robot.trunk_path)].add(
            factors.payload
        ),
    )
    if robot.config.terrain_cells:
        scale = factors.terrain_scale / robot.config.terrain_max_height
        model = model.replace(hfield_data=(params.terrain * scale).reshape(-1))
    return model


def torque(robot: MjxRobot, factors: Factors, desired: jax.Array) -> jax.Array:
    """[12] motor torques, Nm: ``desired`` [12] times each motor's strength, clipped to
    the actuators' limits."""
    lo, hi = jnp.asarray(robot.torque_limit[:, 0]), jnp.asarray(robot.torque_limit[:, 1])
    return jnp.clip(factors.motor_strength * desired, lo, hi)


def check_boxes(boxes: jax.Array, pillar_slots: int | None = None) -> None:
    """Raises ValueError unless ``boxes`` is [N, 6] obstacle rows (x_min, y_min, x_max,
    y_max, yaw, kind; :mod:`legnav_jax.scenes.types`) or [N, 4] axis-aligned boxes, the
    scene a backend's ``init`` places; or when concrete rows (not traced) hold a cylinder
    and the model has no pillar slots (``pillar_slots`` 0) to carry it."""
    if boxes.ndim != 2 or boxes.shape[-1] not in (4, BOX_COLUMNS):
        raise ValueError(
            "boxes must be [N, 6] rows (x_min, y_min, x_max, y_max, yaw, kind) or [N, 4] "
            f"axis-aligned boxes (x_min, y_min, x_max, y_max), got {boxes.shape}"
        )
    if (
        pillar_slots == 0
        and boxes.shape[-1] == BOX_COLUMNS
        and not isinstance(boxes, jax.core.Tracer)
    ):
        if bool(jnp.any(jnp.asarray(boxes)[:, 5] == KIND_CYLINDER)):
            raise ValueError(
                "the scene holds cylinders but the model has no pillar slots to simulate "
                "them; build the backend with pillar_slots > 0"
            )


def hold_command(
    robot: MjxRobot,
    model: mjx.Model,
    factors: Factors,
    data: mjx.Data,
    command: JointCommand,
    substeps: int,
) -> tuple[mjx.Data, jax.Array]:
    """``substeps`` physics steps under one joint command, its PD torques recomputed from
    the joints' state at every step (:func:`torque`).

    Returns:
      (data, touched): the state after them, and [] bool whether any step ended with a
      wall or pillar slot in contact (:func:`wall_contact`).
    """

    def physics_step(data, _):
        q = data.qpos[robot_model.JOINT_QPOS]
        qd = data.qvel[robot_model.JOINT_QVEL]
        ctrl = torque(robot, factors, command.torque(q, qd))
        data = mjx_linesearch.step(model, data.replace(ctrl=ctrl), robot.config.linesearch)
        return data, wall_contact(robot, data)

    data, touched = jax.lax.scan(physics_step, data, None, length=substeps)
    return data, jnp.any(touched)


def standing_qpos(robot: MjxRobot, pose: jax.Array, floor_height: jax.Array = 0.0) -> jax.Array:
    """[19] qpos of the robot standing at ``pose`` ([3] x, y, yaw) on a floor this high
    (m) under its feet."""
    qpos = jnp.asarray(robot.standing_qpos)
    height = qpos[robot_model.ROOT_POS][2] + floor_height
    qpos = qpos.at[robot_model.ROOT_POS].set(jnp.stack([pose[0], pose[1], height]))
    yaw = pose[2]
    quat = jnp.stack([jnp.cos(0.5 * yaw), 0.0 * yaw, 0.0 * yaw, jnp.sin(0.5 * yaw)])
    return qpos.at[robot_model.ROOT_QUAT].set(quat)


def feet_floor_height(
    robot: MjxRobot, params: PhysicsParams, factors: Factors, pose: jax.Array
) -> jax.Array:
    """[] highest floor under the nominal feet of a robot standing at ``pose``, m (what
    :func:`standing_qpos` lifts it by, so that no foot starts inside a bump)."""
    hips = jnp.asarray(robot.leg.hip_positions()[:, :2])
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    feet = pose[:2] + hips @ jnp.array([[c, s], [-s, c]])
    return jnp.max(terrain_height(robot, params, factors, feet))


def base_pose(qpos: jax.Array) -> jax.Array:
    """[3] trunk (x, y, yaw) of a qpos."""
    rot = kinematics.quat_to_matrix(qpos[robot_model.ROOT_QUAT])
    xy = qpos[robot_model.ROOT_POS][:2]
    return jnp.concatenate([xy, jnp.arctan2(rot[1, 0], rot[0, 0])[None]])


def clearance(
    robot: MjxRobot, params: PhysicsParams, factors: Factors, qpos: jax.Array
) -> jax.Array:
    """[] height of the trunk over the floor under it, m."""
    pos = qpos[robot_model.ROOT_POS]
    return pos[2] - terrain_height(robot, params, factors, pos[:2])


def fallen(robot: MjxRobot, data: mjx.Data, clearance_now: jax.Array, start: jax.Array):
    """[] bool: the trunk sank ``fall_height_drop`` below its start clearance, or tilted
    past ``fall_tilt``."""
    frame = kinematics.heading_frame(data.qpos, data.qvel)
    low = clearance_now < start - robot.config.fall_height_drop
    tilted = jnp.maximum(jnp.abs(frame.roll), jnp.abs(frame.pitch)) > robot.config.fall_tilt
    return low | tilted


def contact_counts(data: mjx.Data, addresses: np.ndarray) -> jax.Array:
    """[n] contact counts of the contact sensors at ``addresses`` (``data.sensordata``,
    computed by ``mjx.step`` for the state the step started from)."""
    return data.sensordata[jnp.asarray(addresses)]


def wall_contact(robot: MjxRobot, data: mjx.Data) -> jax.Array:
    """[] bool: some wall or pillar slot penetrates some geom (``robot``: anything with
    ``config.walls``, ``wall_sensors`` and ``pillar_sensors``)."""
    if not robot.config.walls:
        return jnp.zeros((), bool)
    sensors = np.concatenate([robot.wall_sensors, robot.pillar_sensors])
    return jnp.any(contact_counts(data, sensors) > 0)


def foot_contacts(robot: MjxRobot, data: mjx.Data) -> jax.Array:
    """[4] bool: each foot (FR, FL, RR, RL) touches the floor."""
    return contact_counts(data, robot.foot_sensors) > 0
