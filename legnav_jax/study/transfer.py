"""The sim2sim transfer study of *Rethinking Sim2Real* (seed 000: Figure 1, Table 3).

    python -m legnav_jax.study transfer --out experiments/results/transfer_spot [--robot spot]
        [--train kinematic,kinematic_coupled,...] [--eval kinematic,dynamic_raibert,...]
        [--conditions none,rough,slippery,payload] [--train-seeds 3]
        [--budgets 12M,25M,50M] [--minutes 5]
        [--preset paper] [--fitted-model model.json] [--rma-weights W] [--train-args A]
        [--dynamic-train-args A]
        [--eval-seeds 1] [--num-episodes N] [--deadline-minutes M] [--summary-only]

Every policy is trained in one simulator of :data:`TRAIN_SIMS` with each training seed,
and evaluated on the val episodes in every simulator of :data:`EVAL_SIMS`: the
kinematic backend in two implementations (box footprint that reverts a move on contact,
as the paper's setup; and a navmesh agent's disc that slides along walls, as Habitat's),
and the MJX backend under each walking controller in two implementations (the model's
numerics; and :data:`legnav_jax.envs.physics.PHYSICS`'s ``mjx_fine``), so that the
overfitting to one simulator's quirks is measured across implementations of one fidelity,
as the paper crosses Habitat and iGibson. Dynamic evaluations also run under the hard
conditions (rough ground, a slippery floor, a heavy payload), where the kinematic model's
assumptions break.

Two budgets make two variants of every trained policy:

- ``steps``: equal environment steps, a checkpoint evaluated at each of ``--budgets``
  (one run per policy, resumed from one budget to the next);
- ``wall``: equal wall-clock, each policy trained for ``--minutes`` of training time.

The ``paper`` preset (``python -m legnav_jax.train --preset paper``: 64 environments x 128
steps, learning rate 2.5e-4) makes the step budgets mean what they meant in the paper.

Each training segment and each evaluation is a resumable cell
(:mod:`legnav_jax.study.cells`): ``OUT/train__<sim>__s<seed>__<budget>.json`` and
``OUT/eval__<sim>__s<seed>__<budget>__<eval sim>__<condition>.json``; the runs live in
``OUT/runs/``. A call cut short (``--deadline-minutes``, or a GPU call's limit) goes on
where it stopped on the next call; a policy whose checkpoint did not travel is trained
again, and the evaluations done of the policy it replaces stand only when the two are the
same bit for bit (:func:`settle_retrained`). The summary (``summary.json``, ``table.txt``,
``heatmap_<budget>_<condition>.png``, ``gaps.png``) is rebuilt from the cells on every
call; ``experiments/transfer_study.ipynb`` regenerates the figures from it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from legnav_jax import eval as eval_lib
from legnav_jax import train
from legnav_jax.agents import checkpoint
from legnav_jax.control import rma
from legnav_jax.envs.factors import HARD_CONDITIONS, RANDOMIZATIONS
from legnav_jax.study import cells, system

KINEMATIC_A = ["--sim", "kinematic", "--collision-response", "revert", "--footprint-shape", "box"]
"""The kinematic backend as the paper's setup: the footprint's box, a move into a wall is
undone."""

KINEMATIC_B = ["--sim", "kinematic", "--collision-response", "slide", "--footprint-shape", "disc"]
"""The other kinematic implementation: a navmesh agent's disc that slides along walls."""


def _dynamic(controller: str, physics: str = "mjx") -> list[str]:
    return ["--sim", "dynamic", "--controller", controller, "--physics", physics]


@dataclasses.dataclass(frozen=True)
class TransferOptions:
    """What the cells share.

    Attributes:
      robot: the robot.
      preset: the training preset (``paper``: the seed's 64 x 128, lr 2.5e-4).
      fitted_model: the fitted discrepancy model (``discrepancy analyze``'s model.json)
        that ``kinematic_fitted`` trains with; "" leaves that policy out.
      rma_weights: the RMA walking policy's weights; "" leaves ``dynamic_rma`` out.
      train_args: further ``train`` flags of every run (e.g. ``--num-scenes 4``).
      dynamic_train_args: further flags of the dynamic-trained runs, after
        ``train_args`` (an MJX rollout step costs about a hundred kinematic ones, so a
        dynamic policy may want e.g. ``--rollout-length 32`` for more updates per hour).
      eval_seeds: evaluation seeds per policy and simulator.
      num_episodes: an evenly spaced subset of the val episodes (None: all 1,100).
      num_scenes: only the first val scenes (None: all).
      split: the evaluation split.
      deterministic: evaluate the policy's mean action (default: sampled, Habitat's).
    """

    robot: str = "spot"
    preset: str = "paper"
    fitted_model: str = ""
    rma_weights: str = ""
    train_args: tuple[str, ...] = ()
    dynamic_train_args: tuple[str, ...] = ()
    eval_seeds: int = 1
    num_episodes: int | None = None
    num_scenes: int | None = None
    split: str = "val"
    deterministic: bool = False


TRAIN_SIMS: dict[str, Callable[[TransferOptions], list[str] | None]] = {
    "kinematic": lambda o: [*KINEMATIC_A, "--noise", "none"],
    "kinematic_navmesh": lambda o: [*KINEMATIC_B, "--noise", "none"],
    "kinematic_coupled": lambda o: [*KINEMATIC_A, "--noise", "coupled"],
    "kinematic_decoupled": lambda o: [*KINEMATIC_A, "--noise", "decoupled"],
    "kinematic_fitted": lambda o: (
        [*KINEMATIC_A, "--noise", o.fitted_model] if o.fitted_model else None
    ),
    "dynamic_raibert": lambda o: _dynamic("raibert"),
    "dynamic_raibert_fine": lambda o: _dynamic("raibert", "mjx_fine"),
    "dynamic_mpc": lambda o: _dynamic("mpc"),
    "dynamic_rma": lambda o: _dynamic("rma") if o.rma_weights else None,
}
"""Training simulator -> its ``train`` flags (None: not runnable with these options)."""

EVAL_SIMS: dict[str, Callable[[TransferOptions], list[str] | None]] = {
    "kinematic": lambda o: [*KINEMATIC_A, "--noise", "none"],
    "kinematic_as_trained": lambda o: list(KINEMATIC_A),
    "kinematic_navmesh": lambda o: [*KINEMATIC_B, "--noise", "none"],
    "dynamic_raibert": lambda o: _dynamic("raibert"),
    "dynamic_raibert_fine": lambda o: _dynamic("raibert", "mjx_fine"),
    "dynamic_mpc": lambda o: _dynamic("mpc"),
    "dynamic_mpc_fine": lambda o: _dynamic("mpc", "mjx_fine"),
    "dynamic_rma": lambda o: _dynamic("rma") if o.rma_weights else None,
}
"""Evaluation simulator -> its ``eval`` flags; every flag that picks a simulator is given,
so nothing of the training simulator leaks into the evaluation, except in
``kinematic_as_trained``: the kinematic backend with the actuation noise the policy was
trained with (its own simulator, against which the kinematic -> dynamic gap of a policy
trained with noise is measured)."""

OTHER_IMPLEMENTATION = {
    "kinematic": "kinematic_navmesh",
    "kinematic_navmesh": "kinematic",
    "dynamic_raibert": "dynamic_raibert_fine",
    "dynamic_raibert_fine": "dynamic_raibert",
    "dynamic_mpc": "dynamic_mpc_fine",
    "dynamic_mpc_fine": "dynamic_mpc",
}
"""An evaluation simulator -> the other implementation of the same fidelity."""

OWN_SIM = {
    "kinematic": "kinematic",
    "kinematic_navmesh": "kinematic_navmesh",
    "kinematic_coupled": "kinematic",
    "kinematic_decoupled": "kinematic",
    "kinematic_fitted": "kinematic",
    "dynamic_raibert": "dynamic_raibert",
    "dynamic_raibert_fine": "dynamic_raibert_fine",
    "dynamic_mpc": "dynamic_mpc",
    "dynamic_rma": "dynamic_rma",
}
"""A training simulator -> the evaluation simulator that is its own (noise aside)."""

DEFAULT_TRAIN = (
    "kinematic",
    "kinematic_coupled",
    "kinematic_decoupled",
    "kinematic_fitted",
    "dynamic_raibert",
    "dynamic_mpc",
    "dynamic_rma",
)
DEFAULT_EVAL = ("kinematic", "kinematic_as_trained", "kinematic_navmesh", "dynamic_raibert",
                "dynamic_raibert_fine", "dynamic_mpc", "dynamic_rma")  # fmt: skip

PAPER = {
    "table3_gap_points": {
        "a1": {"12M": 7.8, "25M": 26.7, "50M": 27.2},
        "aliengo": {"12M": 5.7, "25M": 5.4, "50M": 8.1},
        "spot": {"12M": 14.0, "25M": 21.6, "50M": 15.6},
    },
    "figure1_success_percent": {
        "aliengo": {"kinematic->habitat_dynamic": 68.9, "dynamic->habitat_dynamic": 45.4},
    },
}
"""The seed's numbers: Table 3 (Habitat-Dynamic minus iGibson-Dynamic success of
dynamic-trained policies, points) and the Figure 1 rates its text quotes."""

METRICS = ("success", "spl", "fell", "collisions")
"""What every evaluation cell contributes to the summary."""

_BUDGET = re.compile(r"^(\d+(?:\.\d+)?)([kMG]?)$")
_SCALE = {"": 1, "k": 10**3, "M": 10**6, "G": 10**9}


def parse_budget(text: str) -> int:
    """``"12M"`` -> 12,000,000 environment steps.

    Raises:
      ValueError: not a positive number with an optional k, M or G suffix.
    """
    m = _BUDGET.match(text.strip())
    if not m or float(m.group(1)) <= 0:
        raise ValueError(f"budget {text!r} must be a positive step count like 12M, 500k or 2000")
    return int(round(float(m.group(1)) * _SCALE[m.group(2)]))


def budget_label(steps: int) -> str:
    """12,000,000 -> ``"12M"`` (the inverse of :func:`parse_budget` on round numbers)."""
    for unit, scale in (("G", 10**9), ("M", 10**6), ("k", 10**3)):
        if steps >= scale and steps % (scale // 10) == 0:
            return f"{steps / scale:g}{unit}"
    return str(steps)


def wall_label(minutes: float) -> str:
    return f"wall{minutes:g}min"


def run_dir(out: Path, sim: str, seed: int, variant: str) -> Path:
    return Path(out) / "runs" / f"{sim}_s{seed}_{variant}"


def train_cell(sim: str, seed: int, budget: str) -> str:
    return f"train__{sim}__s{seed}__{budget}"


def eval_cell(sim: str, seed: int, budget: str, eval_sim: str, condition: str) -> str:
    return f"eval__{sim}__s{seed}__{budget}__{eval_sim}__{condition}"


def train_flags(sim: str, seed: int, options: TransferOptions) -> list[str] | None:
    """The ``train`` flags of one policy (None: not runnable with these options)."""
    if sim not in TRAIN_SIMS:
        raise ValueError(f"unknown training simulator {sim!r}; use {', '.join(TRAIN_SIMS)}")
    flags = TRAIN_SIMS[sim](options)
    if flags is None:
        return None
    return [
        "--robot",
        options.robot,
        "--preset",
        options.preset,
        "--seed",
        str(seed),
        "--print-every",
        "50",
        *flags,
        *options.train_args,
        *(options.dynamic_train_args if sim.startswith("dynamic") else ()),
    ]


def eval_flags(
    checkpoint: Path, iteration: int, eval_sim: str, condition: str, options: TransferOptions
) -> list[str] | None:
    """The ``eval`` flags of one evaluation (None: not runnable with these options)."""
    if eval_sim not in EVAL_SIMS:
        raise ValueError(f"unknown evaluation simulator {eval_sim!r}; use {', '.join(EVAL_SIMS)}")
    if condition not in RANDOMIZATIONS:
        raise ValueError(f"unknown condition {condition!r}; use {', '.join(RANDOMIZATIONS)}")
    flags = EVAL_SIMS[eval_sim](options)
    if flags is None:
        return None
    flags = [
        "--checkpoint",
        str(checkpoint),
        "--iteration",
        str(iteration),
        *flags,
        "--randomize",
        condition,
        "--split",
        options.split,
        "--seeds",
        str(options.eval_seeds),
    ]
    if options.num_episodes is not None:
        flags += ["--num-episodes", str(options.num_episodes)]
    if options.num_scenes is not None:
        flags += ["--num-scenes", str(options.num_scenes)]
    if options.deterministic:
        flags.append("--deterministic")
    return flags


def conditions_of(eval_sim: str, conditions: Sequence[str]) -> list[str]:
    """The conditions an evaluation simulator runs: the hard ones only where physics is
    simulated (a kinematic body has no friction, payload or terrain)."""
    if eval_sim.startswith("kinematic"):
        return [c for c in conditions if c == "none"]
    return list(conditions)


def has_checkpoint(run: Path, trained: dict[str, Any] | None = None) -> bool:
    """Whether ``run`` holds a checkpoint (of ``trained["iteration"]`` when given)."""
    folder = Path(run) / "checkpoints"
    if trained is not None:
        return (folder / str(trained["iteration"])).is_dir()
    return folder.is_dir() and any(p.name.isdigit() for p in folder.iterdir())


def recorded_training(
    path: Path, run: Path, name: str, pending: Sequence[Any], log: Callable[[str], None] = print
) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """The training report of cell ``name`` at ``path``, if it can still be used.

    A report whose checkpoint is gone from ``run`` (it did not travel from the call that
    trained it) serves while no evaluation is ``pending``; otherwise ``run`` is cleared to
    train again, and the report comes back as the previous one, for
    :func:`settle_retrained` once the new training is done.

    Returns:
      (the report, or None when the cell must train; the previous report, or None).
    """
    trained = json.loads(Path(path).read_text()) if Path(path).exists() else None
    if trained is not None and pending and not has_checkpoint(run, trained):
        log(f"{name}: checkpoint {trained['iteration']} is gone; training again")
        shutil.rmtree(run, ignore_errors=True)
        return None, trained
    return trained, None


def logged_training_seconds(run: Path) -> tuple[int, float]:
    """(last iteration, seconds of training iterations) in ``run/metrics.jsonl``; an
    iteration logged twice (a run resumed from an earlier checkpoint) counts once."""
    path = Path(run) / "metrics.jsonl"
    if not path.exists():
        return 0, 0.0
    seconds: dict[int, float] = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        seconds[int(row["iteration"])] = float(row.get("perf/iteration_s") or 0.0)
    return (max(seconds) if seconds else 0), sum(seconds.values())


def train_segment(
    flags: list[str], run: Path, total_steps: int | None, max_seconds: float | None
) -> dict[str, Any]:
    """Trains (or resumes) the run to ``total_steps`` or for ``max_seconds`` more seconds;
    returns the cell's report."""
    args = train._parser().parse_args(
        [*flags, *(["--total-steps", str(total_steps)] if total_steps else [])]
    )
    config = train.config_from_args(args)
    if total_steps is None:
        config = dataclasses.replace(config, total_steps=10**12)
    started = time.perf_counter()
    resume = (Path(run) / "checkpoints").exists()
    train.run(config, run, resume=resume, max_seconds=max_seconds)
    wall = time.perf_counter() - started
    iteration, seconds = logged_training_seconds(run)
    return {
        "flags": flags,
        "run_dir": str(run),
        "iteration": iteration,
        "steps": iteration * config.ppo.steps_per_iteration,
        "training_seconds": seconds,
        "segment_wall_seconds": wall,
        "steps_per_second": iteration * config.ppo.steps_per_iteration / max(seconds, 1e-9),
        "policy_digest": checkpoint.policy_digest(run, iteration),
        "config": config.to_dict(),
    }


def settle_retrained(
    out: Path,
    name: str,
    previous: dict[str, Any],
    trained: dict[str, Any],
    eval_cells: Sequence[str],
    log: Callable[[str], None] = print,
) -> list[str]:
    """After cell ``name`` was trained again (its checkpoint did not travel), keeps the
    evaluations done of the policy it replaces only if the new policy is that policy.

    Training is deterministic on one card with one version of the code, not across
    either: a policy trained again elsewhere acts otherwise, and evaluations of the two
    must not be pooled as one seed. Equal ``policy_digest`` s
    (:func:`legnav_jax.agents.checkpoint.policy_digest`) keep them; otherwise (or when
    either training recorded none) each done one moves to ``out/superseded/`` and runs
    again. The new training report replaces the previous one either way.

    Returns:
      the names of the eval cells moved.
    """
    old, new = previous.get("policy_digest"), trained.get("policy_digest")
    done = [c for c in eval_cells if cells.cell_path(out, c).exists()]
    if old is not None and old == new:
        log(f"{name}: trained again to the same policy ({new[:12]}); its evaluations stand")
        return []
    if not done:
        return []
    why = (
        f"digest {old[:12]} -> {new[:12]}"
        if old is not None and new is not None
        else "a training without a policy digest cannot show it is the same"
    )
    for cell in done:
        cells.supersede(out, cell)
    log(
        f"{name}: trained again to another policy ({why}); its {len(done)} evaluations "
        f"move to {Path(out) / 'superseded'} and run again"
    )
    return done


def digest_tag(trained: dict[str, Any]) -> dict[str, str]:
    """What an evaluation cell of ``trained``'s policy records of it: its
    ``policy_digest``, where the training recorded one (else nothing)."""
    digest = trained.get("policy_digest")
    return {"policy_digest": digest} if digest else {}


class DeadlineReached(Exception):
    """The study's time is spent; the cells not run wait for the next call."""


def run_study(
    out: Path,
    train_sims: Sequence[str],
    eval_sims: Sequence[str],
    conditions: Sequence[str],
    seeds: Sequence[int],
    budgets: Sequence[int],
    minutes: float | None,
    options: TransferOptions,
    deadline: float | None = None,
    log: Callable[[str], None] = print,
    train_fn: Callable[..., dict[str, Any]] = train_segment,
    eval_fn: Callable[[list[str]], dict[str, Any]] = system.run_one,
) -> int:
    """Runs every cell not done yet, in order: per policy, each budget's training and then
    its evaluations (so a checkpoint is evaluated before the run moves on). Returns the
    number of cells run by this call.

    ``deadline`` (a ``time.monotonic()`` value) stops before a cell once passed; a
    training segment is also stopped there with a checkpoint, and its cell is written
    only once the budget is reached.
    """
    out = Path(out)
    ran = 0

    def remaining() -> float | None:
        return None if deadline is None else deadline - time.monotonic()

    def check() -> None:
        left = remaining()
        if left is not None and left <= 0:
            raise DeadlineReached

    plans: list[tuple[str, str, int | None, float | None]] = []
    plans += [("steps", budget_label(b), b, None) for b in sorted(budgets)]
    if minutes is not None:
        plans.append(("wall", wall_label(minutes), None, 60.0 * minutes))
    try:
        for seed in seeds:
            for sim in train_sims:
                flags = train_flags(sim, seed, options)
                if flags is None:
                    needs = "--fitted-model" if sim == "kinematic_fitted" else "--rma-weights"
                    log(f"{sim}: left out (it needs {needs})")
                    continue
                for variant, label, steps, seconds in plans:
                    run = run_dir(out, sim, seed, variant)
                    name = train_cell(sim, seed, label)
                    path = cells.cell_path(out, name)
                    evals = [
                        (eval_cell(sim, seed, label, eval_sim, condition), eval_sim, condition)
                        for eval_sim in eval_sims
                        for condition in conditions_of(eval_sim, conditions)
                        if EVAL_SIMS[eval_sim](options) is not None
                    ]
                    pending = [e for e in evals if not cells.cell_path(out, e[0]).exists()]
                    trained, previous = recorded_training(path, run, name, pending, log)
                    if trained is None:
                        check()
                        log(f"{name}: training")
                        if not has_checkpoint(run):
                            shutil.rmtree(run, ignore_errors=True)  # logs of a lost run
                        spent = logged_training_seconds(run)[1] if variant == "wall" else 0.0
                        budget_s = None if seconds is None else seconds - spent
                        left = remaining()
                        limit = math.inf if budget_s is None else budget_s
                        cut = left is not None and left < limit
                        limit = left if cut else limit
                        trained = train_fn(flags, run, steps, None if limit == math.inf else limit)
                        if steps is not None:
                            done = trained["steps"] >= steps
                        else:  # a segment given the whole remaining budget spent it
                            done = not cut or trained["training_seconds"] >= seconds
                        if not done:
                            raise DeadlineReached
                        cells.write_json(path, trained)
                        ran += 1
                        if previous is not None:
                            settle_retrained(
                                out, name, previous, trained, [e[0] for e in evals], log
                            )
                            pending = [e for e in evals if not cells.cell_path(out, e[0]).exists()]
                    log(
                        f"{name}: {trained['steps']:,} steps in {trained['training_seconds']:.0f} s"
                    )
                    tag = digest_tag(trained)
                    for cell, eval_sim, condition in evals:
                        ev = eval_flags(run, trained["iteration"], eval_sim, condition, options)
                        if (cell, eval_sim, condition) in pending:
                            check()
                            ran += 1
                        report = cells.run_cell(
                            out, cell, lambda f=ev, t=tag: {**eval_fn(f), **t}, log
                        )
                        m = report["metrics"]
                        log(
                            f"{cell}: success {m['success']['mean']:.3f}, "
                            f"SPL {m['spl']['mean']:.3f}, fell {m['fell']['mean']:.3f}"
                        )
    except DeadlineReached:
        log("deadline reached: the remaining cells run on the next call")
    return ran


_EVAL_NAME = re.compile(r"^eval__(.+)__s(\d+)__(.+)__(.+)__(.+)$")
_TRAIN_NAME = re.compile(r"^train__(.+)__s(\d+)__(.+)$")


def read_cells(out: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Every finished cell under ``out``: (training rows, evaluation rows)."""
    trains, evals = [], []
    for path in sorted(Path(out).glob("*__*.json")):
        report = json.loads(path.read_text())
        if m := _TRAIN_NAME.match(path.stem):
            sim, seed, budget = m.groups()
            trains.append(
                {
                    "train": sim,
                    "seed": int(seed),
                    "budget": budget,
                    "steps": report["steps"],
                    "training_seconds": report["training_seconds"],
                    "wall_seconds": report["segment_wall_seconds"],
                }
            )
        elif m := _EVAL_NAME.match(path.stem):
            sim, seed, budget, eval_sim, condition = m.groups()
            metrics = report["metrics"]
            evals.append(
                {
                    "train": sim,
                    "seed": int(seed),
                    "budget": budget,
                    "eval": eval_sim,
                    "condition": condition,
                    "episodes": report["num_episodes"] * report["seeds"],
                    "seconds": report.get("study", {}).get("seconds", 0.0),
                    **{k: metrics[k]["mean"] for k in METRICS if k in metrics},
                }
            )
    return trains, evals


def seed_interval(
    values: Sequence[float],
    level: float = 0.95,
    bounds: eval_lib.Bounds = (None, None),
) -> dict[str, Any]:
    """Mean over training seeds and its Student-t interval (None with one seed), clipped
    to ``bounds`` (a metric's: ``eval.metric_bounds(name)``): with two or three seeds the
    t interval of a success rate near 1 reaches past it."""
    import numpy as np
    from scipy import stats

    x = np.asarray(values, float)
    mean = float(x.mean())
    if x.size < 2:
        return {"mean": mean, "ci95": None, "n": int(x.size), "values": x.tolist()}
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return {
        "mean": mean,
        "ci95": eval_lib.clip_interval(mean - half, mean + half, bounds),
        "n": int(x.size),
        "values": x.tolist(),
    }


def _pooled(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    values = [r[key] for r in sorted(rows, key=lambda r: r["seed"])]
    return seed_interval(values, bounds=eval_lib.metric_bounds(key))


def _paired(a: dict[int, float], b: dict[int, float]) -> dict[str, Any] | None:
    """The difference a - b over the training seeds both have."""
    common = sorted(set(a) & set(b))
    if not common:
        return None
    return seed_interval([a[s] - b[s] for s in common], bounds=(-1.0, 1.0))


def _baselines(train: str) -> tuple[str, str]:
    """The K->D gap's baselines of a kinematic-trained policy, preferred first: its own
    actuation noise (``kinematic_as_trained``), then the noise-free kinematic evaluation."""
    return ("kinematic_as_trained", OWN_SIM[train])


def _gap_baseline(baselines: dict[str, dict[int, float]], dynamic: dict[int, float]) -> str:
    """Of ``baselines`` (name -> per-seed success, in order of preference), the one that
    shares the most training seeds with ``dynamic``; the first such on a tie. A baseline
    evaluated for fewer seeds (a study part-way through) never drops seeds from the gap."""
    return max(baselines, key=lambda name: len(set(baselines[name]) & set(dynamic)))


def summarize(
    trains: list[dict[str, Any]], evals: list[dict[str, Any]], robot: str
) -> dict[str, Any]:
    """The matrix, the overfitting gaps, the K->D gaps, the equal-wall-clock comparison,
    the fitted model's effect and the study's GPU time, from the cells' rows.

    Every figure is a mean over training seeds with a t-interval over them (each seed's
    value is its own evaluation's mean over episodes and evaluation seeds).
    """
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in evals:
        groups.setdefault((r["budget"], r["condition"], r["train"], r["eval"]), []).append(r)
    matrix = [
        {
            "budget": budget,
            "condition": condition,
            "train": tr,
            "eval": ev,
            "episodes": sum(r["episodes"] for r in rows),
            **{k: _pooled(rows, k) for k in METRICS if k in rows[0]},
        }
        for (budget, condition, tr, ev), rows in sorted(groups.items())
    ]

    def per_seed(budget, condition, tr, ev, key="success") -> dict[int, float]:
        return {r["seed"]: r[key] for r in groups.get((budget, condition, tr, ev), [])}

    budgets = sorted({r["budget"] for r in evals})
    overfitting = []
    for budget in budgets:
        for tr, own in OWN_SIM.items():
            other = OTHER_IMPLEMENTATION.get(own)
            gap = other and _paired(
                per_seed(budget, "none", tr, own), per_seed(budget, "none", tr, other)
            )
            if gap:
                overfitting.append(
                    {"budget": budget, "train": tr, "own": own, "other": other, "gap": gap}
                )
    kinematic_to_dynamic = []
    for budget in budgets:
        for condition in sorted({r["condition"] for r in evals}):
            for tr in sorted({r["train"] for r in evals if r["train"].startswith("kinematic")}):
                for ev in sorted({r["eval"] for r in evals if r["eval"].startswith("dynamic")}):
                    dynamic = per_seed(budget, condition, tr, ev)
                    baseline = _gap_baseline(
                        {b: per_seed(budget, "none", tr, b) for b in _baselines(tr)}, dynamic
                    )
                    gap = _paired(per_seed(budget, "none", tr, baseline), dynamic)
                    if gap:
                        kinematic_to_dynamic.append(
                            {
                                "budget": budget,
                                "condition": condition,
                                "train": tr,
                                "baseline": baseline,
                                "eval": ev,
                                "gap": gap,
                                "within_5_points": gap["mean"] <= 0.05,
                            }
                        )
    kinematic_vs_dynamic = []
    for budget in budgets:
        for condition in sorted({r["condition"] for r in evals}):
            for ev in sorted({r["eval"] for r in evals if r["eval"].startswith("dynamic")}):
                dyn_train = next((t for t, own in OWN_SIM.items() if own == ev), None)
                theirs = per_seed(budget, condition, dyn_train, ev) if dyn_train else {}
                if not theirs:
                    continue
                for tr in sorted({r["train"] for r in evals if r["train"].startswith("kinematic")}):
                    mine = per_seed(budget, condition, tr, ev)
                    if not mine:
                        continue
                    kinematic = seed_interval(
                        list(mine.values()), bounds=eval_lib.metric_bounds("success")
                    )
                    dynamic = seed_interval(
                        list(theirs.values()), bounds=eval_lib.metric_bounds("success")
                    )
                    kinematic_vs_dynamic.append(
                        {
                            "budget": budget,
                            "condition": condition,
                            "eval": ev,
                            "kinematic_trained": tr,
                            "dynamic_trained": dyn_train,
                            "kinematic": kinematic,
                            "dynamic": dynamic,
                            "difference": kinematic["mean"] - dynamic["mean"],
                        }
                    )
    fitted = [
        {
            "budget": g["budget"],
            "condition": g["condition"],
            "eval": g["eval"],
            "base_gap": g["gap"]["mean"],
            "fitted_gap": f["gap"]["mean"],
            "closed": g["gap"]["mean"] - f["gap"]["mean"],
            "fitted_within_5_points": f["within_5_points"],
            "training_seeds": {"base": g["gap"]["n"], "fitted": f["gap"]["n"]},
        }
        for g in kinematic_to_dynamic
        if g["train"] == "kinematic"
        for f in kinematic_to_dynamic
        if f["train"] == "kinematic_fitted"
        and (f["budget"], f["condition"], f["eval"]) == (g["budget"], g["condition"], g["eval"])
    ]
    seconds = sum(t["wall_seconds"] for t in trains) + sum(r["seconds"] for r in evals)
    return {
        "robot": robot,
        "matrix": matrix,
        "overfitting_gap": overfitting,
        "kinematic_to_dynamic_gap": kinematic_to_dynamic,
        "kinematic_vs_dynamic_trained": kinematic_vs_dynamic,
        "fitted_model": fitted,
        "training": trains,
        "device_hours": seconds / 3600.0,
        "paper": {k: v.get(robot) for k, v in PAPER.items()},
    }


def _fmt(stat: dict[str, Any] | None, scale: float = 100.0) -> str:
    if stat is None:
        return "-"
    if stat["ci95"] is None:
        return f"{scale * stat['mean']:.1f}"
    low, high = stat["ci95"]
    return f"{scale * stat['mean']:.1f} [{scale * low:.1f}, {scale * high:.1f}]"


def table(summary: dict[str, Any]) -> str:
    """The summary as text: the success matrix, the gaps and the paper's numbers."""
    lines = [f"robot {summary['robot']}; success %, mean [95% t-interval] over training seeds"]
    lines.append(f"{'budget':<12}{'condition':<10}{'trained in':<22}{'evaluated in':<22}"
                 f"{'success':>24}{'SPL':>8}{'fell':>7}{'seeds':>6}")  # fmt: skip
    for r in summary["matrix"]:
        lines.append(
            f"{r['budget']:<12}{r['condition']:<10}{r['train']:<22}{r['eval']:<22}"
            f"{_fmt(r['success']):>24}{r['spl']['mean']:>8.3f}{r['fell']['mean']:>7.3f}"
            f"{r['success']['n']:>6}"
        )
    lines.append("")
    lines.append("overfitting gap (own implementation - other implementation, points)")
    paper = summary["paper"].get("table3_gap_points") or {}
    for g in summary["overfitting_gap"]:
        note = f"  (paper, dynamic: {paper[g['budget']]})" if g["budget"] in paper else ""
        lines.append(
            f"  {g['budget']:<12}{g['train']:<22}{g['own']} - {g['other']}: {_fmt(g['gap'])}{note}"
        )
    lines.append("kinematic -> dynamic gap (success in the baseline - in dynamic, points)")
    for g in summary["kinematic_to_dynamic_gap"]:
        lines.append(
            f"  {g['budget']:<12}{g['condition']:<10}{g['train']:<22}-> {g['eval']:<22}"
            f"{_fmt(g['gap'])}  (baseline {g['baseline']})"
        )
    lines.append("kinematic- vs dynamic-trained, evaluated in dynamic (points)")
    for c in summary["kinematic_vs_dynamic_trained"]:
        lines.append(
            f"  {c['budget']:<12}{c['condition']:<10}{c['eval']:<22}{c['kinematic_trained']} "
            f"{_fmt(c['kinematic'])} vs {c['dynamic_trained']} {_fmt(c['dynamic'])}: "
            f"{100 * c['difference']:+.1f}"
        )
    for f in summary["fitted_model"]:
        lines.append(
            f"fitted model, {f['budget']} {f['condition']} -> {f['eval']}: K->D gap "
            f"{100 * f['base_gap']:.1f} -> {100 * f['fitted_gap']:.1f} points"
            f"{' (within 5)' if f['fitted_within_5_points'] else ''}; training seeds "
            f"{f['training_seeds']['base']} and {f['training_seeds']['fitted']}"
        )
    lines.append(f"device time of the cells: {summary['device_hours']:.3f} h")
    return "\n".join(lines)


def plot_heatmaps(summary: dict[str, Any], out: Path) -> list[Path]:
    """One success heatmap per (budget, condition), training simulators by evaluation
    simulators, like the paper's Figure 1."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    paths = []
    keys = sorted({(r["budget"], r["condition"]) for r in summary["matrix"]})
    for budget, condition in keys:
        rows = [
            r for r in summary["matrix"] if (r["budget"], r["condition"]) == (budget, condition)
        ]
        trains = [t for t in TRAIN_SIMS if any(r["train"] == t for r in rows)]
        evals = [e for e in EVAL_SIMS if any(r["eval"] == e for r in rows)]
        grid = np.full((len(trains), len(evals)), np.nan)
        for r in rows:
            grid[trains.index(r["train"]), evals.index(r["eval"])] = 100 * r["success"]["mean"]
        fig, ax = plt.subplots(
            figsize=(2.4 + 1.0 * len(evals), 1.9 + 0.45 * len(trains)), layout="constrained"
        )
        im = ax.imshow(grid, vmin=0, vmax=100, cmap="RdYlGn")
        for i in range(len(trains)):
            for j in range(len(evals)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.1f}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(evals)), evals, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(trains)), trains, fontsize=8)
        ax.set_xlabel("evaluated in")
        ax.set_ylabel("trained in")
        ax.set_title(f"{summary['robot']}: success % ({budget}, {condition})", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.04)
        path = Path(out) / f"heatmap_{budget}_{condition}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_gaps(summary: dict[str, Any], path: Path) -> Path | None:
    """The overfitting gap against the step budget per training simulator, with the
    paper's Table 3 for the robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gaps = [g for g in summary["overfitting_gap"] if not g["budget"].startswith("wall")]
    if not gaps:
        return None
    fig, ax = plt.subplots(figsize=(5, 3.4))
    for tr in [t for t in TRAIN_SIMS if any(g["train"] == t for g in gaps)]:
        mine = sorted((parse_budget(g["budget"]), g["gap"]) for g in gaps if g["train"] == tr)
        xs = [x / 1e6 for x, _ in mine]
        ys = [100 * s["mean"] for _, s in mine]
        err = [
            [100 * (s["mean"] - s["ci95"][0]) if s["ci95"] else 0.0 for _, s in mine],
            [100 * (s["ci95"][1] - s["mean"]) if s["ci95"] else 0.0 for _, s in mine],
        ]
        ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=tr)
    paper = summary["paper"].get("table3_gap_points")
    if paper:
        xs = [parse_budget(b) / 1e6 for b in paper]
        ax.plot(xs, list(paper.values()), "k--", marker="s", label="paper (Habitat - iGibson)")
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.set_xlabel("training steps (M)")
    ax.set_ylabel("overfitting gap (success points)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_summary(out: Path, robot: str) -> dict[str, Any]:
    """Rebuilds ``summary.json``, ``table.txt`` and the figures from the cells."""
    out = Path(out)
    summary = summarize(*read_cells(out), robot=robot)
    cells.write_json(out / "summary.json", summary)
    (out / "table.txt").write_text(table(summary) + "\n")
    if summary["matrix"]:
        plot_heatmaps(summary, out)
        plot_gaps(summary, out / "gaps.png")
    return summary


def add_parser(sub: Any) -> None:
    """The ``transfer`` subcommand's flags."""
    p = sub.add_parser("transfer", help="sim2sim transfer: train in each simulator, eval in each")
    p.add_argument("--out", required=True, type=Path, help="folder of the cells and runs")
    d = TransferOptions()
    p.add_argument("--robot", default=d.robot)
    p.add_argument("--train", default=",".join(DEFAULT_TRAIN), help=f"of {', '.join(TRAIN_SIMS)}")
    p.add_argument("--eval", default=",".join(DEFAULT_EVAL), help=f"of {', '.join(EVAL_SIMS)}")
    p.add_argument("--conditions", default=",".join(HARD_CONDITIONS))
    p.add_argument("--train-seeds", type=int, default=3)
    p.add_argument("--budgets", default="12M,25M,50M", help="equal-steps budgets ('' for none)")
    p.add_argument("--minutes", type=float, help="equal wall-clock budget, minutes of training")
    p.add_argument("--preset", default=d.preset, choices=("paper", "auto", "gpu", "cpu"))
    p.add_argument("--fitted-model", default="", help="model.json for kinematic_fitted")
    p.add_argument("--rma-weights", default="", help="RMA weights for dynamic_rma")
    p.add_argument("--train-args", default="", help="further train flags, e.g. '--num-scenes 4'")
    p.add_argument(
        "--dynamic-train-args",
        default="",
        help="further train flags of the dynamic-trained policies, e.g. '--rollout-length 32'",
    )
    p.add_argument("--eval-seeds", type=int, default=d.eval_seeds)
    p.add_argument("--num-episodes", type=int)
    p.add_argument("--num-scenes", type=int)
    p.add_argument("--split", default=d.split)
    p.add_argument("--deterministic", action="store_true")
    p.add_argument("--deadline-minutes", type=float, help="stop starting cells after this")
    p.add_argument("--summary-only", action="store_true")


def main(args: argparse.Namespace) -> None:
    names = {
        "train": [s for s in args.train.split(",") if s],
        "eval": [s for s in args.eval.split(",") if s],
        "conditions": [c for c in args.conditions.split(",") if c],
    }
    if args.train_seeds < 1:
        raise ValueError(f"--train-seeds must be >= 1, got {args.train_seeds}")
    budgets = [parse_budget(b) for b in args.budgets.split(",") if b.strip()]
    if not budgets and args.minutes is None:
        raise ValueError("give --budgets (equal steps) or --minutes (equal wall-clock), or both")
    if args.minutes is not None and args.minutes <= 0:
        raise ValueError(f"--minutes must be > 0, got {args.minutes}")
    if args.fitted_model and not Path(args.fitted_model).exists():
        raise ValueError(f"--fitted-model {args.fitted_model} does not exist")
    if args.rma_weights:
        os.environ[rma.WEIGHTS_ENV] = args.rma_weights
    options = TransferOptions(
        robot=args.robot,
        preset=args.preset,
        fitted_model=args.fitted_model,
        rma_weights=args.rma_weights,
        train_args=tuple(args.train_args.split()),
        dynamic_train_args=tuple(args.dynamic_train_args.split()),
        eval_seeds=args.eval_seeds,
        num_episodes=args.num_episodes,
        num_scenes=args.num_scenes,
        split=args.split,
        deterministic=args.deterministic,
    )
    for sim in names["train"]:  # every name checked before anything runs
        train_flags(sim, 0, options)
    for eval_sim in names["eval"]:
        for condition in names["conditions"]:
            eval_flags(Path(args.out), 0, eval_sim, condition, options)
    if not args.summary_only:
        deadline = (
            None if args.deadline_minutes is None else time.monotonic() + 60 * args.deadline_minutes
        )
        run_study(
            args.out,
            names["train"],
            names["eval"],
            names["conditions"],
            range(args.train_seeds),
            budgets,
            args.minutes,
            options,
            deadline,
        )
    summary = write_summary(args.out, args.robot)
    print(table(summary))
    print(f"wrote {args.out / 'summary.json'}, table.txt and the figures")
