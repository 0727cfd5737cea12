"""Maximum-likelihood fit of one axis of the extended model with a chosen set of effects.

The axes of :class:`ExtendedModel` are conditionally independent given the commands, so
the likelihood factorises and each axis is fitted alone. For fixed "shape" parameters
(latency, lag, deadband, saturation) the mean is linear in gain, coupling and bias (the
lag filter is linear), so those come from weighted least squares; the noise parameters
(scale, heteroscedastic slope, Student-t dof) from a bounded quasi-Newton fit of the
likelihood (SLSQP: in this scipy it is many times faster than L-BFGS-B on these 1-3
parameter problems). Shapes are searched on grids (the likelihood is piecewise constant in a
threshold) by coordinate descent, alternating with the linear and noise fits; Student-t
noise enters the least squares through its EM weights.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import optimize, special

from legnav_jax.discrepancy.model import (
    MAX_DELAY,
    AxisParams,
    axis_target,
    delayed,
    lag_filter,
)
from legnav_jax.velocity_log import Log

EFFECTS = (
    "bias",
    "scale",
    "heteroscedastic",
    "coupling",
    "latency",
    "lag",
    "deadband",
    "saturation",
    "heavy_tail",
)
"""The discrepancy vocabulary (part of the API)."""

DOF = {
    "bias": 1,
    "scale": 1,
    "heteroscedastic": 1,
    "coupling": 4,
    "latency": 1,
    "lag": 1,
    # A threshold is a change point: its likelihood ratio runs above chi2(1), so two
    # degrees of freedom (checked on null data by tests/discrepancy).
    "deadband": 2,
    "saturation": 2,
    "heavy_tail": 1,
}
"""Degrees of freedom of each effect's likelihood-ratio test (chi-square reference)."""

SHAPE_PARAM = {
    "latency": "delay",
    "lag": "alpha",
    "deadband": "deadband",
    "saturation": "saturation",
}
"""Effects whose parameter is searched on a grid."""

ALPHA_GRID = np.linspace(0.05, 1.0, 20)
"""Lag alpha candidates before the bounded scalar refinement."""

THRESHOLD_POINTS = 41
"""Grid points for deadband and saturation thresholds."""

REFINE_POINTS = 32
"""Most thresholds tried between two grid points (midpoints of distinct |command| values)."""

MAX_DOF = 200.0
"""Upper bound of the fitted Student-t dof (beyond it the noise is Gaussian)."""

MIN_SCALE = 1e-6
"""Smallest noise scale the fit allows; axis units."""


@dataclasses.dataclass(frozen=True)
class AxisData:
    """One axis of a log, flattened where possible.

    Attributes:
      axis: 0, 1, 2 for vx, vy, wz.
      cmd: [E, T, 3] commands.
      y: [E, T] measured velocity of the axis.
      mask: [E, T] real steps.
    """

    axis: int
    cmd: np.ndarray
    y: np.ndarray
    mask: np.ndarray

    @classmethod
    def of(cls, log: Log, axis: int) -> AxisData:
        return cls(axis, log.cmd, log.vel[..., axis], log.mask)

    @property
    def speed(self) -> np.ndarray:
        """[E, T] |command| of the axis (what heteroscedastic noise grows with)."""
        return np.abs(self.cmd[..., self.axis])


_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def residual_logpdf(r: np.ndarray, scale: np.ndarray, dof: float) -> np.ndarray:
    """Log density of residuals ``r`` under N(0, scale^2) (dof inf) or scale * t(dof).

    Written out (rather than scipy.stats) because the fits evaluate it thousands of times.
    """
    z = r / scale
    if math.isinf(dof):
        return -_HALF_LOG_2PI - np.log(scale) - 0.5 * z * z
    const = (
        special.gammaln(0.5 * (dof + 1.0))
        - special.gammaln(0.5 * dof)
        - 0.5 * math.log(dof * math.pi)
    )
    return const - np.log(scale) - 0.5 * (dof + 1.0) * np.log1p(z * z / dof)


def mean_of(p: AxisParams, d: AxisData) -> np.ndarray:
    """Noise-free response [E, T] of the axis."""
    return lag_filter(axis_target(p, d.axis, d.cmd), p.alpha)


def scale_of(p: AxisParams, d: AxisData) -> np.ndarray:
    """Noise scale [E, T] of the axis."""
    return p.std0 + p.slope * d.speed


def logpdf(p: AxisParams, d: AxisData) -> np.ndarray:
    """Log density [E, T] of each measured step under the axis model (0 on padding)."""
    r, s = d.y - mean_of(p, d), np.maximum(scale_of(p, d), MIN_SCALE)
    return np.where(d.mask, residual_logpdf(r, s, p.dof), 0.0)


def nll(p: AxisParams, d: AxisData) -> float:
    """Negative log-likelihood of the axis, summed over real steps."""
    return -float(logpdf(p, d).sum())


def _weights(p: AxisParams, d: AxisData) -> np.ndarray:
    s2 = np.maximum(scale_of(p, d), MIN_SCALE) ** 2
    w = 1.0 / s2
    if not math.isinf(p.dof):
        r = d.y - mean_of(p, d)
        w = w * (p.dof + 1.0) / (p.dof + r * r / s2)
    return np.where(d.mask, w, 0.0)


def fit_linear(p: AxisParams, d: AxisData, effects: frozenset[str]) -> AxisParams:
    """Weighted least squares for the enabled linear terms (gain, coupling, bias)."""
    names = []
    off = dataclasses.replace(
        p,
        gain=0.0 if "scale" in effects else p.gain,
        coupling=(0.0, 0.0, 0.0) if "coupling" in effects else p.coupling,
        coupling_abs=(0.0, 0.0, 0.0) if "coupling" in effects else p.coupling_abs,
        bias=0.0 if "bias" in effects else p.bias,
    )
    columns = []
    if "scale" in effects:
        unit = dataclasses.replace(
            off, gain=1.0, coupling=(0.0, 0.0, 0.0), coupling_abs=(0.0, 0.0, 0.0), bias=0.0
        )
        columns.append(lag_filter(axis_target(unit, d.axis, d.cmd), p.alpha))
        names.append("gain")
    others = [b for b in range(3) if b != d.axis]
    if "coupling" in effects:
        x = delayed(d.cmd, p.delay)
        columns += [lag_filter(f(x[..., b]), p.alpha) for f in (np.asarray, np.abs) for b in others]
        names += ["coupling"] * 4
    if "bias" in effects:
        columns.append(lag_filter(np.ones_like(d.y), p.alpha))
        names.append("bias")
    if not columns:
        return p
    w = np.sqrt(_weights(p, d)).ravel()
    target = (d.y - mean_of(off, d)).ravel()
    design = np.stack([c.ravel() for c in columns], -1)
    beta, *_ = np.linalg.lstsq(design * w[:, None], target * w, rcond=None)
    values = dict(zip(names, beta, strict=True))
    coupling, coupling_abs = list(p.coupling), list(p.coupling_abs)
    if "coupling" in effects:
        first = names.index("coupling")
        for i, b in enumerate(others):
            coupling[b] = float(beta[first + i])
            coupling_abs[b] = float(beta[first + 2 + i])
    return dataclasses.replace(
        p,
        gain=float(values.get("gain", p.gain)),
        coupling=tuple(coupling),
        coupling_abs=tuple(coupling_abs),
        bias=float(values.get("bias", p.bias)),
    )


def fit_noise(p: AxisParams, d: AxisData, effects: frozenset[str]) -> AxisParams:
    """Noise scale, and slope / dof where enabled, by maximum likelihood."""
    r = (d.y - mean_of(p, d))[d.mask]
    speed = d.speed[d.mask]
    hetero, heavy = "heteroscedastic" in effects, "heavy_tail" in effects
    rms = max(float(np.sqrt(np.mean(r * r))), MIN_SCALE)
    if not hetero and not heavy:
        if math.isinf(p.dof) and p.slope == 0.0:
            return dataclasses.replace(p, std0=rms)  # closed-form Gaussian MLE

    def unpack(theta):
        i = iter(theta)
        std0 = math.exp(next(i))
        slope = math.exp(next(i)) if hetero else p.slope
        dof = math.exp(next(i)) if heavy else p.dof
        return std0, slope, dof

    def objective(theta):
        std0, slope, dof = unpack(theta)
        return -float(residual_logpdf(r, std0 + slope * speed, dof).sum())

    theta0 = [math.log(p.std0 if p.std0 > 0 else rms)]
    bounds = [(math.log(MIN_SCALE), math.log(10 * rms + MIN_SCALE))]
    if hetero:
        theta0.append(math.log(max(p.slope, 0.02)))
        bounds.append((math.log(1e-6), math.log(10.0)))
    if heavy:
        theta0.append(math.log(p.dof if math.isfinite(p.dof) else 5.0))
        bounds.append((math.log(0.5), math.log(MAX_DOF)))
    theta0 = [min(max(t, lo), hi) for t, (lo, hi) in zip(theta0, bounds, strict=True)]
    res = optimize.minimize(objective, theta0, method="SLSQP", bounds=bounds)
    std0, slope, dof = unpack(res.x)
    return dataclasses.replace(p, std0=std0, slope=slope, dof=dof)


def _grid(name: str, d: AxisData) -> np.ndarray:
    top = float(np.max(d.speed[d.mask])) if d.mask.any() else 1.0
    if name == "delay":
        return np.arange(MAX_DELAY + 1)
    if name == "alpha":
        return ALPHA_GRID
    if top == 0.0:  # never commanded: nothing to threshold
        return np.array([0.0 if name == "deadband" else math.inf])
    if name == "deadband":
        return np.linspace(0.0, 0.8 * top, THRESHOLD_POINTS)
    return np.append(np.linspace(0.1 * top, top, THRESHOLD_POINTS - 1), math.inf)


def _with(p: AxisParams, name: str, value: float) -> AxisParams:
    return dataclasses.replace(p, **{name: int(value) if name == "delay" else float(value)})


def _refine_threshold(grid: np.ndarray, best: int, d: AxisData, delay: int) -> np.ndarray:
    """Thresholds between neighbouring grid points at which the likelihood can change:
    midpoints of consecutive distinct |command| values of the (delayed) axis."""
    if len(grid) < 3:
        return np.zeros(0)
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    if not math.isfinite(hi):
        hi = grid[-2]
    speed = np.abs(delayed(d.cmd, delay)[..., d.axis])[d.mask]
    values = np.unique(speed[(speed > lo) & (speed < hi)])
    if len(values) > REFINE_POINTS + 1:  # long logs: evenly spaced by rank
        values = values[np.linspace(0, len(values) - 1, REFINE_POINTS + 1).astype(int)]
    return 0.5 * (values[1:] + values[:-1])


def _search(p: AxisParams, d: AxisData, effects: frozenset[str], name: str) -> AxisParams:
    """Best value of one shape parameter, the others fixed (linear terms refitted)."""

    def score(value):
        q = fit_linear(_with(p, name, value), d, effects)
        return nll(q, d), q

    grid = _grid(name, d)
    scored = [score(v) for v in grid]
    best = int(np.argmin([s for s, _ in scored]))
    best_nll, q = scored[best]
    if name == "alpha":
        lo, hi = ALPHA_GRID[max(best - 1, 0)], ALPHA_GRID[min(best + 1, len(ALPHA_GRID) - 1)]
        res = optimize.minimize_scalar(
            lambda a: score(a)[0], bounds=(lo, hi), method="bounded", options={"xatol": 1e-3}
        )
        if res.fun < best_nll:
            q = score(res.x)[1]
    elif name in ("deadband", "saturation"):
        for value in _refine_threshold(grid, best, d, p.delay):
            s, candidate = score(value)
            if s < best_nll:
                best_nll, q = s, candidate
    return q


def fit_axis(
    d: AxisData, start: AxisParams, effects: frozenset[str], sweeps: int = 2
) -> tuple[AxisParams, float]:
    """Maximum-likelihood parameters of one axis with ``effects`` free, the rest at ``start``.

    The noise scale ``std0`` is always fitted (the base's own noise level is a nuisance
    parameter, not a discrepancy).

    Args:
      d: the axis data (training episodes).
      start: base parameters of the axis; disabled effects keep these values.
      effects: names from :data:`EFFECTS` to fit.
      sweeps: rounds of coordinate descent over shape, linear and noise parameters.

    Returns:
      (params, nll): fitted parameters and the summed negative log-likelihood.
    """
    unknown = set(effects) - set(EFFECTS)
    if unknown:
        raise ValueError(f"unknown effects {sorted(unknown)}; known: {', '.join(EFFECTS)}")
    p = fit_noise(fit_linear(start, d, effects), d, effects)
    shapes = [SHAPE_PARAM[e] for e in EFFECTS if e in effects and e in SHAPE_PARAM]
    for _ in range(sweeps):
        for name in shapes:
            p = _search(p, d, effects, name)
        p = fit_noise(fit_linear(p, d, effects), d, effects)
    return p, nll(p, d)
