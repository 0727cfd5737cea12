"""Layout families: the hard constraints over seeds of every family, seeds, the mixture."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import ndimage

from legnav_jax.scenes import dataset, families, grid, layout
from legnav_jax.scenes.types import KIND_CYLINDER, bounds

SEEDS = 10
NEW = [name for name in families.FAMILIES if name != "rooms"]


@pytest.fixture(scope="module")
def layouts():
    """{family: its first SEEDS train layouts}, generated once for the module."""
    return {name: families.family_split(name, "train", SEEDS) for name in families.FAMILIES}


def _boundary(row: np.ndarray, step: float = 0.01) -> np.ndarray:
    """[M, 2] points on the outline of one obstacle row, at most ``step`` apart, m."""
    centre, half = 0.5 * (row[0:2] + row[2:4]), 0.5 * (row[2:4] - row[0:2])
    if row[5] == KIND_CYLINDER:
        angle = np.linspace(0.0, 2 * np.pi, int(2 * np.pi * half[0] / step) + 8)
        return centre + half[0] * np.stack([np.cos(angle), np.sin(angle)], -1)
    local = []
    for a, b in (((-1, -1), (1, -1)), ((1, -1), (1, 1)), ((1, 1), (-1, 1)), ((-1, 1), (-1, -1))):
        f = np.linspace(0.0, 1.0, int(2 * half.max() / step) + 2)[:, None]
        local.append(half * ((1 - f) * np.asarray(a) + f * np.asarray(b)))
    c, s = np.cos(row[4]), np.sin(row[4])
    return centre + np.concatenate(local) @ np.array([[c, s], [-s, c]])


def _sampled_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two obstacles from points on their outlines (grid's exact
    point-to-shape distance), m: within ~1 mm of the true gap; 0 when they overlap."""
    pa, pb = _boundary(a), _boundary(b)
    return min(
        grid.shape_distance(b, pa[:, 0], pa[:, 1]).min(),
        grid.shape_distance(a, pb[:, 0], pb[:, 1]).min(),
    )


@pytest.mark.parametrize("name", list(families.FAMILIES))
def test_rows_fit_and_lie_inside(layouts, name):
    for lay in layouts[name]:
        assert lay.boxes.shape[1] == 6 and 4 <= lay.num_boxes <= layout.MAX_BOXES
        assert all(6.0 - 1e-5 <= e <= grid.MAX_EXTENT + 1e-5 for e in lay.extent), lay.extent
        box = bounds(lay.boxes)
        assert np.all(box[:, :2] >= -1e-4), (lay.seed, box.min(0))
        assert np.all(box[:, 2:] <= np.asarray(lay.extent) + 1e-4), (lay.seed, box.max(0))


@pytest.mark.parametrize("name", list(families.FAMILIES))
def test_free_space_one_region_for_every_radius(layouts, name):
    radii = layout.LayoutConfig().clearance_radii
    for lay in layouts[name]:
        for r in radii:
            free = grid.inflated_free(lay.boxes, lay.extent, r)
            assert ndimage.label(free)[1] == 1, (lay.seed, r)
        floor = lay.extent[0] * lay.extent[1]
        assert free.sum() * grid.RESOLUTION**2 >= 0.25 * floor, (lay.seed, free.sum())


@pytest.mark.parametrize("name", NEW)
def test_obstacles_touch_or_leave_a_passage(layouts, name):
    # Two obstacles touch (a wall joint, a block against a wall) or leave >= 0.9 m.
    for lay in layouts[name]:
        rows, box = lay.boxes.astype(np.float64), bounds(lay.boxes)
        for i in range(len(rows)):
            for j in range(i + 1, len(rows)):
                apart = np.maximum(box[j, :2] - box[i, 2:], box[i, :2] - box[j, 2:]).max()
                if apart >= 0.9:
                    continue
                gap = _sampled_gap(rows[i], rows[j])
                assert gap < 0.01 or gap >= 0.9 - 0.005, (lay.seed, i, j, gap)


@pytest.mark.parametrize("name", list(families.FAMILIES))
def test_at_most_four_cylinders_per_window(layouts, name):
    # The MJX backend's 4 pillar slots take the cylinders meeting a 1.5 m square
    # window about the robot: no 3 m x 3 m square meets more than 4 discs.
    x, y = grid.cell_centres()
    for lay in layouts[name]:
        count = np.zeros(x.shape, int)
        for row in lay.boxes[lay.boxes[:, 5] == KIND_CYLINDER].astype(np.float64):
            (cx, cy), radius = 0.5 * (row[0:2] + row[2:4]), 0.5 * (row[2] - row[0])
            dx, dy = np.maximum(np.abs(x - cx) - 1.5, 0), np.maximum(np.abs(y - cy) - 1.5, 0)
            count += dx**2 + dy**2 < radius**2
        assert count.max() <= 4, (lay.seed, count.max())


def test_families_have_their_shapes_and_topology(layouts):
    yaw = {n: np.concatenate([lay.boxes[:, 4] for lay in layouts[n]]) for n in NEW}
    kind = {n: np.concatenate([lay.boxes[:, 5] for lay in layouts[n]]) for n in NEW}
    oblique = lambda a: np.abs(np.sin(2 * a)) > 0.1  # noqa: E731  not a multiple of 90 deg
    assert np.mean(kind["pillars"] == KIND_CYLINDER) > 0.3
    assert all(np.any(oblique(lay.boxes[:, 4])) for lay in layouts["angled"])
    assert np.all(yaw["maze"] == 0) and np.all(kind["maze"] == 0)
    assert np.mean(oblique(yaw["aisles"])) > 0.3
    assert np.any(kind["loop"] == KIND_CYLINDER) and np.any(oblique(yaw["loop"]))
    for lay in layouts["maze"] + layouts["loop"]:
        # A perfect maze's walls all join the outer walls (no loop to walk round); a
        # loop's cores stand apart from them.
        blocked = ~grid.inflated_free(lay.boxes, lay.extent, 0.0)
        pieces = ndimage.label(blocked)[1]
        assert pieces == 1 if lay in layouts["maze"] else pieces >= 2, (lay.seed, pieces)


@pytest.mark.parametrize("name", list(families.FAMILIES))
def test_deterministic_from_seed(layouts, name):
    first = layouts[name][0]
    again = families.generate(name, first.seed)
    np.testing.assert_array_equal(again.boxes, first.boxes)
    assert again.extent == first.extent
    other = layouts[name][1]
    assert other.boxes.shape != first.boxes.shape or not np.array_equal(other.boxes, first.boxes)


def test_seeds_never_collide_and_rooms_keeps_the_shipped_splits():
    assert families.SPLIT_FIRST_SEEDS == {s: spec.first_seed for s, spec in dataset.SPLITS.items()}
    seeds = [
        families.family_seed(name, split, k)
        for name in families.FAMILIES
        for split in families.SPLIT_FIRST_SEEDS
        for k in (0, 1, families.SPLIT_SIZE - 1)
    ]
    assert len(set(seeds)) == len(seeds)
    assert families.family_seed("rooms", "val", 3) == dataset.SPLITS["val"].first_seed + 3
    val = families.family_split("maze", "val", 2)
    assert [lay.seed for lay in val] == [families.family_seed("maze", "val", k) for k in (0, 1)]


def test_mixture_is_round_robin():
    names = ["maze", "aisles"]
    split = families.mixture_split(names, "test", 4)
    alone = {name: families.family_split(name, "test", 2) for name in names}
    for k, lay in enumerate(split):  # scene k: family k % 2's scene k // 2
        want = alone[names[k % 2]][k // 2]
        assert lay.seed == want.seed
        np.testing.assert_array_equal(lay.boxes, want.boxes)
    assert families.mixture(1_000_005, names).seed == families.family_seed("aisles", "val", 2)


def test_bad_input():
    with pytest.raises(ValueError, match="known families: rooms, pillars"):
        families.generate("hall", 0)
    with pytest.raises(ValueError, match="known families"):
        families.mixture(0, ["maze", "hall"])
    with pytest.raises(ValueError, match="known families"):
        families.mixture(0, [])
    with pytest.raises(ValueError, match="known splits"):
        families.family_split("maze", "dev", 1)
    with pytest.raises(ValueError, match="seed"):
        families.generate("loop", -1)
    with pytest.raises(ValueError, match="seed must be in"):
        families.mixture(families.FAMILY_SEED_STRIDE, ["maze"])
    with pytest.raises(ValueError, match="extent_range"):
        families.MazeConfig(extent_range=(4.0, 8.0))
    with pytest.raises(ValueError, match="core_shapes"):
        families.LoopConfig(core_shapes=("donut",))
    never = dataclasses.replace(families.LoopConfig(), min_free_fraction=0.99, max_attempts=2)
    with pytest.raises(ValueError, match="no valid layout for seed 3 in 2 attempts"):
        families.FAMILIES["loop"].generate(3, never)
