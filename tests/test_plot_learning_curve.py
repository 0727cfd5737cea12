"""experiments/plot_learning_curve.py draws metrics files and terminal logs, with evals."""

import io
import json

import pytest

from legnav_jax.logging import RunLogger, read_jsonl


@pytest.fixture(scope="module")
def plot(experiment_script):
    return experiment_script("plot_learning_curve.py")


@pytest.fixture()
def run(tmp_path):
    """A 12-iteration run of 1,000 steps each, printed every 5 iterations and stopped at
    12: its run directory, terminal log and a val eval of its final iteration."""
    stream = io.StringIO()
    logger = RunLogger(tmp_path / "run", 1_000_000, print_every=5, stream=stream, tensorboard=False)
    logger.message(
        "training pointnav robot=a1 sim=kinematic noise=none: 10 envs x 100 "
        "steps on 1 cpu device(s), 1000 iterations"
    )
    for it in range(1, 13):
        logger.log(
            it,
            1000 * it,
            {
                "episode/count": 3.0,
                "episode/success": it / 12,
                "episode/spl": it / 24,
                "perf/sps": 1e4,
            },
        )
    logger.message("stopping at iteration 12: the 60 s budget is spent (--resume continues)")
    logger.close()
    (tmp_path / "train.log").write_text(stream.getvalue())
    metric = {"mean": 0.9, "ci95": [0.85, 0.95]}
    (tmp_path / "eval.json").write_text(
        json.dumps(
            {
                "iteration": 12,
                "split": "val",
                "num_episodes": 1100,
                "seeds": 3,
                "metrics": {"success": metric, "spl": metric},
            }
        )
    )
    return tmp_path


def test_a_log_and_its_metrics_file_give_the_same_curve(plot, run):
    from_log = plot.curves(run / "train.log")
    from_metrics = plot.curves(run / "run")
    assert from_log["iteration"] == [5, 10] and from_log["ended"] == 12
    assert from_metrics["ended"] == 12 and from_metrics["steps_per_iteration"] == 1000
    for key in ("step", "episode/success", "episode/spl"):
        logged = dict(zip(from_metrics["iteration"], from_metrics[key], strict=True))
        assert from_log[key] == pytest.approx([logged[5], logged[10]], abs=5e-4)
    assert from_log["minutes"] is None and len(from_metrics["minutes"]) == 12


def test_plots_a_log_against_steps_with_the_eval_of_its_final_iteration(plot, run):
    out = run / "curve.png"
    plot.main(
        [
            str(out),
            str(run / "train.log"),
            str(run / "run"),
            "--eval",
            str(run / "eval.json"),
            "--x",
            "steps",
        ]
    )
    assert out.stat().st_size > 0
    plot.main([str(run / "minutes.png"), str(run / "run"), "--eval", str(run / "eval.json")])
    assert (run / "minutes.png").stat().st_size > 0


def test_a_log_against_minutes_is_refused_with_the_fix(plot, run):
    with pytest.raises(
        SystemExit, match="train: a terminal log has no wall-clock times; plot it with --x steps"
    ):
        plot.main([str(run / "x.png"), str(run / "train.log")])


def test_an_eval_of_an_iteration_no_run_reached_is_refused(plot, run):
    report = json.loads((run / "eval.json").read_text())
    (run / "late.json").write_text(json.dumps({**report, "iteration": 40}))
    with pytest.raises(SystemExit, match="no run logged iteration 40"):
        plot.main(
            [
                str(run / "x.png"),
                str(run / "train.log"),
                "--eval",
                str(run / "late.json"),
                "--x",
                "steps",
            ]
        )


def test_min_episodes_leaves_out_iterations_that_ended_few_episodes(plot, run):
    rows = read_jsonl(run / "run" / "metrics.jsonl")
    rows[0]["episode/count"] = 1.0  # the first iteration ends one short episode
    (run / "few.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert plot.curves(run / "few.jsonl")["iteration"][0] == 1
    kept = plot.curves(run / "few.jsonl", min_episodes=2)
    assert kept["iteration"] == list(range(2, 13)) and kept["ended"] == 12
    with pytest.raises(SystemExit, match="no iterations that ended at least 4 episodes"):
        plot.curves(run / "few.jsonl", min_episodes=4)


def test_an_eval_of_a_final_iteration_left_out_gets_the_fix_in_minutes(plot, run):
    rows = read_jsonl(run / "run" / "metrics.jsonl")
    rows[-1]["episode/count"] = 1.0  # the final iteration (the eval's) ended one episode
    (run / "few.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    args = [
        str(run / "x.png"),
        str(run / "few.jsonl"),
        "--eval",
        str(run / "eval.json"),
        "--min-episodes",
        "2",
    ]
    with pytest.raises(
        SystemExit,
        match="iteration 12 of .*eval.json ended a run but .*"
        "--min-episodes left it out .* --x steps",
    ):
        plot.main(args)
    plot.main([*args, "--x", "steps"])  # drawn at the run's final step
    assert (run / "x.png").stat().st_size > 0


def test_a_missing_run_or_a_log_without_progress_is_one_error_line(plot, run):
    with pytest.raises(SystemExit, match="error: .*nope is neither a run directory"):
        plot.curves(run / "nope")
    (run / "empty.log").write_text("training pointnav robot=a1: 10 envs x 100 steps\n")
    with pytest.raises(SystemExit, match="error: .*empty.log has no progress lines"):
        plot.curves(run / "empty.log")
