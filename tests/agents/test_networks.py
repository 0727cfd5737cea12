"""The recurrent actor-critic: episode-start resets, sequence forward = step-by-step."""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import networks
from legnav_jax.envs import toy


def _obs(key, steps, batch):
    cfg = toy.ToyConfig()
    k1, k2, k3 = jax.random.split(key, 3)
    return toy.ToyObs(
        depth=jax.random.uniform(k1, (steps, batch, cfg.depth_height, cfg.depth_width)),
        goal=jax.random.normal(k2, (steps, batch, 3)),
        prev_action=jax.random.uniform(k3, (steps, batch, 3), minval=-1, maxval=1),
    )


def _model_and_params(network):
    model = networks.ActorCritic(network, 3)
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(0), 1, 2))
    params = model.init(
        jax.random.PRNGKey(1),
        networks.initial_core(network, 2),
        obs,
        jnp.ones(2, bool),
    )
    return model, params


@pytest.mark.parametrize(("unroll", "layers"), [(1, 1), (4, 1), (1, 2)])  # 4 does not divide 6
def test_sequence_forward_equals_step_by_step_rollout(tiny_network, unroll, layers):
    network = dataclasses.replace(tiny_network.config, core_layers=layers)
    model, params = _model_and_params(network)
    steps, batch = 6, 3
    obs = _obs(jax.random.PRNGKey(2), steps, batch)
    start = jnp.zeros((steps, batch), bool).at[0, 0].set(True).at[3, 1].set(True)
    core0 = networks.CoreState(
        cell=jax.random.normal(jax.random.PRNGKey(3), (layers, batch, 32)),
        hidden=jax.random.normal(jax.random.PRNGKey(4), (layers, batch, 32)),
    )
    seq = jax.jit(networks.sequence_forward, static_argnums=(0, 5))(
        model, params, core0, obs, start, unroll
    )

    apply = jax.jit(model.apply)
    core = core0
    for t in range(steps):
        obs_t = jax.tree_util.tree_map(lambda x, t=t: x[t], obs)
        core, out = apply(params, core, obs_t, start[t])
        np.testing.assert_allclose(seq.value[t], out.value, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(seq.mean[t], out.mean, rtol=1e-5, atol=1e-6)


def test_episode_start_resets_the_core(tiny_network):
    model, params = _model_and_params(tiny_network.config)
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(5), 1, 2))
    zero = networks.initial_core(tiny_network.config, 2)
    noisy = networks.CoreState(cell=zero.cell + 3.0, hidden=zero.hidden - 2.0)
    start = jnp.ones(2, bool)
    _, from_zero = model.apply(params, zero, obs, start)
    _, from_noisy = model.apply(params, noisy, obs, start)
    np.testing.assert_allclose(from_noisy.value, from_zero.value, rtol=1e-6)
    # Without the start flag the incoming state matters.
    _, carried = model.apply(params, noisy, obs, ~start)
    assert not np.allclose(carried.value, from_zero.value)


def test_policy_mean_is_inside_the_action_box(tiny_network):
    model, params = _model_and_params(tiny_network.config)
    obs = jax.tree_util.tree_map(lambda x: 100.0 * x[0], _obs(jax.random.PRNGKey(6), 1, 2))
    _, out = model.apply(
        params, networks.initial_core(tiny_network.config, 2), obs, jnp.ones(2, bool)
    )
    assert out.mean.shape == (2, 3) and np.all(np.abs(out.mean) <= 1.0)


def test_lstm_layer_is_the_standard_lstm():
    """Our split LSTM equals flax's LSTMCell given the same weights (gate order i, f, g, o)."""
    size, features, batch = 5, 4, 3
    layer = networks.LSTMLayer(size, features)
    x = jax.random.normal(jax.random.PRNGKey(7), (batch, size))
    carry = (
        jax.random.normal(jax.random.PRNGKey(8), (batch, features)),
        jax.random.normal(jax.random.PRNGKey(9), (batch, features)),
    )
    params = layer.init(jax.random.PRNGKey(10), x, method=networks.LSTMLayer.input_gates)
    params = jax.tree_util.tree_map(
        lambda p: p + jax.random.uniform(jax.random.PRNGKey(11), p.shape), params
    )  # non-zero bias
    ours = layer.apply(
        params, carry, layer.apply(params, x, method=layer.input_gates), method=layer.recur
    )

    p = params["params"]
    blocks = lambda w: jnp.split(w, 4, axis=-1)  # noqa: E731
    flax_params = {}
    for name, wx, wh, b in zip(
        "ifgo",
        blocks(p["input_kernel"]),
        blocks(p["recurrent_kernel"]),
        blocks(p["bias"]),
        strict=True,
    ):
        flax_params["i" + name] = {"kernel": wx}
        flax_params["h" + name] = {"kernel": wh, "bias": b}
    reference, _ = nn.LSTMCell(features).apply({"params": flax_params}, carry, x)
    for got, want in zip(ours, reference, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_recurrent_kernel_blocks_are_orthogonal():
    kernel = networks._blockwise_orthogonal(jax.random.PRNGKey(0), (6, 24))
    for block in jnp.split(kernel, 4, axis=-1):
        np.testing.assert_allclose(block.T @ block, np.eye(6), atol=1e-5)


@pytest.mark.parametrize("encoder", ["cnn", "flat"])
def test_feedforward_core_is_memoryless_and_its_sequence_forward_matches(tiny_network, encoder):
    network = dataclasses.replace(tiny_network.config, encoder=encoder, core="mlp", core_layers=2)
    model, params = _model_and_params(network)
    core = networks.initial_core(network, 3)
    assert core.cell.shape == (2, 3, 1) and core.hidden.shape == (2, 3, 1)
    steps = 4
    obs = _obs(jax.random.PRNGKey(7), steps, 3)
    start = jnp.zeros((steps, 3), bool).at[2, 1].set(True)
    seq = networks.sequence_forward(model, params, core, obs, start)
    for t in range(steps):
        obs_t = jax.tree_util.tree_map(lambda x, t=t: x[t], obs)
        # The output depends on this step's observation only: start flags change nothing.
        for flags in (start[t], ~start[t]):
            next_core, out = model.apply(params, core, obs_t, flags)
            np.testing.assert_allclose(seq.value[t], out.value, rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(seq.mean[t], out.mean, rtol=1e-5, atol=1e-6)
            assert next_core.cell.shape == (2, 3, 1)
    params_of = jax.tree_util.tree_map(np.shape, params)["params"]
    assert "lstm_0" not in params_of and set(params_of["mlp_1"]) == {"kernel", "bias"}
    assert params_of["mlp_1"]["kernel"] == (32, 32)


def test_flat_encoder_feeds_the_raw_observation_to_the_mlp(tiny_network):
    """brax's network: the first dense layer sees every depth pixel, the goal and the
    previous action, with no CNN or embedding in between."""
    network = dataclasses.replace(tiny_network.config, encoder="flat", core="mlp")
    model, params = _model_and_params(network)
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(8), 1, 2))
    features = model.apply(params, obs, method=networks.ActorCritic.encode)
    cfg = toy.ToyConfig()
    np.testing.assert_array_equal(
        features, jnp.concatenate([obs.depth.reshape(2, -1), obs.goal, obs.prev_action], -1)
    )
    kernel = params["params"]["mlp_0"]["kernel"]
    assert kernel.shape == (cfg.depth_height * cfg.depth_width + 6, 32)
    assert "encoder" not in params["params"] or not jax.tree_util.tree_leaves(
        params["params"]["encoder"]
    )


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"encoder": "vit"}, "encoder 'vit' is unknown; use one of cnn, resnet, flat"),
        ({"encoder": "resnet", "resnet_blocks": 0}, "resnet_blocks must be >= 1"),
        ({"core": "gru"}, "core 'gru' is unknown; use one of lstm, mlp"),
        ({"encoder": "flat", "core": "lstm"}, "needs core='mlp'"),
    ],
)
def test_unknown_or_unsupported_architectures_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        networks.NetworkConfig(**fields)


def test_resnet_encoder_stages_start_as_identity_blocks(tiny_network):
    """Each stage is a strided convolution and residual blocks whose last convolution
    starts at zero: at initialisation the residual encoder equals its plain convolutions;
    once a block's weights move, so does the output."""
    network = dataclasses.replace(tiny_network.config, encoder="resnet", resnet_blocks=2)
    model, params = _model_and_params(network)
    encoder = params["params"]["encoder"]["ResidualDepthEncoder_0"]
    stages = len(network.cnn_features)
    assert sum(k.startswith("ResidualBlock_") for k in encoder) == 2 * stages
    assert sum(k.startswith("Conv_") for k in encoder) == stages
    block = encoder["ResidualBlock_0"]
    assert not np.any(block["Conv_1"]["kernel"]) and np.any(block["Conv_0"]["kernel"])
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(10), 1, 2))
    features = model.apply(params, obs, method=networks.ActorCritic.encode)
    assert features.shape == (2, network.visual_size + 2 * network.embed_size)

    def plain(depth):  # the stages' strided convolutions alone
        x = depth[..., None]
        for k in range(stages):
            conv = encoder[f"Conv_{k}"]
            stride = network.cnn_strides[k]
            x = (
                jax.lax.conv_general_dilated(
                    x,
                    conv["kernel"],
                    (stride, stride),
                    "SAME",
                    dimension_numbers=("NHWC", "HWIO", "NHWC"),
                )
                + conv["bias"]
            )
        dense = encoder["Dense_0"]
        return jax.nn.relu(jax.nn.relu(x).reshape(2, -1) @ dense["kernel"] + dense["bias"])

    np.testing.assert_allclose(features[:, : network.visual_size], plain(obs.depth), atol=1e-5)
    moved = jax.tree_util.tree_map(lambda x: x, params)
    conv = moved["params"]["encoder"]["ResidualDepthEncoder_0"]["ResidualBlock_0"]["Conv_1"]
    conv["kernel"] = conv["kernel"] + 0.1
    assert not np.allclose(model.apply(moved, obs, method=networks.ActorCritic.encode), features)


def test_separate_value_stack_leaves_the_policy_alone(tiny_network):
    """With its own stack, changing the value network's weights cannot move the policy
    mean, and changing the policy's cannot move the value (shared: both move)."""
    network = dataclasses.replace(
        tiny_network.config, encoder="flat", core="mlp", core_layers=2, separate_value=True
    )
    model, params = _model_and_params(network)
    obs = jax.tree_util.tree_map(lambda x: x[0], _obs(jax.random.PRNGKey(9), 1, 2))
    core, start = networks.initial_core(network, 2), jnp.ones(2, bool)
    _, base = model.apply(params, core, obs, start)

    def bumped(name):
        p = jax.tree_util.tree_map(lambda x: x, params)
        p["params"][name]["kernel"] = p["params"][name]["kernel"] + 0.5
        return model.apply(p, core, obs, start)[1]

    value_bumped, policy_bumped = bumped("value_mlp_0"), bumped("mlp_0")
    np.testing.assert_array_equal(value_bumped.mean, base.mean)
    assert not np.allclose(value_bumped.value, base.value)
    np.testing.assert_array_equal(policy_bumped.value, base.value)
    assert not np.allclose(policy_bumped.mean, base.mean)
    seq = networks.sequence_forward(
        model, params, core, jax.tree_util.tree_map(lambda x: x[None], obs), start[None]
    )
    np.testing.assert_allclose(seq.value[0], base.value, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="separate_value=True .* needs core='mlp'"):
        networks.NetworkConfig(separate_value=True)
