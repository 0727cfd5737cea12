"""Helpers shared by the benchmarks: device description, timing, JSON results."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax

RESULTS_DIR = Path(__file__).resolve().parents[2] / "experiments" / "results"


def device_info() -> dict[str, Any]:
    """What ran the benchmark: backend, device kind and count, jax version, host."""
    devices = jax.devices()
    return {
        "backend": jax.default_backend(),
        "device_kind": devices[0].device_kind,
        "device_count": len(devices),
        "jax": jax.__version__,
        "host": platform.node(),
    }


def block(tree: Any) -> Any:
    """Waits for every array of ``tree`` (device work is asynchronous)."""
    return jax.tree_util.tree_map(lambda x: x.block_until_ready(), tree)


def xla_flops(fn: Callable[..., Any], *args: Any) -> float:
    """XLA's FLOP count of ``fn`` compiled for ``args`` (arrays or ShapeDtypeStructs).

    XLA counts the body of a loop once, whatever its trip count.
    """
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost  # a list of one dict in older jax
    return float(cost["flops"])


def time_compiled(fn: Callable[..., Any], *args: Any, repeats: int = 3) -> tuple[float, float]:
    """Compiles ``fn`` (a jitted function) on ``args`` and times it.

    Returns:
      (compile_s, run_s): compile plus first-run time, and the median of ``repeats`` runs
      after it, in seconds.
    """
    t0 = time.perf_counter()
    block(fn(*args))
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        block(fn(*args))
        runs.append(time.perf_counter() - t0)
    runs.sort()
    return compile_s, runs[len(runs) // 2]


def write_result(name: str, payload: dict[str, Any], out: Path | None = None) -> Path:
    """Writes ``payload`` plus device info as JSON to ``out`` or the results folder.

    The file name holds the benchmark name and the device kind, so GPU and CPU results
    sit side by side. The file is written atomically (temp file then rename).
    """
    info = device_info()
    kind = info["device_kind"].replace(" ", "_").lower()
    path = Path(out) if out else RESULTS_DIR / f"bench_{name}_{info['backend']}_{kind}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps({"benchmark": name, "device": info, **payload}, indent=2))
    tmp.replace(path)
    return path
