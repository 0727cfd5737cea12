"""The phase-1 network of RMA: base policy and environment-factor encoder, with a critic.

The actor is :class:`~legnav_jax.control.rma.BasePolicy` on (x_t, a_{t-1}, command, z_t)
with z_t = :class:`~legnav_jax.control.rma.EnvEncoder` (e_t) (the expert), or on
(x_t, a_{t-1}, command) alone (``extrinsics=False``: the robust baseline, trained under
the same randomisation). The critic, which deployment never runs, reads e_t directly with
the same inputs (an asymmetric critic). The Gaussian's log std is state-independent, as
in the navigation network. Feedforward: the core is a placeholder of width 1.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from legnav_jax.agents.networks import CoreState
from legnav_jax.agents.policy import PolicyOutput
from legnav_jax.control import rma

KIND = "rma"


@dataclasses.dataclass(frozen=True)
class RMANetworkConfig:
    """Sizes of the phase-1 network (the seed's by default).

    Attributes:
      kind: ``"rma"`` (names this config's network in the registry).
      extrinsics: the base policy reads z_t = encoder(e_t) (the expert); False: no z_t
        (the robust baseline).
      policy_hidden: hidden layers of the base policy (seed: 3 x 128).
      encoder_hidden: hidden layers of the encoder (seed: 256, 128; 8 outputs).
      value_hidden: hidden layers of the critic.
      init_log_std: initial log standard deviation of the Gaussian policy.
    """

    kind: str = KIND
    extrinsics: bool = True
    policy_hidden: tuple[int, ...] = (128, 128, 128)
    encoder_hidden: tuple[int, ...] = (256, 128)
    value_hidden: tuple[int, ...] = (256, 256, 256)
    init_log_std: float = -1.0

    def __post_init__(self):
        if self.kind != KIND:
            raise ValueError(f"RMANetworkConfig kind must be {KIND!r}, got {self.kind!r}")


class RMAActorCritic(nn.Module):
    """LocoObs [B, ...] -> PolicyOutput: mean [B, 12], log_std [12], value [B]."""

    config: RMANetworkConfig
    action_size: int

    def setup(self):
        cfg = self.config
        self.base = rma.BasePolicy(cfg.policy_hidden, self.action_size)
        if cfg.extrinsics:
            self.encoder = rma.EnvEncoder(cfg.encoder_hidden)
        self.critic = rma.MLP(cfg.value_hidden, 1, nn.initializers.orthogonal(1.0))
        self.log_std = self.param(
            "log_std", nn.initializers.constant(cfg.init_log_std), (self.action_size,)
        )

    def extrinsics(self, obs: Any) -> jax.Array:
        """[..., 8] z_t = encoder(e_t)."""
        return self.encoder(obs.privileged)

    def __call__(self, obs: Any) -> PolicyOutput:
        z = self.extrinsics(obs) if self.config.extrinsics else None
        mean = self.base(obs.state, obs.prev_action, obs.command, z)
        critic_in = jnp.concatenate([obs.state, obs.prev_action, obs.command, obs.privileged], -1)
        return PolicyOutput(mean=mean, log_std=self.log_std, value=self.critic(critic_in)[..., 0])


@dataclasses.dataclass(frozen=True)
class RMANetwork:
    """The :class:`~legnav_jax.agents.policy.Network` of :class:`RMAActorCritic`
    (feedforward: a width-1 placeholder core, never read)."""

    config: RMANetworkConfig
    action_size: int

    @property
    def module(self) -> RMAActorCritic:
        return RMAActorCritic(self.config, self.action_size)

    def init(self, key: jax.Array, obs: Any) -> Any:
        return self.module.init(key, obs)

    def initial_core(self, batch_size: int) -> CoreState:
        zeros = jnp.zeros((1, batch_size, 1), jnp.float32)
        return CoreState(cell=zeros, hidden=zeros)

    def step(self, params, core, obs, start) -> tuple[CoreState, PolicyOutput]:
        del start
        return core, self.module.apply(params, obs)

    def sequence(self, params, core, obs, start, unroll: int = 1) -> PolicyOutput:
        del core, start, unroll
        return self.module.apply(params, obs)

    def split(self, params: Any) -> dict[str, Any]:
        """The deployable parts of trained ``params``: ``policy`` (the base policy's flax
        params) and ``encoder`` (the encoder's, or None for the robust baseline)."""
        inner = params["params"]
        return {
            "policy": {"params": inner["base"]},
            "encoder": {"params": inner["encoder"]} if self.config.extrinsics else None,
        }


def make_network(config: RMANetworkConfig, action_size: int) -> RMANetwork:
    """The network factory of the phase-1 RMA network."""
    return RMANetwork(config, action_size)
