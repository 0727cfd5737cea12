"""Rolling a batch of auto-resetting environments out with a recurrent policy.

:func:`rollout` scans :func:`rollout_step` over ``config.rollout_length`` steps of a
:class:`~legnav_jax.envs.wrappers.VmapEnv` of :class:`~legnav_jax.envs.wrappers.AutoReset`
environments, carrying the env state, the recurrent state and the episode-start flags
(:class:`RolloutCarry`), and stacks one :class:`Transition` per step. Truncation and
termination are kept apart: a step that ends by the time limit records
V(final_obs), computed with the recurrent state before the reset, as its bootstrap value.

``config`` is a :class:`~legnav_jax.agents.ppo.PPOConfig`; these functions read its
``obs_clip``, ``rollout_length`` and ``chunk_length``.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents import collectives, networks, normalize
from legnav_jax.envs.types import Env, State
from legnav_jax.envs.wrappers import AutoReset, VmapEnv

if TYPE_CHECKING:
    from legnav_jax.agents.ppo import PPOConfig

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
      bootstrap_value: [B] V(final_obs) with the recurrent state before any reset.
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


@struct.dataclass
class RolloutCarry:
    """Carry of the rollout scan: env state, recurrent state, episode-start flags [B]."""

    env_state: State
    core: networks.CoreState
    start: jax.Array


def batched_env(env: Env) -> VmapEnv:
    """The batch of auto-resetting environments PPO rolls out."""
    return VmapEnv(AutoReset(env))


def env_keys(key: jax.Array, num_local: int, axis_name: str | None) -> jax.Array:
    """[num_local] per-environment keys from one key, by global environment index.

    Folding in the global index (not splitting per device) makes every environment's
    randomness independent of how many devices the batch is split over.
    """
    ids = collectives.global_indices(num_local, axis_name)
    return jax.vmap(jax.random.fold_in, in_axes=(None, 0))(key, ids)


def rollout_step(
    config: PPOConfig,
    env: VmapEnv,
    model: networks.ActorCritic,
    env_params: Any,
    params: Any,
    obs_stats: normalize.RunningStats,
    axis_name: str | None,
    carry: RolloutCarry,
    key: jax.Array,
) -> tuple[RolloutCarry, Transition]:
    """Acts once in every environment of the (local) batch."""
    state = carry.env_state
    num_local = carry.start.shape[0]
    obs = normalize.normalize(obs_stats, state.obs, config.obs_clip)
    core, out = model.apply(params, carry.core, obs, carry.start)
    noise = jax.vmap(lambda k: jax.random.normal(k, out.log_std.shape, jnp.float32))(
        env_keys(key, num_local, axis_name)
    )
    action = out.mean + jnp.exp(out.log_std) * noise
    log_prob = networks.gaussian_log_prob(out.mean, out.log_std, action)
    next_state = env.step(env_params, state, jnp.clip(action, -1.0, 1.0))
    final_obs = normalize.normalize(obs_stats, next_state.final_obs, config.obs_clip)
    _, final_out = model.apply(params, core, final_obs, jnp.zeros_like(carry.start))
    transition = Transition(
        obs=state.obs,
        start=carry.start,
        action=action,
        log_prob=log_prob,
        mean=out.mean,
        log_std=jnp.broadcast_to(out.log_std, action.shape),
        value=out.value,
        reward=next_state.reward,
        done=next_state.done,
        truncated=next_state.truncated,
        bootstrap_value=final_out.value,
        metrics=next_state.metrics,
    )
    return RolloutCarry(env_state=next_state, core=core, start=next_state.done), transition


def rollout(
    config: PPOConfig,
    env: VmapEnv,
    model: networks.ActorCritic,
    env_params: Any,
    params: Any,
    obs_stats: normalize.RunningStats,
    carry: RolloutCarry,
    key: jax.Array,
    axis_name: str | None = None,
) -> tuple[RolloutCarry, Transition, jax.Array, networks.CoreState]:
    """Rolls the batch out for ``config.rollout_length`` steps.

    The steps are scanned in chunks of ``config.chunk_length`` (one chunk unless
    ``sequence_length`` is set), keeping the recurrent state at each chunk's start, where
    the update's training sequences begin.

    Returns:
      (carry, transitions, last_value, chunk_core): the carry after the last step, the
      stacked transitions [T, B, ...], V(obs_T) [B], and the recurrent state each chunk
      started from (before the reset its first ``start`` applies), [T / c, L, B, F].
    """
    step = functools.partial(
        rollout_step, config, env, model, env_params, params, obs_stats, axis_name
    )
    chunks = config.rollout_length // config.chunk_length
    keys = jax.random.split(key, config.rollout_length)
    keys = keys.reshape((chunks, config.chunk_length) + keys.shape[1:])

    def chunk(carry: RolloutCarry, chunk_keys: jax.Array):
        first_core = carry.core
        carry, transitions = jax.lax.scan(step, carry, chunk_keys)
        return carry, (first_core, transitions)

    carry, (chunk_core, transitions) = jax.lax.scan(chunk, carry, keys)
    transitions = jax.tree_util.tree_map(
        lambda x: x.reshape((config.rollout_length,) + x.shape[2:]), transitions
    )
    obs = normalize.normalize(obs_stats, carry.env_state.obs, config.obs_clip)
    _, out = model.apply(params, carry.core, obs, carry.start)
    return carry, transitions, out.value, chunk_core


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
