"""The visual planner: its map from depth, its shortest paths, its heading law, and the
whole planner walking an A1 through a doorway in the kinematic backend."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.agents import acting
from legnav_jax.planners import discrete, heading, mapping, registry, visual, wavefront
from legnav_jax.scenes import dataset, geodesic
from legnav_jax.scenes.geometry import render_depth
from legnav_jax.scenes.layout import Layout
from legnav_jax.tasks.pointnav import PointNavConfig, make_env

CONFIG = mapping.MapConfig()
RES = CONFIG.resolution


def _cells(config=CONFIG):
    x = (np.arange(config.shape[1]) + 0.5) * config.resolution
    y = (np.arange(config.shape[0]) + 0.5) * config.resolution
    return np.meshgrid(x, y)


def test_map_marks_a_box_seen_in_a_rendered_depth_image():
    camera = robots.load("a1").camera
    # 0.6 m deep, 1 m wide, 1.6 m from A1's camera: near enough that the image's 32
    # columns fall less than a cell apart on its face (at 70 degrees, 2.3 m is the limit).
    box = np.array([[3.0, 2.5, 3.6, 3.5]], np.float32)
    pose = jnp.array([1.0, 3.0, 0.0])  # facing +x, box straight ahead
    depth = render_depth(jnp.asarray(box), pose, camera, 32, 24)
    log_odds = mapping.observe(mapping.empty_map(CONFIG), depth, pose, camera, CONFIG)
    occ = np.asarray(mapping.occupied(log_odds))
    x, y = _cells()
    cam_x = 1.0 + camera.forward
    # The visible face (x = 4.0) is marked in every row it spans within the view...
    face = (np.abs(x - 3.05) < 0.06) & (y > 2.6) & (y < 3.4)
    assert occ[face].all()
    # ... and nothing else is: no cell outside the box's first cell column.
    in_box = (x > 2.9) & (x < 3.2) & (y > 2.4) & (y < 3.6)
    assert not occ[~in_box].any()
    # The floor between camera and box is free; behind the box is still unknown.
    lo = np.asarray(log_odds)
    between = (x > cam_x + 0.9) & (x < 2.8) & (np.abs(y - 3.0) < 0.3)
    assert (lo[between] < 0).all()
    behind = (x > 3.7) & (x < 5.0) & (np.abs(y - 3.0) < 0.3)
    assert (lo[behind] == 0).all()


def test_map_closes_the_gaps_between_columns_on_a_far_wall():
    camera = robots.load("a1").camera
    wall = np.array([[5.0, 1.5, 5.2, 4.5]], np.float32)  # 3.75 m from the camera
    pose = jnp.array([1.0, 3.0, 0.0])
    depth = render_depth(jnp.asarray(wall), pose, camera, 32, 24)
    x, y = _cells()
    face = (np.abs(x - 5.05) < 0.06) & (y > 2.0) & (y < 4.0)
    joined = mapping.observe(mapping.empty_map(CONFIG), depth, pose, camera, CONFIG)
    assert np.asarray(mapping.occupied(joined))[face].all()
    # Column by column only, the face has holes (columns 0.16 m apart there).
    apart = dataclasses.replace(CONFIG, join_gap=0.0)
    holes = mapping.observe(mapping.empty_map(apart), depth, pose, camera, apart)
    assert not np.asarray(mapping.occupied(holes))[face].all()
    # Two boxes 1 m apart stay apart: the gap between them is not joined.
    boxes = np.array([[5.0, 1.5, 5.2, 2.5], [5.0, 3.5, 5.2, 4.5]], np.float32)
    depth = render_depth(jnp.asarray(boxes), pose, camera, 32, 24)
    two = np.asarray(
        mapping.occupied(mapping.observe(mapping.empty_map(CONFIG), depth, pose, camera, CONFIG))
    )
    doorway = (x > 4.9) & (x < 5.3) & (y > 2.7) & (y < 3.3)
    assert not two[doorway].any()


def test_map_forgets_a_cell_seen_free_often_enough():
    camera = robots.load("a1").camera
    pose = jnp.array([1.0, 3.0, 0.0])
    cell = jnp.array([3.0, 3.0])
    marked = mapping.insert_box(mapping.empty_map(CONFIG), cell, 0.0, (0.05, 0.05), CONFIG)
    # An empty room: far-clip depth everywhere above the floor.
    depth = render_depth(jnp.zeros((1, 4)) + 1e4, pose, camera, 32, 24)
    i, j = int(3.0 / RES), int(3.0 / RES)
    assert mapping.occupied(marked)[i, j]
    lo = marked
    frames = 0
    while bool(mapping.occupied(lo)[i, j]):
        lo = mapping.observe(lo, depth, pose, camera, CONFIG)
        frames += 1
        assert frames < 50
    # The clamp (4.0) over the miss update (-0.4): ten frames, not one.
    assert frames == math.ceil(CONFIG.clamp / -CONFIG.miss_log_odds)


def test_cost_map_inflates_by_the_radius():
    lo = mapping.insert_box(
        mapping.empty_map(CONFIG), jnp.array([6.05, 6.05]), 0.0, (0.0, 0.0), CONFIG
    )
    cost = np.asarray(mapping.cost_map(lo, 0.3, CONFIG))
    x, y = _cells()
    d = np.hypot(x - 6.05, y - 6.05)
    assert np.isinf(cost[d < 0.01]).all()
    assert (cost[(d > 0.01) & (d <= 0.3)] == CONFIG.inflation_cost).all()
    band = (d > 0.3 + 1e-6) & (d <= 0.3 + CONFIG.clearance)
    assert (cost[band] == CONFIG.clearance_cost).all()
    assert (cost[d > 0.3 + CONFIG.clearance + 1e-6] == 1.0).all()


def test_distance_field_is_euclidean_in_open_space():
    cost = jnp.ones(CONFIG.shape)
    goal = jnp.array([10.0, 10.0])
    field, _ = wavefront.distance_field(cost, goal, RES)
    for p in [(1.0, 1.0), (1.0, 10.0), (4.0, 7.0), (10.0, 2.0)]:
        d = float(wavefront.bilinear(field, RES, jnp.array(p)))
        assert abs(d - math.dist(p, (10.0, 10.0))) < 0.01 * math.dist(p, (10.0, 10.0)) + RES


def _wall_with_gap():
    # A wall at x in [5.0, 5.2] from y = 0 up to y = 9; the way round is over its end.
    x, y = _cells()
    wall = (x > 5.0) & (x < 5.2) & (y < 9.0)
    return jnp.where(jnp.asarray(wall), jnp.inf, 1.0)


def _segment_distance(points, a, b):
    d = b - a
    t = np.clip(((points - a) @ d) / (d @ d), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def test_path_round_a_wall_follows_the_geodesic_within_a_cell():
    cost = _wall_with_gap()
    start, goal = np.array([2.0, 1.0]), np.array([8.0, 1.0])
    field, iterations = jax.jit(lambda c, g, s: wavefront.distance_field(c, g, RES, near=s[None]))(
        cost, jnp.asarray(goal), jnp.asarray(start)
    )
    path = np.asarray(wavefront.trace_path(field, RES, jnp.asarray(start), 400))
    # The shortest path: to the wall's top corners and down to the goal.
    corners = [np.array([5.0, 9.0]), np.array([5.2, 9.0])]
    polyline = [start, *corners, goal]
    deviation = np.min(
        [_segment_distance(path, polyline[k], polyline[k + 1]) for k in range(3)], axis=0
    )
    assert deviation.max() <= RES
    assert np.linalg.norm(path[-1] - goal) < RES
    # Its field at the start equals the geodesic, as the task's Dijkstra fields give it
    # (16 neighbours, <= 2.75 % long), within 2 %.
    exact = sum(np.linalg.norm(polyline[k + 1] - polyline[k]) for k in range(3))
    free = ~np.isinf(np.asarray(cost))
    dijkstra = geodesic.distance_field(free, goal, RES)
    i, j = int(start[1] / RES), int(start[0] / RES)
    ours = float(wavefront.bilinear(field, RES, jnp.asarray(start)))
    assert abs(ours - exact) < 0.02 * exact
    assert abs(float(dijkstra[i, j]) - exact) < 0.03 * exact
    # Near the goal, the loop stops once that point is final, long before the far side
    # of the wall converges, with the converged value there.
    near = jnp.array([7.0, 1.0])
    early, few = wavefront.distance_field(cost, jnp.asarray(goal), RES, near=near[None])
    converged, total = wavefront.distance_field(cost, jnp.asarray(goal), RES)
    assert int(few) < int(total) // 4
    assert abs(float(wavefront.bilinear(early, RES, near)) - 1.0) < 0.3 * RES
    assert float(wavefront.bilinear(converged, RES, near)) == pytest.approx(
        float(wavefront.bilinear(early, RES, near)), abs=1e-4
    )


def test_distance_field_does_not_leak_between_diagonal_cells():
    # A diagonal wall of single cells touching at their corners.
    rows, cols = 40, 40
    cost = np.ones((rows, cols), np.float32)
    for k in range(cols):
        cost[k, k] = np.inf
    goal = jnp.array([3.5, 0.5])  # below the diagonal (y < x)
    field, _ = wavefront.distance_field(jnp.asarray(cost), goal, RES)
    above = np.arange(rows)[:, None] > np.arange(cols)[None, :] + 1
    assert (np.asarray(field)[above] >= wavefront.FAR).all()


def test_heading_law_gains_and_clips():
    cfg = heading.HeadingConfig()
    # The PD law inside the limits: Kp * error + Kd * (0 - w).
    w = heading.turn_rate(jnp.float32(0.3), jnp.float32(0.1), jnp.float32(0.5), 0.5, 1.0, cfg)
    assert float(w) == pytest.approx(1.0 * 0.2 - 0.02 * 0.5)
    # The error wraps: from 3.0 to -3.0 rad is +0.28 rad, not -6 rad.
    w = heading.turn_rate(jnp.float32(-3.0), jnp.float32(3.0), 0.0, 0.5, 1.0, cfg)
    assert float(w) == pytest.approx(2 * math.pi - 6.0, abs=1e-5)
    # Clipped to the robot's limit.
    assert float(heading.turn_rate(2.0, 0.0, 0.0, 0.5, 0.6, cfg)) == pytest.approx(0.6)
    assert float(heading.turn_rate(-2.0, 0.0, 0.0, 0.5, 0.6, cfg)) == pytest.approx(-0.6)
    # Slower than 0.1 m/s: |w| >= 0.4, keeping its sign ...
    assert float(heading.turn_rate(0.05, 0.0, 0.0, 0.05, 1.0, cfg)) == pytest.approx(0.4)
    assert float(heading.turn_rate(-0.05, 0.0, 0.0, 0.0, 1.0, cfg)) == pytest.approx(-0.4)
    # ... but never above the robot's limit, and not when walking.
    assert float(heading.turn_rate(0.05, 0.0, 0.0, 0.05, 0.3, cfg)) == pytest.approx(0.3)
    assert float(heading.turn_rate(0.05, 0.0, 0.0, 0.2, 1.0, cfg)) == pytest.approx(0.05)
    # Forward speed: full when aligned, zero beyond 90 degrees.
    assert float(heading.forward_speed(0.0, 0.5)) == pytest.approx(0.5)
    assert float(heading.forward_speed(math.pi / 3, 0.5)) == pytest.approx(0.25)
    assert float(heading.forward_speed(2.0, 0.5)) == 0.0


def test_footprint_check_sees_an_occupied_cell_the_sweep_enters():
    lo = mapping.insert_box(
        mapping.empty_map(CONFIG), jnp.array([3.0, 3.0]), 0.0, (0.05, 0.05), CONFIG
    )
    outline = mapping.footprint_outline(0.6, 0.3, 0.5 * RES)
    clear = jnp.array([[2.0, 3.0, 0.0], [2.2, 3.0, 0.0]])
    assert not bool(mapping.footprint_hits(lo, clear, outline, CONFIG))
    # Driving over it (the cell inside the body at the end) still counts.
    over = jnp.array([[2.6, 3.0, 0.0], [2.75, 3.0, 0.0], [2.9, 3.0, 0.0], [3.0, 3.0, 0.0]])
    assert bool(mapping.footprint_hits(lo, over, outline, CONFIG))


# A 6 m x 4 m room split by a wall at x = 3 with a 1.2 m doorway at y in [2.6, 3.8].
ROOM = Layout(
    boxes=np.array(
        [
            [0, 0, 6, 0.1],
            [0, 3.9, 6, 4],
            [0, 0, 0.1, 4],
            [5.9, 0, 6, 4],
            [2.9, 0.1, 3.1, 2.6],
        ],
        np.float32,
    ),
    extent=(6.0, 4.0),
    seed=0,
)
GOAL = np.array([5.0, 1.0], np.float32)
STARTS = np.array([[1.0, 1.0, 0.0], [1.0, 1.5, np.pi / 2]], np.float32)


def _room_env(name):
    bank, episodes = dataset.hand_made_bank(ROOM, robots.load(name), STARTS, GOAL)
    config = PointNavConfig(robot=name, control_dt=visual.CONTROL_DT)
    return make_env(config, bank, episodes)


@pytest.fixture(scope="module")
def room_env():
    return _room_env("a1")


def test_visual_planner_walks_through_the_doorway(room_env):
    env, params = room_env
    assert registry.control_dt("visual") == visual.CONTROL_DT
    assert env.max_steps == round(env.robot.nav.max_steps / visual.CONTROL_DT)
    agent = registry.make("visual", env, params)

    @jax.jit
    def run(episodes):
        act = agent.make_policy(params, agent.params)
        carry = agent.initial_carry(episodes.shape[0])
        return acting.evaluate(env, params, act, carry, episodes, jax.random.key(0), True)

    metrics = run(jnp.arange(2, dtype=jnp.int32))
    # Both reach the goal round the wall it has never seen before starting; the one
    # that starts facing the wall beside it brushes it while turning (a forward camera
    # does not see the wall at its side): at most a fifth of its steps collide.
    np.testing.assert_array_equal(np.asarray(metrics.success), [1.0, 1.0])
    assert float(metrics.collisions[0]) == 0.0
    assert float(metrics.collisions[1]) <= 0.2 * float(metrics.episode_length[1])
    # Near the geodesic: the path is at most 25 % longer than the shortest.
    assert float(metrics.spl.min()) > 0.8


def test_discrete_law_turns_in_place_then_goes_straight(room_env):
    env, _ = room_env
    law = discrete.DiscreteLaw()
    error = jnp.array([0.5, -0.5, 0.05, 0.05])
    limit = jnp.array([1.0, 1.0, 1.0, 0.2])
    zeros = jnp.zeros(4)
    forward, turn = law(
        env, visual.VisualPlannerConfig(), error, zeros, jnp.zeros((4, 3)), zeros, limit
    )
    rate = min(law.turn_rate, env.robot.velocity_limits[2])
    np.testing.assert_allclose(forward, [0.0, 0.0, law.forward_speed, 0.2])
    np.testing.assert_allclose(turn, [rate, -rate, 0.0, 0.0], rtol=1e-6)


@pytest.fixture(scope="module")
def locobot_room_env():
    return _room_env("locobot")


@pytest.mark.parametrize("planner", ["visual", "discrete"])
def test_locobot_planners_drive_through_the_doorway_without_sideways_motion(
    locobot_room_env, planner
):
    env, params = locobot_room_env
    assert env.robot.velocity_limits[1] == 0.0  # a differential drive
    agent = registry.make(planner, env, params)
    episodes = jnp.arange(2, dtype=jnp.int32)

    @jax.jit
    def run(episodes):
        act = agent.make_policy(params, agent.params)
        carry = agent.initial_carry(episodes.shape[0])
        return acting.evaluate(env, params, act, carry, episodes, jax.random.key(0), True)

    metrics = run(episodes)
    np.testing.assert_array_equal(np.asarray(metrics.success), [1.0, 1.0])
    # The zero sideways limit leaves every action finite (no 0 / 0 in the scaling).
    assert np.isfinite(np.asarray(metrics.spl)).all() and float(metrics.spl.min()) > 0.6
