"""RMA phase 2: the adaptation module regresses z_t from the proprioceptive history, on its
own on-policy rollouts, with the phase-1 base policy and encoder frozen.

Each iteration rolls the batch of auto-resetting locomotion environments out for
``rollout_length`` steps: the history of normalised (x_t, a_{t-1}) pairs (50 steps,
zeroed at every episode start) gives z-hat_t = adaptation(history), the base policy acts
(its mean) on z-hat_t, so the module learns on the states its own estimates lead to; the
targets are z_t = encoder(e_t) of the same steps. Then ``num_epochs`` passes of
``num_minibatches`` Adam steps on the mean squared error. The seed runs 1000 iterations
of 80,000 samples in 4 minibatches. One jitted call per iteration, data parallel over a
device mesh as PPO is (gradients averaged with ``pmean``).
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

from legnav_jax.agents import collectives, normalize, rollout
from legnav_jax.control import rma
from legnav_jax.envs.types import Env, State
from legnav_jax.parallel import AXIS


@dataclasses.dataclass(frozen=True)
class AdaptationConfig:
    """Phase-2 settings (the seed's batch: 80,000 samples in 4 minibatches).

    Attributes:
      num_envs: parallel environments (global).
      rollout_length: steps per environment per iteration.
      num_minibatches: minibatches per epoch.
      num_epochs: passes over each rollout.
      learning_rate: Adam learning rate.
      max_grad_norm: global gradient-norm clip.
      iterations: iterations to train for (the seed: 1000).
      obs_clip: the phase-1 normaliser's clip.
    """

    num_envs: int = 4096
    rollout_length: int = 20
    num_minibatches: int = 4
    num_epochs: int = 1
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    iterations: int = 1000
    obs_clip: float = 5.0

    def __post_init__(self):
        samples = self.num_envs * self.rollout_length
        if samples % self.num_minibatches:
            raise ValueError(
                f"AdaptationConfig: {samples} samples per iteration do not split into "
                f"{self.num_minibatches} minibatches"
            )

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.rollout_length


@struct.dataclass
class Teacher:
    """The frozen phase-1 parts.

    Attributes:
      policy: the base policy's flax params.
      encoder: the environment-factor encoder's flax params.
      obs_stats: the phase-1 observation statistics.
      policy_hidden: the base policy's hidden layers (static).
      encoder_hidden: the encoder's hidden layers (static).
    """

    policy: Any
    encoder: Any
    obs_stats: normalize.RunningStats
    policy_hidden: tuple[int, ...] = struct.field(pytree_node=False, default=(128, 128, 128))
    encoder_hidden: tuple[int, ...] = struct.field(pytree_node=False, default=(256, 128))


@struct.dataclass
class AdaptState:
    """Everything phase 2 carries between iterations.

    Attributes:
      params: the adaptation module's params (replicated).
      opt_state: Adam's state (replicated).
      env_state: the batched env State [B] (sharded).
      history: [B, 50, 42] normalised (x, a_prev) pairs, newest first (sharded).
      iteration: [] int32 iterations done.
    """

    params: Any
    opt_state: Any
    env_state: State
    history: jax.Array
    iteration: jax.Array


@struct.dataclass
class Samples:
    """One iteration's regression data, [T, B, ...]."""

    history: jax.Array
    target: jax.Array
    done: jax.Array
    metrics: Any


def _optimizer(config: AdaptationConfig) -> optax.GradientTransformation:
    return optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm), optax.adam(config.learning_rate)
    )


def _z_true(teacher: Teacher, obs: Any) -> jax.Array:
    return rma.EnvEncoder(teacher.encoder_hidden).apply(teacher.encoder, obs.privileged)


def act(
    teacher: Teacher, params: Any, obs: Any, history: jax.Array, clip: float
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The deployed RMA policy on a batch: (obs [B], history [B, 50, 42]) -> (mean action
    [B, 12], the history with this step's pair [B, 50, 42], z-hat [B, 8])."""
    norm = normalize.normalize(teacher.obs_stats, obs, clip)
    history = rma.push_history(history, jnp.concatenate([norm.state, norm.prev_action], -1))
    z_hat = rma.AdaptationModule().apply(params, history)
    action = rma.BasePolicy(teacher.policy_hidden).apply(
        teacher.policy, norm.state, norm.prev_action, norm.command, z_hat
    )
    return action, history, z_hat


def init_state(
    config: AdaptationConfig, env: Env, teacher: Teacher, env_params: Any, key: jax.Array
) -> AdaptState:
    """A fresh phase-2 state (pure and jittable)."""
    k_params, k_env = jax.random.split(key)
    env_state = rollout.batched_env(env).reset(env_params, jax.random.split(k_env, config.num_envs))
    history = jnp.zeros((config.num_envs, rma.HISTORY, rma.PAIR_SIZE), jnp.float32)
    params = rma.AdaptationModule().init(k_params, history[:1])
    del teacher
    return AdaptState(
        params=params,
        opt_state=_optimizer(config).init(params),
        env_state=env_state,
        history=history,
        iteration=jnp.int32(0),
    )


def collect(
    config: AdaptationConfig, env: Env, teacher: Teacher, env_params: Any, state: AdaptState
) -> tuple[AdaptState, Samples]:
    """Rolls the batch out with the adaptation module's own estimates driving the policy."""
    benv = rollout.batched_env(env)
    clip = config.obs_clip

    def step(carry, _):
        env_state, history = carry
        action, history, _ = act(teacher, state.params, env_state.obs, history, clip)
        norm = normalize.normalize(teacher.obs_stats, env_state.obs, clip)
        target = _z_true(teacher, norm)
        next_state = benv.step(env_params, env_state, action)
        keep = (~next_state.done)[:, None, None].astype(jnp.float32)
        out = Samples(
            history=history, target=target, done=next_state.done, metrics=next_state.metrics
        )
        return (next_state, history * keep), out

    (env_state, history), samples = jax.lax.scan(
        step, (state.env_state, state.history), None, length=config.rollout_length
    )
    return state.replace(env_state=env_state, history=history), samples


def mse_loss(params: Any, history: jax.Array, target: jax.Array) -> jax.Array:
    """Mean squared error of z-hat on [N, 50, 42] histories against targets [N, 8]."""
    z_hat = rma.AdaptationModule().apply(params, history)
    return jnp.mean(jnp.square(z_hat - target))


def iteration(
    config: AdaptationConfig,
    env: Env,
    teacher: Teacher,
    env_params: Any,
    state: AdaptState,
    key: jax.Array,
    axis_name: str | None = None,
) -> tuple[AdaptState, dict[str, jax.Array]]:
    """One phase-2 iteration: a rollout, then the regression's epochs of minibatches."""
    state, samples = collect(config, env, teacher, env_params, state)
    num = samples.target.shape[0] * samples.target.shape[1]
    history = samples.history.reshape((num,) + samples.history.shape[2:])
    target = jax.lax.stop_gradient(samples.target.reshape(num, -1))
    size = num // config.num_minibatches
    optimizer = _optimizer(config)

    def epoch(carry, k):
        order = jax.random.permutation(k, num)

        def minibatch(carry, idx):
            params, opt_state = carry
            loss, grads = jax.value_and_grad(mse_loss)(params, history[idx], target[idx])
            grads = collectives.pmean(grads, axis_name)
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), loss

        batches = order[: size * config.num_minibatches].reshape(config.num_minibatches, size)
        return jax.lax.scan(minibatch, carry, batches)

    keys = jax.random.split(
        jax.random.fold_in(key, collectives.axis_index(axis_name)), config.num_epochs
    )
    (params, opt_state), losses = jax.lax.scan(epoch, (state.params, state.opt_state), keys)
    # The rollout's own estimates (before this update) against the targets, and what a
    # constant estimate (the batch mean) would score: the share of z's variance explained.
    z_hat = rma.AdaptationModule().apply(state.params, history)
    mse = collectives.pmean(jnp.mean(jnp.square(z_hat - target)), axis_name)
    mean = collectives.pmean(jnp.mean(target, axis=0), axis_name)
    variance = collectives.pmean(jnp.mean(jnp.square(target - mean)), axis_name)
    metrics = {
        "adaptation/loss": collectives.pmean(jnp.mean(losses), axis_name),
        "adaptation/z_mse": mse,
        "adaptation/z_variance": variance,
        "adaptation/explained": 1.0 - mse / jnp.maximum(variance, 1e-12),
        **rollout.episode_metrics(samples.metrics, samples.done, axis_name),
    }
    state = state.replace(params=params, opt_state=opt_state, iteration=state.iteration + 1)
    return state, metrics


def state_specs() -> AdaptState:
    """PartitionSpec prefix tree of an AdaptState: env arrays split over the batch axis."""
    return AdaptState(params=P(), opt_state=P(), env_state=P(AXIS), history=P(AXIS), iteration=P())


def make_init(config: AdaptationConfig, env: Env, mesh: Mesh):
    """Jitted ``(teacher, env_params, key) -> AdaptState`` laid out on ``mesh``."""
    shardings = jax.tree_util.tree_map(
        lambda spec: NamedSharding(mesh, spec), state_specs(), is_leaf=lambda x: isinstance(x, P)
    )
    return jax.jit(
        lambda teacher, env_params, key: init_state(config, env, teacher, env_params, key),
        out_shardings=shardings,
    )


def make_step(config: AdaptationConfig, env: Env, mesh: Mesh):
    """Jitted, data-parallel ``(teacher, env_params, state, key) -> (state, metrics)``."""
    devices = mesh.shape[AXIS]
    if config.num_envs % devices or (
        (config.num_envs // devices) * config.rollout_length % config.num_minibatches
    ):
        raise ValueError(
            f"num_envs ({config.num_envs}) must split over {devices} devices into whole "
            f"minibatches of {config.num_minibatches}"
        )
    fn = functools.partial(iteration, config, env, axis_name=AXIS)
    specs = state_specs()
    sharded = jax.shard_map(
        lambda teacher, env_params, state, key: fn(teacher, env_params, state, key),
        mesh=mesh,
        in_specs=(P(), P(), specs, P()),
        out_specs=(specs, P()),
        check_vma=False,
    )
    shardings = jax.tree_util.tree_map(
        lambda spec: NamedSharding(mesh, spec), specs, is_leaf=lambda x: isinstance(x, P)
    )
    return jax.jit(
        sharded, out_shardings=(shardings, NamedSharding(mesh, P())), donate_argnums=(2,)
    )
