"""Environment wrappers: batching and auto-reset.

Each wrapper is a frozen object around an inner environment with the same
``reset(params, key)`` / ``step(params, state, action)`` functions, so wrappers compose.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from legnav_jax.envs.types import Env, State


def _select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
    """Leaf-wise ``where`` of two pytrees of the same structure on a scalar predicate."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)


@dataclasses.dataclass(frozen=True)
class AutoReset:
    """Starts a new episode as soon as one ends.

    On a step with ``done``, the returned state carries the new episode's first
    observation in ``obs`` and its simulator state in ``sim``, while ``final_obs`` keeps
    the finished episode's last observation (a learner bootstraps from it on truncation)
    and ``reward``, ``done``, ``truncated`` and ``metrics`` still describe the finished step.
    """

    env: Env

    @property
    def action_size(self) -> int:
        return self.env.action_size

    def reset(self, params: Any, key: jax.Array) -> State:
        return self.env.reset(params, key)

    def step(self, params: Any, state: State, action: jax.Array) -> State:
        stepped = self.env.step(params, state, action)
        key, reset_key = jax.random.split(stepped.key)
        fresh = self.env.reset(params, reset_key)
        return stepped.replace(
            obs=_select(stepped.done, fresh.obs, stepped.obs),
            sim=_select(stepped.done, fresh.sim, stepped.sim),
            final_obs=stepped.obs,
            key=key,
        )


@dataclasses.dataclass(frozen=True)
class VmapEnv:
    """Runs a batch of environments; every array of the state gains a leading axis [B].

    Attributes:
      env: the single environment.
      params_axis: ``None`` when all environments share ``params``; ``0`` when params
        carry a leading batch axis (domain randomisation: one set of params per env).
    """

    env: Env
    params_axis: int | None = None

    @property
    def action_size(self) -> int:
        return self.env.action_size

    def reset(self, params: Any, keys: jax.Array) -> State:
        """Args: keys [B] PRNG keys. Returns: batched State."""
        return jax.vmap(self.env.reset, in_axes=(self.params_axis, 0))(params, keys)

    def step(self, params: Any, state: State, action: jax.Array) -> State:
        """Args: state batched [B], action [B, action_size]."""
        return jax.vmap(self.env.step, in_axes=(self.params_axis, 0, 0))(params, state, action)
