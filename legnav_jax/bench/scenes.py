"""Scene loading: a split's load cold and warm, per geodesic field, and the device lookup.

``python -m legnav_jax.bench scenes [--split val --robot spot --num-scenes N]
[--scenes families:rooms,maze --workers W --tag T]`` writes
``experiments/results/bench_scenes_<split>_<robot>[_<tag>]_<device>.json``: thousands of
generated training scenes are host work (layouts, episodes, Dijkstra fields) spread over
``--workers`` CPU processes (default: one per core), then one bank on the device.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import jax
import numpy as np

from legnav_jax import robots
from legnav_jax.bench.common import time_compiled, write_result
from legnav_jax.scenes import dataset, geodesic, grid, io, workers


def run(args: argparse.Namespace) -> None:
    """Times a split's load cold and warm, per field, and the device lookup."""
    robot = robots.load(args.robot)
    kwargs = dict(
        scenes=args.scenes,
        num_scenes=args.num_scenes,
        episodes_per_scene=args.episodes_per_scene,
        workers=args.workers,
    )
    previous = os.environ.get("LEGNAV_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["LEGNAV_CACHE"] = cache
        try:
            t0 = time.perf_counter()
            bank, episodes = dataset.load_split(args.split, robot, **kwargs)
            jax.block_until_ready(bank.geodesic)
            cold_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            bank, episodes = dataset.load_split(args.split, robot, **kwargs)
            jax.block_until_ready(bank.geodesic)
            warm_s = time.perf_counter() - t0
        finally:
            if previous is None:
                os.environ.pop("LEGNAV_CACHE")
            else:
                os.environ["LEGNAV_CACHE"] = previous
    lay = io.load_scenes(dataset.split_path(args.split))[0]
    free = grid.inflated_free(lay.boxes, lay.extent, robot.footprint.inscribed_radius)
    goals = np.asarray(episodes.goal[: args.fields_per_timing], np.float64)
    t0 = time.perf_counter()
    geodesic.distance_fields(free, goals, grid.RESOLUTION)
    field_s = (time.perf_counter() - t0) / len(goals)

    key = jax.random.PRNGKey(0)
    idx = jax.random.randint(key, (args.lookup_batch,), 0, bank.num_fields)
    xy = jax.random.uniform(key, (args.lookup_batch, 2), maxval=grid.MAX_EXTENT)
    fn = jax.jit(jax.vmap(geodesic.lookup_bank, (None, 0, 0)))
    compile_s, run_s = time_compiled(fn, bank, idx, xy)
    payload = {
        "split": args.split,
        "robot": args.robot,
        "scenes": args.scenes or "shipped",
        "workers": args.workers or workers.default_workers(bank.num_scenes),
        "cores": workers.available_cores(),
        "num_scenes": bank.num_scenes,
        "num_fields": bank.num_fields,
        "num_episodes": episodes.num_episodes,
        "load_cold_s": cold_s,
        "load_warm_s": warm_s,
        "field_s": field_s,
        "geodesic_bytes": int(bank.geodesic.nbytes),
        "lookup_batch": args.lookup_batch,
        "lookup_compile_s": compile_s,
        "lookups_per_s": args.lookup_batch / run_s,
    }
    print(payload)
    name = f"scenes_{args.split}_{args.robot}" + (f"_{args.tag}" if args.tag else "")
    print(f"wrote {write_result(name, payload)}")


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.bench scenes")
    parser.add_argument("--split", default="val", choices=list(dataset.SPLITS))
    parser.add_argument("--robot", default="spot")
    parser.add_argument("--num-scenes", type=int, default=None)
    parser.add_argument("--scenes", default=None, help="e.g. families:rooms,maze or a path")
    parser.add_argument("--workers", type=int, default=None, help="CPU processes (default: auto)")
    parser.add_argument("--tag", default="", help="suffix of the result's name")
    parser.add_argument("--episodes-per-scene", type=int, default=None)
    parser.add_argument("--fields-per-timing", type=int, default=10)
    parser.add_argument("--lookup-batch", type=int, default=4096)
    run(parser.parse_args(argv))
