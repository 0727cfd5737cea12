"""Actuation models by name or from JSON: every kind registered here, statically.

``load("coupled")`` returns a Table 2 preset; ``load("path/model.json")`` reads a
serialised model (or a discrepancy ``report.json`` that holds one under
``extended_model``) and builds it with the loader of its ``kind``. Loading a fitted model
imports only this package: no analysis code, no SciPy.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from legnav_jax.actuation import extended, gaussian, residual
from legnav_jax.actuation.base import ActuationModel

KINDS: dict[str, Callable[[dict[str, Any]], ActuationModel]] = {
    gaussian.KIND: gaussian.GaussianNoise.from_dict,
    extended.KIND: extended.ExtendedModel.from_dict,
    residual.KIND: residual.ResidualModel.from_dict,
}
"""Serialised kinds: JSON ``kind`` -> ``from_dict``. A new kind is one line here."""


def load(spec: str | Path) -> ActuationModel:
    """A preset by name (``none``, ``coupled``, ``decoupled``) or a model from a JSON file.

    Raises:
      ValueError: unknown preset, missing or malformed file, or unknown ``kind``.
    """
    if isinstance(spec, str) and spec in gaussian.PRESETS:
        return gaussian.PRESETS[spec]
    path = Path(spec)
    if path.suffix != ".json":
        raise ValueError(
            f"unknown noise model {str(spec)!r}: use one of {', '.join(gaussian.PRESETS)} "
            "or a path to a model .json file (python -m legnav_jax.discrepancy analyze writes one)"
        )
    if not path.is_file():
        raise ValueError(f"noise model file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"noise model file {path} is not valid JSON: {e}") from e
    if not isinstance(data, dict):
        raise ValueError(f"noise model file {path} holds no JSON object")
    if "extended_model" in data and "kind" not in data:
        data = data["extended_model"]  # a discrepancy report.json holds the model inside
    kind = data.get("kind")
    if kind not in KINDS:
        raise ValueError(f"noise model {path}: unknown kind {kind!r}; known: {', '.join(KINDS)}")
    try:
        return KINDS[kind](data)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"noise model {path} of kind {kind!r} is malformed: {e}") from e
