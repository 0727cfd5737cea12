"""``python -m legnav_jax.eval``: success, SPL and collisions of a trained policy or planner.

    python -m legnav_jax.eval --checkpoint runs/NAME [--sim dynamic --noise coupled
        --controller raibert] [--split val] [--seeds 3]
    python -m legnav_jax.eval --planner oracle [--robot spot --sim dynamic]
    python -m legnav_jax.eval --planner visual [--robot a1 --sim dynamic --controller rma]
        [--advisor runs/advisor_a1/advisor.msgpack] [--randomize slippery]

Every episode of the split is run exactly once per seed, all in parallel, with actions
sampled from the policy (Habitat's default; ``--deterministic`` takes the mean action).
The recurrent core starts from zero. A registered planner (``--planner``) runs through
the same loop (:func:`legnav_jax.agents.acting.evaluate`). The simulator may differ
from the one trained in (``--sim``, ``--noise``, ``--controller``), which is how the
sim2sim transfer numbers are measured. Seeds change the sampled actions and the
simulator's randomness (actuation noise, the MJX backend); an episode's keys are folded
from its index, so its result does not depend on the episodes evaluated beside it. The
report holds means with 95% confidence intervals over all (episode, seed) pairs (Wilson
score intervals for 0/1 metrics such as success, the normal approximation otherwise) and
per-seed means; it is printed as a table and written as JSON.

``--together RUN [RUN ...]`` evaluates more checkpoints of the same robot, network and
environment in the same batch as ``--checkpoint`` (the batch is K times larger, each
policy acting in its own block of environments on the same episodes and keys), and writes
one report for each (``--together-out``). Each policy's results are those it gets alone;
where the simulator's step time barely grows with the batch, K policies cost little more
than one.

``--max-minutes M`` (with ``--out``) lets an evaluation too long for one sitting pause:
it runs in pieces of ``--chunk-steps`` steps and, M minutes after the command started
(building the env and the policies, and the first piece's compilation, count), writes
where it stands to ``<out>.progress.npz`` and exits with status 3; it pauses before a
piece that would end past M minutes (one expected to take as long as the last; the first
piece, which compiles, always runs), so that a caller with a hard time limit (a GPU
job's) gets the progress. The same command then goes on from there, and the report it
ends with is the one a single run gives (:mod:`legnav_jax.agents.progress`).

``--compact N`` runs the evaluation in pieces as well and, between them, moves the
unfinished episodes into a batch half as large whenever they fit, never below N
environments (:mod:`legnav_jax.agents.compaction`): the batch no longer steps every
finished episode until the slowest one ends. Each episode runs as it would in the full
batch (up to the rounding of batched arithmetic), so a paused evaluation may go on with
or without it.

``--advisor PATH`` puts the safety advisor (``legnav_jax.safety.runtime``) around the
policy or planner, in the dynamic backend: its heads read the last 0.5 s of
proprioception at 5 Hz, a predicted fall lowers the forward-speed limit, a detected
collision marks an obstacle in a planner's map.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax import episode_plot, train
from legnav_jax.agents import acting, checkpoint, compaction, policy, ppo
from legnav_jax.agents import progress as progress_lib
from legnav_jax.envs.factors import RANDOMIZATIONS
from legnav_jax.planners import registry as planner_registry
from legnav_jax.safety import runtime as advisor_runtime
from legnav_jax.tasks import pointnav
from legnav_jax.tasks import registry as env_registry

REPORTED = ("success", "spl", "collisions", "episode_length", "episode_return")
"""Episode metrics that the report summarises."""

REPORTED_IF_PRESENT = ("fell", "sim_invalid")
"""Failure metrics summarised too when the env has them (PointNav; the toy env does not):
in the dynamic backend a policy can fail by falling or by a non-finite state."""

Z_95 = 1.959964
"""Two-sided 95% quantile of the standard normal."""


PAUSED_EXIT_STATUS = 3
"""The exit status of an evaluation that paused at ``--max-minutes`` (run it again)."""

PROGRESS_EVERY_S = 30.0
"""Seconds between the lines a pausable evaluation prints on stderr about where it stands."""


class Paused(Exception):
    """An evaluation stopped at its time budget; its progress is on disk."""


def make_stepper(env: Any, agent: policy.Agent, deterministic: bool):
    """Jitted pieces of an evaluation that may pause: ``start(env_params, agent_params,
    episodes, key) -> carry``, ``advance(env_params, agent_params, carry, key, t, stop)
    -> (t, carry, done)`` and ``finish(carry) -> metrics [E]``
    (:func:`legnav_jax.agents.acting.advance`)."""

    def start(env_params, agent_params, episodes, key):
        carry = agent.initial_carry(episodes.shape[0])
        return acting.start_episodes(env, env_params, carry, episodes, key)[0]

    def advance(env_params, agent_params, carry, key, t, stop):
        act = agent.make_policy(env_params, agent_params)
        keys = acting.step_keys(env, key)
        t, carry = acting.advance(env, env_params, act, carry, keys, t, stop, deterministic)
        return t, carry, acting.evaluation_done(env, t, carry)

    return jax.jit(start), jax.jit(advance), jax.jit(acting.final_metrics)


def make_evaluator(env: Any, agent: policy.Agent, deterministic: bool):
    """Jitted ``(env_params, agent_params, episodes [E], key) -> metrics [E]``: the
    episodes run once with ``agent``'s policy (:func:`legnav_jax.agents.acting.evaluate`)."""

    def run(env_params, agent_params, episodes, key):
        act = agent.make_policy(env_params, agent_params)
        carry = agent.initial_carry(episodes.shape[0])
        return acting.evaluate(env, env_params, act, carry, episodes, key, deterministic)

    return jax.jit(run)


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
    run_dir: str | Path,
    iteration: int | None,
    config: train.TrainConfig,
    env: Any,
    env_params: Any,
) -> tuple[policy.Agent, dict[str, Any]]:
    """A run's policy (its checkpoint's parameters and observation statistics), shaped
    for ``env``, and the checkpoint's meta."""
    network = train.make_network(config, env)
    shapes = jax.eval_shape(
        functools.partial(ppo.init_train_state, config.ppo, env, network),
        env_params,
        jax.random.PRNGKey(0),
    )
    ckpt = checkpoint.Checkpointer(run_dir)
    restored, meta = ckpt.restore_subset(
        {"params": shapes.params, "obs_stats": shapes.obs_stats}, iteration
    )
    ckpt.close()
    make_policy = policy.make_inference_fn(network, config.ppo.obs_clip)
    agent = policy.Agent(
        params=restored,
        make_policy=lambda env_params, p: make_policy(p["params"], p["obs_stats"]),
        initial_carry=functools.partial(policy.initial_carry, network),
    )
    return agent, meta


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


Bounds = tuple[float | None, float | None]
"""(low, high) of a value's range; None for no bound on that side."""

METRIC_BOUNDS: dict[str, Bounds] = {
    "success": (0.0, 1.0),
    "spl": (0.0, 1.0),
    "fell": (0.0, 1.0),
    "sim_invalid": (0.0, 1.0),
    "collisions": (0.0, None),
    "distance_to_goal": (0.0, None),
    "path_length": (0.0, None),
    "episode_length": (0.0, None),
    "invalid_action": (0.0, None),
}
"""The range each episode metric can take, to which its normal-approximation and t
intervals are clipped (:func:`metric_bounds`)."""


def metric_bounds(name: str) -> Bounds:
    """The range of metric ``name`` (:data:`METRIC_BOUNDS`; unbounded for other metrics)."""
    return METRIC_BOUNDS.get(name, (None, None))


def clip_interval(low: float, high: float, bounds: Bounds) -> list[float]:
    """[low, high] clipped to ``bounds``."""
    floor, ceiling = bounds
    return [
        low if floor is None else max(floor, low),
        high if ceiling is None else min(ceiling, high),
    ]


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
    approximation of the mean, clipped to the metric's range (:data:`METRIC_BOUNDS`).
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
            ci = clip_interval(mean - half, mean + half, metric_bounds(name))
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
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--checkpoint", help="run directory (holds checkpoints/)")
    which.add_argument(
        "--planner",
        choices=planner_registry.names(),
        help="evaluate a scripted planner instead of a trained policy",
    )
    p.add_argument("--iteration", type=int, help="checkpoint iteration (default newest)")
    p.add_argument(
        "--together",
        nargs="+",
        metavar="RUN",
        help="more run directories evaluated in the same batch as --checkpoint (same robot, "
        "network and environment; their newest checkpoints), one report each",
    )
    p.add_argument(
        "--together-out",
        nargs="+",
        metavar="JSON",
        help="--together: the report paths, one per run (default <run>/eval_<...>.json)",
    )
    p.add_argument("--robot", help="--planner: the robot (default spot)")
    p.add_argument("--sim", help="simulator to evaluate in (default: the training one)")
    p.add_argument("--noise", help="actuation noise (default: the training one)")
    p.add_argument("--controller", help="low-level controller (default: the training one)")
    p.add_argument(
        "--randomize",
        dest="randomization",
        choices=tuple(RANDOMIZATIONS),
        help="dynamic sim: environment factors drawn at every reset (default: the training ones)",
    )
    p.add_argument(
        "--control-dt",
        type=float,
        help="seconds per action (default: the training run's; --planner: the planner's "
        "own rate, 0.1 s for visual)",
    )
    train.add_measured_model_flags(p)
    train.add_implementation_flags(p)
    train.add_scenes_flag(p)
    p.add_argument(
        "--glass-panes",
        action="store_const",
        const=True,
        help="a glass pane (collides, casts no depth) across every episode's path, in a "
        "scene of its own (legnav_jax.scenes.glass)",
    )
    p.add_argument("--split", default="val")
    p.add_argument("--num-scenes", type=int, help="only the first scenes of the split")
    p.add_argument(
        "--num-episodes",
        type=int,
        help="an evenly spaced subset of this many episodes (default all)",
    )
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument(
        "--advisor",
        help="the safety advisor's weights (python -m legnav_jax.safety train) around the "
        "policy or planner; dynamic sim only",
    )
    p.add_argument(
        "--advisor-variant",
        choices=("full", "light"),
        default="full",
        help="the advisor's heads: full (50 steps) or light (20)",
    )
    p.add_argument(
        "--deterministic",
        action="store_true",
        help="take the policy's mean action instead of sampling",
    )
    p.add_argument(
        "--gallery",
        type=int,
        default=0,
        help="draw the N worst episodes of seed 0 (top-down: map, geodesic path, "
        "trajectory, collisions) into <report stem>_gallery/",
    )
    p.add_argument(
        "--max-minutes",
        type=float,
        help="pause before this much wall-clock time from the command's start has passed "
        "(before a piece of --chunk-steps that would end past it), writing the progress "
        "beside --out (<out>.progress.npz; exit status 3); the same command goes on from "
        "there",
    )
    p.add_argument(
        "--chunk-steps",
        type=int,
        default=25,
        help="--max-minutes, --compact: steps between checks of the clock and of the batch",
    )
    p.add_argument(
        "--compact",
        type=int,
        default=0,
        metavar="N",
        help="run in pieces of --chunk-steps and, between pieces, move the unfinished episodes "
        "into a batch half as large, again and again while they fit, never below N "
        "environments (0: off): for a simulator whose step costs less in a smaller batch "
        "(MJX on a GPU)",
    )
    p.add_argument(
        "--out",
        help="JSON path (default <checkpoint>/eval_<split>_<sim>_<noise>.json; --planner: "
        "runs/eval_<planner>_<robot>_<split>_<sim>_<noise>.json)",
    )
    return p


_SIM_FLAGS = (
    "sim",
    "noise",
    "controller",
    "collision_response",
    "footprint_shape",
    "physics",
    "randomization",
    "measured_model",
    "model_mapping",
    "self_collisions",
    "scenes",
    "glass_panes",
)


@dataclasses.dataclass(frozen=True)
class Setup:
    """What the arguments name: the config, the env and its params, the agent."""

    config: train.TrainConfig
    trained: train.TrainConfig | None
    env: Any
    env_params: Any
    agent: policy.Agent
    iteration: int | None


def setup(args: argparse.Namespace) -> Setup:
    """The env and agent of ``--checkpoint`` or ``--planner`` with the sim overrides."""
    overrides = {k: getattr(args, k) for k in _SIM_FLAGS if getattr(args, k) is not None}
    if args.control_dt is not None:
        overrides["control_dt"] = args.control_dt
    elif args.planner:
        overrides["control_dt"] = planner_registry.control_dt(args.planner)
    if args.planner:
        trained = None
        config = train.TrainConfig(robot=args.robot or train.TrainConfig.robot, **overrides)
    else:
        if args.robot:
            raise ValueError("--robot is for --planner; a checkpoint evaluates its own robot")
        trained = read_trained_config(args.checkpoint, args.iteration)
        config = dataclasses.replace(trained, **overrides)
    if args.advisor:
        return _advised_setup(args, config, trained)
    env, env_params = env_registry.make(config.env, config, args.split, args.num_scenes)
    if args.planner:
        agent, iteration = planner_registry.make(args.planner, env, env_params), None
    else:
        agent, meta = restore_policy(args.checkpoint, args.iteration, config, env, env_params)
        iteration = meta["iteration"]
    return Setup(config, trained, env, env_params, agent, iteration)


def _advised_setup(
    args: argparse.Namespace, config: train.TrainConfig, trained: train.TrainConfig | None
) -> Setup:
    """:func:`setup` with the safety advisor around the agent: PointNav in the dynamic
    backend that records the proprioceptive history (``safety.runtime.make_env``)."""
    if config.env != "pointnav":
        raise ValueError(f"--advisor advises PointNav agents; this run's env is {config.env!r}")
    if config.sim != "dynamic":
        raise ValueError(
            f"--advisor needs --sim dynamic (its heads read legged proprioception), got "
            f"{config.sim!r}"
        )
    if config.measured_model:
        raise ValueError("--advisor does not drive a --measured-model yet; leave one out")
    if args.gallery:
        raise ValueError("--gallery does not draw advised episodes yet; leave one out")
    advisor = advisor_runtime.load_advisor(args.advisor, args.advisor_variant, config.robot)
    if advisor.controller is not None and advisor.controller != config.controller:
        print(
            f"warning: the advisor {args.advisor} was trained on the {advisor.controller} "
            f"walker's proprioception and advises a {config.controller} walker here; train "
            f"one with `python -m legnav_jax.safety train --controller {config.controller}`",
            file=sys.stderr,
        )
    nav_config = pointnav.config_for_run(config, args.split, args.num_scenes)
    env, env_params = advisor_runtime.make_env(nav_config)
    if args.planner:
        agent = advisor_runtime.advised_planner(env, env_params, advisor, args.planner)
        iteration = None
    else:
        inner, meta = restore_policy(args.checkpoint, args.iteration, config, env.env, env_params)
        agent = advisor_runtime.advised_for(env, inner, advisor)
        iteration = meta["iteration"]
    return Setup(config, trained, env, env_params, agent, iteration)


TRAINING_ONLY = ("seed", "total_steps", "checkpoint_every", "print_every", "ppo", "network")
"""Run settings that checkpoints evaluated together may differ in: they shape training,
not the environment (the network and the observation clip are compared on their own)."""


def _sim_settings(config: train.TrainConfig) -> dict[str, Any]:
    """The settings of ``config`` that pick the simulator (:data:`_SIM_FLAGS`)."""
    return {k: getattr(config, k) for k in _SIM_FLAGS}


def _for_run(args: argparse.Namespace, run_dir: str) -> argparse.Namespace:
    """``args`` for the ``--together`` run ``run_dir`` (its newest checkpoint)."""
    return argparse.Namespace(**{**vars(args), "checkpoint": run_dir, "iteration": None})


def _together(args: argparse.Namespace, first: Setup) -> list[Setup]:
    """The setups of ``--together``'s runs, checked against ``first``'s."""
    if args.planner or args.advisor or args.gallery:
        raise ValueError(
            "--together evaluates checkpoints alone: leave out --planner, --advisor and --gallery"
        )
    if args.together_out and len(args.together_out) != len(args.together):
        raise ValueError(
            f"--together-out names {len(args.together_out)} reports for "
            f"{len(args.together)} --together runs; give one per run or none"
        )
    setups = []
    reference = {k: v for k, v in first.config.to_dict().items() if k not in TRAINING_ONLY}
    for run_dir in args.together:
        other = setup(_for_run(args, run_dir))
        settings = {k: v for k, v in other.config.to_dict().items() if k not in TRAINING_ONLY}
        differ = [k for k in reference if settings.get(k) != reference[k]]
        if differ:
            named = "; ".join(f"{k}: {reference[k]!r} vs {settings.get(k)!r}" for k in differ)
            flags = " ".join("--" + k.replace("_", "-") for k in differ)
            raise ValueError(
                f"{run_dir} is not evaluated in the environment of {args.checkpoint} ({named}); "
                f"evaluate it on its own, or set these for all ({flags}) where the command "
                "line has them"
            )
        if (other.config.network, other.config.ppo.obs_clip) != (
            first.config.network,
            first.config.ppo.obs_clip,
        ):
            raise ValueError(
                f"{run_dir} has another network or observation clip than {args.checkpoint}; "
                "evaluate it on its own"
            )
        setups.append(other)
    return setups


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluates the checkpoint or planner the arguments name; returns the JSON report.
    With ``--gallery N``, the N worst episodes of seed 0 are drawn into
    ``<report stem>_gallery/`` beside the report."""
    return run_all(args)[0]


def run_all(args: argparse.Namespace) -> list[dict[str, Any]]:
    """:func:`run`, and with ``--together`` the reports of every run evaluated in the
    batch: ``--checkpoint``'s first, then the ``--together`` runs in their order."""
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    first = setup(args)
    setups = [first] + (_together(args, first) if getattr(args, "together", None) else [])
    env, env_params = first.env, first.env_params
    episodes = episode_subset(env.num_episodes(env_params), args.num_episodes)
    count = int(episodes.shape[0])
    if len(setups) == 1:
        agent, batch = first.agent, episodes
    else:
        agent = policy.grouped_agent([s.agent for s in setups])
        batch = jnp.tile(episodes, len(setups))
    runs = [args.checkpoint] + list(getattr(args, "together", None) or [])
    if getattr(args, "max_minutes", None) is None and not getattr(args, "compact", 0):
        evaluate = make_evaluator(env, agent, args.deterministic)
        per_seed: list[list[dict[str, np.ndarray]]] = [[] for _ in setups]
        for seed in range(args.seeds):
            metrics = evaluate(env_params, agent.params, batch, jax.random.PRNGKey(seed))
            _append_blocks(per_seed, metrics, count)
    else:
        fingerprint = {
            "runs": runs,  # as given: a resumed call may run from another root
            "iterations": [s.iteration for s in setups],
            "planner": args.planner,
            "evaluated_in": _sim_settings(first.config),
            "control_dt": first.config.control_dt,
            "split": args.split,
            "num_scenes": args.num_scenes,
            "episodes": np.asarray(episodes).tolist(),
            "seeds": args.seeds,
            "deterministic": args.deterministic,
        }
        per_seed = _run_pausable(args, env, env_params, agent, batch, count, fingerprint)
    reports = []
    for k, s in enumerate(setups):
        report = _report(args, s, runs[k], episodes, per_seed[k])
        if len(setups) > 1:
            report["evaluated_together_with"] = [
                str(Path(r).resolve()) for j, r in enumerate(runs) if j != k
            ]
        reports.append(report)
    report = reports[0]
    if args.gallery:
        out = Path(args.out) if args.out else default_out(args, report)
        folder = out.with_name(out.stem + "_gallery")
        paths = episode_plot.write_gallery(
            env,
            env_params,
            first.agent,
            per_seed[0][0],
            np.asarray(episodes),
            args.gallery,
            folder,
            deterministic=args.deterministic,
        )
        report["gallery"] = [str(p) for p in paths]
    return reports


def _append_blocks(per_seed: list[list[dict]], metrics: Any, count: int) -> None:
    """Appends one seed's metrics [K * count] to each of the K policies' results."""
    names = REPORTED + tuple(n for n in REPORTED_IF_PRESENT if hasattr(metrics, n))
    for k, results in enumerate(per_seed):
        block = slice(k * count, (k + 1) * count)
        results.append({n: np.asarray(getattr(metrics, n))[block] for n in names})


@dataclasses.dataclass
class StepClock:
    """Host-side timing of one call's pieces of a pausable evaluation. The first piece
    holds the compilation (and a resumed call's copy of its state to the device), so the
    rate in steps/s counts only the pieces after it: what the next call can plan with."""

    max_steps: int
    began: float = dataclasses.field(default_factory=time.monotonic)
    first_piece_s: float | None = None
    last_piece_s: float | None = None
    steps_after_first: int = 0
    seconds_after_first: float = 0.0
    last_line: float = dataclasses.field(default_factory=time.monotonic)

    def piece(self, steps: int, now: float | None = None) -> None:
        """Counts a finished piece of ``steps`` navigation steps."""
        now = time.monotonic() if now is None else now
        before = self.began + (self.first_piece_s or 0.0) + self.seconds_after_first
        self.last_piece_s = now - before
        if self.first_piece_s is None:
            self.first_piece_s = now - self.began
        else:
            self.seconds_after_first = now - self.began - self.first_piece_s
            self.steps_after_first += steps

    def next_piece_ends_after(self, deadline: float, now: float | None = None) -> bool:
        """True if a next piece, taking as long as the last, would end after ``deadline``
        (a ``time.monotonic()`` time, s); True before any piece has run only once the
        deadline has passed."""
        now = time.monotonic() if now is None else now
        return now + (self.last_piece_s or 0.0) > deadline

    def steps_per_second(self) -> float | None:
        """Steps/s after the first piece; None until a second piece has run."""
        if self.steps_after_first == 0 or self.seconds_after_first <= 0.0:
            return None
        return self.steps_after_first / self.seconds_after_first

    def describe(self, step: int) -> str:
        """Where the current seed stands at ``step`` and how fast this call has gone."""
        first = f"a first piece of {self.first_piece_s:.0f} s (compilation included)"
        rate = self.steps_per_second()
        if rate is None:
            return f"step {step}/{self.max_steps}, {first}"
        left = datetime.timedelta(seconds=round((self.max_steps - step) / rate))
        return (
            f"step {step}/{self.max_steps}, {rate:.3g} steps/s after {first}, "
            f"at most {left} to the step limit"
        )

    def due(self, now: float | None = None) -> bool:
        """True once :data:`PROGRESS_EVERY_S` have passed since the last line (resets)."""
        now = time.monotonic() if now is None else now
        if now - self.last_line < PROGRESS_EVERY_S:
            return False
        self.last_line = now
        return True


def progress_path(out: str | Path) -> Path:
    """Where ``--max-minutes`` keeps the progress of the evaluation reported at ``out``."""
    out = Path(out)
    return out.with_name(out.name + ".progress.npz")


def _run_pausable(
    args: argparse.Namespace,
    env: Any,
    env_params: Any,
    agent: policy.Agent,
    batch: jax.Array,
    count: int,
    fingerprint: dict[str, Any],
) -> list[list[dict[str, np.ndarray]]]:
    """The seeds' results, run in pieces of ``--chunk-steps``.

    With ``--max-minutes`` it starts from the progress at ``<out>.progress.npz`` if there
    is one and raises :class:`Paused` (progress saved) before a piece that would end past
    that time after ``args.started`` (a ``time.monotonic()`` time, set by :func:`main`;
    else now). With
    ``--compact N`` the unfinished episodes move into a smaller batch between pieces
    (:mod:`legnav_jax.agents.compaction`), at a call's start and then while twice its
    first piece's time (which holds a compilation) is left; the progress is always of the
    full batch.
    """
    pausing = getattr(args, "max_minutes", None) is not None
    if pausing and not args.out:
        raise ValueError("--max-minutes needs --out: the progress is kept beside the report")
    if args.chunk_steps < 1:
        raise ValueError(f"--chunk-steps must be >= 1, got {args.chunk_steps}")
    if pausing and not args.max_minutes > 0:
        raise ValueError(f"--max-minutes must be > 0, got {args.max_minutes}")
    compact = getattr(args, "compact", 0)
    if compact < 0:
        raise ValueError(f"--compact must be >= 0 environments (0: off), got {compact}")
    started = getattr(args, "started", None) or time.monotonic()
    deadline = started + 60.0 * args.max_minutes if pausing else math.inf
    path = progress_path(args.out) if pausing else None
    start, advance, finish = make_stepper(env, agent, args.deterministic)
    groups = batch.shape[0] // count
    per_seed: list[list[dict[str, np.ndarray]]] = [[] for _ in range(groups)]
    resumed = None
    if path is not None and path.exists():
        like = jax.eval_shape(start, env_params, agent.params, batch, jax.random.PRNGKey(0))
        resumed = progress_lib.load(path, fingerprint, like)
        per_seed = resumed.results
        print(f"resuming {path}: seed {resumed.seed}, step {resumed.step}", file=sys.stderr)
    clock = StepClock(max_steps=env.max_steps)
    # A piece's outputs come back committed to the device when any input is; its first
    # inputs are committed too, or jit sees new argument shardings at the second piece and
    # compiles it again (minutes for an external robot's MJX model on a GPU).
    commit = functools.partial(jax.device_put, device=jax.devices()[0])
    batch_size = int(batch.shape[0])
    shrink = _Shrinker(agent, batch_size, groups, compact) if compact else None
    for seed in range(len(per_seed[0]), args.seeds):
        key = jax.random.PRNGKey(seed)
        if resumed is not None and resumed.seed == seed:
            carry, t = commit(resumed.carry), commit(jnp.int32(resumed.step))
        else:
            carry, t = commit(start(env_params, agent.params, batch, key)), commit(jnp.int32(0))
        running = carry if shrink is None else shrink.begin(carry)
        while True:
            # A smaller batch compiles anew (minutes for an external robot in MJX on a
            # GPU): a pausing call shrinks only while twice its first piece is left.
            first = clock.first_piece_s
            if shrink is not None and (first is None or deadline - time.monotonic() > 2 * first):
                running = shrink.between_pieces(running)
            before = int(t)
            t, running, done = advance(
                env_params, agent.params, running, key, t, t + args.chunk_steps
            )
            finished = bool(done)  # waits for the piece
            clock.piece(int(t) - before)
            if finished:
                break
            if clock.due():
                where = "" if shrink is None else f", {shrink.describe()}"
                print(
                    f"eval seed {seed + 1}/{args.seeds}: {clock.describe(int(t))}{where}",
                    file=sys.stderr,
                )
            if clock.next_piece_ends_after(deadline):
                carry = running if shrink is None else shrink.end(running)
                progress = progress_lib.Progress(
                    seed=seed, step=int(t), carry=jax.device_get(carry), results=per_seed
                )
                progress_lib.save(path, fingerprint, progress)
                raise Paused(
                    f"paused at seed {seed + 1}/{args.seeds}, {clock.describe(int(t))}, "
                    f"after {(time.monotonic() - started) / 60:.3g} of its "
                    f"{args.max_minutes:.3g} min; the same command goes on from {path}"
                )
        carry = running if shrink is None else shrink.end(running)
        _append_blocks(per_seed, finish(carry), count)
    return per_seed


class _Shrinker:
    """``--compact``: the full batch of one seed's evaluation, and the smaller batch its
    unfinished episodes run in (:mod:`legnav_jax.agents.compaction`)."""

    def __init__(self, agent: policy.Agent, batch_size: int, groups: int, floor: int):
        self.groups, self.floor, self.full_size = groups, floor, batch_size
        axes = policy.batch_axes(agent.initial_carry, batch_size)
        self._take = jax.jit(functools.partial(compaction.take, policy_axes=axes))
        self._put = jax.jit(functools.partial(compaction.put, policy_axes=axes))

    def begin(self, carry: acting.EvalCarry) -> acting.EvalCarry:
        """Starts a seed at its full batch ``carry``; returns the batch to run."""
        self.full, self.index, self.rows = carry, None, None
        self.block = self.full_size // self.groups
        return carry

    def between_pieces(self, running: acting.EvalCarry) -> acting.EvalCarry:
        """The batch to run the next piece in: ``running`` or, once the unfinished
        episodes fit in a smaller one, that."""
        ran = np.asarray(jax.device_get(running.finished))
        finished = ran
        if self.rows is not None:  # the rows left out had all ended when they were
            finished = np.ones(self.full_size, bool)
            finished[self.rows] = ran
        size = compaction.group_size(finished, self.groups, self.block, self.floor)
        if size == self.block:
            return running
        self.full, self.block = self.end(running), size
        self.rows = compaction.rows(finished, self.groups, size)
        self.index = jax.device_put(jnp.asarray(self.rows), jax.devices()[0])
        return self._take(self.full, self.index)

    def end(self, running: acting.EvalCarry) -> acting.EvalCarry:
        """The full batch, with ``running``'s episodes written back into it."""
        return running if self.index is None else self._put(self.full, self.index, running)

    def describe(self) -> str:
        """The batch the unfinished episodes run in."""
        return f"in a batch of {self.groups * self.block} of {self.full_size}"


def _report(
    args: argparse.Namespace,
    s: Setup,
    checkpoint_dir: str | None,
    episodes: jax.Array,
    per_seed: list[dict[str, np.ndarray]],
) -> dict[str, Any]:
    """The JSON report of one evaluated checkpoint or planner."""
    config, trained = s.config, s.trained
    report = {
        "checkpoint": str(Path(checkpoint_dir).resolve()) if checkpoint_dir else None,
        "planner": args.planner,
        "iteration": s.iteration,
        "robot": config.robot,
        "env": config.env,
        "trained_in": _sim_settings(trained) if trained else None,
        "evaluated_in": _sim_settings(config),
        "control_dt": config.control_dt,
        "split": args.split,
        "num_episodes": int(episodes.shape[0]),
        "seeds": args.seeds,
        "deterministic": args.deterministic,
        "compact": int(getattr(args, "compact", 0)),
        "advisor": (
            {"weights": str(Path(args.advisor).resolve()), "variant": args.advisor_variant}
            if args.advisor
            else None
        ),
        "metrics": summarize(per_seed),
    }
    if config.glass_panes:
        report["glass_pane_episodes"] = glass_pane_episodes(s.env_params, episodes)
    return report


def glass_pane_episodes(env_params: Any, episodes: jax.Array) -> int:
    """How many of ``episodes`` have a glass pane in their scene (``--glass-panes`` keeps
    an episode's own scene where a pane would block its way or cover its start or goal)."""
    transparent = env_params.scenes.transparent
    if transparent is None:
        return 0
    with_pane = np.asarray(transparent).any(axis=-1)
    return int(with_pane[np.asarray(env_params.episodes.scene)[np.asarray(episodes)]].sum())


def default_out(args: argparse.Namespace, report: dict[str, Any]) -> Path:
    """Where the report goes when ``--out`` is not given."""
    where = report["evaluated_in"]
    stem = f"{args.split}_{where['sim']}_{Path(where['noise']).stem}"
    if where["randomization"] != "none":
        stem += f"_{where['randomization']}"
    if where["glass_panes"]:
        stem += "_glass"
    if report.get("advisor"):
        stem += "_advised"
    if where["measured_model"]:
        model = Path(where["measured_model"])
        stem += f"_on_{model.parent.name}_{model.stem}"
    if args.planner:
        return Path("runs") / f"eval_{args.planner}_{report['robot']}_{stem}.json"
    return Path(args.checkpoint) / f"eval_{stem}.json"


def main(argv: Sequence[str] | None = None) -> None:
    started = time.monotonic()
    args = _parser().parse_args(argv)
    args.started = started  # --max-minutes counts from here
    try:
        if args.together_out and not args.together:
            raise ValueError("--together-out names the reports of --together runs; add them")
        reports = run_all(args)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e
    except Paused as e:
        print(e)
        raise SystemExit(PAUSED_EXIT_STATUS) from e
    outs = [Path(args.out) if args.out else default_out(args, reports[0])]
    for k, run_dir in enumerate(args.together or ()):
        if args.together_out:
            outs.append(Path(args.together_out[k]))
        else:
            outs.append(default_out(_for_run(args, run_dir), reports[k + 1]))
    for report, out in zip(reports, outs, strict=True):
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(out.suffix + ".tmp")
        tmp.write_text(json.dumps(report, indent=2))
        tmp.replace(out)
        what = (
            f"planner {args.planner}"
            if args.planner
            else f"{'/'.join(Path(report['checkpoint']).parts[-2:])} trained in "
            f"{report['trained_in']['sim']}"
        )
        print(
            f"{report['robot']} {what}, evaluated in {report['evaluated_in']['sim']} "
            f"({report['split']}: {report['num_episodes']} episodes x {report['seeds']} seeds)"
        )
        print(table(report["metrics"]))
        if "glass_pane_episodes" in report:
            print(f"episodes with a glass pane: {report['glass_pane_episodes']}")
        print(f"wrote {out}")
    if args.max_minutes is not None:
        progress_path(outs[0]).unlink(missing_ok=True)  # done: the reports hold it all


if __name__ == "__main__":
    main()
