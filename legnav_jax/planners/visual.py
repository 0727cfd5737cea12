"""The visual planner of VP-Nav (seed 001, section 3) as a PointNav policy function.

Every action it (1) adds the depth image to an occupancy map (:mod:`.mapping`), (2)
inflates the map into a cost map by the robot's footprint, (3) computes the distance to
the goal on it (:mod:`.wavefront`, an Eikonal field on device) and (4) steers at the
point ``lookahead`` m down the field's descent with the PD heading law
(:mod:`.heading`). Its actions are PointNav actions (forward speed and yaw rate as
fractions of the robot's limits, no sideways motion), so it runs in both backends
through ``python -m legnav_jax.eval --planner visual``, at :data:`CONTROL_DT` (10 Hz,
the seed's planning rate: each action is held for 0.1 s while the low-level controller
runs at its own rate, 100 Hz for RMA). At ``--control-dt 0.01`` it also controls the
heading at 100 Hz, replanning every step.

What it senses: the depth image and the goal vector of :class:`NavObs`, and the pose,
read from ``obs.privileged.pose`` as perfect odometry (the map's frame; a real robot
uses its odometry there). It never reads the scene's boxes or the task's geodesic
field. Its memory (:class:`VisualMemory`) holds the map and a speed limit that the
safety advisor lowers on predicted falls.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents.policy import Act, Agent, PolicyCarry, PolicyStep
from legnav_jax.envs.kinematic import integrate_twist
from legnav_jax.planners import heading as heading_law
from legnav_jax.planners import mapping, wavefront
from legnav_jax.tasks.pointnav import NavObs, NavParams, PointNav

CONTROL_DT = 0.1
"""Seconds per planner action (the seed's 10 Hz planning); eval's default for it."""


@dataclasses.dataclass(frozen=True)
class VisualPlannerConfig:
    """The planner's map, path and heading settings.

    Attributes:
      map: the occupancy and cost map.
      heading: the PD heading law and its clips.
      lookahead: distance down the path of the point the robot steers at, m.
      margin: inflation beyond the footprint's inscribed radius, m.
      footprint_check: before each action, sweep the robot's rectangle along it on the
        map and, if it would enter an occupied cell, take the first free one of a few
        fallbacks (slower, turn in place, back off). Not in the seed, whose A1 is nearly
        round: a long body (Spot, 1.1 m) turning in place beside a wall otherwise hits
        it with its rear, and with revert-on-contact stays stuck there.
      substeps: poses along an action at which the footprint is checked.
    """

    map: mapping.MapConfig = mapping.MapConfig()
    heading: heading_law.HeadingConfig = heading_law.HeadingConfig()
    lookahead: float = 0.5
    margin: float = 0.0
    footprint_check: bool = True
    substeps: int = 8


@struct.dataclass
class VisualMemory:
    """The planner's memory of each robot ([B] leading axis).

    Attributes:
      log_odds: [B, H, W] float32 occupancy map.
      prev_pose: [B, 3] float32 pose at the previous action (for the yaw rate and to
        see whether the robot moved).
      stuck: [B] int32 consecutive actions after which the robot did not move as
        commanded (it ran into something the map lacks); each one takes the next
        fallback of :func:`fallbacks`, whatever the map says.
      turn_sign: [B] float32 the direction (+1, -1) a fallback turned in, 0 when the
        heading law's own twist was free: while set, fallbacks keep turning that way and
        the law may not turn in place against it (no rocking between two blocked turns).
      speed_limit: [B] float32 forward speed limit, m/s (the robot's; the safety advisor
        lowers it).
    """

    log_odds: jax.Array
    prev_pose: jax.Array
    stuck: jax.Array
    turn_sign: jax.Array
    speed_limit: jax.Array


def goal_position(obs_goal: jax.Array, pose: jax.Array) -> jax.Array:
    """[2] the goal in the map frame from the goal vector (distance, cos, sin bearing)."""
    bearing = pose[2] + jnp.arctan2(obs_goal[2], obs_goal[1])
    return pose[:2] + obs_goal[0] * jnp.stack([jnp.cos(bearing), jnp.sin(bearing)])


def plan_one(
    env: PointNav,
    config: VisualPlannerConfig,
    log_odds: jax.Array,
    depth: jax.Array,
    obs_goal: jax.Array,
    pose: jax.Array,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One robot's map update and plan: (log_odds [H, W], target point [2], go []).

    ``go`` scales the velocity law's forward speed (1 here: the field always descends;
    a planner whose target may not lead anywhere sets 0, :mod:`.costmap`)."""
    robot = env.robot
    log_odds = mapping.observe(log_odds, depth, pose, robot.camera, config.map)
    radius = robot.footprint.inscribed_radius + config.margin
    cost = mapping.cost_map(log_odds, radius, config.map)
    goal = goal_position(obs_goal, pose)
    res = config.map.resolution
    field, _ = wavefront.distance_field(
        cost, goal, res, near=pose[None, :2], margin=config.lookahead + 1.0
    )
    target = wavefront.lookahead_point(field, res, pose[:2], config.lookahead)
    # At the goal (or where the field gives no direction) steer straight at the goal.
    stalled = jnp.linalg.norm(target - pose[:2]) < 0.25 * res
    return log_odds, jnp.where(stalled, goal, target), jnp.ones((), jnp.float32)


def fallbacks(
    forward: jax.Array, turn: jax.Array, limits: jax.Array, turn_sign: jax.Array
) -> jax.Array:
    """[C, 3] twists tried in order when the heading law's would collide: the law's own,
    half its speed, turning in place its way (``turn_sign``'s, when set), backing off at
    a quarter of the speed limit while turning its way, then straight, stepping sideways
    (a legged robot can: half the sideways limit, its way, then the other), and last
    turning in place the other way
    (last, so that a robot blocked on both sides backs off rather than rocking between
    the two turns)."""
    back = -0.25 * limits[0]
    sign = jnp.where(turn_sign != 0, turn_sign, jnp.where(turn < 0, -1.0, 1.0))
    way = sign * jnp.maximum(jnp.abs(turn), 0.5 * limits[2])
    side = 0.5 * limits[1] * sign
    zero = 0.0 * forward
    rows = [
        (forward, zero, turn),
        (0.5 * forward, zero, turn),
        (zero, zero, way),
        (back + zero, zero, way),
        (back + zero, zero, zero),
        (zero, side, zero),
        (zero, -side, zero),
        (zero, zero, -way),
    ]
    return jnp.stack([jnp.stack(row) for row in rows])


def safe_twist(
    env: PointNav,
    config: VisualPlannerConfig,
    log_odds: jax.Array,
    pose: jax.Array,
    forward: jax.Array,
    turn: jax.Array,
    stuck: jax.Array,
    turn_sign: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """[3] the first of :func:`fallbacks` whose swept footprint stays off occupied cells
    of the map (the heading law's twist when all would collide); after ``stuck`` > 0
    actions without motion, fallback ``1 + (stuck - 1) % (C - 1)`` unchecked.

    Returns:
      (twist [3], turn_sign []): the twist, and the turn direction to keep (0 when the
      law's own twist was taken).
    """
    candidates = fallbacks(forward, turn, env.limits, turn_sign)
    recovery = candidates[1 + (stuck - 1) % (candidates.shape[0] - 1)]
    times = env.config.control_dt * jnp.arange(1, config.substeps + 1) / config.substeps
    outline = mapping.footprint_outline(
        env.robot.footprint.length, env.robot.footprint.width, 0.5 * config.map.resolution
    )

    def hits(twist):
        path = jax.vmap(integrate_twist, (None, None, 0))(pose, twist, times)
        return mapping.footprint_hits(log_odds, path, outline, config.map)

    free = ~jax.vmap(hits)(candidates)
    against = (turn_sign != 0) & (turn * turn_sign < 0) & (jnp.abs(forward) < 0.05 * env.limits[0])
    free = free.at[:2].set(free[:2] & ~against)
    first = jnp.argmax(free)
    checked = jnp.where(jnp.any(free), candidates[first], candidates[0])
    twist = jnp.where(stuck > 0, recovery, checked)
    own = (stuck == 0) & (first < 2) & jnp.any(free)
    kept = jnp.where(twist[2] < 0, -1.0, 1.0)
    # The carry's dtype, not a weak float: a jitted step fed its own carry back (a Python
    # loop over actions) would otherwise see a new input type and compile a second time.
    return twist, jnp.where(own, 0.0, kept).astype(turn_sign.dtype)


def initial_carry(env: PointNav, config: VisualPlannerConfig, batch_size: int) -> PolicyCarry:
    """The planner's carry for ``batch_size`` robots: empty maps, the robot's speed."""
    memory = VisualMemory(
        log_odds=jnp.zeros((batch_size, *config.map.shape), jnp.float32),
        prev_pose=jnp.zeros((batch_size, 3), jnp.float32),
        stuck=jnp.zeros(batch_size, jnp.int32),
        turn_sign=jnp.zeros(batch_size, jnp.float32),
        speed_limit=jnp.full(batch_size, env.limits[0], jnp.float32),
    )
    return PolicyCarry(core=memory, start=jnp.ones(batch_size, bool))


def pd_law(
    env: PointNav,
    config: VisualPlannerConfig,
    error: jax.Array,
    target_heading: jax.Array,
    pose: jax.Array,
    yaw_rate: jax.Array,
    speed_limit: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """The seed's velocity law (:mod:`.heading`): forward speed from the heading error,
    the PD yaw rate with its clips. All arguments [B]; returns (forward m/s, turn rad/s),
    [B] each.

    Args:
      env: the task (its robot's limits).
      config: the heading gains and clips.
      error: heading error to the target, rad.
      target_heading: where the path points, rad.
      pose: [B, 3] the robot's pose.
      yaw_rate: measured yaw rate, rad/s.
      speed_limit: forward speed limit, m/s.
    """
    forward = heading_law.forward_speed(error, speed_limit)
    turn = heading_law.turn_rate(
        target_heading,
        pose[:, 2],
        yaw_rate,
        forward,
        float(env.robot.velocity_limits[2]),
        config.heading,
    )
    return forward, turn


def make_policy(
    env: PointNav, config: VisualPlannerConfig, params: NavParams, law=pd_law, plan=plan_one
) -> Act:
    """The planner as a policy function ``act(obs, carry, keys, deterministic)``.

    Deterministic (keys are ignored); log-probability and value are 0. A robot whose
    ``carry.start`` is set starts from an empty map at the robot's speed limit. ``law``
    turns the heading to the path into (forward, turn) commands (signature of
    :func:`pd_law`; :mod:`.discrete` has the LoCoBot baseline's turn-then-go law).
    ``plan`` picks the point to steer at from the map (signature of :func:`plan_one`;
    :mod:`.costmap` has the seed's greedy descent of a cost map).
    """
    del params  # it senses; it reads nothing of the scene
    limits = env.limits
    # A robot with no sideways motion (a differential drive) has a zero vy limit.
    scale = jnp.where(limits > 0, limits, 1.0)
    dt = env.config.control_dt
    fresh = initial_carry(env, config, 1).core

    def act(obs: NavObs, carry: PolicyCarry, keys, deterministic: bool = False):
        del keys, deterministic
        memory: VisualMemory = carry.core
        start = carry.start
        pose = obs.privileged.pose
        log_odds = jnp.where(start[:, None, None], fresh.log_odds, memory.log_odds)
        prev_pose = jnp.where(start[:, None], pose, memory.prev_pose)
        prev_twist = obs.prev_action * limits  # what it commanded (zeros after a reset)
        speed_limit = jnp.where(start, fresh.speed_limit, memory.speed_limit)
        # Moved less than a fifth of what was commanded, on both distance and yaw?
        moved = jnp.linalg.norm(pose[:, :2] - prev_pose[:, :2], axis=-1)
        turned = jnp.abs(heading_law.wrap_angle(pose[:, 2] - prev_pose[:, 2]))
        asked = jnp.linalg.norm(prev_twist[:, :2], axis=-1) * dt
        asked_turn = jnp.abs(prev_twist[:, 2]) * dt
        blocked = (
            (asked + asked_turn > 1e-3) & (moved <= 0.2 * asked) & (turned <= 0.2 * asked_turn)
        )
        stuck = jnp.where(blocked & ~start, memory.stuck + 1, 0)
        turn_sign = jnp.where(start, 0.0, memory.turn_sign)
        log_odds, target, go = jax.vmap(functools.partial(plan, env, config))(
            log_odds, obs.depth, obs.goal, pose
        )
        delta = target - pose[:, :2]
        target_heading = jnp.arctan2(delta[:, 1], delta[:, 0])
        error = heading_law.wrap_angle(target_heading - pose[:, 2])
        yaw_rate = heading_law.wrap_angle(pose[:, 2] - prev_pose[:, 2]) / dt
        forward, turn = law(
            env,
            config,
            error,
            target_heading,
            pose,
            yaw_rate,
            jnp.minimum(speed_limit, limits[0]),
        )
        forward = go * forward
        twist = jnp.stack([forward, jnp.zeros_like(forward), turn], -1)
        if config.footprint_check:
            twist, turn_sign = jax.vmap(functools.partial(safe_twist, env, config))(
                log_odds, pose, forward, turn, stuck, turn_sign
            )
        action = jnp.clip(twist / scale, -1.0, 1.0)
        step = PolicyStep.scripted(action)
        memory = VisualMemory(
            log_odds=log_odds,
            prev_pose=pose,
            stuck=stuck,
            turn_sign=turn_sign,
            speed_limit=speed_limit,
        )
        return PolicyCarry(core=memory, start=jnp.zeros_like(start)), step

    return act


def make_planner(
    env: PointNav, params: NavParams, config: VisualPlannerConfig = VisualPlannerConfig()
) -> Agent:
    """The visual planner for the planner registry (it has no arrays of its own)."""
    del params
    return Agent(
        params=(),
        make_policy=lambda env_params, _: make_policy(env, config, env_params),
        initial_carry=functools.partial(initial_carry, env, config),
    )
