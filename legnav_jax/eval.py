"""``python -m legnav_jax.eval``: success, SPL and collisions of a trained policy.

    python -m legnav_jax.eval --checkpoint runs/NAME [--sim dynamic --noise coupled
        --controller raibert] [--split val] [--seeds 3]

Every episode of the split is run exactly once per seed, all in parallel, with actions
sampled from the policy (Habitat's default; ``--deterministic`` takes the mean action).
The recurrent core starts from zero. The simulator may differ
from the one trained in (``--sim``, ``--noise``, ``--controller``), which is how the
sim2sim transfer numbers are measured. Seeds change the sampled actions and the
simulator's randomness (actuation noise, the MJX backend). The report holds means with
95% confidence intervals over all (episode, seed) pairs (Wilson score intervals for 0/1
metrics such as success, the normal approximation otherwise) and per-seed means; it is
printed as a table and written as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from legnav_jax import train
from legnav_jax.agents import checkpoint, networks, normalize, ppo

REPORTED = ("success", "spl", "collisions", "episode_length", "episode_return")
"""Episode metrics that the report summarises."""

REPORTED_IF_PRESENT = ("fell", "sim_invalid")
"""Failure metrics summarised too when the env has them (PointNav; the toy env does not):
in the dynamic backend a policy can fail by falling or by a non-finite state."""

Z_95 = 1.959964
"""Two-sided 95% quantile of the standard normal."""


@struct.dataclass
class EvalCarry:
    """Carry of the evaluation scan over steps (arrays [E, ...])."""

    env_state: Any
    core: networks.CoreState
    start: jax.Array
    finished: jax.Array
    result: Any


def max_steps(env: Any) -> int:
    """The env's episode step limit (PointNav: the robot's; the toy env: its config's)."""
    robot = getattr(env, "robot", None)
    return robot.nav.max_steps if robot is not None else env.max_steps


def num_episodes(env: Any, params: Any) -> int:
    """Number of fixed episodes ``reset_to`` accepts (PointNav: the split's)."""
    episodes = getattr(params, "episodes", None)
    return episodes.num_episodes if episodes is not None else env.num_episodes(params)


def eval_step(
    config: ppo.PPOConfig,
    env: Any,
    deterministic: bool,
    env_params: Any,
    policy_params: Any,
    obs_stats: normalize.RunningStats,
    carry: EvalCarry,
    key: jax.Array,
) -> tuple[EvalCarry, None]:
    """One step of every episode; records metrics at each episode's end.

    Actions are the policy mean when ``deterministic``, else sampled with per-episode
    keys folded from ``key``.
    """
    model = ppo.make_model(config, env.action_size)
    obs = normalize.normalize(obs_stats, carry.env_state.obs, config.obs_clip)
    core, out = model.apply(policy_params, carry.core, obs, carry.start)
    action = out.mean
    if not deterministic:
        keys = jax.random.split(key, action.shape[0])
        noise = jax.vmap(lambda k: jax.random.normal(k, out.log_std.shape))(keys)
        action = action + jnp.exp(out.log_std) * noise
    action = jnp.clip(action, -1.0, 1.0)
    state = jax.vmap(env.step, in_axes=(None, 0, 0))(env_params, carry.env_state, action)
    ends = state.done & ~carry.finished

    def keep_first(new: jax.Array, old: jax.Array) -> jax.Array:
        mask = ends.reshape(ends.shape + (1,) * (new.ndim - 1))
        return jnp.where(mask, new, old)

    result = jax.tree_util.tree_map(keep_first, state.metrics, carry.result)
    return EvalCarry(
        env_state=state,
        core=core,
        start=jnp.zeros_like(carry.start),
        finished=carry.finished | state.done,
        result=result,
    ), None


def read_trained_config(run_dir: str | Path, iteration: int | None = None) -> train.TrainConfig:
    """The config a run was trained with (its newest checkpoint's, or ``iteration``'s).

    A fitted noise model (``--noise path.json``) that has moved or been deleted since is
    replaced by the copy the run directory keeps.
    """
    ckpt = checkpoint.Checkpointer(run_dir)
    trained = train.config_from_dict(ckpt.read_meta(iteration)["config"])
    ckpt.close()
    kept_model = Path(run_dir) / train.NOISE_MODEL_COPY
    if trained.noise.endswith(".json") and not Path(trained.noise).exists() and kept_model.exists():
        trained = dataclasses.replace(trained, noise=str(kept_model))
    return trained


def restore_policy(
    run_dir: str | Path, iteration: int | None, config: ppo.PPOConfig, env: Any, env_params: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """({"params", "obs_stats"}, checkpoint meta) of a run, shaped for ``env``."""
    shapes = jax.eval_shape(
        functools.partial(ppo.init_train_state, config, env),
        env_params,
        jax.random.PRNGKey(0),
    )
    ckpt = checkpoint.Checkpointer(run_dir)
    policy, meta = ckpt.restore_subset(
        {"params": shapes.params, "obs_stats": shapes.obs_stats}, iteration
    )
    ckpt.close()
    return policy, meta


def start_episodes(
    config: ppo.PPOConfig, env: Any, env_params: Any, episodes: jax.Array, key: jax.Array
) -> tuple[EvalCarry, jax.Array]:
    """The evaluation carry at the start of ``episodes`` ([E] int32), and the key of the steps.

    Each episode's reset key is folded from its index, so an episode starts the same
    whichever subset it is evaluated in.
    """
    reset_key, step_key = jax.random.split(key)
    keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(reset_key, episodes)
    state = jax.vmap(env.reset_to, in_axes=(None, 0, 0))(env_params, keys, episodes)
    num = episodes.shape[0]
    carry = EvalCarry(
        env_state=state,
        core=networks.initial_core(config.network, num),
        start=jnp.ones(num, bool),
        finished=jnp.zeros(num, bool),
        result=state.metrics,
    )
    return carry, step_key


def evaluate_episodes(
    config: ppo.PPOConfig,
    env: Any,
    deterministic: bool,
    env_params: Any,
    policy_params: Any,
    obs_stats: normalize.RunningStats,
    episodes: jax.Array,
    key: jax.Array,
) -> Any:
    """Runs ``episodes`` ([E] int32 indices) to their end; returns their final metrics.

    An episode that has not ended after the robot's step limit (which ends every
    PointNav episode) reports its metrics at the limit.
    """
    carry, step_key = start_episodes(config, env, env_params, episodes, key)
    step = functools.partial(
        eval_step, config, env, deterministic, env_params, policy_params, obs_stats
    )
    carry, _ = jax.lax.scan(step, carry, jax.random.split(step_key, max_steps(env)))
    unfinished = ~carry.finished

    def fill(last: jax.Array, recorded: jax.Array) -> jax.Array:
        mask = unfinished.reshape(unfinished.shape + (1,) * (last.ndim - 1))
        return jnp.where(mask, last, recorded)

    return jax.tree_util.tree_map(fill, carry.env_state.metrics, carry.result)


def episode_subset(total: int, count: int | None) -> jax.Array:
    """[count] int32 episode indices spread evenly over ``range(total)`` (all if None).

    Episodes are stored scene by scene, so an even spread keeps every scene in a subset.
    """
    if count is None:
        return jnp.arange(total, dtype=jnp.int32)
    if not 1 <= count <= total:
        raise ValueError(
            f"--num-episodes must be in [1, {total}] (the split's episodes), got {count}"
        )
    return jnp.asarray(np.linspace(0, total, count, endpoint=False).astype(np.int32))


def wilson_interval(successes: float, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a proportion; stays inside [0, 1] and is not empty at 0 or n."""
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(per_seed: list[dict[str, np.ndarray]]) -> dict[str, Any]:
    """Means, 95% CIs over (episode, seed) pairs and per-seed means of each metric.

    0/1 metrics (success, fell, ...) get the Wilson score interval, which does not collapse
    to a point at 0% or 100% as the normal approximation does; the others the normal
    approximation of the mean.
    """
    summary: dict[str, Any] = {}
    for name in per_seed[0]:
        values = np.concatenate([np.asarray(s[name], np.float64) for s in per_seed])
        n = values.size
        mean = float(values.mean())
        if np.isin(values, (0.0, 1.0)).all():
            ci = list(wilson_interval(float(values.sum()), n))
        else:
            half = Z_95 * float(values.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
            ci = [mean - half, mean + half]
        summary[name] = {
            "mean": mean,
            "ci95": ci,
            "per_seed": [float(np.mean(s[name])) for s in per_seed],
            "n": n,
        }
    return summary


def table(summary: dict[str, Any]) -> str:
    """The summary as an aligned text table."""
    lines = [f"{'metric':<16}{'mean':>10}{'95% CI':>24}"]
    for name, s in summary.items():
        low, high = s["ci95"]
        lines.append(f"{name:<16}{s['mean']:>10.4f}   [{low:>8.4f}, {high:>8.4f}]")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m legnav_jax.eval", description=__doc__.split("\n")[0]
    )
    p.add_argument("--checkpoint", required=True, help="run directory (holds checkpoints/)")
    p.add_argument("--iteration", type=int, help="checkpoint iteration (default newest)")
    p.add_argument("--sim", help="simulator to evaluate in (default: the training one)")
    p.add_argument("--noise", help="actuation noise (default: the training one)")
    p.add_argument("--controller", help="low-level controller (default: the training one)")
    p.add_argument("--split", default="val")
    p.add_argument("--num-scenes", type=int, help="only the first scenes of the split")
    p.add_argument(
        "--num-episodes",
        type=int,
        help="an evenly spaced subset of this many episodes (default all)",
    )
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument(
        "--deterministic",
        action="store_true",
        help="take the policy's mean action instead of sampling",
    )
    p.add_argument("--out", help="JSON path (default <checkpoint>/eval_<split>_<sim>_<noise>.json)")
    return p


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluates the checkpoint the arguments name; returns the JSON report."""
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    trained = read_trained_config(args.checkpoint, args.iteration)
    overrides = {k: getattr(args, k) for k in ("sim", "noise", "controller")}
    config = dataclasses.replace(trained, **{k: v for k, v in overrides.items() if v})
    env, env_params = train.make_env(config, split=args.split, num_scenes=args.num_scenes)
    policy, meta = restore_policy(args.checkpoint, args.iteration, config.ppo, env, env_params)

    evaluate = jax.jit(functools.partial(evaluate_episodes, config.ppo, env, args.deterministic))
    episodes = episode_subset(num_episodes(env, env_params), args.num_episodes)
    per_seed = []
    for seed in range(args.seeds):
        metrics = evaluate(
            env_params,
            policy["params"],
            policy["obs_stats"],
            episodes,
            jax.random.PRNGKey(seed),
        )
        names = REPORTED + tuple(n for n in REPORTED_IF_PRESENT if hasattr(metrics, n))
        per_seed.append({name: np.asarray(getattr(metrics, name)) for name in names})
    summary = summarize(per_seed)
    return {
        "checkpoint": str(Path(args.checkpoint).resolve()),
        "iteration": meta["iteration"],
        "robot": config.robot,
        "env": config.env,
        "trained_in": {
            "sim": trained.sim,
            "noise": trained.noise,
            "controller": trained.controller,
        },
        "evaluated_in": {"sim": config.sim, "noise": config.noise, "controller": config.controller},
        "split": args.split,
        "num_episodes": int(episodes.shape[0]),
        "seeds": args.seeds,
        "deterministic": args.deterministic,
        "metrics": summary,
    }


def main(argv: Sequence[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    try:
        report = run(args)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e
    evaluated = report["evaluated_in"]
    out = (
        Path(args.out)
        if args.out
        else Path(args.checkpoint)
        / (f"eval_{args.split}_{evaluated['sim']}_{Path(evaluated['noise']).stem}.json")
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(out)
    print(
        f"{report['robot']} trained in {report['trained_in']['sim']}, evaluated in "
        f"{evaluated['sim']} ({report['split']}: {report['num_episodes']} episodes x "
        f"{report['seeds']} seeds)"
    )
    print(table(report["metrics"]))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
