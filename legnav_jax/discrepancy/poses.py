"""Pose logs as labs record them: the per-step motion derived from timestamped poses.

A lab seldom logs the body velocity the analysis needs; it logs where the robot was
(motion capture, odometry, SLAM) at its own rate, and what it commanded:

* **poses**: ``episode, t, x, y, yaw`` (s, m, m, rad; world frame): any rate, irregular
  timestamps, dropouts, measurement noise; rows of an episode in any order; extra
  columns ignored.
* **commands**: ``episode, t, cmd_vx, cmd_vy, cmd_wz`` (body frame, m/s and rad/s), one
  row per control step at its start; the command holds until the next row, and the
  step ``dt`` is the commands' (uniform) spacing.

:func:`derive` turns the two into the velocity :class:`~legnav_jax.velocity_log.Log`
the analysis reads. The pose at each step boundary is a local linear regression on the
samples within ``half_window`` of it (continuous, with a slope on either side, since a
new command may change the motion there; more samples, less measurement noise, no
interpolation across a dropout); a step's velocity is the constant body twist that
moves the robot from one boundary pose to the next
(:func:`~legnav_jax.discrepancy.gain.twist_from_poses`: an arc, as the kinematic backend
moves).
A boundary without samples on both sides is a gap: the steps it touches are dropped and
the episode continues as a new segment (``<episode>#<k>``); like an episode, a segment
starts from rest in the model (its first steps after a gap are then less well fitted).

**Measurement noise apart from actuation noise** (:func:`measurement_noise`): the pose
noise sigma is estimated from the scatter of the raw samples around local quadratic
fits (7 consecutive samples, far shorter than a control step, so the body's own motion
is fitted away), and propagated through the boundary regressions to the velocity noise
it adds to every step (``velocity_std``). The analysis fits the noise of the measured
steps, which is actuation plus this; :func:`actuation_only` removes it, so the model a
simulator trains with holds the robot's variability, not the motion capture's.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from legnav_jax.discrepancy.gain import twist_from_poses
from legnav_jax.velocity_log import (
    DT_RTOL,
    MAX_YAW_RATE,
    MIN_STEPS,
    Log,
    log_from_arrays,
    read_rows,
)

POSE_COLUMNS = ("episode", "t", "x", "y", "yaw")
COMMAND_COLUMNS = ("episode", "t", "cmd_vx", "cmd_vy", "cmd_wz")
NOISE_WINDOW = 7
"""Consecutive samples of one local quadratic fit of the measurement-noise estimate."""
MAX_SPEED = 10.0
"""m/s; faster than any legged robot walks, so a faster track is in mm or cm."""
RATE_SPAN = 0.1
"""s; span over which the unit checks measure speed (longer than measurement noise)."""


@dataclasses.dataclass(frozen=True)
class PoseTrack:
    """One episode's poses, in time order.

    Attributes:
      episode: the id as written.
      t: [N] sample times, s, strictly increasing.
      pose: [N, 3] (x, y, yaw) with yaw unwrapped; m, m, rad.
    """

    episode: str
    t: np.ndarray
    pose: np.ndarray


@dataclasses.dataclass(frozen=True)
class MeasurementNoise:
    """The pose measurement noise and what it adds to the per-step velocities.

    Attributes:
      sigma: [3] pose noise std of (x, y, yaw); m, m, rad.
      velocity_std: [3] std that it adds to each step's (vx, vy, wz), averaged over the
        steps (m/s, m/s, rad/s).
      windows: local fits the estimate pools.
    """

    sigma: np.ndarray
    velocity_std: np.ndarray
    windows: int

    def to_dict(self) -> dict:
        return {
            "pose_sigma": dict(zip(("x_m", "y_m", "yaw_rad"), self.sigma.tolist(), strict=True)),
            "velocity_std": dict(zip(("vx", "vy", "wz"), self.velocity_std.tolist(), strict=True)),
            "windows": self.windows,
        }


@dataclasses.dataclass(frozen=True)
class Derivation:
    """What :func:`derive` did besides the log.

    Attributes:
      log: the velocity log, one episode per segment.
      noise: the measurement noise estimate.
      half_window: half-width of the boundary regressions, s.
      steps_commanded: control steps in the command log.
      steps_dropped: steps dropped at pose gaps or in too-short segments.
      segments: segments kept (episodes split at gaps).
    """

    log: Log
    noise: MeasurementNoise
    half_window: float
    steps_commanded: int
    steps_dropped: int
    segments: int

    def to_dict(self) -> dict:
        return {
            "dt": self.log.dt,
            "half_window_s": self.half_window,
            "steps_commanded": self.steps_commanded,
            "steps_kept": self.log.steps,
            "steps_dropped": self.steps_dropped,
            "segments": self.segments,
            **self.noise.to_dict(),
        }


def _by_episode(ids: list[str], data: np.ndarray, path: Path) -> dict[str, np.ndarray]:
    """Episode -> its rows sorted by time; repeated timestamps are an error."""
    out = {}
    ids_arr = np.asarray(ids)
    for episode in dict.fromkeys(ids):
        rows = np.flatnonzero(ids_arr == episode)
        order = np.argsort(data[rows, 0], kind="stable")
        t = data[rows[order], 0]
        repeated = np.flatnonzero(np.diff(t) <= 0)
        if repeated.size:
            line = int(rows[order][repeated[0] + 1]) + 2
            raise ValueError(
                f"log {path}: episode {episode!r} repeats time {t[repeated[0]]:.6g} s "
                f"(line {line}); every sample needs its own timestamp"
            )
        out[episode] = data[rows[order]]
    return out


def _rates(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """|d values / dt| over spans of about RATE_SPAN seconds."""
    marks = np.unique(np.searchsorted(t, np.arange(t[0], t[-1], RATE_SPAN)))
    if marks.size < 2:
        return np.zeros(0)
    return np.abs(np.diff(values[marks], axis=0) / np.diff(t[marks])[:, None])


def read_poses(path: str | Path) -> list[PoseTrack]:
    """Reads and checks a pose log (``episode, t, x, y, yaw``).

    Raises:
      ValueError: a missing file or column, a non-finite value, a repeated timestamp, an
        episode of one sample, positions in mm or cm, yaw in degrees.
    """
    path = Path(path)
    ids, data, _ = read_rows(path, POSE_COLUMNS)
    tracks = []
    for episode, rows in _by_episode(ids, data, path).items():
        if len(rows) < 2:
            raise ValueError(f"log {path}: episode {episode!r} has one pose; it needs two or more")
        t, xy, yaw = rows[:, 0], rows[:, 1:3], rows[:, 3]
        if (_rates(t, xy) > MAX_SPEED).mean() > 0.01 if len(t) > 2 else False:
            raise ValueError(
                f"log {path}: episode {episode!r} moves faster than {MAX_SPEED} m/s; "
                "positions look like mm or cm: convert x and y to metres"
            )
        if np.abs(yaw).max() > 2 * math.pi + 1e-6 and np.abs(np.diff(yaw)).max() > 300:
            raise ValueError(
                f"log {path}: episode {episode!r} has yaw jumps of about 360: yaw looks like "
                "degrees; convert it to radians"
            )
        yaw = np.unwrap(yaw)
        if (_rates(t, yaw[:, None]) > MAX_YAW_RATE).mean() > 0.01:
            raise ValueError(
                f"log {path}: episode {episode!r} turns faster than {MAX_YAW_RATE} rad/s; "
                "yaw looks like degrees: convert it to radians"
            )
        tracks.append(PoseTrack(episode, t, np.column_stack([xy, yaw])))
    return tracks


def read_commands(path: str | Path) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], float]:
    """Reads a command log; returns (episode -> (t [K], cmd [K, 3]), dt).

    Raises:
      ValueError: a missing file or column, a non-finite value, a repeated or
        non-uniform timestamp, dt differing between episodes, an episode shorter than
        MIN_STEPS, angular commands in deg/s.
    """
    path = Path(path)
    ids, data, _ = read_rows(path, COMMAND_COLUMNS)
    if np.abs(data[:, 3]).max() > MAX_YAW_RATE:
        raise ValueError(
            f"log {path}: |cmd_wz| above {MAX_YAW_RATE} rad/s: it looks like deg/s; convert "
            "it to rad/s"
        )
    out, dts = {}, []
    for episode, rows in _by_episode(ids, data, path).items():
        if len(rows) < MIN_STEPS:
            raise ValueError(
                f"log {path}: episode {episode!r} has {len(rows)} command(s); it needs "
                f"at least {MIN_STEPS}"
            )
        steps = np.diff(rows[:, 0])
        dt = float(np.median(steps))
        if (np.abs(steps - dt) > DT_RTOL * dt).any():
            raise ValueError(
                f"log {path}: episode {episode!r} has commands at uneven times (median "
                f"{dt:.4g} s); log one command per control step"
            )
        out[episode], dts = (rows[:, 0], rows[:, 1:4]), [*dts, dt]
    dt = float(np.median(dts))
    odd = [e for e, d in zip(out, dts, strict=True) if abs(d - dt) > DT_RTOL * dt]
    if odd:
        raise ValueError(
            f"log {path}: episodes {odd[:5]} have a control step other than {dt:.4g} s"
        )
    return out, dt


def boundary_poses(
    track: PoseTrack, times: np.ndarray, half_window: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose estimates at ``times`` [K] by local regression: continuous, with one slope
    before and one after each time (the motion may change there), or one line where only
    one side has samples.

    Returns:
      (pose [K, 3], leverage [K] (the estimate's variance over the pose noise
      variance), valid [K]: two samples or more within ``half_window``, on both sides
      of the time, or on one side where the time is within two sample spacings of the
      track's first or last sample).
    """
    pose = np.zeros((len(times), 3))
    leverage = np.full(len(times), np.inf)
    valid = np.zeros(len(times), bool)
    lo = np.searchsorted(track.t, times - half_window, side="left")
    hi = np.searchsorted(track.t, times + half_window, side="right")
    spacing = float(np.median(np.diff(track.t)))
    for k, (a, b) in enumerate(zip(lo, hi, strict=True)):
        dt = track.t[a:b] - times[k]
        # Samples on both sides, or the track's end within two spacings (a log that starts
        # with the first command): extrapolated by less than two samples' spacing.
        both_sides = b - a >= 2 and dt.min() <= 0 <= dt.max()
        at_start = track.t[0] - 2 * spacing <= times[k] < track.t[0]
        at_end = track.t[-1] < times[k] <= track.t[-1] + 2 * spacing
        if b - a < 2 or not (both_sides or at_start or at_end):
            continue
        if both_sides and b - a >= 3 and dt.min() < 0 < dt.max():
            # A slope on each side: the velocity may jump at a step boundary (a new
            # command), and one line through the kink would bias the pose by ~dv h / 4.
            x = np.column_stack([np.ones(b - a), np.minimum(dt, 0.0), np.maximum(dt, 0.0)])
        else:
            x = np.column_stack([np.ones(b - a), dt])
        gram_inv = np.linalg.pinv(x.T @ x)
        pose[k] = (gram_inv @ x.T @ track.pose[a:b])[0]
        leverage[k], valid[k] = gram_inv[0, 0], True
    return pose, leverage, valid


def measurement_noise(
    tracks: list[PoseTrack], window: int = NOISE_WINDOW
) -> tuple[np.ndarray, int]:
    """[3] pose noise std of (x, y, yaw) pooled over local quadratic fits of ``window``
    consecutive samples (windows across a dropout, longer than 3 median sample
    spacings per step, are left out); and the number of fits."""
    rss, dof, count = np.zeros(3), 0, 0
    for track in tracks:
        spacing = float(np.median(np.diff(track.t)))
        for a in range(0, len(track.t) - window + 1, window):
            t = track.t[a : a + window]
            if np.diff(t).max() > 3 * spacing:
                continue
            x = np.vander(t - t.mean(), 3)
            coef, *_ = np.linalg.lstsq(x, track.pose[a : a + window], rcond=None)
            rss += np.sum((track.pose[a : a + window] - x @ coef) ** 2, axis=0)
            dof, count = dof + window - 3, count + 1
    if not count:
        raise ValueError(
            f"no run of {window} pose samples without a dropout: too few samples to tell "
            "measurement noise from motion"
        )
    return np.sqrt(rss / dof), count


def derive(
    tracks: list[PoseTrack],
    commands: dict[str, tuple[np.ndarray, np.ndarray]],
    dt: float,
    half_window: float | None = None,
) -> Derivation:
    """The velocity log of a pose log and a command log (see the module docstring).

    Args:
      tracks: the pose tracks (:func:`read_poses`).
      commands: the commands (:func:`read_commands`).
      dt: the control step, s.
      half_window: half-width of the boundary regressions, s (default: the larger of
        0.1 s and 1.5 median pose spacings; at most dt / 4).

    Raises:
      ValueError: an episode without poses, or no segment of MIN_STEPS steps left.
    """
    by_id = {track.episode: track for track in tracks}
    missing = [e for e in commands if e not in by_id]
    if missing:
        raise ValueError(
            f"episodes {missing[:5]} have commands but no poses; the two logs must use the "
            "same episode ids"
        )
    spacing = float(np.median(np.concatenate([np.diff(t.t) for t in tracks])))
    if half_window is None:
        half_window = min(max(0.1, 1.5 * spacing), dt / 4)
    sigma, windows = measurement_noise(tracks)
    cmds, vels, ids, meas_var = [], [], [], []
    total = dropped = 0
    for episode, (t, cmd) in commands.items():
        track = by_id[episode]
        edges = np.append(t, t[-1] + dt)
        pose, leverage, valid = boundary_poses(track, edges, half_window)
        ok = valid[:-1] & valid[1:]
        vel = twist_from_poses(pose[None], dt)[0]
        lev = leverage[:-1] + leverage[1:]
        var = np.column_stack(
            [lev * np.mean(sigma[:2] ** 2), lev * np.mean(sigma[:2] ** 2), lev * sigma[2] ** 2]
        )
        total += len(t)
        # Segments: maximal runs of steps whose both boundaries have poses.
        run_starts = np.flatnonzero(ok & ~np.concatenate([[False], ok[:-1]]))
        segments = []
        for start in run_starts:
            stop = start
            while stop < len(ok) and ok[stop]:
                stop += 1
            if stop - start >= MIN_STEPS:
                segments.append((start, stop))
        dropped += len(t) - sum(b - a for a, b in segments)
        for k, (a, b) in enumerate(segments):
            ids.append(
                episode if len(segments) == 1 and a == 0 and b == len(t) else f"{episode}#{k}"
            )
            cmds.append(cmd[a:b])
            vels.append(vel[a:b])
            meas_var.append(var[a:b] / dt**2)
    if not cmds:
        raise ValueError(
            f"no stretch of {MIN_STEPS} control steps has poses at all its boundaries (within "
            f"{half_window:.3g} s on both sides); check that the pose and command logs share "
            "one clock"
        )
    horizon = max(len(c) for c in cmds)
    shape = (len(cmds), horizon)
    cmd_arr, vel_arr, mask = np.zeros(shape + (3,)), np.zeros(shape + (3,)), np.zeros(shape, bool)
    for i, (c, v) in enumerate(zip(cmds, vels, strict=True)):
        cmd_arr[i, : len(c)], vel_arr[i, : len(v)], mask[i, : len(c)] = c, v, True
    log = log_from_arrays(cmd_arr, vel_arr, dt, mask, ids)
    velocity_std = np.sqrt(np.concatenate(meas_var).mean(axis=0))
    return Derivation(
        log=log,
        noise=MeasurementNoise(sigma=sigma, velocity_std=velocity_std, windows=windows),
        half_window=half_window,
        steps_commanded=total,
        steps_dropped=dropped,
        segments=len(cmds),
    )


def actuation_only(model, velocity_std: np.ndarray):
    """``model`` (an ExtendedModel) with the measurement's velocity variance taken out of
    each axis's base noise scale (std0^2 - velocity_std^2, floored at 0)."""
    axes = tuple(
        dataclasses.replace(p, std0=float(math.sqrt(max(p.std0**2 - float(v) ** 2, 0.0))))
        for p, v in zip(model.axes, velocity_std, strict=True)
    )
    return type(model).from_axes(axes, dt=model.dt)


def integrate_track(
    vel: np.ndarray, dt: float, times: np.ndarray, substeps: int = 100
) -> np.ndarray:
    """[N, 3] exact poses at ``times`` (s, in [0, T dt]) of a body that moves with the
    body-frame velocity ``vel`` [T, 3] held over each step, from the origin (integrated on
    a fine grid of ``substeps`` per step, interpolated linearly between its points)."""
    fine_dt = dt / substeps
    v = np.repeat(vel, substeps, axis=0)
    yaw = np.concatenate([[0.0], np.cumsum(v[:, 2] * fine_dt)])
    mid = yaw[:-1] + 0.5 * v[:, 2] * fine_dt
    dx = (np.cos(mid) * v[:, 0] - np.sin(mid) * v[:, 1]) * fine_dt
    dy = (np.sin(mid) * v[:, 0] + np.cos(mid) * v[:, 1]) * fine_dt
    grid = np.arange(len(yaw)) * fine_dt
    xy = np.column_stack(
        [np.concatenate([[0.0], np.cumsum(dx)]), np.concatenate([[0.0], np.cumsum(dy)])]
    )
    return np.column_stack(
        [
            np.interp(times, grid, xy[:, 0]),
            np.interp(times, grid, xy[:, 1]),
            np.interp(times, grid, yaw),
        ]
    )


def synth_pose_log(
    cmd: np.ndarray,
    vel: np.ndarray,
    dt: float,
    rate: float,
    sigma: tuple[float, float, float],
    rng: np.random.Generator,
    jitter: float = 0.3,
    dropout_s: float = 0.0,
) -> tuple[list[PoseTrack], dict[str, tuple[np.ndarray, np.ndarray]]]:
    """A lab's logs of known truth: poses sampled at about ``rate`` Hz (each spacing
    off by up to +-``jitter`` of itself), with Gaussian noise of std ``sigma`` (m, m,
    rad) and, in every other episode, one dropout of ``dropout_s`` seconds; and the
    commands. ``vel`` [E, T, 3] is the true motion (e.g. :func:`~legnav_jax.discrepancy.
    synth.synth`'s)."""
    tracks, commands = [], {}
    for e in range(len(cmd)):
        horizon = len(cmd[e]) * dt
        spacing = rng.uniform(1 - jitter, 1 + jitter, int(2 * horizon * rate) + 10) / rate
        t = np.cumsum(spacing) - spacing[0] * rng.uniform()
        t = t[(t >= 0) & (t <= horizon)]
        if dropout_s and e % 2:
            start = rng.uniform(0.3, 0.7) * horizon
            t = t[(t < start) | (t > start + dropout_s)]
        pose = integrate_track(vel[e], dt, t) + rng.normal(0.0, 1.0, (len(t), 3)) * np.asarray(
            sigma
        )
        tracks.append(PoseTrack(str(e), t, pose))
        commands[str(e)] = (np.arange(len(cmd[e])) * dt, np.asarray(cmd[e], np.float64))
    return tracks, commands


def write_pose_log(path: str | Path, tracks: list[PoseTrack]) -> Path:
    """Writes ``episode, t, x, y, yaw`` rows (the format :func:`read_poses` reads)."""
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(POSE_COLUMNS)
        for track in tracks:
            for t, (x, y, yaw) in zip(track.t, track.pose, strict=True):
                w.writerow(
                    [
                        track.episode,
                        f"{t:.6f}",
                        f"{x:.6f}",
                        f"{y:.6f}",
                        f"{math.remainder(yaw, 2 * math.pi):.6f}",
                    ]
                )
    return path


def write_command_log(path: str | Path, commands: dict[str, tuple[np.ndarray, np.ndarray]]) -> Path:
    """Writes ``episode, t, cmd_vx, cmd_vy, cmd_wz`` rows (what :func:`read_commands` reads)."""
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COMMAND_COLUMNS)
        for episode, (t, cmd) in commands.items():
            for tk, c in zip(t, cmd, strict=True):
                w.writerow([episode, f"{tk:.6f}", *(f"{v:.6f}" for v in c)])
    return path
