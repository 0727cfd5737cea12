"""Summary of a kin2dyn study: base versus extended model, in both simulators.

``python experiments/kin2dyn_summary.py OUT SEEDS [VARIANT ...]`` reads
``OUT/<variant>_s{seed}/eval_{kinematic,dynamic}.json`` (written by
``experiments/kin2dyn.sh``; variants default to base and extended), pools the episodes of
all training seeds, and writes ``OUT/summary.json``, a table on the terminal and
``OUT/summary.png``.

Success and fall rates get Wilson 95% intervals over the pooled episodes; ``seed_std`` is
the spread of the per-training-seed means, the part of the variance a pooled interval
does not show.
"""

from __future__ import annotations

import json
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


def summarize(out: Path, seeds: int, models: tuple[str, ...] = MODELS) -> dict:
    summary = {}
    for name in models:
        for sim in SIMS:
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


def plot(summary: dict, path: Path, models: tuple[str, ...] = MODELS) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    x = np.arange(len(SIMS))
    for ax, metric in zip(axes, ("success", "spl", "fell"), strict=True):
        width = 0.76 / len(models)
        for i, name in enumerate(models):
            shift = (i - (len(models) - 1) / 2) * width
            rows = [summary[f"{name}/{sim}"][metric] for sim in SIMS]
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
        ax.set_xticks(x, [f"eval: {s}" for s in SIMS])
        ax.set_title(metric + (" (bars: seed std)" if metric == "spl" else " (Wilson 95%)"))
        ax.set_ylim(0, 1)
    axes[0].legend(title="trained with")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    if len(argv) < 2:
        raise SystemExit("usage: python experiments/kin2dyn_summary.py OUT SEEDS [VARIANT ...]")
    out, seeds = Path(argv[0]), int(argv[1])
    models = tuple(argv[2:]) or MODELS
    summary = summarize(out, seeds, models)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(table(summary))
    try:
        plot(summary, out / "summary.png", models)
        print(f"wrote {out / 'summary.json'} and {out / 'summary.png'}")
    except ImportError:
        print(f"wrote {out / 'summary.json'} (no matplotlib: no plot)")


if __name__ == "__main__":
    main(sys.argv[1:])
