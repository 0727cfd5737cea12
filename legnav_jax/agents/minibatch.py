"""PPO's experience and its sequence minibatches.

:class:`Experience` is one iteration's rollout with its GAE. Every epoch deals it into
``num_minibatches`` sequence minibatches (:class:`Minibatch`): :func:`minibatch_indices`
says which environments go to which minibatch, independently of the device count, and
:func:`make_minibatches` cuts each environment's trajectory into training sequences that
start from the recurrent state the rollout had there.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents import collectives, networks, rollout


@struct.dataclass
class Minibatch:
    """m sequences of c steps, the unit of one gradient step (see :func:`make_minibatches`).

    Attributes:
      obs: raw observations [c, m, ...].
      start: [c, m] episode-start flags.
      action: [c, m, A].
      log_prob: [c, m] rollout log-probabilities.
      mean: [c, m, A] rollout policy means.
      log_std: [c, m, A] rollout policy log stds.
      value: [c, m] rollout values.
      advantage: [c, m] GAE advantages.
      target: [c, m] value targets (advantage + value).
      core: recurrent state [L, m, core_size] at the start of the sequences.
    """

    obs: Any
    start: jax.Array
    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array
    log_std: jax.Array
    value: jax.Array
    advantage: jax.Array
    target: jax.Array
    core: networks.CoreState


@struct.dataclass
class Experience:
    """An iteration's rollout with its GAE: what every epoch of the update reads.

    Attributes:
      transitions: the stacked transitions [T, B, ...].
      advantage: [T, B] GAE advantages.
      target: [T, B] value targets (advantage + value).
      chunk_core: the recurrent state each rollout chunk (training sequence) started
        from, [T / c, L, B, F] (see :func:`legnav_jax.agents.rollout.rollout`).
    """

    transitions: rollout.Transition
    advantage: jax.Array
    target: jax.Array
    chunk_core: networks.CoreState


def minibatch_indices(
    key: jax.Array, num_local: int, num_minibatches: int, axis_name: str | None
) -> jax.Array:
    """Local environment indices of every minibatch, [K, num_local / K].

    The local environments are cut into blocks of K consecutive ones; each block deals
    its environments to the K minibatches in a random order drawn from the block's
    global index, so the minibatches do not depend on the number of devices.
    """
    num_blocks = num_local // num_minibatches
    blocks = collectives.global_indices(num_blocks, axis_name)
    perms = jax.vmap(lambda b: jax.random.permutation(jax.random.fold_in(key, b), num_minibatches))(
        blocks
    )
    local = jnp.arange(num_blocks, dtype=jnp.int32)[:, None] * num_minibatches + perms
    return local.T


def make_minibatches(experience: Experience, indices: jax.Array) -> Minibatch:
    """Gathers sequence minibatches: leaves [K, c, m, ...] (core [K, L, m, core_size]).

    Minibatch k holds the environments ``indices[k]`` (n of them), each cut into T / c
    chunks of c steps (``experience.chunk_core`` [T / c, L, B, F] gives the chunk
    count): m = (T / c) n sequences, sequence ``j * n + i`` being chunk j of
    environment ``indices[k, i]``, starting from the recurrent state
    ``chunk_core[j]`` of that environment.
    """
    transitions, chunk_core = experience.transitions, experience.chunk_core
    steps = transitions.start.shape[0]
    chunks = chunk_core.cell.shape[0]
    chunk_length = steps // chunks

    def by_env(x: jax.Array) -> jax.Array:
        x = x[:, indices]  # [T, K, n, ...]
        k, n = x.shape[1:3]
        x = x.reshape((chunks, chunk_length, k, n) + x.shape[3:])
        x = jnp.moveaxis(x, 2, 0)  # [K, T / c, c, n, ...]
        x = jnp.swapaxes(x, 1, 2)  # [K, c, T / c, n, ...]
        return x.reshape((k, chunk_length, chunks * n) + x.shape[4:])

    def core_by_env(x: jax.Array) -> jax.Array:
        x = x[:, :, indices]  # [T / c, L, K, n, F]
        x = jnp.moveaxis(x, 2, 0)  # [K, T / c, L, n, F]
        x = jnp.swapaxes(x, 1, 2)  # [K, L, T / c, n, F]
        return x.reshape(x.shape[:2] + (chunks * x.shape[3], x.shape[4]))

    return Minibatch(
        obs=jax.tree_util.tree_map(by_env, transitions.obs),
        start=by_env(transitions.start),
        action=by_env(transitions.action),
        log_prob=by_env(transitions.log_prob),
        mean=by_env(transitions.mean),
        log_std=by_env(transitions.log_std),
        value=by_env(transitions.value),
        advantage=by_env(experience.advantage),
        target=by_env(experience.target),
        core=jax.tree_util.tree_map(core_by_env, chunk_core),
    )
