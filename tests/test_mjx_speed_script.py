"""experiments/gpu/mjx_speed.sh keeps to DEADLINE_S, its cases' XLA flags, and its table.

The bench commands are replaced by a stand-in "python" that records its environment's
XLA_FLAGS and arguments, then writes a bench result or sleeps past the deadline.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pytest
from repo_scripts import run_bash


@pytest.fixture(scope="module")
def summary(experiment_script):
    return experiment_script("gpu/mjx_speed_summary.py")


def _row(batch: int, ms: float, linesearch: str = "early_exit", **extra) -> dict:
    return {
        "batch_size": batch,
        "linesearch": linesearch,
        "physics_dt": 0.002,
        "init_compile_s": 20.0,
        "compile_s": 40.0,
        "ms_per_physics_step": ms,
        **extra,
    }


def _run(tmp_path: Path, cases: str, deadline: int, sleeping: str) -> tuple[str, Path, list]:
    """Runs the script with a stand-in python that records its XLA_FLAGS and arguments,
    then sleeps 120 s when an argument is ``sleeping`` or else writes a one-row result
    (batch / 10 ms a physics step) to --out."""
    calls = tmp_path / "calls.jsonl"
    bench = tmp_path / "bench_stand_in.py"
    bench.write_text(
        "import json, os, sys, time\n"
        "a = sys.argv[1:]\n"
        "flags = os.environ.get('XLA_FLAGS', '')\n"
        f"open({str(calls)!r}, 'a').write(json.dumps([flags, a]) + '\\n')\n"
        f"if {sleeping!r} in a:\n"
        "    time.sleep(120)\n"
        "b = int(a[a.index('--batch-sizes') + 1])\n"
        "row = dict(batch_size=b, linesearch=a[a.index('--linesearch') + 1], physics_dt=0.002,\n"
        "           init_compile_s=1.0, compile_s=2.0, ms_per_physics_step=b / 10)\n"
        "device = dict(device_kind='stand-in', xla_flags=flags)\n"
        "json.dump(dict(device=device, results=[row]), open(a[a.index('--out') + 1], 'w'))\n"
    )
    stand_in = tmp_path / "python"
    stand_in.write_text(
        "#!/usr/bin/env bash\n"
        f'case "$*" in *mjx_speed_summary.py*) exec {sys.executable} "$@";; esac\n'
        f'shift 2; exec {sys.executable} {bench} "$@"\n'  # drops "-m legnav_jax.bench"
    )
    stand_in.chmod(0o755)
    out = tmp_path / "out"
    env = {
        "PATH": "/usr/bin:/bin",
        "HOME": os.environ.get("HOME", "/tmp"),
        "PYTHON": str(stand_in),
        "OUT": str(out),
        "DEADLINE_S": str(deadline),
        "NO_WHEELS": "1",
        "CASES": cases,
    }
    t0 = time.monotonic()
    proc = run_bash("experiments/gpu/mjx_speed.sh", env=env, timeout=90)
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - t0 < deadline
    recorded = (
        [json.loads(line) for line in calls.read_text().splitlines()] if calls.exists() else []
    )
    return proc.stdout, out, recorded


def test_cases_get_their_flags_and_a_slow_case_is_cut_to_the_deadline(tmp_path):
    cases = "early_exit:1320:none early_exit:1320:graphs scan:40:none:profile early_exit:220:none"
    stdout, out, calls = _run(tmp_path, cases, deadline=40, sleeping="--profile")
    flags = [c[0] for c in calls]
    assert flags == ["", "--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL", ""]
    first, second, profiled = (c[1] for c in calls)
    assert first[first.index("--nav-dt") + 1] == "0.2" and "--profile" not in first
    assert profiled[profiled.index("--nav-dt") + 1] == "0.02"
    assert profiled[profiled.index("--linesearch") + 1] == "scan"
    # Every case, the profiled one too, times robots that walked 5 moves first.
    assert all(c[1][c[1].index("--walk-first") + 1] == "5" for c in calls)
    steps = stdout.splitlines()[stdout.splitlines().index("=== steps ===") + 1 :]
    # The profiled case sleeps past what is left of 40 s less 15 and is killed (124);
    # the last case then has no time left.
    assert steps[0].startswith("case_1 rc=0") and steps[1].startswith("case_2 rc=0")
    assert steps[2].startswith("case_3 rc=124") and steps[3].startswith("case_4 skipped")
    assert "   3 (missing: skipped or killed)" in stdout
    # 1320 robots at 132 ms a physics step of 0.002 s: 326 s of moves take 6 h.
    assert "132.00   0.015    5.98" in stdout
    assert sorted(p.name for p in out.iterdir()) == [
        "logs.tar.gz",
        "speed_1.json",
        "speed_2.json",
        "summary.txt",
    ]


def test_an_unknown_flag_set_and_too_many_cases_are_refused(tmp_path):
    proc = run_bash(
        "experiments/gpu/mjx_speed.sh",
        env={"PATH": "/usr/bin:/bin", "OUT": str(tmp_path), "NO_WHEELS": "1", "PYTHON": "false"}
        | {"CASES": "early_exit:8:fast"},
        timeout=30,
    )
    assert proc.returncode == 2 and "FLAGS must be none or graphs" in proc.stderr
    proc = run_bash(
        "experiments/gpu/mjx_speed.sh",
        env={"PATH": "/usr/bin:/bin", "OUT": str(tmp_path), "NO_WHEELS": "1"}
        | {"CASES": " ".join(["scan:8:none"] * 7)},
        timeout=30,
    )
    assert proc.returncode == 2 and "at most 6" in proc.stderr


def test_summary_rows_hours_and_the_profiled_kernels(summary, tmp_path):
    profile = {
        "busy_share": 0.12,
        "kernels_per_physics_step": 31000.0,
        "kinds": [
            {"name": "loop_fusion", "share": 0.4},
            {"name": "input_reduce_fusion", "share": 0.2},
        ],
    }
    device = {"device_kind": "NVIDIA H200", "xla_flags": ""}
    (tmp_path / "speed_1.json").write_text(
        json.dumps({"device": device, "results": [_row(1320, 62.0)]})
    )
    graphs = {**device, "xla_flags": "--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"}
    (tmp_path / "speed_2.json").write_text(
        json.dumps({"device": graphs, "results": [_row(1320, 20.0)]})
    )
    (tmp_path / "speed_4.json").write_text(
        json.dumps({"device": device, "results": [_row(1320, 60.0, profile=profile)]})
    )
    printed = summary.lines(summary.load_cases(tmp_path), eval_steps=326)
    assert printed[0].startswith("NVIDIA H200")
    # 62 ms a step of 2 ms: 0.032 navigation steps/s; 326 of them 2.81 h.
    assert printed[2].split() == [
        "1",
        "early_exit",
        "1320",
        "none",
        "60",
        "62.00",
        "0.032",
        "2.81",
        "-",
        "-",
    ]
    assert printed[3].split()[3] == "graphs" and printed[3].split()[7] == "0.91"
    assert printed[4] == "   3 (missing: skipped or killed)"
    assert printed[5].split()[-2:] == ["12%", "31000"]
    assert printed[6] == "case 4 kernels: loop_fusion 40%, input_reduce_fusion 20%"
