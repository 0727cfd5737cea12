"""Recurrent actor-critic for point-goal navigation (flax linen).

depth [H, W] -> small CNN -> dense ─┐
goal [3] -> dense ──────────────────┼─> concat -> LSTM core (L layers) ─┬─> policy mean
prev_action [3] -> dense ───────────┘                                   └─> value

That is the default (``encoder="cnn"``, ``core="lstm"``, the paper's kind of policy). Two
other choices make the feedforward baselines of massively parallel PPO: ``core="mlp"``
replaces the LSTM by L dense ReLU layers of ``core_size`` (no memory; the core state is a
placeholder of width 1 that is never read), and ``encoder="flat"`` feeds the flattened
depth pixels, goal and previous action straight to that MLP; with ``separate_value`` the
value head has a stack of its own, and ``flat`` + ``mlp`` + ``separate_value`` at 2 x 256
is the layout and size of brax's PPO network (ReLU where brax uses swish).

The policy is a diagonal Gaussian with a state-independent log std. Its mean is squashed
into [-1, 1] by ``tanh``; the sample itself is not squashed: log-probabilities and the
PPO ratio are computed on the raw sample, and the environment clips the action to
[-1, 1] (both the kinematic and the toy env do). Because the clip happens outside the
distribution, the log-prob of the stored action is exactly the one the ratio needs, and
there is no tanh-Jacobian correction to get wrong.

The recurrent core is reset to zeros on the first step of every episode: each call gets
``start`` [B] (True where the observation is the first of an episode) and applies the
reset before the LSTM step, so a rollout step by step and a sequence forward over the
same data give the same outputs.

Precision (``NetworkConfig.precision``) concerns the network's convolutions and matrix
products only. ``float32`` computes them in full float32; ``tf32`` keeps float32 arrays
but lets the GPU's tensor cores multiply in TensorFloat32 (10-bit mantissa, float32
accumulation), which is what JAX's default precision does on an A100 or H100, so every
run before this setting existed trained as ``tf32``; ``bf16`` computes the encoder, the
core's matmuls and the MLP layers in bfloat16 (flax ``dtype``) from float32 parameters
(``param_dtype``). In every case the parameters, the recurrent state, the heads' outputs
(mean, log std, value), and so the Gaussian, the log-probabilities, the losses, GAE and
the gradients' optimiser are float32. On a CPU ``float32`` and ``tf32`` are the same.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from legnav_jax.agents.policy import PolicyOutput

ENCODERS = ("cnn", "resnet", "flat")
CORES = ("lstm", "mlp")
PRECISIONS = ("float32", "tf32", "bf16")
"""Choices of ``NetworkConfig.precision``."""

STORED_WITHOUT_PRECISION = "tf32"
"""The precision of a network stored before ``precision`` existed: JAX's default, which on
an A100 or H100 multiplies float32 in TensorFloat32 (on a CPU in float32, as ``tf32``
does there)."""

_MATMUL_PRECISION = {
    "float32": lax.Precision.HIGHEST,
    "tf32": lax.Precision.HIGH,
    "bf16": lax.Precision.HIGH,
}


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the actor-critic.

    The paper's policy is ResNet-18 + a 2-layer LSTM of 512; the default here is a small
    CNN + a 1-layer LSTM of 256, which trains much faster on one GPU.

    Attributes:
      kind: ``"actor_critic"`` (names this config's network in
        ``legnav_jax.agents.network_registry``).
      cnn_features: output channels of each conv layer of the depth encoder.
      cnn_kernels: kernel size of each conv layer (square).
      cnn_strides: stride of each conv layer.
      visual_size: width of the dense layer after the CNN.
      embed_size: width of the goal and previous-action embeddings.
      core_size: LSTM hidden size (``core="mlp"``: width of each dense layer).
      core_layers: number of stacked LSTM layers (``core="mlp"``: dense layers).
      init_log_std: initial log standard deviation of the Gaussian policy.
      encoder: ``"cnn"`` (the CNN and embeddings above), ``"resnet"`` (a ResNet-style
        depth encoder, as the authors' ResNet-18: each of the ``cnn_*`` layers becomes a
        stage of a strided convolution followed by ``resnet_blocks`` residual blocks of
        two 3x3 convolutions with group normalisation) or ``"flat"`` (no encoder: the
        flattened depth, goal and previous action, concatenated; needs ``core="mlp"``).
      resnet_blocks: residual blocks per stage of the ``resnet`` encoder.
      core: ``"lstm"`` (recurrent) or ``"mlp"`` (feedforward).
      separate_value: ``core="mlp"`` only: the value head gets a dense stack of its own,
        the same size as the policy's, instead of sharing it (brax's and rsl_rl's layout;
        twice the core's FLOPs).
      precision: arithmetic of the convolutions and matrix products (:data:`PRECISIONS`):
        ``float32`` (full float32 products), ``tf32`` (float32 arrays, TensorFloat32
        products on tensor-core GPUs: JAX's default there) or ``bf16`` (bfloat16
        activations and products, float32 parameters, recurrent state and heads'
        outputs); see the module docstring.
    """

    kind: str = "actor_critic"
    cnn_features: tuple[int, ...] = (16, 32, 32)
    cnn_kernels: tuple[int, ...] = (5, 3, 3)
    cnn_strides: tuple[int, ...] = (2, 2, 1)
    visual_size: int = 128
    embed_size: int = 32
    core_size: int = 256
    core_layers: int = 1
    init_log_std: float = -0.5
    encoder: str = "cnn"
    resnet_blocks: int = 1
    core: str = "lstm"
    separate_value: bool = False
    precision: str = "tf32"

    def __post_init__(self):
        if self.kind != "actor_critic":
            raise ValueError(f"NetworkConfig kind must be 'actor_critic', got {self.kind!r}")
        if self.encoder not in ENCODERS:
            raise ValueError(
                f"NetworkConfig encoder {self.encoder!r} is unknown; use one of "
                f"{', '.join(ENCODERS)}"
            )
        if self.core not in CORES:
            raise ValueError(
                f"NetworkConfig core {self.core!r} is unknown; use one of {', '.join(CORES)}"
            )
        if self.precision not in PRECISIONS:
            raise ValueError(
                f"NetworkConfig precision {self.precision!r} is unknown; use one of "
                f"{', '.join(PRECISIONS)}"
            )
        if self.encoder == "flat" and self.core != "mlp":
            raise ValueError(
                "NetworkConfig encoder='flat' feeds raw pixels to the core and needs "
                f"core='mlp' (brax's network), got core={self.core!r}; use encoder='cnn' "
                "for a recurrent policy"
            )
        if self.separate_value and self.core != "mlp":
            raise ValueError(
                "NetworkConfig separate_value=True gives the value head its own dense stack "
                f"and needs core='mlp', got core={self.core!r}"
            )
        n = len(self.cnn_features)
        if len(self.cnn_kernels) != n or len(self.cnn_strides) != n:
            raise ValueError(
                "NetworkConfig cnn_features, cnn_kernels and cnn_strides need the same length, "
                f"got {self.cnn_features}, {self.cnn_kernels}, {self.cnn_strides}"
            )
        if self.resnet_blocks < 1:
            raise ValueError(f"NetworkConfig resnet_blocks must be >= 1, got {self.resnet_blocks}")
        if self.core_size < 1 or self.core_layers < 1:
            raise ValueError(
                f"NetworkConfig needs core_size >= 1 and core_layers >= 1, got "
                f"{self.core_size} and {self.core_layers}"
            )

    @property
    def dtype(self) -> Any:
        """Dtype of the activations and products (``jnp.bfloat16`` for ``bf16``)."""
        return jnp.bfloat16 if self.precision == "bf16" else jnp.float32

    @property
    def matmul_precision(self) -> lax.Precision:
        """``lax.Precision`` of products of float32 arrays (``bf16``: of the heads)."""
        return _MATMUL_PRECISION[self.precision]


@struct.dataclass
class CoreState:
    """Recurrent state of the LSTM stack.

    A feedforward ``core="mlp"`` has no state; it carries zeros of width 1 that it never
    reads (width 0 would do, but orbax cannot checkpoint zero-size arrays).

    Attributes:
      cell: [L, B, core_size] float32 cell state ([L, B, 1] for ``core="mlp"``).
      hidden: [L, B, core_size] float32 hidden state ([L, B, 1] for ``core="mlp"``).
    """

    cell: jax.Array
    hidden: jax.Array


def initial_core(config: NetworkConfig, batch_size: int) -> CoreState:
    """Zero recurrent state for ``batch_size`` environments (width 1 for an MLP core)."""
    width = config.core_size if config.core == "lstm" else 1
    shape = (config.core_layers, batch_size, width)
    return CoreState(cell=jnp.zeros(shape, jnp.float32), hidden=jnp.zeros(shape, jnp.float32))


def _dense(config: NetworkConfig, features: int, **kwargs: Any) -> nn.Dense:
    """A dense layer in ``config``'s precision, with float32 parameters."""
    return nn.Dense(
        features,
        dtype=config.dtype,
        param_dtype=jnp.float32,
        precision=config.matmul_precision,
        **kwargs,
    )


def _conv(config: NetworkConfig, features: int, kernel: int, stride: int = 1, **kw) -> nn.Conv:
    """A square convolution in ``config``'s precision, with float32 parameters."""
    return nn.Conv(
        features,
        (kernel, kernel),
        strides=(stride, stride),
        dtype=config.dtype,
        param_dtype=jnp.float32,
        precision=config.matmul_precision,
        **kw,
    )


class DepthEncoder(nn.Module):
    """[B, H, W] depth in [0, 1] -> [B, visual_size] features (in ``config.dtype``)."""

    config: NetworkConfig

    @nn.compact
    def __call__(self, depth: jax.Array) -> jax.Array:
        cfg = self.config
        x = depth[..., None]
        for features, kernel, stride in zip(
            cfg.cnn_features, cfg.cnn_kernels, cfg.cnn_strides, strict=True
        ):
            x = nn.relu(_conv(cfg, features, kernel, stride)(x))
        x = x.reshape(x.shape[0], -1)
        return nn.relu(_dense(cfg, cfg.visual_size)(x))


def _groups(features: int) -> int:
    """Groups of a GroupNorm over ``features`` channels: 8 channels each where they
    divide, else one group (layer norm over channels)."""
    return features // 8 if features % 8 == 0 else 1


class ResidualBlock(nn.Module):
    """x + conv(relu(norm(conv(relu(norm(x)))))), two 3x3 convolutions (pre-activation
    ResNet); the last convolution starts at zero, so each block starts as the identity."""

    config: NetworkConfig

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        cfg, features = self.config, x.shape[-1]
        norm = lambda: nn.GroupNorm(_groups(features), dtype=cfg.dtype, param_dtype=jnp.float32)  # noqa: E731
        y = _conv(cfg, features, 3)(nn.relu(norm()(x)))
        y = _conv(cfg, features, 3, kernel_init=nn.initializers.zeros)(nn.relu(norm()(y)))
        return x + y


class ResidualDepthEncoder(nn.Module):
    """[B, H, W] depth in [0, 1] -> [B, visual_size] features: per stage of
    ``cnn_features`` / ``cnn_kernels`` / ``cnn_strides`` a strided convolution and
    ``resnet_blocks`` :class:`ResidualBlock` s (in ``config.dtype``)."""

    config: NetworkConfig

    @nn.compact
    def __call__(self, depth: jax.Array) -> jax.Array:
        cfg = self.config
        x = depth[..., None]
        for features, kernel, stride in zip(
            cfg.cnn_features, cfg.cnn_kernels, cfg.cnn_strides, strict=True
        ):
            x = _conv(cfg, features, kernel, stride)(x)
            for _ in range(cfg.resnet_blocks):
                x = ResidualBlock(cfg)(x)
        x = nn.relu(x).reshape(x.shape[0], -1)
        return nn.relu(_dense(cfg, cfg.visual_size)(x))


DEPTH_ENCODERS = {"cnn": DepthEncoder, "resnet": ResidualDepthEncoder}
"""The depth encoder of each ``NetworkConfig.encoder`` that has one."""


def flatten_observation(obs: Any) -> jax.Array:
    """[..., H W + 6] the depth pixels, goal and previous action of ``obs`` (``depth``
    [..., H, W], ``goal`` and ``prev_action`` [..., 3]), flattened and concatenated: the
    input of ``encoder="flat"`` and of brax's MLP in ``bench brax_ppo``."""
    depth = obs.depth.reshape(obs.depth.shape[:-2] + (-1,))
    return jnp.concatenate([depth, obs.goal, obs.prev_action], axis=-1)


class ObsEncoder(nn.Module):
    """Observation -> [B, visual_size + 2 embed_size] features in ``config.dtype`` (no
    recurrence); ``encoder="flat"``: [B, H W + 6], the observation's values, unchanged."""

    config: NetworkConfig

    @nn.compact
    def __call__(self, obs: Any) -> jax.Array:
        cfg = self.config
        if cfg.encoder == "flat":
            return flatten_observation(obs)
        visual = DEPTH_ENCODERS[cfg.encoder](cfg)(obs.depth)
        goal = nn.relu(_dense(cfg, cfg.embed_size)(obs.goal))
        prev = nn.relu(_dense(cfg, cfg.embed_size)(obs.prev_action))
        return jnp.concatenate([visual, goal, prev], axis=-1)


def _blockwise_orthogonal(key: jax.Array, shape: tuple[int, ...], dtype: Any = jnp.float32):
    """[H, 4H] recurrent kernel: four independent orthogonal [H, H] blocks, one per gate."""
    rows, cols = shape
    blocks = [
        nn.initializers.orthogonal()(k, (rows, rows), dtype)
        for k in jax.random.split(key, cols // rows)
    ]
    return jnp.concatenate(blocks, axis=-1)


class LSTMLayer(nn.Module):
    """One LSTM layer, with the input projection split from the recurrence.

    i, f, g, o = split(x W_x + b + h W_h); c' = sigmoid(f) c + sigmoid(i) tanh(g);
    h' = sigmoid(o) tanh(c'). :meth:`input_gates` is per time step and has no recurrence,
    so a sequence forward computes it for all T x n inputs in one matmul and scans only
    :meth:`recur` (one [n, H] x [H, 4H] matmul per step), as cuDNN's LSTM does.

    In bfloat16 (``dtype``) both matmuls take bfloat16 operands, and the input gates are
    kept in bfloat16 (the [T, n, 4H] array the update stores); the recurrent matmul
    accumulates into float32, and the gate nonlinearities, the cell and the hidden state
    are float32. The cell state is a running sum over up to a whole rollout (128 steps):
    with bfloat16's 8-bit mantissa an increment under 1/256 of the cell's magnitude would
    be lost at every step, so it is carried in float32; the hidden state, in [-1, 1], is
    rounded to bfloat16 only where it enters a matmul. The carry therefore has the same
    float32 shape in every precision, and so do checkpoints.

    Attributes:
      input_size: width of the layer's input x.
      features: H, the hidden size.
      dtype: dtype of the matmuls' operands (and of the input gates).
      precision: ``lax.Precision`` of the matmuls of float32 operands.
    """

    input_size: int
    features: int
    dtype: Any = jnp.float32
    precision: Any = None

    def setup(self):
        gates = 4 * self.features
        self.input_kernel = self.param(
            "input_kernel", nn.initializers.lecun_normal(), (self.input_size, gates)
        )
        self.recurrent_kernel = self.param(
            "recurrent_kernel", _blockwise_orthogonal, (self.features, gates)
        )
        self.bias = self.param("bias", nn.initializers.zeros_init(), (gates,))

    def input_gates(self, x: jax.Array) -> jax.Array:
        """[..., input_size] -> [..., 4H] input part of the gate pre-activations (``dtype``)."""
        kernel = self.input_kernel.astype(self.dtype)
        gates = jnp.matmul(x.astype(self.dtype), kernel, precision=self.precision)
        return gates + self.bias.astype(self.dtype)

    def recur(self, carry: tuple[jax.Array, jax.Array], gates_x: jax.Array):
        """One step: ((c, h) [B, H] float32 each, gates_x [B, 4H]) -> (c', h') float32."""
        cell, hidden = carry
        recurrent = jnp.matmul(
            hidden.astype(self.dtype),
            self.recurrent_kernel.astype(self.dtype),
            precision=self.precision,
            preferred_element_type=jnp.float32,
        )
        i, f, g, o = jnp.split(gates_x.astype(jnp.float32) + recurrent, 4, axis=-1)
        cell = nn.sigmoid(f) * cell + nn.sigmoid(i) * jnp.tanh(g)
        return cell, nn.sigmoid(o) * jnp.tanh(cell)


class ActorCritic(nn.Module):
    """One recurrent step: (core, obs, start) -> (core, PolicyOutput).

    The step is split into :meth:`encode` (per observation, no recurrence), the LSTM
    layers' :meth:`input_gates` (per step) and :meth:`recur` (the recurrence), and
    :meth:`heads` (per step), so :func:`sequence_forward` runs everything but the
    recurrence as batched calls over all T x n steps and scans only :meth:`recur`.

    Attributes:
      config: network sizes.
      action_size: A, the action dimension.
    """

    config: NetworkConfig
    action_size: int

    def setup(self):
        cfg = self.config
        self.encoder = ObsEncoder(cfg)
        feature_size = cfg.visual_size + 2 * cfg.embed_size
        if cfg.core == "lstm":
            self.cells = [
                LSTMLayer(
                    feature_size if layer == 0 else cfg.core_size,
                    cfg.core_size,
                    dtype=cfg.dtype,
                    precision=cfg.matmul_precision,
                    name=f"lstm_{layer}",
                )
                for layer in range(cfg.core_layers)
            ]
        else:
            self.dense = [
                _dense(cfg, cfg.core_size, name=f"mlp_{layer}") for layer in range(cfg.core_layers)
            ]
            if cfg.separate_value:
                self.value_dense = [
                    _dense(cfg, cfg.core_size, name=f"value_mlp_{layer}")
                    for layer in range(cfg.core_layers)
                ]
        # The heads run in float32 whatever the precision: they are [core_size, A] and
        # [core_size, 1] products, and a bfloat16 value (3 significant digits) would be
        # coarser than the value loss it is trained on.
        head = functools.partial(
            nn.Dense, dtype=jnp.float32, param_dtype=jnp.float32, precision=cfg.matmul_precision
        )
        self.policy_head = head(self.action_size, kernel_init=nn.initializers.orthogonal(0.01))
        self.value_head = head(1, kernel_init=nn.initializers.orthogonal(1.0))
        self.log_std = self.param(
            "log_std", nn.initializers.constant(cfg.init_log_std), (self.action_size,)
        )

    def encode(self, obs: Any) -> jax.Array:
        """Features [..., F] of observations with any leading batch axes."""
        lead = obs.goal.shape[:-1]
        flat = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[len(lead) :]), obs)
        features = self.encoder(flat)
        return features.reshape(lead + features.shape[-1:])

    def input_gates(self, layer: int, x: jax.Array) -> jax.Array:
        """Input part [..., 4 core_size] of LSTM layer ``layer``'s gates, any batch axes."""
        return self.cells[layer].input_gates(x)

    def recur(self, layer: int, carry: tuple[jax.Array, jax.Array], gates_x: jax.Array):
        """One recurrent step of LSTM layer ``layer``: ((c, h), gates_x) -> (c', h')."""
        return self.cells[layer].recur(carry, gates_x)

    def feedforward(self, x: jax.Array) -> jax.Array:
        """``core="mlp"``: features [..., F] -> [..., core_size] through the dense layers
        (``separate_value``: [..., 2 core_size], the policy's then the value's stack), in
        ``config.dtype``."""
        stacks = [self.dense] + ([self.value_dense] if self.config.separate_value else [])
        outputs = []
        for stack in stacks:
            h = x
            for layer in stack:
                h = nn.relu(layer(h))
            outputs.append(h)
        return jnp.concatenate(outputs, axis=-1) if len(outputs) > 1 else outputs[0]

    def heads(self, x: jax.Array) -> PolicyOutput:
        """Top-layer hidden state [..., core_size] -> policy mean [..., A] and value [...],
        float32 whatever the input's dtype (``separate_value``: [..., 2 core_size], the
        policy's and the value's halves)."""
        policy_x, value_x = jnp.split(x, 2, axis=-1) if self.config.separate_value else (x, x)
        mean = jnp.tanh(self.policy_head(policy_x))
        value = self.value_head(value_x)[..., 0]
        return PolicyOutput(mean=mean, log_std=self.log_std, value=value)

    def core_step(self, core: CoreState, features: jax.Array, start: jax.Array):
        """Args:
          core: recurrent state, arrays [L, B, core_size].
          features: [B, F] from :meth:`encode`.
          start: [B] bool, True where the observation is the first of an episode; the
            core is reset to zeros there before the step.

        Returns:
          (core, PolicyOutput) after this step.
        """
        if self.config.core == "mlp":
            return core, self.heads(self.feedforward(features))
        keep = (~start)[None, :, None].astype(jnp.float32)
        cell, hidden = core.cell * keep, core.hidden * keep
        x = features
        new_cells, new_hiddens = [], []
        for layer in range(len(self.cells)):
            c, x = self.recur(layer, (cell[layer], hidden[layer]), self.input_gates(layer, x))
            new_cells.append(c)
            new_hiddens.append(x)
        new_core = CoreState(cell=jnp.stack(new_cells), hidden=jnp.stack(new_hiddens))
        return new_core, self.heads(x)

    def __call__(self, core: CoreState, obs: Any, start: jax.Array):
        """Args:
          core: recurrent state, arrays [L, B, core_size].
          obs: observation with ``depth`` [B, H, W], ``goal`` [B, 3], ``prev_action`` [B, 3].
          start: [B] bool, True where ``obs`` is the first of an episode (core reset).

        Returns:
          (core, PolicyOutput) after this step.
        """
        return self.core_step(core, self.encode(obs), start)


def sequence_forward(
    model: ActorCritic,
    params: Any,
    core: CoreState,
    obs: Any,
    start: jax.Array,
    unroll: int = 1,
) -> PolicyOutput:
    """Runs the recurrent policy over sequences, resetting on episode starts.

    Equal to :meth:`ActorCritic.__call__` step by step, but only the recurrence is
    sequential: the CNN (:meth:`ActorCritic.encode`) runs on all T x n observations in one
    batched call, then :func:`recurrent_forward`.

    Args:
      model: the actor-critic.
      params: its parameters.
      core: recurrent state [L, n, core_size] before the first step.
      obs: observations [T, n, ...] (already normalised).
      start: [T, n] bool episode-start flags.
      unroll: time steps per scan iteration (the result does not depend on it).

    Returns:
      PolicyOutput with mean [T, n, A], log_std [A], value [T, n].
    """
    features = model.apply(params, obs, method=ActorCritic.encode)
    return recurrent_forward(model, params, core, features, start, unroll)


def recurrent_forward(
    model: ActorCritic,
    params: Any,
    core: CoreState,
    features: jax.Array,
    start: jax.Array,
    unroll: int = 1,
) -> PolicyOutput:
    """The LSTM stack and heads over encoded sequences ``features`` [T, n, F].

    Each layer's input projection is one matmul over all T x n steps; the layers are
    scanned over time one after the other (``lax.scan``, ``unroll`` steps per iteration),
    each step one [n, H] x [H, 4H] matmul; the heads run batched on the top layer's
    hidden states. A feedforward ``core="mlp"`` runs its dense layers and the heads on all
    T x n steps at once. Arguments and result as in :func:`sequence_forward`.
    """
    if model.config.core == "mlp":
        x = model.apply(params, features, method=ActorCritic.feedforward)
        return model.apply(params, x, method=ActorCritic.heads)
    x = features
    keep = (~start)[..., None].astype(jnp.float32)
    for layer in range(model.config.core_layers):
        gates_x = model.apply(params, layer, x, method=ActorCritic.input_gates)

        def step(carry, inputs, layer=layer):
            gates_t, keep_t = inputs
            carry = model.apply(
                params,
                layer,
                (carry[0] * keep_t, carry[1] * keep_t),
                gates_t,
                method=ActorCritic.recur,
            )
            return carry, carry[1]

        _, x = jax.lax.scan(
            step, (core.cell[layer], core.hidden[layer]), (gates_x, keep), unroll=unroll
        )
    return model.apply(params, x, method=ActorCritic.heads)


@dataclasses.dataclass(frozen=True)
class ActorCriticNetwork:
    """The :class:`~legnav_jax.agents.policy.Network` of an :class:`ActorCritic` (frozen and
    hashable, so it can be a static argument of jitted functions).

    Attributes:
      config: network sizes.
      action_size: A, the action dimension.
    """

    config: NetworkConfig
    action_size: int

    @property
    def module(self) -> ActorCritic:
        """The flax module (for benchmarks that time its parts)."""
        return ActorCritic(self.config, self.action_size)

    def init(self, key: jax.Array, obs: Any) -> Any:
        start = jnp.ones(obs.goal.shape[:1], bool)
        return self.module.init(key, initial_core(self.config, start.shape[0]), obs, start)

    def initial_core(self, batch_size: int) -> CoreState:
        return initial_core(self.config, batch_size)

    def step(
        self, params: Any, core: CoreState, obs: Any, start: jax.Array
    ) -> tuple[CoreState, PolicyOutput]:
        return self.module.apply(params, core, obs, start)

    def sequence(
        self, params: Any, core: CoreState, obs: Any, start: jax.Array, unroll: int = 1
    ) -> PolicyOutput:
        return sequence_forward(self.module, params, core, obs, start, unroll)


def make_network(config: NetworkConfig, action_size: int) -> ActorCriticNetwork:
    """The default network factory: the actor-critic of ``config`` for ``action_size``."""
    return ActorCriticNetwork(config, action_size)
