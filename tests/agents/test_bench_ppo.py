"""``python -m legnav_jax.bench ppo`` on the toy env at the tests' micro size."""

from __future__ import annotations

import dataclasses
import json

import pytest

from legnav_jax import train
from legnav_jax.bench import ppo as bench_ppo

# The tests' MICRO config (see conftest), so the compiled train step is shared.
FLAGS = [
    "--env",
    "toy",
    "--num-envs",
    "8",
    "--rollout-length",
    "8",
    "--num-epochs",
    "2",
    "--core-size",
    "16",
    "--iterations",
    "1",
]


@pytest.mark.slow
def test_bench_ppo_reports_throughput_the_gradient_step_breakdown_and_flops(tmp_path, capsys):
    out = tmp_path / "ppo.json"
    bench_ppo.main([*FLAGS, "--breakdown", "--flops", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["env"] == "toy" and row["num_envs"] == 8 and row["update_unroll"] is True
    # Relations between the timings, not the timings themselves (on a loaded 2-core CI
    # machine the rollout alone is not always measured faster than rollout + update).
    steps = 8 * 8
    rollout_s = steps / row["rollout_steps_per_s"]
    iteration_s = steps / row["train_steps_per_s"]
    assert row["iteration_s"] == pytest.approx(iteration_s, abs=1e-4)  # rounded to 0.1 ms
    assert row["update_share"] == pytest.approx(max(0.0, 1.0 - rollout_s / iteration_s))
    assert row["grad_steps_per_iteration"] == 2 * 2  # epochs x minibatches
    assert row["minibatch_sequences"] == 4 and row["sequence_length"] == 8
    for part in ("grad_step_ms", "encoder_ms", "recurrence_ms"):
        assert row[part] > 0, part
    # TFLOP/s achieved: the count over the measured time.
    assert row["grad_step_tflops_achieved"] == pytest.approx(
        row["grad_step_gflop"] / row["grad_step_ms"]
    )
    update_s = iteration_s - rollout_s
    if update_s > 0:
        assert row["update_tflops_achieved"] == pytest.approx(row["update_tflop"] / update_s)
    else:
        assert "update_tflops_achieved" not in row
    assert "gradient step" in capsys.readouterr().out


def test_count_only_runs_nothing_and_counts_the_looped_lstm_exactly(
    tmp_path, micro_config, micro_network, toy_env
):
    """XLA counts a loop body once; the count extrapolated from two unrolls is exact."""
    out = tmp_path / "flops.json"
    bench_ppo.main([*FLAGS, "--count-only", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert "train_steps_per_s" not in row and "compile_s" not in row
    assert row["policy_mflop_per_env_step"] > 0
    assert row["update_tflop"] == pytest.approx(row["grad_step_gflop"] * 2 * 2 / 1e3)
    unrolled = dataclasses.replace(micro_config, sequence_unroll=8)  # no loop left
    config = train.TrainConfig(env="toy", network=micro_network.config, ppo=unrolled)
    counted = bench_ppo.count_flops(config, *toy_env)
    assert row["grad_step_gflop"] == pytest.approx(counted["grad_step_gflop"], rel=1e-3)


def test_network_flags_reach_the_benchmark_and_its_flop_count(tmp_path):
    """brax's network (policy and value MLPs on the flattened observation) in bench ppo."""
    from legnav_jax.envs import toy

    out = tmp_path / "flops.json"
    bench_ppo.main(
        [
            *FLAGS,
            "--encoder",
            "flat",
            "--core",
            "mlp",
            "--core-layers",
            "2",
            "--separate-value",
            "--count-only",
            "--out",
            str(out),
        ]
    )
    (row,) = json.loads(out.read_text())["rows"]
    assert (row["encoder"], row["core"], row["core_layers"], row["separate_value"]) == (
        "flat",
        "mlp",
        2,
        True,
    )
    cfg = toy.ToyConfig()
    inputs, width, actions = cfg.depth_height * cfg.depth_width + 6, 16, 3
    stack = inputs * width + width * width  # multiply-adds of one MLP of 2 x 16
    matmuls = 2 * (2 * stack + width * actions + width * 1)  # 2 FLOPs a multiply-add
    assert row["policy_mflop_per_env_step"] == pytest.approx(matmuls / 1e6, rel=0.05)


@pytest.mark.slow
def test_one_row_per_precision_with_peak_share_memory_and_a_profile(tmp_path, capsys):
    out, traces = tmp_path / "ppo.json", tmp_path / "traces"
    bench_ppo.main(
        [*FLAGS, "--precision", "tf32,bf16", "--flops", "--profile", str(traces), "--out", str(out)]
    )
    rows = json.loads(out.read_text())["rows"]
    assert [r["precision"] for r in rows] == ["tf32", "bf16"]
    # Counted once, on the float32 network: the same work in every precision.
    assert rows[0]["update_tflop"] == rows[1]["update_tflop"] > 0
    for row in rows:
        assert row["depth"] == "8x4"  # the toy env's own image
        assert row["step_memory_bytes"] > 0
        assert row["device_peak_bytes"] is None  # a CPU keeps no allocator statistics
        if "update_tflops_achieved" in row:  # a CPU has no peak in the table
            assert row["peak_tflops"] is None and row["update_peak_share"] is None
        profile = row["profile"]
        assert profile["source"] == "host XLA ops" and profile["total_ms"] > 0
        assert 1 <= len(profile["ops"]) <= 10 and len(profile["kinds"]) >= 1
        folder = traces / f"8envs_8x4_{row['precision']}"
        assert profile["dir"] == str(folder) and list(folder.rglob("*.trace.json.gz"))
    printed = capsys.readouterr().out
    assert "host XLA ops" in printed and "bf16" in printed


def test_precision_and_depth_lists_are_checked():
    assert bench_ppo._precisions("float32,bf16") == ["float32", "bf16"]
    assert bench_ppo._depths("32x24,64x48") == [(32, 24), (64, 48)]
    with pytest.raises(SystemExit):
        bench_ppo.main([*FLAGS, "--precision", "float32,fp8", "--count-only"])
    with pytest.raises(SystemExit):
        bench_ppo.main([*FLAGS, "--profile", "x", "--count-only"])
