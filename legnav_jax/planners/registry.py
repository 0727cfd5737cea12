"""Scripted planners by name: ``make(name, env, params) -> Agent``.

A planner is a policy function over PointNav observations (``act(obs, carry, keys,
deterministic)``, as a learned policy's), made from the environment's params and the
planner's own arrays, so ``python -m legnav_jax.eval --planner NAME`` runs it through the
same loop as a trained checkpoint, with its arrays passed to the jitted loop as arguments
(not baked into it as constants). A planner module provides ``make_planner(env, params)
-> Agent``; registering one is one line in :data:`FACTORIES`, imported only when asked
for.
"""

from __future__ import annotations

import importlib
from typing import Any

from legnav_jax.agents.policy import Agent

FACTORIES: dict[str, str] = {
    "oracle": "legnav_jax.planners.oracle:make_planner",
    "visual": "legnav_jax.planners.visual:make_planner",
    "discrete": "legnav_jax.planners.discrete:make_planner",
    "costmap": "legnav_jax.planners.costmap:make_planner",
}
"""Registered planners: name -> ``"module:factory"``. A module may declare the seconds
per action it is made for as ``CONTROL_DT`` (default: the task's 1 s)."""


def names() -> tuple[str, ...]:
    """The registered planner names."""
    return tuple(sorted(FACTORIES))


def _module(name: str) -> tuple[Any, str]:
    if name not in FACTORIES:
        raise ValueError(
            f"unknown planner {name!r}; registered planners: {', '.join(names())}. "
            "Register one in legnav_jax.planners.registry.FACTORIES."
        )
    module, factory = FACTORIES[name].split(":")
    return importlib.import_module(module), factory


def control_dt(name: str, default: float = 1.0) -> float:
    """Seconds per action the planner ``name`` is made for (its ``CONTROL_DT``)."""
    module, _ = _module(name)
    return float(getattr(module, "CONTROL_DT", default))


def make(name: str, env: Any, params: Any) -> Agent:
    """The planner ``name`` for an environment and its params.

    Raises:
      ValueError: the planner is not registered (the message lists the known ones).
    """
    module, factory = _module(name)
    return getattr(module, factory)(env, params)
