"""The episode loop shared by training rollouts, evaluation and planners: one policy
function, metrics recorded at each episode's first end, early stopping that changes
nothing."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import acting, normalize, policy
from legnav_jax.envs import toy

EPISODES = jnp.arange(12, dtype=jnp.int32)


def _homing(obs, carry, keys, deterministic=False):
    """A scripted toy policy: turn towards the goal, drive when facing it."""
    del keys, deterministic
    bearing = jnp.arctan2(obs.goal[:, 2], obs.goal[:, 1])
    forward = jnp.where(jnp.abs(bearing) < 0.3, 1.0, 0.0)
    action = jnp.stack([forward, jnp.zeros_like(forward), jnp.clip(bearing / 0.6, -1, 1)], -1)
    zero = jnp.zeros(action.shape[:1])
    step = policy.PolicyStep(action, zero, action, jnp.zeros_like(action), zero)
    return carry.replace(start=jnp.zeros_like(carry.start)), step


def _carry(n):
    return policy.PolicyCarry(core=(), start=jnp.ones(n, bool))


def test_each_episode_is_recorded_at_its_first_end():
    env, params = toy.make_env()
    metrics = jax.jit(functools.partial(acting.evaluate, env, act=_homing, deterministic=True))(
        params, policy=_carry(EPISODES.shape[0]), episodes=EPISODES, key=jax.random.key(0)
    )
    # The same episodes stepped one by one in Python, stopping at the first done.
    carry, _ = acting.start_episodes(
        env, params, _carry(EPISODES.shape[0]), EPISODES, jax.random.key(0)
    )
    state = carry.actor.env_state
    lengths = []
    for i in range(EPISODES.shape[0]):
        single = jax.tree_util.tree_map(lambda x, i=i: x[i : i + 1], state)
        p = _carry(1)
        for _ in range(env.max_steps):
            p, step = _homing(single.obs, p, None)
            single = jax.vmap(env.step, (None, 0, 0))(params, single, step.action)
            if bool(single.done[0]):
                break
        lengths.append(float(single.metrics.episode_length[0]))
        assert float(metrics.success[i]) == float(single.metrics.success[0])
        assert float(metrics.spl[i]) == float(single.metrics.spl[0])
    np.testing.assert_array_equal(np.asarray(metrics.episode_length), lengths)
    # Successes end early; the loop must not have overwritten them with later steps.
    assert 0 < min(lengths) < env.max_steps and float(jnp.mean(metrics.success)) > 0.5


def test_stopping_when_every_episode_has_ended_changes_nothing():
    env, params = toy.make_env()
    n = EPISODES.shape[0]
    early = acting.evaluate(env, params, _homing, _carry(n), EPISODES, jax.random.key(1), True)
    carry, keys = acting.start_episodes(env, params, _carry(n), EPISODES, jax.random.key(1))

    def body(carry, key):
        return acting.episode_step(env, params, _homing, True, carry, key), None

    carry, _ = jax.lax.scan(body, carry, keys)
    jax.tree_util.tree_map(np.testing.assert_array_equal, early, carry.result)


@pytest.mark.slow
def test_a_learned_policy_runs_in_the_same_loop_and_samples_only_when_asked(micro_network):
    env, params = toy.make_env()
    n = EPISODES.shape[0]
    obs = jax.tree_util.tree_map(lambda x: x[None], env.reset(params, jax.random.key(0)).obs)
    weights = micro_network.init(jax.random.key(2), obs)
    stats = normalize.init_stats(jax.tree_util.tree_map(lambda x: x[0], obs), ("goal",))
    act = policy.make_inference_fn(micro_network, 5.0)(weights, stats)
    carry = policy.initial_carry(micro_network, n)
    run = jax.jit(functools.partial(acting.evaluate, env, act=act), static_argnames="deterministic")
    mean_a = run(params, policy=carry, episodes=EPISODES, key=jax.random.key(3), deterministic=True)
    mean_b = run(params, policy=carry, episodes=EPISODES, key=jax.random.key(4), deterministic=True)
    sampled = run(params, policy=carry, episodes=EPISODES, key=jax.random.key(3))
    # The mean action does not depend on the key; sampled actions do.
    jax.tree_util.tree_map(np.testing.assert_array_equal, mean_a, mean_b)
    assert not np.array_equal(np.asarray(sampled.path_length), np.asarray(mean_a.path_length))
    # An episode's sampled run does not depend on the batch it is evaluated in, nor on its
    # place there: five of them, in reverse order, give their results in the full batch.
    subset = EPISODES[jnp.array([9, 6, 4, 1, 0])]
    alone = run(
        params,
        policy=policy.initial_carry(micro_network, 5),
        episodes=subset,
        key=jax.random.key(3),
    )
    for leaf_all, leaf_sub in zip(
        jax.tree_util.tree_leaves(sampled), jax.tree_util.tree_leaves(alone), strict=True
    ):
        np.testing.assert_allclose(
            np.asarray(leaf_all)[np.asarray(subset)], leaf_sub, rtol=1e-5, atol=1e-6
        )


def test_act_samples_around_the_mean_with_the_policys_std(micro_network):
    env, params = toy.make_env()
    batch = 4096
    keys = jax.random.split(jax.random.key(5), batch)
    states = jax.vmap(env.reset, (None, 0))(params, keys)
    weights = micro_network.init(
        jax.random.key(6), jax.tree_util.tree_map(lambda x: x[:1], states.obs)
    )
    stats = normalize.init_stats(jax.tree_util.tree_map(lambda x: x[0], states.obs), ())
    act = policy.make_inference_fn(micro_network, 5.0)(weights, stats)
    carry = policy.initial_carry(micro_network, batch)
    _, mean = act(states.obs, carry, None, True)
    _, sample = act(states.obs, carry, keys, False)
    np.testing.assert_array_equal(mean.action, mean.mean)
    np.testing.assert_array_equal(sample.mean, mean.mean)
    z = np.asarray((sample.action - sample.mean) / jnp.exp(sample.log_std))
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1.0) < 0.05
    np.testing.assert_allclose(
        sample.log_prob,
        np.sum(-0.5 * z**2 - np.asarray(sample.log_std) - 0.5 * np.log(2 * np.pi), -1),
        rtol=1e-4,
        atol=1e-4,
    )


def _counting_agent(offset: float) -> policy.Agent:
    """A memoryful test policy: its core [L=2, B, 1] counts steps, its action is the
    observation's goal plus ``offset`` times the count, and it samples noise from its keys."""

    def make_policy(env_params, p):
        def act(obs, carry, keys, deterministic=False):
            core = jnp.where(carry.start[None, :, None], 0.0, carry.core) + 1.0
            action = obs["goal"][:, :1] + p["offset"] * core[0]
            if not deterministic:
                action = action + jax.vmap(lambda k: jax.random.normal(k, (1,)))(keys)
            return policy.PolicyCarry(core=core, start=jnp.zeros_like(carry.start)), (
                policy.PolicyStep.scripted(action)
            )

        return act

    def initial(batch):
        return policy.PolicyCarry(core=jnp.zeros((2, batch, 1)), start=jnp.ones(batch, bool))

    return policy.Agent(
        params={"offset": jnp.float32(offset)}, make_policy=make_policy, initial_carry=initial
    )


@pytest.mark.parametrize("deterministic", [True, False])
@pytest.mark.parametrize("group", [4, 2])  # the full batch, and a compacted one
def test_a_grouped_agent_acts_as_each_agent_alone_in_its_block(deterministic, group):
    agents = [_counting_agent(0.5), _counting_agent(-2.0), _counting_agent(3.0)]
    grouped = policy.grouped_agent(agents)
    obs = {"goal": jnp.arange(3 * group * 2, dtype=jnp.float32).reshape(3 * group, 2)}
    keys = jax.random.split(jax.random.key(0), 3 * group)
    carry = grouped.initial_carry(3 * group)
    act = grouped.make_policy(None, grouped.params)
    steps = []
    second = jnp.arange(3) * group + 1  # each block's second environment
    for t in range(3):  # the core carries across steps; the second ones restart at t = 2
        carry, step = act(obs, carry, keys, deterministic)
        steps.append(step)
        if t == 1:
            carry = carry.replace(start=carry.start.at[second].set(True))
    for k, agent in enumerate(agents):
        block = slice(k * group, (k + 1) * group)
        alone = agent.initial_carry(group)
        act_alone = agent.make_policy(None, agent.params)
        sub = {"goal": obs["goal"][block]}
        for t in range(3):
            alone, step = act_alone(sub, alone, keys[block], deterministic)
            np.testing.assert_allclose(steps[t].action[block], step.action, rtol=1e-6)
            if t == 1:
                alone = alone.replace(start=alone.start.at[1].set(True))
        np.testing.assert_allclose(carry.core[:, block], alone.core)
    with pytest.raises(ValueError, match="a multiple of 3, not 8"):
        grouped.initial_carry(8)
    odd = policy.Agent(
        params={"offset": jnp.zeros(2)},
        make_policy=agents[0].make_policy,
        initial_carry=agents[0].initial_carry,
    )
    with pytest.raises(ValueError, match="one structure and shape"):
        policy.grouped_agent([agents[0], odd])
