"""The bars every low-level controller must clear in the MJX backend (Raibert, MPC, ...).

Each check takes a :class:`legnav_jax.envs.command_rollout.Rollout` of 1 s steps on flat
ground and the rows of the batch it applies to.
"""

import numpy as np

from legnav_jax import robots, tracking
from legnav_jax.envs import command_rollout


def check_stands_still(robot: str, run: command_rollout.Rollout, row: int = 0) -> None:
    """Row ``row`` (a zero command) stands 5 s: no fall, < 0.02 m drift, < 0.02 rad yaw."""
    poses = run.poses[row, : 5 + 1]
    assert not run.fell[row, :5].any() and not run.invalid[row, :5].any()
    drift = np.hypot(poses[:, 0], poses[:, 1]).max()
    assert drift < 0.02, f"{robot} drifted {drift:.3f} m standing"
    assert np.abs(poses[:, 2]).max() < 0.02


def check_tracks(
    robot: str, commands: np.ndarray, run: command_rollout.Rollout, rows: slice
) -> None:
    """Rows ``rows`` (random commands) track within 25% of the limits after 2 s, and move."""
    velocity = command_rollout.body_velocity(run.poses[rows], 1.0)
    err = np.abs(tracking.tracking_errors(commands[rows], velocity, warmup=2)).mean(0)
    limits = np.asarray(robots.load(robot).velocity_limits)
    assert np.all(err < 0.25 * limits), f"{robot}: mean |error| {err} vs limits {limits}"
    # Not standing in place: the commands moved the robot (the planar ones are > 0.2 limit).
    assert np.abs(velocity[:, 2:, :2]).mean() > 0.2 * limits[0]


def check_never_falls(
    robot: str, run: command_rollout.Rollout, rows: slice = slice(None), seconds: int = 20
) -> None:
    """``seconds`` s on flat ground: rows ``rows`` never fall; none goes invalid or hits a wall."""
    assert run.poses.shape[1] == seconds + 1
    assert not run.fell[rows].any(), f"{robot} fell"
    assert not run.invalid.any()
    assert not run.collided.any()  # no walls
