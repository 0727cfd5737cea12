"""Occupancy grid: the cell convention, exact inflation, the outside counts as occupied."""

from __future__ import annotations

import numpy as np
import pytest

from legnav_jax.scenes import grid

RES = grid.RESOLUTION


def test_rasterise_cell_convention():
    # A box covering x in [1.0, 1.1), y in [2.0, 2.05) is columns 20, 21 of row 40.
    occ = grid.occupancy(np.array([[1.0, 2.0, 1.1, 2.05]]), (12.8, 12.8))
    assert occ.shape == grid.GRID_SHAPE
    assert np.argwhere(occ).tolist() == [[40, 20], [40, 21]]


def test_rasterise_partial_cells_and_outside_extent():
    # x in [0.5, 0.551] reaches 1 mm into column 11; y in [0.5, 0.6) ends on row 12's edge.
    occ = grid.occupancy(np.array([[0.5, 0.5, 0.551, 0.6]]), (6.0, 4.0))
    inside = occ[:80, :120]  # the cells of the 6 m x 4 m extent
    assert np.argwhere(inside).tolist() == [[10, 10], [10, 11], [11, 10], [11, 11]]
    assert occ[:, 120:].all() and occ[80:, :].all()  # x >= 6 m and y >= 4 m


def test_inflation_is_exact_box_distance():
    box = np.array([[3.0, 3.0, 4.0, 3.5]])
    radius = 0.3
    free = grid.inflated_free(box, (12.8, 12.8), radius)
    x, y = grid.cell_centres()
    # Distance to the box computed by hand for three cells: beside an edge and at a corner.
    assert not free[69, 65]  # centre (3.275, 3.475): inside the box
    j_edge = int(round((4.0 + 0.275) / RES - 0.5))  # centre x = 4.275: 0.275 m right of it
    assert not free[65, j_edge] and abs(x[65, j_edge] - 4.275) < 1e-9
    j_out = j_edge + 1  # 0.325 m right of the box: free
    assert free[65, j_out]
    # Diagonal of the corner (4.0, 3.5): centre (4.225, 3.725) is 0.318 m away -> free,
    # although a square (Chebyshev) inflation would block it.
    i_c, j_c = int(3.725 / RES), int(4.225 / RES)
    assert abs(np.hypot(x[i_c, j_c] - 4.0, y[i_c, j_c] - 3.5) - np.hypot(0.225, 0.225)) < 1e-9
    assert free[i_c, j_c]
    # Everywhere: blocked exactly where the brute-force distance is below the radius.
    dist = grid.box_distance(box, x, y)
    border = np.minimum(np.minimum(x, 12.8 - x), np.minimum(y, 12.8 - y))
    np.testing.assert_array_equal(free, (dist >= radius) & (border >= radius))


def test_inflation_blocks_the_scene_border():
    free = grid.inflated_free(np.zeros((0, 4)), (5.0, 3.0), 0.25)
    x, y = grid.cell_centres()
    expected = (x >= 0.25) & (x <= 4.75) & (y >= 0.25) & (y <= 2.75)
    np.testing.assert_array_equal(free, expected)


def test_bad_input():
    with pytest.raises(ValueError, match="radius"):
        grid.inflated_free(np.zeros((0, 4)), (5.0, 5.0), -0.1)
    with pytest.raises(ValueError, match="axis-aligned boxes"):
        grid.inflated_free(np.zeros((3, 3)), (5.0, 5.0), 0.1)
