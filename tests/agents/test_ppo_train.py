"""End-to-end PPO on the toy env: it learns, compiles once, is pure and vmappable."""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np
import pytest

from legnav_jax.agents import networks, ppo


def _key(i: int) -> jax.Array:
    return jax.random.fold_in(jax.random.PRNGKey(1), i)


@pytest.mark.slow
def test_tiny_run_improves_success_and_compiles_once(toy_env, tiny_init, tiny_step):
    _, params = toy_env
    state = tiny_init(params, jax.random.PRNGKey(0))
    history = []
    for i in range(12):
        state, metrics = tiny_step(params, state, _key(i))
        history.append({k: float(v) for k, v in metrics.items()})
    first, last = history[0], history[-1]
    # A random policy reaches about a third of the goals in 20 steps; the trained one
    # nearly all, with return ~ start distance (~1 m) + success reward (2.5) - slack.
    assert first["episode/success"] < 0.6
    assert last["episode/success"] > 0.75
    assert last["episode/return"] > 2.2
    assert last["episode/count"] > 0
    assert int(state.iteration) == 12
    assert tiny_step._cache_size() == 1
    for name in (
        "loss/policy",
        "loss/value",
        "ppo/approx_kl",
        "ppo/clipfrac",
        "ppo/lr",
        "ppo/explained_variance",
        "episode/spl",
        "episode/length",
    ):
        assert np.isfinite(last[name]), name


def test_iteration_is_vmappable_over_seeds(toy_env, micro_config, micro_network):
    env, params = toy_env
    keys = jax.random.split(jax.random.PRNGKey(3), 2)

    def run_seed(key):
        state = ppo.init_train_state(micro_config, env, micro_network, params, key)
        return ppo.train_iteration(micro_config, env, micro_network, params, state, key)

    # Tracing under vmap (no compile) proves the whole iteration batches over seeds.
    states, metrics = jax.eval_shape(jax.vmap(run_seed), keys)
    assert metrics["loss/value"].shape == (2,)
    assert states.iteration.shape == (2,)
    assert states.actor.env_state.obs.depth.shape[:2] == (2, micro_config.num_envs)


def test_unrolled_update_gives_the_same_iteration(toy_env, micro_config, micro_network):
    """``update_unroll`` only changes how XLA runs the epochs: the same parameters after."""
    env, params = toy_env
    state = ppo.init_train_state(micro_config, env, micro_network, params, jax.random.PRNGKey(4))
    results = []
    for unrolled in (False, True):
        config = dataclasses.replace(micro_config, update_unroll=unrolled)
        iteration = functools.partial(ppo.train_iteration, config, env, micro_network)
        new, metrics = jax.jit(iteration)(params, state, _key(0))
        results.append((jax.tree_util.tree_leaves(new.params), float(metrics["loss/value"])))
    (looped, loss_looped), (unrolled, loss_unrolled) = results
    before = jax.tree_util.tree_leaves(state.params)
    assert max(float(np.max(np.abs(a - b))) for a, b in zip(looped, before, strict=True)) > 1e-4
    for a, b in zip(looped, unrolled, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-5)
    assert abs(loss_looped - loss_unrolled) < 1e-5


@pytest.mark.slow
def test_brax_style_feedforward_policy_learns_the_toy_task(toy_env, tiny_config, mesh):
    """The MLP on flattened observations (brax's PPO network) trains with our PPO: its
    placeholder core state goes through rollouts and sequence minibatches."""
    env, params = toy_env
    network = networks.make_network(
        networks.NetworkConfig(encoder="flat", core="mlp", core_size=32, core_layers=2),
        env.action_size,
    )
    config = tiny_config
    state = ppo.make_init(config, env, network, mesh)(params, jax.random.PRNGKey(0))
    step = ppo.make_train_step(config, env, network, mesh)
    assert state.actor.policy.core.cell.shape == (2, config.num_envs, 1)
    history = []
    for i in range(12):
        state, metrics = step(params, state, _key(i))
        history.append(float(metrics["episode/success"]))
    assert history[0] < 0.6 and history[-1] > 0.75, history
