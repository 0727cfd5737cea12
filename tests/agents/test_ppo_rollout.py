"""The rollout bootstraps truncated steps from the final observation, not the reset one."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from legnav_jax.agents import policy, ppo, rollout
from legnav_jax.envs import toy


@pytest.mark.slow
def test_bootstrap_value_comes_from_the_finished_episode(micro_config, micro_network):
    # Goals 2.5 m away at 0.05 m/s: no success, every episode is truncated after 3 steps.
    env, params = toy.make_env(
        toy.ToyConfig(
            arena_half_size=3.0,
            goal_min_distance=2.5,
            goal_max_distance=2.6,
            max_steps=3,
            max_linear_velocity=0.05,
        )
    )
    config = dataclasses.replace(micro_config, rollout_length=7)
    state = ppo.init_train_state(config, env, micro_network, params, jax.random.PRNGKey(0))
    make_policy = policy.make_inference_fn(micro_network, config.obs_clip)

    def run(params, state, key):
        act = make_policy(state.params, state.obs_stats)
        benv = rollout.batched_env(env)
        return rollout.rollout(benv, params, act, state.actor, key, 7, 7)

    _, tr, last_value, _ = jax.jit(run)(params, state, jax.random.PRNGKey(1))
    truncated, done = np.asarray(tr.truncated), np.asarray(tr.done)
    assert truncated[2].all() and truncated[5].all() and (done == truncated).all()
    # A step's next observation starts a new episode exactly after a truncation.
    np.testing.assert_array_equal(np.asarray(tr.start)[1:], truncated[:-1])
    value, boot = np.asarray(tr.value), np.asarray(tr.bootstrap_value)
    next_value = np.concatenate([value[1:], np.asarray(last_value)[None]])
    # Mid-episode, V(final_obs) is the next step's V(obs) (same observation, same core) ...
    np.testing.assert_allclose(boot[~done], next_value[~done], rtol=1e-5, atol=1e-6)
    # ... but at a truncation it is the value of the finished episode's last observation,
    # not of the new episode's first one (with a reset core).
    assert np.all(np.abs(boot[truncated] - next_value[truncated]) > 1e-6)


@pytest.mark.slow
def test_a_truncated_step_bootstraps_from_its_final_observation(micro_config, micro_network):
    """Step by step: at a truncation the bootstrap value is V(final_obs) with the memory
    after the step, which differs from V of the new episode's first observation."""
    env, params = toy.make_env(toy.ToyConfig(max_steps=2, max_linear_velocity=0.05))
    state = ppo.init_train_state(micro_config, env, micro_network, params, jax.random.PRNGKey(0))
    act = policy.make_inference_fn(micro_network, micro_config.obs_clip)(
        state.params, state.obs_stats
    )
    step = jax.jit(
        lambda carry, key: rollout.rollout_step(
            rollout.batched_env(env), params, act, None, carry, key
        )
    )
    carry = state.actor
    for t in range(2):
        carry, transition = step(carry, jax.random.PRNGKey(t))
    assert np.asarray(transition.truncated).all()
    after = carry.policy.replace(start=np.zeros_like(carry.policy.start))
    final = act(carry.env_state.final_obs, after, None, True)[1].value
    fresh = act(carry.env_state.obs, after, None, True)[1].value
    np.testing.assert_allclose(transition.bootstrap_value, final, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(np.asarray(final) - np.asarray(fresh)) > 1e-6)
