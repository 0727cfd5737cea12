"""Collectives over an optional device axis.

Inside ``shard_map`` the PPO functions take the mesh axis name and reduce over it; on one
device (or outside ``shard_map``) they take None and these are the identity (and index 0).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def pmean(x: Any, axis_name: str | None) -> Any:
    """Mean of the pytree ``x`` over the devices of ``axis_name``; ``x`` when None."""
    return x if axis_name is None else jax.lax.pmean(x, axis_name)


def psum(x: Any, axis_name: str | None) -> Any:
    """Sum of the pytree ``x`` over the devices of ``axis_name``; ``x`` when None."""
    return x if axis_name is None else jax.lax.psum(x, axis_name)


def axis_index(axis_name: str | None) -> jax.Array:
    """[] int32 index of this device along ``axis_name``; 0 when None."""
    return jnp.int32(0) if axis_name is None else jax.lax.axis_index(axis_name)


def global_indices(num_local: int, axis_name: str | None) -> jax.Array:
    """[num_local] int32 global indices of this device's items, when every device holds
    ``num_local`` consecutive ones (device d holds d * num_local onwards)."""
    return axis_index(axis_name) * num_local + jnp.arange(num_local, dtype=jnp.int32)
