"""The safety advisor at run time, around any PointNav policy or planner in MJX.

Seed 001, section 2: the heads run at 5 Hz in simulation; "if a fall is predicted, the
safety advisor module decreases the velocity limit by a large amount (0.2 m/s) ...
otherwise, it increases the velocity limit by a small amount (0.05 m/s)", up to the
robot's limit; a detected collision adds an obstacle of 9 cm x 3 cm, "roughly the size
of the head of the robot", at the robot's head to the navigation map.

Three pieces, each a wrapper that nests the inner one's state:

- :class:`RecordingController` keeps the joint targets its inner controller last
  commanded (the history's action half).
- :class:`ProprioBackend` walks the dynamic backend 0.01 s at a time and keeps the last
  50 proprioceptive pairs (:func:`legnav_jax.safety.data.proprio_pair`, newest first):
  what the heads read. :class:`AdvisedPointNav` is PointNav on it, whose observation
  adds that history to the PointNav one (:class:`AdvisedObs`).
- :func:`advised_agent` wraps a PointNav :class:`~legnav_jax.agents.policy.Agent`: every
  ``round(1 / (rate_hz * control_dt))`` actions it runs both heads, moves its speed limit
  by the rule and inserts a felt obstacle where a collision is detected; the inner
  policy's forward speed is clipped to the limit, and an ``inject`` function (the visual
  planner's: :func:`inject_visual`) hands the limit and the felt obstacles to a planner's
  own memory, so that it plans around them. Felt obstacles are kept in the advisor's own
  map and merged into the planner's every action: the depth camera cannot see them, and
  its free-space rays would otherwise clear them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization, struct

from legnav_jax import robot_model
from legnav_jax.agents.policy import Agent, PolicyCarry
from legnav_jax.control import registry as controller_registry
from legnav_jax.control import rma
from legnav_jax.envs import dynamic
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs.types import Motion, State
from legnav_jax.planners import mapping
from legnav_jax.planners.visual import VisualMemory
from legnav_jax.safety import data, heads
from legnav_jax.safety.heads import FeatureStats, HeadConfig
from legnav_jax.tasks.pointnav import NavObs, PointNav, PointNavConfig


@dataclasses.dataclass(frozen=True)
class AdvisorConfig:
    """The advisor's rules (the seed's numbers).

    Attributes:
      rate_hz: how often the heads run in simulation, Hz (the seed: 5; 10 on the robot).
      fall_slowdown: velocity-limit decrease on a predicted fall, m/s.
      speed_up: its increase otherwise, m/s (up to the robot's limit).
      min_speed: the lowest limit, m/s.
      fall_threshold: fall probability above which a fall is predicted.
      collision_threshold: collision probability above which a collision is detected.
      obstacle_width: the felt obstacle's size across the heading, m.
      obstacle_depth: its size along the heading, m.
      variant: which heads run (``full``: 50 steps; ``light``: the last 20).
    """

    rate_hz: float = 5.0
    fall_slowdown: float = 0.2
    speed_up: float = 0.05
    min_speed: float = 0.0
    fall_threshold: float = 0.5
    collision_threshold: float = 0.5
    obstacle_width: float = 0.09
    obstacle_depth: float = 0.03
    variant: str = "full"

    def every(self, control_dt: float) -> int:
        """Policy actions between two runs of the heads (at least 1)."""
        return max(1, round(1.0 / (self.rate_hz * control_dt)))


def update_speed_limit(
    limit: jax.Array, fall_predicted: jax.Array, config: AdvisorConfig, max_speed: float
) -> jax.Array:
    """[...] the velocity limit after one run of the fall head: ``fall_slowdown`` lower
    on a predicted fall, else ``speed_up`` higher, within [min_speed, max_speed] m/s."""
    step = jnp.where(fall_predicted, -config.fall_slowdown, config.speed_up)
    return jnp.clip(limit + step, config.min_speed, max_speed).astype(jnp.float32)


def head_centre(pose: jax.Array, body_length: float, config: AdvisorConfig) -> jax.Array:
    """[2] centre of the felt obstacle: just ahead of the robot's head, i.e. half the
    body length plus half the obstacle's depth ahead of the body centre along its yaw."""
    reach = 0.5 * body_length + 0.5 * config.obstacle_depth
    return pose[:2] + reach * jnp.stack([jnp.cos(pose[2]), jnp.sin(pose[2])])


def insert_felt_obstacle(
    felt: jax.Array,
    pose: jax.Array,
    detected: jax.Array,
    body_length: float,
    config: AdvisorConfig,
    map_config: mapping.MapConfig,
) -> jax.Array:
    """[H, W] the felt-obstacle map with the head-sized obstacle at ``pose`` ([3]) marked
    occupied where ``detected`` ([] bool)."""
    size = (config.obstacle_depth, config.obstacle_width)  # (along yaw, across)
    marked = mapping.insert_box(
        felt, head_centre(pose, body_length, config), pose[2], size, map_config
    )
    return jnp.where(detected, marked, felt)


@struct.dataclass
class Advisor:
    """Trained heads, ready to run.

    Attributes:
      collision: the collision head's flax params.
      fall: the fall head's flax params.
      stats: the training set's feature statistics.
      collision_head: its shape (static).
      fall_head: its shape (static).
      controller: the walking controller whose rollouts it was trained on (static; None
        when the file does not say): its heads read that gait's proprioception.
    """

    collision: Any
    fall: Any
    stats: FeatureStats
    collision_head: HeadConfig = struct.field(pytree_node=False, default=heads.FULL)
    fall_head: HeadConfig = struct.field(pytree_node=False, default=heads.FULL)
    controller: str | None = struct.field(pytree_node=False, default=None)

    def probabilities(self, history: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(collision, fall) probabilities [...] of histories [..., 50, 42]."""
        col = heads.probability(self.collision_head, self.collision, self.stats, history)
        fall = heads.probability(self.fall_head, self.fall, self.stats, history)
        return col, fall


def head_entry(params: Any, head: HeadConfig) -> dict[str, Any]:
    """One head in an advisor weights file: its params and its shape."""
    return {
        "params": params,
        "history": head.history,
        "convs": np.asarray(head.convs, np.int32),
        "embed": head.embed,
    }


def save_advisor(path: str | Path, advisor: Advisor, robot: str, variant: str = "full") -> Path:
    """Writes ``advisor`` as a weights file of one variant that :func:`load_advisor`
    reads (``python -m legnav_jax.safety train`` writes every variant)."""
    weights = {
        "robot": robot,
        **({} if advisor.controller is None else {"controller": advisor.controller}),
        "sample_dt": data.SAMPLE_DT,
        "stats": {"mean": np.asarray(advisor.stats.mean), "std": np.asarray(advisor.stats.std)},
        "heads": {
            f"collision_{variant}": head_entry(advisor.collision, advisor.collision_head),
            f"fall_{variant}": head_entry(advisor.fall, advisor.fall_head),
        },
    }
    return rma.export(path, weights)


def load_advisor(path: str | Path, variant: str = "full", robot: str | None = None) -> Advisor:
    """The advisor of a weights file ``python -m legnav_jax.safety train`` wrote.

    Args:
      path: the weights file.
      variant: which heads (``full`` or ``light``).
      robot: the robot it is to advise; the file must have been trained on it.

    Raises:
      ValueError: the file is missing, not an advisor file, of another robot, or lacks
        the variant.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no advisor weights at {path}: run `python -m legnav_jax.safety train`")
    w = serialization.msgpack_restore(path.read_bytes())
    if "heads" not in w or "stats" not in w:
        raise ValueError(f"{path} is not an advisor weights file")
    if robot is not None and w.get("robot") != robot:
        raise ValueError(
            f"{path} advises {w.get('robot')!r}, not {robot!r}: its heads read that robot's "
            f"proprioception; train one with `python -m legnav_jax.safety train --robot {robot}`"
        )

    def one(kind):
        name = f"{kind}_{variant}"
        if name not in w["heads"]:
            raise ValueError(f"{path} has no {name} head (it has {sorted(w['heads'])})")
        h = w["heads"][name]
        convs = tuple(tuple(int(v) for v in row) for row in np.asarray(h["convs"]))
        cfg = HeadConfig(history=int(h["history"]), convs=convs, embed=int(h["embed"]))
        return h["params"], cfg

    (col, col_cfg), (fall, fall_cfg) = one("collision"), one("fall")
    stats = FeatureStats(
        mean=jnp.asarray(w["stats"]["mean"], jnp.float32),
        std=jnp.asarray(w["stats"]["std"], jnp.float32),
    )
    controller = w.get("controller")
    return Advisor(
        col, fall, stats, col_cfg, fall_cfg, None if controller is None else str(controller)
    )


@struct.dataclass
class RecordedState:
    """:class:`RecordingController`'s state: the inner one's and the last targets [12]."""

    inner: Any
    q_des: jax.Array


@dataclasses.dataclass(frozen=True)
class RecordingController:
    """A controller that also keeps the joint targets its inner controller commanded.

    Attributes:
      inner: any low-level controller.
      standing: [12] standing joint angles, rad (the targets before the first command).
    """

    inner: Any
    standing: tuple[float, ...]

    @property
    def control_dt(self) -> float:
        return self.inner.control_dt

    @property
    def physics_dt(self) -> float | None:
        return getattr(self.inner, "physics_dt", None)

    def default_params(self) -> Any:
        return self.inner.default_params()

    def init(self, params: Any) -> RecordedState:
        return RecordedState(self.inner.init(params), jnp.asarray(self.standing, jnp.float32))

    def act(self, params, cstate: RecordedState, data_, v_cmd):
        inner, command = self.inner.act(params, cstate.inner, data_, v_cmd)
        return RecordedState(inner, command.q_des), command


@struct.dataclass
class ProprioState:
    """:class:`ProprioBackend`'s state.

    Attributes:
      inner: the dynamic backend's state.
      history: [50, 42] float32 proprioceptive pairs of the last 0.5 s, newest first.
    """

    inner: Any
    history: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class ProprioBackend:
    """The dynamic backend moved 0.01 s at a time, keeping the proprioceptive history
    (implements the MotionBackend protocol).

    Attributes:
      inner: the dynamic backend, its ``nav_dt`` one 0.01 s step, its controller a
        :class:`RecordingController`.
      steps: 0.01 s steps per ``move``.
    """

    inner: dynamic.DynamicBackend
    steps: int

    @property
    def robot(self):
        return self.inner.robot

    def init(self, params, key, boxes, pose) -> ProprioState:
        history = jnp.zeros((rma.HISTORY, heads.PAIR_SIZE), jnp.float32)
        return ProprioState(self.inner.init(params, key, boxes, pose), history)

    def pose(self, bstate: ProprioState) -> jax.Array:
        return self.inner.pose(bstate.inner)

    def factors(self, params, bstate: ProprioState) -> jax.Array:
        return self.inner.factors(params, bstate.inner)

    def move(self, params, bstate: ProprioState, v_cmd, key) -> tuple[ProprioState, Motion]:
        """``steps`` moves of 0.01 s; the Motion ORs their flags (a step after a
        non-finite one is not taken: the state stays the restarted one)."""
        standing = jnp.asarray(self.inner.controller.standing, jnp.float32)

        def step(carry, k):
            state, history, collided, fell, invalid = carry
            state, motion = self.inner.move(params, state, v_cmd, k)
            pair = data.proprio_pair(self.inner.robot, state.data, state.controller.q_des, standing)
            history = rma.push_history(history, jnp.where(jnp.isfinite(pair), pair, 0.0))
            return (
                state,
                history,
                collided | motion.collided,
                fell | motion.fell,
                invalid | motion.invalid,
            ), None

        false = jnp.zeros((), bool)
        carry = (bstate.inner, bstate.history, false, false, false)
        (state, history, collided, fell, invalid), _ = jax.lax.scan(
            step, carry, jax.random.split(key, self.steps)
        )
        motion = Motion(pose=self.inner.pose(state), collided=collided, fell=fell, invalid=invalid)
        return ProprioState(state, history), motion


@struct.dataclass
class AdvisedObs:
    """PointNav's observation and the proprioceptive history.

    Attributes:
      nav: the PointNav observation.
      history: [50, 42] float32 the last 0.5 s of proprioceptive pairs, newest first.
    """

    nav: NavObs
    history: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class AdvisedPointNav:
    """PointNav on a :class:`ProprioBackend`, whose observation is :class:`AdvisedObs`
    (implements the EvalEnv protocol by delegating to the PointNav env)."""

    env: PointNav

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def max_steps(self) -> int:
        return self.env.max_steps

    @property
    def robot(self):
        return self.env.robot

    @property
    def config(self) -> PointNavConfig:
        return self.env.config

    @property
    def limits(self) -> jax.Array:
        return self.env.limits

    def num_episodes(self, params) -> int:
        return self.env.num_episodes(params)

    def _advised(self, state: State) -> State:
        history = state.sim.backend.history
        return state.replace(
            obs=AdvisedObs(state.obs, history), final_obs=AdvisedObs(state.final_obs, history)
        )

    def reset(self, params, key) -> State:
        return self._advised(self.env.reset(params, key))

    def reset_to(self, params, key, episode) -> State:
        return self._advised(self.env.reset_to(params, key, episode))

    def step(self, params, state: State, action) -> State:
        inner = state.replace(obs=state.obs.nav, final_obs=state.final_obs.nav)
        return self._advised(self.env.step(params, inner, action))


def make_env(config: PointNavConfig, scenes=None, episodes=None):
    """PointNav in the dynamic backend with the proprioceptive history observed.

    Returns:
      (env, params): an :class:`AdvisedPointNav` and its params (PointNav's, with the
      recording controller's backend params).
    """
    from legnav_jax.tasks import pointnav

    if config.sim != "dynamic":
        raise ValueError(f"the advisor needs the dynamic backend, got sim={config.sim!r}")
    env, params = pointnav.make_env(config, scenes, episodes)
    inner_controller = controller_registry.make(config.controller, config.robot)
    physics_dt = getattr(inner_controller, "physics_dt", None) or data.CollectConfig.physics_dt
    standing = robot_model.standing_pose(config.robot).joint_vector()
    controller = RecordingController(
        data.retimed(inner_controller, physics_dt), tuple(float(x) for x in standing)
    )
    randomization = factors_lib.get_randomization(config.randomization)
    dyn = dynamic.DynamicConfig(
        nav_dt=data.SAMPLE_DT,
        timestep=physics_dt,
        self_collisions=config.self_collisions,
        pillar_slots=env.backend.config.pillar_slots,  # as PointNav chose for its scenes
    )
    if randomization.rough:
        dyn = dataclasses.replace(
            dyn,
            terrain_cells=dynamic.TERRAIN_CELLS,
            terrain_max_height=randomization.terrain_scale[1],
        )
    inner = dynamic.make(config.robot, controller, dyn)
    steps = round(config.control_dt / data.SAMPLE_DT)
    if steps < 1 or abs(steps * data.SAMPLE_DT - config.control_dt) > 1e-6:
        raise ValueError(f"control_dt {config.control_dt} s is not a whole number of 0.01 s")
    backend = ProprioBackend(inner, steps)
    advised = AdvisedPointNav(dataclasses.replace(env, backend=backend))
    return advised, params.replace(backend=inner.default_params(config.randomization))


@struct.dataclass
class AdvisorMemory:
    """The wrapper's carry core, [B] leading axes.

    Attributes:
      inner: the inner policy's core.
      speed_limit: [B] float32 forward-speed limit, m/s.
      felt: [B, H, W] float32 log-odds map of the felt obstacles (the clamp where felt).
      count: [B] int32 actions since the episode started.
      p_collision: [B] float32 the last collision probability.
      p_fall: [B] float32 the last fall probability.
    """

    inner: Any
    speed_limit: jax.Array
    felt: jax.Array
    count: jax.Array
    p_collision: jax.Array
    p_fall: jax.Array


Inject = Callable[[Any, jax.Array, jax.Array], Any]
"""``inject(inner_core, speed_limit [B], felt [B, H, W]) -> inner_core``: hands the
advice to a planner's memory before it acts."""


def inject_nothing(core: Any, speed_limit: jax.Array, felt: jax.Array) -> Any:
    """For a policy without a map (a learned PointNav network): the forward-speed clip
    is all the advice it takes."""
    del speed_limit, felt
    return core


def inject_visual(core: VisualMemory, speed_limit: jax.Array, felt: jax.Array) -> VisualMemory:
    """The visual planner's memory with the felt obstacles in its map and the limit as
    its speed limit."""
    return core.replace(log_odds=jnp.maximum(core.log_odds, felt), speed_limit=speed_limit)


MAP = mapping.MapConfig()
"""The visual planner's map (its default config)."""

INJECTS: dict[str, Inject] = {"visual": inject_visual}
"""How each registered planner with a memory of its own takes the advice."""


def advised_agent(
    inner: Agent,
    advisor: Advisor,
    body_length: float,
    max_speed: float,
    control_dt: float,
    config: AdvisorConfig = AdvisorConfig(),
    map_config: mapping.MapConfig = MAP,
    inject: Inject = inject_nothing,
) -> Agent:
    """``inner`` with the safety advisor around it, acting on :class:`AdvisedObs`.

    Args:
      inner: a PointNav policy or planner (its ``make_policy`` gets the env params).
      advisor: the trained heads.
      body_length: the robot's footprint length, m (where its head is).
      max_speed: the robot's forward-speed limit, m/s (actions scale to it).
      control_dt: seconds per action.
      config: the advisor's rules.
      map_config: the map the felt obstacles go into (the planner's).
      inject: hands the advice to the inner policy's memory.
    """
    every = config.every(control_dt)

    def initial_carry(batch: int) -> PolicyCarry:
        carry = inner.initial_carry(batch)
        zeros = jnp.zeros(batch, jnp.float32)
        memory = AdvisorMemory(
            inner=carry.core,
            speed_limit=jnp.full(batch, max_speed, jnp.float32),
            felt=jnp.zeros((batch, *map_config.shape), jnp.float32),
            count=jnp.zeros(batch, jnp.int32),
            p_collision=zeros,
            p_fall=zeros,
        )
        return PolicyCarry(core=memory, start=carry.start)

    def make_policy(env_params, agent_params):
        inner_params, weights = agent_params
        act_inner = inner.make_policy(env_params, inner_params)

        def act(obs: AdvisedObs, carry: PolicyCarry, keys, deterministic: bool = False):
            memory: AdvisorMemory = carry.core
            start = carry.start
            speed = jnp.where(start, max_speed, memory.speed_limit)
            felt = jnp.where(start[:, None, None], 0.0, memory.felt)
            count = jnp.where(start, 0, memory.count)
            due = count % every == 0
            p_col, p_fall = weights.probabilities(obs.history)
            fall = due & (p_fall >= config.fall_threshold)
            collided = due & (p_col >= config.collision_threshold)
            speed = jnp.where(due, update_speed_limit(speed, fall, config, max_speed), speed)
            pose = obs.nav.privileged.pose
            felt = jax.vmap(
                lambda m, p, d: insert_felt_obstacle(m, p, d, body_length, config, map_config)
            )(felt, pose, collided)
            core = inject(memory.inner, speed, felt)
            inner_carry, step = act_inner(obs.nav, PolicyCarry(core, start), keys, deterministic)
            cap = speed / max_speed
            forward = jnp.minimum(step.action[:, 0], cap)
            step = step.replace(
                action=step.action.at[:, 0].set(forward),
                mean=step.mean.at[:, 0].set(jnp.minimum(step.mean[:, 0], cap)),
            )
            memory = AdvisorMemory(
                inner=inner_carry.core,
                speed_limit=speed,
                felt=felt,
                count=count + 1,
                p_collision=jnp.where(due, p_col, memory.p_collision),
                p_fall=jnp.where(due, p_fall, memory.p_fall),
            )
            return PolicyCarry(core=memory, start=inner_carry.start), step

        return act

    return Agent(
        params=(inner.params, advisor), make_policy=make_policy, initial_carry=initial_carry
    )


def advised_planner(
    env: AdvisedPointNav,
    params: Any,
    advisor: Advisor,
    planner: str = "visual",
    config: AdvisorConfig = AdvisorConfig(),
) -> Agent:
    """A registered planner (``legnav_jax.planners.registry``) with the advisor around it;
    the visual planner takes the felt obstacles into its map and the limit as its own."""
    from legnav_jax.planners import registry as planner_registry
    from legnav_jax.planners.visual import VisualPlannerConfig

    inner = planner_registry.make(planner, env.env, params)
    inject = INJECTS.get(planner, inject_nothing)
    return advised_for(env, inner, advisor, config, VisualPlannerConfig().map, inject)


def advised_for(
    env: AdvisedPointNav,
    inner: Agent,
    advisor: Advisor,
    config: AdvisorConfig = AdvisorConfig(),
    map_config: mapping.MapConfig = MAP,
    inject: Inject = inject_nothing,
) -> Agent:
    """:func:`advised_agent` with the robot's footprint, speed limit and rate read from
    ``env`` (a trained PointNav policy takes the defaults: no map to inject into)."""
    robot = env.robot
    return advised_agent(
        inner,
        advisor,
        body_length=robot.footprint.length,
        max_speed=float(robot.velocity_limits[0]),
        control_dt=env.config.control_dt,
        config=config,
        map_config=map_config,
        inject=inject,
    )
