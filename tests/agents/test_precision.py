"""Network precision: bf16 (and tf32) networks against float32, float32 everywhere else,
a bf16 PPO iteration under jit, and the precision a checkpoint keeps for eval."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import eval as eval_cli
from legnav_jax import train
from legnav_jax.agents import (
    checkpoint,
    minibatch,
    network_registry,
    networks,
    policy,
    ppo,
)
from legnav_jax.envs import toy

F32 = jnp.dtype(jnp.float32)


def _obs(key, lead):
    cfg = toy.ToyConfig()
    k1, k2, k3 = jax.random.split(key, 3)
    return toy.ToyObs(
        depth=jax.random.uniform(k1, (*lead, cfg.depth_height, cfg.depth_width)),
        goal=jax.random.normal(k2, (*lead, 3)),
        prev_action=jax.random.uniform(k3, (*lead, 3), minval=-1, maxval=1),
    )


def _networks(config, precisions):
    return {
        p: networks.make_network(dataclasses.replace(config, precision=p), 3) for p in precisions
    }


@pytest.mark.parametrize("core", ["lstm", "mlp"])
def test_bf16_network_is_close_to_float32_but_not_equal_and_returns_float32(tiny_network, core):
    nets = _networks(dataclasses.replace(tiny_network.config, core=core), ("float32", "bf16"))
    steps, batch = 6, 4
    obs = _obs(jax.random.PRNGKey(0), (steps, batch))
    start = jnp.zeros((steps, batch), bool).at[0].set(True).at[3, 1].set(True)
    # The same float32 parameters for both: precision adds or changes none of them.
    params = nets["float32"].init(
        jax.random.PRNGKey(1), jax.tree_util.tree_map(lambda x: x[0, :1], obs)
    )
    bf16_params = nets["bf16"].init(
        jax.random.PRNGKey(1), jax.tree_util.tree_map(lambda x: x[0, :1], obs)
    )
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(bf16_params)
    assert {x.dtype for x in jax.tree_util.tree_leaves(bf16_params)} == {F32}
    core0 = nets["float32"].initial_core(batch)
    out = {p: jax.jit(net.sequence)(params, core0, obs, start) for p, net in nets.items()}

    for field in ("mean", "log_std", "value"):
        assert getattr(out["bf16"], field).dtype == F32, field
    # Relative to the outputs' scale: bf16 keeps 8 bits of mantissa (0.4%).
    value_scale = float(jnp.abs(out["float32"].value).max())
    mean_scale = float(jnp.abs(out["float32"].mean).max())
    np.testing.assert_allclose(out["bf16"].value, out["float32"].value, atol=0.03 * value_scale)
    np.testing.assert_allclose(out["bf16"].mean, out["float32"].mean, atol=0.03 * mean_scale)
    assert not np.array_equal(out["bf16"].value, out["float32"].value)
    assert not np.array_equal(out["bf16"].mean, out["float32"].mean)
    np.testing.assert_array_equal(out["bf16"].log_std, out["float32"].log_std)


def test_bf16_computes_in_bf16_inside_and_carries_float32_state(tiny_network):
    net = _networks(tiny_network.config, ("bf16",))["bf16"]
    obs = _obs(jax.random.PRNGKey(2), (2,))
    params = net.init(jax.random.PRNGKey(3), jax.tree_util.tree_map(lambda x: x[:1], obs))
    model = net.module
    features = model.apply(params, obs, method=networks.ActorCritic.encode)
    gates = model.apply(params, 0, features, method=networks.ActorCritic.input_gates)
    assert features.dtype == jnp.bfloat16 and gates.dtype == jnp.bfloat16
    # A step from a core that no float32 -> bf16 -> float32 round trip leaves unchanged.
    core = networks.CoreState(
        cell=jnp.full((1, 2, 32), 1.0 + 2.0**-12), hidden=jnp.full((1, 2, 32), 0.1)
    )
    new_core, out = jax.jit(net.step)(params, core, obs, jnp.zeros(2, bool))
    assert new_core.cell.dtype == F32 and new_core.hidden.dtype == F32
    assert out.value.dtype == F32 and out.mean.dtype == F32
    # The cell is carried in float32: c' = sigmoid(f) c + ..., with the forget gate near
    # 0.5 at initialisation, keeps digits that a bfloat16 cell would have rounded away.
    assert not np.array_equal(new_core.cell, new_core.cell.astype(jnp.bfloat16).astype(F32))


def test_tf32_and_float32_pin_the_products_precision(tiny_network):
    """The products' precision is in the traced program (CPUs compute both in float32)."""
    nets = _networks(tiny_network.config, ("float32", "tf32"))
    obs = _obs(jax.random.PRNGKey(4), (2,))
    params = nets["float32"].init(
        jax.random.PRNGKey(5), jax.tree_util.tree_map(lambda x: x[:1], obs)
    )
    core, start = nets["float32"].initial_core(2), jnp.ones(2, bool)
    for precision, expected in (("float32", "HIGHEST"), ("tf32", "HIGH")):
        jaxpr = str(jax.make_jaxpr(nets[precision].step)(params, core, obs, start))
        assert f"Precision.{expected}" in jaxpr
        assert "Precision.DEFAULT" not in jaxpr


def test_unknown_precision_is_refused():
    with pytest.raises(ValueError, match="precision 'fp16' is unknown"):
        networks.NetworkConfig(precision="fp16")


def test_bf16_ppo_keeps_losses_advantages_and_log_probs_float32(
    toy_env, micro_config, micro_network
):
    env, env_params = toy_env
    net = _networks(micro_network.config, ("bf16",))["bf16"]
    state = jax.eval_shape(
        functools.partial(ppo.init_train_state, micro_config, env, net, env_params),
        jax.random.PRNGKey(0),
    )
    _, experience = jax.eval_shape(
        functools.partial(ppo.collect_experience, micro_config, env, net, env_params),
        state,
        jax.random.PRNGKey(1),
    )
    tr = experience.transitions
    for name in ("value", "log_prob", "mean", "log_std", "bootstrap_value", "reward"):
        assert getattr(tr, name).dtype == F32, name
    assert experience.advantage.dtype == F32 and experience.target.dtype == F32
    assert {x.dtype for x in jax.tree_util.tree_leaves(experience.chunk_core)} == {F32}

    def first(experience):
        indices = minibatch.minibatch_indices(
            jax.random.PRNGKey(2), tr.start.shape[1], micro_config.num_minibatches, None
        )
        batches = minibatch.make_minibatches(experience, indices)
        return jax.tree_util.tree_map(lambda x: x[0], batches)

    batch = jax.eval_shape(first, experience)
    loss = functools.partial(ppo.ppo_loss, config=micro_config, network=net, axis_name=None)
    (total, info), grads = jax.eval_shape(
        jax.value_and_grad(
            lambda params, stats, batch: loss(params, obs_stats=stats, batch=batch), has_aux=True
        ),
        state.params,
        state.obs_stats,
        batch,
    )
    assert total.dtype == F32
    assert {x.dtype for x in jax.tree_util.tree_leaves(info)} == {F32}
    assert {x.dtype for x in jax.tree_util.tree_leaves(grads)} == {F32}


def test_a_bf16_ppo_iteration_runs_under_jit_and_keeps_float32_state(
    toy_env, micro_config, micro_network
):
    env, env_params = toy_env
    net = _networks(micro_network.config, ("bf16",))["bf16"]
    state = jax.jit(functools.partial(ppo.init_train_state, micro_config, env, net))(
        env_params, jax.random.PRNGKey(0)
    )
    iteration = jax.jit(functools.partial(ppo.train_iteration, micro_config, env, net))
    new_state, metrics = iteration(env_params, state, jax.random.PRNGKey(1))
    for tree in (
        new_state.params,
        new_state.opt_state,
        new_state.obs_stats,
        new_state.actor.policy,
    ):
        dtypes = {x.dtype for x in jax.tree_util.tree_leaves(tree) if x.dtype != jnp.bool_}
        assert dtypes <= {F32, jnp.dtype(jnp.int32)}, dtypes
    moved = jax.tree_util.tree_map(
        lambda a, b: float(jnp.abs(a - b).max()), state.params, new_state.params
    )
    assert max(jax.tree_util.tree_leaves(moved)) > 0  # the update changed the parameters
    for name, value in metrics.items():
        assert value.dtype == F32 and np.isfinite(value), name


def test_checkpoint_keeps_the_precision_and_eval_builds_that_network(tmp_path, toy_env):
    env, env_params = toy_env
    config = train.TrainConfig(
        env="toy",
        network=dataclasses.replace(train.CPU_NETWORK, core_size=16, precision="bf16"),
        ppo=dataclasses.replace(train.preset("cpu", "toy")["ppo"], num_envs=8, rollout_length=8),
    )
    net = train.make_network(config, env)
    state = jax.jit(functools.partial(ppo.init_train_state, config.ppo, env, net))(
        env_params, jax.random.PRNGKey(0)
    )
    ckpt = checkpoint.Checkpointer(tmp_path)
    ckpt.save(1, state, train.checkpoint_meta(config))
    ckpt.close()

    trained = eval_cli.read_trained_config(tmp_path)
    assert trained.network.precision == "bf16" and trained == config
    agent, _ = eval_cli.restore_policy(tmp_path, None, trained, env, env_params)
    obs = _obs(jax.random.PRNGKey(6), (4,))
    carry = agent.initial_carry(4)

    def value(act):
        return jax.jit(lambda obs, carry: act(obs, carry, None, True)[1].value)(obs, carry)

    # The restored policy is the bf16 network's (the same program, the same values); the
    # float32 network with the same parameters and statistics gives other values.
    restored = value(agent.make_policy(env_params, agent.params))
    f32_network = dataclasses.replace(config.network, precision="float32")
    f32 = train.make_network(dataclasses.replace(config, network=f32_network), env)
    for network, same in ((net, True), (f32, False)):
        fresh = value(
            policy.make_inference_fn(network, config.ppo.obs_clip)(state.params, state.obs_stats)
        )
        assert np.array_equal(restored, fresh) == same, network.config.precision


def test_a_network_stored_without_precision_reads_as_jaxs_default_and_resume_checks_it():
    stored = dataclasses.asdict(networks.NetworkConfig())
    del stored["precision"]
    assert network_registry.config_from_dict(stored).precision == networks.STORED_WITHOUT_PRECISION
    saved = train.TrainConfig(network=networks.NetworkConfig(precision="bf16")).to_dict()
    run = train.TrainConfig(network=networks.NetworkConfig(precision="float32")).to_dict()
    with pytest.raises(
        ValueError, match="network.precision: checkpoint 'bf16', this run 'float32'"
    ):
        checkpoint.check_compatible(
            {"robot": "spot", "config": saved}, "spot", run, train.RESUME_MAY_CHANGE
        )
