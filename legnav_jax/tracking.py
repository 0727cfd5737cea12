"""Velocity-tracking statistics of a low-level controller in the MJX backend.

``python -m legnav_jax.tracking --robot spot --controller raibert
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
from pathlib import Path
from typing import Any

import numpy as np

from legnav_jax import robots
from legnav_jax.envs import command_rollout
from legnav_jax.velocity_log import MIN_STEPS, write_log

AXES = ("vx", "vy", "wz")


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
      measured_model: a user's MJCF of the robot to track with instead of the project's
        model ("": the project's).
      model_mapping: its mapping file (TOML; "": inferred).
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
    measured_model: str = ""
    model_mapping: str = ""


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
    config = dynamic.DynamicConfig(
        walls=False,
        model_file=cfg.measured_model or None,
        model_mapping=cfg.model_mapping or None,
    )
    backend = dynamic.make(cfg.robot, cfg.controller, config)
    t0 = time.perf_counter()
    cmd, run = command_rollout.rollout_in_chunks(
        backend,
        lambda key: command_rollout.random_commands(
            key, robot.velocity_limits, cfg.batch, cfg.steps
        ),
        cfg.num_commands,
        cfg.batch,
        cfg.seed,
    )
    wall_s = time.perf_counter() - t0
    pose = run.poses
    dt = backend.config.nav_dt
    vel = command_rollout.body_velocity(pose, dt)

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"tracking_{cfg.robot}_{cfg.controller}"
    if cfg.measured_model:
        model = Path(cfg.measured_model)
        stem += f"_on_{model.parent.name}_{model.stem}"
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
