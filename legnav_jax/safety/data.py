"""Rollouts of a walking policy in MJX that the safety advisor learns from.

Seed 001, section 2: data "collected given random command linear/angular velocity
commands in environments with randomly sampled frictions, terrain roughness and payload
values from the following list" (:class:`SeedConditions`), with the robot "walking /
colliding with the obstacles / falling down". Each episode draws one value of each list
(and motor strengths and the payload's position from the ``seed`` randomisation of
:mod:`legnav_jax.envs.factors`), a command from the speed lists (redrawn with
probability 0.004 per step, as in RMA's training), and up to four box obstacles in the
robot's way: ahead along its starting heading, some low (under the depth camera's view:
a few cm) and some tall. The obstacles sit in the MJX model's wall slots (their contact
sensors say when the robot touches one, :func:`legnav_jax.envs.mjx_robot.wall_contact`);
the floor is the rough height field.

Every step of 0.01 s (the seed's simulation step for the labels) the walking policy acts
(:data:`SAMPLE_DT` = one RMA policy step; a controller whose own rate does not divide it
runs at the physics step), the physics runs, and the step's record is written: the
proprioceptive pair (x_t after the step, 30, and the joint targets the step commanded
relative to standing, 12: :func:`proprio_pair`), the obstacle contact during the step,
the fall test after it, and a flag for a non-finite state. A diverged robot keeps its
last finite state (the flag stays set), so vmapped neighbours never see a NaN and the
labels (:mod:`.labels`) drop its steps from then on.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from legnav_jax import robot_model, robots
from legnav_jax.control import registry as controller_registry
from legnav_jax.control import rma
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import mjx_robot
from legnav_jax.envs.dynamic import ramp_command
from legnav_jax.envs.factors import Factors
from legnav_jax.envs.mjx_robot import MjxRobot, PhysicsConfig, PhysicsParams

SAMPLE_DT = 0.01
"""Seconds per recorded step (the seed's simulation step for the labels)."""

A1_LEG_LENGTH = 0.2
"""Table 1 leg length of A1, m: the robot the seed's speeds are given for."""

DEFAULT_RMA_WEIGHTS = "experiments/results/rma_a1_h100/rma_policy.msgpack"
"""The A1 walking policy trained on an H100 (``experiments/results/rma_a1_h100``)."""


@dataclasses.dataclass(frozen=True)
class SeedConditions:
    """The seed's lists of environment values (supplement, section 2), drawn uniformly.

    Attributes:
      friction: foot-floor friction scales.
      payload: payload masses, kg.
      terrain: rough-terrain height scales, m.
      forward: command forward speeds, m/s (A1's; other robots' scaled by Froude).
      turn: command yaw rates, rad/s.
    """

    friction: tuple[float, ...] = (0.1, 0.6, 1.1, 1.6, 2.1)
    payload: tuple[float, ...] = (1.2, 2.4, 3.6, 4.8, 6.0)
    terrain: tuple[float, ...] = (0.01, 0.08, 0.14, 0.23)
    forward: tuple[float, ...] = (0.0, 0.5, 1.0)
    turn: tuple[float, ...] = (-0.4, 0.0, 0.4)


@dataclasses.dataclass(frozen=True)
class ObstacleConfig:
    """Boxes placed in the robot's way (one per wall slot, each present or parked).

    Attributes:
      probability: chance that a slot holds a box in an episode.
      distance: distance of a box's centre ahead of the start along the start heading, m.
      lateral: its sideways offset, m.
      half_size: range of each horizontal half-extent, m.
      low_share: share of low boxes.
      low_height: height range of a low box above the floor, m (under the camera's view).
      tall_height: height range of a tall box, m.
      sink: how far a box reaches below the floor at its centre, m (rough ground).
    """

    probability: float = 0.75
    distance: tuple[float, float] = (0.4, 2.0)
    lateral: tuple[float, float] = (-0.35, 0.35)
    half_size: tuple[float, float] = (0.05, 0.4)
    low_share: float = 0.5
    low_height: tuple[float, float] = (0.04, 0.12)
    tall_height: tuple[float, float] = (0.3, 1.0)
    sink: float = 0.05


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """Everything that defines the rollouts (defaults: the seed's).

    Attributes:
      robot: registered robot name.
      controller: the walking policy, a registered controller (``rma``, ``raibert``,
        ``mpc``).
      rma_weights: weights file of the ``rma`` controller ("": its default search,
        ``$LEGNAV_RMA_WEIGHTS`` or ``runs/rma_<robot>``).
      steps: steps of 0.01 s per episode.
      physics_dt: physics step of a controller that has none of its own, s.
      resample_prob: probability per step of a new command from the lists.
      max_accel: command rate limit, per axis (m/s^2, m/s^2, rad/s^2), as the dynamic
        backend's.
      spawn_radius: robots start within this distance of the floor's centre, m.
      terrain_resolution: side of a height-field cell, m.
      conditions: the seed's lists.
      obstacles: the boxes in the robot's way.
    """

    robot: str = "a1"
    controller: str = "rma"
    rma_weights: str = ""
    steps: int = 1000
    physics_dt: float = 0.005
    resample_prob: float = 0.004
    max_accel: tuple[float, float, float] = (1.0, 1.0, 1.0)
    spawn_radius: float = 0.5
    terrain_resolution: float = 0.15
    conditions: SeedConditions = SeedConditions()
    obstacles: ObstacleConfig = ObstacleConfig()

    def __post_init__(self):
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")

    def terrain_size(self, speed: float) -> float:
        """Side of the square floor, m: the longest straight walk of an episode from the
        spawn disc, both ways, and 1 m of margin each side."""
        reach = self.spawn_radius + speed * max(self.conditions.forward) * self.steps * SAMPLE_DT
        return 2.0 * reach + 2.0


@struct.dataclass
class Condition:
    """What one episode is simulated under.

    Attributes:
      factors: the environment factors (friction, payload, motors, terrain).
      command: [2] the first command (vx m/s, wz rad/s).
      pose: [3] the start (x, y, yaw); m, m, rad.
      obstacles: [K, 6] each slot's box (centre x, y, z; half-sizes x, y, z) in the world
        frame, m; unused slots are parked far away.
      used: [K] bool, the slot holds a box in the robot's way.
      low: [K] bool, the box is low (under the camera's view).
    """

    factors: Factors
    command: jax.Array
    pose: jax.Array
    obstacles: jax.Array
    used: jax.Array
    low: jax.Array


@struct.dataclass
class CollectParams:
    """The arrays the rollouts read.

    Attributes:
      physics: the robot's model, floor heights and factor ranges.
      controller: the walking policy's params.
    """

    physics: PhysicsParams
    controller: Any


@struct.dataclass
class SimState:
    """One robot's simulation between two steps.

    Attributes:
      data: the mjx.Data.
      controller: the walking policy's state.
      command: [2] the command drawn from the lists (vx m/s, wz rad/s).
      tracked: [3] the rate-limited (vx, vy, wz) the controller tracks.
      start_clearance: [] trunk height over the floor at the start, m.
      diverged: [] bool, a non-finite state occurred (the state is the last finite one).
      key: PRNG key of command changes.
    """

    data: mjx.Data
    controller: Any
    command: jax.Array
    tracked: jax.Array
    start_clearance: jax.Array
    diverged: jax.Array
    key: jax.Array


@struct.dataclass
class StepRecord:
    """What one 0.01 s step recorded ([T, B, ...] leaves after a rollout).

    Attributes:
      pair: [42] float32 (x_t after the step, joint targets of the step - standing, rad);
        zeros where non-finite.
      collided: [] bool, the robot touched an obstacle during the step.
      fell: [] bool, fallen after the step.
      invalid: [] bool, the state is (or was earlier) non-finite.
      command: [2] the command of the step (vx m/s, wz rad/s).
      pose: [3] trunk (x, y, yaw) after the step; m, m, rad.
    """

    pair: jax.Array
    collided: jax.Array
    fell: jax.Array
    invalid: jax.Array
    command: jax.Array
    pose: jax.Array


def proprio_pair(robot: MjxRobot, data: mjx.Data, q_des: jax.Array, standing: jax.Array):
    """[42] float32 one history entry: x_t (30: joint positions and velocities, roll,
    pitch, foot contacts; :func:`legnav_jax.control.rma.proprioception`) and the joint
    targets last commanded, relative to standing (12, rad)."""
    state = rma.proprioception(data.qpos, data.qvel, mjx_robot.foot_contacts(robot, data))
    return jnp.concatenate([state, q_des - standing]).astype(jnp.float32)


def retimed(controller: Any, physics_dt: float) -> Any:
    """``controller`` ticking a whole number of times per :data:`SAMPLE_DT` on a whole
    number of physics steps: as it is when it does, else at the physics step (Raibert's
    250 Hz does not divide 0.01 s; it then runs at 200 Hz)."""
    ticks = SAMPLE_DT / controller.control_dt
    substeps = controller.control_dt / physics_dt
    if abs(ticks - round(ticks)) < 1e-6 and abs(substeps - round(substeps)) < 1e-6:
        return controller
    return dataclasses.replace(controller, control_dt=physics_dt)


def make_controller(config: CollectConfig) -> Any:
    """The walking policy of ``config``: the RMA controller on ``rma_weights`` when given,
    else the registry's ``controller``."""
    if config.controller == "rma" and config.rma_weights:
        return rma.make(config.robot, Path(config.rma_weights))
    return controller_registry.make(config.controller, config.robot)


@dataclasses.dataclass(frozen=True, eq=False)
class Collector:
    """Rollouts of one robot's walking policy among obstacles; build with :func:`make`.

    Attributes:
      config: the rollouts' settings.
      robot: the simulated robot (wall slots colliding, height-field floor).
      controller: the walking policy (retimed to divide 0.01 s).
      ticks: controller ticks per step.
      substeps: physics steps per tick.
      standing: [12] standing joint angles, rad.
      speed: Froude scale of the seed's A1 speeds.
    """

    config: CollectConfig
    robot: MjxRobot
    controller: Any
    ticks: int
    substeps: int
    standing: tuple[float, ...]
    speed: float

    @property
    def num_slots(self) -> int:
        return len(self.robot.wall_ids)

    def default_params(self) -> CollectParams:
        """The model, its rough floor and the walking policy's params."""
        return CollectParams(
            physics=self.robot.default_params(factors_lib.RANDOMIZATIONS["seed"]),
            controller=self.controller.default_params(),
        )

    def draw_command(self, key: jax.Array) -> jax.Array:
        """[2] (vx, wz) from the seed's speed lists (vx scaled to the robot)."""
        c = self.config.conditions
        k_vx, k_wz = jax.random.split(key)
        vx = jax.random.choice(k_vx, jnp.asarray(c.forward, jnp.float32)) * self.speed
        wz = jax.random.choice(k_wz, jnp.asarray(c.turn, jnp.float32))
        return jnp.stack([vx, wz])

    def draw_condition(self, params: CollectParams, key: jax.Array) -> Condition:
        """An episode's condition: list values, a start, a command and the obstacles."""
        c, obs_cfg = self.config.conditions, self.config.obstacles
        keys = jax.random.split(key, 12)
        base = mjx_robot.randomize(params.physics, keys[0])  # motors, payload position
        pick = lambda k, values: jax.random.choice(k, jnp.asarray(values, jnp.float32))  # noqa: E731
        factors = base.replace(
            friction=pick(keys[1], c.friction),
            payload=pick(keys[2], c.payload),
            terrain_scale=pick(keys[3], c.terrain),
        )
        centre = 0.5 * self.robot.config.terrain_size
        radius = self.config.spawn_radius * jnp.sqrt(jax.random.uniform(keys[4]))
        angle = jax.random.uniform(keys[5], (), jnp.float32, -jnp.pi, jnp.pi)
        yaw = jax.random.uniform(keys[6], (), jnp.float32, -jnp.pi, jnp.pi)
        pose = jnp.stack(
            [centre + radius * jnp.cos(angle), centre + radius * jnp.sin(angle), yaw]
        ).astype(jnp.float32)

        k = self.num_slots
        u = lambda kk, bounds, shape=(k,): jax.random.uniform(kk, shape, jnp.float32, *bounds)  # noqa: E731
        ahead = u(keys[7], obs_cfg.distance)
        side = u(keys[8], obs_cfg.lateral)
        heading = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        normal = jnp.stack([-jnp.sin(yaw), jnp.cos(yaw)])
        xy = pose[:2] + ahead[:, None] * heading + side[:, None] * normal
        half_xy = u(keys[9], obs_cfg.half_size, (k, 2))
        low = jax.random.uniform(keys[10], (k,)) < obs_cfg.low_share
        k_h, k_used = jax.random.split(keys[11])
        low_h = u(k_h, obs_cfg.low_height)
        tall_h = u(jax.random.fold_in(k_h, 1), obs_cfg.tall_height)
        height = jnp.where(low, low_h, tall_h)
        floor = mjx_robot.terrain_height(self.robot, params.physics, factors, xy)
        bottom, top = floor - obs_cfg.sink, floor + height
        boxes = jnp.concatenate(
            [xy, (0.5 * (bottom + top))[:, None], half_xy, (0.5 * (top - bottom))[:, None]], -1
        )
        used = jax.random.uniform(k_used, (k,)) < obs_cfg.probability
        return Condition(
            factors=factors,
            command=self.draw_command(jax.random.fold_in(key, 7)),
            pose=pose,
            obstacles=jnp.where(used[:, None], boxes, self.parked()),
            used=used,
            low=low & used,
        )

    def parked(self) -> jax.Array:
        """[K, 6] boxes of unused slots, beyond every scene (as the dynamic backend parks
        its free wall slots)."""
        slot = jnp.arange(self.num_slots, dtype=jnp.float32)
        far = robot_model.PARK_DISTANCE
        return jnp.stack(
            [far + 10.0 * slot, jnp.full_like(slot, far), jnp.full_like(slot, 0.5)]
            + [jnp.full_like(slot, 0.1)] * 3,
            -1,
        )

    def model(self, params: CollectParams, cond: Condition) -> mjx.Model:
        """The episode's model: factors applied, the obstacles in the wall slots (the
        pillar slots stay parked where the model has them: the obstacles are boxes)."""
        model = mjx_robot.apply_factors(self.robot, params.physics, cond.factors)
        ids = self.robot.wall_ids
        pos, size = cond.obstacles[:, :3], cond.obstacles[:, 3:]
        return model.replace(
            geom_pos=model.geom_pos.at[ids].set(pos),
            geom_size=model.geom_size.at[ids].set(size),
            geom_rbound=model.geom_rbound.at[ids].set(jnp.linalg.norm(size, axis=-1)),
        )

    def init(self, params: CollectParams, cond: Condition, key: jax.Array) -> SimState:
        """The robot standing at the condition's start."""
        physics = params.physics
        model = self.model(params, cond)
        floor = mjx_robot.feet_floor_height(self.robot, physics, cond.factors, cond.pose)
        qpos = mjx_robot.standing_qpos(self.robot, cond.pose, floor)
        data = mjx.forward(model, mjx.make_data(model).replace(qpos=qpos))
        return SimState(
            data=data,
            controller=self.controller.init(params.controller),
            command=cond.command,
            tracked=jnp.zeros(3, jnp.float32),
            start_clearance=mjx_robot.clearance(self.robot, physics, cond.factors, data.qpos),
            diverged=jnp.zeros((), bool),
            key=key,
        )

    def step(
        self, params: CollectParams, cond: Condition, state: SimState
    ) -> tuple[SimState, StepRecord]:
        """One 0.01 s step of the walking policy and the physics, and its record."""
        robot, factors = self.robot, cond.factors
        model = self.model(params, cond)
        target = jnp.stack([state.command[0], 0.0, state.command[1]])
        max_change = jnp.asarray(self.config.max_accel, jnp.float32) * self.controller.control_dt

        def tick(carry, _):
            data, cstate, tracked, _ = carry
            tracked = ramp_command(tracked, target, max_change)
            cstate, command = self.controller.act(params.controller, cstate, data, tracked)
            data, touched = mjx_robot.hold_command(
                robot, model, factors, data, command, self.substeps
            )
            return (data, cstate, tracked, command.q_des), touched

        q0 = jnp.asarray(self.standing, jnp.float32)
        (data, cstate, tracked, q_des), touched = jax.lax.scan(
            tick, (state.data, state.controller, state.tracked, q0), None, length=self.ticks
        )
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        diverged = state.diverged | ~finite
        keep = lambda old, new: jax.tree_util.tree_map(  # noqa: E731
            lambda o, n: jnp.where(diverged, o, n), old, new
        )
        data, cstate = keep(state.data, data), keep(state.controller, cstate)
        tracked = jnp.where(diverged, state.tracked, tracked)
        clearance = mjx_robot.clearance(robot, params.physics, factors, data.qpos)
        fell = mjx_robot.fallen(robot, data, clearance, state.start_clearance)
        pair = proprio_pair(robot, data, q_des, q0)
        pair = jnp.where(jnp.isfinite(pair) & ~diverged, pair, 0.0)

        key, k_resample, k_cmd = jax.random.split(state.key, 3)
        resample = jax.random.uniform(k_resample) < self.config.resample_prob
        command = jnp.where(resample, self.draw_command(k_cmd), state.command)
        record = StepRecord(
            pair=pair,
            collided=jnp.any(touched) & ~diverged,
            fell=fell & ~diverged,
            invalid=diverged,
            command=state.command,
            pose=mjx_robot.base_pose(data.qpos),
        )
        new = state.replace(
            data=data,
            controller=cstate,
            command=command,
            tracked=tracked,
            diverged=diverged,
            key=key,
        )
        return new, record

    def rollout(self, params: CollectParams, conds: Condition, key: jax.Array) -> StepRecord:
        """Episodes of ``config.steps`` steps under conditions ``conds`` ([B] leaves).

        Returns:
          The records, [T, B, ...] leaves.
        """
        batch = conds.pose.shape[0]
        keys = jax.random.split(key, batch)
        state = jax.vmap(self.init, in_axes=(None, 0, 0))(params, conds, keys)
        step = jax.vmap(self.step, in_axes=(None, 0, 0))

        def body(state, _):
            return step(params, conds, state)

        _, records = jax.lax.scan(body, state, None, length=self.config.steps)
        return records

    def draw_conditions(self, params: CollectParams, key: jax.Array, batch: int) -> Condition:
        """[B] conditions drawn from the seed's lists."""
        return jax.vmap(self.draw_condition, in_axes=(None, 0))(
            params, jax.random.split(key, batch)
        )


def make(config: CollectConfig = CollectConfig(), controller: Any = None) -> Collector:
    """The collector of ``config`` (its walking policy from :func:`make_controller` unless
    ``controller`` is given).

    Raises:
      ValueError: an unknown robot or controller, or RMA weights that are missing.
    """
    robot_params = robots.load(config.robot)
    speed = math.sqrt(robot_params.nav.leg_length / A1_LEG_LENGTH)
    controller = controller if controller is not None else make_controller(config)
    physics_dt = getattr(controller, "physics_dt", None) or config.physics_dt
    controller = retimed(controller, physics_dt)
    size = config.terrain_size(speed)
    physics = PhysicsConfig(
        walls=True,
        pillar_slots=0,  # its obstacles are boxes
        timestep=physics_dt,
        terrain_cells=math.ceil(size / config.terrain_resolution) + 1,
        terrain_size=size,
        terrain_max_height=max(
            max(config.conditions.terrain), factors_lib.RANDOMIZATIONS["seed"].terrain_scale[1]
        ),
    )
    robot = mjx_robot.make_robot(config.robot, physics)
    standing = robot_model.standing_pose(config.robot).joint_vector()
    return Collector(
        config=config,
        robot=robot,
        controller=controller,
        ticks=round(SAMPLE_DT / controller.control_dt),
        substeps=round(controller.control_dt / physics_dt),
        standing=tuple(float(x) for x in np.asarray(standing)),
        speed=speed,
    )
