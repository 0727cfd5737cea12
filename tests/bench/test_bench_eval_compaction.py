"""bench eval_compaction: one evaluation three ways, timed, with the same results."""

from __future__ import annotations

import json

import pytest

from legnav_jax.bench import eval_compaction


@pytest.mark.slow
def test_the_three_ways_report_the_same_means_and_are_timed(tmp_path):
    out = tmp_path / "bench.json"
    flags = ["--planner", "oracle", "--robot", "a1", "--num-scenes", "1", "--seeds", "1"]
    eval_compaction.main(
        ["--compacts", "2", "--chunk-steps", "4", "--out", str(out), "--", *flags]
        + ["--num-episodes", "10"]
    )
    result = json.loads(out.read_text())
    assert [r["way"] for r in result["rows"]] == ["one_program", "pieces", "compact_2"]
    assert result["num_episodes"] == 10 and result["eval_flags"][:2] == ["--planner", "oracle"]
    first = result["rows"][0]
    assert first["speedup"] == 1.0 and first["largest_mean_difference"] == 0.0
    for row in result["rows"]:
        assert row["seconds"] > 0 and row["largest_mean_difference"] == 0.0
        assert row["speedup"] == pytest.approx(first["seconds"] / row["seconds"])
        assert row["success"] == first["success"] > 0
    with pytest.raises(SystemExit, match="leave out --compact"):
        eval_compaction.main(["--", *flags, "--compact", "4"])
    with pytest.raises(SystemExit, match="flags after --"):
        eval_compaction.main(["--compacts", "2"])
