"""The MJX backend: MotionBackend shapes under jit + vmap, walls, turned boxes and
cylinders, NaN handling, hooks."""

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from legnav_jax import robot_model
from legnav_jax.control import mpc, registry, rma
from legnav_jax.envs import dynamic, mjx_robot, slots
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs.types import Motion
from legnav_jax.scenes.types import PAD_BOX, WALL_HEIGHT, as_rows, cylinder, turned_box

ROBOT = "spot"
NUM_BOXES = 48
WALL_X = 1.2  # m, near face of the wall in front of env 0
HALF_HEIGHT = WALL_HEIGHT / 2
SPOT_FRONT = 0.425  # m, trunk colliders' reach ahead of the trunk's centre
SPOT_HALF_WIDTH = 0.25  # m, half the footprint's width (legs included)


def _boxes(*real):
    """[NUM_BOXES, 6] rows: ``real`` ([4] or [6] each) first, then padding."""
    boxes = np.tile(PAD_BOX, (NUM_BOXES, 1))
    for i, b in enumerate(real):
        boxes[i] = as_rows(np.asarray(b, np.float32))
    return jnp.asarray(boxes)


class Spot(NamedTuple):
    """The module's compiled backend: jitted, vmapped init and move (batch of two), and
    the state ``init`` gave env 0 facing a wall and env 1 in the open."""

    backend: dynamic.DynamicBackend
    params: Any
    init: Any
    move: Any
    state: Any
    keys: jax.Array


@pytest.fixture(scope="module")
def spot():
    backend = dynamic.make(ROBOT, "raibert")
    params = backend.default_params()
    init = jax.jit(jax.vmap(backend.init, (None, 0, 0, 0)))
    move = jax.jit(jax.vmap(backend.move, (None, 0, 0, 0)))
    boxes = jnp.stack([_boxes((WALL_X, -2.0, WALL_X + 0.2, 2.0)), _boxes()])
    keys = jax.random.split(jax.random.key(0), 2)
    state = init(params, keys, boxes, jnp.zeros((2, 3)))
    return Spot(backend, params, init, move, state, keys)


def test_ramp_command_limits_the_change_per_axis():
    v = dynamic.ramp_command(
        jnp.array([0.5, 0.0, 0.1]), jnp.array([-0.5, 0.02, 0.1]), jnp.array([0.04, 0.04, 0.06])
    )
    np.testing.assert_allclose(v, [0.46, 0.02, 0.1], atol=1e-7)
    # Ticks of 0.02 s at 1 m/s^2: a full reversal of Spot's 0.5 m/s takes 50 ticks (1 s).
    step = jax.jit(
        lambda v, _: (dynamic.ramp_command(v, -0.5 * jnp.ones(3), 0.02 * jnp.ones(3)), v)
    )
    _, path = jax.lax.scan(step, 0.5 * jnp.ones(3), None, length=51)
    assert np.all(np.diff(np.asarray(path[:, 0])) <= 0.0)
    assert float(path[49, 0]) > -0.5 + 1e-3 and float(path[50, 0]) == pytest.approx(-0.5)


def test_nearest_walls_clips_sorts_and_parks():
    # [N, 4] axis-aligned boxes, as scenes had them.
    boxes = _boxes((3.0, -1.0, 3.2, 1.0), (0.5, -10.0, 0.7, 10.0), (20.0, 0.0, 21.0, 1.0))[:, :4]
    walls = slots.nearest_walls(boxes, jnp.zeros(2), window=1.5, num_slots=4)
    # Only the long wall at x in [0.5, 0.7] reaches into the +-1.5 m window: clipped to y
    # in [-1.5, 1.5], it is a 0.2 x 3 m box centred at (0.6, 0).
    np.testing.assert_allclose(walls.pos[0], [0.6, 0.0, HALF_HEIGHT], atol=1e-6)
    np.testing.assert_allclose(walls.size[0], [0.1, 1.5, HALF_HEIGHT], atol=1e-6)
    np.testing.assert_array_equal(walls.quat, np.tile([1.0, 0.0, 0.0, 0.0], (4, 1)))
    np.testing.assert_allclose(walls.rbound[0], np.linalg.norm([0.1, 1.5, HALF_HEIGHT]))
    assert np.all(np.asarray(walls.pos[1:, :2]) >= robot_model.PARK_DISTANCE)


def _old_nearest_walls(boxes, centre, window, num_slots):
    """The wall slots' placement before obstacles had a yaw (the reference)."""
    lo = jnp.maximum(boxes[:, :2], centre - window)
    hi = jnp.minimum(boxes[:, 2:4], centre + window)
    inside = jnp.all(hi > lo, axis=-1)
    gap = jnp.maximum(jnp.maximum(lo - centre, centre - hi), 0.0)
    dist = jnp.where(inside, jnp.linalg.norm(gap, axis=-1), jnp.inf)
    neg_dist, idx = jax.lax.top_k(-dist, num_slots)
    return 0.5 * (lo[idx] + hi[idx]), 0.5 * (hi[idx] - lo[idx]), jnp.isfinite(neg_dist)


def test_boxes_of_yaw_zero_are_placed_exactly_as_before():
    rng = np.random.default_rng(0)
    lo = rng.uniform(-3.0, 3.0, (40, 2))
    boxes = np.concatenate([lo, lo + rng.uniform(0.05, 2.0, (40, 2))], -1).astype(np.float32)
    centre = jnp.asarray([0.3, -0.2])
    pos, size, used = _old_nearest_walls(jnp.asarray(boxes), centre, 1.5, 4)
    assert np.asarray(used).all()
    for rows in (boxes, as_rows(boxes)):  # [N, 4] and [N, 6] alike
        walls = jax.jit(slots.nearest_walls, static_argnums=(2, 3))(
            jnp.asarray(rows), centre, 1.5, 4
        )
        np.testing.assert_array_equal(walls.pos[:, :2], pos)
        np.testing.assert_array_equal(walls.size[:, :2], size)


def test_a_turned_box_is_clipped_in_its_own_frame():
    # A 6 m wall, 0.2 m thick, along the diagonal y = x through the robot at the origin:
    # centred at (1, 1), turned by 45 deg. Along the wall the robot is at -sqrt(2) from its
    # centre, so the +-1.5 m window keeps [-sqrt(2) - 1.5, -sqrt(2) + 1.5]: 3 m centred at
    # the robot; across it the whole 0.2 m lies in the window.
    diagonal = turned_box(1.0, 1.0, 3.0, 0.1, np.pi / 4)
    rows = _boxes(diagonal, cylinder(0.5, 0.0, 0.2))
    walls = slots.nearest_walls(rows, jnp.zeros(2), window=1.5, num_slots=4)
    np.testing.assert_allclose(walls.pos[0], [0.0, 0.0, HALF_HEIGHT], atol=1e-6)
    np.testing.assert_allclose(walls.size[0], [1.5, 0.1, HALF_HEIGHT], atol=1e-6)
    turn = [np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8)]  # 45 deg about z
    np.testing.assert_allclose(walls.quat[0], turn, atol=1e-7)
    # The cylinder in reach is no box: the other slots stay parked.
    assert np.all(np.asarray(walls.pos[1:, :2]) >= robot_model.PARK_DISTANCE)


def test_cylinders_go_whole_into_the_pillar_slots_nearest_first():
    rows = _boxes(
        cylinder(0.8, -0.4, 0.15),  # 0.894 m away: gap 0.744 m
        cylinder(-0.3, 0.4, 0.1),  # 0.5 m away: gap 0.4 m
        cylinder(1.6, 1.0, 0.05),  # its disc ends at x = 1.55, out of the window
        cylinder(1.6, 0.0, 0.15),  # its disc reaches x = 1.45, in the window: gap 1.45 m
        turned_box(0.5, 0.0, 0.3, 0.1, 0.3),  # a box: no pillar
    )
    pillars = slots.nearest_pillars(rows, jnp.zeros(2), window=1.5, num_slots=4)
    np.testing.assert_allclose(
        pillars.pos[:3],
        [[-0.3, 0.4, HALF_HEIGHT], [0.8, -0.4, HALF_HEIGHT], [1.6, 0.0, HALF_HEIGHT]],
        atol=1e-6,
    )
    # Capsules of the cylinders' radii whose segments run from z = 0 to WALL_HEIGHT.
    np.testing.assert_allclose(
        pillars.size[:3],
        [[0.1, HALF_HEIGHT, 0.0], [0.15, HALF_HEIGHT, 0.0], [0.15, HALF_HEIGHT, 0.0]],
        atol=1e-6,
    )
    np.testing.assert_allclose(pillars.rbound[:3], np.array([0.1, 0.15, 0.15]) + HALF_HEIGHT)
    np.testing.assert_array_equal(pillars.quat, np.tile([1.0, 0.0, 0.0, 0.0], (4, 1)))
    parked = robot_model.parked_xy(4, row=1)[3]
    np.testing.assert_array_equal(pillars.pos[3, :2], parked)
    assert parked[1] >= robot_model.PARK_DISTANCE


@pytest.mark.slow
def test_motion_backend_shapes_under_jit_and_vmap(spot):
    backend, params, move, state, keys = spot.backend, spot.params, spot.move, spot.state, spot.keys
    before = jax.tree_util.tree_map(np.array, state)
    v = jnp.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.2]])
    new_state, motion = move(params, state, v, keys)
    assert isinstance(motion, Motion)
    assert motion.pose.shape == (2, 3) and motion.pose.dtype == jnp.float32
    for flag in (motion.collided, motion.fell, motion.invalid):
        assert flag.shape == (2,) and flag.dtype == jnp.bool_
    np.testing.assert_allclose(jax.vmap(backend.pose)(new_state), motion.pose, atol=1e-6)
    # 1 s at the default rate limit reaches these commands; the state carries them on.
    np.testing.assert_allclose(new_state.command, v, atol=1e-6)
    assert jax.tree_util.tree_structure(new_state) == jax.tree_util.tree_structure(state)
    # The input state is untouched (pure function).
    jax.tree_util.tree_map(np.testing.assert_array_equal, before, jax.device_get(state))
    assert backend.physics_steps_per_move == 250


@pytest.mark.slow
def test_wall_stops_the_robot_and_counts_a_collision(spot):
    params, move, state, keys = spot.params, spot.move, spot.state, spot.keys
    v = jnp.array([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    collided, fell = np.zeros(2, bool), np.zeros(2, bool)
    for _ in range(4):
        state, motion = move(params, state, v, keys)
        collided |= np.asarray(motion.collided)
        fell |= np.asarray(motion.fell)
    x = np.asarray(motion.pose[:, 0])
    # Free robot walks about 2 m; the blocked one stops with its trunk (0.425 m ahead of
    # its centre) at the wall.
    assert x[1] > 1.5 and not collided[1]
    assert x[0] < WALL_X - 0.3, f"went through the wall: x = {x[0]:.2f}"
    assert collided[0]
    assert not fell.any(), "pushing into a wall at full speed must not tip the robot over"
    assert not np.asarray(motion.invalid).any()


@pytest.mark.slow
def test_nan_state_ends_invalid_with_finite_pose_and_state(spot):
    params, move, state, keys = spot.params, spot.move, spot.state, spot.keys
    v = jnp.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
    data = state.data
    bad = state.replace(data=data.replace(qvel=data.qvel.at[0].set(jnp.nan)))
    clean_state, clean = move(params, state, v, keys)
    new_state, motion = move(params, bad, v, keys)
    assert bool(motion.invalid[0]) and not bool(motion.invalid[1])
    assert not bool(motion.fell[0]) and not bool(motion.collided[0])
    np.testing.assert_array_equal(np.asarray(motion.pose[0]), np.asarray(state.last_pose[0]))
    assert not np.asarray(new_state.command[0]).any(), "a restarted robot starts from rest"
    for leaf in jax.tree_util.tree_leaves(new_state):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert np.all(np.isfinite(np.asarray(leaf)))
    # The neighbour is unaffected.
    np.testing.assert_array_equal(np.asarray(motion.pose[1]), np.asarray(clean.pose[1]))
    # The restarted robot walks on from its last pose like a fresh one.
    _, after = move(params, new_state, v, keys)
    assert not bool(after.invalid[0]) and not bool(after.fell[0])
    np.testing.assert_allclose(np.asarray(after.pose[0]), np.asarray(clean.pose[0]), atol=0.05)


def _walk(spot, scenes, steps=4):
    """Both robots walk ahead at full speed (0.5 m/s) for ``steps`` s from the origin in
    their scenes ([2, N, 6]): (init state, poses after each step [steps, 2, 3], [2]
    collided, [2] fell)."""
    state = spot.init(spot.params, spot.keys, scenes, jnp.zeros((2, 3)))
    start = state
    v = jnp.array([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    poses, collided, fell = [], np.zeros(2, bool), np.zeros(2, bool)
    for _ in range(steps):
        state, motion = spot.move(spot.params, state, v, spot.keys)
        poses.append(np.asarray(motion.pose))
        collided |= np.asarray(motion.collided)
        fell |= np.asarray(motion.fell)
    assert not np.asarray(motion.invalid).any()
    return start, np.stack(poses), collided, fell


@pytest.mark.slow
def test_a_cylinder_in_the_way_is_hit_and_one_beside_is_not(spot):
    ahead = cylinder(1.5, 0.0, 0.15)
    # Beside the path: its disc starts 0.2 m clear of the footprint's side.
    side = SPOT_HALF_WIDTH + 0.2 + 0.15
    beside = cylinder(1.5, side, 0.15)
    start, poses, collided, fell = _walk(spot, jnp.stack([_boxes(ahead), _boxes(beside)]))
    pillar = spot.backend.robot.pillar_ids[0]
    expected = [[1.5, 0.0, HALF_HEIGHT], [1.5, side, HALF_HEIGHT]]
    np.testing.assert_allclose(start.data.geom_xpos[:, pillar], expected, atol=1e-6)
    assert collided[0]
    # Hit slightly off centre, the robot slides round the cylinder, whose axis stays
    # outside the trunk (0.12 m to the trunk's side, 0.425 m ahead of its centre).
    assert np.linalg.norm(poses[:, 0, :2] - [1.5, 0.0], axis=-1).min() > 0.15 + 0.09
    assert not collided[1] and poses[-1, 1, 0] > 1.5, "the robot beside it must walk past it"
    assert not fell.any()


@pytest.mark.slow
def test_a_turned_box_is_hit_where_it_stands_not_where_its_bounding_box_reaches(spot):
    """A 2 m plank, 0.1 m thick, turned by -45 deg: across the path it stops the robot
    (unturned it would lie beside the path); ahead and to the left, the robot walks into
    its axis-aligned bounding box but never near the plank itself."""
    yaw = -np.pi / 4
    # Across: centred at (1.5, 0.45), on the line x + y = 1.95, which crosses the path's
    # width (|y| < 0.25) at x in [1.7, 1.95]; unturned it would span y in [0.4, 0.5].
    across = turned_box(1.5, 0.45, 1.0, 0.05, yaw)
    # Beyond: its bounding box, of half-side 1.0 cos 45 + 0.05 sin 45, starts at (2.15,
    # -0.1); the plank's line x + y = 3.53 lies 1.05 m from that corner, and 0.75 m from the
    # robot's front-left corner after 4 s (about (2.4, 0.1)).
    half = np.cos(np.pi / 4) + 0.05 * np.sin(np.pi / 4)
    beyond = turned_box(2.15 + half, -0.1 + half, 1.0, 0.05, yaw)
    start, poses, collided, fell = _walk(spot, jnp.stack([_boxes(across), _boxes(beyond)]))
    wall = spot.backend.robot.wall_ids[0]
    turn = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    np.testing.assert_allclose(start.data.geom_xmat[0, wall, :2, :2], turn, atol=1e-6)
    assert collided[0]
    # Deflected along the plank, the trunk's centre stays on the near side of it, at
    # least the trunk's half-width (0.12 m) away.
    assert ((1.95 - poses[:, 0, :2].sum(-1)) / np.sqrt(2) > 0.12).all(), "walked through it"
    # The robot beside the path (|y| < 0.25 m overlaps the box's y from -0.1) reaches into
    # the bounding box's x from 2.15 m, untouched.
    assert not collided[1], "touched the plank's bounding box"
    assert poses[-1, 1, 0] + SPOT_FRONT > 2.15 + 0.1, "the robot must enter the bounding box"
    assert not fell.any()


def _factors(**changes):
    return factors_lib.nominal_factors().replace(
        **{k: jnp.asarray(v, jnp.float32) for k, v in changes.items()}
    )


def test_friction_and_payload_factors_reach_the_model(spot):
    backend, params = spot.backend, spot.params
    boxes, sim = _boxes(), backend.robot
    base = backend._model(params, _factors(), boxes, jnp.zeros(2))
    tuned = backend._model(params, _factors(friction=0.5, payload=3.0), boxes, jnp.zeros(2))
    ids = sim.friction_ids
    np.testing.assert_allclose(tuned.geom_friction[ids, 0], 0.5 * base.geom_friction[ids, 0])
    trunk = sim.trunk_id
    np.testing.assert_allclose(tuned.body_mass[trunk], base.body_mass[trunk] + 3.0, rtol=1e-6)
    # The params' model itself never changes.
    np.testing.assert_array_equal(
        params.physics.model.body_mass, backend.default_params().physics.model.body_mass
    )


def test_without_walls_the_factors_still_apply_and_wall_slots_stay_put():
    backend = dynamic.make("a1", "raibert", dynamic.DynamicConfig(walls=False))
    params = backend.default_params()
    factors = _factors(friction=0.5, payload=3.0)
    model = backend._model(params, factors, _boxes((0.2, -1.0, 0.4, 1.0)), jnp.zeros(2))
    m, sim = backend.mj_model, backend.robot
    ids, trunk, walls = sim.friction_ids, sim.trunk_id, sim.wall_ids
    np.testing.assert_allclose(
        model.geom_friction[ids, 0], 0.5 * m.geom_friction[ids, 0], rtol=1e-6
    )
    np.testing.assert_allclose(model.body_mass[trunk], m.body_mass[trunk] + 3.0, rtol=1e-6)
    # No slot is moved onto the box in reach: they collide with nothing anyway.
    np.testing.assert_allclose(model.geom_pos[walls], m.geom_pos[walls])
    np.testing.assert_allclose(model.geom_size[walls], m.geom_size[walls])
    assert not (m.geom_contype[sim.pillar_ids] | m.geom_conaffinity[sim.pillar_ids]).any()


def test_the_model_carries_turned_boxes_and_cylinders_from_six_or_four_columns(spot):
    backend, params = spot.backend, spot.params
    wall, pillar = backend.robot.wall_ids[0], backend.robot.pillar_ids[0]
    rows = _boxes(turned_box(0.6, 0.2, 0.3, 0.1, 0.5), cylinder(-0.5, 0.3, 0.12))
    model = backend._model(params, _factors(), rows, jnp.zeros(2))
    np.testing.assert_allclose(model.geom_pos[wall], [0.6, 0.2, HALF_HEIGHT], atol=1e-6)
    np.testing.assert_allclose(model.geom_quat[wall], [np.cos(0.25), 0, 0, np.sin(0.25)], atol=1e-7)
    np.testing.assert_allclose(model.geom_size[wall], [0.3, 0.1, HALF_HEIGHT], atol=1e-6)
    np.testing.assert_allclose(model.geom_pos[pillar], [-0.5, 0.3, HALF_HEIGHT], atol=1e-6)
    np.testing.assert_allclose(model.geom_quat[pillar], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(model.geom_size[pillar], [0.12, HALF_HEIGHT, 0.0], atol=1e-6)
    assert backend.mj_model.geom_type[pillar] == mujoco.mjtGeom.mjGEOM_CAPSULE
    # Axis-aligned [N, 4] boxes are rows of yaw 0 and kind box.
    four = _boxes((0.5, -1.0, 0.7, 1.0))
    mjx_robot.check_boxes(four[:, :4])
    narrow = backend._model(params, _factors(), four[:, :4], jnp.zeros(2))
    wide = backend._model(params, _factors(), four, jnp.zeros(2))
    for field in ("geom_pos", "geom_quat", "geom_size", "geom_rbound"):
        np.testing.assert_array_equal(getattr(narrow, field), getattr(wide, field))
    np.testing.assert_allclose(narrow.geom_pos[wall], [0.6, 0.0, HALF_HEIGHT], atol=1e-6)


def test_bad_inputs_raise():
    backend = dynamic.make(ROBOT, "raibert")
    params = backend.default_params()
    with pytest.raises(ValueError, match=r"boxes must be \[N, 6\] rows .* or \[N, 4\]"):
        backend.init(params, jax.random.key(0), jnp.zeros((48, 3)), jnp.zeros(3))
    with pytest.raises(ValueError, match="unknown robot"):
        dynamic.make("nope")
    with pytest.raises(ValueError, match="whole number of controller ticks"):
        dynamic.make(ROBOT, "raibert", dynamic.DynamicConfig(nav_dt=1.001))
    # A controller that reads foot contacts where the simulated model has other sensors.
    misread = dataclasses.replace(mpc.make(ROBOT), foot_sensors=(0, 1, 2, 3))
    with pytest.raises(ValueError, match=r"reads the foot contacts at sensordata \(0, 1, 2, 3\)"):
        dynamic.make(ROBOT, misread)


@pytest.mark.slow
def test_oracle_reaches_an_easy_goal_in_the_dynamic_backend():
    from legnav_jax.planners.oracle import oracle_action
    from legnav_jax.tasks.pointnav import PointNavConfig, make_env

    config = PointNavConfig(robot=ROBOT, sim="dynamic", split="val", num_scenes=1)
    env, params = make_env(config)
    assert isinstance(env.backend, dynamic.DynamicBackend)
    # The easiest episode of the scene: shortest geodesic start distance.
    episode = int(np.argmin(np.asarray(params.episodes.start_geodesic)))
    start_distance = float(params.episodes.start_geodesic[episode])
    state = jax.jit(env.reset_to)(params, jax.random.key(0), jnp.int32(episode))

    @jax.jit
    def step(state):
        return env.step(params, state, oracle_action(env, params, state.obs))

    # Spot covers at most 0.5 m per 1 s step; allow detours and turning.
    for _ in range(int(3 * start_distance / 0.5) + 10):
        state = step(state)
        assert np.isfinite(float(state.reward))
        if bool(state.done):
            break
    metrics = state.metrics
    assert bool(state.done) and float(metrics.success) == 1.0, (
        f"oracle failed in MJX: distance left {float(metrics.distance_to_goal):.2f} m of "
        f"{start_distance:.2f} m, fell={float(metrics.fell)}"
    )


@pytest.mark.parametrize("walls", [True, False])
def test_walls_option_decides_whether_wall_slots_collide(walls):
    backend = dynamic.make("a1", "raibert", dynamic.DynamicConfig(walls=walls))
    m = backend.mj_model
    slot = int(backend.robot.wall_ids[0])
    # Wall slot 0 as a box right in front of the standing trunk, overlapping it.
    m.geom_pos[slot] = (0.3, 0.0, 0.3)
    m.geom_size[slot] = (0.1, 0.5, 0.3)
    m.geom_rbound[slot] = np.linalg.norm(m.geom_size[slot])
    m.geom_aabb[slot] = (0.0, 0.0, 0.0, *m.geom_size[slot])
    d = mujoco.MjData(m)
    d.qpos[:] = backend.robot.standing_qpos
    mujoco.mj_forward(m, d)
    touching = [c for c in d.contact[: d.ncon] if slot in c.geom]
    assert bool(touching) == walls
    # Pillar slot 0 (its parked radius, 0.1 m) as a cylinder through the trunk's rear end
    # (the trunk's capsules reach x = -0.1335): it touches only with walls.
    # C MuJoCo's midphase keeps the world body's bounding-volume tree of compile time,
    # which knows the slot parked (MJX has no midphase).
    pillar = int(backend.robot.pillar_ids[0])
    m.geom_pos[pillar] = (-0.15, 0.0, HALF_HEIGHT)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE
    mujoco.mj_forward(m, d)
    assert any(pillar in c.geom for c in d.contact[: d.ncon]) == walls
    assert backend.config.walls == walls and len(backend.robot.wall_ids) == len(
        dynamic.make("a1", "raibert").robot.wall_ids
    )


def test_terrain_factor_scales_the_height_field():
    config = dynamic.DynamicConfig(terrain_cells=8, terrain_size=4.0, terrain_max_height=0.05)
    backend = dynamic.make("a1", "raibert", config)
    assert backend.mj_model.nhfield == 1
    np.testing.assert_allclose(backend.mj_model.hfield_size[0][:3], [2.0, 2.0, 0.05])
    params = backend.default_params()
    pattern = np.asarray(params.physics.terrain)
    assert pattern.shape == (8, 8) and 0.0 <= pattern.min() < pattern.max() <= 1.0
    # A terrain scale of 0.02 m on a field whose unit is 0.05 m: data = pattern x 0.4.
    model = backend._model(params, _factors(terrain_scale=0.02), _boxes(), jnp.zeros(2))
    np.testing.assert_allclose(np.asarray(model.hfield_data), 0.4 * pattern.reshape(-1), rtol=1e-6)
    flat = backend._model(params, _factors(), _boxes(), jnp.zeros(2))
    assert not np.asarray(flat.hfield_data).any()
    with pytest.raises(ValueError, match="terrain_cells >= 2"):
        dynamic.make("a1", "raibert", dynamic.DynamicConfig(terrain_cells=1))
    with pytest.raises(ValueError, match="needs a height-field floor"):
        dynamic.make("a1", "raibert").default_params("seed")


def test_fine_physics_halves_the_step_and_triples_the_solver_at_the_controllers_rate():
    from legnav_jax import robots
    from legnav_jax.envs import physics
    from legnav_jax.tasks.pointnav import PointNavConfig

    spot = robots.load(ROBOT)
    base, _ = dynamic.make_backend(spot, PointNavConfig(sim="dynamic"))
    fine, params = dynamic.make_backend(spot, PointNavConfig(sim="dynamic", physics="mjx_fine"))
    assert fine.robot.physics_dt == pytest.approx(0.5 * base.robot.physics_dt)
    assert fine.substeps == 2 * base.substeps and fine.ticks == base.ticks
    assert fine.controller.control_dt == base.controller.control_dt
    opt = fine.robot.mj_model.opt
    assert (opt.iterations, opt.ls_iterations) == (12, 18)
    assert base.robot.mj_model.opt.iterations == 4
    assert float(params.physics.model.opt.timestep) == pytest.approx(fine.robot.physics_dt)
    with pytest.raises(ValueError, match="unknown physics 'bullet'.*mjx, mjx_fine"):
        dynamic.make_backend(spot, PointNavConfig(sim="dynamic", physics="bullet"))
    with pytest.raises(ValueError, match="timestep_scale must be > 0"):
        physics.PhysicsVariant(timestep_scale=0.0)


def _only_resume_fields(data):
    """``data`` with every field but :data:`mjx_robot.RESUME_FIELDS` zeroed (what an
    evaluation's saved progress restores)."""
    kept = {f: getattr(data, f) for f in mjx_robot.RESUME_FIELDS if hasattr(data, f)}
    return jax.tree_util.tree_map(jnp.zeros_like, data).replace(**kept)


@pytest.mark.slow
@pytest.mark.parametrize("name", registry.names())
def test_a_state_restored_from_its_resume_fields_moves_bit_for_bit_as_the_original(
    name, rma_weights_file
):
    """Every registered controller: a move from a state whose Data keeps only the resume
    fields (the rest zero) ends exactly where the move from the full state does, so no
    controller reads an output of the last physics step that a saved progress drops."""
    controller = rma.make("a1", rma_weights_file) if name == "rma" else name
    backend = dynamic.make("a1", controller, dynamic.DynamicConfig(nav_dt=0.2))
    params = backend.default_params()
    move = jax.jit(backend.move)
    key = jax.random.key(3)
    state = jax.jit(backend.init)(params, key, _boxes((0.9, -1.0, 1.1, 1.0)), jnp.zeros(3))
    state, _ = move(params, state, jnp.array([0.4, 0.0, 0.3]), key)  # walking, near a wall
    restored = state.replace(data=_only_resume_fields(state.data))
    assert not np.any(np.asarray(restored.data.xpos))  # the zeroed fields are really gone
    v = jnp.array([0.5, 0.1, -0.2])
    full, full_motion = move(params, state, v, key)
    again, again_motion = move(params, restored, v, key)
    jax.tree_util.tree_map(np.testing.assert_array_equal, full_motion, again_motion)
    for field in mjx_robot.RESUME_FIELDS:
        if hasattr(full.data, field):
            jax.tree_util.tree_map(
                np.testing.assert_array_equal, getattr(full.data, field), getattr(again.data, field)
            )
    jax.tree_util.tree_map(np.testing.assert_array_equal, full.controller, again.controller)
