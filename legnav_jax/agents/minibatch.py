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

from legnav_jax.agents import collectives, rollout


@struct.dataclass
class Minibatch:
    """m sequences of c steps, the unit of one gradient step (see :func:`make_minibatches`).

    Attributes:
      transitions: the sequences' transitions, leaves [c, m, ...].
      advantage: [c, m] GAE advantages.
      target: [c, m] value targets (advantage + value).
      core: the policy's memory at the start of the sequences, leaves [L, m, ...].
    """

    transitions: rollout.Transition
    advantage: jax.Array
    target: jax.Array
    core: Any


@struct.dataclass
class Experience:
    """An iteration's rollout with its GAE: what every epoch of the update reads.

    Attributes:
      transitions: the stacked transitions [T, B, ...].
      advantage: [T, B] GAE advantages.
      target: [T, B] value targets (advantage + value).
      chunk_core: the policy's memory at the start of each rollout chunk (training
        sequence), leaves [T / c, L, B, ...] (see :func:`legnav_jax.agents.rollout.rollout`).
    """

    transitions: rollout.Transition
    advantage: jax.Array
    target: jax.Array
    chunk_core: Any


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
    """Gathers sequence minibatches: leaves [K, c, m, ...] (core [K, L, m, ...]).

    Minibatch k holds the environments ``indices[k]`` (n of them), each cut into T / c
    chunks of c steps (``experience.chunk_core``'s leading axis gives the chunk count):
    m = (T / c) n sequences, sequence ``j * n + i`` being chunk j of environment
    ``indices[k, i]``, starting from the memory ``chunk_core[j]`` of that environment.
    """
    chunk_core = experience.chunk_core
    steps = experience.advantage.shape[0]
    chunks = jax.tree_util.tree_leaves(chunk_core)[0].shape[0]
    chunk_length = steps // chunks

    def by_env(x: jax.Array) -> jax.Array:
        x = x[:, indices]  # [T, K, n, ...]
        k, n = x.shape[1:3]
        x = x.reshape((chunks, chunk_length, k, n) + x.shape[3:])
        x = jnp.moveaxis(x, 2, 0)  # [K, T / c, c, n, ...]
        x = jnp.swapaxes(x, 1, 2)  # [K, c, T / c, n, ...]
        return x.reshape((k, chunk_length, chunks * n) + x.shape[4:])

    def core_by_env(x: jax.Array) -> jax.Array:
        x = x[:, :, indices]  # [T / c, L, K, n, ...]
        x = jnp.moveaxis(x, 2, 0)  # [K, T / c, L, n, ...]
        x = jnp.swapaxes(x, 1, 2)  # [K, L, T / c, n, ...]
        return x.reshape(x.shape[:2] + (chunks * x.shape[3],) + x.shape[4:])

    return Minibatch(
        transitions=jax.tree_util.tree_map(by_env, experience.transitions),
        advantage=by_env(experience.advantage),
        target=by_env(experience.target),
        core=jax.tree_util.tree_map(core_by_env, chunk_core),
    )
