"""Truncated-BPTT minibatches: chunk layout, and chunks that start where the rollout was."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import networks, ppo


def _labelled_transitions(steps: int, envs: int, layers: int = 1, size: int = 2):
    """Transitions whose every leaf holds 1000 t + env, so positions can be read back."""
    label = (1000 * jnp.arange(steps)[:, None] + jnp.arange(envs)[None, :]).astype(jnp.float32)
    core = jnp.broadcast_to(label[:, None, :, None], (steps, layers, envs, size))
    return ppo.Transition(
        obs={"x": label[..., None]}, start=label, action=label[..., None], log_prob=label,
        mean=label[..., None], log_std=label[..., None], value=label, reward=label,
        done=label, truncated=label, bootstrap_value=label, metrics={},
        core=networks.CoreState(cell=core, hidden=core + 0.5),
    ), label


@pytest.mark.parametrize("chunk", [8, 4, 2])
def test_minibatch_sequence_j_n_plus_i_is_chunk_j_of_env_i(chunk):
    steps, envs, k = 8, 6, 2
    tr, label = _labelled_transitions(steps, envs)
    indices = jnp.array([[4, 0, 2], [1, 5, 3]])
    mb = ppo.make_minibatches(tr, label, label, indices, chunk)
    n = indices.shape[1]
    m = (steps // chunk) * n
    assert mb.value.shape == (k, chunk, m) and mb.obs["x"].shape == (k, chunk, m, 1)
    assert mb.core.cell.shape == (k, 1, m, 2)
    for b in range(k):
        for j in range(steps // chunk):
            for i in range(n):
                env = int(indices[b, i])
                expected = 1000 * (j * chunk + np.arange(chunk)) + env
                np.testing.assert_array_equal(mb.advantage[b, :, j * n + i], expected)
                np.testing.assert_array_equal(mb.obs["x"][b, :, j * n + i, 0], expected)
                # Each chunk starts from the recurrent state of its first step.
                assert float(mb.core.cell[b, 0, j * n + i, 0]) == 1000 * j * chunk + env
                assert float(mb.core.hidden[b, 0, j * n + i, 1]) == 1000 * j * chunk + env + 0.5


def test_first_gradient_step_is_the_same_with_chunks(toy_env, micro_config):
    """Before any update the chunk-start states are what the whole sequence reaches, so
    the first minibatch's loss is the same for whole rollouts and for chunks."""
    env, params = toy_env
    config = dataclasses.replace(micro_config, rollout_length=8)
    state = ppo.init_train_state(config, env, params, jax.random.PRNGKey(0))
    model = ppo.make_model(config, env.action_size)
    carry = ppo.RolloutCarry(env_state=state.env_state, core=state.core, start=state.start)
    _, tr, last_value = jax.jit(functools.partial(ppo.rollout, config, ppo.batched_env(env),
                                                  model))(
        params, state.params, state.obs_stats, carry, jax.random.PRNGKey(1))
    # Start mid-way through an episode: a non-zero core before the first step.
    assert float(jnp.abs(tr.core.hidden[4]).max()) > 0
    advantage, target = ppo.gae(tr.reward, tr.value, last_value, tr.done, tr.truncated,
                                tr.bootstrap_value, config.gamma, config.gae_lambda)
    indices = ppo.minibatch_indices(jax.random.PRNGKey(2), config.num_envs,
                                    config.num_minibatches, None)
    losses = []
    for chunk in (8, 4, 2):
        mb = ppo.make_minibatches(tr, advantage, target, indices, chunk)
        first = jax.tree_util.tree_map(lambda x: x[0], mb)
        total, info = ppo.ppo_loss(state.params, config, model, state.obs_stats, first, None)
        losses.append((float(total), float(info.value), float(info.approx_kl)))
    for other in losses[1:]:
        np.testing.assert_allclose(other, losses[0], rtol=1e-5, atol=1e-6)
    assert abs(losses[0][2]) < 1e-6  # ratio 1: the rollout's own policy


def test_sequence_length_must_divide_the_rollout():
    with pytest.raises(ValueError, match="sequence_length .* must divide rollout_length"):
        ppo.PPOConfig(rollout_length=128, sequence_length=48)
    assert ppo.PPOConfig(rollout_length=128, sequence_length=32).chunk_length == 32
    assert ppo.PPOConfig(rollout_length=128).chunk_length == 128
