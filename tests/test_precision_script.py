"""experiments/gpu/precision.sh keeps to DEADLINE_S and to 8 files, and its summary table.

The commands are replaced by a stand-in "python" that sleeps far longer than allowed,
except for the two small Python calls that the script needs to print its table.
"""

from __future__ import annotations

import json
import os
import sys
import time

import pytest
from repo_scripts import run_bash


@pytest.fixture(scope="module")
def summary(experiment_script):
    return experiment_script("gpu/precision_summary.py")


def test_steps_are_cut_to_the_deadline_and_the_table_is_printed(tmp_path):
    stand_in = tmp_path / "python"
    stand_in.write_text(
        "#!/usr/bin/env bash\n"
        # The device check imports jax, which takes tens of seconds on a loaded CPU.
        'case "$*" in *"import jax"*) echo "jax (stand-in)"; exit 0;; esac\n'
        f'case "$*" in *precision_summary.py*|-c*) exec {sys.executable} "$@";; esac\n'
        "exec sleep 120\n"
    )
    stand_in.chmod(0o755)
    out = tmp_path / "out"
    env = {
        "PATH": "/usr/bin:/bin",
        "HOME": os.environ.get("HOME", "/tmp"),
        "PYTHON": str(stand_in),
        "OUT": str(out),
        "DEADLINE_S": "38",
        "NO_WHEELS": "1",
    }
    t0 = time.monotonic()
    proc = run_bash("experiments/gpu/precision.sh", env=env, timeout=90)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    steps = lines[lines.index("=== steps ===") + 1 :]
    # bench_a gets what is left of 38 s less 15 for the end (its 230 s cut to about 20)
    # and is killed (124); everything after it has no time left and is skipped.
    assert steps[0].startswith("bench_a rc=124 ")
    assert steps[1].startswith("bench_b skipped")
    assert steps[2].startswith("train_float32 skipped") and steps[3].startswith("train_bf16")
    assert "(no bench rows)" in proc.stdout and "float32 (no training logged)" in proc.stdout
    assert wall < 38
    files = sorted(p.name for p in out.iterdir())
    assert files == ["logs.tar.gz", "summary.txt"] and all(p.is_file() for p in out.iterdir())


def test_summary_reads_bench_rows_profiles_and_parity_reports(summary, tmp_path, capsys):
    out, runs = tmp_path / "out", tmp_path / "runs"
    row = {
        "num_envs": 4096,
        "depth": "32x24",
        "train_steps_per_s": 1.5e6,
        "rollout_steps_per_s": 9e6,
        "update_share": 0.8,
        "compile_s": 30.0,
        "step_memory_bytes": 3 * 2**30,
        "device_peak_bytes": 5 * 2**30,
    }
    rows = [
        {**row, "precision": "tf32", "update_tflops_achieved": 20.0, "update_peak_share": 0.04},
        {
            **row,
            "precision": "bf16",
            "update_tflops_achieved": 40.0,
            "update_peak_share": 40 / 989,
            "profile": {
                "source": "device streams",
                "total_ms": 400.0,
                "ops": [],
                "kinds": [{"name": "sm90_gemm_bf16", "share": 0.5, "count": 3, "total_ms": 200}],
            },
        },
    ]
    out.mkdir()
    device = {"device_kind": "NVIDIA H100 80GB HBM3"}
    (out / "bench_ppo_A.json").write_text(json.dumps({"device": device, "rows": rows}))
    (runs / "parity_bf16").mkdir(parents=True)
    log = [{"step": 1000, "time": 1.0}, {"step": 2000, "time": 2.0, "perf/sps": 1e3}]
    (runs / "parity_bf16" / "metrics.jsonl").write_text("\n".join(map(json.dumps, log)))
    metrics = {
        "success": {"mean": 0.5, "ci95": [0.4, 0.6]},
        "spl": {"mean": 0.3, "ci95": [0.2, 0.4]},
    }
    (out / "parity_bf16.json").write_text(json.dumps({"metrics": metrics}))
    summary.main([str(out), str(runs), "float32", "bf16"])
    printed = capsys.readouterr().out
    assert "NVIDIA H100 80GB HBM3" in printed
    assert "1,500,000" in printed and "4.0%" in printed and "5.00" in printed
    assert "profile 4096 envs bf16: 400 ms (device streams): sm90_gemm_bf16 50%" in printed
    assert "float32 (no training logged)" in printed
    assert "2,000" in printed and "0.500 [0.400, 0.600]" in printed
