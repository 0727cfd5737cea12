"""``python -m legnav_jax.study system``: its cells are the evals it says, a cell done is
not run again, a cell cut short leaves nothing, and the summary tests the seed's claim
from the cells' numbers."""

from __future__ import annotations

import json

import pytest

from legnav_jax import eval as eval_cli
from legnav_jax.study import __main__ as study_main
from legnav_jax.study import cells, system


def _report(success: float, n: int = 10) -> dict:
    ci = list(eval_cli.wilson_interval(success * n, n))  # eval's own, as a cell has
    metric = lambda v: {"mean": v, "ci95": [v - 0.1, v + 0.1]}  # noqa: E731
    return {
        "num_episodes": n,
        "seeds": 1,
        "metrics": {
            "success": {"mean": success, "ci95": ci},
            "spl": metric(success * 0.8),
            "collisions": metric(3.0),
            "fell": metric(0.0),
        },
    }


SUCCESS = {
    ("legged_advised", "none"): 0.9,
    ("legged", "none"): 0.95,
    ("locobot_discrete", "none"): 0.9,
    ("legged_advised", "slippery"): 1.0,
    ("legged", "slippery"): 0.2,
    ("locobot_discrete", "slippery"): 0.9,
}


def _fake_run(calls):
    def run(flags):
        calls.append(flags)
        name = "legged_advised" if "--advisor" in flags else None
        if name is None:
            name = "locobot_discrete" if "discrete" in flags else "legged"
        condition = flags[flags.index("--randomize") + 1]
        return _report(SUCCESS[(name, condition)])

    return run


def test_every_systems_flags_are_evals_flags():
    options = system.StudyOptions(checkpoint="runs/x", num_episodes=4, num_scenes=2, seeds=2)
    for name in system.SYSTEMS:
        flags = system.eval_flags(name, "slippery", options)
        args = eval_cli._parser().parse_args(flags)
        assert args.randomization == "slippery" and args.seeds == 2
        assert (args.num_episodes, args.num_scenes) == (4, 2)
        assert (args.advisor is not None) == (name == "legged_advised")
    glass = eval_cli._parser().parse_args(system.eval_flags("legged", "glass", options))
    assert glass.glass_panes and glass.randomization == "none"
    assert system.eval_flags("learned", "none", system.StudyOptions()) is None
    with pytest.raises(ValueError, match="unknown condition 'ice'"):
        system.eval_flags("legged", "ice", options)
    with pytest.raises(ValueError, match="unknown system 'tank'"):
        system.eval_flags("tank", "none", options)


def test_cells_done_are_not_run_again_and_the_claim_is_tested(tmp_path):
    systems = ["legged_advised", "legged", "learned", "locobot_discrete"]
    calls, logged = [], []

    def study():
        conditions = ["none", "slippery"]
        options = system.StudyOptions()
        system.run_study(tmp_path, systems, conditions, options, logged.append, _fake_run(calls))

    study()
    assert len(calls) == 6  # 'learned' left out: no checkpoint
    assert any("learned__none: left out" in line for line in logged)
    study()
    assert len(calls) == 6  # all done before

    summary = system.write_summary(tmp_path)
    assert len(summary["cells"]) == 6
    claims = {(c["condition"], c["over"]): c for c in summary["claims"]}
    assert set(claims) == {("slippery", "legged"), ("slippery", "locobot_discrete")}  # not flat
    assert claims[("slippery", "legged")]["higher"] and claims[("slippery", "legged")]["separated"]
    discrete = claims[("slippery", "locobot_discrete")]
    assert discrete["higher"] and not discrete["separated"]  # 1.0 vs 0.9 of 10: overlap
    text = (tmp_path / "table.txt").read_text()
    assert "claim (slippery): advised legged 1.000 vs legged 0.200: higher, intervals apart" in text
    assert (tmp_path / "success.png").stat().st_size > 0
    assert json.loads((tmp_path / "summary.json").read_text()) == summary


def test_a_cell_that_fails_leaves_no_file_and_names_are_checked(tmp_path):
    def broken():
        raise RuntimeError("the GPU call ran out of time")

    with pytest.raises(RuntimeError):
        cells.run_cell(tmp_path, "legged__none", broken, lambda _: None)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="must be letters"):
        cells.cell_path(tmp_path, "../escape")


def test_the_command_line_checks_names_before_running(tmp_path, capsys):
    with pytest.raises(SystemExit, match="unknown condition 'ice'"):
        study_main.main(["system", "--out", str(tmp_path), "--conditions", "none,ice"])
    assert list(tmp_path.iterdir()) == []
    study_main.main(["system", "--out", str(tmp_path), "--summary-only"])
    assert "wrote" in capsys.readouterr().out
