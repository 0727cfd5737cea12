"""The task is solvable: a geodesic-following oracle reaches the goal of val episodes."""

import jax
import jax.numpy as jnp
import pytest

from legnav_jax.tasks.oracle import guide_fields, oracle_action
from legnav_jax.tasks.pointnav import PointNavConfig, make_env


def run_oracle(env, params, guide):
    """Metrics of every episode of ``params`` run once by the oracle (no noise)."""
    n = params.episodes.num_episodes
    keys = jax.random.split(jax.random.key(0), n)
    state = jax.vmap(env.reset_to, (None, 0, 0))(params, keys, jnp.arange(n))

    def body(state, _):
        action = jax.vmap(oracle_action, (None, None, 0, None))(env, params, state, guide)
        nxt = jax.vmap(env.step, (None, 0, 0))(params, state, action)
        # Finished episodes stay as they ended.
        keep = lambda old, new: jnp.where(  # noqa: E731
            state.done.reshape((-1,) + (1,) * (old.ndim - 1)), old, new
        )
        return jax.tree_util.tree_map(keep, state, nxt), None

    final, _ = jax.lax.scan(body, state, None, length=env.robot.nav.max_steps)
    return final.metrics


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["a1", "aliengo", "spot"])
def test_oracle_solves_val(robot):
    # The whole val split: 110 scenes x 10 episodes, no actuation noise.
    env, params = make_env(PointNavConfig(robot=robot, split="val"))
    assert params.episodes.num_episodes == 1100
    # Spot's 1.1 m body cannot turn in gaps that its 0.25 m inscribed radius fits through:
    # its oracle follows a field with 0.1 m more clearance where one exists.
    guide = None
    if robot == "spot":
        guide = jnp.asarray(guide_fields(params, env.robot.footprint.inscribed_radius + 0.1))
    metrics = jax.jit(run_oracle, static_argnums=0)(env, params, guide)
    success = float(metrics.success.mean())
    assert success >= 0.95, f"{robot}: oracle success {success:.3f} < 0.95"
    assert float(metrics.spl.mean()) > 0.8
    assert float(metrics.collisions.mean()) < 0.5
