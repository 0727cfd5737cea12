"""The policy's action distribution: a diagonal Gaussian with a state-independent log std.

Log-probabilities are of the raw (unsquashed, unclipped) sample, so the PPO ratio needs no
Jacobian correction; environments clip the action they receive.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, action: jax.Array) -> jax.Array:
    """Log density of ``action`` [..., A] under N(mean, exp(log_std)^2), summed over A."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of a diagonal Gaussian with ``log_std`` [A], nats."""
    return jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e))
