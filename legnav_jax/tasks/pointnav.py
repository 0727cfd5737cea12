"""PointNav, written once over any motion backend (kinematic or MJX).

The policy acts at 1 Hz: an action in [-1, 1]^3 is scaled to the robot's (vx, vy, wz)
limits (Table 1) and held for one control step. It observes a depth image, the goal in
polar coordinates in the robot frame, and its previous action. An episode ends on success
(geodesic distance below the robot's success radius; there is no stop action), a fall, a
simulator failure, or after the robot's maximum number of steps (a truncation).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.envs import registry as backend_registry
from legnav_jax.envs.types import MotionBackend, State
from legnav_jax.robots import Robot
from legnav_jax.scenes import geodesic
from legnav_jax.scenes.geometry import render_depth
from legnav_jax.scenes.types import KIND_CYLINDER, UNREACHABLE, EpisodeSet, SceneBank


@dataclasses.dataclass(frozen=True)
class RewardScales:
    """Scales of the named reward terms (Rethinking Sim2Real appendix, eq. 1 and 5.2).

    Attributes:
      geodesic_progress: per metre of decrease in geodesic distance to the goal.
      collision: per step with a collision (-0.03; the public code used -0.003).
      fall: on a fall, which also ends the episode.
      success: on reaching the goal.
      slack: every step, to encourage reaching the goal fast.
      backward: per step whose commanded forward velocity is negative (-0.03).
    """

    geodesic_progress: float = 1.0
    collision: float = -0.03
    fall: float = -5.0
    success: float = 10.0
    slack: float = -0.002
    backward: float = -0.03


TABLE_STEP_S = 1.0
"""Seconds per navigation step of the robot table's ``max_steps`` (the paper's 1 Hz)."""


@dataclasses.dataclass(frozen=True)
class PointNavConfig:
    """Everything that defines a PointNav environment; the defaults are the papers'.

    Attributes:
      robot: registered robot name (``legnav_jax.robots.names()``).
      sim: motion backend, ``kinematic`` or ``dynamic`` (MJX).
      noise: actuation model of the kinematic backend: ``none``, ``coupled``,
        ``decoupled`` (Table 2) or a path to a fitted model .json.
      controller: low-level controller of the dynamic backend (``raibert``, ``mpc``).
      split: scene split, ``train``, ``val`` or ``test``.
      num_scenes: use only the first scenes of the split (None: all).
      episodes_per_scene: episodes per scene (None: the split's default).
      scene_seed: seed of episode sampling.
      depth_width: depth image width, pixels (the paper's code used 320).
      depth_height: depth image height, pixels (the paper's code used 240).
      control_dt: seconds of motion per action (the paper: 1 s).
      collision_response: kinematic backend only: ``revert`` (the paper: no sliding) or
        ``slide``.
      footprint_shape: kinematic backend only: the body collides as its rectangle
        (``box``) or its inscribed circle (``disc``, a navmesh agent).
      physics: dynamic backend only: named numerical settings of MJX (``mjx``: the
        model's; ``mjx_fine``: half the timestep, more solver iterations); see
        ``legnav_jax.envs.physics.PHYSICS``.
      collision_fall_prob: kinematic backend only: probability that a step with a
        collision ends in a fall (0, the paper's simulator, never falls; the dynamic
        backend's falls are physical and ignore it).
      randomization: dynamic backend only: the named environment-factor randomisation
        (friction, payload, motors, terrain) drawn at every reset
        (``legnav_jax.envs.factors.RANDOMIZATIONS``; ``none``: the model as written).
      measured_model: dynamic backend only: a user's MJCF of the robot to simulate
        instead of the project's model ("": the project's).
      model_mapping: its mapping file (TOML; "": inferred).
      self_collisions: dynamic backend only: False keeps the robot's parts from
        colliding with each other.
      scenes: a user's scenes instead of the shipped split's (a scene ``.npz``, a ROS
        map ``.yaml``, a ``.json`` of shapes or a folder of them:
        :mod:`legnav_jax.scenes.user_maps`; ``split`` then only sets how many episodes
        each scene gets), or ``"families:a,b"``: that split of generated layout families
        (:mod:`legnav_jax.scenes.families`); "": the shipped split.
      glass_panes: every episode gets a glass pane across its shortest path, which
        collides but casts no depth (:mod:`legnav_jax.scenes.glass`), in a scene of its
        own.
      rewards: reward term scales.
    """

    robot: str = "spot"
    sim: str = "kinematic"
    noise: str = "none"
    controller: str = "raibert"
    split: str = "train"
    num_scenes: int | None = None
    episodes_per_scene: int | None = None
    scene_seed: int = 0
    depth_width: int = 32
    depth_height: int = 24
    control_dt: float = 1.0
    collision_response: str = "revert"
    footprint_shape: str = "box"
    physics: str = "mjx"
    collision_fall_prob: float = 0.0
    randomization: str = "none"
    measured_model: str = ""
    model_mapping: str = ""
    self_collisions: bool = True
    scenes: str = ""
    glass_panes: bool = False
    rewards: RewardScales = RewardScales()


@struct.dataclass
class NavParams:
    """The pytree every reset/step receives: scenes, episodes, backend parameters."""

    scenes: SceneBank
    episodes: EpisodeSet
    backend: Any = None


@struct.dataclass
class NavPrivileged:
    """What the simulator knows of an episode and a deployed robot does not sense.

    A critic, a scripted planner (the geodesic oracle) or an encoder may read it; the
    deployed policy network reads only the other fields of :class:`NavObs`.

    Attributes:
      pose: [3] float32 true body (x, y, yaw) in the scene frame; m, m, rad.
      episode: [] int32 index of the episode in ``params.episodes`` (its scene, goal and
        geodesic field).
      factors: [17] float32 the environment factors the backend simulates the robot with,
        as RMA's e_t (``legnav_jax.envs.factors.privileged_factors``; nominal in the
        kinematic backend).
    """

    pose: jax.Array
    episode: jax.Array
    factors: jax.Array


@struct.dataclass
class NavObs:
    """Observation of one robot.

    Attributes:
      depth: [H, W] float32 normalised depth in [0, 1] (camera min..max depth).
      goal: [3] float32 (distance m, cos bearing, sin bearing) of the goal in the body
        frame (Habitat's pointgoal with GPS+compass, bearing as cos/sin).
      prev_action: [3] float32 previous action in [-1, 1] (zeros after reset).
      privileged: the simulator's truth (:class:`NavPrivileged`), not a sensor.
    """

    depth: jax.Array
    goal: jax.Array
    prev_action: jax.Array
    privileged: NavPrivileged


@struct.dataclass
class RewardTerms:
    """Each reward term, already scaled; [] float32 each (summed over an episode in metrics)."""

    geodesic_progress: jax.Array
    collision: jax.Array
    fall: jax.Array
    success: jax.Array
    slack: jax.Array
    backward: jax.Array

    def total(self) -> jax.Array:
        return sum(jax.tree_util.tree_leaves(self))


@struct.dataclass
class NavMetrics:
    """Metrics of the current episode ([] float32 each; final values on the done step).

    Attributes:
      success: 1 if the goal was reached.
      spl: success weighted by (start geodesic distance / max(it, path length)).
      collisions: number of steps with a collision.
      distance_to_goal: geodesic distance to the goal now, m.
      path_length: length of the path travelled, m.
      episode_length: steps taken.
      episode_return: sum of rewards.
      fell: 1 if the robot fell.
      invalid_action: number of steps whose action held NaN/inf (zeroed) or left [-1, 1]
        (clipped).
      sim_invalid: 1 if the simulator produced a non-finite state (episode failed).
      reward_terms: per-term reward sums.
    """

    success: jax.Array
    spl: jax.Array
    collisions: jax.Array
    distance_to_goal: jax.Array
    path_length: jax.Array
    episode_length: jax.Array
    episode_return: jax.Array
    fell: jax.Array
    invalid_action: jax.Array
    sim_invalid: jax.Array
    reward_terms: RewardTerms


@struct.dataclass
class NavSim:
    """Task state of one episode plus the backend's state."""

    episode: jax.Array
    field: jax.Array
    goal: jax.Array
    start_geodesic: jax.Array
    geodesic: jax.Array
    steps: jax.Array
    prev_action: jax.Array
    metrics: NavMetrics
    backend: Any


def _zero_metrics(geodesic_now: jax.Array) -> NavMetrics:
    z = jnp.zeros((), jnp.float32)
    return NavMetrics(
        success=z,
        spl=z,
        collisions=z,
        distance_to_goal=geodesic_now,
        path_length=z,
        episode_length=z,
        episode_return=z,
        fell=z,
        invalid_action=z,
        sim_invalid=z,
        reward_terms=RewardTerms(z, z, z, z, z, z),
    )


def polar_goal(pose: jax.Array, goal: jax.Array) -> jax.Array:
    """[3] (distance, cos bearing, sin bearing) of ``goal`` [2] seen from ``pose`` [3]."""
    d = goal - pose[:2]
    dist = jnp.linalg.norm(d)
    bearing = jnp.arctan2(d[1], d[0]) - pose[2]
    return jnp.stack([dist, jnp.cos(bearing), jnp.sin(bearing)])


def sanitize_action(action: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Zeroes non-finite entries and clips to [-1, 1].

    Returns:
      (action [3] float32, flagged [] bool: something was zeroed or clipped).
    """
    action = jnp.asarray(action, jnp.float32)
    finite = jnp.isfinite(action)
    clean = jnp.where(finite, action, 0.0)
    flagged = ~jnp.all(finite) | jnp.any(jnp.abs(clean) > 1.0)
    return jnp.clip(clean, -1.0, 1.0), flagged


@dataclasses.dataclass(frozen=True)
class PointNav:
    """PointNav environment over a motion backend (implements ``legnav_jax.envs.Env``).

    Attributes:
      robot: the robot's parameters.
      backend: the motion backend.
      config: the environment config.
    """

    robot: Robot
    backend: MotionBackend
    config: PointNavConfig

    @property
    def action_size(self) -> int:
        return 3

    @property
    def limits(self) -> jax.Array:
        return jnp.asarray(self.robot.velocity_limits, jnp.float32)

    def _geodesic(self, scenes: SceneBank, field: jax.Array, xy: jax.Array) -> jax.Array:
        return geodesic.lookup(scenes.geodesic[field], scenes.resolution, xy)

    @property
    def max_steps(self) -> int:
        """The episode step limit, which ends every episode: the robot's (Table 1, in
        steps of :data:`TABLE_STEP_S`) as a time limit, in steps of ``control_dt``."""
        return round(self.robot.nav.max_steps * TABLE_STEP_S / self.config.control_dt)

    def num_episodes(self, params: NavParams) -> int:
        """Number of fixed episodes in ``params``."""
        return params.episodes.num_episodes

    def observe(
        self, params: NavParams, sim: NavSim, pose: jax.Array, prev_action: jax.Array
    ) -> NavObs:
        """The observation of ``sim``'s robot at ``pose``, having taken ``prev_action``."""
        boxes = params.scenes.seen_boxes(params.episodes.scene[sim.episode])
        depth = render_depth(
            boxes, pose, self.robot.camera, self.config.depth_width, self.config.depth_height
        )
        truth = NavPrivileged(
            pose=pose,
            episode=sim.episode,
            factors=self.backend.factors(params.backend, sim.backend),
        )
        return NavObs(
            depth=depth, goal=polar_goal(pose, sim.goal), prev_action=prev_action, privileged=truth
        )

    def reset_to(self, params: NavParams, key: jax.Array, episode: jax.Array) -> State:
        """Starts episode number ``episode`` ([] int32) of ``params.episodes``."""
        eps = params.episodes
        key, backend_key = jax.random.split(key)
        boxes = params.scenes.boxes[eps.scene[episode]]
        start, goal, field = eps.start[episode], eps.goal[episode], eps.field[episode]
        bstate = self.backend.init(params.backend, backend_key, boxes, start)
        pose = self.backend.pose(bstate)
        geo = self._geodesic(params.scenes, field, pose[:2])
        prev_action = jnp.zeros(3, jnp.float32)
        metrics = _zero_metrics(geo)
        sim = NavSim(
            episode=jnp.asarray(episode, jnp.int32),
            field=field,
            goal=goal,
            start_geodesic=eps.start_geodesic[episode],
            geodesic=geo,
            steps=jnp.zeros((), jnp.int32),
            prev_action=prev_action,
            metrics=metrics,
            backend=bstate,
        )
        obs = self.observe(params, sim, pose, prev_action)
        return State(
            obs=obs,
            reward=jnp.zeros((), jnp.float32),
            done=jnp.zeros((), bool),
            truncated=jnp.zeros((), bool),
            final_obs=obs,
            metrics=metrics,
            sim=sim,
            key=key,
        )

    def reset(self, params: NavParams, key: jax.Array) -> State:
        """Starts an episode drawn uniformly from ``params.episodes``."""
        key, pick = jax.random.split(key)
        episode = jax.random.randint(pick, (), 0, params.episodes.num_episodes)
        return self.reset_to(params, key, episode)

    def step(self, params: NavParams, state: State, action: jax.Array) -> State:
        sim: NavSim = state.sim
        nav = self.robot.nav
        scales = self.config.rewards
        action, flagged = sanitize_action(action)
        key, move_key = jax.random.split(state.key)
        old_pose = self.backend.pose(sim.backend)
        v_cmd = action * self.limits
        bstate, motion = self.backend.move(params.backend, sim.backend, v_cmd, move_key)
        pose = motion.pose
        geo = self._geodesic(params.scenes, sim.field, pose[:2])
        # A pose whose neighbourhood is off the inflated map keeps the last distance
        # rather than feeding a 1e4 jump into the reward.
        lost = (geo >= 0.5 * UNREACHABLE) | motion.invalid
        geo = jnp.where(lost, sim.geodesic, geo)

        steps = sim.steps + 1
        success = (geo < nav.success_radius) & ~motion.invalid & ~motion.fell
        terminated = success | motion.fell | motion.invalid
        truncated = (steps >= self.max_steps) & ~terminated

        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        terms = RewardTerms(
            geodesic_progress=scales.geodesic_progress * (sim.geodesic - geo),
            collision=scales.collision * f32(motion.collided),
            fall=scales.fall * f32(motion.fell),
            success=scales.success * f32(success),
            slack=f32(scales.slack),
            backward=scales.backward * f32(action[0] < 0),
        )
        reward = terms.total()

        m = sim.metrics
        path_length = m.path_length + jnp.linalg.norm(pose[:2] - old_pose[:2])
        spl = f32(success) * sim.start_geodesic / jnp.maximum(sim.start_geodesic, path_length)
        metrics = NavMetrics(
            success=f32(success),
            spl=spl,
            collisions=m.collisions + f32(motion.collided),
            distance_to_goal=geo,
            path_length=path_length,
            episode_length=f32(steps),
            episode_return=m.episode_return + reward,
            fell=f32(motion.fell),
            invalid_action=m.invalid_action + f32(flagged),
            sim_invalid=f32(motion.invalid),
            reward_terms=jax.tree_util.tree_map(jnp.add, m.reward_terms, terms),
        )
        sim = sim.replace(
            geodesic=geo, steps=steps, prev_action=action, metrics=metrics, backend=bstate
        )
        obs = self.observe(params, sim, pose, action)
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


def make_env(
    config: PointNavConfig, scenes: SceneBank | None = None, episodes: EpisodeSet | None = None
) -> tuple[PointNav, NavParams]:
    """Builds the environment and its params from a config.

    Args:
      config: the environment config.
      scenes, episodes: use these instead of loading ``config.split`` (tests, custom sets).

    Returns:
      (env, params): pass ``params`` to every ``env.reset`` / ``env.step``.
    """
    from legnav_jax import robots
    from legnav_jax.scenes import dataset

    robot = robots.load(config.robot)
    if not config.control_dt > 0:
        raise ValueError(f"control_dt must be > 0 s, got {config.control_dt}")
    if config.depth_width < 1 or config.depth_height < 1:
        raise ValueError(
            f"depth resolution must be positive, got {config.depth_width}x{config.depth_height}"
        )
    if (scenes is None) != (episodes is None):
        raise ValueError("pass both scenes and episodes, or neither")
    if scenes is None:
        scenes, episodes = dataset.load_split(
            config.split,
            robot,
            scenes=config.scenes or None,
            num_scenes=config.num_scenes,
            episodes_per_scene=config.episodes_per_scene,
            seed=config.scene_seed,
        )
    if config.glass_panes:
        from legnav_jax.scenes import glass

        scenes, episodes, _ = glass.add_glass_panes(scenes, episodes, robot)
    backend, backend_params = backend_registry.make_backend(
        config.sim, robot, config, cylinders=has_cylinders(scenes)
    )
    env = PointNav(robot=robot, backend=backend, config=config)
    return env, NavParams(scenes=scenes, episodes=episodes, backend=backend_params)


def has_cylinders(scenes: SceneBank) -> bool:
    """Whether any obstacle of ``scenes`` is a cylinder (a [.., 4] bank holds boxes only)."""
    boxes = scenes.boxes
    return boxes.shape[-1] != 4 and bool(jnp.any(boxes[..., 5] == KIND_CYLINDER))


def make_for_run(
    run: Any, split: str = "train", num_scenes: int | None = None
) -> tuple[PointNav, NavParams]:
    """PointNav for a training run (registry factory): :func:`make_env` of
    :func:`config_for_run`."""
    return make_env(config_for_run(run, split, num_scenes))


def config_for_run(run: Any, split: str = "train", num_scenes: int | None = None) -> PointNavConfig:
    """The PointNav config of a training run's config.

    Reads ``run.robot``, ``sim``, ``noise``, ``controller``, ``collision_response``,
    ``footprint_shape``, ``physics``, ``collision_fall_prob``, ``randomization``,
    ``measured_model``, ``model_mapping``, ``control_dt``, ``depth_width``,
    ``depth_height``, ``glass_panes`` and ``seed``; training episodes are sampled with
    the run's seed, evaluation splits with seed 0, so that every run is evaluated on
    the same episodes.
    """
    return PointNavConfig(
        robot=run.robot,
        sim=run.sim,
        noise=run.noise,
        controller=run.controller,
        split=split,
        num_scenes=num_scenes,
        scene_seed=run.seed if split == "train" else 0,
        collision_response=run.collision_response,
        footprint_shape=run.footprint_shape,
        physics=run.physics,
        collision_fall_prob=run.collision_fall_prob,
        randomization=run.randomization,
        measured_model=run.measured_model,
        model_mapping=run.model_mapping,
        self_collisions=run.self_collisions,
        scenes=run.scenes,
        control_dt=run.control_dt,
        depth_width=run.depth_width,
        depth_height=run.depth_height,
        glass_panes=run.glass_panes,
    )
