"""NumPy twins of the extended actuation model, for whole logs: mean response, noise scale
and samples, used to fit and to synthesise data.

The runtime model itself (:class:`~legnav_jax.actuation.extended.ExtendedModel`, what the
kinematic backend runs) lives in :mod:`legnav_jax.actuation.extended`; these functions
compute the same mean response and noise scale for [E, T, 3] command arrays.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from legnav_jax.actuation.extended import (
    AXES,
    KIND,
    MAX_DELAY,
    AxisParams,
    ExtendedModel,
    ExtendedState,
)

__all__ = [
    "AXES",
    "KIND",
    "MAX_DELAY",
    "AxisParams",
    "ExtendedModel",
    "ExtendedState",
    "axis_target",
    "delayed",
    "lag_filter",
    "predict_mean",
    "predict_scale",
    "sample",
]


def delayed(cmd: np.ndarray, steps: int) -> np.ndarray:
    """Commands ``steps`` control steps earlier, zero before the episode starts.

    Args:
      cmd: [E, T, ...] commands per episode and step.
      steps: delay, >= 0.
    """
    if steps == 0:
        return cmd
    out = np.zeros_like(cmd)
    out[:, steps:] = cmd[:, :-steps]
    return out


def lag_filter(u: np.ndarray, alpha: float) -> np.ndarray:
    """First-order response y_t = y_{t-1} + alpha (u_t - y_{t-1}), y_{-1} = 0, along axis 1."""
    if alpha == 1.0:
        return u
    return signal.lfilter([alpha], [1.0, alpha - 1.0], u, axis=1)


def axis_target(p: AxisParams, axis: int, cmd: np.ndarray) -> np.ndarray:
    """Pre-lag response u [E, T] of one axis for commands ``cmd`` [E, T, 3]."""
    x = delayed(cmd, p.delay)
    own = x[..., axis]
    moving = np.where(np.abs(own) < p.deadband, 0.0, own)
    return (
        p.gain * np.clip(moving, -p.saturation, p.saturation)
        + x @ np.asarray(p.coupling)
        + np.abs(x) @ np.asarray(p.coupling_abs)
        + p.bias
    )


def predict_mean(model: ExtendedModel, cmd: np.ndarray) -> np.ndarray:
    """Noise-free response [E, T, 3] to commands ``cmd`` [E, T, 3], each episode from rest."""
    return np.stack(
        [lag_filter(axis_target(p, i, cmd), p.alpha) for i, p in enumerate(model.axes)], -1
    )


def predict_scale(model: ExtendedModel, cmd: np.ndarray) -> np.ndarray:
    """Noise scale [E, T, 3] (std for Gaussian axes, t scale otherwise) for ``cmd`` [E, T, 3]."""
    return np.stack([p.std0 + p.slope * np.abs(cmd[..., i]) for i, p in enumerate(model.axes)], -1)


def sample(model: ExtendedModel, cmd: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Achieved velocities [E, T, 3] drawn from the model for commands ``cmd`` [E, T, 3]."""
    eps = np.stack(
        [
            rng.standard_normal(cmd.shape[:2])
            if math.isinf(p.dof)
            else rng.standard_t(p.dof, cmd.shape[:2])
            for p in model.axes
        ],
        -1,
    )
    return predict_mean(model, cmd) + predict_scale(model, cmd) * eps
