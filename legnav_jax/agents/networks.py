"""Recurrent actor-critic for point-goal navigation (flax linen).

depth [H, W] -> small CNN -> dense ─┐
goal [3] -> dense ──────────────────┼─> concat -> LSTM core (L layers) ─┬─> policy mean
prev_action [3] -> dense ───────────┘                                   └─> value

The policy is a diagonal Gaussian with a state-independent log std. Its mean is squashed
into [-1, 1] by ``tanh``; the sample itself is not squashed: log-probabilities and the
PPO ratio are computed on the raw sample, and the environment clips the action to
[-1, 1] (both the kinematic and the toy env do). Because the clip happens outside the
distribution, the log-prob of the stored action is exactly the one the ratio needs, and
there is no tanh-Jacobian correction to get wrong.

The recurrent core is reset to zeros on the first step of every episode: each call gets
``start`` [B] (True where the observation is the first of an episode) and applies the
reset before the LSTM step, so a rollout step by step and a sequence forward over the
same data give the same outputs.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the actor-critic.

    The paper's policy is ResNet-18 + a 2-layer LSTM of 512; the default here is a small
    CNN + a 1-layer LSTM of 256, which trains much faster on one GPU.

    Attributes:
      cnn_features: output channels of each conv layer of the depth encoder.
      cnn_kernels: kernel size of each conv layer (square).
      cnn_strides: stride of each conv layer.
      visual_size: width of the dense layer after the CNN.
      embed_size: width of the goal and previous-action embeddings.
      core_size: LSTM hidden size.
      core_layers: number of stacked LSTM layers.
      init_log_std: initial log standard deviation of the Gaussian policy.
    """

    cnn_features: tuple[int, ...] = (16, 32, 32)
    cnn_kernels: tuple[int, ...] = (5, 3, 3)
    cnn_strides: tuple[int, ...] = (2, 2, 1)
    visual_size: int = 128
    embed_size: int = 32
    core_size: int = 256
    core_layers: int = 1
    init_log_std: float = -0.5

    def __post_init__(self):
        n = len(self.cnn_features)
        if len(self.cnn_kernels) != n or len(self.cnn_strides) != n:
            raise ValueError(
                "NetworkConfig cnn_features, cnn_kernels and cnn_strides need the same length, "
                f"got {self.cnn_features}, {self.cnn_kernels}, {self.cnn_strides}"
            )
        if self.core_size < 1 or self.core_layers < 1:
            raise ValueError(
                f"NetworkConfig needs core_size >= 1 and core_layers >= 1, got "
                f"{self.core_size} and {self.core_layers}"
            )


@struct.dataclass
class CoreState:
    """Recurrent state of the LSTM stack.

    Attributes:
      cell: [L, B, core_size] float32 cell state.
      hidden: [L, B, core_size] float32 hidden state.
    """

    cell: jax.Array
    hidden: jax.Array


@struct.dataclass
class PolicyOutput:
    """One forward step.

    Attributes:
      mean: [B, A] float32 Gaussian mean in [-1, 1].
      log_std: [A] float32 log standard deviation (shared by all states).
      value: [B] float32 state value.
    """

    mean: jax.Array
    log_std: jax.Array
    value: jax.Array


def initial_core(config: NetworkConfig, batch_size: int) -> CoreState:
    """Zero recurrent state for ``batch_size`` environments."""
    shape = (config.core_layers, batch_size, config.core_size)
    return CoreState(cell=jnp.zeros(shape, jnp.float32), hidden=jnp.zeros(shape, jnp.float32))


class DepthEncoder(nn.Module):
    """[B, H, W] depth in [0, 1] -> [B, visual_size] features."""

    config: NetworkConfig

    @nn.compact
    def __call__(self, depth: jax.Array) -> jax.Array:
        cfg = self.config
        x = depth[..., None]
        for features, kernel, stride in zip(
            cfg.cnn_features, cfg.cnn_kernels, cfg.cnn_strides, strict=True
        ):
            x = nn.relu(nn.Conv(features, (kernel, kernel), strides=(stride, stride))(x))
        x = x.reshape(x.shape[0], -1)
        return nn.relu(nn.Dense(cfg.visual_size)(x))


class ObsEncoder(nn.Module):
    """Observation -> [B, visual_size + 2 embed_size] features (no recurrence)."""

    config: NetworkConfig

    @nn.compact
    def __call__(self, obs: Any) -> jax.Array:
        cfg = self.config
        visual = DepthEncoder(cfg)(obs.depth)
        goal = nn.relu(nn.Dense(cfg.embed_size)(obs.goal))
        prev = nn.relu(nn.Dense(cfg.embed_size)(obs.prev_action))
        return jnp.concatenate([visual, goal, prev], axis=-1)


class ActorCritic(nn.Module):
    """One recurrent step: (core, obs, start) -> (core, PolicyOutput).

    The step is split into :meth:`encode` (per observation, no recurrence) and
    :meth:`core_step` (LSTM and heads), so a sequence forward can encode all T x n
    observations in one batched call and scan only the LSTM over time.

    Attributes:
      config: network sizes.
      action_size: A, the action dimension.
    """

    config: NetworkConfig
    action_size: int

    def setup(self):
        cfg = self.config
        self.encoder = ObsEncoder(cfg)
        self.cells = [
            nn.OptimizedLSTMCell(cfg.core_size, name=f"lstm_{layer}")
            for layer in range(cfg.core_layers)
        ]
        self.policy_head = nn.Dense(
            self.action_size, kernel_init=nn.initializers.orthogonal(0.01)
        )
        self.value_head = nn.Dense(1, kernel_init=nn.initializers.orthogonal(1.0))
        self.log_std = self.param(
            "log_std", nn.initializers.constant(cfg.init_log_std), (self.action_size,)
        )

    def encode(self, obs: Any) -> jax.Array:
        """Features [..., F] of observations with any leading batch axes."""
        lead = obs.goal.shape[:-1]
        flat = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[len(lead):]), obs)
        features = self.encoder(flat)
        return features.reshape(lead + features.shape[-1:])

    def core_step(self, core: CoreState, features: jax.Array, start: jax.Array):
        """Args:
          core: recurrent state, arrays [L, B, core_size].
          features: [B, F] from :meth:`encode`.
          start: [B] bool, True where the observation is the first of an episode; the
            core is reset to zeros there before the step.

        Returns:
          (core, PolicyOutput) after this step.
        """
        keep = (~start)[None, :, None].astype(jnp.float32)
        cell, hidden = core.cell * keep, core.hidden * keep
        x = features
        new_cells, new_hiddens = [], []
        for layer, lstm in enumerate(self.cells):
            (c, h), x = lstm((cell[layer], hidden[layer]), x)
            new_cells.append(c)
            new_hiddens.append(h)
        mean = jnp.tanh(self.policy_head(x))
        value = self.value_head(x)[:, 0]
        new_core = CoreState(cell=jnp.stack(new_cells), hidden=jnp.stack(new_hiddens))
        return new_core, PolicyOutput(mean=mean, log_std=self.log_std, value=value)

    def __call__(self, core: CoreState, obs: Any, start: jax.Array):
        """Args:
          core: recurrent state, arrays [L, B, core_size].
          obs: observation with ``depth`` [B, H, W], ``goal`` [B, 3], ``prev_action`` [B, 3].
          start: [B] bool, True where ``obs`` is the first of an episode (core reset).

        Returns:
          (core, PolicyOutput) after this step.
        """
        return self.core_step(core, self.encode(obs), start)


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, action: jax.Array) -> jax.Array:
    """Log density of ``action`` [..., A] under N(mean, exp(log_std)^2), summed over A."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of a diagonal Gaussian with ``log_std`` [A], nats."""
    return jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e))
