"""MJX dynamic-backend throughput: physics and navigation steps/s, compile time.

``python -m legnav_jax.bench dynamic [--robots spot] [--batch-sizes 1024,4096,8192]
[--nav-steps 2] [--nav-dt 1.0] [--repeats 3] [--walk-first 0] [--split val]
[--controller raibert] [--measured-model PATH.xml --no-self-collisions] [--linesearch auto]
[--profile DIR]``

Each measurement is one jitted ``lax.scan`` of ``--nav-steps`` vmapped ``move`` calls
(each ``--nav-dt`` s, 1 s as in navigation: controller ticks and MJX physics substeps),
timed as the median of ``--repeats`` runs after the compiling one, of robots that start
at the split's episode starts among their scene's walls, with uniformly random commands within the
robot's velocity limits. The robots start standing; ``--walk-first N`` walks them N
runs of the same program first (untimed, new commands each), so that the timed runs are of
robots already walking, as most of an evaluation's steps are: a walking robot near walls
needs more solver iterations than a standing one, and a vmapped batch pays its slowest
robot's (the row's ``start_speed`` is the robots' mean horizontal trunk speed where the
timing starts, m/s). Physics steps/s counts every env's MJX steps; ms per physics
step is the wall time of one step of the whole batch (what a batch of robots waits for:
the number to compare across batch sizes when the GPU is not the limit but the number of
kernels and loop trips of a step). The device description records ``XLA_FLAGS``.

``--profile DIR`` records one more run per row with ``jax.profiler.trace`` (a Perfetto
and a Chrome trace in a folder of DIR named after the row) and adds its summary to the
row: the costliest kernels, how many kernels ran a physics step, and ``busy_share``, the
device time of the kernels over the run's wall time. A share far below 1 says the batch
waits on launches and on loop conditions read back to the host, not on arithmetic: more
robots then cost little more, and fewer kernels a step (CUDA graphs, fewer loop trips)
is what speeds it up. Keep such a run short (``--nav-dt 0.04``): every kernel is an
event of the trace. With
``--measured-model`` the robot is a user's MJCF (``legnav_jax.robot_model.external``),
with its own timestep and solver settings, which the row reports.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from legnav_jax import robots
from legnav_jax.bench.common import (
    block,
    time_compiled_output,
    trace_table,
    traced_run,
    write_result,
)
from legnav_jax.envs import dynamic, mjx_linesearch


def _starts(robot: str, split: str, batch_size: int):
    """[B, 48, 4] boxes and [B, 3] start poses from the split's episodes (cycled)."""
    from legnav_jax.scenes import dataset

    scenes, episodes = dataset.load_split(split, robots.load(robot))
    idx = jnp.arange(batch_size) % episodes.num_episodes
    return scenes.boxes[episodes.scene[idx]], episodes.start[idx]


def measure(
    robot: str,
    controller: str,
    batch_size: int,
    nav_steps: int,
    split: str,
    config: dynamic.DynamicConfig,
    seed: int = 0,
    repeats: int = 3,
    profile_dir: Path | None = None,
    walk_first: int = 0,
) -> dict:
    """Throughput and compile times of one (robot, batch size), timed after the robots
    walked ``walk_first`` untimed runs; with ``profile_dir``, also the summary of one
    profiled run (:func:`profile_run`) under ``row["profile"]``."""
    backend = dynamic.make(robot, controller, config)
    params = backend.default_params()
    boxes, starts = _starts(robot, split, batch_size)
    keys = jax.random.split(jax.random.key(seed), batch_size)
    init = jax.jit(jax.vmap(backend.init, (None, 0, 0, 0)))
    t0 = time.perf_counter()
    state = block(init(params, keys, boxes, starts))
    init_compile_s = time.perf_counter() - t0
    limits = jnp.asarray(robots.load(robot).velocity_limits)

    def rollout(params, state, key):
        def body(state, step_key):
            v = jax.random.uniform(step_key, (batch_size, 3), minval=-1.0, maxval=1.0) * limits
            move_keys = jax.random.split(step_key, batch_size)
            state, motion = jax.vmap(backend.move, (None, 0, 0, 0))(params, state, v, move_keys)
            return state, (motion.fell, motion.collided, motion.invalid)

        return jax.lax.scan(body, state, jax.random.split(key, nav_steps))

    run = jax.jit(rollout)
    key = jax.random.key(seed + 1)
    compile_s = None  # the first run's, compilation included
    for k in range(walk_first):
        t0 = time.perf_counter()
        state = block(run(params, state, jax.random.fold_in(key, k + 1)))[0]
        if k == 0:
            compile_s = time.perf_counter() - t0
    start_speed = float(jnp.mean(jnp.linalg.norm(state.data.qvel[:, :2], axis=-1)))
    run_args = (params, state, key)
    (_, (fell, collided, invalid)), first_s, run_s = time_compiled_output(
        run, *run_args, repeats=repeats
    )
    compile_s = first_s if compile_s is None else compile_s
    nav = batch_size * nav_steps
    physics_steps = nav_steps * backend.physics_steps_per_move
    profile = {}
    if profile_dir is not None:
        name = f"{robot}_{batch_size}_{config.linesearch}"
        profile = {"profile": profile_run(run, run_args, profile_dir / name, physics_steps)}
    return {
        "robot": robot,
        "controller": controller,
        "batch_size": batch_size,
        "nav_steps": nav_steps,
        "nav_dt": config.nav_dt,
        "repeats": repeats,
        "walked_s": walk_first * nav_steps * config.nav_dt,
        "start_speed": start_speed,
        "physics_steps_per_nav_step": backend.physics_steps_per_move,
        "wall_slots": len(backend.robot.wall_ids),
        "model": config.model_file or "project",
        "physics_dt": backend.robot.physics_dt,
        "solver_iterations": int(backend.robot.mj_model.opt.iterations),
        "ls_iterations": int(backend.robot.mj_model.opt.ls_iterations),
        "linesearch": mjx_linesearch.resolve(
            config.linesearch, int(backend.robot.mj_model.opt.ls_iterations)
        ),
        "init_compile_s": round(init_compile_s, 3),
        "compile_s": round(compile_s, 3),
        "run_s": round(run_s, 4),
        "nav_steps_per_s": nav / run_s,
        "physics_steps_per_s": nav * backend.physics_steps_per_move / run_s,
        "ms_per_physics_step": 1e3 * run_s / physics_steps,
        "fell_fraction": float(jnp.mean(fell)),
        "collided_fraction": float(jnp.mean(collided)),
        "invalid_fraction": float(jnp.mean(invalid)),
        **profile,
    }


def profile_run(fn, args: tuple, directory: Path, physics_steps: int) -> dict:
    """One more run of ``fn(*args)`` traced into ``directory``
    (:func:`~legnav_jax.bench.common.traced_run`): its summary, with ``busy_share``
    (kernel time / wall time) and ``kernels_per_physics_step``."""
    _, summary = traced_run(fn, *args, directory=directory)
    return {
        **summary,
        "busy_share": summary["total_ms"] / summary["wall_ms"],
        "kernels_per_physics_step": summary["count"] / physics_steps,
    }


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def main(argv: list[str]) -> None:
    on_gpu = jax.default_backend() == "gpu"
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.bench dynamic")
    parser.add_argument("--robots", default="spot", help="comma-separated robot names")
    parser.add_argument("--controller", default="raibert")
    parser.add_argument(
        "--batch-sizes",
        type=_ints,
        default=[1024, 4096, 8192] if on_gpu else [8],
        help="comma-separated batch sizes",
    )
    parser.add_argument("--nav-steps", type=int, default=2, help="moves per timed run")
    defaults = dynamic.DynamicConfig()
    parser.add_argument(
        "--nav-dt",
        type=float,
        default=defaults.nav_dt,
        help="seconds of one move (navigation's 1 s; shorter to time a slow model sooner)",
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed runs after compiling")
    parser.add_argument(
        "--walk-first",
        type=int,
        default=0,
        metavar="N",
        help="untimed runs the robots walk before the timed ones (0: timed from standing)",
    )
    parser.add_argument("--split", default="val")
    parser.add_argument(
        "--iterations", type=int, default=defaults.solver_iterations, help="MJX solver iterations"
    )
    parser.add_argument(
        "--ls-iterations",
        type=int,
        default=defaults.ls_iterations,
        help="MJX line-search iterations",
    )
    parser.add_argument(
        "--measured-model",
        help="a user's MJCF of the robot instead of the project's (it keeps its own "
        "timestep and solver iterations)",
    )
    parser.add_argument(
        "--no-self-collisions",
        action="store_true",
        help="--measured-model: its parts never collide with each other",
    )
    parser.add_argument(
        "--linesearch",
        default="auto",
        help="comma-separated line searches to time, each of "
        f"{', '.join(mjx_linesearch.LINESEARCHES)} (legnav_jax.envs.mjx_linesearch)",
    )
    parser.add_argument(
        "--profile",
        default=None,
        metavar="DIR",
        help="trace one more run per row into DIR (keep it short: --nav-dt 0.04)",
    )
    parser.add_argument("--out", default=None, help="JSON path (default experiments/results/)")
    args = parser.parse_args(argv)
    if args.nav_steps < 1:
        raise SystemExit("--nav-steps must be positive")
    if args.repeats < 1:
        raise SystemExit("--repeats must be positive")
    if args.walk_first < 0:
        raise SystemExit(f"--walk-first must be >= 0, got {args.walk_first}")
    if not args.nav_dt > 0:
        raise SystemExit(f"--nav-dt must be positive, got {args.nav_dt}")
    if args.profile and Path(args.profile).exists() and not Path(args.profile).is_dir():
        raise SystemExit(f"--profile {args.profile}: a file is there; name a folder")
    linesearches = [x for x in args.linesearch.split(",") if x]
    unknown = [x for x in linesearches if x not in mjx_linesearch.LINESEARCHES]
    if unknown or not linesearches:
        raise SystemExit(
            f"--linesearch {args.linesearch!r}: each must be one of "
            f"{', '.join(mjx_linesearch.LINESEARCHES)}"
        )
    rows = []
    for linesearch in linesearches:
        config = dynamic.DynamicConfig(
            solver_iterations=args.iterations,
            ls_iterations=args.ls_iterations,
            model_file=args.measured_model,
            self_collisions=not args.no_self_collisions,
            linesearch=linesearch,
            nav_dt=args.nav_dt,
        )
        for robot in [r for r in args.robots.split(",") if r]:
            for batch_size in args.batch_sizes:
                row = measure(
                    robot,
                    args.controller,
                    batch_size,
                    args.nav_steps,
                    args.split,
                    config,
                    repeats=args.repeats,
                    profile_dir=Path(args.profile) if args.profile else None,
                    walk_first=args.walk_first,
                )
                if "profile" in row:
                    p = row["profile"]
                    print(
                        f"{robot} {batch_size} {linesearch}: kernels {p['total_ms']:.1f} ms of "
                        f"{p['wall_ms']:.1f} ms wall (busy {p['busy_share']:.0%}), "
                        f"{p['kernels_per_physics_step']:.0f} kernels a physics step"
                    )
                    print(trace_table(p, "kinds"))
                print(json.dumps(row))
                rows.append(row)
    path = write_result("dynamic", {"args": vars(args), "results": rows}, args.out)
    print(f"wrote {path}")
