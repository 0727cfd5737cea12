"""The trained walking policies as agents (policy functions over locomotion observations),
for the episode loop and the tracking benchmark.

- :func:`ppo_agent`: a phase-1 policy from its PPO network (the expert, reading e_t
  through its encoder, or the robust baseline), its Gaussian's mean.
- :func:`expert_agent`, :func:`robust_agent`: the same from a weights file's teacher
  (:func:`agents_of` builds every agent a weights file holds).
- :func:`rma_agent`: the deployed RMA policy: the base policy on z-hat from the
  adaptation module, whose 50-step history is the agent's memory (its carry's core,
  [50, B, 42]: the batch on axis 1, as every policy memory), zeroed at episode starts.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from legnav_jax.agents import normalize, policy
from legnav_jax.agents.policy import Agent, PolicyCarry, PolicyStep, memoryless_carry
from legnav_jax.agents.rma import adaptation
from legnav_jax.control import rma


def ppo_agent(network: Any, params: Any, obs_stats: Any, obs_clip: float) -> Agent:
    """A phase-1 policy (deterministic when asked) as an agent."""
    make_policy = policy.make_inference_fn(network, obs_clip)
    return Agent(
        params=(params, obs_stats),
        make_policy=lambda env_params, p: make_policy(*p),
        initial_carry=lambda n: policy.initial_carry(network, n),
    )


def rma_agent(teacher: adaptation.Teacher, adaptation_params: Any, obs_clip: float) -> Agent:
    """The deployed RMA policy (base policy on the adaptation module's z-hat) as an agent;
    its actions are the base policy's means (it is not sampled)."""

    def make_policy(env_params: Any, params: Any):
        del env_params
        teacher_, adapt = params

        def act(obs: Any, carry: PolicyCarry, keys: Any, deterministic: bool = True):
            del keys, deterministic
            keep = (~carry.start)[:, None, None].astype(jnp.float32)
            history = jnp.swapaxes(carry.core, 0, 1) * keep  # [B, 50, 42]
            action, history, _ = adaptation.act(teacher_, adapt, obs, history, obs_clip)
            step = PolicyStep.scripted(action)
            core = jnp.swapaxes(history, 0, 1)
            return PolicyCarry(core=core, start=jnp.zeros_like(carry.start)), step

        return act

    def initial_carry(batch: int) -> PolicyCarry:
        core = jnp.zeros((rma.HISTORY, batch, rma.PAIR_SIZE), jnp.float32)
        return PolicyCarry(core=core, start=jnp.ones(batch, bool))

    return Agent(
        params=(teacher, adaptation_params), make_policy=make_policy, initial_carry=initial_carry
    )


def teacher_of(weights: dict[str, Any]) -> adaptation.Teacher:
    """The frozen phase-1 parts held in a weights file
    (:func:`legnav_jax.control.rma.read_weights`)."""
    norm = weights["normalizer"]
    stats = normalize.RunningStats(
        mean={k: jnp.asarray(v, jnp.float32) for k, v in norm["mean"].items()},
        var={k: jnp.asarray(v, jnp.float32) for k, v in norm["var"].items()},
        count=jnp.float32(1.0),
    )
    hidden = lambda name: tuple(int(h) for h in np.asarray(weights[name]).reshape(-1))  # noqa: E731
    return adaptation.Teacher(
        policy=weights["policy"],
        encoder=weights["encoder"] or None,
        obs_stats=stats,
        policy_hidden=hidden("policy_hidden"),
        encoder_hidden=hidden("encoder_hidden"),
    )


def expert_agent(teacher: adaptation.Teacher, obs_clip: float) -> Agent:
    """The phase-1 expert from a teacher: the base policy on z = encoder(e_t)."""
    return _feedforward(teacher, obs_clip, extrinsics=True)


def robust_agent(teacher: adaptation.Teacher, obs_clip: float) -> Agent:
    """The robust baseline from a teacher: the base policy without z."""
    return _feedforward(teacher, obs_clip, extrinsics=False)


def _feedforward(teacher: adaptation.Teacher, obs_clip: float, extrinsics: bool) -> Agent:
    def make_policy(env_params: Any, teacher_: adaptation.Teacher):
        del env_params

        def act(obs: Any, carry: PolicyCarry, keys: Any, deterministic: bool = True):
            del keys, deterministic
            norm = normalize.normalize(teacher_.obs_stats, obs, obs_clip)
            z = None
            if extrinsics:
                z = rma.EnvEncoder(teacher_.encoder_hidden).apply(teacher_.encoder, norm.privileged)
            action = rma.BasePolicy(teacher_.policy_hidden).apply(
                teacher_.policy, norm.state, norm.prev_action, norm.command, z
            )
            step = PolicyStep.scripted(action)
            return carry.replace(start=jnp.zeros_like(carry.start)), step

        return act

    return Agent(params=teacher, make_policy=make_policy, initial_carry=memoryless_carry)


def agents_of(weights: dict[str, Any]) -> dict[str, Agent]:
    """The agents a weights file holds: ``rma`` and ``expert`` (an RMA run), or
    ``robust`` (the baseline's)."""
    teacher = teacher_of(weights)
    clip = float(weights["normalizer"]["clip"])
    if not weights["extrinsics"]:
        return {"robust": robust_agent(teacher, clip)}
    return {
        "rma": rma_agent(teacher, weights["adaptation"], clip),
        "expert": expert_agent(teacher, clip),
    }
