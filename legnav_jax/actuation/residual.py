"""A learned correction on top of an extended actuation model: what no named effect
explains, fitted from a log (``python -m legnav_jax.discrepancy analyze`` offers it).

    v_t = extended_mean_t + MLP(features_t) + noise_scale * base_noise_t

where ``features_t`` = (cmd_t, cmd_{t-1}, v_{t-1}, |cmd_t|) [12], each scaled by the
log's spread of it (``feature_scale``), and the noise is the extended model's own law
(Gaussian or Student-t, heteroscedastic slope) with each axis's scale multiplied by
``noise_factor`` (the correction explains part of the variance the extended model called
noise). The previous achieved velocity v_{t-1} is the model's own output at run time, as
it is the measured one in the fit, so state-dependent effects (speed history, turning)
carry over. The MLP is flax's: one per axis, tanh layers (one of 16 by default: logs are
small); its parameters live in the JSON.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from legnav_jax.actuation.extended import ExtendedModel, ExtendedState

KIND = "residual_mlp"
"""The JSON ``kind`` of a serialised :class:`ResidualModel`."""
NUM_FEATURES = 12


AXIS_NAMES = ("vx", "vy", "wz")


class AxisMLP(nn.Module):
    """features [..., 12] -> one axis's correction [...]; starts at zero."""

    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, features: jax.Array) -> jax.Array:
        x = features
        for width in self.hidden:
            x = nn.tanh(nn.Dense(width)(x))
        return nn.Dense(1, kernel_init=nn.initializers.zeros)(x)[..., 0]


class ResidualMLP(nn.Module):
    """features [..., 12] -> velocity correction [..., 3] (m/s, m/s, rad/s): one MLP per
    axis (parameters under ``vx``, ``vy``, ``wz``), so that each can be fitted and
    stopped on its own, and an axis without structure stays at zero."""

    hidden: tuple[int, ...] = (16,)

    @nn.compact
    def __call__(self, features: jax.Array) -> jax.Array:
        return jnp.stack([AxisMLP(self.hidden, name=a)(features) for a in AXIS_NAMES], -1)


def features(cmd: jax.Array, prev_cmd: jax.Array, prev_vel: jax.Array) -> jax.Array:
    """[..., 12] unscaled features of one step: cmd, previous cmd, previous achieved
    velocity, |cmd| (each [..., 3])."""
    return jnp.concatenate([cmd, prev_cmd, prev_vel, jnp.abs(cmd)], -1)


@struct.dataclass
class ResidualState:
    """The extended model's state and the previous achieved velocity [3]."""

    base: ExtendedState
    prev_vel: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class ResidualModel:
    """An extended model with a learned mean correction; an ``ActuationModel``.

    Attributes:
      base: the extended model it corrects.
      params: the MLP's flax parameters (nested dict of arrays).
      feature_scale: [12] what each feature is divided by.
      noise_factor: [3] multiplies each axis's noise scale of ``base``.
      hidden: the MLP's hidden widths.
      fit: how it was fitted and its held-out scores (reported, not used).
    """

    base: ExtendedModel
    params: Any
    feature_scale: np.ndarray
    noise_factor: np.ndarray
    hidden: tuple[int, ...] = (16,)
    fit: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def dt(self) -> float:
        return self.base.dt

    def correction(self, feats: jax.Array) -> jax.Array:
        """[..., 3] the MLP's correction for unscaled features [..., 12]."""
        scale = jnp.asarray(self.feature_scale, jnp.float32)
        return ResidualMLP(self.hidden).apply({"params": self.params}, feats / scale)

    def init(self) -> ResidualState:
        return ResidualState(base=self.base.init(), prev_vel=jnp.zeros(3, jnp.float32))

    def apply(
        self, mstate: ResidualState, v_cmd: jax.Array, key: jax.Array
    ) -> tuple[ResidualState, jax.Array]:
        """One control step: (next state, achieved velocity [3])."""
        v_cmd = jnp.asarray(v_cmd, jnp.float32)
        prev_cmd = mstate.base.history[0]
        base_state, mean = self.base.mean_step(mstate.base, v_cmd)
        mean = mean + self.correction(features(v_cmd, prev_cmd, mstate.prev_vel))
        v = mean + jnp.asarray(self.noise_factor, jnp.float32) * self.base.noise(v_cmd, key)
        return ResidualState(base=base_state, prev_vel=v), v

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": KIND,
            "base": self.base.to_dict(),
            "hidden": list(self.hidden),
            "feature_scale": np.asarray(self.feature_scale).tolist(),
            "noise_factor": np.asarray(self.noise_factor).tolist(),
            "params": jax.tree.map(lambda a: np.asarray(a).tolist(), self.params),
            "fit": self.fit,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ResidualModel:
        if d.get("kind") != KIND:
            raise ValueError(f"expected kind {KIND!r}, got {d.get('kind')!r}")
        hidden = tuple(int(h) for h in d["hidden"])
        params = jax.tree.map(
            lambda a: jnp.asarray(a, jnp.float32),
            d["params"],
            is_leaf=lambda a: isinstance(a, list),
        )
        shapes = jax.eval_shape(
            ResidualMLP(hidden).init, jax.random.key(0), jnp.zeros(NUM_FEATURES)
        )["params"]
        got = jax.tree.map(lambda a: a.shape, params)
        want = jax.tree.map(lambda a: a.shape, shapes)
        if got != want:
            raise ValueError(f"params have shapes {got}, the MLP of widths {hidden} needs {want}")
        scale = np.asarray(d["feature_scale"], np.float32)
        factor = np.asarray(d["noise_factor"], np.float32)
        if scale.shape != (NUM_FEATURES,) or not (scale > 0).all():
            raise ValueError(f"feature_scale needs {NUM_FEATURES} positive values")
        if factor.shape != (3,) or not (factor > 0).all():
            raise ValueError("noise_factor needs 3 positive values")
        return cls(
            base=ExtendedModel.from_dict(d["base"]),
            params=params,
            feature_scale=scale,
            noise_factor=factor,
            hidden=hidden,
            fit=dict(d.get("fit", {})),
        )
