"""Runtime actuation models: how the velocity a robot achieves differs from the command.

- :mod:`~legnav_jax.actuation.base`: the ``ActuationModel`` interface
  (``init() -> mstate``, ``apply(mstate, v_cmd, key) -> (mstate, v)``);
- :mod:`~legnav_jax.actuation.gaussian`: Table 2's diagonal Gaussians (``PRESETS``);
- :mod:`~legnav_jax.actuation.extended`: the fitted extended model (latency, lag,
  deadband, saturation, gain, coupling, bias, heteroscedastic and heavy-tailed noise);
- :mod:`~legnav_jax.actuation.residual`: an extended model plus a learned (flax MLP)
  mean correction from the command history and the previous velocity, which the
  analysis offers when the named effects leave structure in the residuals;
- :mod:`~legnav_jax.actuation.registry`: ``load(name or model.json)``, every kind
  registered statically.

All of it is jittable and imports neither the analysis package nor SciPy.
"""

from legnav_jax.actuation.base import ActuationModel
from legnav_jax.actuation.extended import AXES, MAX_DELAY, AxisParams, ExtendedModel, ExtendedState
from legnav_jax.actuation.gaussian import PRESETS, GaussianNoise
from legnav_jax.actuation.registry import KINDS, load

__all__ = [
    "AXES",
    "KINDS",
    "MAX_DELAY",
    "PRESETS",
    "ActuationModel",
    "AxisParams",
    "ExtendedModel",
    "ExtendedState",
    "GaussianNoise",
    "load",
]
