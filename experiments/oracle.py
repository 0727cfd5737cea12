"""The geodesic oracle on val episodes: is PointNav solvable in a simulator?

    python experiments/oracle.py --robot spot [--sim dynamic --controller raibert]
        [--num-scenes N] [--guide-margin M] [--out RESULT.json]

Runs every episode of the first ``--num-scenes`` val scenes (default all 110, 1,100
episodes) once with the scripted oracle (``legnav_jax.planners.oracle``), all in parallel
and without actuation noise, and prints success, SPL, falls, collision steps and episode
length; ``--out`` also writes them as JSON, with the device that ran them. The oracle
follows the task's geodesic field, or, with ``--guide-margin M``, a field with M m more
clearance than the footprint's inscribed radius where one exists (the default for Spot,
0.1 m, keeps its 1.1 m body out of gaps it cannot turn in; 0 follows the task's field).
"""

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax import robots
from legnav_jax.bench.common import write_result
from legnav_jax.planners.oracle import GUIDE_MARGINS, guide_fields, run_episodes
from legnav_jax.tasks.pointnav import PointNavConfig, make_env


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", default="spot", choices=robots.names())
    parser.add_argument("--sim", default="kinematic", choices=("kinematic", "dynamic"))
    parser.add_argument("--controller", default="raibert", help="MJX controller (--sim dynamic)")
    parser.add_argument("--num-scenes", type=int, default=None, help="first N val scenes")
    parser.add_argument(
        "--guide-margin",
        type=float,
        default=None,
        help=f"m; default {GUIDE_MARGINS} by robot, 0 for the others",
    )
    parser.add_argument("--out", type=Path, default=None, help="JSON result file")
    args = parser.parse_args(argv)
    if args.num_scenes is not None and args.num_scenes < 1:
        parser.error(f"--num-scenes must be >= 1, got {args.num_scenes}")
    margin = args.guide_margin
    if margin is None:
        margin = GUIDE_MARGINS.get(args.robot, 0.0)
    if margin < 0:
        parser.error(f"--guide-margin must be >= 0 m, got {margin}")

    config = PointNavConfig(
        robot=args.robot,
        sim=args.sim,
        controller=args.controller,
        split="val",
        num_scenes=args.num_scenes,
    )
    env, params = make_env(config)
    guide = None
    if margin > 0:
        guide = jnp.asarray(guide_fields(params, env.robot.footprint.inscribed_radius + margin))
    episodes = jnp.arange(params.episodes.num_episodes, dtype=jnp.int32)
    m = jax.device_get(jax.jit(run_episodes, static_argnums=0)(env, params, episodes, guide))
    result = {
        "oracle": "geodesic",
        "robot": args.robot,
        "sim": args.sim,
        "controller": args.controller if args.sim == "dynamic" else None,
        "split": "val",
        "episodes": int(episodes.shape[0]),
        "guide_margin_m": margin,
        **{
            name: float(np.mean(getattr(m, name)))
            for name in ("success", "spl", "fell", "collisions", "episode_length")
        },
    }
    where = f"{args.sim}" + (f"/{args.controller}" if args.sim == "dynamic" else "")
    print(
        f"{args.robot} {where}, {result['episodes']} val episodes: "
        f"success {result['success']:.3f}, SPL {result['spl']:.3f}, "
        f"fell {result['fell']:.3f}, collision steps/episode {result['collisions']:.2f}, "
        f"length {result['episode_length']:.1f}"
    )
    if args.out is not None:
        print(f"wrote {write_result('oracle', result, args.out)}")


if __name__ == "__main__":
    main()
