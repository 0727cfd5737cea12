"""Moving an evaluation's unfinished episodes into a smaller batch: the batch sizes chosen,
the rows moved, and an evaluation that shrinks part-way ending as one that never did."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import acting, compaction, policy
from legnav_jax.envs import toy


def test_halvings_round_up_to_one():
    assert compaction.halvings(220) == [220, 110, 55, 28, 14, 7, 4, 2, 1]
    assert compaction.halvings(1) == [1]
    with pytest.raises(ValueError, match="at least one episode"):
        compaction.halvings(0)


def test_group_size_holds_every_running_episode_of_each_block_above_the_floor():
    finished = np.ones((2, 8), bool)
    finished[0, [1, 6]] = False  # block 0: 2 running
    finished[1, [0, 2, 3]] = False  # block 1: 3 running, so a block needs 4
    flat = finished.reshape(-1)
    assert compaction.group_size(flat, 2, current=8, floor=1) == 4
    assert compaction.group_size(flat, 2, current=8, floor=9) == 8  # 2 x 4 < 9
    assert compaction.group_size(flat, 2, current=2, floor=1) == 2  # never grows back
    assert compaction.group_size(np.ones(16, bool), 2, current=8, floor=2) == 1
    assert compaction.group_size(np.zeros(16, bool), 2, current=8, floor=1) == 8
    with pytest.raises(ValueError, match="K = 3 blocks"):
        compaction.group_size(flat, 3, current=8, floor=1)


def test_rows_take_each_blocks_running_episodes_first_and_no_row_twice():
    finished = np.array([1, 0, 1, 1, 0, 1, 0, 0, 1, 1, 0, 1], bool)  # 2 blocks of 6
    rows = compaction.rows(finished, 2, 3)
    np.testing.assert_array_equal(rows, [1, 4, 0, 6, 7, 10])
    assert rows.dtype == np.int32
    assert not finished[rows[:2]].any() and not finished[rows[3:]].any()
    with pytest.raises(ValueError, match="block 1 has 3 unfinished episodes"):
        compaction.rows(finished, 2, 2)


def _memory_carry(batch: int) -> policy.PolicyCarry:
    """A memory with the batch on axis 1 (as a network's) and one on axis 0 (as a
    planner's)."""
    core = {"count": jnp.zeros((2, batch, 1)), "heading": jnp.zeros(batch)}
    return policy.PolicyCarry(core=core, start=jnp.ones(batch, bool))


def _wandering_agent(gain: float) -> policy.Agent:
    """A toy-env policy whose action depends on both memories and on its sampling keys:
    it heads for the goal, drifting with a heading it integrates from noise, and slows as
    its step count grows."""

    def make_policy(env_params, p):
        del env_params

        def act(obs, carry, keys, deterministic=False):
            start = carry.start
            count = jnp.where(start[None, :, None], 0.0, carry.core["count"]) + 1.0
            heading = jnp.where(start, 0.0, carry.core["heading"])
            heading = heading + 0.3 * jax.vmap(lambda k: jax.random.normal(k, ()))(keys)
            bearing = jnp.arctan2(obs.goal[:, 2], obs.goal[:, 1]) + 0.2 * jnp.sin(heading)
            forward = jnp.where(jnp.abs(bearing) < 0.4, p["gain"] / count[1, :, 0] ** 0.1, 0.1)
            zero = jnp.zeros_like(forward)
            action = jnp.stack([forward, zero, jnp.clip(bearing / 0.6, -1, 1)], -1)
            core = {"count": count, "heading": heading}
            return policy.PolicyCarry(core=core, start=jnp.zeros_like(start)), (
                policy.PolicyStep.scripted(action)
            )

        return act

    return policy.Agent(
        params={"gain": jnp.float32(gain)}, make_policy=make_policy, initial_carry=_memory_carry
    )


def test_batch_axes_finds_each_memorys_batch_axis():
    axes = policy.batch_axes(_memory_carry, 6)
    assert axes.core == {"count": 1, "heading": 0} and axes.start == 0
    with pytest.raises(ValueError, match="several axes"):
        policy.batch_axes(lambda b: policy.PolicyCarry(jnp.zeros((b, b)), jnp.ones(b)), 3)


def test_an_evaluation_that_shrinks_part_way_ends_as_one_that_did_not():
    env, params = toy.make_env()
    agents = [_wandering_agent(1.0), _wandering_agent(0.6)]
    grouped = policy.grouped_agent(agents)
    episodes = jnp.tile(jnp.arange(16, dtype=jnp.int32), 2)
    act = grouped.make_policy(params, grouped.params)
    key = jax.random.key(7)
    whole = acting.evaluate(env, params, act, grouped.initial_carry(32), episodes, key)
    lengths = np.asarray(whole.episode_length)
    assert lengths.min() < 8 < lengths.max()  # some end early, others run on

    axes = policy.batch_axes(grouped.initial_carry, 32)
    carry, keys = acting.start_episodes(env, params, grouped.initial_carry(32), episodes, key)
    t, running, block, index = jnp.int32(0), carry, 16, None
    sizes = []
    while not bool(acting.evaluation_done(env, t, running)):
        full = running if index is None else compaction.put(carry, index, running, axes)
        finished = np.asarray(full.finished)
        size = compaction.group_size(finished, 2, block, floor=2)
        if size < block:
            carry, block = full, size
            index = jnp.asarray(compaction.rows(finished, 2, size))
            running = compaction.take(carry, index, axes)
            sizes.append(size)
        t, running = acting.advance(env, params, act, running, keys, t, t + 2)
    full = running if index is None else compaction.put(carry, index, running, axes)
    assert sizes and sizes[-1] < 8  # it did shrink, more than once or by more than half
    jax.tree_util.tree_map(np.testing.assert_array_equal, acting.final_metrics(full), whole)
