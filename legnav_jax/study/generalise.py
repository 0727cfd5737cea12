"""Leave-one-family-out: does a policy navigate layouts of a kind it never trained on?

    python -m legnav_jax.study families --out experiments/results/families_spot
        [--robot spot] [--families rooms,pillars,angled,maze,aisles,loop]
        [--held-out maze,pillars] [--train-seeds 2] [--budget 30M] [--preset auto]
        [--train-args A] [--eval-scenes 40] [--deadline-minutes M] [--summary-only]

For every held-out family F of :data:`legnav_jax.scenes.families.FAMILIES`, a policy is
trained on the mixture of the other families (``train --scenes families:...``) and
evaluated on F's val scenes (held out), next to:

- the same policy on the val scenes of its own training families (in distribution);
- the geodesic oracle (``--planner oracle``) on F's very episodes: what is solvable;
- a policy trained on every family, on F (F in distribution);
- a policy trained on ``rooms`` alone (today's shipped generator), on F.

Each training run and each evaluation is a resumable cell (:mod:`legnav_jax.study.cells`):
``OUT/train__<set>__s<seed>.json``, ``OUT/eval__<set>__s<seed>__<family or indist>.json``
and ``OUT/oracle__<family>.json``, with the runs in ``OUT/runs/``. Intervals are Student-t
over training seeds. The summary (``summary.json``, ``table.txt``, ``families.png``) is
rebuilt from the cells on every call; the goal of the study is every held-out family at
>= 95% of the oracle's success.

A knob of the policy (depth resolution, encoder, scene count) is one more study folder:
the same command with ``--train-args``, e.g. ``'--depth 64x48'``, ``'--encoder resnet'`` or
``'--num-scenes 2000'``; :mod:`legnav_jax.study.knobs` puts such folders side by side.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from legnav_jax import eval as eval_lib
from legnav_jax.scenes import dataset
from legnav_jax.study import cells, system, transfer

GOAL_RATIO = 0.95
"""A held-out family meets the goal at this share of the oracle's success."""
BASELINES = ("all", "rooms")
"""Training sets besides the leave-one-out ones: every family, and today's generator."""


@dataclasses.dataclass(frozen=True)
class FamilyStudyOptions:
    """What every cell of the study shares.

    Attributes:
      robot: the robot.
      families: the families of the study (each held out in turn, unless ``held_out``).
      held_out: the families to hold out (default: every one of ``families``).
      budget: environment steps per training run.
      preset: ``train --preset``.
      train_args: further ``train`` flags (a knob of the study).
      eval_scenes: val scenes per family in each evaluation (10 episodes each).
      eval_seeds: evaluation seeds per cell.
      baselines: of :data:`BASELINES`, the reference training sets to run as well.
    """

    robot: str = "spot"
    families: tuple[str, ...] = ()
    held_out: tuple[str, ...] = ()
    budget: int = 30_000_000
    preset: str = "auto"
    train_args: tuple[str, ...] = ()
    eval_scenes: int = 40
    eval_seeds: int = 1
    baselines: tuple[str, ...] = BASELINES

    def training_sets(self) -> dict[str, tuple[str, ...]]:
        """Training set name -> its families: ``without_<F>`` for each held-out F, then
        the baselines."""
        sets = {f"without_{f}": tuple(g for g in self.families if g != f) for f in self.held_out}
        if "all" in self.baselines:
            sets["all"] = self.families
        if "rooms" in self.baselines and "rooms" in self.families:
            sets["rooms"] = ("rooms",)
        return sets

    def eval_targets(self, train_set: str) -> dict[str, str]:
        """Evaluation name -> its ``--scenes`` value for one training set."""
        sets = self.training_sets()
        own = scenes_value(sets[train_set])
        if train_set.startswith("without_"):
            held = train_set.removeprefix("without_")
            return {held: scenes_value([held]), "indist": own}
        return {f: scenes_value([f]) for f in self.families}


def scenes_value(names: Sequence[str]) -> str:
    """The ``--scenes`` value of the layout families ``names`` (``families:a,b``)."""
    return dataset.FAMILY_PREFIX + ",".join(names)


STUDY_TRAIN_FLAGS = ("--robot", "--preset", "--seed", "--print-every", "--scenes")
"""The ``train`` flags the study sets for every run, one value each, in this order ahead
of ``--train-args``."""


def train_flags(train_set: str, seed: int, options: FamilyStudyOptions) -> list[str]:
    """The ``train`` flags of one training set and seed: :data:`STUDY_TRAIN_FLAGS` with
    their values, then the knob's ``train_args``."""
    names = options.training_sets()[train_set]
    values = (options.robot, options.preset, str(seed), "50", scenes_value(names))
    own = [text for pair in zip(STUDY_TRAIN_FLAGS, values, strict=True) for text in pair]
    return [*own, *options.train_args]


def _eval_tail(scenes: str, options: FamilyStudyOptions) -> list[str]:
    return [
        "--scenes",
        scenes,
        "--split",
        "val",
        "--num-scenes",
        str(options.eval_scenes),
        "--seeds",
        str(options.eval_seeds),
    ]


def eval_flags(run: Path, iteration: int, scenes: str, options: FamilyStudyOptions) -> list[str]:
    """The ``eval`` flags of a trained policy on the val scenes ``scenes``."""
    return ["--checkpoint", str(run), "--iteration", str(iteration), *_eval_tail(scenes, options)]


def oracle_flags(family: str, options: FamilyStudyOptions) -> list[str]:
    """The ``eval`` flags of the geodesic oracle on one family's val episodes."""
    return [
        "--planner",
        "oracle",
        "--robot",
        options.robot,
        *_eval_tail(scenes_value([family]), options),
    ]


def run_study(
    out: Path,
    seeds: Sequence[int],
    options: FamilyStudyOptions,
    deadline: float | None = None,
    log: Callable[[str], None] = print,
    min_train_seconds: float = 0.0,
    train_fn: Callable[..., dict[str, Any]] = transfer.train_segment,
    eval_fn: Callable[[list[str]], dict[str, Any]] = system.run_one,
) -> int:
    """Runs every cell not done yet: the oracle on each family, then per seed and
    training set its training and its evaluations. Returns the cells run by this call;
    ``deadline`` (a ``time.monotonic()`` value) stops before a cell once passed, and a
    training run cut there keeps its checkpoint for the next call. A training run starts
    only with ``min_train_seconds`` left before the deadline (a GPU call whose checkpoints
    do not travel back would lose a run cut short)."""
    out = Path(out)
    ran = 0

    def left() -> float | None:
        return None if deadline is None else deadline - time.monotonic()

    def check() -> None:
        if (remaining := left()) is not None and remaining <= 0:
            raise transfer.DeadlineReached

    def evaluate(name: str, flags: list[str], tag: dict[str, str] | None = None) -> dict:
        """Cell ``name``'s report (run if not done); ``tag``: what it records of the
        evaluated policy (:func:`legnav_jax.study.transfer.digest_tag`)."""
        nonlocal ran
        if not cells.cell_path(out, name).exists():
            check()
            ran += 1
        tag = tag or {}
        report = cells.run_cell(out, name, lambda: {**eval_fn(flags), **tag}, log)
        m = report["metrics"]
        log(f"{name}: success {m['success']['mean']:.3f}, SPL {m['spl']['mean']:.3f}")
        return report

    try:
        # The oracle where a policy is evaluated: every family held out, and every family
        # when a baseline runs (it is evaluated on each).
        judged = options.families if options.baselines else options.held_out
        for family in judged:
            evaluate(f"oracle__{family}", oracle_flags(family, options))
        for seed in seeds:
            for train_set in options.training_sets():
                run = out / "runs" / f"{train_set}_s{seed}"
                name = f"train__{train_set}__s{seed}"
                path = cells.cell_path(out, name)
                targets = options.eval_targets(train_set)
                pending = [
                    t
                    for t in targets
                    if not cells.cell_path(out, f"eval__{train_set}__s{seed}__{t}").exists()
                ]
                trained, previous = transfer.recorded_training(path, run, name, pending, log)
                if trained is None:
                    check()
                    if (remaining := left()) is not None and remaining < min_train_seconds:
                        raise transfer.DeadlineReached
                    log(f"{name}: training")
                    if not transfer.has_checkpoint(run):
                        shutil.rmtree(run, ignore_errors=True)
                    trained = train_fn(
                        train_flags(train_set, seed, options), run, options.budget, left()
                    )
                    if trained["steps"] < options.budget:
                        raise transfer.DeadlineReached
                    cells.write_json(path, trained)
                    ran += 1
                    if previous is not None:
                        transfer.settle_retrained(
                            out,
                            name,
                            previous,
                            trained,
                            [f"eval__{train_set}__s{seed}__{t}" for t in targets],
                            log,
                        )
                for target, scenes in targets.items():
                    evaluate(
                        f"eval__{train_set}__s{seed}__{target}",
                        eval_flags(run, trained["iteration"], scenes, options),
                        transfer.digest_tag(trained),
                    )
    except transfer.DeadlineReached:
        log("deadline reached: the remaining cells run on the next call")
    return ran


_EVAL = re.compile(r"^eval__(.+)__s(\d+)__(.+)$")


def read_cells(out: Path) -> tuple[dict[str, dict], dict[tuple[str, str], dict[int, dict]]]:
    """(oracle reports by family, policy reports by (training set, target) and seed)."""
    oracles, evals = {}, {}
    for path in sorted(Path(out).glob("*.json")):
        stem = path.stem
        if stem.startswith("oracle__"):
            oracles[stem.removeprefix("oracle__")] = json.loads(path.read_text())
        elif m := _EVAL.match(stem):
            evals.setdefault((m[1], m[3]), {})[int(m[2])] = json.loads(path.read_text())
    return oracles, evals


def _metric(reports: dict[int, dict], key: str) -> dict[str, Any] | None:
    if not reports:
        return None
    values = [reports[s]["metrics"][key]["mean"] for s in sorted(reports)]
    return transfer.seed_interval(values, bounds=eval_lib.metric_bounds(key))


def summarize(out: Path) -> dict[str, Any]:
    """The leave-one-family-out table from the cells found in ``out``."""
    oracles, evals = read_cells(out)
    rows = []
    held_out = sorted({ts.removeprefix("without_") for ts, _ in evals if ts.startswith("without_")})
    for family in held_out:
        oracle = oracles.get(family)
        oracle_success = None if oracle is None else oracle["metrics"]["success"]["mean"]
        held = _metric(evals.get((f"without_{family}", family), {}), "success")
        ratio = None
        if held is not None and oracle_success:
            ratio = held["mean"] / oracle_success
        rows.append(
            {
                "family": family,
                "held_out_success": held,
                "held_out_spl": _metric(evals.get((f"without_{family}", family), {}), "spl"),
                "held_out_collisions": _metric(
                    evals.get((f"without_{family}", family), {}), "collisions"
                ),
                "indist_success": _metric(
                    evals.get((f"without_{family}", "indist"), {}), "success"
                ),
                "all_families_success": _metric(evals.get(("all", family), {}), "success"),
                "rooms_only_success": _metric(evals.get(("rooms", family), {}), "success"),
                "oracle_success": oracle_success,
                "ratio_to_oracle": ratio,
                "meets_goal": None if ratio is None else ratio >= GOAL_RATIO,
            }
        )
    return {
        "goal_ratio": GOAL_RATIO,
        "rows": rows,
        "oracle": {f: r["metrics"]["success"]["mean"] for f, r in oracles.items()},
    }


def percent(stat: dict[str, Any] | None) -> str:
    """A seed statistic as ``mean [lo,hi]`` in %, ``-`` when missing."""
    if stat is None:
        return "-"
    text = f"{100 * stat['mean']:.1f}"
    if stat.get("ci95"):
        lo, hi = stat["ci95"]
        text += f" [{100 * lo:.1f},{100 * hi:.1f}]"
    return text


def table(summary: dict[str, Any]) -> str:
    """The summary as a plain-text table (success %, t-intervals over seeds)."""
    head = (
        f"{'held out':<10} {'held-out':>20} {'oracle':>7} {'ratio':>6} {'in-dist':>20} "
        f"{'all fam.':>20} {'rooms':>20}"
    )
    lines = [head, "-" * len(head)]
    for r in summary["rows"]:
        oracle = "-" if r["oracle_success"] is None else f"{100 * r['oracle_success']:.1f}"
        ratio = "-" if r["ratio_to_oracle"] is None else f"{r['ratio_to_oracle']:.3f}"
        lines.append(
            f"{r['family']:<10} {percent(r['held_out_success']):>20} {oracle:>7} {ratio:>6} "
            f"{percent(r['indist_success']):>20} {percent(r['all_families_success']):>20} "
            f"{percent(r['rooms_only_success']):>20}"
        )
    lines.append(f"goal: held-out success >= {GOAL_RATIO:.0%} of the oracle's")
    return "\n".join(lines)


def plot(summary: dict[str, Any], path: Path) -> Path | None:
    """Grouped bars per held-out family: held out, trained on it, rooms only, oracle."""
    rows = summary["rows"]
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    bars = [
        ("held out", "held_out_success", "tab:red"),
        ("trained on all families", "all_families_success", "tab:blue"),
        ("trained on rooms only", "rooms_only_success", "tab:gray"),
    ]
    x = np.arange(len(rows))
    width = 0.2
    fig, ax = plt.subplots(figsize=(1.6 * len(rows) + 2, 3.6))
    for k, (label, key, color) in enumerate(bars):
        means = [np.nan if r[key] is None else 100 * r[key]["mean"] for r in rows]
        err = [
            [
                0.0
                if not (r[key] or {}).get("ci95")
                else 100 * (r[key]["mean"] - r[key]["ci95"][0])
                for r in rows
            ],
            [
                0.0
                if not (r[key] or {}).get("ci95")
                else 100 * (r[key]["ci95"][1] - r[key]["mean"])
                for r in rows
            ],
        ]
        ax.bar(x + (k - 1.5) * width, means, width, yerr=err, label=label, color=color, capsize=2)
    oracle = [np.nan if r["oracle_success"] is None else 100 * r["oracle_success"] for r in rows]
    ax.bar(x + 1.5 * width, oracle, width, label="geodesic oracle", color="tab:green")
    ax.set_xticks(x, [r["family"] for r in rows])
    ax.set_ylabel("success on the family's val scenes, %")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_summary(out: Path) -> dict[str, Any]:
    """Rebuilds ``summary.json``, ``table.txt`` and ``families.png`` from the cells."""
    out = Path(out)
    summary = summarize(out)
    cells.write_json(out / "summary.json", summary)
    (out / "table.txt").write_text(table(summary) + "\n")
    plot(summary, out / "families.png")
    return summary


def add_parser(sub: Any) -> None:
    """The ``families`` subcommand's flags."""
    from legnav_jax.scenes.families import FAMILIES

    p = sub.add_parser("families", help="leave-one-layout-family-out generalisation")
    p.add_argument("--out", required=True, type=Path, help="folder of the cells and runs")
    d = FamilyStudyOptions()
    p.add_argument("--robot", default=d.robot)
    p.add_argument("--families", default=",".join(FAMILIES), help=f"of {', '.join(FAMILIES)}")
    p.add_argument("--held-out", default="", help="families to hold out (default: each)")
    p.add_argument("--train-seeds", type=int, default=2)
    p.add_argument("--budget", default="30M", help="environment steps per training run")
    p.add_argument("--preset", default=d.preset, choices=("paper", "auto", "gpu", "cpu"))
    p.add_argument("--train-args", default="", help="further train flags (a knob)")
    p.add_argument("--eval-scenes", type=int, default=d.eval_scenes)
    p.add_argument("--eval-seeds", type=int, default=d.eval_seeds)
    p.add_argument(
        "--baselines",
        default=",".join(BASELINES),
        help="reference training sets: all (every family), rooms (today's generator); '' none",
    )
    p.add_argument("--deadline-minutes", type=float, help="stop starting cells after this")
    p.add_argument(
        "--min-train-minutes",
        type=float,
        default=0.0,
        help="start a training run only with this much time left before the deadline",
    )
    p.add_argument("--summary-only", action="store_true")


def check_train_args(train_args: Sequence[str]) -> None:
    """Refuses ``--train-args`` that ``train`` would not take, before any cell runs.

    Raises:
      ValueError: a flag ``train`` does not know (the message names it), or one the
        study sets itself.
    """
    from legnav_jax import train

    own = {*STUDY_TRAIN_FLAGS, "--total-steps"}  # the budget: transfer.train_segment's
    if clash := sorted(own & set(train_args)):
        raise ValueError(f"--train-args {clash}: the study sets these itself")
    _, unknown = train._parser().parse_known_args(["--robot", "spot", *train_args])
    if unknown:
        raise ValueError(
            f"--train-args {unknown}: not flags of python -m legnav_jax.train "
            "(see its --help; depth is e.g. --depth 64x48)"
        )


def main(args: argparse.Namespace) -> None:
    names = [f for f in args.families.split(",") if f]
    dataset.family_names(scenes_value(names))  # checks every name
    held = [f for f in args.held_out.split(",") if f] or names
    if not set(held) <= set(names):
        raise ValueError(f"--held-out {held} must be among --families {names}")
    if len(names) < 2:
        raise ValueError("--families needs at least two families (one is held out)")
    baselines = tuple(b for b in args.baselines.split(",") if b)
    if not set(baselines) <= set(BASELINES):
        raise ValueError(f"--baselines {baselines} must be among {BASELINES}")
    if args.train_seeds < 1 or args.eval_scenes < 1:
        raise ValueError("--train-seeds and --eval-scenes must be >= 1")
    check_train_args(args.train_args.split())
    options = FamilyStudyOptions(
        robot=args.robot,
        families=tuple(names),
        held_out=tuple(held),
        budget=transfer.parse_budget(args.budget),
        preset=args.preset,
        train_args=tuple(args.train_args.split()),
        eval_scenes=args.eval_scenes,
        eval_seeds=args.eval_seeds,
        baselines=baselines,
    )
    if not args.summary_only:
        deadline = (
            None if args.deadline_minutes is None else time.monotonic() + 60 * args.deadline_minutes
        )
        run_study(
            args.out,
            range(args.train_seeds),
            options,
            deadline,
            min_train_seconds=60 * args.min_train_minutes,
        )
    summary = write_summary(args.out)
    print(table(summary))
    print(f"wrote {args.out / 'summary.json'}, table.txt and families.png")
