"""Clipped surrogate, value clipping, KL and the adaptive learning rate."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import distributions, losses, ppo


def test_surrogate_clips_the_ratio_in_the_direction_of_the_advantage():
    eps = 0.2
    ratio = jnp.array([1.5, 0.5, 1.5, 0.5, 1.1])
    advantage = jnp.array([1.0, 1.0, -1.0, -1.0, 2.0])
    # Per element min(r A, clip(r) A): 1.2, 0.5, -1.5, -0.8, 2.2 -> mean 0.32.
    np.testing.assert_allclose(losses.surrogate_loss(ratio, advantage, eps), -0.32, rtol=1e-6)
    grad = jax.grad(losses.surrogate_loss)(ratio, advantage, eps)
    # Clipped terms (r = 1.5 with A > 0, r = 0.5 with A < 0) have zero gradient; the
    # others pass -A / n.
    np.testing.assert_allclose(grad, [0.0, -0.2, 0.2, 0.0, -0.4], atol=1e-7)


def test_value_loss_clip_keeps_the_pessimistic_error():
    value, old, target = jnp.array([2.0]), jnp.array([0.0]), jnp.array([3.0])
    # Unclipped: 0.5 * (2 - 3)^2 = 0.5; clipped value 0.2: 0.5 * 2.8^2 = 3.92.
    np.testing.assert_allclose(losses.value_loss(value, old, target, None), 0.5)
    np.testing.assert_allclose(losses.value_loss(value, old, target, 0.2), 3.92, rtol=1e-6)


def test_gaussian_kl_zero_for_equal_and_matches_closed_form():
    mean, log_std = jnp.array([0.3, -0.1]), jnp.array([-0.5, 0.2])
    np.testing.assert_allclose(losses.gaussian_kl(mean, log_std, mean, log_std), 0.0, atol=1e-7)
    # 1-D: KL(N(0,1) || N(1,1)) = 0.5.
    np.testing.assert_allclose(
        losses.gaussian_kl(jnp.zeros(1), jnp.zeros(1), jnp.ones(1), jnp.zeros(1)), 0.5
    )


def test_log_prob_matches_scipy_free_closed_form():
    # Standard normal in 1-D at 0: -0.5 log(2 pi).
    np.testing.assert_allclose(
        distributions.gaussian_log_prob(jnp.zeros(1), jnp.zeros(1), jnp.zeros(1)),
        -0.5 * np.log(2 * np.pi),
        rtol=1e-6,
    )


def test_adaptive_lr_follows_legged_gym_rule(tiny_config):
    cfg = dataclasses.replace(tiny_config, desired_kl=0.01)
    lr = jnp.float32(1e-3)
    np.testing.assert_allclose(ppo.adapt_learning_rate(cfg, lr, jnp.float32(0.05)), 1e-3 / 1.5)
    np.testing.assert_allclose(ppo.adapt_learning_rate(cfg, lr, jnp.float32(0.001)), 1.5e-3)
    np.testing.assert_allclose(ppo.adapt_learning_rate(cfg, lr, jnp.float32(0.01)), 1e-3)
    assert ppo.adapt_learning_rate(tiny_config, lr, jnp.float32(1.0)) is lr


def test_bad_config_raises_naming_the_fix():
    with pytest.raises(ValueError, match="multiple of num_minibatches"):
        ppo.PPOConfig(num_envs=6, num_minibatches=4)
