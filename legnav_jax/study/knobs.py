"""What closes the generalisation gap: leave-one-family-out studies side by side.

    python -m legnav_jax.study knobs --out experiments/results/families_knobs \\
        experiments/results/families_spot_h100 experiments/results/families_spot_resnet_h100

Each folder is one :mod:`~legnav_jax.study.generalise` study whose training runs share
one knob (``--train-args``: scene count, depth resolution, encoder). A knob is named by
the ``train`` flags its runs had beyond the study's own (``default`` for none), read
from the training cells, so the table cannot mislabel a folder. For every held-out
family the table gives each knob's held-out success (Student-t interval over training
seeds), its ratio to the oracle's success on the same episodes, the in-distribution
success, and the knob's training speed (env steps/s); the families shown are those
every folder held out. Writes ``knobs.json``,
``knobs.txt`` and ``knobs.png``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from legnav_jax.study import cells, generalise, transfer


def knob_of(train_cell: dict[str, Any]) -> str:
    """The ``train`` flags of a training cell beyond the study's own, as one string
    (:func:`legnav_jax.study.generalise.train_flags` puts those first)."""
    extra = train_cell["flags"][2 * len(generalise.STUDY_TRAIN_FLAGS) :]
    return " ".join(extra) or "default"


def read_study(folder: Path) -> dict[str, Any]:
    """One study folder: its knob, budget, training speed and summary rows.

    Raises:
      ValueError: no training cell in ``folder``, or runs of different knobs or budgets
        in it (a folder holds one knob).
    """
    folder = Path(folder)
    trains = [json.loads(p.read_text()) for p in sorted(folder.glob("train__*.json"))]
    if not trains:
        raise ValueError(f"{folder}: no train__*.json cell; is it a families study folder?")
    knobs = {knob_of(t) for t in trains}
    budgets = {t["config"]["total_steps"] for t in trains}
    if len(knobs) > 1 or len(budgets) > 1:
        raise ValueError(
            f"{folder}: training runs of different knobs {sorted(knobs)} or budgets "
            f"{sorted(budgets)}; give each knob its own study folder"
        )
    speed = transfer.seed_interval([t["steps_per_second"] for t in trains])
    return {
        "folder": str(folder),
        "knob": knobs.pop(),
        "budget": budgets.pop(),
        "seeds": len({t["config"]["seed"] for t in trains}),
        "steps_per_second": speed,
        "rows": {r["family"]: r for r in generalise.summarize(folder)["rows"]},
    }


def compare(folders: Sequence[Path]) -> dict[str, Any]:
    """Every study of ``folders``, and the families held out in all of them (in any of
    them when they share none)."""
    studies = [read_study(f) for f in folders]
    labels = [
        f"{s['knob']} @ {s['budget'] / 1e6:g}M, {s['seeds']} seed{'s' * (s['seeds'] > 1)}"
        for s in studies
    ]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two folders hold the same knob and budget: {labels}")
    # The families every study held out (comparable); all of them when none is shared.
    shared = set.intersection(*(set(s["rows"]) for s in studies))
    families = sorted(shared or {f for s in studies for f in s["rows"]})
    return {
        "goal_ratio": generalise.GOAL_RATIO,
        "families": families,
        "studies": [{"label": lab, **s} for lab, s in zip(labels, studies, strict=True)],
    }


def _ratio(row: dict[str, Any] | None) -> str:
    if row is None or row["ratio_to_oracle"] is None:
        return "-"
    return f"{row['ratio_to_oracle']:.2f}"


def table(comparison: dict[str, Any]) -> str:
    """Held-out success % [interval] (ratio to oracle) per family and knob, in-dist, speed."""
    fams = comparison["families"]
    width = 26
    head = f"{'knob':<34}" + "".join(f"{f:>{width}}" for f in fams) + f"{'steps/s':>10}"
    lines = [head, "-" * len(head)]
    for s in comparison["studies"]:
        cols = []
        for f in fams:
            row = s["rows"].get(f)
            cell = "-" if row is None else generalise.percent(row["held_out_success"])
            cols.append(f"{cell + ' (' + _ratio(row) + ')':>{width}}")
        speed = f"{s['steps_per_second']['mean'] / 1e6:.2f}M"
        lines.append(f"{s['label']:<34}" + "".join(cols) + f"{speed:>10}")
        indist = [
            generalise.percent(s["rows"][f]["indist_success"]) if f in s["rows"] else "-"
            for f in fams
        ]
        lines.append(
            f"{'  in-dist (other families)':<34}" + "".join(f"{c:>{width}}" for c in indist)
        )
    oracle = {}
    for s in comparison["studies"]:
        for f, row in s["rows"].items():
            if row["oracle_success"] is not None:
                oracle.setdefault(f, row["oracle_success"])
    lines.append(
        f"{'oracle':<34}"
        + "".join(f"{'-' if f not in oracle else f'{100 * oracle[f]:.1f}':>{width}}" for f in fams)
    )
    lines.append(
        f"held-out success % [95% t-interval over seeds] (ratio to the oracle); goal: ratio >= "
        f"{comparison['goal_ratio']:.2f}"
    )
    return "\n".join(lines)


def plot(comparison: dict[str, Any], path: Path) -> Path | None:
    """Grouped bars: per held-out family, each knob's held-out success (dots: its
    training seeds), oracle and goal marked."""
    fams, studies = comparison["families"], comparison["studies"]
    if not fams:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.arange(len(fams))
    width = 0.8 / len(studies)
    fig, ax = plt.subplots(figsize=(2.2 * len(fams) + 2.5, 3.6))
    for k, s in enumerate(studies):
        means, lo, hi = [], [], []
        for f in fams:
            stat = (s["rows"].get(f) or {}).get("held_out_success")
            means.append(np.nan if stat is None else 100 * stat["mean"])
            ci = None if stat is None else stat.get("ci95")
            lo.append(0.0 if not ci else 100 * (stat["mean"] - ci[0]))
            hi.append(0.0 if not ci else 100 * (ci[1] - stat["mean"]))
        offset = (k - (len(studies) - 1) / 2) * width
        ax.bar(x + offset, means, width, yerr=[lo, hi], capsize=2, label=s["label"], alpha=0.8)
        for j, f in enumerate(fams):  # each training seed's own score
            stat = (s["rows"].get(f) or {}).get("held_out_success") or {}
            seeds = [100 * v for v in stat.get("values", [])]
            ax.plot([x[j] + offset] * len(seeds), seeds, "k.", ms=4)
    for j, f in enumerate(fams):
        rows = [s["rows"][f] for s in studies if f in s["rows"]]
        oracle = next((r["oracle_success"] for r in rows if r["oracle_success"]), None)
        if oracle is not None:
            ax.hlines(100 * oracle, j - 0.45, j + 0.45, colors="k", linestyles="--", lw=1)
            goal = 100 * comparison["goal_ratio"] * oracle
            ax.hlines(goal, j - 0.45, j + 0.45, colors="tab:green", linestyles=":", lw=1)
    ax.set_xticks(x, [f"{f} held out" for f in fams])
    ax.set_ylabel("success on the held-out family, %")
    ax.set_ylim(0, 105)
    ax.set_title(
        "dots: training seeds; dashed: geodesic oracle; dotted: goal (95% of it)", fontsize=8
    )
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def add_parser(sub: Any) -> None:
    """The ``knobs`` subcommand's flags."""
    p = sub.add_parser("knobs", help="families studies of several knobs side by side")
    p.add_argument("folders", nargs="+", type=Path, help="families study folders, one per knob")
    p.add_argument("--out", required=True, type=Path, help="folder of knobs.{json,txt,png}")


def main(args: argparse.Namespace) -> None:
    comparison = compare(args.folders)
    args.out.mkdir(parents=True, exist_ok=True)
    cells.write_json(args.out / "knobs.json", comparison)
    text = table(comparison)
    (args.out / "knobs.txt").write_text(text + "\n")
    plot(comparison, args.out / "knobs.png")
    print(text)
    print(f"wrote {args.out / 'knobs.json'}, knobs.txt and knobs.png")
