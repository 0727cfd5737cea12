"""Geodesic fields against exact shortest paths, the disk cache, and the device lookup."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.sparse import csgraph

from legnav_jax.scenes import geodesic, grid
from legnav_jax.scenes.types import UNREACHABLE, SceneBank

RES = grid.RESOLUTION
LOOKUP_MANY = jax.jit(jax.vmap(geodesic.lookup, (None, None, 0)), static_argnums=1)
"""[K] lookups of one field at [K, 2] points, compiled once per K for the module."""


def _segment_clear(p, q, boxes, eps=1e-6):
    """Whether segment p-q misses the interior of every box (slab test)."""
    d = q - p
    for x0, y0, x1, y1 in boxes:
        lo, hi = 0.0, 1.0
        for k, (a, b) in enumerate(((x0 + eps, x1 - eps), (y0 + eps, y1 - eps))):
            if abs(d[k]) < 1e-12:
                if not a < p[k] < b:
                    lo, hi = 1.0, 0.0
                continue
            t0, t1 = sorted(((a - p[k]) / d[k], (b - p[k]) / d[k]))
            lo, hi = max(lo, t0), min(hi, t1)
        if lo < hi:
            return False
    return True


def visibility_distance(boxes, start, goal):
    """Exact Euclidean shortest path among boxes: Dijkstra on the visibility graph of
    the start, the goal and every box corner."""
    corners = [(b[i], b[j]) for b in boxes for i in (0, 2) for j in (1, 3)]
    nodes = np.asarray([start, goal, *corners], np.float64)
    n = len(nodes)
    weights = np.zeros((n, n))
    for a in range(n):
        for b in range(a + 1, n):
            if _segment_clear(nodes[a], nodes[b], boxes):
                weights[a, b] = weights[b, a] = np.linalg.norm(nodes[a] - nodes[b])
    return csgraph.dijkstra(weights, indices=0)[1]


def _walls(width, depth, t=0.1):
    # Thick outer walls reaching past the extent and overlapping at the corners, so the
    # visibility graph (which knows only boxes) sees no slit between touching boxes.
    return [
        (-1, -1, width + 1, t),
        (-1, depth - t, width + 1, depth + 1),
        (-1, -1, t, depth + 1),
        (width - t, -1, width + 1, depth + 1),
    ]


# An L-shaped corridor, 1.4 m wide, around a block filling the room's upper right.
L_BOXES = np.asarray(_walls(6.0, 6.0) + [(1.5, 1.5, 6.5, 6.5)], np.float64)
# A wall across a room with a 1 m doorway at x in [5, 6].
DOOR_BOXES = np.asarray(
    _walls(8.0, 6.0) + [(-0.5, 3.0, 5.0, 3.1), (6.0, 3.0, 8.5, 3.1)], np.float64
)


def _free(boxes, extent):
    # Radius 0 on boxes aligned to cell edges: the free cells are exactly the free space.
    return grid.inflated_free(boxes, extent, 0.0)


def _at(field, xy):
    i, j = grid.point_to_cell(np.asarray(xy))
    return float(field[i, j])


def _centre(xy):
    """The centre of the cell holding xy."""
    return (np.floor(np.asarray(xy) / RES) + 0.5) * RES


def _bound(reference):
    """The stated accuracy: never shorter than the true path, at most the 16-neighbour
    metrication (2.75 %) plus two cells longer."""
    return (1.0 + geodesic.METRICATION_BOUND) * reference + 2.0 * RES


def test_metrication_bound_value():
    # Worst direction half-way between the (1, 0) and (2, 1) moves: 1 / cos(13.28 deg).
    assert geodesic.METRICATION_BOUND == pytest.approx(0.02750, abs=5e-5)


def test_open_room_matches_euclidean_within_metrication():
    free = _free(np.asarray(_walls(10.0, 10.0)), (10.0, 10.0))
    goal = np.array([2.0, 3.0])
    field = geodesic.distance_field(free, goal, RES)
    x, y = grid.cell_centres()
    euclid = np.hypot(x - goal[0], y - goal[1])
    err = (field - euclid)[free]
    assert err.min() >= -1e-4
    assert np.all(field[free] <= _bound(euclid[free]))
    # 16 neighbours are much better than 8 (whose error reaches 8.2 %) along 22.5 deg.
    p = goal + 6.0 * np.array([np.cos(np.pi / 8), np.sin(np.pi / 8)])
    assert _at(field, p) / np.linalg.norm(_centre(p) - goal) < 1.03


def test_l_corridor_by_hand():
    free = _free(L_BOXES, (6.0, 6.0))
    start, goal = np.array([5.025, 0.825]), np.array([0.825, 5.025])  # cell centres
    field = geodesic.distance_field(free, goal, RES)
    # Around the block's corner (1.5, 1.5): 2 * hypot(3.525, 0.675) = 7.1781 m.
    by_hand = 2.0 * np.hypot(3.525, 0.675)
    assert visibility_distance(L_BOXES, start, goal) == pytest.approx(by_hand, abs=1e-6)
    d = _at(field, start)
    assert by_hand - 1e-4 <= d <= _bound(by_hand)


def test_doorway_by_hand():
    free = _free(DOOR_BOXES, (8.0, 6.0))
    start, goal = np.array([1.025, 1.025]), np.array([1.025, 5.025])
    field = geodesic.distance_field(free, goal, RES)
    # Through the door's near corners (5, 3) and (5, 3.1).
    by_hand = np.hypot(5 - 1.025, 3 - 1.025) + 0.1 + np.hypot(5 - 1.025, 5.025 - 3.1)
    assert visibility_distance(DOOR_BOXES, start, goal) == pytest.approx(by_hand, abs=1e-6)
    assert by_hand - 1e-4 <= _at(field, start) <= _bound(by_hand)


@pytest.mark.parametrize("boxes, extent", [(L_BOXES, (6.0, 6.0)), (DOOR_BOXES, (8.0, 6.0))])
def test_fields_match_visibility_graph_everywhere(boxes, extent):
    free = _free(boxes, extent)
    goal = np.array([1.0, 5.2])
    field = geodesic.distance_field(free, goal, RES)
    cells = np.argwhere(free)
    rng = np.random.default_rng(0)
    for i, j in cells[rng.choice(len(cells), 40, replace=False)]:
        centre = np.array([(j + 0.5) * RES, (i + 0.5) * RES])
        ref = visibility_distance(boxes, centre, goal)
        assert ref - 1e-4 <= field[i, j] <= _bound(ref), (centre, ref, field[i, j])


def test_unreachable_regions():
    # A closed 2 m box-room inside a 6 m room, and a second room behind a 0.4 m doorway
    # that a robot of radius 0.25 cannot pass (but a 0.9 m one it can).
    inner = [(3.0, 3.0, 5.0, 3.1), (3.0, 4.9, 5.0, 5.0), (3.0, 3.1, 3.1, 4.9), (4.9, 3.1, 5.0, 4.9)]
    for door, reachable in ((0.4, False), (0.9, True)):
        boxes = np.asarray(
            _walls(6.0, 10.0) + inner + [(0.1, 6.0, 2.0, 6.1), (2.0 + door, 6.0, 5.9, 6.1)]
        )
        free = grid.inflated_free(boxes, (6.0, 10.0), 0.25)
        field = geodesic.distance_field(free, np.array([1.0, 1.0]), RES)
        assert _at(field, (4.0, 4.0)) == UNREACHABLE  # inside the closed room
        assert _at(field, (3.05, 4.0)) == UNREACHABLE  # inside a wall
        assert np.all(field[~free] == UNREACHABLE)
        behind = _at(field, (1.0, 8.0))
        assert (behind < UNREACHABLE) == reachable
        assert np.all(field[free & (field < UNREACHABLE)] < 20.0)


def test_bad_goal_raises():
    free = _free(L_BOXES, (6.0, 6.0))
    with pytest.raises(ValueError, match="blocked cell"):
        geodesic.distance_field(free, np.array([3.0, 3.0]), RES)
    with pytest.raises(ValueError, match="outside the grid"):
        geodesic.distance_field(free, np.array([-1.0, 3.0]), RES)
    with pytest.raises(ValueError, match=r"\[G, 2\]"):
        geodesic.distance_fields(free, np.zeros(3), RES)


def test_many_goals_at_once_equal_one_by_one():
    free = _free(DOOR_BOXES, (8.0, 6.0))
    goals = np.array([[1.0, 1.0], [7.0, 5.0], [5.5, 3.05]])
    both = geodesic.distance_fields(free, goals, RES)
    for g, goal in enumerate(goals):
        np.testing.assert_array_equal(both[g], geodesic.distance_field(free, goal, RES))


def test_cache_reuses_and_recomputes_corrupt_files(monkeypatch, private_cache):
    goals = np.array([[1.0, 1.0], [7.0, 5.0]], np.float32)
    args = (DOOR_BOXES, (8.0, 6.0), 0.25, goals)
    first = geodesic.cached_distance_fields(*args)
    key = geodesic.cache_key(DOOR_BOXES, (8.0, 6.0), 0.25, RES, grid.GRID_SHAPE, goals)
    path = geodesic.cache_dir() / f"{key}.npz"
    assert path.is_file() and str(path).startswith(str(private_cache))
    assert not list(path.parent.glob("*.tmp"))  # written atomically

    def fail(*_):
        raise AssertionError("recomputed a cached field")

    with monkeypatch.context() as m:
        m.setattr(geodesic, "distance_fields", fail)
        np.testing.assert_array_equal(geodesic.cached_distance_fields(*args), first)
    # Another radius or goal set is another key.
    other = geodesic.cache_key(DOOR_BOXES, (8.0, 6.0), 0.3, RES, grid.GRID_SHAPE, goals)
    assert other != key
    for junk in (b"not a zip file", b""):
        path.write_bytes(junk)
        np.testing.assert_array_equal(geodesic.cached_distance_fields(*args), first)
    # A readable file with wrong contents is not trusted either.
    np.savez(path, key=np.array(key), fields=np.full_like(first, -1.0))
    np.testing.assert_array_equal(geodesic.cached_distance_fields(*args), first)


@pytest.fixture(scope="module")
def door_field():
    free = grid.inflated_free(DOOR_BOXES, (8.0, 6.0), 0.25)
    goal = np.array([1.03, 5.01])
    return free, goal, geodesic.distance_field(free, goal, RES)


def test_lookup_exact_at_cell_centres(door_field):
    free, _, field = door_field
    rng = np.random.default_rng(1)
    # Cells whose 3 x 3 neighbourhood is free (where the field is 1-Lipschitz).
    interior = free & np.all(
        [np.roll(free, (di, dj), (0, 1)) for di in (-1, 0, 1) for dj in (-1, 0, 1)], axis=0
    )
    cells = np.argwhere(interior)
    cells = cells[rng.choice(len(cells), 200, replace=False)]
    xy = (cells[:, ::-1] + 0.5) * RES
    values = LOOKUP_MANY(jnp.asarray(field), RES, jnp.asarray(xy, jnp.float32))
    np.testing.assert_allclose(values, field[cells[:, 0], cells[:, 1]], atol=1e-5)


def test_lookup_continuous_and_euclidean_near_goal(door_field):
    _, goal, field = door_field
    f = LOOKUP_MANY
    # A path crossing many cell borders in free space, in steps of 0.2 mm: no jumps (a
    # plain 3 x 3 window jumps by about 1 cm here), slopes at most 1 + WINDOW_RAMP.
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    path = np.array([1.0, 1.0]) * (1 - t) + np.array([4.3, 2.2]) * t
    values = np.asarray(f(jnp.asarray(field), RES, jnp.asarray(path, jnp.float32)))
    step = np.linalg.norm(path[1] - path[0])
    assert np.max(np.abs(np.diff(values))) <= (1.0 + geodesic.WINDOW_RAMP) * step + 1e-5
    # Near the goal the lookup is the straight-line distance (within a cell's size).
    near = goal + np.random.default_rng(2).uniform(-0.2, 0.2, (100, 2))
    values = np.asarray(f(jnp.asarray(field), RES, jnp.asarray(near, jnp.float32)))
    euclid = np.linalg.norm(near - goal, axis=1)
    assert np.all(values >= euclid - 1e-5) and np.all(values <= euclid + 0.5 * RES + 1e-5)


def test_lookup_clamps_and_unreachable(door_field):
    _, _, field = door_field
    points = jnp.array([[-3.0, 20.0], [0.0, grid.GRID_SHAPE[0] * RES], [11.0, 11.0]])
    outside, border, beyond_scene = LOOKUP_MANY(jnp.asarray(field), RES, points)
    assert outside == border and jnp.isfinite(outside)
    assert beyond_scene >= UNREACHABLE  # every cell near it lies outside the 8 x 6 m scene


def test_lookup_bank_matches_lookup(door_field):
    _, _, field = door_field
    fields = jnp.stack([jnp.asarray(field), jnp.asarray(field) * 2.0])
    bank = SceneBank(
        boxes=jnp.zeros((1, 4, 4)),
        extent=jnp.array([[8.0, 6.0]]),
        geodesic=fields,
        field_scene=jnp.zeros(2, jnp.int32),
        resolution=RES,
    )
    xy = jnp.asarray(np.random.default_rng(3).uniform(0.3, 5.7, (64, 2)), jnp.float32)
    idx = jnp.arange(64, dtype=jnp.int32) % 2
    got = jax.jit(jax.vmap(geodesic.lookup_bank, (None, 0, 0)))(bank, idx, xy)
    assert got.shape == (64,) and got.dtype == jnp.float32
    want = jax.jit(jax.vmap(geodesic.lookup, (0, None, 0)), static_argnums=1)(fields[idx], RES, xy)
    np.testing.assert_allclose(got, want, rtol=1e-6)
