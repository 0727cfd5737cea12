"""The MJX dynamic backend as the "measured" robot: rollouts logged in DESIGN.md's format.

``python -m legnav_jax.discrepancy collect --robot spot --controller raibert --out LOG.csv``
walks the robot on flat ground under random velocity commands and writes what the
body actually did, one row per navigation step, ready for ``analyze``. Commands are
piecewise constant: every ``hold`` steps a new command is drawn, uniform within the
robot's Table 1 limits per axis, and with probability ``p_zero`` per axis that axis is
commanded zero (so deadbands, couplings and single-axis gains are identifiable, as in a
real robot's teleoperation log). Episodes that fall or go non-finite end at the step
before (the log's episodes may be of different lengths); steps that hit nothing are
all there is on flat ground.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax import robots
from legnav_jax.discrepancy.gain import twist_from_poses
from legnav_jax.velocity_log import MIN_STEPS, write_log


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """What ``collect`` simulates.

    Attributes:
      robot: robot name.
      controller: low-level controller of the dynamic backend (``raibert``, ``mpc``).
      episodes: logged episodes.
      steps: navigation steps per episode (1 s each by default).
      hold: steps each command is held.
      p_zero: probability that an axis of a new command is zero.
      batch: episodes simulated at once.
      seed: PRNG seed of the commands.
      measured_model: a user's MJCF of the robot to log instead of the project's model
        (``legnav_jax.robot_model.external``; "": the project's).
      model_mapping: its mapping file (TOML; "": inferred).
      self_collisions: False keeps the robot's parts from colliding with each other
        (faster for a measured model that has them; the project's models have none).
    """

    robot: str = "spot"
    controller: str = "raibert"
    episodes: int = 64
    steps: int = 30
    hold: int = 3
    p_zero: float = 0.25
    batch: int = 64
    seed: int = 0
    measured_model: str = ""
    model_mapping: str = ""
    self_collisions: bool = True

    def __post_init__(self):
        if self.steps < MIN_STEPS:
            raise ValueError(f"steps must be >= {MIN_STEPS} (the log's minimum), got {self.steps}")
        if self.episodes < 1 or self.batch < 1 or self.hold < 1:
            raise ValueError("episodes, batch and hold must be positive")
        if not 0.0 <= self.p_zero <= 1.0:
            raise ValueError(f"p_zero must be in [0, 1], got {self.p_zero}")


def piecewise_commands(
    key: jax.Array,
    limits: tuple[float, float, float],
    batch: int,
    steps: int,
    hold: int,
    p_zero: float,
) -> jax.Array:
    """[B, S, 3] commands (m/s, m/s, rad/s), a new uniform draw every ``hold`` steps."""
    segments = -(-steps // hold)
    k_val, k_zero = jax.random.split(key)
    cmd = jax.random.uniform(k_val, (batch, segments, 3), minval=-1.0, maxval=1.0)
    zero = jax.random.bernoulli(k_zero, p_zero, (batch, segments, 3))
    cmd = jnp.where(zero, 0.0, cmd) * jnp.asarray(limits, jnp.float32)
    return jnp.repeat(cmd, hold, axis=1)[:, :steps].astype(jnp.float32)


def valid_mask(fell: np.ndarray, invalid: np.ndarray) -> np.ndarray:
    """[B, S] True on the steps before an episode's first fall or non-finite step."""
    bad = np.cumsum(fell | invalid, axis=1) > 0
    return ~bad


def collect(cfg: CollectConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Runs the rollouts; returns (cmd [E, S, 3], vel [E, S, 3], mask [E, S], dt)."""
    from legnav_jax.envs import command_rollout, dynamic

    limits = robots.load(cfg.robot).velocity_limits
    config = dynamic.DynamicConfig(
        walls=False,
        model_file=cfg.measured_model or None,
        model_mapping=cfg.model_mapping or None,
        self_collisions=cfg.self_collisions,
    )
    backend = dynamic.make(cfg.robot, cfg.controller, config)
    cmd, run = command_rollout.rollout_in_chunks(
        backend,
        lambda key: piecewise_commands(key, limits, cfg.batch, cfg.steps, cfg.hold, cfg.p_zero),
        cfg.episodes,
        cfg.batch,
        cfg.seed,
    )
    dt = float(backend.config.nav_dt)
    # The body twist of each step (an arc, as the kinematic backend moves), not the chord
    # in the start heading: at a turn the chord has a lateral part that no command asked
    # for (vx a / 2 at a turn of a rad), which the analysis would report as a coupling.
    vel = twist_from_poses(run.poses, dt)
    return cmd, vel, valid_mask(run.fell, run.invalid), dt


def collect_to_csv(cfg: CollectConfig, out: str | Path) -> tuple[Path, dict[str, float]]:
    """Collects and writes the log; returns (path, summary) with episode counts and time.

    Episodes cut shorter than the log's minimum by an early fall are dropped (and
    counted), since the analysis cannot use them.
    """
    t0 = time.perf_counter()
    cmd, vel, mask, dt = collect(cfg)
    wall = time.perf_counter() - t0
    keep = mask.sum(1) >= MIN_STEPS
    if not keep.any():
        raise ValueError(
            f"every episode of {cfg.robot}/{cfg.controller} fell within {MIN_STEPS} steps; "
            "nothing to log (check the controller on flat ground first)"
        )
    episodes = [str(e) for e in np.flatnonzero(keep)]
    path = write_log(out, cmd[keep], vel[keep], dt, mask[keep], episodes)
    summary = {
        "episodes": int(keep.sum()),
        "dropped_episodes": int((~keep).sum()),
        "episodes_ended_early": int((~mask[:, -1]).sum()),
        "steps": int(mask[keep].sum()),
        "wall_s": wall,
    }
    return path, summary
