"""Locomotion: velocity-command tracking by a learned walking policy (RMA), on the MJX robot.

*Coupling Vision and Proprioception* (seed 001, section 1; RMA, Kumar et al. 2021). Every
0.01 s the policy reads the robot's state x_t (30: 12 joint positions, 12 joint
velocities, roll, pitch, 4 foot contacts), its previous action a_{t-1} (12) and the
velocity command (forward speed, yaw rate), and outputs 12 joint targets around the
standing pose; joint PD runs at every physics step (0.005 s, two per policy step). The
privileged observation is e_t (17: payload mass and its (x, y), motor strengths,
friction, the terrain height under the trunk), exactly the factors the simulator applies
in that episode, drawn at every reset (:mod:`legnav_jax.envs.factors`).

Commands are the seed's: curve following vx in [0.15, 1.0] m/s, wz in [-0.4, 0.4] rad/s,
or in-place turning vx in [0, 0.15], wz in [-0.6, 0.6], half of the draws each, resampled
with probability 0.004 per step. The speeds are A1's (the paper's robot); other robots'
are scaled by the square root of their leg length over A1's (Froude scaling: the same
gait at the same dimensionless speed, 1.48 m/s at most for Spot, whose maker gives 1.6).

Reward (seed's terms and scales): 20 x -(|vx - vx_cmd| + |wz - wz_cmd|), 0.075 x
-|tau . qd| (the seed's energy consumption -tau^T qd, as a magnitude: motors consume
energy whether they push or brake, and the signed product would pay the policy for
sinking, gravity doing work against them; RMA's own work term is |tau^T dq| too),
1 x -vy^2, 0.2 x -|q_abduction|^2 and the survival bonus
10 + 20 (vx_cmd + |wz_cmd|), all times the policy step (0.01 s), as legged_gym scales its
rewards, so that a second of walking is worth the seed's numbers and PPO's value targets
stay near 1 (the relative weights, which decide the optimum, are the seed's exactly).
An episode ends on a fall (the trunk 0.1 m lower over the floor than at the start, or
tilted past 0.8 rad), a non-finite simulator state (flagged, reward 0), or after 10 s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from legnav_jax import robot_model, robots
from legnav_jax.control import kinematics, rma
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import mjx_linesearch, mjx_robot
from legnav_jax.envs.factors import Factors
from legnav_jax.envs.mjx_robot import MjxRobot, PhysicsConfig, PhysicsParams
from legnav_jax.envs.types import State

A1_LEG_LENGTH = 0.2
"""Table 1 leg length of A1, m: the robot the seed's command ranges are given for."""

STATE_SIZE = rma.STATE_SIZE
"""x_t: 12 joint positions, 12 joint velocities, roll, pitch, 4 foot contacts."""

COMMAND_SIZE = 2
"""(forward speed m/s, yaw rate rad/s)."""


@dataclasses.dataclass(frozen=True)
class CommandRanges:
    """The seed's command ranges (Supplementary Table 1), for A1.

    Attributes:
      forward: curve following forward speed, m/s.
      turn: curve following yaw rate, rad/s.
      in_place_forward: in-place turning forward speed, m/s.
      in_place_turn: in-place turning yaw rate, rad/s.
      in_place_share: share of draws that are in-place turning (the seed gives none: half).
      resample_prob: probability per policy step of a new command.
    """

    forward: tuple[float, float] = (0.15, 1.0)
    turn: tuple[float, float] = (-0.4, 0.4)
    in_place_forward: tuple[float, float] = (0.0, 0.15)
    in_place_turn: tuple[float, float] = (-0.6, 0.6)
    in_place_share: float = 0.5
    resample_prob: float = 0.004


@dataclasses.dataclass(frozen=True)
class LocoRewardScales:
    """The seed's reward scales.

    Attributes:
      velocity: per unit of -(|vx - vx_cmd| + |wz - wz_cmd|).
      energy: per W of -|tau . qd|.
      lateral: per (m/s)^2 of -vy^2.
      hip: per rad^2 of -|q_abduction|^2.
      survival: the survival bonus' constant.
      survival_speed: its part per unit of vx_cmd + |wz_cmd|.
      per_second: multiply every term by the policy step (the terms are rates).
    """

    velocity: float = 20.0
    energy: float = 0.075
    lateral: float = 1.0
    hip: float = 0.2
    survival: float = 10.0
    survival_speed: float = 20.0
    per_second: bool = True


@dataclasses.dataclass(frozen=True)
class LocomotionConfig:
    """Everything that defines the locomotion task; the defaults are the seed's.

    Attributes:
      robot: registered robot name.
      policy_dt: seconds per policy step (the seed's 0.01).
      physics_dt: seconds per physics step (joint PD runs at this rate).
      episode_seconds: time limit of an episode, s.
      randomization: the named environment-factor randomisation drawn at every reset
        (one with rough ground gives the floor a height field).
      terrain_resolution: side of a height-field cell, m.
      spawn_radius: robots start uniformly within this distance of the floor's centre, m;
        the floor is large enough that the longest straight walk of an episode from
        there stays on it.
      commands: the command ranges (A1's; scaled to the robot).
      rewards: the reward scales.
      eval_episodes: fixed episodes that ``reset_to`` numbers.
    """

    robot: str = "a1"
    policy_dt: float = 0.01
    physics_dt: float = 0.005
    episode_seconds: float = 10.0
    randomization: str = "seed"
    terrain_resolution: float = 0.15
    spawn_radius: float = 1.0
    commands: CommandRanges = CommandRanges()
    rewards: LocoRewardScales = LocoRewardScales()
    eval_episodes: int = 256

    def __post_init__(self):
        substeps = self.policy_dt / self.physics_dt
        if self.physics_dt <= 0 or abs(substeps - round(substeps)) > 1e-6 or substeps < 1:
            raise ValueError(
                f"policy_dt {self.policy_dt} s must be a whole number of physics steps "
                f"({self.physics_dt} s)"
            )
        if self.episode_seconds < self.policy_dt:
            raise ValueError(f"episode_seconds must be >= policy_dt, got {self.episode_seconds}")

    @property
    def substeps(self) -> int:
        """Physics steps per policy step."""
        return round(self.policy_dt / self.physics_dt)

    @property
    def max_steps(self) -> int:
        """Policy steps per episode."""
        return round(self.episode_seconds / self.policy_dt)

    def terrain_size(self, speed: float) -> float:
        """Side of the square floor, m: twice the spawn radius plus the longest straight
        walk of an episode (the fastest command for its whole length), and 1 m of margin
        each side."""
        reach = self.spawn_radius + speed * self.commands.forward[1] * self.episode_seconds
        return 2.0 * reach + 2.0


@dataclasses.dataclass(frozen=True)
class Gains:
    """The joint PD of a robot's walking policy (``[locomotion]`` of ``params.toml``).

    Attributes:
      kp: [12] stiffness, Nm/rad.
      kd: [12] damping, Nm s/rad.
      action_scale: joint target per unit action, rad.
    """

    kp: tuple[float, ...]
    kd: tuple[float, ...]
    action_scale: float


def load_gains(robot: str) -> Gains:
    """The walking policy's PD gains of ``robot``."""
    table = robots.load_section(robot, "locomotion")
    per_leg = {k: [float(v) for v in table[k]] for k in ("kp", "kd")}
    for key, values in per_leg.items():
        if len(values) != robot_model.JOINTS_PER_LEG:
            raise ValueError(
                f"robots/{robot}/params.toml [locomotion] {key} needs "
                f"{robot_model.JOINTS_PER_LEG} values (abduction, hip, knee)"
            )
    return Gains(
        kp=tuple(per_leg["kp"] * robot_model.NUM_LEGS),
        kd=tuple(per_leg["kd"] * robot_model.NUM_LEGS),
        action_scale=float(table["action_scale"]),
    )


def speed_scale(robot: robots.Robot) -> float:
    """Froude scaling of the seed's A1 speeds: sqrt(leg length / A1's)."""
    return math.sqrt(robot.nav.leg_length / A1_LEG_LENGTH)


@struct.dataclass
class LocoParams:
    """The pytree every reset and step receives.

    Attributes:
      physics: the robot's model, floor heights and factor ranges.
    """

    physics: PhysicsParams


@struct.dataclass
class LocoObs:
    """Observation of one robot.

    Attributes:
      state: [30] x_t: joint positions (rad), joint velocities (rad/s), roll, pitch (rad),
        foot contacts (0/1, FR FL RR RL).
      prev_action: [12] the previous action in [-1, 1] (zeros after reset).
      command: [2] (vx m/s, wz rad/s) to track.
      privileged: [17] e_t, the factors the simulator applies
        (:func:`legnav_jax.envs.factors.privileged_factors`).
    """

    state: jax.Array
    prev_action: jax.Array
    command: jax.Array
    privileged: jax.Array


@struct.dataclass
class LocoRewardTerms:
    """Each reward term of a step, scaled; [] float32 (summed over an episode in metrics)."""

    velocity: jax.Array
    energy: jax.Array
    lateral: jax.Array
    hip: jax.Array
    survival: jax.Array

    def total(self) -> jax.Array:
        return sum(jax.tree_util.tree_leaves(self))


@struct.dataclass
class LocoMetrics:
    """Metrics of the current episode ([] float32; final values on the done step).

    Attributes:
      success: 1 while the robot has not fallen (on the done step: it walked the episode
        out, or its simulation failed otherwise than by a fall: see ``sim_invalid``).
      fell: 1 if the robot fell.
      sim_invalid: 1 if the simulator produced a non-finite state.
      vx_error: mean |vx - vx_cmd| over the episode's steps, m/s.
      wz_error: mean |wz - wz_cmd|, rad/s.
      episode_length: steps taken.
      episode_return: sum of rewards.
      reward_terms: per-term reward sums.
    """

    success: jax.Array
    fell: jax.Array
    sim_invalid: jax.Array
    vx_error: jax.Array
    wz_error: jax.Array
    episode_length: jax.Array
    episode_return: jax.Array
    reward_terms: LocoRewardTerms


@struct.dataclass
class LocoSim:
    """Task state of one episode.

    Attributes:
      data: the mjx.Data.
      factors: the episode's environment factors.
      start_clearance: [] trunk height over the floor at the start, m.
      command: [2] the command being tracked.
      prev_action: [12] the previous action.
      steps: [] int32 steps taken.
      metrics: the episode's metrics so far.
    """

    data: mjx.Data
    factors: Factors
    start_clearance: jax.Array
    command: jax.Array
    prev_action: jax.Array
    steps: jax.Array
    metrics: LocoMetrics


def sample_command(ranges: CommandRanges, scale: float, key: jax.Array) -> jax.Array:
    """[2] a command (vx m/s, wz rad/s): in-place turning with ``in_place_share``, else
    curve following; forward speeds times ``scale``."""
    k_mode, k_vx, k_wz = jax.random.split(key, 3)
    turning = jax.random.uniform(k_mode) < ranges.in_place_share
    u_vx, u_wz = jax.random.uniform(k_vx), jax.random.uniform(k_wz)

    def pick(bounds_turning, bounds_curve, u):
        low = jnp.where(turning, bounds_turning[0], bounds_curve[0])
        high = jnp.where(turning, bounds_turning[1], bounds_curve[1])
        return low + (high - low) * u

    vx = scale * pick(ranges.in_place_forward, ranges.forward, u_vx)
    wz = pick(ranges.in_place_turn, ranges.turn, u_wz)
    return jnp.stack([vx, wz]).astype(jnp.float32)


def robot_state(robot: MjxRobot, data: mjx.Data) -> jax.Array:
    """[30] x_t of the robot in ``data``, as the RMA controller computes it
    (:func:`legnav_jax.control.rma.proprioception`)."""
    return rma.proprioception(data.qpos, data.qvel, mjx_robot.foot_contacts(robot, data))


def _zero_metrics() -> LocoMetrics:
    z = jnp.zeros((), jnp.float32)
    return LocoMetrics(
        success=jnp.ones((), jnp.float32),
        fell=z,
        sim_invalid=z,
        vx_error=z,
        wz_error=z,
        episode_length=z,
        episode_return=z,
        reward_terms=LocoRewardTerms(z, z, z, z, z),
    )


@dataclasses.dataclass(frozen=True, eq=False)
class Locomotion:
    """The locomotion task (implements :class:`~legnav_jax.envs.types.EvalEnv`); build it
    with :func:`make_env`.

    Attributes:
      config: the task config.
      robot: the simulated robot.
      gains: the joint PD.
      standing: [12] standing joint angles, rad (the action's zero).
      speed: the forward-speed scale of the commands (Froude).
    """

    config: LocomotionConfig
    robot: MjxRobot
    gains: Gains
    standing: tuple[float, ...]
    speed: float

    @property
    def action_size(self) -> int:
        return robot_model.NUM_JOINTS

    @property
    def max_steps(self) -> int:
        return self.config.max_steps

    def num_episodes(self, params: LocoParams) -> int:
        del params
        return self.config.eval_episodes

    def joint_targets(self, action: jax.Array) -> jax.Array:
        """[12] joint targets of an action in [-1, 1]^12, rad."""
        return jnp.asarray(self.standing) + self.gains.action_scale * action

    def _observe(self, params: LocoParams, sim: LocoSim) -> LocoObs:
        xy = sim.data.qpos[robot_model.ROOT_POS][:2]
        floor = mjx_robot.terrain_height(self.robot, params.physics, sim.factors, xy)
        return LocoObs(
            state=robot_state(self.robot, sim.data),
            prev_action=sim.prev_action,
            command=sim.command,
            privileged=factors_lib.privileged_factors(sim.factors, floor),
        )

    def reset(self, params: LocoParams, key: jax.Array) -> State:
        """An episode from a random start near the centre with new factors and command."""
        k_start, k_factors = jax.random.split(key)
        return self.start(params, k_start, mjx_robot.randomize(params.physics, k_factors))

    def start(self, params: LocoParams, key: jax.Array, factors: Factors) -> State:
        """An episode with the given environment factors (a random start and command)."""
        key, k_pose, k_yaw, k_cmd = jax.random.split(key, 4)
        centre = 0.5 * self.robot.config.terrain_size if self.robot.config.terrain_cells else 0.0
        radius = self.config.spawn_radius * jnp.sqrt(jax.random.uniform(k_pose))
        angle = 2 * jnp.pi * jax.random.uniform(jax.random.fold_in(k_pose, 1))
        yaw = jax.random.uniform(k_yaw, (), jnp.float32, -jnp.pi, jnp.pi)
        pose = jnp.stack(
            [centre + radius * jnp.cos(angle), centre + radius * jnp.sin(angle), yaw]
        ).astype(jnp.float32)
        model = mjx_robot.apply_factors(self.robot, params.physics, factors)
        floor = mjx_robot.feet_floor_height(self.robot, params.physics, factors, pose)
        data = mjx.make_data(model).replace(qpos=mjx_robot.standing_qpos(self.robot, pose, floor))
        data = mjx.forward(model, data)
        sim = LocoSim(
            data=data,
            factors=factors,
            start_clearance=mjx_robot.clearance(self.robot, params.physics, factors, data.qpos),
            command=sample_command(self.config.commands, self.speed, k_cmd),
            prev_action=jnp.zeros(self.action_size, jnp.float32),
            steps=jnp.zeros((), jnp.int32),
            metrics=_zero_metrics(),
        )
        obs = self._observe(params, sim)
        zero = jnp.zeros((), jnp.float32)
        false = jnp.zeros((), bool)
        return State(
            obs=obs,
            reward=zero,
            done=false,
            truncated=false,
            final_obs=obs,
            metrics=sim.metrics,
            sim=sim,
            key=key,
        )

    def reset_to(self, params: LocoParams, key: jax.Array, episode: jax.Array) -> State:
        """Fixed episode ``episode``: its start, factors and first command depend on it
        only; ``key`` drives the rest (command changes)."""
        state = self.reset(params, jax.random.fold_in(jax.random.key(0), episode))
        return state.replace(key=key)

    def step(self, params: LocoParams, state: State, action: jax.Array) -> State:
        sim: LocoSim = state.sim
        cfg, robot = self.config, self.robot
        action = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)
        model = mjx_robot.apply_factors(robot, params.physics, sim.factors)
        q_des = self.joint_targets(action)
        kp, kd = jnp.asarray(self.gains.kp), jnp.asarray(self.gains.kd)

        def physics_step(data, _):
            q = data.qpos[robot_model.JOINT_QPOS]
            qd = data.qvel[robot_model.JOINT_QVEL]
            tau = mjx_robot.torque(robot, sim.factors, kp * (q_des - q) - kd * qd)
            data = mjx_linesearch.step(model, data.replace(ctrl=tau), robot.config.linesearch)
            return data, jnp.abs(jnp.dot(tau, qd))

        data, power = jax.lax.scan(physics_step, sim.data, None, length=cfg.substeps)
        invalid = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
        # A diverged robot keeps its last finite state (the episode ends; its reset
        # replaces it), so vmapped neighbours never see a NaN.
        data = jax.tree_util.tree_map(lambda old, new: jnp.where(invalid, old, new), sim.data, data)

        frame = kinematics.heading_frame(data.qpos, data.qvel)
        clearance = mjx_robot.clearance(robot, params.physics, sim.factors, data.qpos)
        fell = mjx_robot.fallen(robot, data, clearance, sim.start_clearance) & ~invalid
        vx, vy, wz = frame.velocity[0], frame.velocity[1], frame.yaw_rate
        vx_cmd, wz_cmd = sim.command[0], sim.command[1]
        scales = cfg.rewards
        dt = cfg.policy_dt if scales.per_second else 1.0
        abduction = data.qpos[robot_model.JOINT_QPOS][:: robot_model.JOINTS_PER_LEG]
        terms = LocoRewardTerms(
            velocity=-scales.velocity * dt * (jnp.abs(vx - vx_cmd) + jnp.abs(wz - wz_cmd)),
            energy=-scales.energy * dt * jnp.mean(power),
            lateral=-scales.lateral * dt * vy**2,
            hip=-scales.hip * dt * jnp.sum(abduction**2),
            survival=dt * (scales.survival + scales.survival_speed * (vx_cmd + jnp.abs(wz_cmd))),
        )
        terms = jax.tree_util.tree_map(lambda x: jnp.where(invalid, 0.0, x), terms)
        reward = terms.total().astype(jnp.float32)

        steps = sim.steps + 1
        terminated = fell | invalid
        truncated = (steps >= cfg.max_steps) & ~terminated
        m = sim.metrics
        n = steps.astype(jnp.float32)
        vx_err = jnp.where(
            invalid, m.vx_error, m.vx_error + (jnp.abs(vx - vx_cmd) - m.vx_error) / n
        )
        wz_err = jnp.where(
            invalid, m.wz_error, m.wz_error + (jnp.abs(wz - wz_cmd) - m.wz_error) / n
        )
        metrics = LocoMetrics(
            success=jnp.where(fell, 0.0, m.success),
            fell=fell.astype(jnp.float32),
            sim_invalid=invalid.astype(jnp.float32),
            vx_error=vx_err,
            wz_error=wz_err,
            episode_length=n,
            episode_return=m.episode_return + reward,
            reward_terms=jax.tree_util.tree_map(jnp.add, m.reward_terms, terms),
        )

        key, k_resample, k_cmd = jax.random.split(state.key, 3)
        resample = jax.random.uniform(k_resample) < cfg.commands.resample_prob
        command = jnp.where(resample, sample_command(cfg.commands, self.speed, k_cmd), sim.command)
        sim = sim.replace(
            data=data, command=command, prev_action=action, steps=steps, metrics=metrics
        )
        obs = self._observe(params, sim)
        return State(
            obs=obs,
            reward=reward,
            done=terminated | truncated,
            truncated=truncated,
            final_obs=obs,
            metrics=metrics,
            sim=sim,
            key=key,
        )


def make_env(config: LocomotionConfig = LocomotionConfig()) -> tuple[Locomotion, LocoParams]:
    """The locomotion task and its params.

    Raises:
      ValueError: an unknown robot or randomisation, a rough-ground randomisation without
        terrain cells, or gains missing from the robot's ``params.toml``.
    """
    robot_params = robots.load(config.robot)
    randomization = factors_lib.get_randomization(config.randomization)
    speed = speed_scale(robot_params)
    size = config.terrain_size(speed)
    cells = math.ceil(size / config.terrain_resolution) + 1 if randomization.rough else 0
    physics = PhysicsConfig(
        walls=False,
        pillar_slots=0,
        timestep=config.physics_dt,
        terrain_cells=cells,
        terrain_size=size,
        terrain_max_height=max(randomization.terrain_scale[1], 1e-3),
    )
    robot = mjx_robot.make_robot(config.robot, physics)
    standing = robot_model.standing_pose(config.robot).joint_vector()
    env = Locomotion(
        config=config,
        robot=robot,
        gains=load_gains(config.robot),
        standing=tuple(float(x) for x in np.asarray(standing)),
        speed=speed,
    )
    return env, LocoParams(physics=robot.default_params(randomization))


def make_for_run(run: Any, split: str = "train", num_scenes: int | None = None):
    """The locomotion task for a training run (registry factory): reads ``run.robot``
    and ``run.randomization`` (``none`` walks the model as written on flat ground); the
    split and scene count do not apply."""
    del split, num_scenes
    return make_env(LocomotionConfig(robot=run.robot, randomization=run.randomization))
