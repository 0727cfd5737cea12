"""Velocity-tracking statistics of a low-level controller in the MJX backend.

``python -m legnav_jax.control.tracking --robot spot --controller raibert
--num-commands 1000 --out experiments/results/`` holds random body-velocity commands within
the robot's Table 1 limits for a few navigation steps each, in a batch on flat ground, and
writes:

- ``tracking_<robot>_<controller>.csv``: DESIGN.md's measured-data format, one row per 1 s
  step: ``episode, t, cmd_vx, cmd_vy, cmd_wz, vx, vy, wz`` (body frame at the start of
  the step; m/s, rad/s), the measured velocity being the step's mean (displacement over
  the step in the start heading frame, divided by its duration);
- ``tracking_<robot>_<controller>.json``: mean and std of the velocity error per axis,
  binned by commanded planar speed, over the steps after the warm-up;
- ``tracking_<robot>_<controller>.png``: the error against commanded speed per axis.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from legnav_jax import robots
from legnav_jax.discrepancy.log import MIN_STEPS, write_log
from legnav_jax.scenes.types import PAD_BOX

AXES = ("vx", "vy", "wz")


@struct.dataclass
class Rollout:
    """A batch of navigation-step rollouts.

    Attributes:
      poses: [B, S + 1, 3] (x, y, yaw) before the first and after every step.
      fell: [B, S] bool, the step ended in (or passed through) a fall.
      collided: [B, S] bool.
      invalid: [B, S] bool.
    """

    poses: jax.Array
    fell: jax.Array
    collided: jax.Array
    invalid: jax.Array


def batched_start(backend: Any, params: Any, boxes: jax.Array, batch: int) -> Any:
    """``batch`` copies of the backend state standing at the origin, batched on axis 0.

    Every leaf has the batch axis, so a scan over ``batched_move`` carries batched values
    from its first step. A vmapped function that scans ``move`` from an unbatched start
    instead makes jax's scan batching rule re-batch the traced MJX step until it finds
    which carries are batched (A1 + Raibert, 5 x 20 s on a 2-core CPU: tracing
    21.5 s -> 16.3 s, running 7.3 s -> 5.3 s).
    """
    key = jax.random.key(0)
    return jax.vmap(lambda _: backend.init(params, key, boxes, jnp.zeros(3, jnp.float32)))(
        jnp.arange(batch)
    )


def batched_move(backend: Any, params: Any) -> Callable[[Any, jax.Array], tuple[Any, Any]]:
    """``move`` of a batch: (states [B], commands [B, 3]) -> (states [B], Motion [B])."""
    key = jax.random.key(0)
    return jax.vmap(lambda state, v: backend.move(params, state, v, key))


def rollout(backend: Any, params: Any, boxes: jax.Array, commands: jax.Array) -> Rollout:
    """Runs commands [B, S, 3] (m/s, m/s, rad/s) from standing at the origin; jittable.

    Args:
      backend: a MotionBackend (e.g. ``legnav_jax.envs.dynamic.make(robot)``).
      params: its params, shared by the batch.
      boxes: [N, 4] scene boxes, shared by the batch.
      commands: [B, S, 3] velocity command of every step.

    Returns:
      The batch's Rollout.
    """
    batch = commands.shape[0]
    start = batched_start(backend, params, boxes, batch)
    _, motion = jax.lax.scan(batched_move(backend, params), start, jnp.swapaxes(commands, 0, 1))
    motion = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), motion)
    poses = jnp.concatenate([jnp.zeros((batch, 1, 3), jnp.float32), motion.pose], 1)
    return Rollout(poses, motion.fell, motion.collided, motion.invalid)


def flat_ground_boxes(count: int = 48) -> jax.Array:
    """[count, 4] scene boxes that are all padding: flat ground, no walls."""
    return jnp.asarray(np.tile(PAD_BOX, (count, 1)))


def rollout_in_chunks(
    backend: Any,
    make_commands: Callable[[jax.Array], jax.Array],
    num_episodes: int,
    batch: int,
    seed: int,
) -> tuple[np.ndarray, Rollout]:
    """Rolls out ``num_episodes`` on flat ground, one jitted batch of commands at a time.

    Args:
      backend: a MotionBackend; its default params are used.
      make_commands: key -> [batch, S, 3] commands of one chunk.
      num_episodes: episodes wanted; the last chunk's surplus is dropped.
      batch: episodes per chunk.
      seed: PRNG seed; chunk k draws its commands from the k-th split of it.

    Returns:
      (commands [E, S, 3], Rollout of [E, ...] host arrays), E = ``num_episodes``.
    """
    params = backend.default_params()
    boxes = flat_ground_boxes()
    run = jax.jit(lambda c: rollout(backend, params, boxes, c))
    cmds, runs = [], []
    for key in jax.random.split(jax.random.key(seed), -(-num_episodes // batch)):
        c = make_commands(key)
        cmds.append(np.asarray(c))
        runs.append(jax.device_get(run(c)))

    def first(*chunks: np.ndarray) -> np.ndarray:
        return np.concatenate(chunks)[:num_episodes]

    return first(*cmds), jax.tree_util.tree_map(first, *runs)


def body_velocity(poses: np.ndarray, dt: float) -> np.ndarray:
    """Mean body-frame velocity of every step from poses [..., S + 1, 3]; [..., S, 3].

    The displacement of a step is expressed in the heading at its start; the yaw change is
    wrapped to (-pi, pi].
    """
    start, end = poses[..., :-1, :], poses[..., 1:, :]
    d = end[..., :2] - start[..., :2]
    c, s = np.cos(start[..., 2]), np.sin(start[..., 2])
    forward = c * d[..., 0] + s * d[..., 1]
    lateral = -s * d[..., 0] + c * d[..., 1]
    dyaw = np.angle(np.exp(1j * (end[..., 2] - start[..., 2])))
    return np.stack([forward, lateral, dyaw], -1) / dt


def random_commands(
    key: jax.Array, limits: tuple[float, float, float], batch: int, steps: int
) -> jax.Array:
    """[B, S, 3] commands uniform in [-limit, limit] per axis, held for the S steps."""
    cmd = jax.random.uniform(key, (batch, 1, 3), minval=-1.0, maxval=1.0) * jnp.asarray(limits)
    return jnp.broadcast_to(cmd, (batch, steps, 3)).astype(jnp.float32)


def tracking_errors(commands: np.ndarray, velocity: np.ndarray, warmup: int) -> np.ndarray:
    """[B * (S - warmup), 3] measured minus commanded velocity after ``warmup`` steps."""
    return (velocity[:, warmup:] - commands[:, warmup:]).reshape(-1, 3)


def summarise(
    commands: np.ndarray, velocity: np.ndarray, warmup: int, num_bins: int, max_speed: float
) -> dict[str, Any]:
    """Mean and std of the error per axis, overall and binned by commanded planar speed."""
    err = tracking_errors(commands, velocity, warmup)
    speed = np.hypot(commands[:, warmup:, 0], commands[:, warmup:, 1]).reshape(-1)
    edges = np.linspace(0.0, max_speed, num_bins + 1)
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (speed >= lo) & ((speed < hi) | (hi == edges[-1]))
        bins.append(
            {
                "speed_lo": float(lo),
                "speed_hi": float(hi),
                "count": int(sel.sum()),
                **{
                    f"{a}_mean": float(err[sel, i].mean()) if sel.any() else None
                    for i, a in enumerate(AXES)
                },
                **{
                    f"{a}_std": float(err[sel, i].std()) if sel.any() else None
                    for i, a in enumerate(AXES)
                },
            }
        )
    return {
        "overall": {
            **{f"{a}_mean": float(err[:, i].mean()) for i, a in enumerate(AXES)},
            **{f"{a}_std": float(err[:, i].std()) for i, a in enumerate(AXES)},
            **{f"{a}_mean_abs": float(np.abs(err[:, i]).mean()) for i, a in enumerate(AXES)},
        },
        "by_commanded_speed": bins,
    }


def write_tracking_log(path: str | Path, cmd: np.ndarray, vel: np.ndarray, dt: float) -> Path:
    """Writes commands and achieved velocities as a measured-data CSV (DESIGN.md's format).

    An episode's rows end at its first non-finite command or velocity (a NaN state does not
    recover); an episode left with fewer than ``MIN_STEPS`` rows is left out, the others
    keep their index as episode id. The run's JSON counts such episodes.

    Args:
      path: CSV file, written atomically.
      cmd: [B, T, 3] commanded (vx, vy, wz); m/s, m/s, rad/s.
      vel: [B, T, 3] achieved body velocity over each step.
      dt: navigation step, s.
    """
    finite = np.cumprod(np.isfinite(cmd).all(-1) & np.isfinite(vel).all(-1), axis=1) > 0
    keep = np.flatnonzero(finite.sum(1) >= MIN_STEPS)
    if keep.size == 0:
        raise ValueError(
            f"no episode has {MIN_STEPS} finite steps to log; every rollout "
            "went non-finite (see the run's invalid_episodes)"
        )
    # write_log checks and writes only the masked-in steps; the NaNs after them stay out.
    return write_log(path, cmd[keep], vel[keep], dt, finite[keep], [str(e) for e in keep])


@dataclasses.dataclass(frozen=True)
class TrackingConfig:
    """Command-line settings of the tracking run.

    Attributes:
      robot: robot name.
      controller: registered controller name.
      num_commands: random commands (one episode each).
      steps: navigation steps each command is held (one CSV row each).
      warmup: first steps of an episode left out of the statistics.
      batch: episodes simulated in parallel.
      num_bins: commanded-speed bins of the JSON summary.
      seed: PRNG seed of the commands.
      out: output folder.
    """

    robot: str = "spot"
    controller: str = "raibert"
    num_commands: int = 1000
    steps: int = 5
    warmup: int = 2
    batch: int = 100
    num_bins: int = 5
    seed: int = 0
    out: str = "experiments/results"


def _parse(argv: list[str] | None) -> TrackingConfig:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for f in dataclasses.fields(TrackingConfig):
        flag = "--" + f.name.replace("_", "-")
        parser.add_argument(flag, type=type(f.default), default=f.default)
    cfg = TrackingConfig(**vars(parser.parse_args(argv)))
    if cfg.steps <= cfg.warmup:
        raise ValueError(f"--steps ({cfg.steps}) must exceed --warmup ({cfg.warmup})")
    if cfg.num_commands < 1 or cfg.batch < 1:
        raise ValueError("--num-commands and --batch must be positive")
    return cfg


def _plot(
    summary: dict[str, Any], limits: tuple[float, float, float], title: str, path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bins = summary["by_commanded_speed"]
    mid = [0.5 * (b["speed_lo"] + b["speed_hi"]) for b in bins if b["count"]]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for ax, axis, limit in zip(axes, AXES, limits, strict=True):
        mean = [b[f"{axis}_mean"] for b in bins if b["count"]]
        std = [b[f"{axis}_std"] for b in bins if b["count"]]
        ax.errorbar(mid, mean, yerr=std, marker="o", capsize=3)
        ax.axhline(0.0, color="k", lw=0.5)
        for sign in (-1, 1):
            ax.axhline(
                sign * 0.25 * limit,
                color="r",
                lw=0.5,
                ls="--",
                label="25% of the limit" if sign > 0 else None,
            )
        ax.set_xlabel("commanded planar speed (m/s)")
        ax.set_ylabel(f"{axis} error ({'rad/s' if axis == 'wz' else 'm/s'})")
    axes[0].set_title(title, loc="left")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    from legnav_jax.envs import dynamic

    cfg = _parse(argv)
    robot = robots.load(cfg.robot)
    backend = dynamic.make(cfg.robot, cfg.controller, dynamic.DynamicConfig(walls=False))
    t0 = time.perf_counter()
    cmd, run = rollout_in_chunks(
        backend,
        lambda key: random_commands(key, robot.velocity_limits, cfg.batch, cfg.steps),
        cfg.num_commands,
        cfg.batch,
        cfg.seed,
    )
    wall_s = time.perf_counter() - t0
    pose = run.poses
    dt = backend.config.nav_dt
    vel = body_velocity(pose, dt)

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"tracking_{cfg.robot}_{cfg.controller}"
    write_tracking_log(out / f"{stem}.csv", cmd, vel, dt)
    limits = robot.velocity_limits
    summary = summarise(cmd, vel, cfg.warmup, cfg.num_bins, float(np.hypot(limits[0], limits[1])))
    payload = {
        "config": dataclasses.asdict(cfg),
        "velocity_limits": limits,
        "fell_episodes": int(run.fell.any(-1).sum()),
        "invalid_episodes": int(run.invalid.any(-1).sum()),
        "wall_s": wall_s,
        **summary,
    }
    (out / f"{stem}.json").write_text(json.dumps(payload, indent=2))
    _plot(summary, limits, f"{cfg.robot} / {cfg.controller}: velocity error", out / f"{stem}.png")
    print(json.dumps(payload["overall"], indent=2))


if __name__ == "__main__":
    main()
