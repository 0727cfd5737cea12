"""Episodes: every Habitat filter holds, starts are collision-free, sampling is seeded."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.robots import Footprint
from legnav_jax.scenes import dataset, episodes, geodesic, grid
from legnav_jax.scenes.geometry import footprint_overlaps
from legnav_jax.scenes.types import UNREACHABLE

RES = grid.RESOLUTION


@pytest.fixture(scope="module")
def spot_episodes(generated_layouts, spot):
    lay = generated_layouts[0]
    return lay, episodes.sample_episodes(lay, spot, 3, 20, seed=(0, lay.seed))


def test_max_geodesic(spot, a1):
    # Spot: 0.5 * 150 steps * 0.5 m/s = 37.5 m, capped at 15 m; a tight step budget binds.
    assert episodes.max_geodesic(spot) == 15.0
    tight = episodes.EpisodeConfig(step_budget_fraction=0.1)
    assert episodes.max_geodesic(a1, tight) == pytest.approx(0.1 * 326 * 0.23)


def test_episodes_satisfy_filters(spot_episodes, spot):
    lay, eps = spot_episodes
    assert eps.goals.shape == (3, 2) and eps.fields.shape == (3, *grid.GRID_SHAPE)
    assert eps.start.shape == (60, 3) and eps.start_geodesic.shape == (60,)
    np.testing.assert_array_equal(eps.goal_index, np.repeat(np.arange(3), 20))
    d = eps.start_geodesic
    assert np.all(d >= 1.0) and np.all(d <= episodes.max_geodesic(spot))
    # The stored distance is the field's lookup at the start (what the env computes).
    fields = jnp.asarray(eps.fields[eps.goal_index])
    lookup = jax.jit(jax.vmap(geodesic.lookup, (0, None, 0)), static_argnums=1)
    looked = lookup(fields, RES, jnp.asarray(eps.start[:, :2]))
    np.testing.assert_allclose(d, looked, rtol=1e-6)
    # Goals are reachable and on the inflated free space; starts never overlap a box.
    free = grid.inflated_free(lay.boxes, lay.extent, spot.footprint.inscribed_radius)
    gi, gj = grid.point_to_cell(eps.goals).T
    assert free[gi, gj].all()
    overlap = jax.jit(jax.vmap(footprint_overlaps, (None, 0, None)), static_argnums=2)
    overlaps = overlap(jnp.asarray(lay.boxes), jnp.asarray(eps.start), spot.footprint)
    assert not np.any(overlaps)
    # ... nor does the footprint grown by the clearance (0.1 m on every side).
    m = episodes.EpisodeConfig().clearance
    grown = Footprint(spot.footprint.length + 2 * m, spot.footprint.width + 2 * m)
    assert not np.any(overlap(jnp.asarray(lay.boxes), jnp.asarray(eps.start), grown))
    euclid = np.linalg.norm(eps.start[:, :2] - eps.goals[eps.goal_index], axis=1)
    assert np.all(d >= euclid - 1e-4)  # a geodesic is never shorter than the straight line
    assert np.all(np.abs(eps.start[:, 2]) <= np.pi)
    assert np.std(eps.start[:, 2]) > 1.0  # yaw random, not fixed


def test_ratio_filter(generated_layouts, spot):
    lay = generated_layouts[1]
    strict = episodes.EpisodeConfig(ratio_reject_probability=1.0)
    lax_ = dataclasses.replace(strict, ratio_reject_probability=0.0)

    def ratios(config):
        e = episodes.sample_episodes(lay, spot, 2, 40, seed=5, config=config)
        return e.start_geodesic / np.linalg.norm(e.start[:, :2] - e.goals[e.goal_index], axis=1)

    assert np.all(ratios(strict) >= 1.1 - 1e-6)
    # Without the filter most starts in a room have a nearly straight path.
    assert np.mean(ratios(lax_) < 1.1) > 0.2


def test_deterministic_from_seed(generated_layouts, a1):
    lay = generated_layouts[2]
    a = episodes.sample_episodes(lay, a1, 2, 5, seed=3)
    b = episodes.sample_episodes(lay, a1, 2, 5, seed=3)
    c = episodes.sample_episodes(lay, a1, 2, 5, seed=4)
    for name in ("goals", "start", "start_geodesic"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.start, c.start)


def test_hand_made_room_and_bank(make_room, spot):
    rooms = [make_room(6.0, 5.0, seed=0), make_room(8.0, 4.0, inner=[(4.0, 0.1, 4.1, 2.5)], seed=1)]
    bank, eps = dataset.build_bank(rooms, spot, episodes_per_scene=6, seed=0, episodes_per_goal=3)
    assert bank.boxes.shape == (
        2,
        48,
        4,
    )  # axis-aligned boxes only: the fast path and bank.geodesic.shape == (4, *grid.GRID_SHAPE)
    np.testing.assert_array_equal(bank.field_scene, [0, 0, 1, 1])
    assert eps.num_episodes == 12 and eps.start.shape == (12, 3)
    np.testing.assert_array_equal(eps.scene, np.repeat([0, 1], 6))
    np.testing.assert_array_equal(bank.field_scene[eps.field], eps.scene)
    # Episodes sharing a field share the goal; the bank lookup reproduces start_geodesic.
    got = jax.jit(jax.vmap(geodesic.lookup_bank, (None, 0, 0)))(bank, eps.field, eps.start[:, :2])
    np.testing.assert_allclose(got, eps.start_geodesic, rtol=1e-6)
    assert np.all(np.asarray(eps.start_geodesic) < UNREACHABLE)
    for f in range(4):
        goals = np.asarray(eps.goal)[np.asarray(eps.field) == f]
        assert np.all(goals == goals[0])


def test_bad_input(make_room, spot):
    with pytest.raises(ValueError, match="num_goals"):
        episodes.sample_episodes(make_room(5.0, 5.0), spot, 0, 3, seed=0)
    with pytest.raises(ValueError, match="at least one layout"):
        dataset.build_bank([], spot, 3, 0)
    # A room too narrow for Spot's 0.25 m inscribed radius.
    with pytest.raises(ValueError, match="no free cell"):
        episodes.sample_episodes(make_room(5.0, 0.6), spot, 1, 1, seed=0)


def test_hand_made_episodes_read_the_geodesic_as_sampled_ones_and_refuse_bad_places():
    from legnav_jax import robots
    from legnav_jax.scenes.layout import Layout

    robot = robots.load("a1")
    # A 6 x 4 m room; a closed 1 x 1 m box of walls in its corner holds no path out.
    walls = [[0, 0, 6, 0.1], [0, 3.9, 6, 4], [0, 0, 0.1, 4], [5.9, 0, 6, 4]]
    closet = [[4.5, 2.5, 5.9, 2.6], [4.5, 2.5, 4.6, 3.9]]
    room = Layout(boxes=np.array(walls + closet, np.float32), extent=(6.0, 4.0), seed=0)
    starts = np.array([[1.0, 1.0, 0.0], [2.3, 3.1, 1.0]], np.float32)
    goal = np.array([5.0, 1.0], np.float32)
    bank, episodes = dataset.hand_made_bank(room, robot, starts, goal)
    for k, start in enumerate(starts):
        want = geodesic.lookup(bank.geodesic[0], bank.resolution, jnp.asarray(start[:2]))
        assert float(episodes.start_geodesic[k]) == pytest.approx(float(want))
    assert float(episodes.start_geodesic[0]) == pytest.approx(4.0, abs=0.05)  # straight
    np.testing.assert_array_equal(np.asarray(episodes.goal), np.tile(goal, (2, 1)))
    with pytest.raises(ValueError, match=r"goal .* lies in a blocked cell"):
        dataset.hand_made_bank(room, robot, starts, np.array([3.0, 0.05]))
    with pytest.raises(ValueError, match=r"start \[0.05.*, 2.0\] is inside an obstacle for a1"):
        dataset.hand_made_bank(room, robot, np.array([[0.05, 2.0, 0.0]]), goal)
    with pytest.raises(ValueError, match=r"start \[5.3.*has no path to the goal"):
        dataset.hand_made_bank(room, robot, np.array([[5.3, 3.3, 0.0]]), goal)
