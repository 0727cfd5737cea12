"""Truncated-BPTT minibatches: chunk layout, and chunks that start where the rollout was."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import minibatch, networks, ppo, rollout


def _labelled(steps: int, envs: int, chunk: int, layers: int = 1, size: int = 2):
    """Transitions whose leaves hold 1000 t + env, and chunk-start cores 1000 (j c) + env."""
    label = (1000 * jnp.arange(steps)[:, None] + jnp.arange(envs)[None, :]).astype(jnp.float32)
    tr = rollout.Transition(
        obs={"x": label[..., None]},
        start=label,
        action=label[..., None],
        log_prob=label,
        mean=label[..., None],
        log_std=label[..., None],
        value=label,
        reward=label,
        done=label,
        truncated=label,
        bootstrap_value=label,
        metrics={},
    )
    core = jnp.broadcast_to(label[::chunk, None, :, None], (steps // chunk, layers, envs, size))
    return tr, label, networks.CoreState(cell=core, hidden=core + 0.5)


@pytest.mark.parametrize("chunk", [8, 4, 2])
def test_minibatch_sequence_j_n_plus_i_is_chunk_j_of_env_i(chunk):
    steps, envs, k = 8, 6, 2
    tr, label, chunk_core = _labelled(steps, envs, chunk)
    indices = jnp.array([[4, 0, 2], [1, 5, 3]])
    mb = minibatch.make_minibatches(minibatch.Experience(tr, label, label, chunk_core), indices)
    n = indices.shape[1]
    m = (steps // chunk) * n
    assert mb.transitions.value.shape == (k, chunk, m)
    assert mb.transitions.obs["x"].shape == (k, chunk, m, 1)
    assert mb.core.cell.shape == (k, 1, m, 2)
    for b in range(k):
        for j in range(steps // chunk):
            for i in range(n):
                env = int(indices[b, i])
                expected = 1000 * (j * chunk + np.arange(chunk)) + env
                np.testing.assert_array_equal(mb.advantage[b, :, j * n + i], expected)
                np.testing.assert_array_equal(mb.transitions.obs["x"][b, :, j * n + i, 0], expected)
                np.testing.assert_array_equal(mb.transitions.reward[b, :, j * n + i], expected)
                # Each chunk starts from the recurrent state of its first step.
                assert float(mb.core.cell[b, 0, j * n + i, 0]) == 1000 * j * chunk + env
                assert float(mb.core.hidden[b, 0, j * n + i, 1]) == 1000 * j * chunk + env + 0.5


def test_chunked_rollout_is_the_same_and_its_first_gradient_step_too(
    toy_env, micro_config, micro_network
):
    """Chunking changes neither the rollout nor, before any update, the loss: each chunk
    starts from the state the whole sequence reaches there."""
    env, params = toy_env
    results = []
    network = micro_network
    for chunk in (8, 4, 2):
        config = dataclasses.replace(micro_config, rollout_length=8, sequence_length=chunk)
        init = functools.partial(ppo.init_train_state, config, env, network)
        state = jax.jit(init)(params, jax.random.PRNGKey(0))
        collect = functools.partial(ppo.collect_experience, config, env, network)
        _, experience = jax.jit(collect)(params, state, jax.random.PRNGKey(1))
        tr, chunk_core = experience.transitions, experience.chunk_core
        assert chunk_core.hidden.shape[0] == 8 // chunk
        if chunk == 2:  # mid-episode chunk starts carry a non-zero state
            assert float(jnp.abs(chunk_core.hidden[2]).max()) > 0
        indices = minibatch.minibatch_indices(
            jax.random.PRNGKey(2), config.num_envs, config.num_minibatches, None
        )

        # One program per chunk length: the loss op by op would compile each op apart.
        @jax.jit
        def first_loss(state, experience, indices, config=config):
            mb = minibatch.make_minibatches(experience, indices)
            first = jax.tree_util.tree_map(lambda x: x[0], mb)
            return ppo.ppo_loss(state.params, config, network, state.obs_stats, first, None)

        total, info = first_loss(state, experience, indices)
        results.append((tr, (float(total), float(info.value), float(info.approx_kl))))
    (tr0, loss0), rest = results[0], results[1:]
    for tr, loss in rest:
        jax.tree_util.tree_map(
            lambda a, b: np.testing.assert_allclose(
                np.asarray(a, np.float64), np.asarray(b, np.float64), rtol=1e-6, atol=1e-6
            ),
            tr0,
            tr,
        )
        np.testing.assert_allclose(loss, loss0, rtol=1e-5, atol=1e-6)
    assert abs(loss0[2]) < 1e-6  # ratio 1: the rollout's own policy


def test_sequence_length_must_divide_the_rollout():
    with pytest.raises(ValueError, match="sequence_length .* must divide rollout_length"):
        ppo.PPOConfig(rollout_length=128, sequence_length=48)
    assert ppo.PPOConfig(rollout_length=128, sequence_length=32).chunk_length == 32
    assert ppo.PPOConfig(rollout_length=128).chunk_length == 128
