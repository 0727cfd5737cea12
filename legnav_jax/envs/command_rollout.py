"""Driving a motion backend with velocity-command sequences, in batches, on open ground.

The open-loop rollouts that controller tests, the tracking statistics
(``python -m legnav_jax.tracking``) and the discrepancy logs (``discrepancy collect``)
share: every robot of a batch starts standing at the origin and holds its command of
each navigation step; the poses after every step give the measured body velocity.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from legnav_jax.scenes.types import PAD_BOX


@struct.dataclass
class Rollout:
    """A batch of navigation-step rollouts.

    Attributes:
      poses: [B, S + 1, 3] (x, y, yaw) before the first and after every step.
      fell: [B, S] bool, the step ended in (or passed through) a fall.
      collided: [B, S] bool.
      invalid: [B, S] bool.
    """

    poses: jax.Array
    fell: jax.Array
    collided: jax.Array
    invalid: jax.Array


def batched_start(
    backend: Any, params: Any, boxes: jax.Array, batch: int, start: jax.Array | None = None
) -> Any:
    """``batch`` copies of the backend state standing at ``start`` ([3] x, y, yaw; default
    the origin), batched on axis 0.

    Every leaf has the batch axis, so a scan over ``batched_move`` carries batched values
    from its first step. A vmapped function that scans ``move`` from an unbatched start
    instead makes jax's scan batching rule re-batch the traced MJX step until it finds
    which carries are batched (A1 + Raibert, 5 x 20 s on a 2-core CPU: tracing
    21.5 s -> 16.3 s, running 7.3 s -> 5.3 s).
    """
    key = jax.random.key(0)
    pose = jnp.zeros(3, jnp.float32) if start is None else jnp.asarray(start, jnp.float32)
    return jax.vmap(lambda _: backend.init(params, key, boxes, pose))(jnp.arange(batch))


def batched_move(backend: Any, params: Any) -> Callable[[Any, jax.Array], tuple[Any, Any]]:
    """``move`` of a batch: (states [B], commands [B, 3]) -> (states [B], Motion [B])."""
    key = jax.random.key(0)
    return jax.vmap(lambda state, v: backend.move(params, state, v, key))


def rollout(
    backend: Any,
    params: Any,
    boxes: jax.Array,
    commands: jax.Array,
    start: jax.Array | None = None,
) -> Rollout:
    """Runs commands [B, S, 3] (m/s, m/s, rad/s) from standing at ``start``; jittable.

    Args:
      backend: a MotionBackend (e.g. ``legnav_jax.envs.dynamic.make(robot)``).
      params: its params, shared by the batch.
      boxes: [N, 6] obstacle rows (or [N, 4] boxes), shared by the batch.
      commands: [B, S, 3] velocity command of every step.
      start: [3] (x, y, yaw) every robot starts standing at (default the origin).

    Returns:
      The batch's Rollout.
    """
    batch = commands.shape[0]
    state = batched_start(backend, params, boxes, batch, start)
    _, motion = jax.lax.scan(batched_move(backend, params), state, jnp.swapaxes(commands, 0, 1))
    motion = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), motion)
    first = jax.vmap(backend.pose)(state)[:, None]
    poses = jnp.concatenate([first, motion.pose], 1)
    return Rollout(poses, motion.fell, motion.collided, motion.invalid)


def flat_ground_boxes(count: int = 48) -> jax.Array:
    """[count, 4] scene boxes that are all padding: flat ground, no walls."""
    return jnp.asarray(np.tile(PAD_BOX[:4], (count, 1)))


def rollout_in_chunks(
    backend: Any,
    make_commands: Callable[[jax.Array], jax.Array],
    num_episodes: int,
    batch: int,
    seed: int,
) -> tuple[np.ndarray, Rollout]:
    """Rolls out ``num_episodes`` on flat ground, one jitted batch of commands at a time.

    Args:
      backend: a MotionBackend; its default params are used.
      make_commands: key -> [batch, S, 3] commands of one chunk.
      num_episodes: episodes wanted; the last chunk's surplus is dropped.
      batch: episodes per chunk.
      seed: PRNG seed; chunk k draws its commands from the k-th split of it.

    Returns:
      (commands [E, S, 3], Rollout of [E, ...] host arrays), E = ``num_episodes``.
    """
    params = backend.default_params()
    boxes = flat_ground_boxes()
    run = jax.jit(lambda c: rollout(backend, params, boxes, c))
    cmds, runs = [], []
    for key in jax.random.split(jax.random.key(seed), -(-num_episodes // batch)):
        c = make_commands(key)
        cmds.append(np.asarray(c))
        runs.append(jax.device_get(run(c)))

    def first(*chunks: np.ndarray) -> np.ndarray:
        return np.concatenate(chunks)[:num_episodes]

    return first(*cmds), jax.tree_util.tree_map(first, *runs)


def body_velocity(poses: np.ndarray, dt: float) -> np.ndarray:
    """Mean body-frame velocity of every step from poses [..., S + 1, 3]; [..., S, 3].

    The displacement of a step is expressed in the heading at its start; the yaw change is
    wrapped to (-pi, pi].
    """
    start, end = poses[..., :-1, :], poses[..., 1:, :]
    d = end[..., :2] - start[..., :2]
    c, s = np.cos(start[..., 2]), np.sin(start[..., 2])
    forward = c * d[..., 0] + s * d[..., 1]
    lateral = -s * d[..., 0] + c * d[..., 1]
    dyaw = np.angle(np.exp(1j * (end[..., 2] - start[..., 2])))
    return np.stack([forward, lateral, dyaw], -1) / dt


def random_commands(
    key: jax.Array, limits: tuple[float, float, float], batch: int, steps: int
) -> jax.Array:
    """[B, S, 3] commands uniform in [-limit, limit] per axis, held for the S steps."""
    cmd = jax.random.uniform(key, (batch, 1, 3), minval=-1.0, maxval=1.0) * jnp.asarray(limits)
    return jnp.broadcast_to(cmd, (batch, steps, 3)).astype(jnp.float32)
