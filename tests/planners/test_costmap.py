"""The greedy cost-map planner: its potential and descent, and the local minimum of seed
001's Figure 1 in experiments/local_minimum.py's alcove."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.planners import costmap, registry


def test_potential_is_straight_line_distance_plus_weighted_cost():
    cost = jnp.ones((4, 5)).at[1, 2].set(21.0).at[3, 4].set(jnp.inf)
    field = costmap.potential(cost, jnp.array([0.05, 0.05]), 0.1, 0.1)
    assert float(field[0, 0]) == pytest.approx(0.0, abs=1e-6)
    assert float(field[0, 3]) == pytest.approx(0.3, rel=1e-5)  # 3 cells along x
    assert float(field[1, 2]) == pytest.approx(np.hypot(0.2, 0.1) + 2.0, rel=1e-5)
    assert not np.isfinite(float(field[3, 4]))


def test_descent_takes_the_lowest_of_eight_and_stops_at_a_local_minimum():
    xs = (jnp.arange(20) + 0.5) * 0.1
    bowl = jnp.hypot(xs[None, :] - 1.0, xs[:, None] - 1.0)  # lowest at (1, 1)
    target, go = costmap.descent(bowl, jnp.array([0.5, 1.0]), 0.3, 0.1)
    np.testing.assert_allclose(target, [0.8, 1.0], atol=1e-6)
    assert float(go) == 1.0
    _, go = costmap.descent(bowl, jnp.array([1.0, 1.0]), 0.3, 0.1)
    assert float(go) == 0.0  # every neighbour is higher: no forward speed
    # Points off the map are never taken.
    target, _ = costmap.descent(-bowl, jnp.array([0.05, 0.05]), 0.3, 0.1)
    assert float(target.min()) >= 0.0


@pytest.mark.slow
def test_a_wheeled_robot_sticks_at_a_local_minimum_of_the_greedy_potential(experiment_script):
    experiment = experiment_script("local_minimum.py")
    assert "costmap" in registry.names()
    experiment.WALKERS = {"locobot": ("locobot", "kinematic", "raibert")}  # exact motion
    stuck = experiment.run("locobot", "costmap", 1, 25.0)
    assert stuck["success"] == 0.0
    for poses in stuck["poses"]:
        end = np.asarray(poses[-1])
        # In front of the alcove's back wall (x 5.5), between its sides (y 1.4-4.6).
        assert 4.6 < end[0] < 5.5 and 2.0 < end[1] < 4.0
        # And it stays: the last 10 s moved it less than 5 cm.
        late = np.asarray(poses[-100:])
        assert np.linalg.norm(late.max(0) - late.min(0)) < 0.05
    potential = experiment.true_potential(
        experiment.robots.load("locobot"), costmap.CostmapConfig()
    )
    cell = (int(end[1] / 0.1), int(end[0] / 0.1))
    neighbourhood = potential[cell[0] - 3 : cell[0] + 4, cell[1] - 3 : cell[1] + 4]
    # The robot sits at a local minimum of the true potential: nothing nearby is lower
    # by more than the map's one-cell quantisation.
    assert (
        potential[cell]
        <= np.nanmin(np.where(np.isfinite(neighbourhood), neighbourhood, np.inf)) + 0.15
    )
