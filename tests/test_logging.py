"""Run logs: progress lines and metrics.jsonl when an iteration ends no episode, and the
learning curve read back from a terminal log."""

import io
import math

import pytest

from legnav_jax.logging import RunLogger, progress_line, read_jsonl, read_progress_log


def test_iteration_without_finished_episodes_logs_no_false_zero(tmp_path):
    logger = RunLogger(tmp_path, 100, stream=io.StringIO(), tensorboard=False)
    logger.log(1, 10, {"episode/count": 4.0, "episode/success": 0.5, "perf/sps": 5.0})
    logger.log(2, 20, {"episode/count": 0.0, "episode/success": 0.0, "perf/sps": 5.0})
    logger.close()
    first, second = read_jsonl(tmp_path / "metrics.jsonl")
    assert first["episode/success"] == 0.5
    assert second["episode/success"] is None and second["episode/count"] == 0.0
    assert second["perf/sps"] == 5.0


def test_progress_line_shows_a_dash_for_missing_means():
    line = progress_line(20, 100, 5.0, {"episode/success": math.nan, "episode/count": 0.0})
    assert "success     -" in line and "nan" not in line
    line = progress_line(20, 100, 5.0, {"episode/success": 0.25, "episode/count": 3.0})
    assert "success 0.250" in line


def _log_of_a_run(tmp_path, stream):
    """A RunLogger's terminal output for a run of 3 x 1,000-step iterations, the second
    ending no episode, stopped by a time box after the third."""
    logger = RunLogger(tmp_path / "run", 1_000_000, stream=stream, tensorboard=False)
    logger.message(
        "training pointnav robot=spot sim=kinematic noise=none: 10 envs x 100 "
        "steps on 1 cpu device(s), 1000 iterations"
    )
    logger.log(
        1,
        1000,
        {
            "episode/count": 4.0,
            "episode/success": 0.25,
            "episode/spl": 0.125,
            "episode/return": -1.5,
            "perf/sps": 2500.0,
        },
    )
    logger.log(2, 2000, {"episode/count": 0.0, "episode/success": 0.0, "perf/sps": 2600.0})
    logger.log(
        3,
        3000,
        {
            "episode/count": 7.0,
            "episode/success": 0.75,
            "episode/spl": 0.5,
            "episode/return": 12.25,
            "perf/sps": 2700.0,
        },
    )
    logger.message("stopping at iteration 3: the 60 s budget is spent (--resume continues)")
    logger.close()


def test_progress_log_reads_back_the_logged_curve(tmp_path):
    stream = io.StringIO()
    _log_of_a_run(tmp_path, stream)
    (tmp_path / "train.log").write_text(stream.getvalue())
    log = read_progress_log(tmp_path / "train.log")
    assert log["steps_per_iteration"] == 1000 and log["last_iteration"] == 3
    first, empty, third = log["records"]
    assert [r["iteration"] for r in log["records"]] == [1, 2, 3]
    assert [r["step"] for r in log["records"]] == [1000, 2000, 3000]
    assert (first["episode/success"], first["episode/spl"], first["episode/return"]) == (
        0.25,
        0.125,
        -1.5,
    )
    assert first["episode/count"] == 4.0 and first["perf/sps"] == 2500.0
    assert math.isnan(empty["episode/success"]) and math.isnan(empty["episode/spl"])
    assert (third["episode/success"], third["episode/spl"]) == (0.75, 0.5)


def test_progress_log_rounds_printed_steps_to_whole_iterations(tmp_path):
    # 524,288 steps per iteration; iteration 555 prints as 291.0M (290,979,840 steps).
    line = progress_line(
        555 * 524288,
        3_000_000_000,
        1.1e6,
        {
            "episode/success": 0.999,
            "episode/spl": 0.801,
            "episode/return": 16.9,
            "episode/count": 20600.0,
        },
    )
    (tmp_path / "train.log").write_text(
        "training pointnav robot=spot sim=kinematic noise=none: 4096 envs x 128 steps on "
        f"1 gpu device(s), 5723 iterations\n{line}\n"
    )
    (record,) = read_progress_log(tmp_path / "train.log")["records"]
    assert "291.0M" in line and record["iteration"] == 555
    assert record["step"] == 555 * 524288


def test_progress_log_without_a_header_or_progress_lines_is_refused(tmp_path):
    line = progress_line(1000, 10_000, 5.0, {"episode/success": 0.5, "episode/count": 1.0})
    (tmp_path / "headless.log").write_text(line + "\n")
    with pytest.raises(ValueError, match="header"):
        read_progress_log(tmp_path / "headless.log")
    (tmp_path / "empty.log").write_text("Traceback (most recent call last):\n")
    with pytest.raises(ValueError, match="no progress lines"):
        read_progress_log(tmp_path / "empty.log")
