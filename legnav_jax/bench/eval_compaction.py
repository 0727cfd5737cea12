"""``python -m legnav_jax.bench eval_compaction``: what moving an evaluation's unfinished
episodes into smaller batches (``eval --compact``) saves, on one evaluation.

The evaluation the flags after ``--`` name (any ``python -m legnav_jax.eval`` flags but
``--out``, ``--max-minutes`` and ``--compact``) runs three ways, each timed from the
command to its report, compilation included:

- ``one_program``: the default, one compiled loop that steps the whole batch until its
  slowest episode ends;
- ``pieces``: the same batch in pieces of ``--chunk-steps`` (as a pausable evaluation runs;
  the host checks in between);
- ``compact_N`` for each N of ``--compacts``: pieces, and between them the unfinished
  episodes in a batch half as large whenever they fit, down to N environments.

The JSON holds each way's seconds, its speed-up over ``one_program``, and the largest
difference of its reported means from ``one_program``'s (0 where the batches' arithmetic
rounds alike: compaction changes no episode). Example, the lab's A1 in MJX on one GPU::

    python -m legnav_jax.bench eval_compaction --compacts 64 --chunk-steps 5 --tag a1_lab \\
        -- --checkpoint experiments/results/external_transfer/a1_base_s0/policy \\
        --sim dynamic --controller raibert --noise none --measured-model ... --seeds 1
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path
from typing import Any

from legnav_jax import eval as eval_lib
from legnav_jax.bench.common import write_result

_OWN_FLAGS = ("--out", "--max-minutes", "--compact", "--chunk-steps")


def _means(report: dict[str, Any]) -> dict[str, float]:
    return {name: m["mean"] for name, m in report["metrics"].items()}


def _timed(flags: list[str]) -> tuple[float, dict[str, Any]]:
    """Seconds from parsing ``flags`` to the report (printed output swallowed)."""
    args = eval_lib._parser().parse_args(flags)
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        report = eval_lib.run(args)
    return time.perf_counter() - start, report


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m legnav_jax.bench eval_compaction", description=__doc__.split("\n")[0]
    )
    p.add_argument("--compacts", default="16", help="comma-separated --compact floors")
    p.add_argument("--chunk-steps", type=int, default=5, help="steps of a piece")
    p.add_argument("--tag", default="", help="appended to the result's name")
    p.add_argument(
        "--out", help="JSON path (default experiments/results/bench_eval_compaction_...)"
    )
    p.add_argument("eval_flags", nargs=argparse.REMAINDER, help="-- then eval's flags")
    args = p.parse_args(argv)
    flags = [f for f in args.eval_flags if f != "--"]
    if not flags:
        raise SystemExit(
            "error: give the evaluation's flags after --, as for python -m legnav_jax.eval"
        )
    clash = [f for f in flags if f.split("=")[0] in _OWN_FLAGS]
    if clash:
        raise SystemExit(f"error: leave out {', '.join(clash)}: the benchmark sets them itself")
    floors = [int(c) for c in args.compacts.split(",") if c]
    if not floors or min(floors) < 1:
        raise SystemExit(f"error: --compacts needs floors >= 1, got {args.compacts!r}")
    chunk = ["--chunk-steps", str(args.chunk_steps)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        ways = [("one_program", [])]
        ways.append(("pieces", [*chunk, "--max-minutes", "1e9", "--out", f"{tmp}/pieces.json"]))
        ways += [(f"compact_{n}", [*chunk, "--compact", str(n)]) for n in floors]
        reference = None
        for name, extra in ways:
            seconds, report = _timed([*flags, *extra])
            means = _means(report)
            reference = reference or (seconds, means)
            rows.append(
                {
                    "way": name,
                    "seconds": seconds,
                    "speedup": reference[0] / seconds,
                    "largest_mean_difference": max(
                        abs(means[k] - reference[1][k]) for k in reference[1]
                    ),
                    "success": means["success"],
                    "episode_length": means["episode_length"],
                }
            )
            print(f"{name:>14}: {seconds:8.1f} s  x{rows[-1]['speedup']:.2f}", flush=True)
        num_episodes = report["num_episodes"]
    name = "eval_compaction" + (f"_{args.tag}" if args.tag else "")
    result = {
        "eval_flags": flags,
        "chunk_steps": args.chunk_steps,
        "num_episodes": num_episodes,
        "rows": rows,
    }
    path = write_result(name, result, Path(args.out) if args.out else None)
    print(f"wrote {Path(path)}")
