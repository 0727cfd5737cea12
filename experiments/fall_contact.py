"""Do a kinematic policy's falls in the MJX backend follow wall contact?

``python experiments/fall_contact.py CHECKPOINT [--controller raibert] [--split train
--num-scenes 4] [--num-episodes 60] [--seed 0] [--window 2] [--out FILE.json]``

Runs the policy in the dynamic backend like ``legnav_jax.eval`` does, but keeps every
step's collision and fall flags, then compares the fall rate per step after a collision
(within the last ``window`` steps, the current one included) with the fall rate
otherwise, and reports how many falls had a collision just before them. A ratio well
above 1 says falls follow contact; a ratio near 1 says they do not.

``fall_per_collision`` (falls within ``window`` steps of a collision, per step with a
collision, with a Wilson 95% interval) is the number the kinematic simulator's
``--collision-fall-prob`` takes to model those falls.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from pathlib import Path

import jax
import numpy as np

from legnav_jax import eval as eval_lib
from legnav_jax import train
from legnav_jax.agents import acting


def trace(env, agent, env_params, agent_params, episodes, key):
    """Per-step [T, E] collision counts, fall flags and 'still running' masks."""
    act = agent.make_policy(env_params, agent_params)
    carry, keys = acting.start_episodes(
        env, env_params, agent.initial_carry(episodes.shape[0]), episodes, key
    )

    def body(carry, k):
        new = acting.episode_step(env, env_params, act, False, carry, k)
        m = new.actor.env_state.metrics
        return new, (m.collisions, m.fell, ~carry.finished)

    _, out = jax.lax.scan(body, carry, keys)
    return out


def attribute(collisions: np.ndarray, fell: np.ndarray, active: np.ndarray, window: int):
    """Fall rates per step with and without a collision in the last ``window`` steps."""
    previous = np.concatenate([np.zeros_like(collisions[:1]), collisions[:-1]])
    collided = (collisions - previous > 0) & active
    recent = np.zeros_like(collided)
    for lag in range(window):
        recent[lag:] |= collided[: collided.shape[0] - lag]
    falls = (fell > 0) & active
    with_contact, without = active & recent, active & ~recent
    rate_with = falls[with_contact].mean() if with_contact.any() else float("nan")
    rate_without = falls[without].mean() if without.any() else float("nan")
    after, n_collided = int((falls & recent).sum()), int(collided.sum())
    per_collision = after / n_collided if n_collided else None
    return {
        "window_steps": window,
        "active_steps": int(active.sum()),
        "steps_with_recent_collision": int(with_contact.sum()),
        "falls": int(falls.sum()),
        "falls_after_collision": after,
        "collision_steps": n_collided,
        "fall_per_collision": per_collision,
        "fall_per_collision_ci95": list(eval_lib.wilson_interval(after, n_collided))
        if n_collided
        else None,
        "fall_rate_per_step_after_collision": float(rate_with),
        "fall_rate_per_step_otherwise": float(rate_without),
        # None: no fall at all without a recent collision (the ratio is unbounded).
        "ratio": float(rate_with / rate_without) if rate_without > 0 else None,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoint")
    p.add_argument("--controller", default="raibert")
    p.add_argument("--split", default="val")
    p.add_argument("--num-scenes", type=int)
    p.add_argument("--num-episodes", type=int)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--window", type=int, default=2)
    p.add_argument("--out")
    args = p.parse_args()

    trained = eval_lib.read_trained_config(args.checkpoint)
    config = dataclasses.replace(trained, sim="dynamic", controller=args.controller)
    env, env_params = train.make_env(config, split=args.split, num_scenes=args.num_scenes)
    agent, _ = eval_lib.restore_policy(args.checkpoint, None, config, env, env_params)
    episodes = eval_lib.episode_subset(env.num_episodes(env_params), args.num_episodes)
    out = jax.jit(functools.partial(trace, env, agent))(
        env_params, agent.params, episodes, jax.random.PRNGKey(args.seed)
    )
    collisions, fell, active = (np.asarray(x) for x in out)
    result = {
        "checkpoint": str(Path(args.checkpoint).resolve()),
        "split": args.split,
        "num_episodes": int(episodes.shape[0]),
        "by_window": [attribute(collisions, fell, active, w) for w in range(1, args.window + 1)],
    }
    print(json.dumps(result, indent=2))
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
