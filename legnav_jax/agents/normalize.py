"""Running mean / variance normalisation of selected observation fields.

Only the fields named (by default the goal and previous action) are normalised; the depth
image is already in [0, 1] and is passed through. Statistics are merged with the
parallel-variance formula (Chan et al.), and across devices through ``psum`` when an axis
name is given, so data-parallel training keeps one set of statistics.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents import collectives


@struct.dataclass
class RunningStats:
    """Running statistics of named observation fields.

    Attributes:
      mean: field name -> [D] float32 running mean.
      var: field name -> [D] float32 running (population) variance.
      count: [] float32 number of samples merged so far.
    """

    mean: dict[str, jax.Array]
    var: dict[str, jax.Array]
    count: jax.Array


def _check_fields(obs: Any, fields: tuple[str, ...]) -> None:
    missing = [f for f in fields if not hasattr(obs, f)]
    if missing:
        raise ValueError(
            f"observation {type(obs).__name__} has no field(s) {missing} to normalise; "
            "set PPOConfig.normalize_fields to names of its vector fields"
        )


def init_stats(obs: Any, fields: tuple[str, ...]) -> RunningStats:
    """Empty statistics (mean 0, variance 1, count 0) for ``fields`` of one observation.

    Args:
      obs: a single (unbatched) observation, or its ``jax.eval_shape``.
      fields: attribute names of the vector fields to normalise.
    """
    _check_fields(obs, fields)
    mean = {f: jnp.zeros(getattr(obs, f).shape[-1:], jnp.float32) for f in fields}
    var = {f: jnp.ones(getattr(obs, f).shape[-1:], jnp.float32) for f in fields}
    return RunningStats(mean=mean, var=var, count=jnp.float32(0.0))


def update_stats(stats: RunningStats, obs: Any, axis_name: str | None = None) -> RunningStats:
    """Merges a batch of observations into the statistics.

    Args:
      stats: current statistics.
      obs: observations whose normalised fields have shape [..., D] (any leading axes).
      axis_name: mapped device axis to merge across (inside ``shard_map``), or None.

    Returns:
      Updated statistics; identical on every device.
    """
    new_mean, new_var = {}, {}
    count = None
    for name, old_mean in stats.mean.items():
        x = getattr(obs, name).reshape(-1, old_mean.shape[-1]).astype(jnp.float32)
        n = collectives.psum(jnp.float32(x.shape[0]), axis_name)
        batch_mean = collectives.psum(jnp.sum(x, axis=0), axis_name) / n
        batch_var = collectives.psum(jnp.sum(jnp.square(x - batch_mean), axis=0), axis_name) / n
        total = stats.count + n
        delta = batch_mean - old_mean
        new_mean[name] = old_mean + delta * n / total
        m2 = stats.var[name] * stats.count + batch_var * n + delta**2 * stats.count * n / total
        new_var[name] = m2 / total
        count = total
    if count is None:
        return stats
    return RunningStats(mean=new_mean, var=new_var, count=count)


def normalize(stats: RunningStats, obs: Any, clip: float = 5.0, eps: float = 1e-8) -> Any:
    """Returns ``obs`` with its named fields standardised and clipped to [-clip, clip].

    Fields broadcast over any leading batch axes; other fields are unchanged.
    """
    changes = {
        name: jnp.clip(
            (getattr(obs, name) - stats.mean[name]) * jax.lax.rsqrt(stats.var[name] + eps),
            -clip,
            clip,
        )
        for name in stats.mean
    }
    return obs.replace(**changes)
