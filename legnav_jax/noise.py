"""Actuation models: how the velocity a robot achieves differs from the one commanded.

Every model has the same functional interface, so the kinematic backend runs any of them
and models fitted from measured data (``legnav_jax.discrepancy``) plug in unchanged:

    model.init() -> mstate                      # e.g. a command history for latency
    model.apply(mstate, v_cmd, key) -> (mstate, v)

``v_cmd`` and ``v`` are body-frame (vx, vy, wz) in m/s, m/s, rad/s, [3] float32.

Presets (Rethinking Sim2Real appendix, Table 2, measured on a real Spot at 1 Hz):
``none``, ``coupled`` and ``decoupled``, diagonal Gaussians added to the command. A path
to a JSON file loads a serialised model; its ``kind`` selects the loader registered with
:func:`register_kind`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import jax
import jax.numpy as jnp


class ActuationModel(Protocol):
    """Maps commanded body velocity to achieved body velocity, with its own state."""

    def init(self) -> Any:
        """Initial model state (a pytree; ``()`` for memoryless models)."""

    def apply(self, mstate: Any, v_cmd: jax.Array, key: jax.Array) -> tuple[Any, jax.Array]:
        """Achieved velocity [3] for command ``v_cmd`` [3] over one control step."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description, with a ``kind`` field that :func:`load` reads."""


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
        return mstate, v_cmd + jnp.asarray(self.mean, jnp.float32) + jnp.asarray(
            self.std, jnp.float32
        ) * eps

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "gaussian", "mean": list(self.mean), "std": list(self.std)}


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

_KINDS: dict[str, Callable[[dict[str, Any]], ActuationModel]] = {
    "gaussian": lambda d: GaussianNoise(mean=tuple(d["mean"]), std=tuple(d["std"])),
}


def register_kind(kind: str, from_dict: Callable[[dict[str, Any]], ActuationModel]) -> None:
    """Registers a loader for serialised models whose JSON ``kind`` is ``kind``."""
    _KINDS[kind] = from_dict


def load(spec: str | Path) -> ActuationModel:
    """A preset by name (``none``, ``coupled``, ``decoupled``) or a model from a JSON file.

    Raises:
      ValueError: unknown preset, missing or malformed file, or unknown ``kind``.
    """
    if isinstance(spec, str) and spec in PRESETS:
        return PRESETS[spec]
    path = Path(spec)
    if path.suffix != ".json":
        raise ValueError(
            f"unknown noise model {str(spec)!r}: use one of {', '.join(PRESETS)} "
            "or a path to a model .json file (python -m legnav_jax.discrepancy analyze writes one)"
        )
    if not path.is_file():
        raise ValueError(f"noise model file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"noise model file {path} is not valid JSON: {e}") from e
    if "extended_model" in data and "kind" not in data:
        data = data["extended_model"]  # a discrepancy report.json holds the model inside
    kind = data.get("kind")
    if kind not in _KINDS and kind != "gaussian":
        # Loaders for fitted models register themselves on import.
        import legnav_jax.discrepancy  # noqa: F401
    if kind not in _KINDS:
        raise ValueError(f"noise model {path}: unknown kind {kind!r}; known: {', '.join(_KINDS)}")
    try:
        return _KINDS[kind](data)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"noise model {path} of kind {kind!r} is malformed: {e}") from e
