"""Low-level controllers by name: ``make(name, robot) -> Controller``.

A controller module provides ``make(robot: str) -> Controller``; the controller object
also has ``default_params() -> params pytree`` (its per-robot numbers). Registering a
controller is one line in :data:`FACTORIES`, ``name: "module:function"``; modules are
imported only when asked for, so a controller's dependencies load only when it is used.
"""

from __future__ import annotations

import importlib
from typing import Any

FACTORIES: dict[str, str] = {
    "mpc": "legnav_jax.control.mpc:make",
    "raibert": "legnav_jax.control.raibert:make",
    "rma": "legnav_jax.control.rma:make",
}
"""Registered controllers: name -> ``"module:factory"`` of a ``make(robot)`` function."""


def names() -> tuple[str, ...]:
    """The registered controller names."""
    return tuple(sorted(FACTORIES))


def make(name: str, robot: str) -> Any:
    """The controller ``name`` of robot ``robot``.

    Raises:
      ValueError: the controller is not registered (the message lists the known ones).
    """
    if name not in FACTORIES:
        raise ValueError(
            f"unknown controller {name!r}; registered controllers: {', '.join(names())}. "
            "Register one in legnav_jax.control.registry.FACTORIES."
        )
    module, factory = FACTORIES[name].split(":")
    return getattr(importlib.import_module(module), factory)(robot)
