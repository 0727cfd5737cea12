"""End-to-end PPO on the toy env: it learns, compiles once, is pure and vmappable."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import ppo


def _key(i: int) -> jax.Array:
    return jax.random.fold_in(jax.random.PRNGKey(1), i)


@pytest.mark.slow
def test_tiny_run_improves_success_and_compiles_once(toy_env, tiny_init, tiny_step):
    _, params = toy_env
    state = tiny_init(params, jax.random.PRNGKey(0))
    history = []
    for i in range(20):
        state, metrics = tiny_step(params, state, _key(i))
        history.append({k: float(v) for k, v in metrics.items()})
    first, last = history[0], history[-1]
    # A random policy reaches about a third of the goals in 20 steps; the trained one
    # nearly all, with return ~ start distance (~1 m) + success reward (2.5) - slack.
    assert first["episode/success"] < 0.6
    assert last["episode/success"] > 0.8
    assert last["episode/return"] > 2.5
    assert last["episode/count"] > 0
    assert int(state.iteration) == 20
    assert tiny_step._cache_size() == 1
    for name in ("loss/policy", "loss/value", "ppo/approx_kl", "ppo/clipfrac", "ppo/lr",
                 "ppo/explained_variance", "episode/spl", "episode/length"):
        assert np.isfinite(last[name]), name


@pytest.mark.slow
def test_iteration_is_pure_and_vmappable_over_seeds(toy_env, micro_config):
    env, params = toy_env
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    init = jax.vmap(lambda k: ppo.init_train_state(micro_config, env, params, k))
    states = init(keys)
    before = jax.tree_util.tree_map(np.asarray, states)
    step = jax.jit(jax.vmap(lambda s, k: ppo.train_iteration(micro_config, env, params, s, k)))
    new_states, metrics = step(states, keys)
    # The input state is unchanged (no mutation) and the two seeds differ.
    jax.tree_util.tree_map(np.testing.assert_array_equal, before,
                           jax.tree_util.tree_map(np.asarray, states))
    assert metrics["loss/value"].shape == (2,)
    leaf = jax.tree_util.tree_leaves(new_states.params)[0]
    assert not np.allclose(leaf[0], leaf[1])
    assert jnp.all(new_states.iteration == 1)
