"""Learning curves of training runs: success and SPL against wall-clock minutes and steps.

``python experiments/plot_learning_curve.py OUT.png RUN_OR_METRICS [...] [--eval EVAL.json
...] [--x minutes|steps]``

Each positional argument after the output is a run directory (its ``metrics.jsonl``), a
metrics file, or a terminal log of ``python -m legnav_jax.train`` (``*.log``: the progress
lines, for a run whose metrics file is gone; it has no wall-clock times, so it needs
``--x steps``); the label is its name. Each ``--eval`` report of ``legnav_jax.eval`` is
drawn as a point with its 95% interval at the iteration it evaluated (a black circle for
sampled actions, a blue square for ``--deterministic``'s mean action), taken from the run
that ended at that iteration (else one that logged it). ``--min-episodes N`` leaves out
the iterations that ended fewer than N episodes: the first iterations of a run end only the
episodes whose goal is a few steps away, so their success is near 1 and says nothing.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from legnav_jax.logging import read_jsonl, read_progress_log

METRICS = (("episode/success", "success", "success"), ("episode/spl", "spl", "SPL"))


def curves(path: Path, min_episodes: float = 0.0) -> dict[str, list[float] | int | None]:
    """Iteration, step, minutes (None for a log), success and SPL of one run's logged
    iterations that ended at least ``min_episodes`` episodes, and the iteration it ended
    at."""
    is_log = path.suffix == ".log"
    metrics = path / "metrics.jsonl" if path.is_dir() else path
    if not metrics.is_file():
        raise SystemExit(
            f"error: {path} is neither a run directory with a metrics.jsonl, "
            "a metrics file nor a terminal log of python -m legnav_jax.train"
        )
    if is_log:
        try:
            log = read_progress_log(path)
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
        rows, ended = log["records"], log["last_iteration"]
    else:
        rows = read_jsonl(metrics)
        ended = rows[-1]["iteration"] if rows else None
    rows = [
        r
        for r in rows
        if "episode/success" in r and r.get("episode/count", math.inf) >= min_episodes
    ]
    if not rows:
        raise SystemExit(
            f"error: {path} has no iterations that ended at least {min_episodes:g} episodes"
        )
    return {
        "iteration": [r["iteration"] for r in rows],
        "step": [r["step"] for r in rows],
        "minutes": None if is_log else [r["time"] / 60.0 for r in rows],
        "ended": ended,
        "steps_per_iteration": rows[-1]["step"] // rows[-1]["iteration"],
        **{key: [r[key] for r in rows] for key, _, _ in METRICS},
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("runs", nargs="+")
    p.add_argument("--eval", action="append", default=[], help="eval report JSON")
    p.add_argument(
        "--x",
        choices=("minutes", "steps"),
        default="minutes",
        help="the x axis: wall-clock minutes (compilation included) or env steps",
    )
    p.add_argument(
        "--min-episodes",
        type=float,
        default=0.0,
        help="leave out iterations that ended fewer episodes (default: none)",
    )
    args = p.parse_args(argv)

    runs = {
        Path(r).stem if Path(r).is_file() else Path(r).name: curves(Path(r), args.min_episodes)
        for r in args.runs
    }
    if args.x == "minutes":
        logs = [label for label, c in runs.items() if c["minutes"] is None]
        if logs:
            raise SystemExit(
                f"error: {', '.join(logs)}: a terminal log has no wall-clock "
                "times; plot it with --x steps"
            )

    def x_of(run: dict, iteration: int) -> float:
        """Where an eval of ``iteration`` is drawn."""
        if args.x == "steps":
            return iteration * run["steps_per_iteration"] / 1e6
        return run["minutes"][run["iteration"].index(iteration)]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for label, c in runs.items():
        for ax, (key, _, name) in zip(axes, METRICS, strict=True):
            x = c["minutes"] if args.x == "minutes" else [s / 1e6 for s in c["step"]]
            ax.plot(x, c[key], label=f"{label} ({name}, training episodes)")
    for path in args.eval:
        report = json.loads(Path(path).read_text())
        it = report["iteration"]
        # The run that ended at that iteration (a final checkpoint), else one that logged it;
        # in minutes, only a logged iteration has a time.
        ended = [
            c
            for c in runs.values()
            if c["ended"] == it and (args.x == "steps" or it in c["iteration"])
        ]
        run = next(iter(ended or [c for c in runs.values() if it in c["iteration"]]), None)
        if run is None:
            if any(c["ended"] == it for c in runs.values()):
                raise SystemExit(
                    f"error: iteration {it} of {path} ended a run but is not among its plotted "
                    "iterations, so it has no time: --min-episodes left it out or it was not "
                    "logged; plot with --x steps or a lower --min-episodes"
                )
            raise SystemExit(f"error: no run logged iteration {it} of {path}")
        for ax, (_, metric, _name) in zip(axes, METRICS, strict=True):
            m = report["metrics"][metric]
            low, high = m["ci95"]
            mean_action = report.get("deterministic", False)
            ax.errorbar(
                [x_of(run, it)],
                [m["mean"]],
                yerr=[[m["mean"] - low], [high - m["mean"]]],
                fmt="bs" if mean_action else "ko",
                capsize=3,
                label=f"{report['split']} eval, {report['num_episodes']} episodes x "
                f"{report['seeds']} seeds, "
                f"{'mean' if mean_action else 'sampled'} actions",
            )
    for ax, (_, _, name) in zip(axes, METRICS, strict=True):
        ax.set_xlabel(
            "wall-clock minutes (compilation included)"
            if args.x == "minutes"
            else "million env steps"
        )
        ax.set_title(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0].set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
