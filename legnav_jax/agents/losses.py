"""GAE and the terms of the PPO loss, as pure functions of float32 arrays.

GAE keeps terminations and truncations apart; the clipped surrogate and the (optionally
clipped) value loss are means over their inputs; the KL of diagonal Gaussians is summed
over the action axis, per sample. [T, B] is time by environment.

:func:`legnav_jax.agents.ppo.ppo_loss` puts them together on a sequence minibatch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(
    reward: jax.Array,
    value: jax.Array,
    last_value: jax.Array,
    done: jax.Array,
    truncated: jax.Array,
    bootstrap_value: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation with terminations and truncations kept apart.

    Step t's next-state value is 0 when it terminated, ``bootstrap_value[t]`` (V of the
    final observation) when it was truncated, and ``value[t + 1]`` otherwise
    (``last_value`` after the last step). The recursion stops at every episode end.

    Args:
      reward: [T, B] rewards.
      value: [T, B] V(obs_t).
      last_value: [B] V(obs_T), the observation after the last step.
      done: [T, B] bool, the episode ended at step t.
      truncated: [T, B] bool, it ended by the time limit (implies done).
      bootstrap_value: [T, B] V(final_obs_t).
      gamma: discount.
      gae_lambda: GAE lambda.

    Returns:
      (advantage, target): [T, B] each; target = advantage + value.
    """
    next_value = jnp.concatenate([value[1:], last_value[None]], axis=0)
    terminated = done & ~truncated
    next_value = jnp.where(truncated, bootstrap_value, next_value)
    next_value = jnp.where(terminated, 0.0, next_value)
    delta = reward + gamma * next_value - value
    continues = 1.0 - done.astype(jnp.float32)

    def backward(carry: jax.Array, step: tuple[jax.Array, jax.Array]):
        delta_t, continues_t = step
        advantage = delta_t + gamma * gae_lambda * continues_t * carry
        return advantage, advantage

    _, advantage = jax.lax.scan(
        backward, jnp.zeros_like(last_value), (delta, continues), reverse=True
    )
    return advantage, advantage + value


def surrogate_loss(ratio: jax.Array, advantage: jax.Array, clip_eps: float) -> jax.Array:
    """PPO clipped surrogate, to be minimised: mean of -min(r A, clip(r, 1 -+ eps) A)."""
    clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
    return -jnp.mean(jnp.minimum(ratio * advantage, clipped * advantage))


def value_loss(
    value: jax.Array, old_value: jax.Array, target: jax.Array, clip_eps: float | None
) -> jax.Array:
    """0.5 * mean squared error to ``target``; clipped around ``old_value`` when clip_eps."""
    loss = jnp.square(value - target)
    if clip_eps is not None:
        clipped = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
        loss = jnp.maximum(loss, jnp.square(clipped - target))
    return 0.5 * jnp.mean(loss)


def gaussian_kl(
    old_mean: jax.Array, old_log_std: jax.Array, mean: jax.Array, log_std: jax.Array
) -> jax.Array:
    """KL(old || new) of diagonal Gaussians, summed over the last axis."""
    return jnp.sum(
        log_std
        - old_log_std
        + (jnp.exp(2 * old_log_std) + jnp.square(old_mean - mean)) / (2 * jnp.exp(2 * log_std))
        - 0.5,
        axis=-1,
    )
