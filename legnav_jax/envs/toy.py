"""A tiny, fast point-goal environment for testing learners end to end.

A point robot with a heading moves in an empty square arena under body-velocity
commands, like the kinematic PointNav task but without scenes: the walls of the arena
are the only obstacles. It follows the same State API and observation layout as
PointNav (a small "depth" image, the goal in polar coordinates, the previous action), so
PPO, the networks and the command lines run on it unchanged in a few seconds on a CPU.

Episodes end on success (terminated) or at ``max_steps`` (truncated), so learners see
both kinds of episode end.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.envs.types import State

_ACTION_SIZE = 3


@dataclasses.dataclass(frozen=True)
class ToyConfig:
    """Static configuration of the toy environment.

    Attributes:
      arena_half_size: the arena is the square [-a, a]^2, m.
      goal_min_distance: smallest start-to-goal distance, m.
      goal_max_distance: largest start-to-goal distance, m.
      success_radius: distance to the goal that ends the episode as a success, m.
      max_steps: episode length limit (truncation), steps.
      dt: duration of one step, s.
      max_linear_velocity: |vx|, |vy| at action 1, m/s.
      max_angular_velocity: |wz| at action 1, rad/s.
      depth_height: rows of the depth image.
      depth_width: columns (rays) of the depth image.
      hfov_deg: horizontal field of view of the depth rays, degrees.
      max_depth: depth that maps to 1.0, m.
      success_reward: reward on reaching the goal.
      collision_penalty: reward added on a step that hits a wall (the move is reverted).
      slack_penalty: reward added on every step.
      eval_episodes: number of fixed evaluation episodes (``reset_to`` indices).
    """

    arena_half_size: float = 2.0
    goal_min_distance: float = 0.6
    goal_max_distance: float = 1.5
    success_radius: float = 0.3
    max_steps: int = 20
    dt: float = 1.0
    max_linear_velocity: float = 0.3
    max_angular_velocity: float = 0.6
    depth_height: int = 4
    depth_width: int = 8
    hfov_deg: float = 70.0
    max_depth: float = 5.0
    success_reward: float = 2.5
    collision_penalty: float = -0.03
    slack_penalty: float = -0.01
    eval_episodes: int = 200

    def __post_init__(self):
        if not 0 < self.goal_min_distance <= self.goal_max_distance:
            raise ValueError(
                f"ToyConfig needs 0 < goal_min_distance <= goal_max_distance, got "
                f"{self.goal_min_distance} and {self.goal_max_distance}"
            )
        if self.goal_max_distance >= self.arena_half_size:
            raise ValueError(
                f"ToyConfig goal_max_distance {self.goal_max_distance} must be below "
                f"arena_half_size {self.arena_half_size} so goals lie inside the arena"
            )
        if self.max_steps < 1:
            raise ValueError(f"ToyConfig max_steps must be >= 1, got {self.max_steps}")


@struct.dataclass
class ToyParams:
    """Per-environment parameters (vmappable, e.g. for randomised arenas).

    Attributes:
      arena_half_size: [] float32, half the arena side, m.
    """

    arena_half_size: jax.Array


@struct.dataclass
class ToyObs:
    """Observation, laid out like PointNav's.

    Attributes:
      depth: [H, W] float32 in [0, 1], distance to the walls along each ray / max_depth.
      goal: [3] float32, (distance m, cos bearing, sin bearing) of the goal, robot frame.
      prev_action: [3] float32 in [-1, 1], the previous (clipped) action.
    """

    depth: jax.Array
    goal: jax.Array
    prev_action: jax.Array


@struct.dataclass
class ToyMetrics:
    """Episode metrics (float32 scalars), named as PointNav's.

    Attributes:
      success: 1 when the episode reached the goal.
      spl: success weighted by (start distance / max(start distance, path length)).
      collisions: number of wall hits.
      distance_to_goal: current distance to the goal, m.
      path_length: distance travelled, m.
      episode_length: steps taken.
      episode_return: sum of rewards.
    """

    success: jax.Array
    spl: jax.Array
    collisions: jax.Array
    distance_to_goal: jax.Array
    path_length: jax.Array
    episode_length: jax.Array
    episode_return: jax.Array


@struct.dataclass
class ToySim:
    """Private state, reset with every episode (so are the accumulated metrics).

    Attributes:
      pose: [3] (x, y, yaw); m, m, rad.
      goal: [2] goal position, m.
      start_distance: [] start-to-goal distance, m.
      step: [] int32 steps taken.
      path_length: [] distance travelled, m.
      collisions: [] wall hits.
      episode_return: [] sum of rewards.
    """

    pose: jax.Array
    goal: jax.Array
    start_distance: jax.Array
    step: jax.Array
    path_length: jax.Array
    collisions: jax.Array
    episode_return: jax.Array


def _goal_obs(pose: jax.Array, goal: jax.Array) -> jax.Array:
    delta = goal - pose[:2]
    distance = jnp.linalg.norm(delta)
    bearing = jnp.arctan2(delta[1], delta[0]) - pose[2]
    return jnp.stack([distance, jnp.cos(bearing), jnp.sin(bearing)])


@dataclasses.dataclass(frozen=True)
class ToyNav:
    """The toy point-goal environment (a single environment; wrap it to batch)."""

    config: ToyConfig = ToyConfig()

    @property
    def action_size(self) -> int:
        return _ACTION_SIZE

    def _depth(self, params: ToyParams, pose: jax.Array) -> jax.Array:
        """[H, W] normalised distance from the robot to the arena walls along each ray."""
        cfg = self.config
        half_fov = 0.5 * math.radians(cfg.hfov_deg)
        angles = pose[2] + jnp.linspace(half_fov, -half_fov, cfg.depth_width)
        direction = jnp.stack([jnp.cos(angles), jnp.sin(angles)], axis=-1)
        a = params.arena_half_size
        # Distance to the wall each ray leaves through: the nearest positive crossing.
        safe = jnp.where(jnp.abs(direction) < 1e-6, 1e-6, direction)
        to_wall = (jnp.sign(safe) * a - pose[:2]) / safe
        ray = jnp.min(to_wall, axis=-1)
        row = jnp.clip(ray / cfg.max_depth, 0.0, 1.0)
        return jnp.broadcast_to(row, (cfg.depth_height, cfg.depth_width)).astype(jnp.float32)

    def _obs(self, params: ToyParams, sim: ToySim, prev_action: jax.Array) -> ToyObs:
        return ToyObs(
            depth=self._depth(params, sim.pose),
            goal=_goal_obs(sim.pose, sim.goal),
            prev_action=prev_action,
        )

    @property
    def max_steps(self) -> int:
        """Episode length limit, steps."""
        return self.config.max_steps

    def num_episodes(self, params: ToyParams) -> int:
        """Number of fixed evaluation episodes."""
        del params
        return self.config.eval_episodes

    def reset_to(self, params: ToyParams, key: jax.Array, episode: jax.Array) -> State:
        """Starts fixed episode number ``episode``: its start and goal depend on it only."""
        state = self.reset(params, jax.random.fold_in(jax.random.PRNGKey(0), episode))
        return state.replace(key=key)

    def reset(self, params: ToyParams, key: jax.Array) -> State:
        cfg = self.config
        key, k_yaw, k_dist, k_dir = jax.random.split(key, 4)
        yaw = jax.random.uniform(k_yaw, (), jnp.float32, -math.pi, math.pi)
        distance = jax.random.uniform(
            k_dist, (), jnp.float32, cfg.goal_min_distance, cfg.goal_max_distance
        )
        direction = jax.random.uniform(k_dir, (), jnp.float32, -math.pi, math.pi)
        pose = jnp.stack([0.0, 0.0, yaw]).astype(jnp.float32)
        goal = distance * jnp.stack([jnp.cos(direction), jnp.sin(direction)])
        zero = jnp.float32(0.0)
        sim = ToySim(
            pose=pose,
            goal=goal,
            start_distance=distance,
            step=jnp.int32(0),
            path_length=zero,
            collisions=zero,
            episode_return=zero,
        )
        obs = self._obs(params, sim, jnp.zeros(_ACTION_SIZE, jnp.float32))
        metrics = ToyMetrics(
            success=zero,
            spl=zero,
            collisions=zero,
            distance_to_goal=distance,
            path_length=zero,
            episode_length=zero,
            episode_return=zero,
        )
        return State(
            obs=obs,
            reward=zero,
            done=jnp.bool_(False),
            truncated=jnp.bool_(False),
            final_obs=obs,
            metrics=metrics,
            sim=sim,
            key=key,
        )

    def step(self, params: ToyParams, state: State, action: jax.Array) -> State:
        cfg = self.config
        sim = state.sim
        action = jnp.clip(action, -1.0, 1.0).astype(jnp.float32)
        scale = jnp.array(
            [cfg.max_linear_velocity, cfg.max_linear_velocity, cfg.max_angular_velocity],
            jnp.float32,
        )
        v = action * scale
        yaw = sim.pose[2]
        c, s = jnp.cos(yaw), jnp.sin(yaw)
        dxy = cfg.dt * jnp.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]])
        moved_xy = sim.pose[:2] + dxy
        collided = jnp.any(jnp.abs(moved_xy) > params.arena_half_size)
        xy = jnp.where(collided, sim.pose[:2], moved_xy)
        new_yaw = jnp.mod(yaw + cfg.dt * v[2] + math.pi, 2 * math.pi) - math.pi
        pose = jnp.concatenate([xy, new_yaw[None]])

        old_distance = jnp.linalg.norm(sim.goal - sim.pose[:2])
        distance = jnp.linalg.norm(sim.goal - xy)
        success = distance < cfg.success_radius
        step = sim.step + 1
        truncated = (step >= cfg.max_steps) & ~success
        reward = (
            (old_distance - distance)
            + jnp.where(success, cfg.success_reward, 0.0)
            + jnp.where(collided, cfg.collision_penalty, 0.0)
            + cfg.slack_penalty
        ).astype(jnp.float32)

        # Accumulators live in ``sim``, which AutoReset replaces with a new episode's.
        new_sim = sim.replace(
            pose=pose,
            step=step,
            path_length=sim.path_length + jnp.where(collided, 0.0, jnp.linalg.norm(dxy)),
            collisions=sim.collisions + collided.astype(jnp.float32),
            episode_return=sim.episode_return + reward,
        )
        success_f = success.astype(jnp.float32)
        spl = success_f * sim.start_distance / jnp.maximum(sim.start_distance, new_sim.path_length)
        metrics = ToyMetrics(
            success=success_f,
            spl=spl,
            collisions=new_sim.collisions,
            distance_to_goal=distance,
            path_length=new_sim.path_length,
            episode_length=step.astype(jnp.float32),
            episode_return=new_sim.episode_return,
        )
        obs = self._obs(params, new_sim, action)
        return state.replace(
            obs=obs,
            reward=reward,
            done=success | truncated,
            truncated=truncated,
            final_obs=obs,
            metrics=metrics,
            sim=new_sim,
        )


def make_env(config: ToyConfig = ToyConfig()) -> tuple[ToyNav, ToyParams]:
    """The toy environment and its parameters, like ``tasks.pointnav.make_env``."""
    params = ToyParams(arena_half_size=jnp.float32(config.arena_half_size))
    return ToyNav(config), params


def make_for_run(run: Any, split: str = "train", num_scenes: int | None = None):
    """The toy environment for a training run (registry factory): it has no robot,
    simulator or scene options, so ``run``, ``split`` and ``num_scenes`` change nothing."""
    del run, split, num_scenes
    return make_env()
