"""The advisor's runtime rules: the velocity limit moves as the seed says, a felt
obstacle lands at the robot's head in map cells, and the wrapper runs the heads at 5 Hz
around any policy function and clips its forward speed."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents.policy import Agent, PolicyStep, memoryless_carry
from legnav_jax.planners import mapping
from legnav_jax.safety import heads, runtime
from legnav_jax.tasks.pointnav import NavObs, NavPrivileged

CFG = runtime.AdvisorConfig()


def test_the_velocity_limit_drops_by_0p2_and_rises_by_0p05_to_the_robots_limit():
    up = runtime.update_speed_limit(jnp.float32(0.5), jnp.bool_(False), CFG, 1.0)
    down = runtime.update_speed_limit(jnp.float32(0.5), jnp.bool_(True), CFG, 1.0)
    assert float(up) == pytest.approx(0.55) and float(down) == pytest.approx(0.3)
    assert float(runtime.update_speed_limit(jnp.float32(1.0), False, CFG, 1.0)) == 1.0
    assert float(runtime.update_speed_limit(jnp.float32(0.1), True, CFG, 1.0)) == 0.0
    # From the floor back to the top: 20 quiet runs of the heads (4 s at 5 Hz).
    limit = jnp.float32(0.0)
    for _ in range(20):
        limit = runtime.update_speed_limit(limit, False, CFG, 1.0)
    assert float(limit) == pytest.approx(1.0)


def _cells(felt):
    return sorted(map(tuple, np.argwhere(np.asarray(felt) > 0).tolist()))


def test_a_detected_collision_marks_the_head_sized_obstacle_at_the_head():
    cfg = mapping.MapConfig()  # 0.1 m cells; row i: y in [i res, (i+1) res)
    empty = mapping.empty_map(cfg)
    length = 0.5  # A1's footprint, m
    # Facing +x at (3.0, 2.0): head centre 3.0 + 0.25 + 0.015 = 3.265 m. Cells within
    # half the box plus half a cell: x in [3.2, 3.33] -> column 32 (centre 3.25); y in
    # [1.905, 2.095] -> rows 19 and 20 (centres 1.95, 2.05).
    pose = jnp.array([3.0, 2.0, 0.0])
    np.testing.assert_allclose(runtime.head_centre(pose, length, CFG), [3.265, 2.0], atol=1e-6)
    felt = runtime.insert_felt_obstacle(empty, pose, jnp.bool_(True), length, CFG, cfg)
    assert _cells(felt) == [(19, 32), (20, 32)]
    assert float(felt.max()) == cfg.clamp
    # Facing +y: head at (3.0, 2.265): row 22; columns 29 and 30 (x 2.95, 3.05).
    pose = jnp.array([3.0, 2.0, np.pi / 2])
    felt = runtime.insert_felt_obstacle(empty, pose, jnp.bool_(True), length, CFG, cfg)
    assert _cells(felt) == [(22, 29), (22, 30)]
    # No detection, no obstacle; a larger obstacle marks more cells.
    assert not _cells(runtime.insert_felt_obstacle(empty, pose, False, length, CFG, cfg))
    wide = runtime.AdvisorConfig(obstacle_width=0.5)
    assert len(_cells(runtime.insert_felt_obstacle(empty, pose, True, length, wide, cfg))) > 2


def _advisor(fall_bias: float, collision_bias: float) -> runtime.Advisor:
    """Heads whose output ignores the history: sigmoid(bias)."""

    def constant(bias):
        params = heads.init(heads.FULL, jax.random.key(0))
        dense = params["params"]["Dense_1"]
        dense = {"kernel": jnp.zeros_like(dense["kernel"]), "bias": jnp.full((1,), bias)}
        return {"params": {**params["params"], "Dense_1": dense}}

    stats = heads.FeatureStats.identity()
    return runtime.Advisor(constant(collision_bias), constant(fall_bias), stats)


def _obs(batch: int) -> runtime.AdvisedObs:
    nav = NavObs(
        depth=jnp.zeros((batch, 2, 2)),
        goal=jnp.zeros((batch, 3)),
        prev_action=jnp.zeros((batch, 3)),
        privileged=NavPrivileged(
            pose=jnp.tile(jnp.array([3.0, 2.0, 0.0]), (batch, 1)),
            episode=jnp.zeros(batch, jnp.int32),
            factors=jnp.zeros((batch, 17)),
        ),
    )
    return runtime.AdvisedObs(nav=nav, history=jnp.zeros((batch, 50, 42)))


def _full_speed_agent() -> Agent:
    def make_policy(env_params, params):
        def act(obs, carry, keys, deterministic=False):
            action = jnp.tile(jnp.array([1.0, 0.0, 0.5]), (obs.goal.shape[0], 1))
            return carry.replace(start=jnp.zeros_like(carry.start)), PolicyStep.scripted(action)

        return act

    return Agent(params=(), make_policy=make_policy, initial_carry=memoryless_carry)


def test_the_wrapper_runs_the_heads_at_5hz_and_clips_the_forward_speed():
    # A planner at 10 Hz: the heads run on every second action. Falls always predicted.
    agent = runtime.advised_agent(
        _full_speed_agent(), _advisor(10.0, -10.0), 0.5, 1.0, control_dt=0.1
    )
    act = jax.jit(agent.make_policy(None, agent.params))
    carry, obs = agent.initial_carry(2), _obs(2)
    limits, forwards = [], []
    for _ in range(6):
        carry, step = act(obs, carry, None, True)
        limits.append(float(carry.core.speed_limit[0]))
        forwards.append(float(step.action[0, 0]))
    np.testing.assert_allclose(limits, [0.8, 0.8, 0.6, 0.6, 0.4, 0.4], atol=1e-6)
    np.testing.assert_allclose(forwards, limits, atol=1e-6)  # fraction of the 1 m/s limit
    assert float(step.action[0, 2]) == 0.5  # the turn is the policy's own
    assert not np.asarray(carry.core.felt).any()  # no collision detected
    # A new episode starts at the robot's limit again, with an empty felt map.
    carry = carry.replace(start=jnp.ones(2, bool))
    carry, _ = act(obs, carry, None, True)
    assert float(carry.core.speed_limit[0]) == pytest.approx(0.8)


def test_a_detected_collision_reaches_the_planners_map():
    seen = []

    def inject(core, speed_limit, felt):
        seen.append(felt)
        return core

    agent = runtime.advised_agent(
        _full_speed_agent(), _advisor(-10.0, 10.0), 0.5, 1.0, control_dt=0.1, inject=inject
    )
    act = agent.make_policy(None, agent.params)
    carry, _ = act(_obs(1), agent.initial_carry(1), None, True)
    assert _cells(seen[0][0]) == [(19, 32), (20, 32)]
    assert _cells(carry.core.felt[0]) == [(19, 32), (20, 32)]
    assert float(carry.core.speed_limit[0]) == 1.0  # no fall: stays at the top
