"""Helpers shared by the benchmarks: device description, timing, JSON results, the
card's peak arithmetic, memory high-water marks, and profiler traces summarised."""

from __future__ import annotations

import collections
import gzip
import json
import os
import platform
import re
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import jax

RESULTS_DIR = Path(__file__).resolve().parents[2] / "experiments" / "results"


def device_info() -> dict[str, Any]:
    """What ran the benchmark: backend, device kind and count, jax version, host, and the
    ``XLA_FLAGS`` it ran under ("" when none: they can change GPU timings severalfold)."""
    devices = jax.devices()
    return {
        "backend": jax.default_backend(),
        "device_kind": devices[0].device_kind,
        "device_count": len(devices),
        "jax": jax.__version__,
        "host": platform.node(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def block(tree: Any) -> Any:
    """Waits for every array of ``tree`` (device work is asynchronous)."""
    return jax.tree_util.tree_map(lambda x: x.block_until_ready(), tree)


def xla_flops(fn: Callable[..., Any], *args: Any) -> float:
    """XLA's FLOP count of ``fn`` compiled for ``args`` (ShapeDtypeStructs, or arrays
    that are not committed to a device), by the CPU compiler whatever the default device.

    XLA counts the body of a loop once, whatever its trip count. The GPU compiler's count
    leaves out the convolutions and matrix products that it hands to cuDNN and cuBLAS as
    custom calls: on an H100 (jax 0.11) it counted 0.89 of the 8.04 TFLOP of the GPU
    preset's PPO update, and 0.01 of the policy's 2.60 MFLOP per step. The CPU compiler
    counts them, so a count is the same on every machine.
    """
    with jax.default_device(jax.devices("cpu")[0]):
        cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost  # a list of one dict in older jax
    return float(cost["flops"])


def time_compiled(fn: Callable[..., Any], *args: Any, repeats: int = 3) -> tuple[float, float]:
    """Compiles ``fn`` (a jitted function) on ``args`` and times it.

    Returns:
      (compile_s, run_s): compile plus first-run time, and the median of ``repeats`` runs
      after it, in seconds.
    """
    _, compile_s, run_s = time_compiled_output(fn, *args, repeats=repeats)
    return compile_s, run_s


def time_compiled_output(
    fn: Callable[..., Any], *args: Any, repeats: int = 3
) -> tuple[Any, float, float]:
    """:func:`time_compiled` that also returns the first run's output (for a benchmark
    whose every run costs minutes, a further run only for the outputs is too many).

    Returns:
      (output, compile_s, run_s).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    t0 = time.perf_counter()
    output = block(fn(*args))
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        block(fn(*args))
        runs.append(time.perf_counter() - t0)
    runs.sort()
    return output, compile_s, runs[len(runs) // 2]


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


PEAK_TFLOPS: dict[str, dict[str, float]] = {
    # NVIDIA's H100 datasheet, dense (without sparsity): FP32 on the CUDA cores, TF32 and
    # BF16 on the tensor cores. The H200 is the H100 SXM's chip with more memory.
    "NVIDIA H100 80GB HBM3": {"float32": 67.0, "tf32": 495.0, "bf16": 989.0},
    "NVIDIA H200": {"float32": 67.0, "tf32": 495.0, "bf16": 989.0},
    "NVIDIA H100 PCIe": {"float32": 51.0, "tf32": 378.0, "bf16": 756.0},
}
"""Peak dense TFLOP/s by ``device_kind`` (as JAX names the card) and network precision."""


def peak_tflops(device_kind: str, precision: str) -> float | None:
    """The card's peak dense TFLOP/s for ``precision`` (``float32``, ``tf32``, ``bf16``),
    or None for a device not in :data:`PEAK_TFLOPS` (a CPU, another card)."""
    return PEAK_TFLOPS.get(device_kind, {}).get(precision)


def device_peak_bytes() -> int | None:
    """The largest ``peak_bytes_in_use`` of the local devices: the allocator's high-water
    mark since the process started (so it never falls from one measurement to the next),
    or None where the backend keeps no statistics (the CPU)."""
    peaks = [
        stats["peak_bytes_in_use"]
        for stats in (d.memory_stats() for d in jax.local_devices())
        if stats and "peak_bytes_in_use" in stats
    ]
    return max(peaks) if peaks else None


def compiled_bytes(compiled: Any) -> int | None:
    """Device bytes that a compiled program's buffers take (XLA's buffer assignment:
    arguments + outputs + scratch, donated arguments once), or None if not reported."""
    stats = compiled.memory_analysis()
    if stats is None:
        return None
    return int(
        stats.argument_size_in_bytes
        + stats.output_size_in_bytes
        + stats.temp_size_in_bytes
        - stats.alias_size_in_bytes
    )


def find_trace(directory: str | Path) -> Path:
    """The newest Chrome-format trace (``*.trace.json.gz``) that ``jax.profiler.trace``
    wrote under ``directory`` (``plugins/profile/<time>/<host>.trace.json.gz``).

    Raises:
      FileNotFoundError: there is none.
    """
    traces = sorted(Path(directory).rglob("*.trace.json.gz"), key=lambda p: p.stat().st_mtime)
    if not traces:
        raise FileNotFoundError(f"no *.trace.json.gz under {directory}")
    return traces[-1]


def load_trace(path: str | Path) -> dict[str, Any]:
    """A gzipped Chrome-format trace as a dict (``traceEvents`` ...)."""
    with gzip.open(path, "rt") as f:
        return json.load(f)


def _self_times(events: Iterable[dict[str, Any]]) -> list[tuple[dict[str, Any], float]]:
    """(event, exclusive duration in us) of complete events on one thread: an event's
    time minus that of the events nested in it (a CPU ``while`` op holds its body's ops)."""
    ordered = sorted(events, key=lambda e: (e["ts"], -e["dur"]))
    own = [float(e["dur"]) for e in ordered]
    stack: list[int] = []
    for i, event in enumerate(ordered):
        while stack and ordered[stack[-1]]["ts"] + ordered[stack[-1]]["dur"] <= event["ts"]:
            stack.pop()
        if stack:
            own[stack[-1]] -= float(event["dur"])
        stack.append(i)
    return [(e, max(t, 0.0)) for e, t in zip(ordered, own, strict=True)]


def summarize_trace(trace: dict[str, Any], top: int = 10) -> dict[str, Any]:
    """The kernels (or XLA ops) that took the most device time in a Chrome-format trace.

    Which events count: on a GPU the kernels and copies on the device's streams (threads
    named ``Stream ...`` of a ``/device:...`` process; where a device has none, its
    ``XLA Ops`` line); on a CPU, where XLA runs on host threads, the events of XLA ops
    (those whose ``args`` name an ``hlo_op``). Times are exclusive: an event nested in
    another on its thread (the ops of a loop body inside the loop's event) counts once.

    Args:
      trace: the trace's JSON (``{"traceEvents": [...]}``; ``ts``/``dur`` in us).
      top: how many of the costliest names to list.

    Returns:
      ``source`` (``"device streams"``, ``"device XLA ops"`` or ``"host XLA ops"``),
      ``total_ms`` (all counted events), ``count`` (how many there were); ``ops``: up to ``top`` of
      ``{"name", "count", "total_ms", "share", "hlo_ops"}`` by total time, ``share`` of
      ``total_ms``, ``hlo_ops`` the XLA ops the kernel ran for (up to 3); and ``kinds``:
      the same for names without their instance number (``loop_fusion.12`` and
      ``loop_fusion_3`` are both ``loop_fusion``), so that, for instance, all of XLA's
      convolutions add up.
    """
    events = trace.get("traceEvents", [])
    process: dict[Any, str] = {}
    thread: dict[tuple[Any, Any], str] = {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "process_name":
            process[e["pid"]] = e.get("args", {}).get("name", "")
        elif e.get("ph") == "M" and e.get("name") == "thread_name":
            thread[(e["pid"], e.get("tid"))] = e.get("args", {}).get("name", "")
    complete = [e for e in events if e.get("ph") == "X" and "dur" in e and "ts" in e]
    devices = {pid for pid, name in process.items() if name.startswith("/device:")}

    def on(predicate: Callable[[str], bool]) -> list[dict[str, Any]]:
        return [
            e
            for e in complete
            if e["pid"] in devices and predicate(thread.get((e["pid"], e.get("tid")), ""))
        ]

    chosen = on(lambda name: name.startswith("Stream"))
    source = "device streams"
    if not chosen:
        chosen, source = on(lambda name: name == "XLA Ops"), "device XLA ops"
    if not chosen:
        chosen = [e for e in complete if "hlo_op" in e.get("args", {})]
        source = "host XLA ops"

    by_thread: dict[tuple[Any, Any], list[dict[str, Any]]] = collections.defaultdict(list)
    for e in chosen:
        by_thread[(e["pid"], e.get("tid"))].append(e)
    totals: dict[str, float] = collections.defaultdict(float)
    counts: collections.Counter[str] = collections.Counter()
    hlo_ops: dict[str, list[str]] = collections.defaultdict(list)
    for line in by_thread.values():
        for e, us in _self_times(line):
            name = e.get("name", "")
            totals[name] += us
            counts[name] += 1
            op = e.get("args", {}).get("hlo_op")
            if op and op not in hlo_ops[name] and len(hlo_ops[name]) < 3:
                hlo_ops[name].append(op)
    total_us = sum(totals.values())
    kind_totals: dict[str, float] = collections.defaultdict(float)
    kind_counts: collections.Counter[str] = collections.Counter()
    for name, us in totals.items():
        kind_totals[_INSTANCE.sub("", name)] += us
        kind_counts[_INSTANCE.sub("", name)] += counts[name]

    def ranked(times: dict[str, float], number: collections.Counter[str], ops: dict | None):
        return [
            {
                "name": name,
                "count": number[name],
                "total_ms": times[name] / 1e3,
                "share": times[name] / total_us if total_us > 0 else 0.0,
                **({"hlo_ops": ops[name]} if ops is not None else {}),
            }
            for name in sorted(times, key=lambda n: -times[n])[:top]
        ]

    return {
        "source": source,
        "total_ms": total_us / 1e3,
        "count": sum(counts.values()),
        "ops": ranked(totals, counts, hlo_ops),
        "kinds": ranked(kind_totals, kind_counts, None),
    }


def traced_run(fn: Callable[..., Any], *args: Any, directory: str | Path) -> tuple[Any, dict]:
    """One run of ``fn(*args)`` under ``jax.profiler.trace`` into ``directory`` (a Perfetto
    and a Chrome trace), waited for.

    Returns:
      (output, summary): the run's output and :func:`summarize_trace` of its trace, with
      the trace's ``dir`` and the run's ``wall_ms``.
    """
    with jax.profiler.trace(str(directory), create_perfetto_trace=True):
        t0 = time.perf_counter()
        output = block(fn(*args))
        wall_ms = 1e3 * (time.perf_counter() - t0)
    summary = summarize_trace(load_trace(find_trace(directory)))
    return output, {"dir": str(directory), **summary, "wall_ms": wall_ms}


_INSTANCE = re.compile(r"[._]\d+$")
"""The instance number XLA appends to an op's or a fusion kernel's name."""


def trace_table(summary: dict[str, Any], key: str = "ops", width: int = 72) -> str:
    """A :func:`summarize_trace` summary's ``ops`` (or ``kinds``) as aligned text, names
    cut to ``width``."""
    rows = summary[key]
    what = "kernels/ops" if key == "ops" else "kinds of kernel/op"
    lines = [
        f"top {len(rows)} {what} of {summary['total_ms']:.1f} ms ({summary['source']}):",
        f"{'ms':>10} {'share':>6} {'count':>6}  name",
    ]
    for op in rows:
        name = op["name"] if len(op["name"]) <= width else op["name"][: width - 3] + "..."
        lines.append(f"{op['total_ms']:>10.2f} {100 * op['share']:>5.1f}% {op['count']:>6}  {name}")
    return "\n".join(lines)
