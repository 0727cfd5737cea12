"""The train and eval command lines, end to end on the toy env at a tiny size."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import os
import re
import subprocess
import sys

import jax
import pytest

from legnav_jax import eval as eval_cli
from legnav_jax import train
from legnav_jax.agents import checkpoint, networks
from legnav_jax.bench import ppo as bench_ppo
from legnav_jax.logging import read_jsonl

# The same PPO config as tests/agents' MICRO, so the compiled step is shared in-process.
TINY_FLAGS = [
    "--env",
    "toy",
    "--num-envs",
    "8",
    "--rollout-length",
    "8",
    "--num-epochs",
    "2",
    "--core-size",
    "16",
    "--preset",
    "cpu",
    "--checkpoint-every",
    "1",
]


def parse_config(flags: list[str]) -> train.TrainConfig:
    """The config that ``python -m legnav_jax.train FLAGS`` would run."""
    return train.config_from_args(train._parser().parse_args(flags))


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("cli") / "run"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        train.main([*TINY_FLAGS, "--total-steps", "128", "--run-dir", str(run_dir)])
    return run_dir, stdout.getvalue()


def test_module_entry_points_parse_flags():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    for module in ("legnav_jax.train", "legnav_jax.eval"):
        out = subprocess.run(
            [sys.executable, "-m", module, "--help"],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        flag = "--checkpoint" if module.endswith("eval") else "--total-steps"
        assert flag in out.stdout


@pytest.mark.slow
def test_train_cli_logs_progress_metrics_and_checkpoints(trained_run):
    run_dir, stdout = trained_run
    assert "steps/s" in stdout and "success" in stdout and "ETA" in stdout
    records = read_jsonl(run_dir / "metrics.jsonl")
    assert [r["step"] for r in records] == [64, 128]
    for key in (
        "loss/policy",
        "loss/value",
        "loss/entropy",
        "ppo/approx_kl",
        "ppo/clipfrac",
        "ppo/explained_variance",
        "ppo/lr",
        "episode/success",
        "episode/spl",
        "episode/return",
        "episode/length",
        "episode/collisions",
        "episode/count",
        "perf/sps",
    ):
        assert key in records[-1], key
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["1", "2"]
    assert any((run_dir / "tb").iterdir())


@pytest.mark.slow
def test_eval_cli_reports_confidence_intervals(trained_run, tmp_path, capsys):
    run_dir, _ = trained_run
    out = tmp_path / "eval.json"
    eval_cli.main(["--checkpoint", str(run_dir), "--seeds", "2", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["num_episodes"] == 200 and report["seeds"] == 2
    success = report["metrics"]["success"]
    assert success["n"] == 400 and len(success["per_seed"]) == 2
    low, high = success["ci95"]
    assert low <= success["mean"] <= high
    assert "95% CI" in capsys.readouterr().out


@pytest.mark.slow
def test_eval_cli_evaluates_an_evenly_spaced_subset(trained_run, tmp_path):
    run_dir, _ = trained_run
    out = tmp_path / "eval.json"
    eval_cli.main(
        ["--checkpoint", str(run_dir), "--seeds", "1", "--num-episodes", "20", "--out", str(out)]
    )
    report = json.loads(out.read_text())
    assert report["num_episodes"] == 20 and report["metrics"]["success"]["n"] == 20


def test_episode_subset_spreads_evenly_and_rejects_bad_counts():
    assert eval_cli.episode_subset(400, 4).tolist() == [0, 100, 200, 300]
    assert eval_cli.episode_subset(5, None).tolist() == [0, 1, 2, 3, 4]
    assert (
        sorted(set(eval_cli.episode_subset(400, 60).tolist()))
        == eval_cli.episode_subset(400, 60).tolist()
    )
    for bad in (0, 401):
        with pytest.raises(ValueError, match="--num-episodes"):
            eval_cli.episode_subset(400, bad)


def test_resume_with_another_robot_is_refused(trained_run):
    run_dir, _ = trained_run
    with pytest.raises(SystemExit, match="robot 'spot'.*robot 'a1'"):
        train.main(
            [
                *TINY_FLAGS,
                "--robot",
                "a1",
                "--total-steps",
                "256",
                "--run-dir",
                str(run_dir),
                "--resume",
            ]
        )
    with pytest.raises(SystemExit, match="--resume"):
        train.main([*TINY_FLAGS, "--total-steps", "256", "--run-dir", str(run_dir)])


def test_an_exported_policy_evaluates_as_its_run_and_cannot_be_resumed(trained_run, tmp_path):
    run_dir, _ = trained_run
    (run_dir / "noise_model.json").write_text("{}")  # a kept file travels with the policy
    dest = tmp_path / "policy"
    try:
        written = checkpoint.export_policy(run_dir, dest)
    finally:
        (run_dir / "noise_model.json").unlink()
    assert (dest / "noise_model.json").read_text() == "{}"
    full = sum(f.stat().st_size for f in (run_dir / "checkpoints" / written.name).rglob("*"))
    kept = sum(f.stat().st_size for f in written.rglob("*"))
    assert kept < full / 2  # the rollout's environments and the optimiser stay behind
    reports = {}
    for name, where in (("run", run_dir), ("policy", dest)):
        out = tmp_path / f"{name}.json"
        eval_cli.main(
            ["--checkpoint", str(where), "--seeds", "1", "--num-episodes", "20", "--out", str(out)]
        )
        reports[name] = json.loads(out.read_text())
    assert reports["policy"]["metrics"] == reports["run"]["metrics"]
    with pytest.raises(SystemExit, match="exported policy.*cannot be resumed"):
        train.main([*TINY_FLAGS, "--total-steps", "256", "--run-dir", str(dest), "--resume"])
    with pytest.raises(ValueError, match="already holds a checkpoint"):
        checkpoint.export_policy(run_dir, dest)
    with pytest.raises(ValueError, match="no checkpoint"):
        checkpoint.export_policy(tmp_path / "empty", tmp_path / "elsewhere")


def test_runs_evaluated_together_get_their_results_alone(trained_run, tmp_path, capsys):
    run_dir, _ = trained_run
    other = tmp_path / "other"
    with contextlib.redirect_stdout(io.StringIO()):
        train.main([*TINY_FLAGS, "--total-steps", "128", "--seed", "1", "--run-dir", str(other)])
    flags = ["--seeds", "1", "--num-episodes", "20"]
    alone = {}
    for name, where in (("first", run_dir), ("other", other)):
        out = tmp_path / f"{name}_alone.json"
        eval_cli.main(["--checkpoint", str(where), *flags, "--out", str(out)])
        alone[name] = json.loads(out.read_text())["metrics"]
    assert alone["first"] != alone["other"]  # two policies that act differently
    outs = [tmp_path / "first.json", tmp_path / "other.json"]
    eval_cli.main(
        ["--checkpoint", str(run_dir), "--together", str(other), *flags, "--out", str(outs[0])]
        + ["--together-out", str(outs[1])]
    )
    together = [json.loads(o.read_text()) for o in outs]
    for report, name in zip(together, ("first", "other"), strict=True):
        for metric, summary in alone[name].items():  # the batch's matmuls differ in rounding
            assert report["metrics"][metric]["mean"] == pytest.approx(summary["mean"], rel=1e-5)
        assert report["metrics"]["success"] == alone[name]["success"]
    assert together[1]["checkpoint"] == str(other.resolve())
    assert together[0]["evaluated_together_with"] == [str(other.resolve())]
    with pytest.raises(SystemExit, match="one per run"):
        eval_cli.main(
            ["--checkpoint", str(run_dir), "--together", str(other), *flags]
            + ["--together-out", "a.json", "b.json"]
        )
    a1 = tmp_path / "a1"
    with contextlib.redirect_stdout(io.StringIO()):
        train.main([*TINY_FLAGS, "--robot", "a1", "--total-steps", "64", "--run-dir", str(a1)])
    with pytest.raises(SystemExit, match="robot: 'spot' vs 'a1'.*--robot"):
        eval_cli.main(["--checkpoint", str(run_dir), "--together", str(a1), *flags])


def test_step_clock_rates_the_pieces_after_the_compiling_one():
    clock = eval_cli.StepClock(max_steps=100, began=0.0, last_line=0.0)
    clock.piece(10, now=50.0)  # compilation and the first 10 steps
    assert clock.steps_per_second() is None
    assert clock.describe(10) == ("step 10/100, a first piece of 50 s (compilation included)")
    clock.piece(10, now=52.0)
    clock.piece(10, now=54.0)
    assert clock.steps_per_second() == pytest.approx(5.0)
    assert clock.describe(30) == (
        "step 30/100, 5 steps/s after a first piece of 50 s (compilation included), "
        "at most 0:00:14 to the step limit"
    )
    assert clock.due(now=eval_cli.PROGRESS_EVERY_S) and not clock.due(
        now=eval_cli.PROGRESS_EVERY_S + 1
    )


def test_step_clock_says_when_a_next_piece_would_end_past_the_deadline():
    clock = eval_cli.StepClock(max_steps=100, began=0.0, last_line=0.0)
    assert not clock.next_piece_ends_after(10.0, now=9.0)  # no piece yet: only the time
    assert clock.next_piece_ends_after(10.0, now=10.5)
    clock.piece(10, now=50.0)  # the compiling piece: 50 s
    assert clock.last_piece_s == 50.0
    assert clock.next_piece_ends_after(99.0, now=50.0) and not clock.next_piece_ends_after(
        101.0, now=50.0
    )
    clock.piece(10, now=54.0)  # then 4 s a piece
    assert clock.last_piece_s == pytest.approx(4.0)
    assert not clock.next_piece_ends_after(60.0, now=55.0)
    assert clock.next_piece_ends_after(60.0, now=56.5)


def test_a_paused_evaluation_goes_on_where_it_stopped_and_ends_as_one_run(
    trained_run, tmp_path, monkeypatch, capsys, caplog
):
    run_dir, _ = trained_run
    monkeypatch.setattr(eval_cli, "PROGRESS_EVERY_S", 0.0)
    slow = [
        "--checkpoint",
        str(run_dir),
        "--seeds",
        "1",
        "--num-episodes",
        "20",
        "--chunk-steps",
        "1",
    ]
    with caplog.at_level(logging.WARNING), jax.log_compiles():
        eval_cli.main([*slow, "--out", str(tmp_path / "slow.json"), "--max-minutes", "30"])
    compiled = [r for r in caplog.records if "Compiling jit(advance)" in r.getMessage()]
    assert len(compiled) == 1  # the pieces after the first reuse its program
    lines = [s for s in capsys.readouterr().err.splitlines() if s.startswith("eval seed 1/1")]
    assert lines[0].startswith("eval seed 1/1: step 1/") and "first piece" in lines[0]
    assert "steps/s after a first piece" in lines[1] and "to the step limit" in lines[1]
    flags = ["--checkpoint", str(run_dir), "--seeds", "2", "--num-episodes", "20"]
    whole = tmp_path / "whole.json"
    eval_cli.main([*flags, "--out", str(whole)])
    out = tmp_path / "paused.json"
    pieces = [*flags, "--out", str(out), "--max-minutes", "1e-9", "--chunk-steps", "4"]
    pauses = 0
    while True:  # every piece passes the budget: it pauses after each
        printed = io.StringIO()
        try:
            with contextlib.redirect_stdout(printed):
                eval_cli.main(pieces)
            break
        except SystemExit as e:
            assert e.code == eval_cli.PAUSED_EXIT_STATUS
            assert "(compilation included)" in printed.getvalue()
            pauses += 1
            assert eval_cli.progress_path(out).exists() and pauses < 50
            if pauses == 2:
                with pytest.raises(SystemExit, match="another evaluation.*differs in episodes"):
                    eval_cli.main([*pieces[:-4], "--num-episodes", "10", *pieces[-4:]])
    assert pauses >= 4  # both seeds ran in several pieces
    assert not eval_cli.progress_path(out).exists()
    assert json.loads(out.read_text())["metrics"] == json.loads(whole.read_text())["metrics"]
    with pytest.raises(SystemExit, match="needs --out"):
        eval_cli.main([*flags, "--max-minutes", "1"])


def test_a_compacted_evaluation_pauses_goes_on_and_ends_as_the_full_batch(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(eval_cli, "PROGRESS_EVERY_S", 0.0)
    flags = ["--planner", "oracle", "--robot", "a1", "--num-scenes", "1", "--seeds", "1"]
    flags += ["--num-episodes", "10"]  # the oracle's episodes end between steps 20 and 40
    whole = tmp_path / "whole.json"
    with contextlib.redirect_stdout(io.StringIO()):
        eval_cli.main([*flags, "--out", str(whole)])
    compacted = tmp_path / "compacted.json"
    shrinking = [*flags, "--out", str(compacted), "--compact", "2", "--chunk-steps", "8"]
    capsys.readouterr()
    calls = 0
    while True:  # every piece passes the budget: it pauses after each
        calls += 1
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                eval_cli.main([*shrinking, "--max-minutes", "1e-9"])
            break
        except SystemExit as e:
            assert e.code == eval_cli.PAUSED_EXIT_STATUS and calls < 30
    sizes = [int(m) for m in re.findall(r"in a batch of (\d+) of 10", capsys.readouterr().err)]
    assert calls >= 3 and 10 in sizes and min(sizes) <= 5  # it shrank on the way
    report = json.loads(compacted.read_text())
    assert report["metrics"] == json.loads(whole.read_text())["metrics"]
    assert report["compact"] == 2 and json.loads(whole.read_text())["compact"] == 0
    with contextlib.redirect_stdout(io.StringIO()):
        eval_cli.main([*shrinking, "--chunk-steps", "2"])  # in one sitting, shrinking often
    assert json.loads(compacted.read_text())["metrics"] == report["metrics"]
    with pytest.raises(SystemExit, match="--compact must be >= 0"):
        eval_cli.main([*flags, "--compact", "-1"])


def test_config_round_trips_through_json():
    config = parse_config(TINY_FLAGS)
    assert config.ppo.num_envs == 8 and config.network.core_size == 16
    assert train.config_from_dict(config.to_dict()) == config


def test_gpu_preset_layers_under_the_flags():
    """The GPU preset (2 epochs, 300M PointNav steps) sits between defaults and flags."""
    gpu = parse_config(["--preset", "gpu"])
    assert gpu.ppo.num_envs == 4096 and gpu.ppo.num_epochs == 2
    assert gpu.total_steps == 300_000_000 and gpu.ppo.desired_kl == 0.01
    toy = parse_config(["--preset", "gpu", "--env", "toy"])
    assert toy.total_steps == train.TrainConfig().total_steps
    flagged = parse_config(["--preset", "gpu", "--num-epochs", "4", "--total-steps", "1000"])
    assert flagged.ppo.num_epochs == 4 and flagged.total_steps == 1000
    assert flagged.ppo.num_envs == 4096
    # The accelerator's network computes in bf16, the CPU's in JAX's default; a flag wins.
    assert gpu.network.precision == "bf16" == train.GPU_PRECISION
    assert parse_config(["--preset", "cpu"]).network.precision == "tf32"
    assert parse_config(["--preset", "gpu", "--precision", "float32"]).network.precision == (
        "float32"
    )


def test_network_flags_choose_the_architecture():
    brax_like = parse_config(
        [
            "--preset",
            "gpu",
            "--encoder",
            "flat",
            "--core",
            "mlp",
            "--core-layers",
            "2",
            "--separate-value",
        ]
    )
    network = brax_like.network
    assert (network.encoder, network.core, network.core_layers) == ("flat", "mlp", 2)
    assert network.separate_value
    assert network.core_size == 256  # the preset's, untouched
    assert train.config_from_dict(brax_like.to_dict()) == brax_like
    with pytest.raises(SystemExit, match="needs core='mlp'"):
        train.main(["--env", "toy", "--encoder", "flat", "--run-dir", "/nonexistent/x"])


def test_precision_and_depth_flags_reach_the_network_and_the_env(capsys):
    config = parse_config(["--preset", "gpu", "--precision", "bf16", "--depth", "64x48"])
    assert config.network.precision == "bf16" and config.network.core_size == 256
    assert (config.depth_width, config.depth_height) == (64, 48)
    assert train.config_from_dict(config.to_dict()) == config
    env, env_params = train.make_env(dataclasses.replace(config, num_scenes=1), num_scenes=1)
    assert bench_ppo.depth_size(env, env_params) == "64x48"
    assert parse_config([]).network.precision == networks.NetworkConfig().precision
    with pytest.raises(SystemExit):
        parse_config(["--depth", "64-48"])
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    with pytest.raises(ValueError, match="--precision is a flag of the actor_critic network"):
        parse_config(["--env", "locomotion", "--precision", "bf16"])


def test_bad_flags_give_clear_errors():
    with pytest.raises(SystemExit, match="multiple of num_minibatches"):
        train.main(["--env", "toy", "--num-envs", "7", "--run-dir", "/nonexistent/x"])


def test_wilson_interval_against_known_values_and_at_the_bounds():
    # 40/100 at 95%: the textbook Wilson interval is [0.3094, 0.4980].
    low, high = eval_cli.wilson_interval(40.0, 100)
    assert low == pytest.approx(0.3094, abs=1e-4) and high == pytest.approx(0.4980, abs=1e-4)
    low, high = eval_cli.wilson_interval(0.0, 30)
    assert low == 0.0 and 0.10 < high < 0.13  # not the empty [0, 0] of the normal rule
    low, high = eval_cli.wilson_interval(30.0, 30)
    assert high == 1.0 and 0.87 < low < 0.90


def test_summarize_uses_wilson_for_binary_metrics_and_normal_otherwise():
    import numpy as np

    per_seed = [
        {"success": np.zeros(20), "collisions": np.arange(20.0)},
        {"success": np.zeros(20), "collisions": np.arange(20.0)},
    ]
    summary = eval_cli.summarize(per_seed)
    assert summary["success"]["ci95"][0] == 0.0 and summary["success"]["ci95"][1] > 0.05
    low, high = summary["collisions"]["ci95"]
    half = eval_cli.Z_95 * np.arange(20.0).repeat(2).std(ddof=1) / np.sqrt(40)
    assert low == pytest.approx(9.5 - half) and high == pytest.approx(9.5 + half)


def test_summarize_clips_normal_intervals_to_the_metric_range():
    import numpy as np

    skewed = np.array([0.0] * 9 + [40.0])  # mean 4, the normal half-width about 7.8
    summary = eval_cli.summarize(
        [{"collisions": skewed, "spl": 1.0 - skewed / 50.0, "episode_return": skewed - 4.0}]
    )
    half = eval_cli.Z_95 * skewed.std(ddof=1) / np.sqrt(10)
    assert summary["collisions"]["ci95"] == pytest.approx([0.0, 4.0 + half])
    assert summary["spl"]["ci95"] == pytest.approx([0.92 - half / 50.0, 1.0])  # 0.2 or 1
    assert summary["episode_return"]["ci95"] == pytest.approx([-half, half])  # unbounded


@pytest.mark.slow
def test_run_keeps_its_noise_model_and_eval_finds_it_after_the_file_moves(tmp_path):
    model = tmp_path / "fitted" / "model.json"
    model.parent.mkdir()
    model.write_text('{"kind": "extended_actuation", "note": "contents are copied verbatim"}')
    run_dir = tmp_path / "run"
    with contextlib.redirect_stdout(io.StringIO()):
        train.main(
            [*TINY_FLAGS, "--total-steps", "64", "--noise", str(model), "--run-dir", str(run_dir)]
        )
    kept = run_dir / train.NOISE_MODEL_COPY
    assert kept.read_text() == model.read_text()
    model.unlink()
    with contextlib.redirect_stdout(io.StringIO()):
        eval_cli.main(["--checkpoint", str(run_dir), "--seeds", "1"])
    # The default report name uses the model's stem, not its path.
    report = json.loads((run_dir / "eval_val_kinematic_noise_model.json").read_text())
    assert report["trained_in"]["noise"] == str(kept)


def test_collision_fall_prob_reaches_the_kinematic_backend_and_is_checked():
    flags = ["--num-scenes", "1", "--collision-fall-prob", "0.25", "--preset", "none"]
    config = parse_config(flags)
    env, _ = train.make_env(config, num_scenes=1)
    assert env.backend.fall_on_collision == 0.25
    assert train.make_env(train.TrainConfig(), num_scenes=1)[0].backend.fall_on_collision == 0.0
    with pytest.raises(SystemExit, match=r"collision_fall_prob .*\[0, 1\]"):
        train.main([*TINY_FLAGS, "--collision-fall-prob", "1.5", "--run-dir", "/nonexistent/x"])


def test_resume_accepts_a_checkpoint_written_before_a_config_field_existed(trained_run, tmp_path):
    import glob
    import shutil

    run_dir = tmp_path / "old"
    shutil.copytree(trained_run[0], run_dir)
    metas = glob.glob(str(run_dir / "checkpoints" / "*" / "meta" / "metadata"))
    assert metas, "checkpoint layout changed: update this test"
    for path in metas:
        with open(path) as f:
            meta = json.load(f)
        # As written by an older version: no collision_fall_prob, the network inside the
        # PPO config, without its encoder, core and separate_value fields.
        del meta["config"]["collision_fall_prob"]
        network = meta["config"].pop("network")
        for name in ("encoder", "core", "separate_value"):
            del network[name]
        meta["config"]["ppo"]["network"] = network
        with open(path, "w") as f:
            json.dump(meta, f)
    train.main([*TINY_FLAGS, "--total-steps", "256", "--run-dir", str(run_dir), "--resume"])


def test_feedforward_run_checkpoints_resumes_and_evaluates(tmp_path, capsys):
    """brax's network through the whole command line: its placeholder core state goes
    into orbax checkpoints (which refuse zero-size arrays) and back."""
    run_dir = tmp_path / "mlp"
    flags = [
        *TINY_FLAGS,
        "--encoder",
        "flat",
        "--core",
        "mlp",
        "--core-layers",
        "2",
        "--separate-value",
        "--run-dir",
        str(run_dir),
    ]
    with contextlib.redirect_stdout(io.StringIO()):
        train.main([*flags, "--total-steps", "64"])
        train.main([*flags, "--total-steps", "128", "--resume"])
    assert [r["iteration"] for r in read_jsonl(run_dir / "metrics.jsonl")] == [1, 2]
    out = tmp_path / "eval.json"
    eval_cli.main(["--checkpoint", str(run_dir), "--seeds", "1", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["iteration"] == 2 and 0.0 <= report["metrics"]["success"]["mean"] <= 1.0


def test_implementation_flags_reach_the_backends_and_eval_overrides_them(tmp_path):
    """--collision-response/--footprint-shape pick the kinematic implementation and
    --physics the dynamic one; a checkpoint's choice is stored and eval can replace it."""
    flags = ["--preset", "none", "--num-scenes", "1"]
    navmesh = parse_config([*flags, "--collision-response", "slide", "--footprint-shape", "disc"])
    assert (navmesh.collision_response, navmesh.footprint_shape) == ("slide", "disc")
    env, _ = train.make_env(navmesh, num_scenes=1)
    assert env.backend.shape == "disc" and env.backend.response.__name__ == "slide"
    default_env, _ = train.make_env(parse_config(flags), num_scenes=1)
    assert default_env.backend.shape == "box" and default_env.backend.response.__name__ == "revert"
    assert parse_config([*flags, "--physics", "mjx_fine"]).physics == "mjx_fine"
    assert train.config_from_dict(navmesh.to_dict()) == navmesh
    with pytest.raises(SystemExit):  # argparse names the choices
        train._parser().parse_args(["--footprint-shape", "hexagon"])
    args = eval_cli._parser().parse_args(
        ["--planner", "oracle", "--collision-response", "slide", "--footprint-shape", "disc",
         "--physics", "mjx_fine", "--num-scenes", "1"]
    )  # fmt: skip
    setup = eval_cli.setup(args)
    assert setup.config.footprint_shape == "disc" and setup.config.physics == "mjx_fine"
    assert setup.env.backend.shape == "disc"


def test_paper_preset_is_the_seeds_ppo_setup():
    paper = parse_config(["--preset", "paper"])
    assert (paper.ppo.num_envs, paper.ppo.rollout_length) == (64, 128)
    assert paper.ppo.learning_rate == 2.5e-4 and paper.ppo.desired_kl is None
    assert paper.total_steps == 50_000_000
    assert paper.network == networks.NetworkConfig(
        **({"precision": train.GPU_PRECISION} if paper.ppo.update_unroll is False else {})
    )
    assert parse_config(["--preset", "paper", "--total-steps", "12000000"]).total_steps == 12e6
    with pytest.raises(ValueError, match="--preset paper is PointNav's"):
        parse_config(["--preset", "paper", "--env", "toy"])
