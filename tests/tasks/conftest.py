"""A hand-made corridor scene with chosen episodes, shared by the PointNav tests."""

import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.scenes import geodesic, grid
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import EpisodeSet, SceneBank
from legnav_jax.tasks.pointnav import NavParams, PointNavConfig, make_env

# An 8 m x 3 m corridor with 0.1 m walls.
CORRIDOR = Layout(
    boxes=np.array([[0, 0, 8, 0.1], [0, 2.9, 8, 3], [0, 0, 0.1, 3], [7.9, 0, 8, 3]], np.float32),
    extent=(8.0, 3.0),
    seed=0,
)
GOAL = np.array([6.5, 1.5], np.float32)
# Episode 0: 4 m straight ahead; episode 1: facing the near wall (a forward step collides).
STARTS = np.array([[2.5, 1.5, 0.0], [0.75, 1.5, np.pi]], np.float32)


def corridor_params(robot: robots.Robot) -> tuple[SceneBank, EpisodeSet]:
    free = grid.inflated_free(CORRIDOR.boxes, CORRIDOR.extent, robot.footprint.inscribed_radius)
    field = geodesic.distance_fields(free, GOAL[None], grid.RESOLUTION)
    bank = SceneBank(
        boxes=jnp.asarray(CORRIDOR.padded(MAX_BOXES))[None],
        extent=jnp.asarray([CORRIDOR.extent], jnp.float32),
        geodesic=jnp.asarray(field),
        field_scene=jnp.zeros(1, jnp.int32),
        resolution=grid.RESOLUTION,
    )
    start_geo = np.linalg.norm(STARTS[:, :2] - GOAL, axis=1).astype(np.float32)
    episodes = EpisodeSet(
        scene=jnp.zeros(2, jnp.int32),
        field=jnp.zeros(2, jnp.int32),
        start=jnp.asarray(STARTS),
        goal=jnp.asarray(np.stack([GOAL, GOAL])),
        start_geodesic=jnp.asarray(start_geo),
    )
    return bank, episodes


@pytest.fixture(scope="session")
def corridor_env():
    """(env, params) of Spot in the corridor, noise-free kinematic backend."""
    bank, episodes = corridor_params(robots.load("spot"))
    env, params = make_env(PointNavConfig(robot="spot"), bank, episodes)
    assert isinstance(params, NavParams)
    return env, params
