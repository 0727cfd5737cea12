"""experiments/gpu_runs.sh keeps to DEADLINE_S, whatever its steps do.

A device command that runs past its limit is killed before the summary table is printed,
so the script cuts each step's timeout to the time left and skips steps with under 20 s.
The benchmarks are replaced by a stand-in "python" that sleeps far longer than allowed.
"""

import pathlib
import tarfile
import time

from repo_scripts import run_bash


def test_steps_are_cut_to_the_deadline_and_the_rest_skipped(tmp_path):
    sleeper = tmp_path / "sleeper"
    sleeper.write_text("#!/usr/bin/env bash\nexec sleep 120\n")
    sleeper.chmod(0o755)
    out = tmp_path / "out"
    env = {
        "PATH": "/usr/bin:/bin",
        "PYTHON": str(sleeper),
        "DEADLINE_S": "31",
        "PPO_VARIANTS": "ppo,ppo_4epochs",
    }
    t0 = time.monotonic()
    proc = run_bash("experiments/gpu_runs.sh", str(out), "ppo", env=env, timeout=90)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr
    steps = (out / "steps.txt").read_text().splitlines()
    # The first variant gets the 21 s left (31 - 10 for the summary), not its 100 s, and is
    # killed by timeout (124); the second has no time left and is skipped.
    assert steps[0].startswith("bench_ppo rc=124 ")
    assert int(steps[0].split()[2]) in (21, 22)
    assert steps[1].startswith("bench_ppo_4epochs skipped")
    assert len(steps) == 2
    assert "=== steps" in proc.stdout
    assert wall < 31


def test_an_unknown_ppo_variant_is_refused_before_anything_runs(tmp_path):
    out = tmp_path / "out"
    env = {"PATH": "/usr/bin:/bin", "PYTHON": "false", "PPO_VARIANTS": "ppo,ppo_seq_unroll8"}
    proc = run_bash("experiments/gpu_runs.sh", str(out), "ppo", env=env, timeout=30)
    assert proc.returncode == 2
    assert "'ppo_seq_unroll8', not a ppo variant" in proc.stderr
    assert "ppo_sequence_unroll8" in proc.stderr  # the names it knows
    assert not (out / "steps.txt").exists()


def test_run_directories_come_back_as_one_archive(tmp_path):
    """The machine returns 8 shallow files: run directories and logs are tarred."""
    out = tmp_path / "out"
    (out / "spot_kinematic" / "tb").mkdir(parents=True)
    (out / "spot_kinematic" / "metrics.jsonl").write_text("{}\n")
    (out / "spot_kinematic" / "tb" / "events").write_text("x")
    env = {"PATH": "/usr/bin:/bin", "PYTHON": "false", "DEADLINE_S": "60"}
    proc = run_bash("experiments/gpu_runs.sh", str(out), "eval", env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert not (out / "spot_kinematic").exists()
    assert sorted(p.name for p in out.iterdir()) == ["runs.tar.gz", "steps.txt"]
    with tarfile.open(out / "runs.tar.gz") as archive:
        names = set(archive.getnames())
    assert {
        "spot_kinematic/metrics.jsonl",
        "spot_kinematic/tb/events",
        "eval_spot_kinematic.log",
        "eval_spot_kinematic_mean.log",
    } <= names


def seconds_into_the_call(out: pathlib.Path, name: str) -> int:
    """The whole seconds the script had run when it shared out the time of run ``name``."""
    prefix = f"train {name}: "
    line = next(s for s in (out / "steps.txt").read_text().splitlines() if s.startswith(prefix))
    now = int(line.split(" at ")[1].split(" s ")[0])
    assert 0 <= now < 10  # the recorder stand-ins return at once
    return now


def test_training_gets_the_time_that_brax_timeout_leaves(tmp_path):
    """BRAX_TIMEOUT_S is both the brax step's limit and what the train stage leaves to it."""
    calls = tmp_path / "calls"
    recorder = tmp_path / "recorder"
    recorder.write_text(f'#!/usr/bin/env bash\necho "$*" >> {calls}\n')
    recorder.chmod(0o755)
    out = tmp_path / "out"
    env = {
        "PATH": "/usr/bin:/bin",
        "PYTHON": str(recorder),
        "DEADLINE_S": "600",
        "TRAIN_RUNS": "spot:coupled",
        "BRAX_TIMEOUT_S": "200",
        "BRAX_STEPS": "1234",
    }
    proc = run_bash("experiments/gpu_runs.sh", str(out), "train,eval,brax", env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    train, sampled, mean, brax = calls.read_text().splitlines()
    # 600 s - 2 x 35 s for the evals - 200 s for brax = 330 s less the seconds the script
    # had run (whole seconds, logged), of which 45 s are start-up.
    now = seconds_into_the_call(out, "spot_kinematic_coupled")
    assert "--noise coupled" in train
    assert f"--max-minutes {round((330 - now - 45) / 60, 2)} " in train
    assert "legnav_jax.eval" in sampled and "--deterministic" not in sampled
    assert "legnav_jax.eval" in mean and "--deterministic" in mean
    assert "eval_spot_kinematic_coupled_mean.json" in mean
    assert "brax_ppo" in brax and "--total-steps 1234 " in brax


def test_one_eval_mode_leaves_its_time_to_training(tmp_path):
    calls = tmp_path / "calls"
    recorder = tmp_path / "recorder"
    recorder.write_text(f'#!/usr/bin/env bash\necho "$*" >> {calls}\n')
    recorder.chmod(0o755)
    env = {
        "PATH": "/usr/bin:/bin",
        "PYTHON": str(recorder),
        "DEADLINE_S": "600",
        "TRAIN_RUNS": "a1:none",
        "EVAL_MODES": "mean",
    }
    proc = run_bash(
        "experiments/gpu_runs.sh", str(tmp_path / "out"), "train,eval", env=env, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    train, mean = calls.read_text().splitlines()
    # 600 s - 35 s for the one eval = 565 s less the seconds so far, of which 45 s are
    # start-up.
    now = seconds_into_the_call(tmp_path / "out", "a1_kinematic_none")
    assert "--robot a1 " in train
    assert f"--max-minutes {round((565 - now - 45) / 60, 2)} " in train
    assert "--deterministic" in mean


def test_an_unknown_eval_mode_is_refused(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "PYTHON": "false", "EVAL_MODES": "sample,greedy"}
    proc = run_bash("experiments/gpu_runs.sh", str(tmp_path / "out"), "eval", env=env, timeout=30)
    assert proc.returncode == 2
    assert "'greedy'; the modes are sample and mean" in proc.stderr
