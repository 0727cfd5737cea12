"""Networks by kind: a run's network config names its kind, and this registry builds it.

``KINDS[kind] = "module:ConfigClass:factory"``: the config dataclass (stored in
checkpoints, with its ``kind`` field) and the factory ``(config, action_size) ->
Network`` that PPO is handed. A new network is one line here.
"""

from __future__ import annotations

import importlib
from typing import Any

from legnav_jax.agents.policy import Network

KINDS: dict[str, str] = {
    "actor_critic": "legnav_jax.agents.networks:NetworkConfig:make_network",
    "rma": "legnav_jax.agents.rma.networks:RMANetworkConfig:make_network",
}
"""Registered network kinds."""


def _entry(kind: str) -> tuple[Any, Any]:
    if kind not in KINDS:
        raise ValueError(f"unknown network kind {kind!r}; registered kinds: {', '.join(KINDS)}")
    module, config_class, factory = KINDS[kind].split(":")
    mod = importlib.import_module(module)
    return getattr(mod, config_class), getattr(mod, factory)


def config_class(kind: str) -> type:
    """The config dataclass of network kind ``kind``."""
    return _entry(kind)[0]


def config_from_dict(data: dict[str, Any]) -> Any:
    """A network config from its stored dict (lists back to tuples); a dict without
    ``kind`` is the navigation network's, as stored before kinds existed, and one of the
    navigation network without ``precision`` was trained at JAX's default precision
    (``networks.STORED_WITHOUT_PRECISION``), whatever the default is now."""
    data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    kind = data.get("kind", "actor_critic")
    if kind == "actor_critic" and "precision" not in data:
        from legnav_jax.agents import networks

        data["precision"] = networks.STORED_WITHOUT_PRECISION
    return config_class(kind)(**data)


def make(config: Any, action_size: int) -> Network:
    """The network of ``config`` (its ``kind``) for ``action_size`` actions."""
    return _entry(config.kind)[1](config, action_size)
