"""The table that ``experiments/gpu/mjx_speed.sh`` prints last.

    python experiments/gpu/mjx_speed_summary.py OUT [--cases N] [--eval-steps 326]

OUT holds the script's ``speed_<k>.json`` (``python -m legnav_jax.bench dynamic``
results, one case each). A row per case: its line search, batch, XLA flags, compile
time, the wall time of one physics step of the whole batch, navigation steps/s (1 s
moves), and the hours one evaluation of that batch takes when its slowest episode runs
``--eval-steps`` navigation steps (326: the A1 val split's limit). Profiled cases add
the device's busy share and the kernels a physics step, then their costliest kinds of
kernel. A case of the N the script ran (by default up to the last file) that left no
file (skipped or killed) is reported as missing.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any


def _case_number(path: Path) -> int:
    return int(re.search(r"speed_(\d+)\.json$", path.name).group(1))


def load_cases(out: Path, cases: int | None = None) -> list[tuple[int, dict[str, Any] | None]]:
    """(case number, its JSON or None) for cases 1 .. ``cases`` (default: the largest
    number of a ``speed_<k>.json`` in ``out``)."""
    found = {_case_number(p): json.loads(p.read_text()) for p in out.glob("speed_*.json")}
    last = max(found, default=0) if cases is None else cases
    return [(k, found.get(k)) for k in range(1, last + 1)]


def flags_name(xla_flags: str) -> str:
    """``none``, ``graphs`` (CUDA graphs for loops) or the flags themselves."""
    if not xla_flags:
        return "none"
    return "graphs" if "+WHILE" in xla_flags else xla_flags


def eval_hours(row: dict[str, Any], eval_steps: int) -> float:
    """Hours for ``eval_steps`` navigation steps of 1 s at the row's ms per physics step."""
    return row["ms_per_physics_step"] * eval_steps / row["physics_dt"] / 3.6e6


def lines(cases: list[tuple[int, dict[str, Any] | None]], eval_steps: int) -> list[str]:
    kind = next((c["device"]["device_kind"] for _, c in cases if c), "no device")
    out = [
        f"{kind}: one physics step of the batch, and one evaluation of {eval_steps} steps",
        f"{'case':>4} {'linesearch':>10} {'batch':>6} {'flags':>7} {'compile s':>9} "
        f"{'ms/step':>8} {'nav/s':>7} {'eval h':>7} {'busy':>5} {'kernels':>8}",
    ]
    profiles = []
    for k, case in cases:
        if case is None or not case.get("results"):
            out.append(f"{k:>4} (missing: skipped or killed)")
            continue
        flags = flags_name(case["device"].get("xla_flags", ""))
        for r in case["results"]:
            p = r.get("profile")
            busy = f"{p['busy_share']:.0%}" if p else "-"
            kernels = f"{p['kernels_per_physics_step']:.0f}" if p else "-"
            out.append(
                f"{k:>4} {r['linesearch']:>10} {r['batch_size']:>6} {flags:>7} "
                f"{r['init_compile_s'] + r['compile_s']:>9.0f} {r['ms_per_physics_step']:>8.2f} "
                f"{1e3 * r['physics_dt'] / r['ms_per_physics_step']:>7.3f} "
                f"{eval_hours(r, eval_steps):>7.2f} {busy:>5} {kernels:>8}"
            )
            if p:
                profiles.append((k, p))
    for k, p in profiles:
        kinds = ", ".join(f"{x['name'][:32]} {x['share']:.0%}" for x in p["kinds"][:5])
        out.append(f"case {k} kernels: {kinds}")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python experiments/gpu/mjx_speed_summary.py")
    parser.add_argument("out", type=Path)
    parser.add_argument("--cases", type=int, default=None, help="how many cases ran")
    parser.add_argument("--eval-steps", type=int, default=326)
    args = parser.parse_args(argv)
    print("\n".join(lines(load_cases(args.out, args.cases), args.eval_steps)))


if __name__ == "__main__":
    main()
