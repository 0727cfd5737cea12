"""The one policy function that every episode loop calls: training rollouts, evaluation,
scripted planners.

A learned policy is a network (anything with the :class:`Network` interface; a new
network is a new factory, e.g. :func:`legnav_jax.agents.networks.make_network`) plus its
parameters and observation statistics::

    make_policy = make_inference_fn(network, obs_clip)
    act = make_policy(params, obs_stats)
    carry, step = act(obs, carry, keys, deterministic)

``act`` maps a batch of observations and the policy's carry (its memory and the
episode-start flags, :class:`PolicyCarry`) to the next carry and a :class:`PolicyStep`
(action, its log-probability, the Gaussian's mean and log std, the value). A scripted
policy (``legnav_jax.planners``) is a function of the same signature, so the rollout
(:mod:`~legnav_jax.agents.rollout`), evaluation (:mod:`~legnav_jax.agents.acting`) and
planners share one loop; an :class:`Agent` bundles a policy function with the arrays it is
made from, for evaluation. After the environment steps, the loop marks the carry with the
episodes that ended (``carry.replace(start=done)``): the next ``act`` then starts those
environments' memory afresh.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.agents import distributions, normalize


@struct.dataclass
class PolicyOutput:
    """One forward step of a network.

    Attributes:
      mean: [B, A] float32 Gaussian mean in [-1, 1].
      log_std: [A] float32 log standard deviation (shared by all states).
      value: [B] float32 state value.
    """

    mean: jax.Array
    log_std: jax.Array
    value: jax.Array


class Network(Protocol):
    """What PPO and the policy function need from a network (the default:
    :class:`legnav_jax.agents.networks.ActorCriticNetwork`).

    The core is the network's memory: a pytree whose leaves all have the batch on axis 1
    (``[L, B, ...]``, as an LSTM stack's layers; a feedforward network carries a small
    placeholder). Every call takes ``start`` [B] bool and starts the memory of the
    environments where it is True afresh before the step, so a step-by-step rollout and a
    sequence forward over the same data agree.
    """

    @property
    def action_size(self) -> int: ...

    def init(self, key: jax.Array, obs: Any) -> Any:
        """Parameters, from a key and one batch-of-1 observation ([1, ...] leaves)."""

    def initial_core(self, batch_size: int) -> Any:
        """The memory of ``batch_size`` environments at an episode's start."""

    def step(self, params: Any, core: Any, obs: Any, start: jax.Array) -> tuple[Any, PolicyOutput]:
        """One step on normalised observations [B, ...]: (core, obs, start) -> (core, out)."""

    def sequence(
        self, params: Any, core: Any, obs: Any, start: jax.Array, unroll: int = 1
    ) -> PolicyOutput:
        """The same steps over normalised sequences [T, n, ...] from ``core``: mean
        [T, n, A], log_std [A], value [T, n]; ``unroll`` may trade compile time for speed
        and never changes the result."""


@struct.dataclass
class PolicyCarry:
    """What a policy carries from one step to the next, for a batch of B environments.

    Attributes:
      core: the policy's memory (a network's core, leaves [L, B, ...]; ``()`` for a
        memoryless scripted policy).
      start: [B] bool, the next observation is the first of an episode.
    """

    core: Any
    start: jax.Array


@struct.dataclass
class PolicyStep:
    """What one ``act`` call decided, per environment.

    Attributes:
      action: [B, A] the action to send: a raw Gaussian sample, or the mean when
        deterministic (the episode loop clips it to [-1, 1]).
      log_prob: [B] log-probability of ``action`` under the policy.
      mean: [B, A] the Gaussian's mean.
      log_std: [B, A] its log standard deviation.
      value: [B] V(obs) (0 for a scripted policy).
    """

    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array
    log_std: jax.Array
    value: jax.Array

    @classmethod
    def scripted(cls, action: jax.Array) -> PolicyStep:
        """The step of a scripted policy that chose ``action`` [B, A]: its own mean, never
        sampled (log_std -inf), log-probability and value 0."""
        zero = jnp.zeros(action.shape[:1], jnp.float32)
        return cls(
            action=action,
            log_prob=zero,
            mean=action,
            log_std=jnp.full_like(action, -jnp.inf),
            value=zero,
        )


def memoryless_carry(batch_size: int) -> PolicyCarry:
    """The carry of a policy without memory (``core`` is ``()``) for ``batch_size``
    environments at an episode's start."""
    return PolicyCarry(core=(), start=jnp.ones(batch_size, bool))


Act = Callable[[Any, PolicyCarry, Any, bool], tuple[PolicyCarry, PolicyStep]]
"""``act(obs, carry, keys, deterministic) -> (carry, step)``: obs [B, ...], keys [B] PRNG
keys (one per environment, so that an environment's draws do not depend on the batch it
is in; unused, and may be None, when deterministic)."""


@dataclasses.dataclass(frozen=True)
class Agent:
    """What an episode loop runs: a policy function made from arrays that the loop takes
    as jit arguments (so large ones, such as a planner's fields, are never baked into the
    compiled program).

    Attributes:
      params: the policy's arrays (a checkpoint's parameters and observation statistics,
        a planner's fields, or None).
      make_policy: (env params, ``params``) -> the policy function.
      initial_carry: batch size -> the policy's carry at an episode start.
    """

    params: Any
    make_policy: Callable[[Any, Any], Act]
    initial_carry: Callable[[int], PolicyCarry]


def initial_carry(network: Network, batch_size: int) -> PolicyCarry:
    """The carry of ``batch_size`` environments that all start an episode."""
    return PolicyCarry(core=network.initial_core(batch_size), start=jnp.ones(batch_size, bool))


def make_inference_fn(
    network: Network, obs_clip: float
) -> Callable[[Any, normalize.RunningStats], Act]:
    """``make_policy(params, obs_stats) -> act`` for a network, as brax's
    ``make_inference_fn``: the observation is normalised with ``obs_stats`` (clipped to
    +-``obs_clip``), the network steps, and the action is sampled from its Gaussian (or is
    its mean when ``deterministic``)."""

    def make_policy(params: Any, obs_stats: normalize.RunningStats) -> Act:
        def act(
            obs: Any, carry: PolicyCarry, keys: Any, deterministic: bool = False
        ) -> tuple[PolicyCarry, PolicyStep]:
            normalized = normalize.normalize(obs_stats, obs, obs_clip)
            core, out = network.step(params, carry.core, normalized, carry.start)
            action = out.mean
            if not deterministic:
                noise = jax.vmap(lambda k: jax.random.normal(k, out.log_std.shape, jnp.float32))(
                    keys
                )
                action = out.mean + jnp.exp(out.log_std) * noise
            step = PolicyStep(
                action=action,
                log_prob=distributions.gaussian_log_prob(out.mean, out.log_std, action),
                mean=out.mean,
                log_std=jnp.broadcast_to(out.log_std, action.shape),
                value=out.value,
            )
            return PolicyCarry(core=core, start=jnp.zeros_like(carry.start)), step

        return act

    return make_policy


def batch_axes(initial_carry: Callable[[int], PolicyCarry], batch: int) -> Any:
    """Which axis of each leaf of a policy's carry is the batch: a tree of ints (or None
    for a leaf shared by the batch) in the carry's structure.

    Networks keep the batch on axis 1 of their memory (``[L, B, ...]``), planners and the
    advisor on axis 0 of theirs: the axis is found as the one that grows with the batch
    between ``initial_carry(batch)`` and ``initial_carry(2 * batch)``.

    Raises:
      ValueError: a leaf has more than one axis that grows with the batch.
    """
    small = jax.eval_shape(lambda: initial_carry(batch))
    large = jax.eval_shape(lambda: initial_carry(2 * batch))

    def axis(a: jax.ShapeDtypeStruct, b: jax.ShapeDtypeStruct) -> int | None:
        grows = [i for i, (m, n) in enumerate(zip(a.shape, b.shape, strict=True)) if m != n]
        if len(grows) > 1:
            raise ValueError(
                f"a policy carry's leaf {a.shape} has several axes that grow with the batch"
            )
        return grows[0] if grows else None

    return jax.tree_util.tree_map(axis, small, large)


def _is_none(x: Any) -> bool:
    return x is None


def grouped_agent(agents: Sequence[Agent]) -> Agent:
    """One agent for a batch of K x G environments in which ``agents[k]`` acts in
    environments ``[k G, (k + 1) G)``.

    The policy function acts as well in any batch of K blocks of n environments, ``agents[k]``
    in block k (an evaluation whose unfinished episodes moved into a smaller batch,
    :mod:`legnav_jax.agents.compaction`).

    The agents are checkpoints of one policy function (one network, one observation clip):
    the first one's ``make_policy`` runs under ``vmap`` over their parameters, stacked on
    a new leading axis, each leaf of its carry split along its own batch axis
    (:func:`batch_axes`). Where the simulator's step time barely grows with the batch, K
    policies cost little more than one.

    Args:
      agents: K agents whose ``params`` have one tree structure and shapes.

    Raises:
      ValueError: no agents, parameters of other structures or shapes, or a carry with a
        leaf shared by the batch.
    """
    if not agents:
        raise ValueError("grouped_agent needs at least one agent")
    shapes = [jax.tree_util.tree_map(lambda x: (x.shape, x.dtype), a.params) for a in agents]
    if any(s != shapes[0] for s in shapes[1:]):
        raise ValueError(
            "agents evaluated together must have parameters of one structure and shape "
            "(checkpoints of one network)"
        )
    num = len(agents)
    first = agents[0]
    params = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[a.params for a in agents])
    core_axes = batch_axes(first.initial_carry, num).core
    if any(a is None for a in jax.tree_util.tree_leaves(core_axes, is_leaf=_is_none)):
        raise ValueError("agents evaluated together need a batch axis in every leaf of their core")

    def split(x: jax.Array, axis: int) -> jax.Array:  # [.., K n, ..] -> [K, .., n, ..]
        shape = x.shape[:axis] + (num, x.shape[axis] // num) + x.shape[axis + 1 :]
        return jnp.moveaxis(x.reshape(shape), axis, 0)

    def merge(x: jax.Array, axis: int) -> jax.Array:  # [K, .., n, ..] -> [.., K n, ..]
        x = jnp.moveaxis(x, 0, axis)
        return x.reshape(x.shape[:axis] + (num * x.shape[axis + 1],) + x.shape[axis + 2 :])

    def make_policy(env_params: Any, stacked: Any) -> Act:
        def act(obs: Any, carry: PolicyCarry, keys: Any, deterministic: bool = False):
            def one(p: Any, o: Any, c: PolicyCarry, k: Any):
                return first.make_policy(env_params, p)(o, c, k, deterministic)

            rows = lambda f, t: jax.tree_util.tree_map(lambda x: f(x, 0), t)  # noqa: E731
            in_core = lambda f, t: jax.tree_util.tree_map(f, t, core_axes)  # noqa: E731
            grouped_carry = PolicyCarry(
                core=in_core(split, carry.core), start=split(carry.start, 0)
            )
            grouped_keys = None if keys is None else split(keys, 0)
            new_carry, step = jax.vmap(one, in_axes=(0, 0, 0, None if keys is None else 0))(
                stacked, rows(split, obs), grouped_carry, grouped_keys
            )
            merged = PolicyCarry(
                core=in_core(merge, new_carry.core), start=merge(new_carry.start, 0)
            )
            return merged, rows(merge, step)

        return act

    def initial(batch_size: int) -> PolicyCarry:
        if batch_size % num:
            raise ValueError(
                f"this grouped agent acts in {num} blocks of environments, so its batch must be "
                f"a multiple of {num}, not {batch_size}"
            )
        return first.initial_carry(batch_size)

    return Agent(params=params, make_policy=make_policy, initial_carry=initial)
