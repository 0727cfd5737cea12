"""Turned boxes and cylinders: collision, depth and the grid agree with the exact shapes.

Each shape is checked against numbers worked out by hand (a diamond, a disc) and against a
dense point sampling of the robot's footprint, so a test in the wrong frame, a sign error
or a bounding-box shortcut fails.
"""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.robots import Footprint
from legnav_jax.scenes import geometry, grid, io, user_maps
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import (
    KIND_CYLINDER,
    PAD_BOX,
    as_rows,
    bounds,
    check_rows,
    compact,
    cylinder,
    turned_box,
)

SQUARE = Footprint(length=0.1, width=0.1)
DIAMOND = turned_box(0.0, 0.0, 0.5, 0.5, math.pi / 4)  # |x| + |y| <= 0.5 * sqrt(2)
HALF_DIAGONAL = 0.5 * math.sqrt(2.0)
DISC = cylinder(0.0, 0.0, 0.5)


def _overlaps(row, pose, footprint=SQUARE, shape="box"):
    rows = jnp.asarray(np.stack([row, PAD_BOX]))
    return bool(geometry.FOOTPRINT_SHAPES[shape](rows, jnp.asarray(pose, jnp.float32), footprint))


def test_rows_widen_boxes_and_bound_turned_shapes():
    rows = as_rows(np.array([[1.0, 2.0, 3.0, 4.0]]))
    np.testing.assert_array_equal(rows, [[1.0, 2.0, 3.0, 4.0, 0.0, 0.0]])
    np.testing.assert_allclose(
        bounds(DIAMOND), [-HALF_DIAGONAL, -HALF_DIAGONAL] * 1 + [HALF_DIAGONAL] * 2, atol=1e-6
    )
    np.testing.assert_allclose(bounds(DISC), [-0.5, -0.5, 0.5, 0.5])
    assert DISC[5] == KIND_CYLINDER


@pytest.mark.parametrize(
    ("row", "message"),
    [
        (np.array([0.0, 0.0, 1.0, 2.0, 0.0, KIND_CYLINDER]), "not inscribed in a square"),
        (np.array([0.0, 0.0, 1.0, 1.0, 0.0, 7.0]), "kinds must be"),
        (np.array([0.0, 0.0, np.nan, 1.0, 0.0, 0.0]), "NaN"),
        (np.array([1.0, 0.0, 0.5, 1.0, 0.0, 0.0]), "x_max <= x_min"),
        (np.array([0.0, 0.0, 1.0]), r"\[\.\.\., 4\]"),
    ],
)
def test_bad_rows_are_named(row, message):
    with pytest.raises(ValueError, match=message):
        check_rows(row[None])


def test_footprint_meets_a_diamond_only_inside_it():
    # A 0.1 m square at (t, t): its corner (t - 0.05, t - 0.05) meets the diamond's edge
    # x + y = 0.707 at t = 0.4036, where the diamond's bounding box would reach t = 0.757.
    assert _overlaps(DIAMOND, [0.39, 0.39, 0.0])
    assert not _overlaps(DIAMOND, [0.42, 0.42, 0.0])
    assert not _overlaps(DIAMOND, [0.7, 0.7, 0.0])  # inside the bounding box, clear of it
    # On the axis the vertex reaches 0.707: the square's edge at x - 0.05.
    assert _overlaps(DIAMOND, [HALF_DIAGONAL + 0.04, 0.0, 0.0])
    assert not _overlaps(DIAMOND, [HALF_DIAGONAL + 0.06, 0.0, 0.0])
    # The body turned by 45 deg too: faces parallel, gap 0.5 - 0.05 along the diagonal.
    d = (0.5 + 0.05) / math.sqrt(2.0)
    assert _overlaps(DIAMOND, [d - 0.01, d - 0.01, math.pi / 4])
    assert not _overlaps(DIAMOND, [d + 0.01, d + 0.01, math.pi / 4])


def test_footprint_meets_a_cylinder_at_its_radius():
    body = Footprint(length=0.4, width=0.2)
    assert _overlaps(DISC, [0.5 + 0.2 - 0.01, 0.0, 0.0], body)
    assert not _overlaps(DISC, [0.5 + 0.2 + 0.01, 0.0, 0.0], body)
    assert not _overlaps(DISC, [0.5 + 0.1 + 0.01, 0.0, math.pi / 2], body)  # turned: half width
    # Corner case: the square at (0.44, 0.44) has its corner 0.55 m from the axis.
    assert not _overlaps(DISC, [0.44, 0.44, 0.0])
    assert _overlaps(DISC, [0.38, 0.38, 0.0])  # corner at 0.467 m
    # The disc footprint: centre distance against the sum of radii.
    assert _overlaps(DISC, [0.5 + 0.1 - 0.01, 0.0, 1.0], body, "disc")
    assert not _overlaps(DISC, [0.5 + 0.1 + 0.01, 0.0, 1.0], body, "disc")
    assert _overlaps(DIAMOND, [HALF_DIAGONAL + 0.09, 0.0, 0.0], body, "disc")
    assert not _overlaps(DIAMOND, [HALF_DIAGONAL + 0.11, 0.0, 0.0], body, "disc")
    # 0.207 m from the face x + y = 0.707, inside the bounding box.
    assert not _overlaps(DIAMOND, [0.5, 0.5, 0.0], body, "disc")


def test_footprint_agrees_with_sampled_points():
    """Random shapes and poses against the footprint's points tested one by one."""
    rng = np.random.default_rng(3)
    body = Footprint(length=0.6, width=0.3)
    u, v = np.meshgrid(np.linspace(-0.3, 0.3, 61), np.linspace(-0.15, 0.15, 31))
    check = jax.jit(jax.vmap(geometry.footprint_overlaps, (0, 0, None)), static_argnums=2)
    rows, poses, expected = [], [], []
    while len(rows) < 120:
        if rng.random() < 0.5:
            row = turned_box(0.0, 0.0, *rng.uniform(0.1, 0.8, 2), rng.uniform(-math.pi, math.pi))
        else:
            row = cylinder(0.0, 0.0, rng.uniform(0.1, 0.8))
        pose = np.array([*rng.uniform(-1.2, 1.2, 2), rng.uniform(-math.pi, math.pi)])
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x, y = pose[0] + u * c - v * s, pose[1] + u * s + v * c
        dist = grid.shape_distance(row.astype(np.float64), x, y)
        if 0.0 < dist.min() < 0.012:  # too close to call with 1 cm samples
            continue
        rows.append(np.stack([row, PAD_BOX]))
        poses.append(pose)
        expected.append(bool(dist.min() == 0.0))
    got = check(jnp.asarray(np.stack(rows)), jnp.asarray(np.stack(poses), jnp.float32), body)
    np.testing.assert_array_equal(np.asarray(got), expected)
    assert 20 < sum(expected) < 100  # both outcomes are exercised


def _column_depth(row, cam_xy, width):
    cam = jnp.asarray([*cam_xy, 0.0], jnp.float32)
    tan = geometry.column_tangents(width, 70.0)
    depth = geometry.wall_depth(jnp.asarray(np.stack([row, PAD_BOX])), cam, tan)
    return np.asarray(tan), np.asarray(depth)


def test_depth_of_a_cylinder_is_the_ray_circle_root():
    tan, depth = _column_depth(cylinder(3.0, 0.0, 0.5), (0.0, 0.0), 31)
    assert depth[15] == pytest.approx(2.5, abs=1e-5)  # the centre column looks at the axis
    # Ray (1, -t) t: first root of (t_ - 3)^2 + (t t_)^2 = 0.25, as a z-buffer depth.
    for col in (10, 13, 17, 20):
        t = tan[col]
        a, b, c = 1 + t**2, -6.0, 9.0 - 0.25
        disc = b * b - 4 * a * c
        if disc >= 0:
            assert depth[col] == pytest.approx((-b - math.sqrt(disc)) / (2 * a), abs=1e-4)
        else:
            assert np.isinf(depth[col])
    assert np.isinf(depth[0]) and np.isinf(depth[-1])  # the disc spans about +-9.6 deg


def test_depth_of_a_diamond_follows_its_faces():
    tan, depth = _column_depth(turned_box(3.0, 0.0, 0.5, 0.5, math.pi / 4), (0.0, 0.0), 31)
    near_vertex = 3.0 - HALF_DIAGONAL
    assert depth[15] == pytest.approx(near_vertex, abs=1e-5)
    # Columns to the right see the lower-left face (3 - x) + |y| = 0.707 along y = -t x.
    for col in (16, 17, 18):
        assert depth[col] == pytest.approx(near_vertex / (1 - tan[col]), abs=1e-4)
    # An axis-aligned box of the same size is flat: its face is at 2.5 m in every column hit.
    _, flat = _column_depth(turned_box(3.0, 0.0, 0.5, 0.5, 0.0), (0.0, 0.0), 31)
    assert flat[15] == pytest.approx(2.5) and flat[17] == pytest.approx(2.5)
    # Inside a shape the depth is 0, as for boxes.
    _, inside = _column_depth(DISC, (0.1, 0.0), 31)
    assert np.all(inside == 0.0)


def test_grid_inflates_and_rasterises_the_exact_shapes():
    x, y = grid.cell_centres()
    disc = cylinder(5.0, 5.0, 0.6)
    free = grid.inflated_free(disc[None], (10.0, 10.0), 0.25)
    r = np.hypot(x - 5.0, y - 5.0)
    inside = (x > 0.25) & (x < 9.75) & (y > 0.25) & (y < 9.75)
    np.testing.assert_array_equal(free[inside], (r >= 0.85)[inside])
    diamond = turned_box(5.0, 5.0, 1.0, 1.0, math.pi / 4)
    occ = grid.occupancy(diamond[None], (10.0, 10.0))
    l1 = np.abs(x - 5.0) + np.abs(y - 5.0)
    half_cell = 0.5 * grid.RESOLUTION
    # A cell overlaps the diamond when its nearest corner lies inside: l1 - 2 * half < 1.414.
    definitely_in, definitely_out = (
        l1 < math.sqrt(2) + 2 * half_cell - 1e-3,
        l1 > math.sqrt(2) + 2 * half_cell + 1e-3,
    )
    assert (
        occ[definitely_in & (x < 10)].all()
        and not occ[definitely_out & (x < 9.9) & (y < 9.9)].any()
    )
    dist = grid.box_distance(np.stack([disc, diamond]), np.array([5.0, 7.0]), np.array([7.0, 5.0]))
    np.testing.assert_allclose(dist, [2.0 - math.sqrt(2)] * 2, atol=1e-6)


def test_json_shapes_and_version_1_files_load(tmp_path):
    scene = {
        "extent": [6, 5],
        "boxes": [[0, 0, 6, 0.1]],
        "turned_boxes": [[3, 2.5, 0.8, 0.1, 0.5]],
        "cylinders": [[1.5, 3.5, 0.3]],
    }
    (tmp_path / "s.json").write_text(json.dumps(scene))
    (lay,) = user_maps.load(tmp_path / "s.json")
    np.testing.assert_allclose(lay.boxes[1], turned_box(3, 2.5, 0.8, 0.1, 0.5), atol=1e-6)
    np.testing.assert_allclose(lay.boxes[2], cylinder(1.5, 3.5, 0.3), atol=1e-6)
    (tmp_path / "bad.json").write_text(json.dumps({**scene, "cylinders": [[1, 1, -0.2]]}))
    with pytest.raises(ValueError, match="radius > 0"):
        user_maps.load(tmp_path / "bad.json")
    (tmp_path / "odd.json").write_text(json.dumps({**scene, "spheres": [[1, 1, 0.2]]}))
    with pytest.raises(ValueError, match="unknown keys"):
        user_maps.load(tmp_path / "odd.json")
    # A version-1 file (four numbers per box) reads as axis-aligned rows.
    boxes = np.tile(PAD_BOX[:4], (1, MAX_BOXES, 1))
    boxes[0, 0] = [1.0, 1.0, 2.0, 2.0]
    np.savez(
        tmp_path / "v1.npz",
        version=np.int32(1),
        boxes=boxes.astype(np.float32),
        extent=np.array([[5.0, 5.0]], np.float32),
        seeds=np.array([4]),
    )
    (old,) = io.load_scenes(tmp_path / "v1.npz")
    np.testing.assert_array_equal(old.boxes, [[1.0, 1.0, 2.0, 2.0, 0.0, 0.0]])
    io.save_scenes(tmp_path / "v2.npz", [lay])
    (again,) = io.load_scenes(tmp_path / "v2.npz")
    np.testing.assert_array_equal(again.boxes, lay.boxes)
    assert isinstance(again, Layout)


def test_axis_aligned_boxes_give_the_same_answers_on_both_paths():
    """[N, 4] boxes (the fast path) and the same boxes as [N, 6] rows (the general path)."""
    rng = np.random.default_rng(5)
    lo = rng.uniform(0.0, 8.0, (24, 2))
    boxes = np.concatenate([lo, lo + rng.uniform(0.1, 1.5, (24, 2))], -1).astype(np.float32)
    rows = as_rows(boxes)
    poses = jnp.asarray(rng.uniform([0, 0, -3], [9, 9, 3], (64, 3)), jnp.float32)
    body = Footprint(length=0.8, width=0.4)
    tan = geometry.column_tangents(33, 70.0)
    for shape in ("box", "disc"):
        check = jax.vmap(geometry.FOOTPRINT_SHAPES[shape], (None, 0, None))
        fast, general = (
            check(jnp.asarray(boxes), poses, body),
            check(jnp.asarray(rows), poses, body),
        )
        np.testing.assert_array_equal(fast, general)
        assert 5 < int(fast.sum()) < 59
    depth = jax.vmap(geometry.wall_depth, (None, 0, None))
    np.testing.assert_allclose(
        depth(jnp.asarray(boxes), poses, tan), depth(jnp.asarray(rows), poses, tan), rtol=1e-5
    )
    assert compact(rows).shape == (24, 4) and compact(np.stack([rows[0], DISC])).shape == (2, 6)
