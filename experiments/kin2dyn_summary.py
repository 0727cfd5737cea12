"""Summary of a kin2dyn study: base versus extended model, in both simulators.

``python experiments/kin2dyn_summary.py OUT SEEDS [VARIANT ...] [--sims A,B,...]`` reads
``OUT/<variant>_s{seed}/eval_<sim>.json`` (written by ``experiments/kin2dyn.sh``, sims
kinematic and dynamic, or by ``experiments/gpu/external_transfer.sh``, sims kinematic, ours
and external; variants default to base and extended), pools the episodes of all training
seeds, and writes ``OUT/summary.json``, a table on the terminal and ``OUT/summary.png``.
Below the table: each variant's success gap from the first sim to every other, and the
share of the first variant's gap that each other variant recovers,
``(gap_first - gap_variant) / gap_first``.

Success and fall rates get Wilson 95% intervals over the pooled episodes; ``seed_std`` is
the spread of the per-training-seed means, the part of the variance a pooled interval
does not show.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from legnav_jax import eval as eval_lib

MODELS = ("base", "extended")
"""Default variants: the plain kinematic model and the fitted extended one."""
SIMS = ("kinematic", "dynamic")
METRICS = ("success", "spl", "fell", "collisions")


def pooled(reports: list[dict], metric: str) -> dict:
    """One metric over the episodes of several eval reports (one per training seed)."""
    n = sum(r["metrics"][metric]["n"] for r in reports)
    mean = sum(r["metrics"][metric]["mean"] * r["metrics"][metric]["n"] for r in reports) / n
    seed_means = [r["metrics"][metric]["mean"] for r in reports]
    entry = {
        "mean": mean,
        "n": n,
        "per_training_seed": seed_means,
        "seed_std": float(np.std(seed_means, ddof=1)) if len(reports) > 1 else 0.0,
    }
    if metric in ("success", "fell"):
        entry["ci95"] = list(eval_lib.wilson_interval(mean * n, n))
    return entry


def summarize(
    out: Path, seeds: int, models: tuple[str, ...] = MODELS, sims: tuple[str, ...] = SIMS
) -> dict:
    summary = {}
    for name in models:
        for sim in sims:
            paths = [out / f"{name}_s{s}" / f"eval_{sim}.json" for s in range(seeds)]
            missing = [str(p) for p in paths if not p.exists()]
            if missing:
                raise SystemExit(f"error: missing eval reports {missing}; run kin2dyn.sh first")
            reports = [json.loads(p.read_text()) for p in paths]
            summary[f"{name}/{sim}"] = {
                m: pooled(reports, m) for m in METRICS if m in reports[0]["metrics"]
            }
    return summary


def table(summary: dict) -> str:
    lines = [
        f"{'trained with / evaluated in':<28}{'success':>8}{'95% CI':>17}{'SPL':>7}"
        f"{'fell':>7}{'coll/ep':>9}   per-seed success"
    ]
    for key, row in summary.items():
        s = row["success"]
        fell = row["fell"]["mean"] if "fell" in row else float("nan")
        seeds = " ".join(f"{v:.2f}" for v in s["per_training_seed"])
        lines.append(
            f"{key:<28}{s['mean']:>8.3f}  [{s['ci95'][0]:.3f}, {s['ci95'][1]:.3f}]"
            f"{row['spl']['mean']:>7.3f}{fell:>7.3f}{row['collisions']['mean']:>9.1f}"
            f"   {seeds}"
        )
    return "\n".join(lines)


def gaps(summary: dict, models: tuple[str, ...], sims: tuple[str, ...]) -> str:
    """Success lost from ``sims[0]`` to each other sim, per model, and the share of the
    first model's loss that each other model recovers."""
    lines = []
    for sim in sims[1:]:
        loss = {
            m: summary[f"{m}/{sims[0]}"]["success"]["mean"]
            - summary[f"{m}/{sim}"]["success"]["mean"]
            for m in models
        }
        text = ", ".join(f"{m} {loss[m]:+.3f}" for m in models)
        for m in models[1:]:
            share = (loss[models[0]] - loss[m]) / loss[models[0]] if loss[models[0]] else math.nan
            text += f"; {m} recovers {share:.2f} of {models[0]}'s"
        lines.append(f"success lost {sims[0]} -> {sim}: {text}")
    return "\n".join(lines)


def plot(
    summary: dict, path: Path, models: tuple[str, ...] = MODELS, sims: tuple[str, ...] = SIMS
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    x = np.arange(len(sims))
    for ax, metric in zip(axes, ("success", "spl", "fell"), strict=True):
        width = 0.76 / len(models)
        for i, name in enumerate(models):
            shift = (i - (len(models) - 1) / 2) * width
            rows = [summary[f"{name}/{sim}"][metric] for sim in sims]
            mean = np.array([r["mean"] for r in rows])
            if metric == "spl":
                err = np.array([r["seed_std"] for r in rows])
                yerr = np.stack([err, err])
            else:
                yerr = np.stack(
                    [mean - [r["ci95"][0] for r in rows], [r["ci95"][1] for r in rows] - mean]
                )
            ax.bar(x + shift, mean, width, yerr=yerr, capsize=3, label=name)
            for xi, r in zip(x, rows, strict=True):
                ax.plot(
                    xi + shift + np.zeros(len(r["per_training_seed"])),
                    r["per_training_seed"],
                    "k.",
                    ms=4,
                )
        ax.set_xticks(x, [f"eval: {s}" for s in sims])
        ax.set_title(metric + (" (bars: seed std)" if metric == "spl" else " (Wilson 95%)"))
        ax.set_ylim(0, 1)
    axes[0].legend(title="trained with")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(
        prog="python experiments/kin2dyn_summary.py", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("out", type=Path)
    parser.add_argument("seeds", type=int, help="training seeds 0 .. SEEDS-1")
    parser.add_argument("variants", nargs="*", help=f"default: {' '.join(MODELS)}")
    parser.add_argument("--sims", default=",".join(SIMS), help="comma-separated eval names")
    args = parser.parse_args(argv)
    out, models = args.out, tuple(args.variants) or MODELS
    sims = tuple(args.sims.split(","))
    summary = summarize(out, args.seeds, models, sims)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(table(summary))
    print(gaps(summary, models, sims))
    try:
        plot(summary, out / "summary.png", models, sims)
        print(f"wrote {out / 'summary.json'} and {out / 'summary.png'}")
    except ImportError:
        print(f"wrote {out / 'summary.json'} (no matplotlib: no plot)")


if __name__ == "__main__":
    main(sys.argv[1:])
