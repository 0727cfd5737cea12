"""RMA's networks have the seed's shapes and sizes; phase 2 learns; the controller runs
under jit and vmap and reads the weights file the trainer writes."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from legnav_jax import robot_model
from legnav_jax.agents import normalize
from legnav_jax.agents.rma import adaptation
from legnav_jax.agents.rma import networks as rma_networks
from legnav_jax.control import registry, rma
from legnav_jax.envs.types import State
from legnav_jax.tasks.locomotion import LocoObs


def _count(params) -> int:
    return sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(params))


def _obs(batch: int, key=0) -> LocoObs:
    k = jax.random.split(jax.random.key(key), 4)
    return LocoObs(
        state=jax.random.normal(k[0], (batch, 30)),
        prev_action=jax.random.uniform(k[1], (batch, 12), minval=-1, maxval=1),
        command=jax.random.uniform(k[2], (batch, 2)),
        privileged=jax.random.normal(k[3], (batch, 17)),
    )


def test_every_network_has_the_seeds_shape_and_size():
    x, a, c = jnp.zeros((2, 30)), jnp.zeros((2, 12)), jnp.zeros((2, 2))
    key = jax.random.key(0)
    # Base policy: (30 + 12 + 2 + 8) -> 128 -> 128 -> 128 -> 12, weights and biases.
    base = rma.BasePolicy().init(key, x, a, c, jnp.zeros((2, 8)))
    assert _count(base) == (52 * 128 + 128) + 2 * (128 * 128 + 128) + (128 * 12 + 12)
    robust = rma.BasePolicy().init(key, x, a, c, None)  # no z: 44 inputs
    assert _count(robust) == (44 * 128 + 128) + 2 * (128 * 128 + 128) + (128 * 12 + 12)
    # Encoder: 17 -> 256 -> 128 -> 8.
    encoder = rma.EnvEncoder().init(key, jnp.zeros((2, 17)))
    assert _count(encoder) == (17 * 256 + 256) + (256 * 128 + 128) + (128 * 8 + 8)
    # Adaptation: per-step MLP 42 -> 32 -> 32; conv1d k8 s4, k5 s1, k5 s1 (32 channels)
    # over 50 steps (50 -> 11 -> 7 -> 3); flatten 3 x 32 -> 8.
    history = jnp.zeros((2, 50, 42))
    adapt = rma.AdaptationModule().init(key, history)
    convs = (8 * 32 * 32 + 32) + 2 * (5 * 32 * 32 + 32)
    assert _count(adapt) == (42 * 32 + 32) + (32 * 32 + 32) + convs + (96 * 8 + 8)
    _, captured = rma.AdaptationModule().apply(
        adapt, history, capture_intermediates=True, mutable=["intermediates"]
    )
    convs = captured["intermediates"]
    lengths = [convs[f"Conv_{i}"]["__call__"][0].shape[1:] for i in range(3)]
    assert lengths == [(11, 32), (7, 32), (3, 32)]
    assert rma.AdaptationModule().apply(adapt, history).shape == (2, 8)


def test_the_phase1_network_reads_e_t_only_through_its_encoder_or_critic():
    obs = _obs(4)
    for extrinsics in (True, False):
        net = rma_networks.make_network(rma_networks.RMANetworkConfig(extrinsics=extrinsics), 12)
        params = net.init(jax.random.key(1), obs)
        _, out = net.step(params, net.initial_core(4), obs, jnp.ones(4, bool))
        assert out.mean.shape == (4, 12) and out.value.shape == (4,)
        assert np.all(np.abs(np.asarray(out.mean)) <= 1)
        moved = obs.replace(privileged=obs.privileged + 1.0)
        _, other = net.step(params, net.initial_core(4), moved, jnp.ones(4, bool))
        # The critic always reads e_t; the robust actor never does, the expert's does.
        assert not np.allclose(other.value, out.value)
        assert np.allclose(other.mean, out.mean) == (not extrinsics)
        parts = net.split(params)
        if extrinsics:
            z = rma.EnvEncoder().apply(parts["encoder"], obs.privileged)
            mean = rma.BasePolicy().apply(
                parts["policy"], obs.state, obs.prev_action, obs.command, z
            )
        else:
            assert parts["encoder"] is None
            mean = rma.BasePolicy().apply(parts["policy"], obs.state, obs.prev_action, obs.command)
        np.testing.assert_allclose(mean, out.mean, rtol=1e-5, atol=1e-6)


def test_history_keeps_the_last_50_pairs_newest_first_and_the_convolutions_see_it():
    history = jnp.zeros((50, 42))
    for t in range(1, 53):
        history = rma.push_history(history, jnp.full(42, float(t)))
    np.testing.assert_array_equal(history[:, 0], np.arange(52, 2, -1))
    # The first convolution (k8 s4, valid) covers steps 0..47: the newest pair moves z-hat,
    # the oldest does not.
    params = rma.AdaptationModule().init(jax.random.key(0), history)
    base = rma.AdaptationModule().apply(params, history)
    newest = rma.AdaptationModule().apply(params, history.at[0].add(1.0))
    oldest = rma.AdaptationModule().apply(params, history.at[49].add(1.0))
    assert not np.allclose(newest, base) and np.allclose(oldest, base)


@pytest.fixture(scope="module")
def weights_file(rma_weights_file):
    return rma_weights_file


def test_the_controller_runs_under_jit_and_vmap_and_holds_its_z_between_updates(weights_file):
    from mujoco import mjx

    controller = rma.make("a1", weights_file)
    assert controller.extrinsics and controller.physics_dt == 0.005
    params = controller.default_params()
    model = robot_model.load_sensed_model("a1")
    data = mjx.make_data(mjx.put_model(model))
    qpos = data.qpos.at[robot_model.ROOT_QUAT].set(jnp.array([1.0, 0, 0, 0]))
    data = data.replace(
        qpos=qpos.at[robot_model.JOINT_QPOS].set(jnp.tile(jnp.array([0, 0.9, -1.8]), 4))
    )
    batch = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), (controller.init(params), data))
    act = jax.jit(jax.vmap(controller.act, (None, 0, 0, 0)))
    v = jnp.array([[0.5, 0.3, 0.2], [2.0, 0.0, -1.0]])  # vy is ignored; the second is clipped
    state, command = act(params, batch[0], batch[1], v)
    assert command.q_des.shape == (2, 12) and np.all(np.isfinite(np.asarray(command.q_des)))
    np.testing.assert_array_equal(command.kp[0], params.kp)
    assert not np.allclose(state.z[0], 0.0)  # the first tick estimates z-hat
    z_first = np.asarray(state.z)
    for _ in range(controller.adaptation_every - 1):
        state, command = act(params, state, batch[1], v)
    np.testing.assert_array_equal(state.z, z_first)  # held until the next update
    state, _ = act(params, state, batch[1], v)
    assert not np.array_equal(np.asarray(state.z), z_first)  # the history changed it
    assert "rma" in registry.names()


def test_missing_or_foreign_weights_are_named(tmp_path, weights_file):
    with pytest.raises(ValueError, match="no RMA weights at .*make rma ROBOT"):
        rma.make("a1", tmp_path / "none.msgpack")
    bad = tmp_path / "bad.msgpack"
    bad.write_bytes(b"\x00\x01not msgpack")
    with pytest.raises(ValueError, match="is not an RMA weights file"):
        rma.make("a1", bad)
    with pytest.raises(ValueError, match="holds the walking policy of 'a1', not 'spot'"):
        dataclasses.replace(rma.make("a1", weights_file), robot="spot").default_params()


@struct.dataclass
class _SignalMetrics:
    episode_length: jax.Array


@dataclasses.dataclass(frozen=True)
class _SignalEnv:
    """A stand-in for the locomotion task whose proprioception reveals e_t: each episode
    draws e_t in [0, 1]^17 and x_t oscillates with amplitudes e_t (and echoes the action),
    so the history holds z = encoder(e_t); it compiles in seconds, where MJX takes minutes."""

    action_size: int = 12
    max_steps: int = 30

    def _obs(self, e, t, action):
        wave = jnp.cos(0.4 * t + jnp.arange(30)) * e[jnp.arange(30) % 17]
        state = wave + 0.1 * action[jnp.arange(30) % 12]
        return LocoObs(state=state, prev_action=action, command=jnp.array([0.5, 0.1]), privileged=e)

    def _state(self, e, t, action, key, reward=0.0, done=False):
        obs = self._obs(e, t, action)
        return State(
            obs=obs,
            reward=jnp.float32(reward),
            done=jnp.bool_(done),
            truncated=jnp.bool_(done),
            final_obs=obs,
            metrics=_SignalMetrics(jnp.float32(t)),
            sim=(e, t),
            key=key,
        )

    def reset(self, params, key):
        key, k = jax.random.split(key)
        return self._state(jax.random.uniform(k, (17,)), jnp.float32(0.0), jnp.zeros(12), key)

    def step(self, params, state, action):
        e, t = state.sim
        t = t + 1.0
        return self._state(e, t, action, state.key, done=t >= self.max_steps)


def test_phase2_regression_loss_falls_and_beats_a_constant():
    """Phase 2 end to end (rollouts driven by its own estimates, history, regression,
    sharding) on a stand-in env: the module learns z far better than a constant."""
    from legnav_jax import parallel

    env = _SignalEnv()
    obs = jax.tree_util.tree_map(lambda x: x[None], env.reset(None, jax.random.key(0)).obs)
    net = rma_networks.make_network(rma_networks.RMANetworkConfig(), 12)
    parts = net.split(net.init(jax.random.key(3), obs))
    stats = normalize.init_stats(jax.tree_util.tree_map(lambda x: x[0], obs), ())
    teacher = adaptation.Teacher(policy=parts["policy"], encoder=parts["encoder"], obs_stats=stats)
    config = adaptation.AdaptationConfig(
        num_envs=32, rollout_length=20, num_minibatches=2, num_epochs=4, learning_rate=3e-3
    )
    mesh = parallel.make_mesh()
    state = adaptation.make_init(config, env, mesh)(teacher, None, jax.random.key(4))
    step = adaptation.make_step(config, env, mesh)
    history = []
    for i in range(25):
        state, metrics = step(teacher, None, state, jax.random.key(10 + i))
        history.append({k: float(v) for k, v in metrics.items()})
    assert step._cache_size() == 1
    assert history[-1]["adaptation/z_mse"] < 0.2 * history[0]["adaptation/z_mse"]
    # The share of z's variance the estimates explain, against the best constant.
    assert history[-1]["adaptation/explained"] > 0.5, history[-1]
    ended = [h for h in history if h["episode/count"] > 0]
    assert ended and all(h["episode/length"] == 30.0 for h in ended)  # auto-reset at the limit


@pytest.mark.slow
def test_the_controller_drives_the_mjx_backend_at_its_own_physics_step(weights_file):
    """``--controller rma`` anywhere the others run: the backend takes the policy's 0.005 s
    physics step (2 substeps per 0.01 s tick, 100 ticks per 1 s navigation step)."""
    from legnav_jax.envs import command_rollout, dynamic

    backend = dynamic.make("a1", rma.make("a1", weights_file), dynamic.DynamicConfig(walls=False))
    assert backend.physics_dt == 0.005 and backend.substeps == 2 and backend.ticks == 100
    params = backend.default_params()
    run = jax.jit(
        lambda c: command_rollout.rollout(backend, params, command_rollout.flat_ground_boxes(), c)
    )
    out = run(jnp.tile(jnp.array([0.2, 0.0, 0.1]), (2, 2, 1)))
    assert out.poses.shape == (2, 3, 3) and np.all(np.isfinite(np.asarray(out.poses)))
    assert not np.asarray(out.invalid).any()
