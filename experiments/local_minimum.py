"""Seed 001's supplementary Figure 1: a cost map's local minimum that a wheeled base cannot
leave and a legged robot's swaying gait can.

    python experiments/local_minimum.py [--out experiments/results/local_minimum_cpu]
        [--seeds 4] [--seconds 80] [--walkers locobot,a1_raibert[,a1_rma]]
        [--ground none|rough|slippery|payload] [--planners costmap,visual]

A room with a U-shaped alcove that opens towards the start, the goal behind it: the
straight line to the goal runs into the alcove. Two planners over the same depth-built map
(10 Hz, the seed's heading law): ``costmap`` (:mod:`legnav_jax.planners.costmap`, greedy
descent of a straight-line-distance + obstacle-cost potential, as the seed's figure
shows) and ``visual`` (the project's planner, which descends an Eikonal distance field
and has no local minima). Three walkers in MJX: LoCoBot (``--sim wheeled``, exact wheel
control), A1 on the Raibert trot and A1 on the RMA walking policy (the seed's, trained on
an H100: ``experiments/results/rma_a1_h100/``), each from ``--seeds`` starts
spread across the room's entrance. Writes ``local_minimum.json`` (success, time, final
distance to the goal) and ``local_minimum.png`` (the trajectories on the potential the
greedy planner descends, computed from the true walls).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from legnav_jax import episode_plot, robots
from legnav_jax.control import rma
from legnav_jax.planners import costmap, mapping
from legnav_jax.planners import registry as planners
from legnav_jax.scenes import dataset, grid
from legnav_jax.scenes.layout import Layout
from legnav_jax.tasks.pointnav import PointNavConfig, make_env

EXTENT = (9.0, 6.0)
GOAL = np.array([8.0, 3.0], np.float32)
WALLS = np.array(
    [
        [0.0, 0.0, 9.0, 0.1],  # outer walls
        [0.0, 5.9, 9.0, 6.0],
        [0.0, 0.0, 0.1, 6.0],
        [8.9, 0.0, 9.0, 6.0],
        [5.5, 1.2, 5.7, 4.8],  # the alcove's back, across the line to the goal
        [3.8, 1.2, 5.7, 1.4],  # and its two sides, open towards the start
        [3.8, 4.6, 5.7, 4.8],
    ],
    np.float32,
)
"""A 9 m x 6 m room; the alcove (1.7 m deep, 3.2 m wide inside) between start and goal."""

WALKERS = {
    "locobot": ("locobot", "wheeled", "raibert"),
    "a1_raibert": ("a1", "dynamic", "raibert"),
    "a1_rma": ("a1", "dynamic", "rma"),
}
"""Robot, simulator and walking controller of each run (the wheeled backend has its own
wheel PD and ignores the controller)."""
RMA_WEIGHTS = "experiments/results/rma_a1_h100/rma_policy.msgpack"
PLANNERS = ("costmap", "visual")


def layout() -> Layout:
    return Layout(boxes=WALLS, extent=EXTENT, seed=0)


def starts(count: int) -> np.ndarray:
    """[count, 3] starts facing the goal, spread across the alcove's mouth."""
    ys = np.linspace(2.4, 3.6, count) if count > 1 else np.array([3.0])
    return np.stack([np.full(count, 1.5), ys, np.zeros(count)], -1).astype(np.float32)


def true_potential(robot: robots.Robot, config: costmap.CostmapConfig) -> np.ndarray:
    """[H, W] the greedy planner's potential with every wall known (what its map tends to)."""
    shape = config.planner.map.shape
    occupied = grid.occupancy(WALLS, EXTENT, config.planner.map.resolution, shape)
    log_odds = jnp.where(jnp.asarray(occupied), 10.0, -10.0)
    radius = robot.footprint.inscribed_radius + config.planner.margin
    cost = mapping.cost_map(log_odds, radius, config.planner.map)
    field = costmap.potential(
        cost, jnp.asarray(GOAL), config.planner.map.resolution, config.obstacle_weight
    )
    return np.asarray(field)


def run(walker: str, planner: str, count: int, seconds: float, ground: str = "none") -> dict:
    """One walker (:data:`WALKERS`) and planner from ``count`` starts on ``ground`` (a
    randomisation of :data:`legnav_jax.envs.factors.RANDOMIZATIONS`: ``rough`` gives a
    height field and a noisier gait); returns metrics and trajectories."""
    name, sim, controller = WALKERS[walker]
    robot = robots.load(name)
    bank, episodes = dataset.hand_made_bank(layout(), robot, starts(count), GOAL)
    config = PointNavConfig(
        robot=name,
        sim=sim,
        controller=controller,
        control_dt=costmap.CONTROL_DT,
        randomization=ground,
    )
    env, params = make_env(config, bank, episodes)
    # The episode's time limit: ``seconds`` instead of Table 1's.
    nav = dataclasses.replace(env.robot.nav, max_steps=round(seconds))
    env = dataclasses.replace(env, robot=dataclasses.replace(env.robot, nav=nav))
    agent = planners.make(planner, env, params)
    started = time.perf_counter()
    traces = episode_plot.trace_episodes(env, params, agent, np.arange(count), deterministic=True)
    wall = time.perf_counter() - started
    rows = []
    for trace in traces:
        final = trace.poses[-1]
        rows.append(
            {
                "success": trace.metrics["success"],
                "spl": trace.metrics["spl"],
                "seconds": trace.metrics["episode_length"] * costmap.CONTROL_DT,
                "final_distance": float(np.hypot(*(final[:2] - GOAL))),
                "fell": trace.fell,
            }
        )
    return {
        "walker": walker,
        "robot": name,
        "sim": sim,
        "controller": controller,
        "planner": planner,
        "ground": ground,
        "episodes": rows,
        "success": float(np.mean([r["success"] for r in rows])),
        "wall_seconds": wall,
        "poses": [t.poses[:, :2].tolist() for t in traces],
    }


def plot(results: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    config = costmap.CostmapConfig()
    field = true_potential(robots.load("a1"), config)
    res = config.planner.map.resolution
    shown_planners = [p for p in PLANNERS if any(r["planner"] == p for r in results)]
    fig, axes = plt.subplots(
        1, len(shown_planners), figsize=(5.5 * len(shown_planners), 4), sharey=True, squeeze=False
    )
    for ax, planner in zip(axes[0], shown_planners, strict=True):
        shown = np.ma.masked_where(~np.isfinite(field), field)
        h, w = field.shape
        top = np.nanpercentile(np.where(np.isfinite(field), field, np.nan), 95)
        ax.imshow(shown, origin="lower", extent=(0, w * res, 0, h * res), vmax=top)
        for b in WALLS:
            ax.add_patch(Rectangle(b[:2], b[2] - b[0], b[3] - b[1], color="0.3"))
        colors = ("tab:red", "tab:orange", "tab:pink")
        for r, color in zip([r for r in results if r["planner"] == planner], colors, strict=False):
            for k, poses in enumerate(r["poses"]):
                p = np.asarray(poses)
                ax.plot(p[:, 0], p[:, 1], color=color, lw=1, label=r["walker"] if k == 0 else None)
        ax.plot(*GOAL, "w*", ms=12)
        ax.set_xlim(0, EXTENT[0])
        ax.set_ylim(0, EXTENT[1])
        ax.set_title(f"planner {planner}", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    ground = ", ".join(sorted({r.get("ground", "none") for r in results}))
    title = "greedy potential descent (colour: its potential)"
    if "visual" in shown_planners:
        title += " against the Eikonal planner"
    fig.suptitle(f"{title}; ground: {ground}", fontsize=10)
    fig.tight_layout()
    path = out / "local_minimum.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("experiments/results/local_minimum_cpu"))
    p.add_argument("--seeds", type=int, default=4, help="starts across the alcove's mouth")
    p.add_argument("--seconds", type=float, default=80.0, help="episode time limit")
    p.add_argument("--walkers", default="locobot,a1_raibert", help=f"of {', '.join(WALKERS)}")
    p.add_argument("--ground", default="none", help="randomisation: none, rough, slippery, ...")
    p.add_argument("--planners", default=",".join(PLANNERS), help=f"of {', '.join(PLANNERS)}")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    os.environ.setdefault(rma.WEIGHTS_ENV, RMA_WEIGHTS)
    for walker in args.walkers.split(","):
        for planner in args.planners.split(","):
            r = run(walker, planner, args.seeds, args.seconds, args.ground)
            results.append(r)
            print(f"{walker:<11} {planner:<8} success {r['success']:.2f} "
                  f"final distance {[round(e['final_distance'], 2) for e in r['episodes']]} "
                  f"({r['wall_seconds']:.0f} s)", flush=True)  # fmt: skip
    (args.out / "local_minimum.json").write_text(json.dumps({"runs": results}, indent=1))
    print(f"wrote {args.out / 'local_minimum.json'} and {plot(results, args.out)}")


if __name__ == "__main__":
    main()
