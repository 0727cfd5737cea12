"""The episode loop: a policy function acting in a batch of environments.

:func:`actor_step` is the one step that every loop takes: the policy acts on the batch's
observations, the environments step on the action clipped to [-1, 1], and the policy's
carry is marked with the episodes that ended. Training rollouts
(:mod:`legnav_jax.agents.rollout`, auto-resetting environments) and evaluation on fixed
episodes (:func:`evaluate`, for learned policies and scripted planners alike) are both
built on it.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents.policy import Act, PolicyCarry, PolicyStep
from legnav_jax.envs.types import EvalEnv, State
from legnav_jax.envs.wrappers import VmapEnv


class BatchEnv(Protocol):
    """A batch of environments (e.g. :class:`~legnav_jax.envs.wrappers.VmapEnv`)."""

    def step(self, params: Any, state: State, action: jax.Array) -> State: ...


@struct.dataclass
class ActorCarry:
    """Where a batch of B environments and its policy stand.

    Attributes:
      env_state: the environments' State, leaves [B, ...].
      policy: the policy's carry (memory [L, B, ...], start flags [B]).
    """

    env_state: State
    policy: PolicyCarry


def actor_step(
    env: BatchEnv,
    env_params: Any,
    act: Act,
    carry: ActorCarry,
    keys: Any,
    deterministic: bool = False,
) -> tuple[ActorCarry, PolicyStep]:
    """The policy acts once in every environment of the batch.

    Args:
      env: the batch of environments.
      env_params: their params.
      act: the policy function.
      carry: the batch and its policy's carry.
      keys: [B] per-environment PRNG keys of the policy's sampling (None when
        deterministic).
      deterministic: take the policy's mean action.

    Returns:
      (carry, step): the carry after the environments stepped (its ``policy.start`` is
      the step's ``done``), and what the policy decided.
    """
    policy, step = act(carry.env_state.obs, carry.policy, keys, deterministic)
    state = env.step(env_params, carry.env_state, jnp.clip(step.action, -1.0, 1.0))
    return ActorCarry(env_state=state, policy=policy.replace(start=state.done)), step


@struct.dataclass
class EvalCarry:
    """Carry of the evaluation loop over fixed episodes (arrays [E, ...]).

    Attributes:
      actor: the environments and the policy's carry.
      finished: [E] bool, the episode has ended.
      result: the metrics pytree recorded when each episode ended ([E] leaves).
      episode: [E] int32 episode indices, from which each step's sampling key is folded.
    """

    actor: ActorCarry
    finished: jax.Array
    result: Any
    episode: jax.Array


def step_keys(env: EvalEnv, key: jax.Array) -> jax.Array:
    """[T] the keys of an evaluation's steps (T = ``env.max_steps``): step t uses the t-th,
    whatever step the evaluation started or resumed at."""
    _, step_key = jax.random.split(key)
    return jax.random.split(step_key, env.max_steps)


def start_episodes(
    env: EvalEnv, env_params: Any, policy: PolicyCarry, episodes: jax.Array, key: jax.Array
) -> tuple[EvalCarry, jax.Array]:
    """The evaluation carry at the start of ``episodes`` ([E] int32), and the keys of its
    steps (:func:`step_keys`).

    Each episode's reset key is folded from its index, as are its steps' sampling keys
    (:func:`episode_step`), so an episode runs the same whichever subset, and wherever in
    the batch, it is evaluated.

    Args:
      policy: the policy's carry for E environments at an episode start.
    """
    reset_key, _ = jax.random.split(key)  # the other half: step_keys
    keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(reset_key, episodes)
    state = jax.vmap(env.reset_to, in_axes=(None, 0, 0))(env_params, keys, episodes)
    num = episodes.shape[0]
    carry = EvalCarry(
        actor=ActorCarry(env_state=state, policy=policy),
        finished=jnp.zeros(num, bool),
        result=state.metrics,
        episode=jnp.asarray(episodes, jnp.int32),
    )
    return carry, step_keys(env, key)


def episode_step(
    env: EvalEnv,
    env_params: Any,
    act: Act,
    deterministic: bool,
    carry: EvalCarry,
    key: jax.Array,
) -> EvalCarry:
    """One step of every episode; records the metrics of each episode at its end.

    Actions are the policy mean when ``deterministic``, else sampled with per-episode
    keys folded from ``key`` and the episode's index. An episode that has ended keeps
    stepping (its recorded result no longer changes).
    """
    keys = None
    if not deterministic:
        keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(key, carry.episode)
    actor, _ = actor_step(VmapEnv(env), env_params, act, carry.actor, keys, deterministic)
    state = actor.env_state
    ends = state.done & ~carry.finished

    def keep_first(new: jax.Array, old: jax.Array) -> jax.Array:
        mask = ends.reshape(ends.shape + (1,) * (new.ndim - 1))
        return jnp.where(mask, new, old)

    return EvalCarry(
        actor=actor,
        finished=carry.finished | state.done,
        result=jax.tree_util.tree_map(keep_first, state.metrics, carry.result),
        episode=carry.episode,
    )


def evaluate(
    env: EvalEnv,
    env_params: Any,
    act: Act,
    policy: PolicyCarry,
    episodes: jax.Array,
    key: jax.Array,
    deterministic: bool = False,
) -> Any:
    """Runs ``episodes`` ([E] int32 indices) to their end; returns their final metrics.

    All episodes step together until every one has ended or the env's step limit
    (which ends every PointNav episode) is reached; step t's keys are the t-th of
    ``max_steps`` keys split from one, so the result does not depend on when the loop
    stops, nor on whether it runs in pieces (:func:`advance`). An episode still running
    at the limit reports its metrics there.

    Args:
      env: the environment (with the evaluation interface: ``reset_to``, ``max_steps``).
      env_params: its params.
      act: the policy function (learned or scripted).
      policy: the policy's carry for E environments at an episode start.
      episodes: [E] int32 episode indices.
      key: PRNG key of the resets and the policy's sampling.
      deterministic: take the policy's mean action.

    Returns:
      The env's metrics pytree with [E] leaves.
    """
    carry, keys = start_episodes(env, env_params, policy, episodes, key)
    _, carry = advance(
        env, env_params, act, carry, keys, jnp.int32(0), env.max_steps, deterministic
    )
    return final_metrics(carry)


def advance(
    env: EvalEnv,
    env_params: Any,
    act: Act,
    carry: EvalCarry,
    keys: jax.Array,
    t: jax.Array,
    stop: jax.Array | int,
    deterministic: bool = False,
) -> tuple[jax.Array, EvalCarry]:
    """Steps an evaluation from step ``t`` until step ``stop``, the env's step limit or
    every episode's end, whichever comes first.

    Args:
      carry: the evaluation at step ``t`` (:func:`start_episodes` gives step 0's).
      keys: [T] the evaluation's step keys (:func:`step_keys`); step t uses the t-th, so
        an evaluation run in pieces ends as one run at once.
      t: [] int32, the steps taken so far.
      stop: the step to stop at (at most ``env.max_steps``).

    Returns:
      (the step reached, the carry there).
    """
    stop = jnp.minimum(jnp.asarray(stop, jnp.int32), env.max_steps)

    def running(loop: tuple[jax.Array, EvalCarry]) -> jax.Array:
        t, carry = loop
        return (t < stop) & ~jnp.all(carry.finished)

    def body(loop: tuple[jax.Array, EvalCarry]) -> tuple[jax.Array, EvalCarry]:
        t, carry = loop
        return t + 1, episode_step(env, env_params, act, deterministic, carry, keys[t])

    return jax.lax.while_loop(running, body, (jnp.asarray(t, jnp.int32), carry))


def evaluation_done(env: EvalEnv, t: jax.Array, carry: EvalCarry) -> jax.Array:
    """[] bool: the evaluation at step ``t`` has nothing left to run."""
    return (t >= env.max_steps) | jnp.all(carry.finished)


def final_metrics(carry: EvalCarry) -> Any:
    """Each episode's metrics: those of its end, or of the last step for an episode still
    running (at the step limit)."""
    unfinished = ~carry.finished

    def fill(last: jax.Array, recorded: jax.Array) -> jax.Array:
        mask = unfinished.reshape(unfinished.shape + (1,) * (last.ndim - 1))
        return jnp.where(mask, last, recorded)

    return jax.tree_util.tree_map(fill, carry.actor.env_state.metrics, carry.result)


def trace(
    env: EvalEnv,
    env_params: Any,
    act: Act,
    policy: PolicyCarry,
    episodes: jax.Array,
    key: jax.Array,
    record: Any,
    deterministic: bool = False,
) -> tuple[Any, jax.Array]:
    """Runs ``episodes`` as :func:`evaluate` does (same resets and keys) for the env's
    whole step limit and records ``record(state)`` (a pytree of [E, ...] leaves) at the
    start and after every step.

    Returns:
      (records with [T + 1, E, ...] leaves, running [T + 1, E] bool: the episode had not
      ended before that record; T = ``env.max_steps``).
    """
    carry, keys = start_episodes(env, env_params, policy, episodes, key)
    first = record(carry.actor.env_state)

    def body(carry: EvalCarry, k: jax.Array):
        running = ~carry.finished
        carry = episode_step(env, env_params, act, deterministic, carry, k)
        return carry, (record(carry.actor.env_state), running)

    _, (records, running) = jax.lax.scan(body, carry, keys)
    stack = lambda a, b: jnp.concatenate([a[None], b], 0)  # noqa: E731
    start = jnp.ones((1,) + running.shape[1:], bool)
    return jax.tree_util.tree_map(stack, first, records), jnp.concatenate([start, running], 0)
