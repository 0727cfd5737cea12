"""Draws PointNav episodes top-down: the scene, the goal's geodesic field and shortest
path, the robot's trajectory, its collisions and falls.

    python -m legnav_jax.render --checkpoint RUN --episodes 0,17 [--sim dynamic ...]
    python -m legnav_jax.render --planner oracle --robot a1 --episodes 3 --out DIR

The episodes run as ``python -m legnav_jax.eval`` runs them with ``--seeds 1`` (the
same resets and keys; any simulator, noise, controller, measured model or scene set its
flags name) and are drawn by :mod:`legnav_jax.episode_plot`, one PNG each.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from legnav_jax import episode_plot
from legnav_jax import eval as eval_lib


def _parser() -> argparse.ArgumentParser:
    p = eval_lib._parser()
    p.prog = "python -m legnav_jax.render"
    p.description = __doc__.split("\n")[0]
    p.add_argument("--episodes", default="0", help="comma-separated episode indices of the split")
    for action in p._actions:
        if action.dest == "out":
            action.help = "folder of the pictures (default runs/render_<what>_<robot>_<split>)"
    return p


def main(argv: Sequence[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    try:
        if args.advisor:
            raise ValueError("render does not draw advised episodes yet; leave out --advisor")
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
    traces = episode_plot.trace_episodes(
        s.env, s.env_params, s.agent, episodes, deterministic=args.deterministic
    )
    what = args.planner or Path(args.checkpoint).name
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / f"render_{what}_{s.config.robot}_{args.split}"
    )
    for path, trace in zip(
        episode_plot.write_pictures(s.env, s.env_params, traces, out), traces, strict=True
    ):
        m = trace.metrics
        print(
            f"episode {trace.episode}: success {m['success']:.0f}, SPL {m['spl']:.3f}, "
            f"{m['episode_length']:.0f} steps, {m['collisions']:.0f} collisions -> {path}"
        )


if __name__ == "__main__":
    main()
