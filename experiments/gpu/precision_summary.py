"""The table that ``experiments/gpu/precision.sh`` prints last.

    python experiments/gpu/precision_summary.py OUT RUNS PRECISION...

OUT holds the script's ``bench_ppo_*.json`` (``python -m legnav_jax.bench ppo`` results)
and ``parity_<precision>.json`` (``python -m legnav_jax.eval`` reports); RUNS holds the
parity runs' directories ``parity_<precision>/`` (their ``metrics.jsonl``). Every part
that is missing (a step skipped or killed) is reported as missing, not left out.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def bench_lines(rows: list[dict[str, Any]], top: int = 5) -> list[str]:
    """One line per ``bench ppo`` row (steps/s, update share, TFLOP/s, share of the card's
    peak, memory), then each profiled row's ``top`` kinds of kernel by device time."""
    lines = [
        f"{'envs':>6} {'depth':>6} {'precision':>9} {'train steps/s':>14} "
        f"{'rollout steps/s':>15} {'update':>7} {'TFLOP/s':>8} {'of peak':>8} "
        f"{'step GiB':>9} {'peak GiB':>9} {'compile s':>9}"
    ]
    gib = 2.0**30
    for r in rows:
        step_bytes, peak_bytes = r.get("step_memory_bytes"), r.get("device_peak_bytes")
        lines.append(
            f"{r['num_envs']:>6} {r.get('depth', '?'):>6} {r['precision']:>9} "
            f"{r['train_steps_per_s']:>14,.0f} {r['rollout_steps_per_s']:>15,.0f} "
            f"{r['update_share']:>7.0%} {_fmt(r.get('update_tflops_achieved'), '.1f'):>8} "
            f"{_fmt(r.get('update_peak_share'), '.1%'):>8} "
            f"{_fmt(step_bytes / gib if step_bytes else None, '.2f'):>9} "
            f"{_fmt(peak_bytes / gib if peak_bytes else None, '.2f'):>9} "
            f"{r['compile_s']:>9.1f}"
        )
    for r in rows:
        if "profile" not in r:
            continue
        profile = r["profile"]
        kinds = ", ".join(f"{k['name'][:40]} {k['share']:.0%}" for k in profile["kinds"][:top])
        lines.append(
            f"profile {r['num_envs']} envs {r['precision']}: {profile['total_ms']:.0f} ms "
            f"({profile['source']}): {kinds}"
        )
    return lines


def _last_metrics(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / "metrics.jsonl"
    if not path.exists():
        return None
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    return json.loads(lines[-1]) if lines else None


def parity_lines(out: Path, runs: Path, precisions: list[str]) -> list[str]:
    """One line per parity precision: training steps, time and steps/s (its last logged
    iteration), training-episode success, and val success and SPL with 95% CIs."""
    lines = [
        f"{'precision':>9} {'steps':>12} {'train s':>8} {'steps/s':>11} {'train succ':>10} "
        f"{'val success [95% CI]':>24} {'val SPL [95% CI]':>24}"
    ]
    for precision in precisions:
        last = _last_metrics(runs / f"parity_{precision}")
        report_path = out / f"parity_{precision}.json"
        report = json.loads(report_path.read_text()) if report_path.exists() else None
        if last is None:
            lines.append(f"{precision:>9} (no training logged)")
            continue
        text = (
            f"{precision:>9} {last['step']:>12,} {last['time']:>8.0f} "
            f"{_fmt(last.get('perf/sps'), ',.0f'):>11} "
            f"{_fmt(last.get('episode/success'), '.3f'):>10}"
        )
        if report is None:
            lines.append(text + " (no val report)")
            continue
        for name in ("success", "spl"):
            m = report["metrics"][name]
            low, high = m["ci95"]
            text += f" {m['mean']:>8.3f} [{low:.3f}, {high:.3f}]".rjust(25)
        lines.append(text)
    return lines


def main(argv: list[str]) -> None:
    out, runs, precisions = Path(argv[0]), Path(argv[1]), argv[2:]
    rows = []
    for path in sorted(out.glob("bench_ppo_*.json"), key=lambda p: p.stat().st_mtime):
        rows.extend(json.loads(path.read_text())["rows"])
    device = "?"
    if rows:
        device = json.loads(next(out.glob("bench_ppo_*.json")).read_text())["device"]
        device = device["device_kind"]
    print(f"=== bench ppo ({device}) ===")
    print("\n".join(bench_lines(rows)) if rows else "(no bench rows)")
    print("=== learning parity (same steps, seed 0; val split, 1 seed of actions) ===")
    print("\n".join(parity_lines(out, runs, precisions)))


if __name__ == "__main__":
    main(sys.argv[1:])
