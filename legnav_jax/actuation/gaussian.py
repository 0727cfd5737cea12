"""The Table 2 actuation model: an additive diagonal Gaussian on the command.

Presets (Rethinking Sim2Real appendix, Table 2, measured on a real Spot at 1 Hz):
``none``, ``coupled`` and ``decoupled``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

KIND = "gaussian"
"""The JSON ``kind`` of a serialised :class:`GaussianNoise`."""


@dataclasses.dataclass(frozen=True)
class GaussianNoise:
    """Additive diagonal Gaussian: v = v_cmd + N(mean, diag(std^2)).

    Attributes:
      mean: (vx, vy, wz) mean error; m/s, m/s, rad/s.
      std: (vx, vy, wz) standard deviation; m/s, m/s, rad/s.
    """

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    std: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if len(self.mean) != 3 or len(self.std) != 3:
            raise ValueError(f"GaussianNoise needs 3 means and 3 stds, got {self.mean}, {self.std}")
        if any(s < 0 or not math.isfinite(s) for s in self.std):
            raise ValueError(f"GaussianNoise std must be finite and >= 0, got {self.std}")

    def init(self) -> tuple[()]:
        return ()

    def apply(self, mstate, v_cmd, key):
        eps = jax.random.normal(key, (3,), jnp.float32)
        mean = jnp.asarray(self.mean, jnp.float32)
        return mstate, v_cmd + mean + jnp.asarray(self.std, jnp.float32) * eps

    def to_dict(self) -> dict[str, Any]:
        return {"kind": KIND, "mean": list(self.mean), "std": list(self.std)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GaussianNoise:
        return cls(mean=tuple(d["mean"]), std=tuple(d["std"]))


_DEG = math.pi / 180.0

PRESETS: dict[str, GaussianNoise] = {
    "none": GaussianNoise(),
    # Table 2, "Coupled": mu (0.002, -0.004 m/s, 0.081 deg/s), sigma (0.054, 0.065, 2.599).
    "coupled": GaussianNoise(mean=(0.002, -0.004, 0.081 * _DEG), std=(0.054, 0.065, 2.599 * _DEG)),
    # Table 2, "Decoupled": mu (0.002, -0.001, -0.029 deg/s), sigma (0.036, 0.044, 1.468).
    "decoupled": GaussianNoise(
        mean=(0.002, -0.001, -0.029 * _DEG), std=(0.036, 0.044, 1.468 * _DEG)
    ),
}
"""The Table 2 models by name."""
