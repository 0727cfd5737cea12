"""What a model gains on held-out episodes: NLL per step, velocity RMSE, pose error.

Pose error: the measured and the model's mean velocities are integrated from the same
start over windows of ``window_s`` (closed-form SE(2) arc per step, as the kinematic
backend moves), and the end positions and headings compared.
"""

from __future__ import annotations

import math

import numpy as np

from legnav_jax.discrepancy.fit import AxisData, logpdf
from legnav_jax.discrepancy.model import AXES, ExtendedModel, predict_mean
from legnav_jax.velocity_log import Log

POSE_WINDOW_S = 10.0
"""Length of the multi-step pose-error windows, s."""


def integrate(twist: np.ndarray, dt: float) -> np.ndarray:
    """Poses [N, K + 1, 3] (x, y, yaw) from the origin under body twists [N, K, 3] held dt each."""
    n, k, _ = twist.shape
    pose = np.zeros((n, k + 1, 3))
    for i in range(k):
        vx, vy, wz = twist[:, i, 0], twist[:, i, 1], twist[:, i, 2]
        a = wz * dt
        s = dt * np.sinc(a / np.pi)  # sin(a) / wz
        c = dt * 0.5 * a * np.sinc(0.5 * a / np.pi) ** 2  # (1 - cos a) / wz
        dx, dy = vx * s - vy * c, vx * c + vy * s
        yaw = pose[:, i, 2]
        pose[:, i + 1, 0] = pose[:, i, 0] + np.cos(yaw) * dx - np.sin(yaw) * dy
        pose[:, i + 1, 1] = pose[:, i, 1] + np.sin(yaw) * dx + np.cos(yaw) * dy
        pose[:, i + 1, 2] = yaw + a
    return pose


def twist_from_poses(poses: np.ndarray, dt: float) -> np.ndarray:
    """The constant body twist of each step that moves pose t to pose t + 1 (the inverse of
    :func:`integrate`): what a "measured" velocity is when a simulator logs poses.

    Args:
      poses: [N, K + 1, 3] (x, y, yaw) per step, world frame; m, m, rad.
      dt: control step, s.

    Returns:
      [N, K, 3] body (vx, vy, wz); m/s, m/s, rad/s. A turn of more than pi per step
      aliases (yaw differences are wrapped to [-pi, pi)).
    """
    poses = np.asarray(poses, np.float64)
    start, end = poses[:, :-1], poses[:, 1:]
    a = np.angle(np.exp(1j * (end[..., 2] - start[..., 2])))
    dx, dy = end[..., 0] - start[..., 0], end[..., 1] - start[..., 1]
    cy, sy = np.cos(start[..., 2]), np.sin(start[..., 2])
    bx, by = cy * dx + sy * dy, -sy * dx + cy * dy  # displacement in the start body frame
    s = dt * np.sinc(a / np.pi)
    c = dt * 0.5 * a * np.sinc(0.5 * a / np.pi) ** 2
    det = s * s + c * c  # [[s, -c], [c, s]] (vx, vy) = (bx, by)
    return np.stack([(s * bx + c * by) / det, (s * by - c * bx) / det, a / dt], -1)


def windows(log: Log, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Non-overlapping full windows: (episode [W], start step [W])."""
    lengths = log.mask.sum(1)
    pairs = [(e, s) for e, n in enumerate(lengths) for s in range(0, int(n) - window + 1, window)]
    if not pairs:
        return np.zeros(0, int), np.zeros(0, int)
    e, s = np.array(pairs).T
    return e, s


def pose_error(
    model: ExtendedModel, log: Log, window_s: float = POSE_WINDOW_S
) -> dict[str, float | int | None]:
    """Mean end-of-window position (m) and heading (rad) error of the model's mean motion."""
    window = max(int(round(window_s / log.dt)), 1)
    e, s = windows(log, window)
    if len(e) == 0:
        return {"windows": 0, "position_m": None, "yaw_rad": None}
    idx = s[:, None] + np.arange(window)[None]
    measured = log.vel[e[:, None], idx]
    predicted = predict_mean(model, log.cmd)[e[:, None], idx]
    end_m, end_p = integrate(measured, log.dt)[:, -1], integrate(predicted, log.dt)[:, -1]
    dyaw = np.angle(np.exp(1j * (end_m[:, 2] - end_p[:, 2])))
    return {
        "windows": int(len(e)),
        "position_m": float(np.mean(np.linalg.norm(end_m[:, :2] - end_p[:, :2], axis=1))),
        "yaw_rad": float(np.mean(np.abs(dyaw))),
    }


def scores(model: ExtendedModel, log: Log) -> dict[str, object]:
    """NLL per step (summed over the 3 axes), RMSE per axis and overall, pose error."""
    steps = log.steps
    total = -sum(float(logpdf(p, AxisData.of(log, a)).sum()) for a, p in enumerate(model.axes))
    err = (log.vel - predict_mean(model, log.cmd))[log.mask]
    mse = np.mean(err * err, axis=0)
    return {
        "nll": total / steps,
        "rmse": float(math.sqrt(np.mean(mse))),
        "rmse_axes": dict(zip(AXES, map(float, np.sqrt(mse)), strict=True)),
        "pose": pose_error(model, log),
    }


def heldout(base: ExtendedModel, extended: ExtendedModel, log: Log) -> dict[str, object]:
    """The report's ``heldout`` block: base versus extended on held-out episodes."""
    b, x = scores(base, log), scores(extended, log)
    return {
        "episodes": len(log.episodes),
        "steps": log.steps,
        "base_nll": b["nll"],
        "extended_nll": x["nll"],
        "base_rmse": b["rmse"],
        "extended_rmse": x["rmse"],
        "base_rmse_axes": b["rmse_axes"],
        "extended_rmse_axes": x["rmse_axes"],
        "pose_window_s": POSE_WINDOW_S,
        "pose_windows": b["pose"]["windows"],
        "base_pose_error_m": b["pose"]["position_m"],
        "extended_pose_error_m": x["pose"]["position_m"],
        "base_yaw_error_rad": b["pose"]["yaw_rad"],
        "extended_yaw_error_rad": x["pose"]["yaw_rad"],
    }
