"""The benchmarks' helpers: profiler traces summarised, the cards' peaks, memory."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest

from legnav_jax.bench import common


def _meta(pid, name, tid=None):
    event = {"ph": "M", "pid": pid, "name": "thread_name" if tid is not None else "process_name"}
    if tid is not None:
        event["tid"] = tid
    event["args"] = {"name": name}
    return event


def _x(pid, tid, name, ts, dur, **args):
    return {"ph": "X", "pid": pid, "tid": tid, "name": name, "ts": ts, "dur": dur, "args": args}


def test_gpu_trace_counts_the_streams_kernels_only():
    """Kernels on the device's streams; the host's events and the device's XLA Ops line
    (the same time again, per op) are left out."""
    trace = {
        "traceEvents": [
            _meta(1, "/host:CPU"),
            _meta(1, "python", tid=10),
            _meta(7, "/device:GPU:0"),
            _meta(7, "Stream #13(Compute)", tid=13),
            _meta(7, "Stream #14(MemcpyD2H)", tid=14),
            _meta(7, "XLA Ops", tid=2),
            _x(1, 10, "PjitFunction(step)", 0, 10_000, hlo_op="step"),
            _x(7, 2, "fusion.3", 0, 9_000, hlo_op="fusion.3"),
            _x(7, 13, "sm90_gemm_bf16", 0, 3_000, hlo_op="dot.1"),
            _x(7, 13, "loop_fusion_3", 3_000, 1_000, hlo_op="fusion.3"),
            _x(7, 13, "sm90_gemm_bf16", 4_000, 3_000, hlo_op="dot.2"),
            _x(7, 13, "loop_fusion_4", 7_000, 500, hlo_op="fusion.4"),
            _x(7, 14, "MemcpyD2H", 7_500, 500),
        ]
    }
    summary = common.summarize_trace(trace, top=3)
    assert summary["source"] == "device streams"
    assert summary["total_ms"] == pytest.approx(8.0)  # 3 + 1 + 3 + 0.5 + 0.5 ms
    assert summary["count"] == 5  # the four kernels and the copy
    gemm, fusion, third = summary["ops"]
    assert (gemm["name"], gemm["count"], gemm["total_ms"]) == ("sm90_gemm_bf16", 2, 6.0)
    assert gemm["share"] == pytest.approx(0.75) and gemm["hlo_ops"] == ["dot.1", "dot.2"]
    assert (fusion["name"], fusion["total_ms"]) == ("loop_fusion_3", 1.0)
    assert third["total_ms"] == 0.5 and len(summary["ops"]) == 3
    # Kinds: the two fusions are one kind, 1.5 ms.
    kinds = {k["name"]: (k["count"], k["total_ms"]) for k in summary["kinds"]}
    assert kinds["loop_fusion"] == (2, 1.5) and kinds["sm90_gemm_bf16"] == (2, 6.0)


def test_cpu_trace_counts_xla_ops_exclusive_of_the_ops_nested_in_them():
    """On a CPU a loop's event holds its body's ops: each microsecond counts once."""
    trace = {
        "traceEvents": [
            _meta(1, "/host:CPU"),
            _meta(1, "tf_XLAPjRtCpuClient", tid=5),
            _x(1, 5, "PjitFunction(step)", 0, 100),  # no hlo_op: not an XLA op
            _x(1, 5, "copy.1", 0, 10, hlo_op="copy.1"),
            _x(1, 5, "while.5", 10, 80, hlo_op="while.5"),
            _x(1, 5, "dot_fusion", 12, 30, hlo_op="dot_fusion"),
            _x(1, 5, "dot_fusion", 45, 30, hlo_op="dot_fusion"),
            _x(1, 5, "copy.2", 90, 10, hlo_op="copy.2"),
        ]
    }
    summary = common.summarize_trace(trace)
    assert summary["source"] == "host XLA ops"
    assert summary["total_ms"] == pytest.approx(0.1)  # 10 + 80 + 10 us, nothing twice
    ops = {op["name"]: op["total_ms"] for op in summary["ops"]}
    assert ops == pytest.approx(
        {"dot_fusion": 0.06, "while.5": 0.02, "copy.1": 0.01, "copy.2": 0.01}
    )
    assert sum(op["share"] for op in summary["ops"]) == pytest.approx(1.0)
    kinds = {k["name"]: k["total_ms"] for k in summary["kinds"]}
    assert kinds["copy"] == pytest.approx(0.02)
    assert "0.06" in common.trace_table(summary)


def test_a_real_cpu_trace_names_the_xla_ops_that_ran(tmp_path):
    def body(x, _):
        return jnp.tanh(x @ x) * 0.5, None

    fn = jax.jit(lambda x: jax.lax.scan(body, x, None, length=4)[0].sum())
    x = jnp.ones((96, 96))
    fn(x).block_until_ready()
    with jax.profiler.trace(str(tmp_path), create_perfetto_trace=True):
        fn(x).block_until_ready()
    summary = common.summarize_trace(common.load_trace(common.find_trace(tmp_path)))
    assert summary["source"] == "host XLA ops" and summary["total_ms"] > 0
    names = [op["name"] for op in summary["ops"]]
    assert any(name.startswith("while") for name in names), names
    assert 0 < sum(op["share"] for op in summary["ops"]) <= 1.0 + 1e-9
    with pytest.raises(FileNotFoundError):
        common.find_trace(tmp_path / "nothing")


def test_peaks_by_card_and_precision_and_none_for_other_devices():
    assert common.peak_tflops("NVIDIA H100 80GB HBM3", "bf16") == 989.0
    assert common.peak_tflops("NVIDIA H100 80GB HBM3", "tf32") == 495.0
    assert common.peak_tflops("NVIDIA H200", "float32") == 67.0
    assert common.peak_tflops("cpu", "bf16") is None
    assert common.peak_tflops("NVIDIA H100 80GB HBM3", "fp8") is None


def test_memory_of_a_compiled_program_and_the_cpu_has_no_allocator_peak():
    compiled = jax.jit(lambda x: (x @ x).sum()).lower(jnp.ones((64, 64))).compile()
    assert common.compiled_bytes(compiled) >= 64 * 64 * 4  # its argument at least
    assert common.device_peak_bytes() is None  # the CPU keeps no memory statistics
