"""The whole VP-Nav system against its ablations and the wheeled baseline (seed 001,
sections 3-4), over flat ground and the hard conditions.

    python -m legnav_jax.study system --out experiments/results/system_a1 [--robot a1]
        [--controller rma --rma-weights W] [--advisor A] [--checkpoint RUN]
        [--systems ...] [--conditions none,rough,slippery,payload,glass] [--seeds 3]
        [--num-episodes N] [--num-scenes K] [--summary-only]

Systems (:data:`SYSTEMS`), each an ``eval`` of the val episodes:

- ``legged_advised``: the legged robot, its walking controller (RMA by default), the
  visual planner and the safety advisor (``eval --advisor``);
- ``legged``: the same without the advisor;
- ``learned``: a trained PointNav policy (``--checkpoint``) on the same robot and
  controller (left out when no checkpoint is given);
- ``locobot_continuous`` / ``locobot_discrete``: LoCoBot in the wheeled MJX backend with
  the visual planner's continuous velocity law or the discrete planner.

Conditions are named randomisations (``legnav_jax.envs.factors``): ``none`` (flat,
nominal), ``rough`` (a 0.15 m height field), ``slippery`` (friction 0.2), ``payload``
(6 kg); and ``glass``: flat, with a glass pane across every episode's path that collides
but casts no depth (``eval --glass-panes``), which only the advisor's collision detector
can put on the map. Every (system, condition) is a cell (:mod:`legnav_jax.study.cells`): its report
is ``OUT/<system>__<condition>.json``, written when it finishes, and a cell done is not
run again. The summary (``OUT/summary.json``, ``OUT/table.txt``, ``OUT/success.png``)
is rebuilt from the cells on every call, with the seed's claim tested per hard
condition: the legged system with the advisor succeeds more often than without it and
than LoCoBot.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from legnav_jax import eval as eval_cli
from legnav_jax.control import rma
from legnav_jax.envs.factors import HARD_CONDITIONS, RANDOMIZATIONS
from legnav_jax.study import cells

DEFAULT_RMA_WEIGHTS = "experiments/results/rma_a1_h100/rma_policy.msgpack"
"""A1's RMA walking policy trained on an H100."""

DEFAULT_ADVISOR = "experiments/results/advisor_a1_h100/advisor.msgpack"
"""A1's safety advisor trained on an H100 (on rollouts of that RMA policy)."""

GLASS = "glass"
"""The condition of flat episodes with an unseen glass pane across each path."""

CONDITIONS = (*HARD_CONDITIONS, GLASS)
"""Every condition of the study, in its table's order."""

METRICS = ("success", "spl", "collisions", "fell")
"""What the summary reports of every cell."""


@dataclasses.dataclass(frozen=True)
class StudyOptions:
    """What the systems share.

    Attributes:
      robot: the legged robot.
      controller: its walking controller in MJX.
      advisor: the safety advisor's weights (for ``legged_advised``).
      checkpoint: a trained PointNav run (for ``learned``); None leaves it out.
      seeds: evaluation seeds (sampled actions and the simulator's randomness).
      num_episodes: an evenly spaced subset of the val episodes (None: all).
      num_scenes: only the first val scenes (None: all).
      split: the episodes' split.
    """

    robot: str = "a1"
    controller: str = "rma"
    advisor: str = DEFAULT_ADVISOR
    checkpoint: str | None = None
    seeds: int = 3
    num_episodes: int | None = None
    num_scenes: int | None = None
    split: str = "val"


def _legged(o: StudyOptions) -> list[str]:
    return [
        "--planner",
        "visual",
        "--robot",
        o.robot,
        "--sim",
        "dynamic",
        "--controller",
        o.controller,
    ]


def _learned(o: StudyOptions) -> list[str] | None:
    if o.checkpoint is None:
        return None
    return ["--checkpoint", o.checkpoint, "--sim", "dynamic", "--controller", o.controller]


SYSTEMS: dict[str, Callable[[StudyOptions], list[str] | None]] = {
    "legged_advised": lambda o: [*_legged(o), "--advisor", o.advisor],
    "legged": _legged,
    "learned": _learned,
    "locobot_continuous": lambda o: [
        "--planner",
        "visual",
        "--robot",
        "locobot",
        "--sim",
        "wheeled",
    ],
    "locobot_discrete": lambda o: [
        "--planner",
        "discrete",
        "--robot",
        "locobot",
        "--sim",
        "wheeled",
    ],
}
"""System name -> its ``eval`` flags (None: the system cannot run with these options)."""

CLAIM_OVER = ("legged", "locobot_continuous", "locobot_discrete")
"""The systems that the seed says the advised legged system beats on hard terrain."""


def cell_name(system: str, condition: str) -> str:
    return f"{system}__{condition}"


def eval_flags(system: str, condition: str, options: StudyOptions) -> list[str] | None:
    """The ``python -m legnav_jax.eval`` flags of one cell (None: not runnable)."""
    if system not in SYSTEMS:
        raise ValueError(f"unknown system {system!r}; use {', '.join(SYSTEMS)}")
    if condition not in RANDOMIZATIONS and condition != GLASS:
        known = ", ".join([*RANDOMIZATIONS, GLASS])
        raise ValueError(f"unknown condition {condition!r}; use {known}")
    flags = SYSTEMS[system](options)
    if flags is None:
        return None
    if condition == GLASS:
        flags += ["--randomize", "none", "--glass-panes"]
    else:
        flags += ["--randomize", condition]
    flags += ["--split", options.split, "--seeds", str(options.seeds)]
    if options.num_episodes is not None:
        flags += ["--num-episodes", str(options.num_episodes)]
    if options.num_scenes is not None:
        flags += ["--num-scenes", str(options.num_scenes)]
    return flags


def run_one(flags: list[str]) -> dict[str, Any]:
    """One eval report, with the flags and its wall-clock seconds."""
    args = eval_cli._parser().parse_args(flags)
    started = time.perf_counter()
    report = eval_cli.run(args)
    report["study"] = {"flags": flags, "seconds": time.perf_counter() - started}
    return report


def run_study(
    out: Path,
    systems: Sequence[str],
    conditions: Sequence[str],
    options: StudyOptions,
    log: Callable[[str], None] = print,
    run: Callable[[list[str]], dict[str, Any]] = run_one,
) -> dict[str, dict[str, Any]]:
    """Runs every (system, condition) cell not done yet; returns the reports by cell."""
    reports = {}
    for condition in conditions:
        for system in systems:
            flags = eval_flags(system, condition, options)
            if flags is None:
                log(f"{cell_name(system, condition)}: left out (no --checkpoint)")
                continue
            name = cell_name(system, condition)
            reports[name] = cells.run_cell(out, name, lambda f=flags: run(f), log)
            m = reports[name]["metrics"]
            log(
                f"{name}: success {m['success']['mean']:.3f}, SPL {m['spl']['mean']:.3f}, "
                f"fell {m['fell']['mean']:.3f}"
            )
    return reports


def read_cells(out: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """Every finished cell under ``out``: (system, condition) -> report."""
    found = {}
    for path in sorted(Path(out).glob("*__*.json")):
        system, condition = path.stem.split("__", 1)
        found[(system, condition)] = json.loads(path.read_text())
    return found


def summarize(found: dict[tuple[str, str], dict[str, Any]]) -> dict[str, Any]:
    """Per cell: the means and 95% CIs of :data:`METRICS`; per hard condition: whether
    the advised legged system's success is above each of :data:`CLAIM_OVER`'s, and
    whether the 95% intervals separate."""
    rows = []
    for (system, condition), report in sorted(found.items()):
        m = report["metrics"]
        rows.append(
            {
                "system": system,
                "condition": condition,
                "episodes": report["num_episodes"],
                "seeds": report["seeds"],
                "seconds": report.get("study", {}).get("seconds"),
                **{k: {"mean": m[k]["mean"], "ci95": m[k]["ci95"]} for k in METRICS if k in m},
            }
        )
    claims = []
    for condition in sorted({c for _, c in found}):
        advised = found.get(("legged_advised", condition))
        if advised is None or condition == "none":
            continue
        mine = advised["metrics"]["success"]
        for other in CLAIM_OVER:
            theirs = found.get((other, condition))
            if theirs is None:
                continue
            theirs = theirs["metrics"]["success"]
            claims.append(
                {
                    "condition": condition,
                    "over": other,
                    "advised_success": mine["mean"],
                    "other_success": theirs["mean"],
                    "higher": mine["mean"] > theirs["mean"],
                    "separated": mine["ci95"][0] > theirs["ci95"][1],
                }
            )
    return {"cells": rows, "claims": claims}


def table(summary: dict[str, Any]) -> str:
    """The summary as text: one line per cell, then the claims."""
    lines = [
        f"{'system':<20} {'condition':<9} {'episodes':>8} {'success [95% CI]':>22} "
        f"{'SPL':>6} {'collisions':>10} {'fell':>6}"
    ]
    for r in summary["cells"]:
        low, high = r["success"]["ci95"]
        lines.append(
            f"{r['system']:<20} {r['condition']:<9} {r['episodes'] * r['seeds']:>8} "
            f"{r['success']['mean']:>8.3f} [{low:.3f}, {high:.3f}] {r['spl']['mean']:>6.3f} "
            f"{r['collisions']['mean']:>10.1f} {r['fell']['mean']:>6.3f}"
        )
    for c in summary["claims"]:
        verdict = "higher" if c["higher"] else "not higher"
        if c["separated"]:
            verdict += ", intervals apart"
        lines.append(
            f"claim ({c['condition']}): advised legged {c['advised_success']:.3f} vs "
            f"{c['over']} {c['other_success']:.3f}: {verdict}"
        )
    return "\n".join(lines)


def plot(summary: dict[str, Any], path: Path) -> Path:
    """Success with 95% intervals, grouped by condition, one bar per system."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = [c for c in CONDITIONS if any(r["condition"] == c for r in summary["cells"])]
    conditions += sorted({r["condition"] for r in summary["cells"]} - set(conditions))
    systems = [s for s in SYSTEMS if any(r["system"] == s for r in summary["cells"])]
    width = 0.8 / max(len(systems), 1)
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(conditions), 3.6))
    for i, system in enumerate(systems):
        xs, means, errs = [], [], [[], []]
        for j, condition in enumerate(conditions):
            row = next(
                (
                    r
                    for r in summary["cells"]
                    if r["system"] == system and r["condition"] == condition
                ),
                None,
            )
            if row is None:
                continue
            mean, (low, high) = row["success"]["mean"], row["success"]["ci95"]
            xs.append(j + (i - (len(systems) - 1) / 2) * width)
            means.append(mean)
            # Wilson bounds at 0 or 1 success can miss the mean by a rounding error.
            errs[0].append(max(0.0, mean - low))
            errs[1].append(max(0.0, high - mean))
        ax.bar(xs, means, width, yerr=errs, capsize=2, label=system)
    ax.set_xticks(range(len(conditions)), ["flat" if c == "none" else c for c in conditions])
    ax.set_ylabel("success (95% CI)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_summary(out: Path) -> dict[str, Any]:
    """Rebuilds ``summary.json``, ``table.txt`` and ``success.png`` from the cells."""
    summary = summarize(read_cells(out))
    cells.write_json(Path(out) / "summary.json", summary)
    (Path(out) / "table.txt").write_text(table(summary) + "\n")
    if summary["cells"]:
        plot(summary, Path(out) / "success.png")
    return summary


def add_parser(sub: Any) -> None:
    """The ``system`` subcommand's flags."""
    p = sub.add_parser("system", help="the VP-Nav system against its ablations and LoCoBot")
    p.add_argument("--out", required=True, type=Path, help="folder of the cells' reports")
    d = StudyOptions()
    p.add_argument("--robot", default=d.robot)
    p.add_argument("--controller", default=d.controller)
    p.add_argument(
        "--rma-weights",
        help=f"the RMA controller's weights (default ${rma.WEIGHTS_ENV}, else "
        f"{DEFAULT_RMA_WEIGHTS} for a1)",
    )
    p.add_argument("--advisor", default=d.advisor, help="the safety advisor's weights")
    p.add_argument("--checkpoint", help="a trained PointNav run for the 'learned' system")
    p.add_argument("--systems", default=",".join(SYSTEMS))
    p.add_argument("--conditions", default=",".join(CONDITIONS))
    p.add_argument("--seeds", type=int, default=d.seeds)
    p.add_argument("--num-episodes", type=int)
    p.add_argument("--num-scenes", type=int)
    p.add_argument("--split", default=d.split)
    p.add_argument(
        "--summary-only", action="store_true", help="rebuild the summary from the cells done"
    )


def main(args: argparse.Namespace) -> None:
    systems = [s for s in args.systems.split(",") if s]
    conditions = [c for c in args.conditions.split(",") if c]
    options = StudyOptions(
        robot=args.robot,
        controller=args.controller,
        advisor=args.advisor,
        checkpoint=args.checkpoint,
        seeds=args.seeds,
        num_episodes=args.num_episodes,
        num_scenes=args.num_scenes,
        split=args.split,
    )
    for system in systems:  # every name checked before anything runs
        for condition in conditions:
            eval_flags(system, condition, options)
    if args.controller == "rma":
        weights = args.rma_weights or os.environ.get(rma.WEIGHTS_ENV)
        if weights is None and args.robot == "a1":
            weights = DEFAULT_RMA_WEIGHTS
        if weights is not None:
            os.environ[rma.WEIGHTS_ENV] = weights
    if not args.summary_only:
        run_study(args.out, systems, conditions, options)
    summary = write_summary(args.out)
    print(table(summary))
    print(f"wrote {args.out / 'summary.json'}, table.txt, success.png")
