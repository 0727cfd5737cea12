"""A dynamic episode as a video: the MJX backend keeps evenly spaced frames of every
move, the frames replay the episode's motion, the scene's obstacles are drawn where they
stand, and ``render --video`` writes one GIF per episode (off screen: ``MUJOCO_GL=egl``,
set by the conftest)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from PIL import Image

from legnav_jax import eval as eval_lib
from legnav_jax import render, video
from legnav_jax.robot_model import load_mj_model
from legnav_jax.scenes.types import cylinder, turned_box


def _standing_qpos(model, x=1.0, y=1.0, yaw=0.0):
    q = np.zeros(model.nq)
    q[:3] = [x, y, 0.35]
    q[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    return q


def test_obstacles_are_drawn_where_they_stand(tmp_path):
    plain = video.scene_model("a1", np.zeros((0, 4)))
    rows = np.stack([turned_box(2.5, 1.0, 0.2, 0.6, 0.7), cylinder(1.0, 2.5, 0.3)])
    scene = video.scene_model("a1", rows)
    assert scene.ngeom == plain.ngeom + 2 and scene.nq == load_mj_model("a1").nq
    box, cyl = scene.geom("obstacle0"), scene.geom("obstacle1")
    np.testing.assert_allclose(box.pos, [2.5, 1.0, 1.25], atol=1e-6)
    np.testing.assert_allclose(box.size, [0.2, 0.6, 1.25], atol=1e-6)
    np.testing.assert_allclose(box.quat, [math.cos(0.35), 0, 0, math.sin(0.35)], atol=1e-6)
    assert cyl.type[0] == 5 and cyl.size[0] == pytest.approx(0.3)  # mjGEOM_CYLINDER
    assert box.contype[0] == 0 and box.conaffinity[0] == 0  # drawn, never collided
    # The camera behind the robot (yaw 0, looking along +x) sees the box ahead of it.
    q = _standing_qpos(scene)[None]
    with_box = video.render_qpos(scene, q, 96, 72)[0]
    without = video.render_qpos(plain, q, 96, 72)[0]
    assert with_box.shape == (72, 96, 3) and with_box.dtype == np.uint8
    assert np.abs(with_box.astype(int) - without).mean() > 2.0
    frames = video.render_qpos(plain, np.stack([q[0], _standing_qpos(plain, 1.5)]), 96, 72)
    path = video.write_gif(frames, tmp_path / "walk.gif", fps=10)
    with Image.open(path) as gif:
        assert gif.n_frames == 2
    with pytest.raises(ValueError, match=r"qpos must be \[T, 19\]"):
        video.render_qpos(plain, np.zeros((2, 7)))


def test_a_video_needs_the_mjx_backend(tmp_path):
    argv = ["--planner", "oracle", "--robot", "a1", "--num-scenes", "1", "--seeds", "1"]
    setup = eval_lib.setup(eval_lib._parser().parse_args(argv))
    with pytest.raises(ValueError, match="--sim dynamic"):
        video.with_frames(setup.env, 5)
    with pytest.raises(SystemExit, match="frames per second >= 1"):
        render.main([*argv, "--video", "0", "--out", str(tmp_path)])


@pytest.mark.slow
def test_render_writes_a_video_of_the_walk_that_eval_runs(tmp_path):
    """One compiled run gives the episode's trace and its frames: 2 per second of motion,
    the last of each step at that step's pose; the GIF holds every frame."""
    argv = ["--planner", "oracle", "--robot", "spot", "--sim", "dynamic", "--num-scenes", "1"]
    setup = eval_lib.setup(eval_lib._parser().parse_args([*argv, "--seeds", "1"]))
    # The run steps the env's whole step limit (Spot's 150 s of MJX walking), however soon
    # the episode ends (12 steps): a limit of 20 steps runs the same episode to its end.
    robot = setup.env.robot
    short = dataclasses.replace(robot, nav=dataclasses.replace(robot.nav, max_steps=20))
    setup = dataclasses.replace(setup, env=dataclasses.replace(setup.env, robot=short))
    assert setup.env.max_steps == 20
    (trace,), (qpos,), (path,) = render.write_videos(
        setup, np.array([0]), 2, tmp_path, size=(64, 48)
    )
    steps = len(trace.poses) - 1
    assert qpos.shape == (1 + 2 * steps, setup.env.backend.mj_model.nq) and 3 < steps < 20
    assert trace.metrics["success"] == 1.0  # it ended by reaching the goal, not the limit
    np.testing.assert_allclose(qpos[2::2, :2], trace.poses[1:, :2], atol=1e-4)
    np.testing.assert_allclose(qpos[0, :2], trace.poses[0, :2], atol=1e-4)
    assert np.linalg.norm(qpos[-1, :2] - qpos[0, :2]) > 0.5  # it walked
    with Image.open(path) as gif:
        assert gif.n_frames == qpos.shape[0] and gif.size == (64, 48)
    with pytest.raises(ValueError, match="frames per second must be in"):
        video.with_frames(setup.env, 1000)
