"""Measured logs: the CSV format of DESIGN.md, read with checks, and written from arrays.

One row per control step: ``episode, t, cmd_vx, cmd_vy, cmd_wz, vx, vy, wz`` (body-frame
command over [t, t + dt) and the measured mean body velocity over the same interval; m/s
and rad/s). Extra numeric columns (conditions such as ``payload_kg`` or ``terrain``) are
kept in :attr:`Log.extras`, for the analysis to test the robot's response against;
non-numeric ones are ignored. Rows of one episode are consecutive and in time order.
Error messages name CSV lines (the header is line 1).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import tempfile
from pathlib import Path

import numpy as np

COLUMNS = ("episode", "t", "cmd_vx", "cmd_vy", "cmd_wz", "vx", "vy", "wz")
"""Required CSV columns, in the order :func:`write_log` writes them."""

MIN_STEPS = 2
"""Fewest rows an episode may have (its dt must be measurable)."""

DT_RTOL = 1e-3
"""Relative tolerance on dt within and across episodes."""

MAX_YAW_RATE = 6.0
"""rad/s; faster than any legged robot turns (Spot and A1 stay below about 3 rad/s), so a
larger |cmd_wz| means the log is in deg/s."""

MAX_FAST_SHARE = 0.01
"""Share of rows whose measured |wz| may exceed MAX_YAW_RATE (glitches, outliers) before
the log counts as deg/s."""

DEG_RATIO_BAND = (30.0, 110.0)
"""A least-squares wz / cmd_wz ratio inside this band (180 / pi = 57.3 at its centre)
means one of the two columns is in deg/s and the other in rad/s."""

MIN_RATIO_R2 = 0.5
"""The ratio test applies only where wz = ratio * cmd_wz explains this share of wz^2."""

_WZ = 2  # yaw rate's index in a (vx, vy, wz) vector
_SHOWN = 5  # lines named in an error message


def _lines(lines: np.ndarray) -> str:
    shown = ", ".join(str(int(n)) for n in lines[:_SHOWN])
    more = f" and {len(lines) - _SHOWN} more" if len(lines) > _SHOWN else ""
    return f"line{'s' if len(lines) > 1 else ''} {shown}{more}"


@dataclasses.dataclass(frozen=True)
class Log:
    """A measured log as padded per-episode arrays (host NumPy data).

    Attributes:
      episodes: [E] episode ids as written in the CSV.
      dt: control step, s.
      cmd: [E, T, 3] commanded (vx, vy, wz); m/s, m/s, rad/s; zero past an episode's end.
      vel: [E, T, 3] measured (vx, vy, wz); zero past an episode's end.
      mask: [E, T] bool, True on real steps.
      lines: [E, T] CSV line of each step (0 on padding).
      extras: the log's extra numeric columns, name -> [E, T] (0 on padding).
    """

    episodes: tuple[str, ...]
    dt: float
    cmd: np.ndarray
    vel: np.ndarray
    mask: np.ndarray
    lines: np.ndarray
    extras: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(self.mask.sum())

    def subset(self, index: np.ndarray) -> Log:
        """The episodes at ``index`` ([K] ints)."""
        index = np.asarray(index)
        return Log(
            tuple(self.episodes[i] for i in index),
            self.dt,
            self.cmd[index],
            self.vel[index],
            self.mask[index],
            self.lines[index],
            {k: v[index] for k, v in self.extras.items()},
        )


def _check_units(cmd: np.ndarray, vel: np.ndarray, lines: np.ndarray) -> None:
    fast_cmd, fast = np.abs(cmd[:, _WZ]) > MAX_YAW_RATE, np.abs(vel[:, _WZ]) > MAX_YAW_RATE
    if fast_cmd.any() or fast.mean() > MAX_FAST_SHARE:
        too_fast = fast_cmd | fast
        raise ValueError(
            f"|wz| or |cmd_wz| above {MAX_YAW_RATE} rad/s at {_lines(lines[too_fast])}: "
            "angular velocities look like deg/s; convert both columns to rad/s "
            "(multiply by pi / 180)"
        )
    turning = np.abs(cmd[:, _WZ]) > 1e-3
    if turning.sum() >= 5:
        c, w = cmd[turning, _WZ], vel[turning, _WZ]
        ratio = float(c @ w / (c @ c))
        # Only a ratio that explains wz counts (a robot that hardly turns has a small
        # ratio too, but its wz does not follow the command).
        explained = 1.0 - float(np.sum((w - ratio * c) ** 2) / max(float(w @ w), 1e-300))
        lo, hi = DEG_RATIO_BAND
        off = lo <= abs(ratio) <= hi or lo <= abs(1.0 / ratio if ratio else math.inf) <= hi
        if off and explained > MIN_RATIO_R2:
            raise ValueError(
                f"wz / cmd_wz is about {ratio:.3g} over {_lines(lines[turning])}: one of the "
                "two columns is in deg/s and the other in rad/s (180 / pi = 57.3); convert "
                "both to rad/s"
            )


def read_rows(
    path: str | Path, columns: tuple[str, ...]
) -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:
    """The rows of a CSV whose first column of ``columns`` is ``episode`` and the others
    numbers (this log's, and the pose and command logs of
    :mod:`legnav_jax.discrepancy.poses`).

    Returns:
      (episode ids [N], values [N, len(columns) - 1] float64, every other column as
      [N] float64, NaN where a row's entry is not a number).

    Raises:
      ValueError: missing file or columns, an empty episode id, non-numeric or NaN
        values in ``columns`` (naming CSV lines), no data rows.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"log {path} does not exist")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = [h.strip() for h in reader.fieldnames or []]
        missing = [c for c in columns if c not in header]
        if missing:
            raise ValueError(
                f"log {path} lacks columns {missing}; need {', '.join(columns)} "
                f"(found {', '.join(header) or 'no header'})"
            )
        reader.fieldnames = header
        others = [h for h in header if h not in columns]
        ids, values, bad, extra_values = [], [], [], {h: [] for h in others}
        for n, row in enumerate(reader, start=2):
            ids.append((row["episode"] or "").strip())
            try:
                values.append([float(row[c]) for c in columns[1:]])
            except (TypeError, ValueError):
                values.append([math.nan] * (len(columns) - 1))
            if not ids[-1] or not all(math.isfinite(v) for v in values[-1]):
                bad.append(n)
            for h in others:
                try:
                    extra_values[h].append(float(row[h]))
                except (TypeError, ValueError):
                    extra_values[h].append(math.nan)
    if bad:
        raise ValueError(
            f"log {path}: empty, non-numeric or NaN/inf values at {_lines(np.array(bad))}; "
            "every row needs a finite number in each of " + ", ".join(columns)
        )
    if not values:
        raise ValueError(f"log {path} has no data rows")
    extras = {h: np.asarray(v, np.float64) for h, v in extra_values.items()}
    return ids, np.asarray(values, np.float64), extras


def read_log(path: str | Path) -> Log:
    """Reads and checks a measured log.

    Raises:
      ValueError: missing file or columns, non-numeric or NaN values, an episode with
        fewer than MIN_STEPS rows or split over non-consecutive rows, non-increasing or
        non-uniform t, dt differing between episodes, angular velocities in deg/s.
    """
    path = Path(path)
    ids, data, extra_values = read_rows(path, COLUMNS)
    all_lines = np.arange(2, len(data) + 2)
    _check_units(data[:, 1:4], data[:, 4:7], all_lines)

    order: list[str] = []
    starts: dict[str, int] = {}
    counts: dict[str, int] = {}
    for i, e in enumerate(ids):
        counts[e] = counts.get(e, 0) + 1
        if e not in starts:
            starts[e] = i
            order.append(e)
        elif ids[i - 1] != e:
            raise ValueError(
                f"log {path}: episode {e!r} continues at line {i + 2} after other episodes; "
                "rows of one episode must be consecutive"
            )
    bounds = [(starts[e], starts[e] + counts[e]) for e in order]
    short = [(e, a, b) for e, (a, b) in zip(order, bounds, strict=True) if b - a < MIN_STEPS]
    if short:
        e, a, b = short[0]
        raise ValueError(
            f"log {path}: episode {e!r} ({_lines(all_lines[a:b])}) has {b - a} row(s); each "
            f"episode needs at least {MIN_STEPS} (and {len(short)} episode(s) are this short)"
        )
    dts = []
    for e, (a, b) in zip(order, bounds, strict=True):
        steps = np.diff(data[a:b, 0])
        dt = float(np.median(steps))
        off = np.abs(steps - dt) > DT_RTOL * abs(dt)
        if dt <= 0 or off.any():
            rows = all_lines[a + 1 : b][off] if off.any() else all_lines[a:b]
            raise ValueError(
                f"log {path}: episode {e!r} has non-uniform or non-increasing t at "
                f"{_lines(rows)} (median dt {dt:.4g} s); resample to one dt per control step"
            )
        dts.append(dt)
    dt = float(np.median(dts))
    odd = [e for e, d in zip(order, dts, strict=True) if abs(d - dt) > DT_RTOL * dt]
    if odd:
        raise ValueError(
            f"log {path}: episodes {odd[:_SHOWN]} have a dt other than {dt:.4g} s; "
            "all episodes need one control step"
        )
    horizon = max(b - a for a, b in bounds)
    shape = (len(order), horizon)
    cmd, vel = np.zeros(shape + (3,)), np.zeros(shape + (3,))
    mask, lines = np.zeros(shape, bool), np.zeros(shape, np.int64)
    # Extra columns that are numbers on every row; others (names, notes) are ignored.
    numeric = {h: v for h, v in extra_values.items() if np.isfinite(v).all()}
    extras = {h: np.zeros(shape) for h in numeric}
    for i, (a, b) in enumerate(bounds):
        cmd[i, : b - a], vel[i, : b - a] = data[a:b, 1:4], data[a:b, 4:7]
        mask[i, : b - a], lines[i, : b - a] = True, all_lines[a:b]
        for h, column in numeric.items():
            extras[h][i, : b - a] = column[a:b]
    return Log(tuple(order), dt, cmd, vel, mask, lines, extras)


def log_from_arrays(
    cmd: np.ndarray,
    vel: np.ndarray,
    dt: float,
    mask: np.ndarray | None = None,
    episodes: list[str] | None = None,
    extras: dict[str, np.ndarray] | None = None,
) -> Log:
    """A checked :class:`Log` from (command, achieved velocity) sequences, without a file.

    This is how a simulator's rollouts become a "measured" log for the analysis.

    Args:
      cmd: [B, T, 3] commanded (vx, vy, wz) per episode and step; m/s, m/s, rad/s.
      vel: [B, T, 3] achieved mean body velocity over each step.
      dt: control step, s.
      mask: optional [B, T] bool, True on real steps; each episode's steps must come first
        (episodes may end early, not pause).
      episodes: optional [B] episode ids (default "0".."B-1").
      extras: optional condition columns, name -> [B, T] (see :attr:`Log.extras`).

    Raises:
      ValueError: wrong shapes, dt <= 0, a gap in a mask, an episode shorter than
        MIN_STEPS, non-finite values on real steps, angular velocities in deg/s.
    """
    cmd, vel = np.asarray(cmd, np.float64), np.asarray(vel, np.float64)
    if cmd.ndim != 3 or cmd.shape[-1] != 3 or vel.shape != cmd.shape:
        raise ValueError(f"cmd and vel must both be [B, T, 3]; got {cmd.shape}, {vel.shape}")
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    mask = np.ones(cmd.shape[:2], bool) if mask is None else np.asarray(mask, bool)
    episodes = [str(i) for i in range(len(cmd))] if episodes is None else list(map(str, episodes))
    if mask.shape != cmd.shape[:2] or len(episodes) != len(cmd):
        raise ValueError(f"mask must be {cmd.shape[:2]} and episodes {len(cmd)} long")
    lengths = mask.sum(1)
    prefix = np.arange(mask.shape[1])[None] < lengths[:, None]
    gaps = np.flatnonzero((mask != prefix).any(1))
    if gaps.size:
        raise ValueError(
            f"episodes {gaps[:_SHOWN].tolist()} have gaps in their mask; real steps must come first"
        )
    short = np.flatnonzero(lengths < MIN_STEPS)
    if short.size:
        raise ValueError(f"episodes {short[:_SHOWN].tolist()} have fewer than {MIN_STEPS} steps")
    bad = np.flatnonzero((~np.isfinite(cmd).all(-1) | ~np.isfinite(vel).all(-1))[mask])
    if bad.size:
        raise ValueError(
            f"non-finite commands or velocities at real steps {bad[:_SHOWN]} "
            "(flattened over episodes)"
        )
    flat = np.arange(1, mask.sum() + 1)
    _check_units(cmd[mask], vel[mask], flat)
    lines = np.zeros(mask.shape, np.int64)
    lines[mask] = flat + 1  # the CSV line write_log gives the step
    zero = ~mask[..., None]
    extras = {k: np.where(mask, np.asarray(v, np.float64), 0.0) for k, v in (extras or {}).items()}
    bad_extra = [k for k, v in extras.items() if v.shape != mask.shape or not np.isfinite(v).all()]
    if bad_extra:
        raise ValueError(f"extra columns {bad_extra} must be finite and [B, T] like the mask")
    return Log(
        tuple(episodes),
        float(dt),
        np.where(zero, 0.0, cmd),
        np.where(zero, 0.0, vel),
        mask,
        lines,
        extras,
    )


def write_log(
    path: str | Path,
    cmd: np.ndarray,
    vel: np.ndarray,
    dt: float,
    mask: np.ndarray | None = None,
    episodes: list[str] | None = None,
    extras: dict[str, np.ndarray] | None = None,
) -> Path:
    """Writes (command, achieved velocity) sequences as a measured-log CSV, atomically.

    Arguments and checks as :func:`log_from_arrays` (extra columns after the standard
    ones, by name); returns the path written.
    """
    log = log_from_arrays(cmd, vel, dt, mask, episodes, extras)
    names = sorted(log.extras)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*COLUMNS, *names])
        for e, name in enumerate(log.episodes):
            for t in np.flatnonzero(log.mask[e]):
                w.writerow(
                    [
                        name,
                        f"{t * log.dt:.6g}",
                        *(f"{x:.6g}" for x in log.cmd[e, t]),
                        *(f"{x:.6g}" for x in log.vel[e, t]),
                        *(f"{log.extras[k][e, t]:.6g}" for k in names),
                    ]
                )
    os.replace(tmp, path)
    return path
