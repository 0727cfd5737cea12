"""Rolling a batch of auto-resetting environments out with a policy function.

:func:`rollout` scans :func:`rollout_step` over ``length`` steps of a
:class:`~legnav_jax.envs.wrappers.VmapEnv` of :class:`~legnav_jax.envs.wrappers.AutoReset`
environments: each step is :func:`legnav_jax.agents.acting.actor_step` (the policy
function acts with per-environment keys, the batch steps) and stacks one
:class:`Transition`. Truncation and termination are kept apart: a step that ends by the
time limit records V(final_obs), computed with the policy's memory before the reset, as
its bootstrap value.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents import collectives
from legnav_jax.agents.acting import ActorCarry, actor_step
from legnav_jax.agents.policy import Act
from legnav_jax.envs.types import Env
from legnav_jax.envs.wrappers import AutoReset, VmapEnv

_EPISODE_KEYS = {"episode_return": "return", "episode_length": "length"}
"""Episode metric fields logged under a shorter name (``episode/return``...)."""


@struct.dataclass
class Transition:
    """One rollout step of a batch of environments; arrays [B, ...] (stacked: [T, B, ...]).

    Attributes:
      obs: raw observation the action was taken on.
      start: [B] bool, ``obs`` is the first of an episode.
      action: [B, A] raw Gaussian sample (the env receives it clipped to [-1, 1]).
      log_prob: [B] log-probability of ``action`` under the rollout policy.
      mean: [B, A] rollout policy mean (for the KL of the adaptive learning rate).
      log_std: [B, A] rollout policy log std.
      value: [B] V(obs).
      reward: [B] reward of the step.
      done: [B] bool, the episode ended at this step.
      truncated: [B] bool, it ended by the time limit.
      bootstrap_value: [B] V(final_obs) with the policy's memory before any reset.
      metrics: env metrics pytree after the step ([B] leaves; the finished episode's when done).
    """

    obs: Any
    start: jax.Array
    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array
    log_std: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    bootstrap_value: jax.Array
    metrics: Any


def batched_env(env: Env) -> VmapEnv:
    """The batch of auto-resetting environments a training rollout runs."""
    return VmapEnv(AutoReset(env))


def env_keys(key: jax.Array, num_local: int, axis_name: str | None) -> jax.Array:
    """[num_local] per-environment keys from one key, by global environment index.

    Folding in the global index (not splitting per device) makes every environment's
    randomness independent of how many devices the batch is split over.
    """
    ids = collectives.global_indices(num_local, axis_name)
    return jax.vmap(jax.random.fold_in, in_axes=(None, 0))(key, ids)


def rollout_step(
    env: VmapEnv,
    env_params: Any,
    act: Act,
    axis_name: str | None,
    carry: ActorCarry,
    key: jax.Array,
) -> tuple[ActorCarry, Transition]:
    """Acts once in every environment of the (local) batch, sampling the policy."""
    start = carry.policy.start
    keys = env_keys(key, start.shape[0], axis_name)
    next_carry, step = actor_step(env, env_params, act, carry, keys)
    state = next_carry.env_state
    # V(final_obs) with the memory after this step and before any reset.
    after = next_carry.policy.replace(start=jnp.zeros_like(start))
    _, final = act(state.final_obs, after, None, True)
    transition = Transition(
        obs=carry.env_state.obs,
        start=start,
        action=step.action,
        log_prob=step.log_prob,
        mean=step.mean,
        log_std=step.log_std,
        value=step.value,
        reward=state.reward,
        done=state.done,
        truncated=state.truncated,
        bootstrap_value=final.value,
        metrics=state.metrics,
    )
    return next_carry, transition


def rollout(
    env: VmapEnv,
    env_params: Any,
    act: Act,
    carry: ActorCarry,
    key: jax.Array,
    length: int,
    chunk_length: int,
    axis_name: str | None = None,
) -> tuple[ActorCarry, Transition, jax.Array, Any]:
    """Rolls the batch out for ``length`` steps.

    The steps are scanned in chunks of ``chunk_length`` (the training sequences; one
    chunk of the whole rollout by default), keeping the policy's memory at each chunk's
    start, where the update's sequences begin.

    Args:
      env: the batch of auto-resetting environments (:func:`batched_env`).
      env_params: their params.
      act: the policy function.
      carry: where the rollout starts.
      key: PRNG key of the rollout.
      length: steps per environment, T.
      chunk_length: steps per training sequence, c (divides T).
      axis_name: the device axis inside ``shard_map``, or None.

    Returns:
      (carry, transitions, last_value, chunk_core): the carry after the last step, the
      stacked transitions [T, B, ...], V(obs_T) [B], and the memory each chunk started
      from (before the reset its first ``start`` applies), leaves [T / c, L, B, ...].
    """
    step = functools.partial(rollout_step, env, env_params, act, axis_name)
    chunks = length // chunk_length
    keys = jax.random.split(key, length)
    keys = keys.reshape((chunks, chunk_length) + keys.shape[1:])

    def chunk(carry: ActorCarry, chunk_keys: jax.Array):
        first_core = carry.policy.core
        carry, transitions = jax.lax.scan(step, carry, chunk_keys)
        return carry, (first_core, transitions)

    carry, (chunk_core, transitions) = jax.lax.scan(chunk, carry, keys)
    transitions = jax.tree_util.tree_map(lambda x: x.reshape((length,) + x.shape[2:]), transitions)
    _, last = act(carry.env_state.obs, carry.policy, None, True)
    return carry, transitions, last.value, chunk_core


def episode_metrics(
    metrics: Any, done: jax.Array, axis_name: str | None = None
) -> dict[str, jax.Array]:
    """Means of the episode metrics over the episodes that ended in the rollout.

    Args:
      metrics: env metrics pytree with [T, B] leaves (the finished episode's on done);
        nested dataclasses (e.g. per-term reward sums) give nested names.
      done: [T, B] bool.
      axis_name: device axis to sum over, or None.

    Returns:
      ``episode/<field>[/<subfield>]`` means (0 when no episode ended) and
      ``episode/count``.
    """
    weight = done.astype(jnp.float32)
    count = collectives.psum(jnp.sum(weight), axis_name)
    result = {"episode/count": count}
    for path, values in jax.tree_util.tree_flatten_with_path(metrics)[0]:
        names = [getattr(k, "name", getattr(k, "key", str(k))) for k in path]
        names[0] = _EPISODE_KEYS.get(names[0], names[0])
        total = collectives.psum(jnp.sum(values.astype(jnp.float32) * weight), axis_name)
        result["episode/" + "/".join(map(str, names))] = total / jnp.maximum(count, 1.0)
    return result
