"""Moving an evaluation's unfinished episodes into a smaller batch.

An evaluation steps its whole batch until the slowest episode ends (:func:`~legnav_jax.
agents.acting.advance`), but most episodes end long before: the A1 PointNav policies'
episodes in our A1's MJX model last about 42 of the 326 steps a batch may run. Where the
simulator's step costs less for a smaller batch (MJX on a GPU: 2.6 times less for 220
robots than for 1,320), the unfinished episodes can go on in a batch of their own.
Between two pieces of an evaluation, :func:`group_size` picks the batch that still holds
every unfinished episode, :func:`rows` names the episodes that go into it, :func:`take`
moves them there and :func:`put` writes them back into the full batch (before it is
saved or reported).

A batch of K policies evaluated together (:func:`~legnav_jax.agents.policy.grouped_agent`)
holds K blocks of G episodes; it shrinks block by block, so that policy k still acts in
block k. The sizes a block goes through are G halved again and again (rounded up), the
same in every call, so that a resumed evaluation finds its programs compiled for them in
the compilation cache.

An episode's steps depend only on its own state and keys (its sampling keys are folded
from its index, :func:`~legnav_jax.agents.acting.episode_step`), so it runs the same in
either batch, up to the rounding of the simulator's and the network's batched arithmetic.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax.agents.acting import EvalCarry


def halvings(size: int) -> list[int]:
    """``size`` halved again and again, rounded up, down to 1: [220, 110, 55, 28, ..., 1]."""
    if size < 1:
        raise ValueError(f"a block must hold at least one episode, got {size}")
    sizes = [size]
    while sizes[-1] > 1:
        sizes.append(-(-sizes[-1] // 2))
    return sizes


def group_size(finished: np.ndarray, groups: int, current: int, floor: int) -> int:
    """The smallest block of :func:`halvings` of the batch's block size that holds every
    unfinished episode of each block and keeps the batch at ``floor`` environments or more.

    Args:
      finished: [K * G] bool, the full batch's ended episodes (block k is
        ``[k G, (k + 1) G)``).
      groups: K, the blocks (policies evaluated together).
      current: the block size the evaluation runs at now (G, or one of its halvings).
      floor: the fewest environments a batch is shrunk to.

    Returns:
      The block size to run the next piece at (``current`` when none smaller fits).
    """
    finished = np.asarray(finished, bool)
    if finished.ndim != 1 or finished.shape[0] % groups:
        raise ValueError(
            f"finished must be [K * G] with K = {groups} blocks, got shape {finished.shape}"
        )
    full = finished.shape[0] // groups
    running = int((~finished.reshape(groups, full)).sum(axis=1).max())
    fits = [n for n in halvings(full) if n <= current and n >= running and groups * n >= floor]
    return min(fits, default=current)


def rows(finished: np.ndarray, groups: int, size: int) -> np.ndarray:
    """[K * size] int32: the full batch's rows that go into a batch of blocks of ``size``.

    Block k takes its unfinished episodes first, in order, then finished ones of its own
    block to fill up (they keep stepping, but their recorded results no longer change);
    no row is taken twice, so :func:`put` writes each back once.

    Raises:
      ValueError: a block has more unfinished episodes than ``size``.
    """
    finished = np.asarray(finished, bool)
    full = finished.shape[0] // groups
    picked = []
    for k, block in enumerate(finished.reshape(groups, full)):
        running, ended = np.flatnonzero(~block), np.flatnonzero(block)
        if running.size > size:
            raise ValueError(
                f"block {k} has {running.size} unfinished episodes, more than the {size} "
                "its new batch holds"
            )
        picked.append(k * full + np.concatenate([running, ended[: size - running.size]]))
    return np.concatenate(picked).astype(np.int32)


def _carry_axes(carry: EvalCarry, policy_axes: Any) -> Any:
    """The batch axis of every leaf of ``carry``: 0 except in the policy's carry."""
    zeros = jax.tree_util.tree_map(lambda _: 0, carry)
    actor = zeros.actor.replace(policy=policy_axes)
    return zeros.replace(actor=actor)


def _is_axis(x: Any) -> bool:
    return x is None or isinstance(x, int)


def take(carry: EvalCarry, index: jax.Array, policy_axes: Any) -> EvalCarry:
    """The episodes at rows ``index`` ([n] int32) of ``carry``: a carry of batch n.

    Args:
      policy_axes: :func:`~legnav_jax.agents.policy.batch_axes` of the policy's carry.
    """

    def pick(axis: int | None, x: jax.Array) -> jax.Array:
        return x if axis is None else jnp.take(x, index, axis=axis)

    axes = _carry_axes(carry, policy_axes)
    return jax.tree_util.tree_map(pick, axes, carry, is_leaf=_is_axis)


def put(carry: EvalCarry, index: jax.Array, part: EvalCarry, policy_axes: Any) -> EvalCarry:
    """``carry`` with rows ``index`` replaced by ``part`` (a batch :func:`take` made and
    the evaluation stepped on)."""

    def write(axis: int | None, x: jax.Array, y: jax.Array) -> jax.Array:
        if axis is None:
            return y
        moved = jnp.moveaxis(x, axis, 0).at[index].set(jnp.moveaxis(y, axis, 0))
        return jnp.moveaxis(moved, 0, axis)

    axes = _carry_axes(carry, policy_axes)
    return jax.tree_util.tree_map(write, axes, carry, part, is_leaf=_is_axis)
