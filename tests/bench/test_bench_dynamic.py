"""bench dynamic: a short move, its timing fields, and a profiled run's summary."""

from __future__ import annotations

import json

import pytest

from legnav_jax.bench import dynamic as bench_dynamic


@pytest.mark.slow
def test_a_profiled_row_counts_kernels_a_physics_step_and_records_the_flags(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    out = tmp_path / "bench.json"
    bench_dynamic.main(
        ["--robots", "a1", "--batch-sizes", "1", "--nav-steps", "1", "--nav-dt", "0.008"]
        + ["--repeats", "1", "--profile", str(tmp_path / "traces"), "--out", str(out)]
    )
    result = json.loads(out.read_text())
    assert result["device"]["xla_flags"] == "--xla_cpu_enable_fast_math=false"
    (row,) = result["results"]
    # 0.008 s of the project's A1: 2 controller ticks of 0.004 s, one physics step each.
    assert row["nav_dt"] == 0.008 and row["physics_steps_per_nav_step"] == 2
    assert row["walked_s"] == 0.0 and row["start_speed"] < 0.02  # timed from standing
    # run_s is rounded to 0.1 ms, so the step time agrees within half of that.
    assert row["ms_per_physics_step"] == pytest.approx(1e3 * row["run_s"] / 2, abs=0.05)
    profile = row["profile"]
    assert profile["kernels_per_physics_step"] == profile["count"] / 2 > 100
    assert 0 < profile["total_ms"] <= profile["wall_ms"] * 1.05  # host ops: one thread
    assert profile["busy_share"] == pytest.approx(profile["total_ms"] / profile["wall_ms"])
    assert (tmp_path / "traces" / "a1_1_auto").is_dir()
    assert "kernels a physics step" in capsys.readouterr().out


@pytest.mark.slow
def test_walk_first_times_robots_that_are_already_walking(tmp_path):
    """(The profiled test above times robots from standing: start_speed 0 there.)"""
    out = tmp_path / "bench.json"
    base = ["--robots", "a1", "--batch-sizes", "2", "--nav-steps", "1", "--nav-dt", "0.2"]
    bench_dynamic.main([*base, "--repeats", "1", "--walk-first", "2", "--out", str(out)])
    (walked,) = json.loads(out.read_text())["results"]
    assert walked["walked_s"] == pytest.approx(0.4)
    assert walked["start_speed"] > 0.02  # m/s
    assert walked["compile_s"] > walked["run_s"]  # the first walk compiled, not a timed run


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--repeats", "0"], "--repeats must be positive"),
        (["--walk-first", "-1"], "--walk-first must be >= 0"),
        (["--nav-dt", "0"], "--nav-dt must be positive"),
    ],
)
def test_bad_timing_arguments_are_refused_before_building_anything(flags, message):
    with pytest.raises(SystemExit, match=message):
        bench_dynamic.main(["--robots", "a1"] + flags)


def test_a_profile_path_that_is_a_file_is_refused(tmp_path):
    taken = tmp_path / "trace"
    taken.write_text("")
    with pytest.raises(SystemExit, match="a file is there; name a folder"):
        bench_dynamic.main(["--robots", "a1", "--profile", str(taken)])
