"""Generated layouts: connected for every robot, few boxes, inside the extent, seeded."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from legnav_jax import robots
from legnav_jax.scenes import dataset, grid, io, layout
from legnav_jax.scenes.types import PAD_BOX


@pytest.mark.parametrize("name", ["a1", "aliengo", "spot"])
def test_free_space_connected_for_each_robot(generated_layouts, name):
    radius = robots.load(name).footprint.inscribed_radius
    for lay in generated_layouts:
        free = grid.inflated_free(lay.boxes, lay.extent, radius)
        _, count = ndimage.label(free)
        assert count == 1, f"seed {lay.seed}: {count} free regions for {name}"
        # The robot has room: most of the floor stays free.
        floor_cells = lay.extent[0] * lay.extent[1] / grid.RESOLUTION**2
        assert free.sum() > 0.3 * floor_cells


def test_every_shipped_layout_connected_for_spot(spot):
    radius = spot.footprint.inscribed_radius
    for split in dataset.SPLITS:
        for lay in io.load_scenes(dataset.split_path(split)):
            assert lay.num_boxes <= layout.MAX_BOXES
            _, count = ndimage.label(grid.inflated_free(lay.boxes, lay.extent, radius))
            assert count == 1, f"{split} scene seed {lay.seed}: {count} free regions"


def test_boxes_few_valid_and_inside(generated_layouts):
    for lay in generated_layouts:
        b = lay.boxes
        assert b.dtype == np.float32 and b.ndim == 2 and b.shape[1] == 6
        assert 4 < lay.num_boxes <= layout.MAX_BOXES
        assert np.all(b[:, 2:4] > b[:, :2]) and np.all(b[:, 4:] == 0.0)  # axis-aligned boxes
        assert np.all(b[:, :2] >= -1e-5) and np.all(b[:, 2:4] <= np.asarray(lay.extent) + 1e-5)
        assert all(6.0 - 1e-5 <= e <= grid.MAX_EXTENT + 1e-5 for e in lay.extent)
        # Coordinates on the 5 cm grid, so walls lie on cell borders.
        np.testing.assert_allclose(b / grid.RESOLUTION, np.round(b / grid.RESOLUTION), atol=1e-3)
        padded = lay.padded()
        assert padded.shape == (layout.MAX_BOXES, 6)
        assert np.all(padded[lay.num_boxes :] == PAD_BOX)


def test_layouts_have_rooms_and_clutter(generated_layouts):
    thin = lambda b: np.minimum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1])  # noqa: E731
    walls = [int(np.sum(np.isclose(thin(lay.boxes), 0.1))) for lay in generated_layouts]
    furniture = [int(np.sum(thin(lay.boxes) >= 0.3 - 1e-5)) for lay in generated_layouts]
    assert min(walls) >= 4 and np.mean(walls) > 8  # outer walls plus interior ones
    assert np.mean(furniture) >= 2
    sizes = [lay.extent for lay in generated_layouts]
    assert np.ptp(np.asarray(sizes)) > 2.0  # sizes vary


def test_doorways_fit_spot(generated_layouts):
    # Every gap in an interior wall line (a doorway) is 0.9-1.2 m wide.
    for lay in generated_layouts[:4]:
        b = lay.boxes.astype(np.float64)
        vertical = b[np.isclose(b[:, 2] - b[:, 0], 0.1)]
        for x0 in np.unique(vertical[:, 0]):
            pieces = vertical[np.isclose(vertical[:, 0], x0)]
            pieces = pieces[np.argsort(pieces[:, 1])]
            gaps = pieces[1:, 1] - pieces[:-1, 3]
            gaps = gaps[gaps > 1e-6]
            assert np.all((gaps >= 0.9 - 1e-5) & (gaps <= 1.2 + 1e-5)), (lay.seed, x0, gaps)


def test_deterministic_from_seed():
    a, b, c = layout.generate(7), layout.generate(7), layout.generate(8)
    np.testing.assert_array_equal(a.boxes, b.boxes)
    assert a.extent == b.extent and a.seed == 7
    assert a.boxes.shape != c.boxes.shape or not np.array_equal(a.boxes, c.boxes)


def test_merge_collinear():
    boxes = np.array(
        [
            [0.0, 0.0, 2.0, 0.1],  # with the next: one wall along y = 0
            [2.0, 0.0, 3.0, 0.1],
            [5.0, 0.0, 6.0, 0.1],  # a gap (a doorway): stays apart
            [1.0, 1.0, 1.1, 2.0],  # with the next: one wall along x = 1
            [1.0, 1.5, 1.1, 3.0],
            [4.0, 4.0, 4.5, 4.5],  # inside the next
            [3.9, 3.9, 5.0, 5.0],
        ],
        np.float32,
    )
    merged = layout.merge_collinear(boxes)
    want = {(0.0, 0.0, 3.0, 0.1), (5.0, 0.0, 6.0, 0.1), (1.0, 1.0, 1.1, 3.0), (3.9, 3.9, 5.0, 5.0)}
    assert {tuple(np.round(m, 4).tolist()) for m in merged} == {
        tuple(np.round(np.float32(w), 4).tolist()) for w in want
    }


def test_bad_input():
    with pytest.raises(ValueError, match="seed"):
        layout.generate(-1)
    with pytest.raises(ValueError, match="exceeds the grid"):
        layout.LayoutConfig(extent_range=(6.0, 20.0))
    with pytest.raises(ValueError, match="at most 48"):
        layout.Layout(np.zeros((49, 4)), (5.0, 5.0), 0)
    with pytest.raises(ValueError, match="extent"):
        layout.Layout(np.array([[1.0, 1.0, 2.0, 2.0]]), (15.0, 5.0), 0)
    with pytest.raises(ValueError, match="x_max <= x_min"):
        layout.Layout(np.zeros((1, 4)), (5.0, 5.0), 0)
