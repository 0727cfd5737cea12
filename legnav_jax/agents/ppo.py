"""Recurrent PPO with GAE, written as pure functions; one jitted function per iteration
(the rollout is in :mod:`legnav_jax.agents.rollout`, the sequence minibatches in
:mod:`legnav_jax.agents.minibatch`, the loss terms in :mod:`legnav_jax.agents.losses`).

One training iteration is :func:`train_iteration`: a ``lax.scan`` rollout over a batch
of auto-resetting environments, GAE, then ``num_epochs`` epochs of ``num_minibatches``
sequence minibatches (``lax.scan`` inside ``lax.scan``). It is a pure function of
``(config, env, network, env_params, state, key)``, so a whole run is ``vmap``-able over
seeds, and :func:`make_train_step` jits it once, data parallel over a device mesh. The
network comes from outside (any :class:`~legnav_jax.agents.policy.Network`, built by a
factory such as :func:`legnav_jax.agents.networks.make_network`); the rollout acts
through the policy function that :func:`~legnav_jax.agents.policy.make_inference_fn`
makes of it, the same function that evaluation calls.

Data parallelism (``shard_map``): every device holds a slice of the environments,
rolls them out, and computes gradients on its slice of each minibatch; gradients,
advantage statistics, observation statistics and metrics are averaged with
``pmean`` / ``psum`` over the mesh axis. Minibatches are built so that their content does
not depend on the device count: the environments are cut into blocks of
``num_minibatches`` consecutive environments, and each epoch a random permutation per
block (drawn from the block's global index) deals one environment of every block to
every minibatch. One device and D devices therefore see the same minibatches and compute
the same update (up to float summation order), at the same global batch.

Truncation and termination are kept apart: a step that ends by the time limit is
bootstrapped from V(final_obs) computed with the policy's memory before the reset,
never from the new episode's first observation; a terminal step is not bootstrapped.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from legnav_jax.agents import collectives, distributions, losses, minibatch, normalize, rollout
from legnav_jax.agents.acting import ActorCarry
from legnav_jax.agents.policy import Network, PolicyCarry, initial_carry, make_inference_fn
from legnav_jax.envs.types import Env
from legnav_jax.parallel import AXIS


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (Rethinking Sim2Real appendix 5.1 where it gives them).

    Attributes:
      num_envs: parallel environments (global, over all devices).
      rollout_length: steps per environment per iteration (paper: 128 frames).
      gamma: discount factor (paper: 0.99).
      gae_lambda: GAE lambda (paper: 0.95).
      learning_rate: Adam learning rate, initial value when adaptive (paper: 2.5e-4).
      num_epochs: passes over each rollout.
      num_minibatches: sequence minibatches per epoch (split by environment).
      clip_eps: PPO ratio clip epsilon.
      clip_value: clip the value update around the rollout's value estimate by clip_eps.
      value_coef: weight of the value loss.
      entropy_coef: weight of the entropy bonus.
      max_grad_norm: global gradient-norm clip.
      adam_eps: Adam epsilon.
      normalize_advantages: standardise advantages per minibatch.
      normalize_fields: observation fields with running mean/var normalisation (the
        depth image, already in [0, 1], is left alone).
      obs_clip: normalised fields are clipped to [-obs_clip, obs_clip].
      desired_kl: target KL of the adaptive learning rate (legged_gym: 0.01); None keeps
        the learning rate fixed.
      lr_min: lower bound of the adaptive learning rate.
      lr_max: upper bound of the adaptive learning rate.
      sequence_unroll: time steps per iteration of the LSTM scan in the update
        (``lax.scan(unroll=...)``); the same result, fewer loop iterations for XLA.
      sequence_length: time steps of the update's training sequences (truncated
        backpropagation through time); None: the whole rollout. Shorter sequences cut
        each rollout into rollout_length / sequence_length chunks that start from the
        memory the rollout had there, so the LSTM scan runs that many times
        fewer sequential steps over proportionally more sequences. A minibatch holds the
        same environments (all of their chunks) either way.
      update_unroll: unroll the epoch and minibatch loops of the update (the same
        result). It compiles longer, but XLA:CPU runs convolutions in a loop body many
        times slower than outside one (jax-ml/jax#12868; about 8x for our CNN's
        gradient), so the CPU preset turns it on.
    """

    num_envs: int = 64
    rollout_length: int = 128
    gamma: float = 0.99
    gae_lambda: float = 0.95
    learning_rate: float = 2.5e-4
    num_epochs: int = 4
    num_minibatches: int = 2
    clip_eps: float = 0.2
    clip_value: bool = True
    value_coef: float = 0.5
    entropy_coef: float = 0.01
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5
    normalize_advantages: bool = True
    normalize_fields: tuple[str, ...] = ("goal", "prev_action")
    obs_clip: float = 5.0
    desired_kl: float | None = None
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    sequence_unroll: int = 1
    sequence_length: int | None = None
    update_unroll: bool = False

    def __post_init__(self):
        if self.num_envs < 1 or self.rollout_length < 1:
            raise ValueError(
                f"PPOConfig needs num_envs >= 1 and rollout_length >= 1, got {self.num_envs} "
                f"and {self.rollout_length}"
            )
        if self.num_envs % self.num_minibatches:
            raise ValueError(
                f"PPOConfig num_envs ({self.num_envs}) must be a multiple of num_minibatches "
                f"({self.num_minibatches}): minibatches split the rollout by environment"
            )
        if self.sequence_unroll < 1:
            raise ValueError(f"PPOConfig sequence_unroll must be >= 1, got {self.sequence_unroll}")
        if self.sequence_length is not None and (
            self.sequence_length < 1 or self.rollout_length % self.sequence_length
        ):
            raise ValueError(
                f"PPOConfig sequence_length ({self.sequence_length}) must divide "
                f"rollout_length ({self.rollout_length}), or be None for whole rollouts"
            )
        if self.desired_kl is not None and self.desired_kl <= 0:
            raise ValueError(f"PPOConfig desired_kl must be > 0 or None, got {self.desired_kl}")

    @property
    def steps_per_iteration(self) -> int:
        """Environment steps per training iteration (all devices)."""
        return self.num_envs * self.rollout_length

    @property
    def chunk_length(self) -> int:
        """Time steps per training sequence (``sequence_length`` or the whole rollout)."""
        return self.sequence_length or self.rollout_length

    @property
    def envs_per_minibatch(self) -> int:
        """Environments (whole sequences) in one minibatch, all devices."""
        return self.num_envs // self.num_minibatches


@struct.dataclass
class TrainState:
    """Everything a training run carries from one iteration to the next.

    Attributes:
      params: network parameters (replicated).
      opt_state: optimiser state (replicated).
      obs_stats: running observation statistics (replicated).
      lr: [] float32 current learning rate.
      actor: where the next rollout starts (sharded over the batch axis): the batched env
        State [B] and the policy's carry (memory [L, B, ...], start flags [B]).
      iteration: [] int32 completed training iterations.
    """

    params: Any
    opt_state: Any
    obs_stats: normalize.RunningStats
    lr: jax.Array
    actor: ActorCarry
    iteration: jax.Array


@struct.dataclass
class LossInfo:
    """Scalar diagnostics of one minibatch step."""

    policy: jax.Array
    value: jax.Array
    entropy: jax.Array
    approx_kl: jax.Array
    kl: jax.Array
    clipfrac: jax.Array


@struct.dataclass
class UpdateCarry:
    """Carry of the epoch and minibatch scans."""

    params: Any
    opt_state: Any
    lr: jax.Array


# ----------------------------------------------------------------------------- helpers


def make_optimizer(config: PPOConfig) -> optax.GradientTransformation:
    """Global-norm clipping then Adam scaling; the learning rate is applied separately.

    Keeping the learning rate out of the optax chain lets the adaptive-KL rule change it
    from the train state without rebuilding the optimiser.
    """
    return optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm), optax.scale_by_adam(eps=config.adam_eps)
    )


# ----------------------------------------------------------------------------- loss


def ppo_loss(
    params: Any,
    config: PPOConfig,
    network: Network,
    obs_stats: normalize.RunningStats,
    batch: minibatch.Minibatch,
    axis_name: str | None,
) -> tuple[jax.Array, LossInfo]:
    """Total PPO loss of one sequence minibatch and its diagnostics (local means)."""
    tr = batch.transitions
    obs = normalize.normalize(obs_stats, tr.obs, config.obs_clip)
    out = network.sequence(params, batch.core, obs, tr.start, config.sequence_unroll)
    log_std = out.log_std
    log_prob = distributions.gaussian_log_prob(out.mean, log_std, tr.action)
    log_ratio = log_prob - tr.log_prob
    ratio = jnp.exp(log_ratio)

    advantage = batch.advantage
    if config.normalize_advantages:
        mean = collectives.pmean(jnp.mean(advantage), axis_name)
        var = collectives.pmean(jnp.mean(jnp.square(advantage - mean)), axis_name)
        advantage = (advantage - mean) / (jnp.sqrt(var) + 1e-8)

    policy = losses.surrogate_loss(ratio, advantage, config.clip_eps)
    clip = config.clip_eps if config.clip_value else None
    v_loss = losses.value_loss(out.value, tr.value, batch.target, clip)
    entropy = distributions.gaussian_entropy(log_std)
    total = policy + config.value_coef * v_loss - config.entropy_coef * entropy

    info = LossInfo(
        policy=policy,
        value=v_loss,
        entropy=entropy,
        approx_kl=jnp.mean((ratio - 1.0) - log_ratio),
        kl=jnp.mean(losses.gaussian_kl(tr.mean, tr.log_std, out.mean, log_std)),
        clipfrac=jnp.mean((jnp.abs(ratio - 1.0) > config.clip_eps).astype(jnp.float32)),
    )
    return total, info


# ----------------------------------------------------------------------------- experience


def collect_experience(
    config: PPOConfig,
    env: Env,
    network: Network,
    env_params: Any,
    state: TrainState,
    key: jax.Array,
    axis_name: str | None = None,
) -> tuple[ActorCarry, minibatch.Experience]:
    """Rolls ``state``'s environments out with its policy and runs GAE.

    The rollout is :func:`legnav_jax.agents.rollout.rollout`, acting through the policy
    function of ``state``'s parameters and observation statistics.

    Args:
      env: a single environment; it is auto-reset and batched here.

    Returns:
      (carry, experience): the rollout carry after the last step, and the experience.
    """
    act = make_inference_fn(network, config.obs_clip)(state.params, state.obs_stats)
    carry, tr, last_value, chunk_core = rollout.rollout(
        rollout.batched_env(env),
        env_params,
        act,
        state.actor,
        key,
        config.rollout_length,
        config.chunk_length,
        axis_name,
    )
    advantage, target = losses.gae(
        tr.reward,
        tr.value,
        last_value,
        tr.done,
        tr.truncated,
        tr.bootstrap_value,
        config.gamma,
        config.gae_lambda,
    )
    return carry, minibatch.Experience(
        transitions=tr, advantage=advantage, target=target, chunk_core=chunk_core
    )


# ----------------------------------------------------------------------------- update


def adapt_learning_rate(config: PPOConfig, lr: jax.Array, kl: jax.Array) -> jax.Array:
    """legged_gym's adaptive rule: /1.5 above 2 x desired KL, x1.5 below half of it."""
    if config.desired_kl is None:
        return lr
    lr = jnp.where(kl > 2.0 * config.desired_kl, lr / 1.5, lr)
    lr = jnp.where((kl < 0.5 * config.desired_kl) & (kl > 0.0), lr * 1.5, lr)
    return jnp.clip(lr, config.lr_min, config.lr_max)


def update_minibatch(
    config: PPOConfig,
    network: Network,
    obs_stats: normalize.RunningStats,
    axis_name: str | None,
    carry: UpdateCarry,
    batch: minibatch.Minibatch,
) -> tuple[UpdateCarry, LossInfo]:
    """One gradient step on one sequence minibatch (gradients averaged over devices)."""
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)
    (_, info), grads = grad_fn(carry.params, config, network, obs_stats, batch, axis_name)
    grads = collectives.pmean(grads, axis_name)
    info = collectives.pmean(info, axis_name)
    lr = adapt_learning_rate(config, carry.lr, info.kl)
    updates, opt_state = make_optimizer(config).update(grads, carry.opt_state, carry.params)
    params = jax.tree_util.tree_map(lambda p, u: p - lr * u, carry.params, updates)
    return UpdateCarry(params=params, opt_state=opt_state, lr=lr), info


def update_epoch(
    config: PPOConfig,
    network: Network,
    obs_stats: normalize.RunningStats,
    axis_name: str | None,
    experience: minibatch.Experience,
    carry: UpdateCarry,
    key: jax.Array,
) -> tuple[UpdateCarry, LossInfo]:
    """One pass over the rollout in ``num_minibatches`` sequence minibatches."""
    num_local = experience.transitions.start.shape[1]
    indices = minibatch.minibatch_indices(key, num_local, config.num_minibatches, axis_name)
    batches = minibatch.make_minibatches(experience, indices)
    step = functools.partial(update_minibatch, config, network, obs_stats, axis_name)
    return jax.lax.scan(step, carry, batches, unroll=config.update_unroll)


def explained_variance(value: jax.Array, target: jax.Array, axis_name: str | None) -> jax.Array:
    """1 - Var[target - value] / Var[target] over the whole (global) rollout."""

    def variance(x: jax.Array) -> jax.Array:
        mean = collectives.pmean(jnp.mean(x), axis_name)
        return collectives.pmean(jnp.mean(jnp.square(x - mean)), axis_name)

    var_target = variance(target)
    return jnp.where(var_target > 0, 1.0 - variance(target - value) / var_target, 0.0)


# ----------------------------------------------------------------------------- iteration


def train_iteration(
    config: PPOConfig,
    env: Env,
    network: Network,
    env_params: Any,
    state: TrainState,
    key: jax.Array,
    axis_name: str | None = None,
) -> tuple[TrainState, dict[str, jax.Array]]:
    """One PPO iteration: rollout, GAE, epochs of minibatch updates, normaliser update.

    The rollout and the update both use the observation statistics held at the start
    of the iteration (so the PPO ratio is exactly 1 before the first gradient step);
    the statistics are then updated from the rollout's observations for the next one.

    Args:
      config: PPO configuration (static).
      env: a single environment (static); it is auto-reset and batched here.
      network: the policy and value network (static).
      env_params: the environment's parameters pytree (shared by all environments).
      state: the train state; env arrays hold this device's environments.
      key: PRNG key of this iteration.
      axis_name: the device axis inside ``shard_map``, or None on one device.

    Returns:
      (state, metrics): the next state and scalar metrics (identical on all devices).
    """
    k_rollout, k_update = jax.random.split(key)
    carry, experience = collect_experience(
        config, env, network, env_params, state, k_rollout, axis_name
    )
    transitions = experience.transitions
    epoch = functools.partial(update_epoch, config, network, state.obs_stats, axis_name, experience)
    update = UpdateCarry(params=state.params, opt_state=state.opt_state, lr=state.lr)
    update, infos = jax.lax.scan(
        epoch, update, jax.random.split(k_update, config.num_epochs), unroll=config.update_unroll
    )
    obs_stats = normalize.update_stats(state.obs_stats, transitions.obs, axis_name)

    metrics = {
        "loss/policy": jnp.mean(infos.policy),
        "loss/value": jnp.mean(infos.value),
        "loss/entropy": jnp.mean(infos.entropy),
        "ppo/approx_kl": jnp.mean(infos.approx_kl),
        "ppo/kl": jnp.mean(infos.kl),
        "ppo/clipfrac": jnp.mean(infos.clipfrac),
        "ppo/explained_variance": explained_variance(
            transitions.value, experience.target, axis_name
        ),
        "ppo/lr": update.lr,
        "rollout/reward": collectives.pmean(jnp.mean(transitions.reward), axis_name),
        **rollout.episode_metrics(transitions.metrics, transitions.done, axis_name),
    }
    new_state = TrainState(
        params=update.params,
        opt_state=update.opt_state,
        obs_stats=obs_stats,
        lr=update.lr,
        actor=carry,
        iteration=state.iteration + 1,
    )
    return new_state, metrics


def init_train_state(
    config: PPOConfig, env: Env, network: Network, env_params: Any, key: jax.Array
) -> TrainState:
    """A fresh train state: initial parameters, reset environments, fresh policy memory.

    Pure and jittable (and vmappable over ``key`` to train several seeds at once).
    """
    benv = rollout.batched_env(env)
    k_params, k_env = jax.random.split(key)
    env_state = benv.reset(env_params, jax.random.split(k_env, config.num_envs))
    params = network.init(k_params, jax.tree_util.tree_map(lambda x: x[:1], env_state.obs))
    single_obs = jax.tree_util.tree_map(lambda x: x[0], env_state.obs)
    return TrainState(
        params=params,
        opt_state=make_optimizer(config).init(params),
        obs_stats=normalize.init_stats(single_obs, config.normalize_fields),
        lr=jnp.float32(config.learning_rate),
        actor=ActorCarry(env_state=env_state, policy=initial_carry(network, config.num_envs)),
        iteration=jnp.int32(0),
    )


# ----------------------------------------------------------------------------- sharding


def state_specs(state: TrainState) -> TrainState:
    """PartitionSpec prefix tree of a TrainState: env arrays split over AXIS (the batch axis
    of the policy's memory is its axis 1, see :class:`~legnav_jax.agents.policy.Network`)."""
    del state
    return TrainState(
        params=P(),
        opt_state=P(),
        obs_stats=P(),
        lr=P(),
        actor=ActorCarry(env_state=P(AXIS), policy=PolicyCarry(core=P(None, AXIS), start=P(AXIS))),
        iteration=P(),
    )


def state_shardings(mesh: Mesh) -> TrainState:
    """NamedSharding prefix tree of a TrainState on ``mesh``."""
    return jax.tree_util.tree_map(
        lambda spec: NamedSharding(mesh, spec),
        state_specs(None),
        is_leaf=lambda x: isinstance(x, P),
    )


def check_mesh(config: PPOConfig, mesh: Mesh) -> None:
    """Raises ValueError when the environments do not split evenly over the mesh."""
    devices = mesh.shape[AXIS]
    per_device = config.num_envs // devices
    if config.num_envs % devices or per_device % config.num_minibatches:
        raise ValueError(
            f"num_envs ({config.num_envs}) must be a multiple of devices x num_minibatches "
            f"({devices} x {config.num_minibatches}); pick e.g. --num-envs "
            f"{devices * config.num_minibatches * max(1, per_device // config.num_minibatches)}"
        )


def make_init(config: PPOConfig, env: Env, network: Network, mesh: Mesh):
    """Jitted ``(env_params, key) -> TrainState``, laid out on ``mesh``."""
    check_mesh(config, mesh)
    return jax.jit(
        functools.partial(init_train_state, config, env, network),
        out_shardings=state_shardings(mesh),
    )


def make_train_step(config: PPOConfig, env: Env, network: Network, mesh: Mesh):
    """Jitted, data-parallel ``(env_params, state, key) -> (state, metrics)``.

    The iteration runs under ``shard_map`` over ``mesh``'s AXIS: each device rolls out
    its slice of the environments and gradients are averaged with ``pmean``. The state
    is donated, so its buffers are reused for the next one.
    """
    check_mesh(config, mesh)
    fn = functools.partial(train_iteration, config, env, network, axis_name=AXIS)
    specs = state_specs(None)
    sharded = jax.shard_map(
        fn,
        mesh=mesh,
        in_specs=(P(), specs, P()),
        out_specs=(specs, P()),
        # Envs may return constants (e.g. ``fell`` of the kinematic backend) in carried
        # state; the varying-axis type check would reject them as scan carries.
        check_vma=False,
    )
    # Explicit output shardings keep the state's layout fixed from one call to the next
    # (on a one-device mesh the inferred ones would drop the axis and force a retrace).
    out_shardings = (state_shardings(mesh), NamedSharding(mesh, P()))
    return jax.jit(sharded, out_shardings=out_shardings, donate_argnums=(1,))
