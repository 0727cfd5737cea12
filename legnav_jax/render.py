"""Draws PointNav episodes top-down: the scene, the goal's geodesic field and shortest
path, the robot's trajectory, its collisions and falls.

    python -m legnav_jax.render --checkpoint RUN --episodes 0,17 [--sim dynamic ...]
    python -m legnav_jax.render --planner oracle --robot a1 --episodes 3 --out DIR

The episodes run as ``python -m legnav_jax.eval`` runs them with ``--seeds 1`` (the
same resets and keys; any simulator, noise, controller, measured model or scene set its
flags name) and are drawn by :mod:`legnav_jax.episode_plot`, one PNG each. With
``--sim dynamic --video FPS`` each episode is also rendered by MuJoCo off screen
(:mod:`legnav_jax.video`) into ``episode_<k>.gif``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

# MuJoCo picks its OpenGL platform when first imported: off screen (EGL) unless the user
# chose one, so --video renders on a machine without a display.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from legnav_jax import episode_plot  # noqa: E402
from legnav_jax import eval as eval_lib  # noqa: E402


def _parser() -> argparse.ArgumentParser:
    p = eval_lib._parser()
    p.prog = "python -m legnav_jax.render"
    p.description = __doc__.split("\n")[0]
    p.add_argument("--episodes", default="0", help="comma-separated episode indices of the split")
    p.add_argument(
        "--video",
        type=int,
        metavar="FPS",
        help="--sim dynamic: also write each episode as a GIF of FPS frames per second of "
        "motion, rendered by MuJoCo off screen (MUJOCO_GL=egl)",
    )
    for action in p._actions:
        if action.dest == "out":
            action.help = "folder of the pictures (default runs/render_<what>_<robot>_<split>)"
    return p


def main(argv: Sequence[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    try:
        if args.advisor:
            raise ValueError("render does not draw advised episodes yet; leave out --advisor")
        if args.video is not None and args.video < 1:
            raise ValueError(f"--video takes frames per second >= 1, got {args.video}")
        s = eval_lib.setup(args)
        total = s.env.num_episodes(s.env_params)
        episodes = np.asarray([int(e) for e in args.episodes.split(",")], np.int32)
        bad = episodes[(episodes < 0) | (episodes >= total)]
        if bad.size:
            raise ValueError(
                f"episodes {bad.tolist()} are not in [0, {total}) of split {args.split}"
            )
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e
    what = args.planner or Path(args.checkpoint).name
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / f"render_{what}_{s.config.robot}_{args.split}"
    )
    if args.video:
        traces, _, videos = write_videos(s, episodes, args.video, out, args.deterministic)
    else:
        traces, videos = (
            episode_plot.trace_episodes(
                s.env, s.env_params, s.agent, episodes, deterministic=args.deterministic
            ),
            [],
        )
    for path, trace in zip(
        episode_plot.write_pictures(s.env, s.env_params, traces, out), traces, strict=True
    ):
        m = trace.metrics
        print(
            f"episode {trace.episode}: success {m['success']:.0f}, SPL {m['spl']:.3f}, "
            f"{m['episode_length']:.0f} steps, {m['collisions']:.0f} collisions -> {path}"
        )
    for path in videos:
        print(f"video -> {path}")


def write_videos(
    s: eval_lib.Setup,
    episodes: np.ndarray,
    fps: int,
    out: Path,
    deterministic: bool = False,
    size: tuple[int, int] = (480, 360),
) -> tuple[list[episode_plot.EpisodeTrace], list[np.ndarray], list[Path]]:
    """Runs the episodes of the MJX setup ``s`` once (:func:`legnav_jax.video.
    record_episodes`) and writes each as ``out/episode_<k>.gif`` at ``fps`` frames per
    second of motion, ``size`` (width, height) pixels; returns their traces, their [T, nq]
    frames and the GIFs' paths."""
    from legnav_jax import video

    env = video.with_frames(s.env, fps)
    traces, qpos = video.record_episodes(
        env, s.env_params, s.agent, episodes, deterministic=deterministic
    )
    scenes = np.asarray(s.env_params.episodes.scene)
    paths = []
    for episode, q in zip(episodes, qpos, strict=True):
        boxes = np.asarray(s.env_params.scenes.boxes[scenes[episode]])
        frames = video.render_qpos(video.scene_model(s.config.robot, boxes), q, *size)
        paths.append(video.write_gif(frames, out / f"episode_{episode}.gif", fps))
    return traces, qpos, paths


if __name__ == "__main__":
    main()
