"""Motion backends by name: ``make_backend(name, robot, options) -> (backend, params)``.

A backend module provides ``make_backend(robot: Robot, options: MotionOptions, cylinders)
->
(backend, params)``. Registering one is one line in :data:`FACTORIES`; modules are
imported only when asked for, so the MJX backend's dependencies load only when used.
"""

from __future__ import annotations

import importlib
from typing import Any

from legnav_jax.envs.types import MotionBackend, MotionOptions
from legnav_jax.robots import Robot

FACTORIES: dict[str, str] = {
    "dynamic": "legnav_jax.envs.dynamic:make_backend",
    "kinematic": "legnav_jax.envs.kinematic:make_backend",
    "wheeled": "legnav_jax.envs.wheeled:make_backend",
}
"""Registered motion backends: name -> ``"module:factory"``."""


def names() -> tuple[str, ...]:
    """The registered backend names."""
    return tuple(sorted(FACTORIES))


def make_backend(
    name: str, robot: Robot, options: MotionOptions, cylinders: bool = True
) -> tuple[MotionBackend, Any]:
    """The backend ``name`` of ``robot`` and its params pytree; ``cylinders``: whether the
    scenes it will walk in hold cylinders (False lets a physics backend leave out the
    pillar slots that carry them, about 5-10% of its compile and run time).

    Raises:
      ValueError: the backend is not registered (the message lists the known ones), or
        its factory refuses the options.
    """
    if name not in FACTORIES:
        raise ValueError(
            f"unknown sim {name!r}; registered motion backends: {', '.join(names())}. "
            "Register one in legnav_jax.envs.registry.FACTORIES."
        )
    module, factory = FACTORIES[name].split(":")
    return getattr(importlib.import_module(module), factory)(robot, options, cylinders)
