"""The recurrent actor-critic: episode-start resets, sequence forward = step-by-step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import networks, ppo
from legnav_jax.envs import toy


def _obs(key, steps, batch):
    cfg = toy.ToyConfig()
    k1, k2, k3 = jax.random.split(key, 3)
    return toy.ToyObs(
        depth=jax.random.uniform(k1, (steps, batch, cfg.depth_height, cfg.depth_width)),
        goal=jax.random.normal(k2, (steps, batch, 3)),
        prev_action=jax.random.uniform(k3, (steps, batch, 3), minval=-1, maxval=1),
    )


def _model_and_params(tiny_config):
    model = networks.ActorCritic(tiny_config.network, 3)
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(0), 1, 2))
    params = model.init(
        jax.random.PRNGKey(1), networks.initial_core(tiny_config.network, 2), obs,
        jnp.ones(2, bool),
    )
    return model, params


@pytest.mark.parametrize("unroll", [1, 4])  # 4 does not divide the 6 steps
def test_sequence_forward_equals_step_by_step_rollout(tiny_config, unroll):
    model, params = _model_and_params(tiny_config)
    steps, batch = 6, 3
    obs = _obs(jax.random.PRNGKey(2), steps, batch)
    start = jnp.zeros((steps, batch), bool).at[0, 0].set(True).at[3, 1].set(True)
    core0 = networks.CoreState(
        cell=jax.random.normal(jax.random.PRNGKey(3), (1, batch, 32)),
        hidden=jax.random.normal(jax.random.PRNGKey(4), (1, batch, 32)),
    )
    seq = jax.jit(ppo.sequence_forward, static_argnums=(0, 5))(model, params, core0, obs,
                                                              start, unroll)

    apply = jax.jit(model.apply)
    core = core0
    for t in range(steps):
        obs_t = jax.tree_util.tree_map(lambda x, t=t: x[t], obs)
        core, out = apply(params, core, obs_t, start[t])
        np.testing.assert_allclose(seq.value[t], out.value, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(seq.mean[t], out.mean, rtol=1e-5, atol=1e-6)


def test_episode_start_resets_the_core(tiny_config):
    model, params = _model_and_params(tiny_config)
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(5), 1, 2))
    zero = networks.initial_core(tiny_config.network, 2)
    noisy = networks.CoreState(cell=zero.cell + 3.0, hidden=zero.hidden - 2.0)
    start = jnp.ones(2, bool)
    _, from_zero = model.apply(params, zero, obs, start)
    _, from_noisy = model.apply(params, noisy, obs, start)
    np.testing.assert_allclose(from_noisy.value, from_zero.value, rtol=1e-6)
    # Without the start flag the incoming state matters.
    _, carried = model.apply(params, noisy, obs, ~start)
    assert not np.allclose(carried.value, from_zero.value)


def test_policy_mean_is_inside_the_action_box(tiny_config):
    model, params = _model_and_params(tiny_config)
    obs = jax.tree_util.tree_map(lambda x: 100.0 * x[0], _obs(jax.random.PRNGKey(6), 1, 2))
    _, out = model.apply(params, networks.initial_core(tiny_config.network, 2), obs,
                         jnp.ones(2, bool))
    assert out.mean.shape == (2, 3) and np.all(np.abs(out.mean) <= 1.0)
