"""Training one safety head on labelled rollouts: samples, weighted loss, the jitted loop.

A sample is one step of one episode: the head reads the history ending at that step
(newest first, zeros before the episode's start, as the RMA controller's history starts)
and its label is the step's collision or fall label (:mod:`.labels`); only known steps
are samples. Collisions and falls are rare, so the binary cross-entropy weighs positive
samples by ``pos_weight`` = (negatives / positives) of the training set (capped at
``max_pos_weight``): the two classes then carry equal total weight. Minibatches are drawn
uniformly from the training samples (the seed: batch 1000); Adam (optax). A chunk of
iterations is one jitted ``lax.scan``; the host loop only logs and checkpoints.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from legnav_jax.agents import checkpoint
from legnav_jax.safety import heads
from legnav_jax.safety.heads import FeatureStats, HeadConfig

PAD = heads.FULL.history - 1
"""Zero steps before each padded episode: enough history for the longest head."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation of one head.

    Attributes:
      iterations: minibatch updates (the seed: 145k).
      batch_size: samples per minibatch (the seed's 1000).
      learning_rate: Adam's step size.
      max_pos_weight: cap of the positive-class weight.
      chunk: iterations per jitted call (logging and checkpoint granularity).
      predict_batch: samples per forward pass when scoring.
    """

    iterations: int = 3000
    batch_size: int = 1000
    learning_rate: float = 1e-3
    max_pos_weight: float = 1000.0
    chunk: int = 250
    predict_batch: int = 8192


@struct.dataclass
class SampleSet:
    """Samples of a set of episodes.

    Attributes:
      padded: [E, PAD + T, 42] float32 each episode's pairs after :data:`PAD` zero steps.
      index: [N, 2] int32 (episode, step) of each sample.
      label: [N] float32 0/1.
    """

    padded: jax.Array
    index: jax.Array
    label: jax.Array

    @property
    def size(self) -> int:
        return int(self.index.shape[0])


@struct.dataclass
class HeadState:
    """Training state of one head.

    Attributes:
      params: the head's flax params.
      opt_state: Adam's state.
      iteration: [] int32 updates done.
    """

    params: Any
    opt_state: Any
    iteration: jax.Array


def pad_episodes(pairs: np.ndarray) -> np.ndarray:
    """[E, PAD + T, 42] episodes' pairs (given [T, E, 42]) after :data:`PAD` zero steps."""
    pairs = np.asarray(pairs, np.float32).transpose(1, 0, 2)
    zeros = np.zeros((pairs.shape[0], PAD, pairs.shape[2]), np.float32)
    return np.concatenate([zeros, pairs], axis=1)


def make_samples(padded: np.ndarray, label: np.ndarray, known: np.ndarray) -> SampleSet:
    """The known steps of episodes as samples.

    Args:
      padded: [E, PAD + T, 42] (:func:`pad_episodes`).
      label: [T, E] bool labels.
      known: [T, E] bool, the step is a sample.
    """
    step, episode = np.nonzero(np.asarray(known))
    index = np.stack([episode, step], -1).astype(np.int32)
    return SampleSet(
        padded=jnp.asarray(padded),
        index=jnp.asarray(index),
        label=jnp.asarray(np.asarray(label)[step, episode], jnp.float32),
    )


def feature_stats(pairs: np.ndarray, known: np.ndarray) -> FeatureStats:
    """Mean and std (at least 1e-3) of the pairs [T, E, 42] at known steps [T, E]."""
    chosen = np.asarray(pairs, np.float64)[np.asarray(known)]
    if chosen.shape[0] == 0:
        return FeatureStats.identity()
    return FeatureStats(
        mean=jnp.asarray(chosen.mean(0), jnp.float32),
        std=jnp.asarray(np.maximum(chosen.std(0), 1e-3), jnp.float32),
    )


def histories(padded: jax.Array, index: jax.Array, history: int) -> jax.Array:
    """[n, history, 42] histories ending at samples ``index`` [n, 2], newest first.

    Padded position ``PAD + t`` holds step t, so the history of step t (steps
    ``t - history + 1 .. t``) starts at position ``t + PAD - history + 1``.
    """

    def one(ix):
        start = (ix[1] + PAD - history + 1, 0)
        return jax.lax.dynamic_slice(padded[ix[0]], start, (history, padded.shape[2]))

    return jax.vmap(one)(index)[:, ::-1]


def pos_weight(label: np.ndarray, cap: float) -> float:
    """Negatives over positives of ``label`` [N] (1 when either class is missing), at
    most ``cap``."""
    label = np.asarray(label)
    positives = float(label.sum())
    negatives = float(label.size - positives)
    if positives == 0 or negatives == 0:
        return 1.0
    return float(min(negatives / positives, cap))


def weighted_bce(logits: jax.Array, label: jax.Array, weight_pos: jax.Array) -> jax.Array:
    """[] binary cross-entropy of ``logits`` [n] against ``label`` [n], positives weighted
    by ``weight_pos``, normalised by the total weight."""
    w = jnp.where(label > 0.5, weight_pos, 1.0)
    return jnp.sum(w * optax.sigmoid_binary_cross_entropy(logits, label)) / jnp.sum(w)


def make_optimizer(config: TrainConfig) -> optax.GradientTransformation:
    return optax.adam(config.learning_rate)


def init_state(head: HeadConfig, config: TrainConfig, key: jax.Array) -> HeadState:
    params = heads.init(head, key)
    return HeadState(
        params=params,
        opt_state=make_optimizer(config).init(params),
        iteration=jnp.zeros((), jnp.int32),
    )


def make_chunk(head: HeadConfig, config: TrainConfig) -> Callable:
    """``chunk(state, stats, samples, weight_pos, key) -> (state, mean loss)``: ``config.
    chunk`` updates in one jitted scan."""
    optimizer = make_optimizer(config)

    def loss_fn(params, stats, hist, label, weight_pos):
        return weighted_bce(heads.logits(head, params, stats, hist), label, weight_pos)

    def update(carry, key):
        state, stats, samples, weight_pos = carry
        pick = jax.random.randint(key, (config.batch_size,), 0, samples.index.shape[0])
        hist = histories(samples.padded, samples.index[pick], head.history)
        loss, grads = jax.value_and_grad(loss_fn)(
            state.params, stats, hist, samples.label[pick], weight_pos
        )
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        state = HeadState(
            params=optax.apply_updates(state.params, updates),
            opt_state=opt_state,
            iteration=state.iteration + 1,
        )
        return (state, stats, samples, weight_pos), loss

    @jax.jit
    def chunk(state, stats, samples, weight_pos, key):
        keys = jax.random.split(key, config.chunk)
        (state, _, _, _), losses = jax.lax.scan(update, (state, stats, samples, weight_pos), keys)
        return state, jnp.mean(losses)

    return chunk


def make_predict(head: HeadConfig, config: TrainConfig) -> Callable:
    """``predict(params, stats, padded, index) -> [N]`` probabilities, in batches."""
    size = config.predict_batch

    @jax.jit
    def predict(params, stats, padded, index):
        n = index.shape[0]
        chunks = -(-n // size)
        padded_index = jnp.concatenate(
            [index, jnp.zeros((chunks * size - n, 2), index.dtype)]
        ).reshape(chunks, size, 2)

        def one(ix):
            return heads.probability(head, params, stats, histories(padded, ix, head.history))

        return jax.lax.map(one, padded_index).reshape(-1)[:n]

    return predict


def train_head(
    head: HeadConfig,
    config: TrainConfig,
    stats: FeatureStats,
    samples: SampleSet,
    key: jax.Array,
    run_dir: Path | None = None,
    meta: dict[str, Any] | None = None,
    log: Callable[[str], None] = print,
) -> tuple[HeadState, dict[str, float]]:
    """Trains one head for ``config.iterations`` (rounded up to whole chunks),
    checkpointing into ``run_dir`` when given.

    Returns:
      (state, info): the trained state, and the positive weight, final loss and seconds.
    """
    if samples.size == 0:
        raise ValueError("no training samples: the rollouts have no known steps")
    init_key, run_key = jax.random.split(key)
    state = init_state(head, config, init_key)
    weight_pos = pos_weight(np.asarray(samples.label), config.max_pos_weight)
    chunk = make_chunk(head, config)
    ckpt = checkpoint.Checkpointer(run_dir) if run_dir is not None else None
    started, loss, done = time.perf_counter(), float("nan"), 0
    try:
        while done < config.iterations:
            state, mean_loss = chunk(
                state, stats, samples, jnp.float32(weight_pos), jax.random.fold_in(run_key, done)
            )
            done += config.chunk
            loss = float(mean_loss)
            if not np.isfinite(loss):
                raise FloatingPointError(f"head loss became {loss} at iteration {done}")
            log(f"  iteration {done}: loss {loss:.4f}")
        if ckpt is not None:
            ckpt.save(done, state, {**(meta or {}), "pos_weight": weight_pos})
    finally:
        if ckpt is not None:
            ckpt.close()
    return state, {
        "pos_weight": weight_pos,
        "final_loss": loss,
        "seconds": time.perf_counter() - started,
        "iterations": done,
    }
