"""Run logs: progress lines and metrics.jsonl when an iteration ends no episode."""

import io
import math

from legnav_jax.logging import RunLogger, progress_line, read_jsonl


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
