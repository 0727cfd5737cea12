"""The safety advisor's two heads: a collision detector and a fall predictor.

Seed 001, section 2: "similar to the adaptation module, both the collision detector and
fall predictor share the same architecture and embed states and actions into a 32-dim
vector using a linear layer. Then, we use 3 layers of 1D convolutions with input
channels, output channels and strides [32, 32, 8, 4], [32, 32, 5, 1], [32, 32, 5, 1].
The output is a sigmoid scalar." :class:`SafetyHead` is that network over a history of
per-step (x_t, a_{t-1}) pairs, newest first, as the RMA adaptation module reads them
(:func:`legnav_jax.control.rma.push_history`); its convolutions are the adaptation
module's (:data:`legnav_jax.control.rma.ADAPTATION_CONVS`, 50 -> 11 -> 7 -> 3 steps).

The lightweight variant reads only the last 20 steps (the seed's deployment version). The
seed's kernels do not fit 20 steps (8/4 leaves 4, then a kernel of 5 cannot run), so it
uses kernels and strides of the same shape scaled to its length: (4, 2), (3, 1), (3, 1),
20 -> 9 -> 7 -> 5 steps, 32 channels each.

The head returns a logit; :func:`probability` is its sigmoid. Inputs are standardised
first with the training set's per-feature statistics (:class:`FeatureStats`), which the
checkpoint keeps beside the weights.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.control import rma

PAIR_SIZE = rma.PAIR_SIZE
"""One history entry: x_t (30) and the previous joint-target action (12)."""

EMBED = 32
"""Width of the per-step linear embedding (the seed's)."""


@dataclasses.dataclass(frozen=True)
class HeadConfig:
    """Shape of one head.

    Attributes:
      history: steps of (x, a) history the head reads, newest first (0.01 s each).
      convs: (channels, kernel, stride) of each 1-D convolution over time.
      embed: width of the per-step linear embedding.
    """

    history: int = rma.HISTORY
    convs: tuple[tuple[int, int, int], ...] = rma.ADAPTATION_CONVS
    embed: int = EMBED

    def __post_init__(self):
        if self.conv_lengths[-1] < 1:
            raise ValueError(
                f"convolutions {self.convs} leave no step of a {self.history}-step history"
            )

    @property
    def conv_lengths(self) -> tuple[int, ...]:
        """Steps left after each convolution (no padding)."""
        lengths, n = [], self.history
        for _, kernel, stride in self.convs:
            n = (n - kernel) // stride + 1 if n >= kernel else 0
            lengths.append(n)
        return tuple(lengths)


FULL = HeadConfig()
"""The seed's head: 50 steps, the adaptation module's convolutions."""

LIGHT = HeadConfig(history=20, convs=((32, 4, 2), (32, 3, 1), (32, 3, 1)))
"""The lightweight head on the last 20 steps (20 -> 9 -> 7 -> 5)."""

VARIANTS = {"full": FULL, "light": LIGHT}
"""Head shapes by name."""


class SafetyHead(nn.Module):
    """History [..., T, 42] of standardised (x, a) pairs, newest first -> logit [...].

    A linear embedding of each step to ``embed``, ELU convolutions over time, flattened
    and projected to one logit (the seed's sigmoid scalar before its sigmoid).
    """

    config: HeadConfig = FULL

    @nn.compact
    def __call__(self, history: jax.Array) -> jax.Array:
        cfg = self.config
        if history.shape[-2] < cfg.history:
            raise ValueError(f"head needs {cfg.history} steps, got {history.shape[-2]}")
        lead = history.shape[:-2]
        x = history[..., : cfg.history, :].reshape((-1, cfg.history, history.shape[-1]))
        x = nn.Dense(cfg.embed)(x)
        for channels, kernel, stride in cfg.convs:
            x = nn.elu(nn.Conv(channels, (kernel,), strides=(stride,), padding="VALID")(x))
        logit = nn.Dense(1)(x.reshape(x.shape[0], -1))[:, 0]
        return logit.reshape(lead)


@struct.dataclass
class FeatureStats:
    """Per-feature statistics of the training histories' steps.

    Attributes:
      mean: [42] float32 mean of each (x, a) feature.
      std: [42] float32 its standard deviation (at least 1e-3).
    """

    mean: jax.Array
    std: jax.Array

    @classmethod
    def identity(cls) -> FeatureStats:
        return cls(mean=jnp.zeros(PAIR_SIZE, jnp.float32), std=jnp.ones(PAIR_SIZE, jnp.float32))

    def __call__(self, history: jax.Array) -> jax.Array:
        """[..., T, 42] standardised history, clipped to +-10."""
        return jnp.clip((history - self.mean) / self.std, -10.0, 10.0)


def init(config: HeadConfig, key: jax.Array) -> dict:
    """Fresh flax params of a head of ``config``."""
    return SafetyHead(config).init(key, jnp.zeros((1, config.history, PAIR_SIZE), jnp.float32))


def logits(config: HeadConfig, params: dict, stats: FeatureStats, history: jax.Array):
    """[...] logits of raw histories [..., T >= config.history, 42] (newest first)."""
    return SafetyHead(config).apply(params, stats(history))


def probability(config: HeadConfig, params: dict, stats: FeatureStats, history: jax.Array):
    """[...] float32 probability (sigmoid of :func:`logits`): a collision at this step
    (collision head) or a fall within the next 100 steps (fall head)."""
    return jax.nn.sigmoid(logits(config, params, stats, history))
