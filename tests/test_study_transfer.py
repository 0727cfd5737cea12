"""``python -m legnav_jax.study transfer``: its cells are the trainings and evals it says,
in an order that evaluates a checkpoint before its run moves on, resumable and cut by a
deadline without losing work; the summary's intervals, gaps and comparisons follow from
the cells' numbers; and a tiny real study runs end to end on the CPU."""

from __future__ import annotations

import json
import re
import shutil
import time

import numpy as np
import pytest

from legnav_jax import eval as eval_cli
from legnav_jax import train
from legnav_jax.study import __main__ as study_main
from legnav_jax.study import cells, transfer

OPTIONS = transfer.TransferOptions(robot="spot", preset="cpu", num_episodes=4, num_scenes=1)

# success by (training simulator, training seed, evaluation simulator, condition)
SUCCESS = {
    ("kinematic", "kinematic", "none"): (0.90, 0.80),
    ("kinematic", "kinematic_navmesh", "none"): (0.85, 0.70),
    ("kinematic", "dynamic_raibert", "none"): (0.70, 0.60),
    ("kinematic", "dynamic_raibert", "slippery"): (0.50, 0.30),
    ("dynamic_raibert", "kinematic", "none"): (0.40, 0.50),
    ("dynamic_raibert", "kinematic_navmesh", "none"): (0.35, 0.45),
    ("dynamic_raibert", "dynamic_raibert", "none"): (0.60, 0.50),
    ("dynamic_raibert", "dynamic_raibert", "slippery"): (0.20, 0.30),
}


def _flag(flags, name):
    return flags[flags.index(name) + 1]


def _sim_of(flags):
    """The evaluation simulator that an eval's flags name."""
    if _flag(flags, "--sim") == "kinematic":
        if "--noise" not in flags:
            return "kinematic_as_trained"
        return "kinematic" if _flag(flags, "--footprint-shape") == "box" else "kinematic_navmesh"
    return f"dynamic_{_flag(flags, '--controller')}" + (
        "_fine" if _flag(flags, "--physics") == "mjx_fine" else ""
    )


class Fake:
    """Training and evaluation stand-ins that record their calls."""

    def __init__(self, steps_per_iteration=100, seconds_per_iteration=1.0):
        self.calls = []
        self.spi = steps_per_iteration
        self.sec = seconds_per_iteration
        self.progress = {}  # run dir -> iterations trained
        self.digests = {}  # run dir name -> the policy digest its training reports

    def train(self, flags, run, total_steps, max_seconds):
        self.calls.append(("train", str(run), total_steps, max_seconds))
        done = self.progress.get(str(run), 0)
        target = done + 10 if total_steps is None else -(-total_steps // self.spi)
        if max_seconds is not None:
            target = min(target, done + int(max_seconds // self.sec))
        self.progress[str(run)] = target
        (run / "checkpoints" / str(target)).mkdir(parents=True, exist_ok=True)
        report = {
            "flags": flags,
            "iteration": target,
            "steps": target * self.spi,
            "training_seconds": target * self.sec,
            "segment_wall_seconds": (target - done) * self.sec,
        }
        if run.name in self.digests:
            report["policy_digest"] = self.digests[run.name]
        return report

    def eval(self, flags):
        self.calls.append(("eval", _flag(flags, "--checkpoint"), flags))
        run = _flag(flags, "--checkpoint")
        sim, seed, _ = re.match(r"^(.+)_s(\d+)_(\w+)$", run.split("/")[-1]).groups()
        seed = int(seed)
        success = SUCCESS[(sim, _sim_of(flags), _flag(flags, "--randomize"))][seed]
        metric = {"mean": success, "ci95": [success, success]}
        return {
            "num_episodes": 4,
            "seeds": 1,
            "metrics": {"success": metric, "spl": metric, "fell": metric, "collisions": metric},
            "study": {"seconds": 2.0},
        }


def _study(out, fake, **kw):
    args = dict(
        train_sims=["kinematic", "dynamic_raibert"],
        eval_sims=["kinematic", "kinematic_navmesh", "dynamic_raibert"],
        conditions=["none", "slippery"],
        seeds=[0, 1],
        budgets=[500, 1000],
        minutes=None,
        options=OPTIONS,
        log=lambda _: None,
        train_fn=fake.train,
        eval_fn=fake.eval,
    )
    args.update(kw)
    return transfer.run_study(out, **args)


def test_flags_are_trains_and_evals_and_name_every_simulator_setting(tmp_path):
    for sim in transfer.TRAIN_SIMS:
        flags = transfer.train_flags(sim, 2, dataclasses_replace(fitted="m.json", rma="w"))
        config = train.config_from_args(train._parser().parse_args(flags))
        assert config.seed == 2 and config.robot == "spot"
        assert config.sim == ("kinematic" if sim.startswith("kinematic") else "dynamic")
    sized = dataclasses_replace(rma="w")
    sized = type(sized)(**{**vars(sized), "dynamic_train_args": ("--rollout-length", "16")})
    for sim, length in (("kinematic", 32), ("dynamic_mpc", 16)):  # the CPU preset's 32
        flags = transfer.train_flags(sim, 0, sized)
        assert train.config_from_args(train._parser().parse_args(flags)).ppo.rollout_length == (
            length
        )
    assert transfer.train_flags("kinematic_fitted", 0, OPTIONS) is None
    assert transfer.train_flags("dynamic_rma", 0, OPTIONS) is None
    for sim in transfer.EVAL_SIMS:
        flags = transfer.eval_flags(tmp_path, 7, sim, "none", dataclasses_replace(rma="w"))
        args = eval_cli._parser().parse_args(flags)
        assert (args.iteration, args.num_episodes, args.randomization) == (7, 4, "none")
        # Every setting that picks a simulator is given, so none leaks from training.
        if sim.startswith("kinematic"):
            assert None not in (args.collision_response, args.footprint_shape)
            assert (args.noise is None) == (sim == "kinematic_as_trained")
        else:
            assert None not in (args.controller, args.physics)
        assert _sim_of(flags) == sim
    with pytest.raises(ValueError, match="unknown evaluation simulator 'habitat'"):
        transfer.eval_flags(tmp_path, 1, "habitat", "none", OPTIONS)
    with pytest.raises(ValueError, match="unknown condition 'icy'"):
        transfer.eval_flags(tmp_path, 1, "kinematic", "icy", OPTIONS)
    assert transfer.conditions_of("kinematic", ["none", "rough"]) == ["none"]
    assert transfer.conditions_of("dynamic_mpc", ["none", "rough"]) == ["none", "rough"]


def dataclasses_replace(fitted="", rma=""):
    import dataclasses

    return dataclasses.replace(OPTIONS, fitted_model=fitted, rma_weights=rma)


def test_budgets_parse_and_label():
    assert transfer.parse_budget("12M") == 12_000_000
    assert transfer.parse_budget("2.5M") == 2_500_000 and transfer.parse_budget("500k") == 500_000
    assert transfer.budget_label(12_000_000) == "12M" and transfer.budget_label(2_500_000) == "2.5M"
    assert transfer.budget_label(1234) == "1234"
    for bad in ("", "-3M", "12X", "0"):
        with pytest.raises(ValueError, match="positive step count"):
            transfer.parse_budget(bad)


def test_each_budget_is_trained_then_evaluated_and_a_second_call_runs_nothing(tmp_path):
    fake = Fake()
    ran = _study(tmp_path, fake)
    # 2 seeds x 2 sims x 2 budgets trainings; per training 2 kinematic + 2 dynamic evals.
    assert ran == 8 + 8 * 4
    kinds = [c[0] for c in fake.calls]
    assert kinds[:5] == ["train", "eval", "eval", "eval", "eval"]
    # The 1000-step segment resumes the 500-step run (one run dir per policy).
    trains = [c for c in fake.calls if c[0] == "train"]
    assert trains[0][1] == trains[1][1] and (trains[0][2], trains[1][2]) == (500, 1000)
    # Every eval reads the checkpoint its training cell reached.
    first_eval = fake.calls[1][2]
    assert _flag(first_eval, "--iteration") == "5"
    assert (
        json.loads(cells.cell_path(tmp_path, "train__kinematic__s0__1k").read_text())["iteration"]
        == 10
    )
    again = Fake()
    assert _study(tmp_path, again) == 0 and again.calls == []


def test_a_policy_whose_checkpoint_did_not_travel_is_trained_again_for_its_pending_evals(
    tmp_path,
):
    def deterministic():
        fake = Fake()
        fake.digests = {f"{sim}_s0_steps": sim for sim in ("kinematic", "dynamic_raibert")}
        return fake

    _study(tmp_path, deterministic(), budgets=[500], seeds=[0])
    shutil.rmtree(tmp_path / "runs")  # only the cells came back from the last GPU call
    assert _study(tmp_path, deterministic(), budgets=[500], seeds=[0]) == 0  # nothing pending
    cells.cell_path(tmp_path, "eval__dynamic_raibert__s0__500__kinematic__none").unlink()
    fake = deterministic()  # trains the same policy again: the done evaluations stand
    assert _study(tmp_path, fake, budgets=[500], seeds=[0]) == 2  # the training and the eval
    assert [c[0] for c in fake.calls] == ["train", "eval"]
    assert fake.calls[0][1].endswith("dynamic_raibert_s0_steps")


def test_deadline_stops_between_cells_and_the_next_call_goes_on(tmp_path):
    fake = Fake()
    assert _study(tmp_path, fake, deadline=time.monotonic() - 1.0) == 0 and not fake.calls
    # A training segment cut by the deadline leaves no cell; the next call resumes it.
    fake = Fake(seconds_per_iteration=100.0)
    assert _study(tmp_path, fake, deadline=time.monotonic() + 250.0) == 0
    assert fake.calls[0][3] is not None and fake.calls[0][3] <= 250.0
    assert not list(tmp_path.glob("train__*.json"))
    fake.sec = 1.0
    assert _study(tmp_path, fake) == 40


def test_equal_wall_clock_trains_each_policy_for_the_minutes_spent_once(tmp_path):
    fake = Fake(seconds_per_iteration=6.0)
    _study(tmp_path, fake, budgets=[], minutes=1.0, seeds=[0])
    trains = [c for c in fake.calls if c[0] == "train"]
    assert [t[2:] for t in trains] == [(None, 60.0), (None, 60.0)]
    report = json.loads(cells.cell_path(tmp_path, "train__kinematic__s0__wall1min").read_text())
    assert report["training_seconds"] == 60.0


def test_summary_intervals_gaps_and_comparisons_follow_from_the_cells(tmp_path):
    _study(tmp_path, Fake(), budgets=[1000])
    summary = transfer.write_summary(tmp_path, "spot")
    cell = next(
        r
        for r in summary["matrix"]
        if (r["train"], r["eval"], r["condition"]) == ("kinematic", "kinematic", "none")
    )
    values = [0.9, 0.8]
    half = 12.706 * np.std(values, ddof=1) / np.sqrt(2)  # t(0.975, 1 df)
    assert cell["success"]["mean"] == pytest.approx(0.85)
    # the t interval reaches past a success rate of 1 and is clipped there
    assert 0.85 + half > 1.0
    assert cell["success"]["ci95"] == pytest.approx([0.85 - half, 1.0], rel=1e-4)
    gaps = {(g["train"], g["other"]): g["gap"]["mean"] for g in summary["overfitting_gap"]}
    assert gaps[("kinematic", "kinematic_navmesh")] == pytest.approx(0.075)  # (0.05 + 0.10) / 2
    assert ("dynamic_raibert", "dynamic_raibert_fine") not in gaps  # not evaluated there
    kd = {
        (g["condition"], g["train"]): g["gap"]["mean"] for g in summary["kinematic_to_dynamic_gap"]
    }
    assert kd[("none", "kinematic")] == pytest.approx(0.2)
    assert kd[("slippery", "kinematic")] == pytest.approx(0.45)
    vs = {c["condition"]: c["difference"] for c in summary["kinematic_vs_dynamic_trained"]}
    assert vs["none"] == pytest.approx(0.65 - 0.55) and vs["slippery"] == pytest.approx(0.15)
    assert summary["paper"]["table3_gap_points"]["12M"] == 14.0
    # 4 training segments of 10 s and 16 evals of 2 s.
    assert summary["device_hours"] == pytest.approx((4 * 10 + 16 * 2) / 3600)
    text = (tmp_path / "table.txt").read_text()
    assert "kinematic -> dynamic gap" in text and "(paper, dynamic" not in text
    assert (tmp_path / "heatmap_1k_none.png").stat().st_size > 0
    assert (tmp_path / "heatmap_1k_slippery.png").stat().st_size > 0
    assert (tmp_path / "gaps.png").stat().st_size > 0


def test_kinematic_to_dynamic_gap_of_a_noisy_policy_is_measured_from_its_own_noise():
    def row(train, seed, ev, success):
        return dict(train=train, seed=seed, budget="1k", eval=ev, condition="none",
                    episodes=4, seconds=1.0, success=success, spl=0.5, fell=0.0,
                    collisions=1.0)  # fmt: skip

    evals = [
        row("kinematic_coupled", 0, "kinematic", 0.9),
        row("kinematic_coupled", 0, "dynamic_raibert", 0.6),
        row("kinematic", 0, "kinematic", 0.8),
        row("kinematic", 0, "dynamic_raibert", 0.7),
    ]
    gaps = {
        g["train"]: g for g in transfer.summarize([], evals, "spot")["kinematic_to_dynamic_gap"]
    }
    assert gaps["kinematic_coupled"]["baseline"] == "kinematic"  # no as-trained cell: fallback
    assert gaps["kinematic_coupled"]["gap"]["mean"] == pytest.approx(0.3)
    evals.append(row("kinematic_coupled", 0, "kinematic_as_trained", 0.7))
    gaps = {
        g["train"]: g for g in transfer.summarize([], evals, "spot")["kinematic_to_dynamic_gap"]
    }
    assert gaps["kinematic_coupled"]["baseline"] == "kinematic_as_trained"
    assert gaps["kinematic_coupled"]["gap"]["mean"] == pytest.approx(0.1)
    assert gaps["kinematic"]["gap"]["mean"] == pytest.approx(0.1)
    # A second seed evaluated noise-free and in MJX but not yet as trained: the as-trained
    # baseline would pair one seed, the noise-free one pairs both, so the gap keeps both.
    evals += [
        row("kinematic_coupled", 1, "kinematic", 0.8),
        row("kinematic_coupled", 1, "dynamic_raibert", 0.4),
    ]
    gaps = {
        g["train"]: g for g in transfer.summarize([], evals, "spot")["kinematic_to_dynamic_gap"]
    }
    assert gaps["kinematic_coupled"]["baseline"] == "kinematic"
    assert gaps["kinematic_coupled"]["gap"]["mean"] == pytest.approx((0.3 + 0.4) / 2)
    evals.append(row("kinematic_coupled", 1, "kinematic_as_trained", 0.6))
    gaps = {
        g["train"]: g for g in transfer.summarize([], evals, "spot")["kinematic_to_dynamic_gap"]
    }
    assert gaps["kinematic_coupled"]["baseline"] == "kinematic_as_trained"  # tie: preferred
    assert gaps["kinematic_coupled"]["gap"]["mean"] == pytest.approx((0.1 + 0.2) / 2)


def test_a_policy_trained_again_keeps_its_evaluations_only_if_it_is_the_same(tmp_path):
    """A call without the checkpoints trains each policy with a pending evaluation again;
    its done evaluations stand when the digests agree, else move to superseded/ and run
    again, and so they do when the first training recorded no digest."""
    fake = Fake()
    kw = dict(train_sims=["kinematic"], seeds=[0, 1], budgets=[500])
    fake.digests = {"kinematic_s0_steps": "a" * 64}  # seed 1: a training without a digest
    _study(tmp_path, fake, **kw)
    first = tmp_path / "eval__kinematic__s0__500__kinematic__none.json"
    assert json.loads(first.read_text())["policy_digest"] == "a" * 64
    s1 = sorted(p.name for p in tmp_path.glob("eval__kinematic__s1__*.json"))
    assert len(s1) == 4 and "policy_digest" not in json.loads((tmp_path / s1[0]).read_text())

    def next_call(digests, dropped):
        """A call after the checkpoints were lost and the cells ``dropped`` deleted."""
        for run in (tmp_path / "runs").iterdir():
            shutil.rmtree(run / "checkpoints", ignore_errors=True)
        for name in dropped:
            (tmp_path / name).unlink()
        fake.calls.clear()
        fake.digests = digests
        lines = []
        _study(tmp_path, fake, **{**kw, "log": lines.append})
        return [c[2] for c in fake.calls if c[0] == "eval"], lines

    nav0 = "eval__kinematic__s0__500__kinematic_navmesh__none.json"
    nav1 = "eval__kinematic__s1__500__kinematic_navmesh__none.json"
    digests = {"kinematic_s0_steps": "a" * 64, "kinematic_s1_steps": "b" * 64}
    evals, lines = next_call(digests, [nav0, nav1])
    # Seed 0 is the same policy: only its dropped cell runs. Seed 1's first training had
    # no digest: its three done cells move aside and all four run again.
    assert [_sim_of(f) for f in evals if "_s0_" in _flag(f, "--checkpoint")] == [
        "kinematic_navmesh"
    ]
    assert len([f for f in evals if "_s1_" in _flag(f, "--checkpoint")]) == 4
    assert any("same policy" in line for line in lines)
    assert any("kinematic__s1__500: trained again to another policy" in line for line in lines)
    superseded = tmp_path / "superseded"
    assert len(list(superseded.glob("eval__kinematic__s1__*.json"))) == 3
    assert json.loads(first.read_text())["policy_digest"] == "a" * 64
    for name in s1:
        assert json.loads((tmp_path / name).read_text())["policy_digest"] == "b" * 64
    assert (
        json.loads((tmp_path / "train__kinematic__s1__500.json").read_text())["policy_digest"]
        == "b" * 64
    )
    # Seed 0 trains to another policy now: its cells go, the earlier copies are kept.
    evals, lines = next_call({**digests, "kinematic_s0_steps": "c" * 64}, [nav0])
    assert len(evals) == 4 and all("_s0_" in _flag(f, "--checkpoint") for f in evals)
    assert any(f"digest {'a' * 12} -> {'c' * 12}" in line for line in lines)
    assert len(list(superseded.glob("eval__kinematic__s0__*.json"))) == 3
    assert json.loads(first.read_text())["policy_digest"] == "c" * 64
    # A cell superseded twice keeps both earlier reports.
    next_call({**digests, "kinematic_s0_steps": "d" * 64}, [nav0])
    kept = sorted(p.name for p in superseded.glob("eval__kinematic__s0__500__kinematic__none*"))
    assert kept == ["eval__kinematic__s0__500__kinematic__none.1.json",
                    "eval__kinematic__s0__500__kinematic__none.json"]  # fmt: skip


def test_command_line_refuses_bad_input_before_running(tmp_path):
    base = ["transfer", "--out", str(tmp_path)]
    for extra, message in [
        (["--train", "habitat"], "unknown training simulator 'habitat'"),
        (["--eval", "igibson"], "unknown evaluation simulator 'igibson'"),
        (["--conditions", "icy"], "unknown condition 'icy'"),
        (["--budgets", ""], "give --budgets"),
        (["--budgets", "12Q"], "positive step count"),
        (["--fitted-model", str(tmp_path / "none.json")], "does not exist"),
        (["--train-seeds", "0"], "--train-seeds must be >= 1"),
    ]:
        with pytest.raises(SystemExit, match=message):
            study_main.main([*base, *extra])
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_a_tiny_real_study_trains_evaluates_and_summarizes(tmp_path, capsys):
    """Two kinematic implementations, two seeds, one budget; then a second call that
    finds every cell done and only rebuilds the summary."""
    argv = [
        "transfer",
        "--out",
        str(tmp_path),
        "--train",
        "kinematic,kinematic_navmesh",
        "--eval",
        "kinematic,kinematic_navmesh",
        "--conditions",
        "none",
        "--train-seeds",
        "2",
        "--budgets",
        "64",
        "--preset",
        "cpu",
        "--train-args",
        # 4 x 8 steps an iteration, one gradient step each: the budget is two iterations.
        "--num-envs 4 --rollout-length 8 --num-epochs 1 --num-minibatches 1 --core-size 16 "
        "--num-scenes 1",
        "--num-episodes",
        "2",
        "--num-scenes",
        "1",
    ]
    study_main.main(argv)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["matrix"]) == 4 and all(r["success"]["n"] == 2 for r in summary["matrix"])
    for r in summary["matrix"]:
        assert 0.0 <= r["success"]["mean"] <= 1.0 and r["episodes"] == 4
    train_cell = json.loads((tmp_path / "train__kinematic_navmesh__s1__64.json").read_text())
    assert train_cell["config"]["footprint_shape"] == "disc" and train_cell["steps"] == 64
    report = json.loads(
        (tmp_path / "eval__kinematic_navmesh__s1__64__kinematic__none.json").read_text()
    )
    assert report["trained_in"]["footprint_shape"] == "disc"
    assert report["evaluated_in"]["footprint_shape"] == "box"
    assert report["iteration"] == 2
    capsys.readouterr()
    study_main.main(argv)
    out = capsys.readouterr().out
    assert ": training" not in out and ": running" not in out and "done before" in out


def test_seed_interval_is_clipped_only_to_the_bounds_given():
    free = transfer.seed_interval([0.02, 0.1, 0.0])
    assert free["ci95"][0] < 0.0
    clipped = transfer.seed_interval([0.02, 0.1, 0.0], bounds=eval_cli.METRIC_BOUNDS["fell"])
    assert clipped["ci95"] == pytest.approx([0.0, free["ci95"][1]])
    assert clipped["mean"] == free["mean"]
    counts = transfer.seed_interval([3.0, 9.0], bounds=eval_cli.METRIC_BOUNDS["collisions"])
    assert counts["ci95"][0] == 0.0 and counts["ci95"][1] > 9.0  # no upper bound
