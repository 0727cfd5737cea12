"""The interface every actuation model implements.

An actuation model says how the body velocity a robot achieves differs from the one it
was commanded. Every model has the same functional interface, so the kinematic backend
runs any of them:

    model.init() -> mstate                      # e.g. a command history for latency
    model.apply(mstate, v_cmd, key) -> (mstate, v)

``v_cmd`` and ``v`` are body-frame (vx, vy, wz) in m/s, m/s, rad/s, [3] float32.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax


class ActuationModel(Protocol):
    """Maps commanded body velocity to achieved body velocity, with its own state."""

    def init(self) -> Any:
        """Initial model state (a pytree; ``()`` for memoryless models)."""

    def apply(self, mstate: Any, v_cmd: jax.Array, key: jax.Array) -> tuple[Any, jax.Array]:
        """Achieved velocity [3] for command ``v_cmd`` [3] over one control step."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description, with a ``kind`` field that the registry reads."""
