"""The task is solvable: a geodesic-following oracle reaches the goal of val episodes.

The oracle runs one episode in every val scene: the split sampled with one episode per
scene instead of ten, so every scene layout is covered at a tenth of the work of the whole
split (the episodes' geodesic fields, one goal per scene, are most of it on a cold cache),
which ``python experiments/oracle.py --robot ROBOT`` runs (results in
``experiments/results/oracle_val_*_cpu.json``).
"""

import json

import jax
import jax.numpy as jnp
import pytest

from legnav_jax.planners.oracle import guide_fields, run_episodes
from legnav_jax.tasks.pointnav import PointNavConfig, make_env

NUM_EPISODES = 110


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["a1", "aliengo", "spot"])
def test_oracle_solves_val(robot):
    # One episode in each of the 110 val scenes, no actuation noise.
    env, params = make_env(PointNavConfig(robot=robot, split="val", episodes_per_scene=1))
    assert params.episodes.num_episodes == NUM_EPISODES
    episodes = jnp.arange(NUM_EPISODES, dtype=jnp.int32)
    scenes = params.episodes.scene[episodes]
    assert jnp.unique(scenes).shape[0] == params.scenes.boxes.shape[0] == NUM_EPISODES
    # Spot's 1.1 m body cannot turn in gaps that its 0.25 m inscribed radius fits through:
    # its oracle follows a field with 0.1 m more clearance where one exists.
    guide = None
    if robot == "spot":
        guide = jnp.asarray(guide_fields(params, env.robot.footprint.inscribed_radius + 0.1))
    metrics = jax.jit(run_episodes, static_argnums=0)(env, params, episodes, guide)
    success = float(metrics.success.mean())
    assert success >= 0.95, f"{robot}: oracle success {success:.3f} < 0.95"
    assert float(metrics.spl.mean()) > 0.8
    assert float(metrics.collisions.mean()) < 0.5


def test_oracle_script_writes_the_metrics_of_every_episode(tmp_path, capsys, experiment_script):
    script = experiment_script("oracle.py")
    out = tmp_path / "oracle.json"
    script.main(["--robot", "a1", "--num-scenes", "1", "--out", str(out)])
    result = json.loads(out.read_text())
    assert result["episodes"] == 10 and result["sim"] == "kinematic"
    assert result["benchmark"] == "oracle" and result["device"]["backend"] == "cpu"
    assert result["guide_margin_m"] == 0.0 and result["controller"] is None
    assert 0.0 <= result["spl"] <= result["success"] <= 1.0
    assert result["episode_length"] >= 1.0
    assert "a1 kinematic, 10 val episodes" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        script.main(["--robot", "a1", "--num-scenes", "0"])
    assert "--num-scenes must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--robot", "a1", "--guide-margin", "-0.1"])
    assert "--guide-margin must be >= 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--robot", "anymal"])
    assert "invalid choice: 'anymal'" in capsys.readouterr().err


def test_an_episode_runs_the_same_alone_and_in_a_batch():
    env, params = make_env(PointNavConfig(robot="a1", split="val", num_scenes=1))
    run = jax.jit(run_episodes, static_argnums=0)
    batch = run(env, params, jnp.arange(10, dtype=jnp.int32), None)
    alone = run(env, params, jnp.array([3], jnp.int32), None)
    for name in ("success", "spl", "path_length", "episode_length", "distance_to_goal"):
        assert float(getattr(alone, name)[0]) == float(getattr(batch, name)[3]), name
    # Every episode has ended: reached the goal or hit the step limit.
    ended = (batch.success == 1.0) | (batch.episode_length == env.robot.nav.max_steps)
    assert bool(ended.all())
