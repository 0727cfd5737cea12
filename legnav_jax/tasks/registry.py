"""Environments by name: ``make(name, run, split, num_scenes) -> (env, params)``.

What ``python -m legnav_jax.train --env NAME`` and ``eval`` build. An environment module
provides ``make_for_run(run, split, num_scenes) -> (env, params)``, where ``run`` is the
run's config (``legnav_jax.train.TrainConfig``; the environment reads the fields that
concern it, such as ``robot``, ``sim``, ``noise``, ``controller``, ``seed``) and
``split`` / ``num_scenes`` select its episodes (training or evaluation). The
environment implements :class:`~legnav_jax.envs.types.EvalEnv`. Registering one is one
line in :data:`FACTORIES`; modules are imported only when asked for.
"""

from __future__ import annotations

import importlib
from typing import Any

from legnav_jax.envs.types import EvalEnv

FACTORIES: dict[str, str] = {
    "locomotion": "legnav_jax.tasks.locomotion:make_for_run",
    "pointnav": "legnav_jax.tasks.pointnav:make_for_run",
    "toy": "legnav_jax.envs.toy:make_for_run",
}
"""Registered environments: name -> ``"module:factory"``."""


def names() -> tuple[str, ...]:
    """The registered environment names."""
    return tuple(sorted(FACTORIES))


def make(
    name: str, run: Any, split: str = "train", num_scenes: int | None = None
) -> tuple[EvalEnv, Any]:
    """The environment ``name`` for a run, and its params.

    Raises:
      ValueError: the environment is not registered (the message lists the known ones),
        or it refuses the run's settings.
    """
    if name not in FACTORIES:
        raise ValueError(
            f"unknown env {name!r}; registered environments: {', '.join(names())}. "
            "Register one in legnav_jax.tasks.registry.FACTORIES."
        )
    module, factory = FACTORIES[name].split(":")
    return getattr(importlib.import_module(module), factory)(run, split, num_scenes)
