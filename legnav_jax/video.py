"""A dynamic PointNav episode as a video, rendered by MuJoCo off screen.

:func:`record_episodes` runs episodes exactly as ``eval`` runs them (the same resets
and keys, :func:`legnav_jax.agents.acting.trace`) in the MJX backend with
``frames_per_move`` joint configurations kept from every navigation step, and returns
each episode's [T, nq] qpos; :func:`render_qpos` draws them with ``mujoco.Renderer``
(headless: ``MUJOCO_GL=egl`` on a GPU or a Mesa machine) in a model of the robot that
also holds every obstacle of the scene as a visual geom (turned boxes and cylinders,
walls to the scenes' height), with a camera that follows the trunk; :func:`write_gif`
writes the frames. ``python -m legnav_jax.render --video`` does all three.

The video shows the project's robot models on a flat floor: a measured model or a rough
height field is simulated but not drawn.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from legnav_jax import episode_plot, robot_model
from legnav_jax.agents.policy import Agent
from legnav_jax.envs.dynamic import DynamicBackend
from legnav_jax.scenes.types import KIND_CYLINDER, WALL_HEIGHT, as_rows, is_padding

OBSTACLE_RGBA = (0.55, 0.55, 0.6, 1.0)
SCENE_EXTENT = 15.0
"""Size of the rendered world, m (MuJoCo scales the camera's clipping planes by it)."""


def with_frames(env: Any, fps: float) -> Any:
    """The PointNav ``env`` with its MJX backend keeping ``fps`` qpos per second of motion
    (``frames_per_move`` = fps x the navigation step).

    Raises:
      ValueError: an env that does not walk in the MJX backend, a measured model, or a
        rate above the controller's.
    """
    backend = getattr(env, "backend", None)
    if not isinstance(backend, DynamicBackend):
        raise ValueError("a video needs the MJX backend: evaluate with --sim dynamic")
    if backend.config.model_file:
        raise ValueError("a video draws the project's robot models; leave out --measured-model")
    per_move = round(fps * backend.config.nav_dt)
    if not 1 <= per_move <= backend.ticks:
        rate = backend.ticks / backend.config.nav_dt
        raise ValueError(
            f"video frames per second must be in [{1 / backend.config.nav_dt:g}, "
            f"{rate:g}] (the controller's rate), got {fps}"
        )
    config = dataclasses.replace(backend.config, frames_per_move=per_move)
    return dataclasses.replace(env, backend=dataclasses.replace(backend, config=config))


def record_episodes(
    env: Any,
    env_params: Any,
    agent: Agent,
    episodes: np.ndarray,
    seed: int = 0,
    deterministic: bool = False,
) -> tuple[list[episode_plot.EpisodeTrace], list[np.ndarray]]:
    """Runs ``episodes`` in an env made by :func:`with_frames` as ``eval`` runs them
    (``seed``: its PRNG seed), in one compiled program: each episode's trace (what
    :func:`legnav_jax.episode_plot.trace_episodes` returns) and its qpos over time,
    [1 + K * F, nq] (the start, then F frames of each of its K steps)."""

    def record(state):
        return episode_plot.record_step(state), state.sim.backend.frames

    (steps, frames), running = episode_plot.run_trace(
        env, env_params, agent, episodes, record, seed, deterministic
    )
    traces = episode_plot.traces_from(steps, running, np.asarray(episodes))
    qpos = []
    for i, trace in enumerate(traces):
        count = len(trace.poses) - 1
        start = frames[0, i, -1:]  # the standing pose after reset
        qpos.append(np.concatenate([start, frames[1 : count + 1, i].reshape(-1, frames.shape[-1])]))
    return traces, qpos


def scene_model(robot: str, boxes: np.ndarray) -> mujoco.MjModel:
    """The robot's model with every obstacle row of ``boxes`` ([N, 4] or [N, 6], padding
    left out) as a visual geom in the world (no collisions: it is only drawn)."""
    spec = mujoco.MjSpec.from_file(str(robot_model.model_path(robot)))
    rows = as_rows(np.asarray(boxes, np.float32))
    half_height = 0.5 * WALL_HEIGHT
    for k, row in enumerate(rows[~is_padding(rows)]):
        centre = [0.5 * (row[0] + row[2]), 0.5 * (row[1] + row[3]), half_height]
        half = [0.5 * (row[2] - row[0]), 0.5 * (row[3] - row[1])]
        cylinder = row[5] == KIND_CYLINDER
        geom = spec.worldbody.add_geom(
            name=f"obstacle{k}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER if cylinder else mujoco.mjtGeom.mjGEOM_BOX,
            pos=centre,
            size=[half[0], half_height, 0.0] if cylinder else [half[0], half[1], half_height],
            quat=[np.cos(row[4] / 2), 0.0, 0.0, np.sin(row[4] / 2)],
            rgba=list(OBSTACLE_RGBA),
        )
        geom.contype = 0
        geom.conaffinity = 0
    spec.worldbody.add_light(pos=[0.0, 0.0, 6.0], dir=[0.0, 0.0, -1.0], diffuse=[0.6] * 3)
    model = spec.compile()
    # The parked wall slots, 10 km away, would set the model's extent and with it the
    # camera's near plane (a fraction of it): size the view to a scene instead.
    model.stat.extent = SCENE_EXTENT
    return model


def render_qpos(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    width: int = 480,
    height: int = 360,
    distance: float = 3.5,
    elevation: float = -35.0,
) -> list[np.ndarray]:
    """[height, width, 3] uint8 frames of ``model`` at each row of ``qpos`` ([T, nq]),
    seen by a camera that tracks the trunk from ``distance`` m above and behind its
    start heading (``elevation`` degrees)."""
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must be [T, {model.nq}] for this model, got {qpos.shape}")
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_model.TRUNK_BODY)
    camera.distance, camera.elevation = distance, elevation
    w, z = qpos[0, 3], qpos[0, 6]
    camera.azimuth = float(np.degrees(2.0 * np.arctan2(z, w)))  # behind the start heading
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            frames.append(renderer.render().copy())
    return frames


def write_gif(frames: list[np.ndarray], path: str | Path, fps: float) -> Path:
    """Writes ``frames`` as a looping GIF at ``fps`` frames per second."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
    )
    return path
