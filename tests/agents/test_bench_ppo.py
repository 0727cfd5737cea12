"""``python -m legnav_jax.bench ppo`` on the toy env at the tests' micro size."""

from __future__ import annotations

import dataclasses
import json

import pytest

from legnav_jax import train
from legnav_jax.bench import ppo as bench_ppo

# The tests' MICRO config (see conftest), so the compiled train step is shared.
FLAGS = ["--env", "toy", "--num-envs", "8", "--rollout-length", "8", "--num-epochs", "2",
         "--core-size", "16", "--iterations", "1"]


@pytest.mark.slow
def test_bench_ppo_reports_throughput_the_gradient_step_breakdown_and_flops(tmp_path, capsys):
    out = tmp_path / "ppo.json"
    bench_ppo.main([*FLAGS, "--breakdown", "--flops", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["env"] == "toy" and row["num_envs"] == 8 and row["update_unroll"] is True
    assert row["train_steps_per_s"] > 0 and row["rollout_steps_per_s"] > row["train_steps_per_s"]
    assert 0.0 <= row["update_share"] <= 1.0
    assert row["grad_steps_per_iteration"] == 2 * 2  # epochs x minibatches
    assert row["minibatch_sequences"] == 4 and row["sequence_length"] == 8
    for part in ("grad_step_ms", "encoder_ms", "recurrence_ms"):
        assert row[part] > 0, part
    # TFLOP/s achieved: the count over the measured time.
    assert row["grad_step_tflops_achieved"] == pytest.approx(
        row["grad_step_gflop"] / row["grad_step_ms"])
    assert row["update_tflops_achieved"] > 0
    assert "gradient step" in capsys.readouterr().out


def _count(config, env):
    return bench_ppo.count_flops(train.TrainConfig(env="toy", ppo=config), *env)


def test_flop_count_of_the_looped_lstm_equals_the_unrolled_one(micro_config, toy_env):
    """XLA counts a loop body once; the count extrapolated from two unrolls is exact."""
    looped = _count(micro_config, toy_env)
    unrolled = _count(dataclasses.replace(micro_config, sequence_unroll=8), toy_env)
    assert looped["grad_step_gflop"] == pytest.approx(unrolled["grad_step_gflop"], rel=1e-3)
    # Twice the epochs, twice the update; the same gradient step and the same policy.
    twice = _count(dataclasses.replace(micro_config, num_epochs=4), toy_env)
    assert twice["update_tflop"] == pytest.approx(2 * looped["update_tflop"], rel=1e-6)
    assert twice["policy_mflop_per_env_step"] == looped["policy_mflop_per_env_step"]
    # Shorter training sequences do not change the work (the LSTM runs the same steps).
    halves = _count(dataclasses.replace(micro_config, sequence_length=4), toy_env)
    assert halves["update_tflop"] == pytest.approx(looped["update_tflop"], rel=1e-2)


def test_count_only_runs_nothing_and_writes_the_counts(tmp_path):
    out = tmp_path / "flops.json"
    bench_ppo.main([*FLAGS, "--count-only", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["update_tflop"] > 0 and row["policy_mflop_per_env_step"] > 0
    assert "train_steps_per_s" not in row and "compile_s" not in row
