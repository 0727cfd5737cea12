"""The advisor's labels: pure functions checked on hand-built flags, and on two scripted
MJX episodes of the RMA walking policy (A1): a walk into a wall, and a fall on ice with a
heavy payload and weak motors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.safety import data, labels


def _flags(steps, collided=(), fell_from=None, invalid_from=None):
    c = np.zeros(steps, bool)
    c[list(collided)] = True
    f = np.zeros(steps, bool)
    if fell_from is not None:
        f[fell_from:] = True  # fallen robots stay fallen
    i = np.zeros(steps, bool)
    if invalid_from is not None:
        i[invalid_from:] = True
    return jnp.asarray(c), jnp.asarray(f), jnp.asarray(i)


def test_fall_labels_mark_the_100_steps_before_the_fall():
    c, f, i = _flags(300, collided=(10, 11, 12), fell_from=150)
    lab = labels.label_episode(c, f, i)
    t = np.arange(300)
    # Fall at 150: positive on [50, 150] (101 steps: the 100 before it and itself).
    np.testing.assert_array_equal(lab.fall, (t >= 50) & (t <= 150))
    np.testing.assert_array_equal(lab.fall_known, t <= 150)  # nothing after the fall
    np.testing.assert_array_equal(lab.collision, np.isin(t, (10, 11, 12)))
    np.testing.assert_array_equal(lab.collision_known, t <= 150)
    assert int(lab.fall_step) == 150 and int(lab.end_step) == 300


def test_a_fall_near_the_start_clips_its_window_and_no_fall_censors_the_end():
    lab = labels.label_episode(*_flags(300, fell_from=30))
    np.testing.assert_array_equal(np.nonzero(np.asarray(lab.fall))[0], np.arange(31))
    # No fall: negatives, but the last 100 steps could precede a fall after the episode.
    lab = labels.label_episode(*_flags(300))
    assert not np.asarray(lab.fall).any()
    np.testing.assert_array_equal(lab.fall_known, np.arange(300) < 200)
    assert np.asarray(lab.collision_known).all()


def test_a_non_finite_state_ends_what_is_known_and_a_later_fall_does_not_count():
    lab = labels.label_episode(*_flags(300, collided=(5, 60), fell_from=80, invalid_from=40))
    t = np.arange(300)
    assert int(lab.fall_step) == 300 and int(lab.end_step) == 40
    np.testing.assert_array_equal(lab.collision_known, t < 40)
    np.testing.assert_array_equal(lab.collision, t == 5)
    assert not np.asarray(lab.fall).any()
    # Without a fall before it, no step is within 100 of a known end: all censored.
    assert not np.asarray(lab.fall_known).any()


def test_labels_jit_batch_and_leave_their_inputs_alone():
    c, f, i = _flags(300, collided=(3,), fell_from=120)
    before = np.asarray(f).copy()
    eager = labels.label_episode(c, f, i)
    jitted = jax.jit(labels.label_episode, static_argnums=3)(c, f, i, labels.FALL_HORIZON)
    for a, b in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(f, before)
    c2, f2, i2 = _flags(300, fell_from=200)
    batch = labels.label_batch(jnp.stack([c, c2], 1), jnp.stack([f, f2], 1), jnp.stack([i, i2], 1))
    assert batch.fall.shape == (300, 2) and batch.fall_step.shape == (2,)
    np.testing.assert_array_equal(batch.fall[:, 0], eager.fall)
    np.testing.assert_array_equal(batch.fall_step, [120, 200])


STEPS = 150
WALL_GAP = 0.35  # m from the start to the wall's face, straight ahead


@pytest.fixture(scope="module")
def scripted():
    """Two A1 episodes under the RMA walking policy (resampling off): 0 walks at 0.5 m/s
    into a tall box whose face is 0.35 m ahead on good ground; 1 walks at 1 m/s on ice
    (friction 0.1) with a 6 kg payload and its motors at 60%, in the open."""
    cfg = data.CollectConfig(rma_weights=data.DEFAULT_RMA_WEIGHTS, steps=STEPS, resample_prob=0.0)
    col = data.make(cfg)
    params = col.default_params()
    base = col.draw_conditions(params, jax.random.key(0), 2)
    c = 0.5 * col.robot.config.terrain_size
    factors = base.factors.replace(
        friction=jnp.array([1.1, 0.1]),
        payload=jnp.array([1.2, 6.0]),
        payload_pos=jnp.zeros((2, 2)),
        terrain_scale=jnp.array([0.01, 0.01]),
        motor_strength=jnp.array([1.0, 0.6])[:, None] * jnp.ones((2, 12)),
    )
    park = col.parked()
    wall = park.at[0].set(jnp.array([c + WALL_GAP + 0.1, c, 0.5, 0.1, 0.5, 0.5]))
    cond = base.replace(
        factors=factors,
        command=jnp.array([[0.5, 0.0], [1.0, 0.0]]),
        pose=jnp.array([[c, c, 0.0], [c, c, 0.0]]),
        obstacles=jnp.stack([wall, park]),
        used=jnp.zeros((2, 4), bool).at[0, 0].set(True),
        low=jnp.zeros((2, 4), bool),
    )
    rec = jax.jit(col.rollout)(params, cond, jax.random.key(1))
    lab = labels.label_batch(rec.collided, rec.fell, rec.invalid)
    return jax.device_get(rec), jax.device_get(lab), c


@pytest.mark.slow
def test_a_walk_into_a_wall_is_labelled_at_its_contact_steps(scripted):
    rec, lab, c = scripted
    contact = np.asarray(rec.collided[:, 0])
    assert contact.any() and not contact[:10].any()
    first = int(np.argmax(contact))
    # The robot's front (trunk plus legs, the footprint's half length) is at the face.
    front = rec.pose[first, 0, 0] - c + 0.5 * robots.load("a1").footprint.length
    assert WALL_GAP - 0.1 < front < WALL_GAP + 0.15, front
    alive = np.asarray(lab.collision_known[:, 0])
    np.testing.assert_array_equal(lab.collision[:, 0], contact & alive)
    assert not np.asarray(rec.collided[:, 1]).any()  # nothing to touch in the open
    assert np.all(np.isfinite(rec.pair)) and not np.asarray(rec.invalid).any()


@pytest.mark.slow
def test_a_fall_on_ice_with_payload_sets_the_100_steps_before_it(scripted):
    rec, lab, _ = scripted
    f = int(lab.fall_step[1])
    assert 0 < f < STEPS, "the weak robot on ice must fall within the episode"
    assert rec.fell[f, 1] and not np.asarray(rec.fell[:f, 1]).any()
    t = np.arange(STEPS)
    np.testing.assert_array_equal(lab.fall[:, 1], (t >= f - 100) & (t <= f))
    np.testing.assert_array_equal(lab.fall_known[:, 1], t <= f)
