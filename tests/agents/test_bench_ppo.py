"""``python -m legnav_jax.bench ppo`` on the toy env at the tests' micro size."""

from __future__ import annotations

import json

import pytest

from legnav_jax.bench import ppo as bench_ppo

# The tests' MICRO config (see conftest), so the compiled train step is shared.
FLAGS = ["--env", "toy", "--num-envs", "8", "--rollout-length", "8", "--num-epochs", "2",
         "--core-size", "16", "--iterations", "1"]


@pytest.mark.slow
def test_bench_ppo_reports_throughput_and_the_gradient_step_breakdown(tmp_path, capsys):
    out = tmp_path / "ppo.json"
    bench_ppo.main([*FLAGS, "--breakdown", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["env"] == "toy" and row["num_envs"] == 8 and row["update_unroll"] is True
    assert row["train_steps_per_s"] > 0 and row["rollout_steps_per_s"] > row["train_steps_per_s"]
    assert 0.0 <= row["update_share"] <= 1.0
    assert row["grad_steps_per_iteration"] == 2 * 2  # epochs x minibatches
    assert row["minibatch_sequences"] == 4 and row["sequence_length"] == 8
    for part in ("grad_step_ms", "encoder_ms", "recurrence_ms"):
        assert row[part] > 0, part
    assert "gradient step" in capsys.readouterr().out
