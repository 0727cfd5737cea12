"""Velocity tracking and falls of the walking controllers across conditions.

``python -m legnav_jax.bench rma_tracking --robot a1 --rma runs/rma_a1
[--robust runs/rma_a1_robust] [--controllers raibert,mpc] [--commands seed,nav]
[--episodes 32] [--seconds 20]``

Conditions: flat ground, rough ground (terrain scale 0.05 and 0.15 m), a low friction
(0.2), the heaviest payload of the seed's range (6 kg), and their combinations; motors
at full strength, the payload at the trunk's centre. Every controller sees the same
piecewise command schedule: a new command every ``hold`` seconds, drawn from the RMA
training ranges (``seed``: the seed's, Froude-scaled) or within the robot's Table 1
navigation limits (``nav``: what PointNav asks of a controller), forward and turning.

The learned policies run in the locomotion task (the environment they trained in):
RMA (z-hat from the adaptation module), the expert (true z from e_t) and the robust
baseline (no z). Raibert and MPC run in the MJX navigation backend on open ground, with
the same factors. For both, a window's velocity is the trunk's displacement over 1 s in
the heading frame at its start; the first window after a command change is a warm-up.
Reported: the mean |error| of vx and wz over the windows walked, in % of the command
range, and falls per 100 s of walking (a fall ends that robot's episode).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax import robots
from legnav_jax.agents.rma import policies
from legnav_jax.bench.common import device_info, write_result
from legnav_jax.control import rma
from legnav_jax.envs import command_rollout, dynamic, mjx_robot
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs.factors import Factors
from legnav_jax.envs.wrappers import VmapEnv
from legnav_jax.tasks import locomotion

CONDITIONS: dict[str, dict[str, float]] = {
    "flat": {},
    "rough_0.05": {"terrain_scale": 0.05},
    "rough_0.15": {"terrain_scale": 0.15},
    "low_friction": {"friction": 0.2},
    "heavy_payload": {"payload": 6.0},
    "rough_0.15+low_friction": {"terrain_scale": 0.15, "friction": 0.2},
    "rough_0.15+heavy_payload": {"terrain_scale": 0.15, "payload": 6.0},
    "low_friction+heavy_payload": {"friction": 0.2, "payload": 6.0},
    "rough_0.15+low_friction+heavy_payload": {
        "terrain_scale": 0.15,
        "friction": 0.2,
        "payload": 6.0,
    },
}
"""Benchmark conditions: fixed factor values (the others nominal)."""

WINDOW_S = 1.0
"""Seconds per measured window."""


def condition_factors(names: list[str], episodes: int) -> Factors:
    """The factors of every benchmark robot: ``episodes`` per condition, leaves [C E, ...]."""
    nominal = factors_lib.nominal_factors()
    rows = []
    for name in names:
        values = {k: jnp.asarray(v, jnp.float32) for k, v in CONDITIONS[name].items()}
        rows.append(nominal.replace(**values))
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *rows)
    return jax.tree_util.tree_map(lambda x: jnp.repeat(x, episodes, axis=0), stacked)


def command_schedule(
    key: jax.Array, kind: str, env: locomotion.Locomotion, episodes: int, windows: int, hold: int
) -> np.ndarray:
    """[E, W, 2] (vx, wz) per window, a new draw every ``hold`` windows."""
    draws = -(-windows // hold)
    keys = jax.random.split(key, episodes * draws)
    if kind == "seed":
        cmd = jax.vmap(lambda k: locomotion.sample_command(env.config.commands, env.speed, k))(keys)
    elif kind == "nav":
        limits = robots.load(env.config.robot).velocity_limits
        u = jax.vmap(lambda k: jax.random.uniform(k, (2,)))(keys)
        cmd = jnp.stack([u[:, 0] * limits[0], (2 * u[:, 1] - 1) * limits[2]], -1)
    else:
        raise ValueError(f"unknown command set {kind!r}; use seed or nav")
    cmd = np.asarray(cmd).reshape(episodes, draws, 2)
    return np.repeat(cmd, hold, axis=1)[:, :windows].astype(np.float32)


def window_velocity(poses: np.ndarray) -> np.ndarray:
    """[E, W, 2] (vx, wz) of every window from trunk poses [E, W + 1, 3]."""
    v = command_rollout.body_velocity(poses, WINDOW_S)
    return v[..., [0, 2]]


def score(
    schedule: np.ndarray, velocity: np.ndarray, fell: np.ndarray, ranges: tuple[float, float]
) -> dict[str, float]:
    """Tracking error (% of each axis' command range) over the walked windows after
    each command's warm-up, and falls per 100 s walked.

    Args:
      schedule: [E, W, 2] commands; velocity: [E, W, 2] measured; fell: [E, W] bool, the
        robot fell during the window; ranges: widths of the (vx, wz) command ranges.
    """
    walking = np.cumsum(fell, axis=1) == 0  # windows before the first fall
    changed = np.concatenate(
        [np.ones_like(walking[:, :1]), np.any(schedule[:, 1:] != schedule[:, :-1], -1)], 1
    )
    counted = walking & ~changed
    error = np.abs(velocity - schedule)
    walked_s = WINDOW_S * (walking.sum() + fell.any(1).sum())
    out = {
        "falls_per_100s": float(100.0 * fell.any(1).sum() / max(walked_s, 1e-9)),
        "walked_s": float(walked_s),
        "windows": int(counted.sum()),
    }
    for i, axis in enumerate(("vx", "wz")):
        mean = error[..., i][counted].mean() if counted.any() else np.nan
        out[f"{axis}_error"] = float(mean)
        out[f"{axis}_error_pct"] = float(100.0 * mean / ranges[i])
    return out


def run_learned(
    env: locomotion.Locomotion,
    env_params: Any,
    agent: Any,
    schedule: np.ndarray,
    factors: Factors,
) -> tuple[np.ndarray, np.ndarray]:
    """Trunk poses [N, W + 1, 3] and falls [N, W] of ``agent`` in the locomotion task,
    robot i walking with ``factors`` [N] i under ``schedule`` [N, W, 2] i."""
    robots_, windows = schedule.shape[:2]
    per_window = round(WINDOW_S / env.config.policy_dt)
    batch = VmapEnv(env)

    def run(env_params, agent_params, schedule, factors):
        act = agent.make_policy(env_params, agent_params)
        keys = jax.random.split(jax.random.key(0), robots_)
        state = jax.vmap(env.start, (None, 0, 0))(env_params, keys, factors)
        carry = agent.initial_carry(robots_)

        def window(loop, command):
            state, carry, down = loop
            sim = state.sim.replace(command=command)
            state = state.replace(sim=sim, obs=state.obs.replace(command=command))

            def tick(loop, _):
                state, carry, down = loop
                carry, step = act(state.obs, carry, None, True)
                state = batch.step(env_params, state, jnp.clip(step.action, -1.0, 1.0))
                return (state, carry, down | (state.metrics.fell > 0)), None

            (state, carry, down_now), _ = jax.lax.scan(
                tick, (state, carry, jnp.zeros(robots_, bool)), None, length=per_window
            )
            pose = jax.vmap(mjx_robot.base_pose)(state.sim.data.qpos)
            return (state, carry, down | down_now), (pose, down_now)

        first = jax.vmap(mjx_robot.base_pose)(state.sim.data.qpos)
        _, (poses, fell) = jax.lax.scan(
            window, (state, carry, jnp.zeros(robots_, bool)), jnp.swapaxes(schedule, 0, 1)
        )
        poses = jnp.concatenate([first[None], poses], 0)
        return jnp.swapaxes(poses, 0, 1), jnp.swapaxes(fell, 0, 1)

    poses, fell = jax.jit(run)(env_params, agent.params, jnp.asarray(schedule), factors)
    return np.asarray(poses), np.asarray(fell)


def run_controller(
    robot: str,
    controller: str,
    schedule: np.ndarray,
    factors: Factors,
    size: float,
    max_height: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses [N, W + 1, 3] and falls [N, W] of a controller in the MJX backend on open
    ground (a height field of side ``size`` m, flat where a robot's terrain scale is 0),
    robot i with ``factors`` i, starting at the field's centre."""
    config = dynamic.DynamicConfig(
        walls=False,
        nav_dt=WINDOW_S,
        terrain_cells=int(np.ceil(size / 0.15)) + 1,
        terrain_size=size,
        terrain_max_height=max_height,
    )
    backend = dynamic.make(robot, controller, config)
    params = backend.default_params()
    commands = np.stack([schedule[..., 0], np.zeros_like(schedule[..., 0]), schedule[..., 1]], -1)
    start = jnp.array([0.5 * size, 0.5 * size, 0.0], jnp.float32)
    boxes = command_rollout.flat_ground_boxes()

    def run(commands, factors):
        state = jax.vmap(backend.init_with, (None, 0, None, None))(params, factors, boxes, start)
        move = command_rollout.batched_move(backend, params)
        _, motion = jax.lax.scan(move, state, jnp.swapaxes(commands, 0, 1))
        first = jax.vmap(backend.pose)(state)[None]
        poses = jnp.concatenate([first, motion.pose], 0)
        return jnp.swapaxes(poses, 0, 1), jnp.swapaxes(motion.fell | motion.invalid, 0, 1)

    poses, fell = jax.jit(run)(jnp.asarray(commands), factors)
    return np.asarray(poses), np.asarray(fell)


def learned_agents(weights_files: list[Path]) -> dict[str, Any]:
    """{name: agent} of the trained policies in the weights files (``rma`` and ``expert``
    from an RMA run's, ``robust`` from the baseline's)."""
    agents = {}
    for path in weights_files:
        agents.update(policies.agents_of(rma.read_weights(path)))
    return agents


def main(argv: list[str]) -> None:
    p = argparse.ArgumentParser(prog="python -m legnav_jax.bench rma_tracking")
    p.add_argument("--robot", default="a1", choices=robots.names_with("locomotion"))
    p.add_argument("--rma", type=Path, help="weights of python -m legnav_jax.rma train")
    p.add_argument("--robust", type=Path, help="weights of its --robust baseline")
    p.add_argument("--controllers", default="raibert,mpc", help="model-based controllers")
    p.add_argument("--commands", default="seed,nav", help="command sets (seed, nav)")
    p.add_argument("--conditions", default=",".join(CONDITIONS))
    p.add_argument("--episodes", type=int, default=32, help="robots per condition")
    p.add_argument("--seconds", type=int, default=20)
    p.add_argument("--hold", type=int, default=4, help="seconds each command is held")
    p.add_argument("--out", default=None, help="JSON path (default experiments/results/)")
    args = p.parse_args(argv)
    conditions = [c for c in args.conditions.split(",") if c]
    unknown = set(conditions) - set(CONDITIONS)
    if unknown:
        p.error(f"unknown conditions {sorted(unknown)}; known: {', '.join(CONDITIONS)}")
    agents = learned_agents([w for w in (args.rma, args.robust) if w is not None])
    env, env_params = locomotion.make_env(
        locomotion.LocomotionConfig(
            robot=args.robot,
            episode_seconds=float(args.seconds) + 1.0,
            commands=dataclasses.replace(locomotion.CommandRanges(), resample_prob=0.0),
        )
    )
    size, top = env.robot.config.terrain_size, env.robot.config.terrain_max_height
    factors = condition_factors(conditions, args.episodes)
    limits = robots.load(args.robot).velocity_limits
    controllers = [c for c in args.controllers.split(",") if c]
    rows = []
    for kind in [c for c in args.commands.split(",") if c]:
        one = command_schedule(jax.random.key(1), kind, env, args.episodes, args.seconds, args.hold)
        schedule = np.tile(one, (len(conditions), 1, 1))
        widths = (env.speed * 1.0, 1.2) if kind == "seed" else (limits[0], 2 * limits[2])
        for who in [*agents, *controllers]:
            t0 = time.perf_counter()
            if who in agents:
                poses, fell = run_learned(env, env_params, agents[who], schedule, factors)
            else:
                poses, fell = run_controller(args.robot, who, schedule, factors, size, top)
            wall = time.perf_counter() - t0
            velocity = window_velocity(poses)
            for c, name in enumerate(conditions):
                part = slice(c * args.episodes, (c + 1) * args.episodes)
                row = {
                    "commands": kind,
                    "condition": name,
                    "controller": who,
                    **score(schedule[part], velocity[part], fell[part], widths),
                    "wall_s": wall,
                }
                rows.append(row)
                print(
                    f"{kind:>4} {name:<38} {who:<8} vx {row['vx_error_pct']:5.1f}%  "
                    f"wz {row['wz_error_pct']:5.1f}%  falls/100 s {row['falls_per_100s']:5.2f}",
                    flush=True,
                )
    config = {**vars(args), "rma": str(args.rma), "robust": str(args.robust)}
    path = write_result(f"rma_tracking_{args.robot}", {"config": config, "rows": rows}, args.out)
    print(f"{device_info()['device_kind']}: written to {path}")
