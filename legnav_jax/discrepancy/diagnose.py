"""Diagnosis: which effects of the vocabulary the measured data show, found blind.

Forward selection per axis. Each round tests every effect not yet in an axis's model with
a likelihood-ratio test against that model (chi-square reference, degrees of freedom from
:data:`DOF`), controls the family-wise error over all effect x axis tests of the round
with Holm's step-down procedure, and on each axis adds the significant effect with the
largest ratio, but only if it also lowers the episode-wise cross-validated NLL of the
training episodes (so an effect that fits noise cannot win). It stops when no axis
gains an effect.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from scipy import stats

from legnav_jax.discrepancy.fit import DOF, EFFECTS, AxisData, fit_axis, nll
from legnav_jax.discrepancy.model import AXES, AxisParams, ExtendedModel
from legnav_jax.velocity_log import Log


@dataclasses.dataclass(frozen=True)
class DiagnosisConfig:
    """How the diagnosis decides."""

    alpha: float = 0.01
    """Family-wise error rate of each round's tests (Holm-Bonferroni)."""
    folds: int = 3
    """Episode folds of the cross-validation that must confirm an effect."""
    effects: tuple[str, ...] = EFFECTS
    """Effects to test (default: the whole vocabulary)."""
    max_rounds: int = 4
    """Most effects added per axis."""

    def __post_init__(self):
        if not 0.0 < self.alpha < 1.0:
            raise ValueError(f"alpha must be in (0, 1), got {self.alpha}")
        if self.folds < 2:
            raise ValueError(f"folds must be >= 2, got {self.folds}")
        unknown = set(self.effects) - set(EFFECTS)
        if unknown:
            raise ValueError(f"unknown effects {sorted(unknown)}; known: {', '.join(EFFECTS)}")


@dataclasses.dataclass(frozen=True)
class Test:
    """One likelihood-ratio test of an effect on an axis against the axis's current model.

    Attributes:
      round: selection round (0: against the base).
      name, axis: the effect and the axis tested.
      statistic: 2 (log L_with - log L_without) on the training episodes.
      df: degrees of freedom of its chi-square reference.
      p_value, p_holm: raw and Holm-adjusted (over the round's tests) p-values.
      nll_gain_per_step: statistic / 2 / training steps.
    """

    round: int
    name: str
    axis: str
    statistic: float
    df: int
    p_value: float
    p_holm: float
    nll_gain_per_step: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


TIE_LR = 2.0
"""Significant effects whose ratio is within this of the chosen one's (likelihoods within
one nat) explain the data as well; they are reported as alternatives (e.g. bias and scale
when an axis is always commanded the same)."""


class _Candidate(NamedTuple):
    """An effect tried on an axis in one round: its test and its fit."""

    axis: int
    name: str
    lr: float
    p_value: float
    p_holm: float
    params: AxisParams
    nll: float


@dataclasses.dataclass(frozen=True)
class Effect:
    """An effect found: its fitted parameters and the evidence for it.

    Attributes:
      name, axis: the effect (from EFFECTS) and the axis (from AXES).
      params: fitted parameters in report units (see :func:`effect_params`).
      evidence: round, statistic, df, p_value, p_holm, nll_gain_per_step,
        cv_nll_gain_per_step (cross-validated NLL drop per training step) and
        alternatives (effects on the axis that the data cannot tell from this one).
    """

    name: str
    axis: str
    params: dict[str, float]
    evidence: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Diagnosis:
    """Result of :func:`diagnose`.

    Attributes:
      effects: effects found, most explanatory first.
      model: the extended model fitted on the training episodes (every axis's noise scale
        is refitted, with or without effects).
      tests: every test run, by round.
    """

    effects: tuple[Effect, ...]
    model: ExtendedModel
    tests: tuple[Test, ...]


def holm(p_values: np.ndarray) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values [m] for raw p-values [m]."""
    p = np.asarray(p_values, np.float64)
    order = np.argsort(p)
    m = len(p)
    adjusted = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(adjusted, 1.0)
    return out


def effect_params(name: str, p: AxisParams, axis: int, dt: float) -> dict[str, float]:
    """The fitted parameters that describe effect ``name`` on an axis, in report units."""
    if name == "bias":
        return {"offset": p.bias}
    if name == "scale":
        return {"gain": p.gain}
    if name == "heteroscedastic":
        return {"slope": p.slope, "std0": p.std0}
    if name == "coupling":
        others = [b for b in range(3) if b != axis]
        return {
            **{AXES[b]: p.coupling[b] for b in others},
            **{f"abs_{AXES[b]}": p.coupling_abs[b] for b in others},
        }
    if name == "latency":
        return {"steps": p.delay, "seconds": p.delay * dt}
    if name == "lag":
        tau = math.inf if p.alpha >= 1.0 else -dt / math.log(1.0 - p.alpha)
        return {"alpha": p.alpha, "time_constant_s": tau}
    if name == "deadband":
        return {"threshold": p.deadband}
    if name == "saturation":
        return {"limit": p.saturation}
    return {"dof": p.dof, "scale": p.std0}


def folds_of(n: int, k: int, seed: int = 0) -> list[np.ndarray]:
    """``k`` disjoint episode index sets covering 0..n-1, shuffled with ``seed``."""
    return np.array_split(np.random.default_rng(seed).permutation(n), k)


def cv_nll(log: Log, axis: int, start: AxisParams, effects: frozenset[str], folds: int) -> float:
    """Cross-validated NLL of one axis: fit on k-1 episode folds, score the k-th, summed."""
    total = 0.0
    parts = folds_of(len(log.episodes), folds)
    for i, held in enumerate(parts):
        train = np.concatenate([f for j, f in enumerate(parts) if j != i])
        fitted, _ = fit_axis(AxisData.of(log.subset(train), axis), start, effects)
        total += nll(fitted, AxisData.of(log.subset(held), axis))
    return total


def diagnose(
    log: Log, base: ExtendedModel, config: DiagnosisConfig = DiagnosisConfig()
) -> Diagnosis:
    """Finds the effects in ``log`` (training episodes) relative to ``base``.

    Args:
      log: training episodes; at least ``config.folds`` of them.
      base: the simulator's model; disabled effects keep its values.
      config: significance level, folds, effects tested.

    Returns:
      The effects found (ordered by NLL gain per step), the fitted model, all tests.
    """
    if len(log.episodes) < config.folds:
        raise ValueError(
            f"diagnosis needs at least {config.folds} training episodes, got "
            f"{len(log.episodes)}; log more episodes or lower folds"
        )
    data = [AxisData.of(log, a) for a in range(3)]
    steps = log.steps
    chosen: list[frozenset[str]] = [frozenset()] * 3
    fits = [fit_axis(data[a], base.axes[a], chosen[a]) for a in range(3)]
    cv = [math.nan] * 3
    open_axes = [True] * 3
    effects: list[Effect] = []
    tests: list[Test] = []
    for rnd in range(config.max_rounds):
        candidates = []
        for a in range(3):
            if not open_axes[a]:
                continue
            for name in config.effects:
                if name in chosen[a]:
                    continue
                params, alt_nll = fit_axis(data[a], base.axes[a], chosen[a] | {name})
                lr = max(2.0 * (fits[a][1] - alt_nll), 0.0)
                candidates.append(
                    _Candidate(
                        a, name, lr, float(stats.chi2.sf(lr, DOF[name])), 0.0, params, alt_nll
                    )
                )
        if not candidates:
            break
        adjusted = holm(np.array([c.p_value for c in candidates]))
        candidates = [
            c._replace(p_holm=float(q)) for c, q in zip(candidates, adjusted, strict=True)
        ]
        tests += [
            Test(
                rnd,
                c.name,
                AXES[c.axis],
                c.lr,
                DOF[c.name],
                c.p_value,
                c.p_holm,
                c.lr / 2.0 / steps,
            )
            for c in candidates
        ]
        added = False
        for a in range(3):
            significant = sorted(
                (c for c in candidates if c.axis == a and c.p_holm < config.alpha),
                key=lambda c: -c.lr,
            )
            accepted = False
            for c in significant:
                if math.isnan(cv[a]):
                    cv[a] = cv_nll(log, a, base.axes[a], chosen[a], config.folds)
                cv_alt = cv_nll(log, a, base.axes[a], chosen[a] | {c.name}, config.folds)
                if cv_alt >= cv[a]:
                    continue
                effects.append(
                    Effect(
                        c.name,
                        AXES[a],
                        {},
                        {
                            "round": rnd,
                            "statistic": c.lr,
                            "df": DOF[c.name],
                            "p_value": c.p_value,
                            "p_holm": c.p_holm,
                            "nll_gain_per_step": c.lr / 2.0 / steps,
                            "cv_nll_gain_per_step": (cv[a] - cv_alt) / steps,
                            "alternatives": [
                                o.name for o in significant if o is not c and c.lr - o.lr < TIE_LR
                            ],
                        },
                    )
                )
                chosen[a], fits[a], cv[a] = chosen[a] | {c.name}, (c.params, c.nll), cv_alt
                accepted = added = True
                break
            open_axes[a] = open_axes[a] and accepted
        if not added:
            break
    # Every axis keeps its fitted noise scale, with or without effects.
    axes = tuple(f[0] for f in fits)
    model = ExtendedModel.from_axes(axes, log.dt)
    effects = [
        dataclasses.replace(
            e, params=effect_params(e.name, axes[AXES.index(e.axis)], AXES.index(e.axis), log.dt)
        )
        for e in effects
    ]
    effects.sort(key=lambda e: -e.evidence["nll_gain_per_step"])
    return Diagnosis(tuple(effects), model, tuple(tests))


def _effective_base(p: AxisParams, d: AxisData) -> AxisParams:
    """The base axis as declared, its noise scale fitted only where it declares none."""
    if p.std0 > 0:
        return p
    fitted, _ = fit_axis(d, p, frozenset())
    return fitted


def effective_base(base: ExtendedModel, log: Log) -> ExtendedModel:
    """``base`` with a fitted noise scale on axes that declare zero noise (e.g. ``none``)."""
    return ExtendedModel.from_axes(
        tuple(_effective_base(p, AxisData.of(log, a)) for a, p in enumerate(base.axes)), log.dt
    )
