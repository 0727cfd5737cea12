"""Seeing what a policy does: traced episodes replay the evaluation exactly, the geodesic
path descends to the goal, and eval --gallery / render write the pictures."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from legnav_jax import episode_plot, render
from legnav_jax import eval as eval_lib
from legnav_jax.scenes.types import UNREACHABLE


def _args(tmp_path, **extra):
    argv = ["--planner", "oracle", "--robot", "a1", "--num-scenes", "1", "--seeds", "1"]
    argv += ["--num-episodes", "4", "--out", str(tmp_path / "report.json")]
    for k, v in extra.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return eval_lib._parser().parse_args(argv)


@pytest.fixture(scope="module")
def oracle(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("render")
    args = _args(tmp, gallery=4)  # 4 traced, as below: one compiled trace for the file
    return args, eval_lib.run(args), eval_lib.setup(args)


def test_traces_replay_the_evaluation_and_the_gallery_is_its_worst(oracle):
    args, report, s = oracle
    episodes = np.asarray(eval_lib.episode_subset(s.env.num_episodes(s.env_params), 4))
    metrics = eval_lib.make_evaluator(s.env, s.agent, False)(
        s.env_params, s.agent.params, episodes, jax.random.PRNGKey(0)
    )
    traces = episode_plot.trace_episodes(s.env, s.env_params, s.agent, episodes)
    for i, trace in enumerate(traces):
        assert trace.metrics["spl"] == pytest.approx(float(metrics.spl[i]), abs=1e-6)
        assert trace.metrics["episode_length"] == float(metrics.episode_length[i])
        assert len(trace.poses) == trace.metrics["episode_length"] + 1
        np.testing.assert_allclose(
            trace.poses[0], s.env_params.episodes.start[episodes[i]], atol=1e-5
        )
        path = np.sum(np.linalg.norm(np.diff(trace.poses[:, :2], axis=0), axis=1))
        assert path == pytest.approx(trace.metrics["path_length"], rel=1e-4)
    worst = episode_plot.worst_episodes(
        {k: np.asarray(getattr(metrics, k)) for k in ("success", "spl", "collisions")}, episodes, 4
    )
    assert len(worst) == 4
    names = sorted(p.split("/")[-1] for p in report["gallery"])
    assert names == sorted(f"episode_{k}.png" for k in worst)
    for p in report["gallery"]:
        assert open(p, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_the_geodesic_path_descends_to_the_goal(oracle):
    _, _, s = oracle
    eps, scenes = s.env_params.episodes, s.env_params.scenes
    field = np.asarray(scenes.geodesic[int(eps.field[0])])
    path = episode_plot.geodesic_path(field, scenes.resolution, np.asarray(eps.start[0]))
    cells = (path / scenes.resolution).astype(int)
    values = field[cells[:, 1], cells[:, 0]]
    assert (np.diff(values) < 0).all() and (values < UNREACHABLE).all()
    assert np.linalg.norm(path[-1] - np.asarray(eps.goal[0])) < 2 * scenes.resolution
    # As long as the geodesic distance itself, within the 8-neighbour grid's excess.
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert float(eps.start_geodesic[0]) - 0.1 < length < 1.1 * float(eps.start_geodesic[0]) + 0.1


def test_render_draws_the_episodes_asked_for(tmp_path, capsys):
    out = tmp_path / "pictures"
    render.main(
        [
            "--planner",
            "oracle",
            "--robot",
            "a1",
            "--num-scenes",
            "1",
            "--episodes",
            "0,3,5,9",
            "--out",
            str(out),
        ]
    )
    names = sorted(p.name for p in out.iterdir())
    assert names == ["episode_0.png", "episode_3.png", "episode_5.png", "episode_9.png"]
    assert "episode 3: success" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="not in"):
        render.main(
            ["--planner", "oracle", "--robot", "a1", "--num-scenes", "1", "--episodes", "99"]
        )
