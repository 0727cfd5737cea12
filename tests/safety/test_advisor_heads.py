"""The advisor's heads have the seed's shapes and run under jit and vmap; training on a
separable toy set lowers the loss; the metrics agree with hand-computed values."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.safety import heads, metrics
from legnav_jax.safety import train as train_lib


def _count(params) -> int:
    return sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(params))


def test_heads_have_the_seeds_shape():
    # Full: linear 42 -> 32 per step; conv k8 s4, k5 s1, k5 s1 (32 channels) over 50 steps
    # (50 -> 11 -> 7 -> 3); flatten 3 x 32 -> 1 logit.
    assert heads.FULL.conv_lengths == (11, 7, 3)
    convs = (8 * 32 * 32 + 32) + 2 * (5 * 32 * 32 + 32)
    full = heads.init(heads.FULL, jax.random.key(0))
    assert _count(full) == (42 * 32 + 32) + convs + (96 + 1)
    # Light: 20 steps, k4 s2, k3 s1, k3 s1 (20 -> 9 -> 7 -> 5); flatten 5 x 32 -> 1.
    assert heads.LIGHT.conv_lengths == (9, 7, 5)
    light = heads.init(heads.LIGHT, jax.random.key(0))
    convs = (4 * 32 * 32 + 32) + 2 * (3 * 32 * 32 + 32)
    assert _count(light) == (42 * 32 + 32) + convs + (160 + 1)
    with pytest.raises(ValueError, match="leave no step"):
        heads.HeadConfig(history=10)


@pytest.mark.parametrize("name", ["full", "light"])
def test_heads_run_under_jit_and_vmap(name):
    cfg = heads.VARIANTS[name]
    params = heads.init(cfg, jax.random.key(1))
    stats = heads.FeatureStats.identity()
    history = jax.random.normal(jax.random.key(2), (3, 50, 42))
    batched = heads.probability(cfg, params, stats, history)
    jitted = jax.jit(lambda h: heads.probability(cfg, params, stats, h))(history)
    mapped = jax.jit(jax.vmap(lambda h: heads.probability(cfg, params, stats, h)))(history)
    assert batched.shape == (3,) and jnp.all((batched > 0) & (batched < 1))
    np.testing.assert_allclose(jitted, batched, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(mapped, batched, rtol=1e-5, atol=1e-6)
    # The light head reads only the newest 20 steps (index 0 is the newest).
    changed = history.at[:, 30:].set(0.0)
    same = heads.probability(cfg, params, stats, changed)
    if name == "light":
        np.testing.assert_allclose(same, batched, rtol=1e-6)
    else:
        assert not np.allclose(same, batched)


def test_histories_slice_the_newest_steps_first():
    # Pairs whose every feature is the step number: step t's history is t, t-1, ...
    steps = np.arange(1, 11, dtype=np.float32)  # steps 0..9 hold 1..10
    pairs = np.broadcast_to(steps[:, None, None], (10, 2, 42))
    padded = jnp.asarray(train_lib.pad_episodes(pairs))
    hist = train_lib.histories(padded, jnp.asarray([[1, 4], [0, 0]], jnp.int32), 20)
    np.testing.assert_array_equal(hist[0, :6, 0], [5, 4, 3, 2, 1, 0])
    np.testing.assert_array_equal(hist[1, :2, 0], [1, 0])  # zeros before the start


def test_training_on_a_separable_set_lowers_the_weighted_loss():
    # Positives (1 in 10) have a large first feature at the newest step.
    rng = np.random.default_rng(0)
    pairs = rng.normal(size=(40, 8, 42)).astype(np.float32)
    label = rng.uniform(size=(40, 8)) < 0.1
    pairs[..., 0] += 4.0 * label
    known = np.ones((40, 8), bool)
    samples = train_lib.make_samples(train_lib.pad_episodes(pairs), label, known)
    assert train_lib.pos_weight(np.asarray(samples.label), 1000.0) == pytest.approx(
        (~label).sum() / label.sum()
    )
    cfg = train_lib.TrainConfig(iterations=120, batch_size=64, chunk=40, learning_rate=3e-3)
    stats = train_lib.feature_stats(pairs, known)
    lines = []
    state, info = train_lib.train_head(
        heads.LIGHT, cfg, stats, samples, jax.random.key(0), log=lines.append
    )
    losses = [float(x.split()[-1]) for x in lines]
    assert losses[-1] < 0.5 * losses[0], losses
    prob = train_lib.make_predict(heads.LIGHT, cfg)(
        state.params, stats, samples.padded, samples.index
    )
    assert metrics.roc_auc(np.asarray(prob), np.asarray(samples.label) > 0.5) > 0.9
    assert info["iterations"] == 120


def test_metrics_match_hand_counts():
    # AUC: positives (0.35, 0.8) against negatives (0.1, 0.4): pairs won 3 of 4.
    assert metrics.roc_auc(np.array([0.1, 0.4, 0.35, 0.8]), np.array([0, 0, 1, 1])) == 0.75
    assert metrics.roc_auc(np.array([0.5, 0.5]), np.array([0, 1])) == 0.5
    s = metrics.binary_scores(np.array([0.9, 0.6, 0.2, 0.7]), np.array([1, 0, 1, 1]), 0.5)
    # Predicted 0.9, 0.6, 0.7: tp 2, fp 1, fn 1.
    assert s["precision"] == pytest.approx(2 / 3) and s["recall"] == pytest.approx(2 / 3)
    best = metrics.recall_at_precision(np.array([0.9, 0.8, 0.7, 0.1]), np.array([1, 1, 0, 1]), 0.8)
    assert best["recall"] == pytest.approx(2 / 3) and best["threshold"] == pytest.approx(0.8)
    # Falls at steps 150 (warned from 90: 0.6 s ahead) and 40 (never warned) of 200.
    prob = np.zeros((200, 3))
    prob[90:151, 0] = 0.9
    prob[:, 2] = 0.9  # episode 2 never falls: its warnings are false positives, no lead
    lead = metrics.fall_lead_times(prob, np.array([150, 40, 200]), 100)
    assert lead["falls"] == 2 and lead["warned"] == 0.5
    assert lead["lead_median_s"] == pytest.approx(0.6) and lead["warned_0p5s"] == 0.5
