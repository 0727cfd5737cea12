"""The whole analysis of a measured log: split, diagnose, held-out gain, report files."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from legnav_jax import actuation
from legnav_jax.actuation.residual import ResidualModel
from legnav_jax.discrepancy import residual as residual_lib
from legnav_jax.discrepancy.diagnose import (
    Diagnosis,
    DiagnosisConfig,
    diagnose,
    effective_base,
)
from legnav_jax.discrepancy.gain import heldout
from legnav_jax.discrepancy.model import AXES, ExtendedModel
from legnav_jax.discrepancy.poses import Derivation, actuation_only
from legnav_jax.velocity_log import Log, write_log

HELDOUT_FRACTION = 0.3
"""Share of episodes held out for the gain (the rest fit and select the model)."""


def base_model(spec: str | Path, dt: float = 1.0) -> ExtendedModel:
    """The base as an :class:`ExtendedModel`: a preset name or a model .json file.

    Raises:
      ValueError: unknown spec, or a model of a kind the analysis cannot extend.
    """
    model = actuation.load(spec)
    if isinstance(model, ExtendedModel):
        return model
    if isinstance(model, actuation.GaussianNoise):
        return ExtendedModel.from_gaussian(model, dt)
    raise ValueError(
        f"base {spec!r} is a {type(model).__name__}; the analysis extends Gaussian presets "
        "and extended_actuation models only"
    )


def split(
    log: Log, fraction: float = HELDOUT_FRACTION, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Episode indices (train, held out), shuffled with ``seed``; at least one held out."""
    n = len(log.episodes)
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"held-out fraction must be in (0, 1), got {fraction}")
    order = np.random.default_rng(seed).permutation(n)
    k = max(1, int(round(fraction * n)))
    return np.sort(order[k:]), np.sort(order[:k])


@dataclasses.dataclass(frozen=True)
class Analysis:
    """Everything the report shows.

    Attributes:
      diagnosis: effects, fitted model (training episodes) and tests.
      declared: the base as given.
      base: the base as scored (zero noise scales fitted on the training episodes).
      heldout: base versus extended scores on the held-out episodes.
      train_episodes, heldout_episodes: the episode ids of each part.
      structure: what the extended model leaves in the training residuals
        (:func:`~legnav_jax.discrepancy.residual.structure`: whiteness, predictability
        and drift tests), with the residual model's held-out scores under ``heldout``
        when structure was left.
      residual: the learned residual model (None when the residuals are white).
    """

    diagnosis: Diagnosis
    declared: ExtendedModel
    base: ExtendedModel
    heldout: dict[str, Any]
    train_episodes: tuple[str, ...]
    heldout_episodes: tuple[str, ...]
    structure: dict[str, Any] = dataclasses.field(default_factory=dict)
    residual: ResidualModel | None = None


def analyze(
    log: Log, base: ExtendedModel, config: DiagnosisConfig | None = None, seed: int = 0
) -> Analysis:
    """Splits ``log`` by episode, diagnoses the training part, scores the held-out part.

    Args:
      log: the measured log.
      base: the simulator's model (see :func:`base_model`).
      config: diagnosis settings (default :class:`DiagnosisConfig`).
      seed: seed of the episode split.
    """
    config = DiagnosisConfig() if config is None else config
    need = config.folds + 1
    if len(log.episodes) < need:
        raise ValueError(
            f"the analysis needs at least {need} episodes ({config.folds} to fit and "
            f"cross-validate, 1 held out), the log has {len(log.episodes)}"
        )
    base = dataclasses.replace(base, dt=log.dt)
    train_idx, test_idx = split(log, seed=seed)
    train, test = log.subset(train_idx), log.subset(test_idx)
    diagnosis = diagnose(train, base, config)
    scored_base = effective_base(base, train)
    found = residual_lib.structure(diagnosis.model, train, config.alpha)
    learned = found.pop("residual_model")
    if learned is not None:
        found["heldout"] = residual_lib.residual_scores(diagnosis.model, learned, test)
    return Analysis(
        diagnosis,
        base,
        scored_base,
        heldout(scored_base, diagnosis.model, test),
        train.episodes,
        test.episodes,
        found,
        learned,
    )


def _clean(x: Any) -> Any:
    """JSON-safe copy: non-finite floats become None, NumPy scalars Python numbers."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def report_dict(a: Analysis, source: str, base_spec: str) -> dict[str, Any]:
    """The content of report.json."""
    return _clean(
        {
            "log": source,
            "base": base_spec,
            "dt": a.base.dt,
            "train_episodes": list(a.train_episodes),
            "heldout_episodes": list(a.heldout_episodes),
            "effects": [e.to_dict() for e in a.diagnosis.effects],
            "heldout": a.heldout,
            "noise_scale": {
                axis: {"base": b.std0, "scored_base": s.std0, "fitted": x.std0}
                for axis, b, s, x in zip(
                    AXES, a.declared.axes, a.base.axes, a.diagnosis.model.axes, strict=True
                )
            },
            "tests": [t.to_dict() for t in a.diagnosis.tests],
            "structure": a.structure,
            "base_model": a.base.to_dict(),
            "extended_model": a.diagnosis.model.to_dict(),
        }
    )


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def report_markdown(report: dict[str, Any], plots: list[str]) -> str:
    """A readable report.md from the report.json content."""
    h = report["heldout"]
    lines = [
        "# Discrepancy report",
        "",
        f"Log `{report['log']}`, base model `{report['base']}`, dt {report['dt']} s; "
        f"{len(report['train_episodes'])} training and {len(report['heldout_episodes'])} "
        "held-out episodes.",
        "",
        "## Effects found (most explanatory first)",
        "",
    ]
    if report["effects"]:
        lines += [
            "| effect | axis | parameters | LR statistic | p (Holm) | NLL gain/step |",
            "|---|---|---|---|---|---|",
        ]
        for e in report["effects"]:
            params = ", ".join(f"{k} = {_fmt(v)}" for k, v in e["params"].items())
            ev = e["evidence"]
            lines.append(
                f"| {e['name']} | {e['axis']} | {params} | {_fmt(ev['statistic'])} | "
                f"{ev['p_holm']:.2g} | {_fmt(ev['nll_gain_per_step'])} |"
            )
        for e in report["effects"]:
            if e["evidence"]["alternatives"]:
                lines.append(
                    f"\n{e['name']} on {e['axis']} explains the data as well as "
                    f"{', '.join(e['evidence']['alternatives'])}: the log cannot tell "
                    "them apart (vary the commands on that axis)."
                )
    else:
        lines.append(
            "None: the base model explains the data (no test significant after "
            "Holm-Bonferroni, or no cross-validated gain)."
        )
    lines += [
        "",
        "## Held-out gain",
        "",
        "| | base | extended |",
        "|---|---|---|",
        f"| NLL per step | {_fmt(h['base_nll'])} | {_fmt(h['extended_nll'])} |",
        f"| velocity RMSE | {_fmt(h['base_rmse'])} | {_fmt(h['extended_rmse'])} |",
        f"| position error after {h['pose_window_s']:g} s (m) | {_fmt(h['base_pose_error_m'])} "
        f"| {_fmt(h['extended_pose_error_m'])} |",
        f"| heading error after {h['pose_window_s']:g} s (rad) | "
        f"{_fmt(h['base_yaw_error_rad'])} | {_fmt(h['extended_yaw_error_rad'])} |",
        "",
        f"{h['steps']} held-out steps, {h['pose_windows']} pose windows.",
        "",
        "## Noise scale",
        "",
        "Base as declared, as scored (a declared 0 is fitted on the training episodes, "
        "else a likelihood is undefined) and as fitted in the extended model.",
        "",
        "| axis | base | scored base | fitted |",
        "|---|---|---|---|",
        *(
            f"| {k} | {_fmt(v['base'])} | {_fmt(v['scored_base'])} | {_fmt(v['fitted'])} |"
            for k, v in report["noise_scale"].items()
        ),
        "",
        "## First-round tests (every effect x axis against the base)",
        "",
        "| effect | axis | LR | df | p | p (Holm) |",
        "|---|---|---|---|---|---|",
    ]
    for t in report["tests"]:
        if t["round"] == 0:
            lines.append(
                f"| {t['name']} | {t['axis']} | {_fmt(t['statistic'])} | {t['df']} | "
                f"{t['p_value']:.2g} | {t['p_holm']:.2g} |"
            )
    s = report.get("structure") or {}
    if s:
        lines += ["", "## What the named effects leave", ""]
        lines += [
            "| test | axis | statistic | df | p (Holm) |",
            "|---|---|---|---|---|",
            *(
                f"| {t['test']} | {t['axis']} | {_fmt(t['statistic'])} | {t['df']} | "
                f"{t['p_holm']:.2g} |"
                for t in s["tests"]
            ),
            "",
        ]
        for t in s.get("conditions", []):
            lo, hi = t["range"]
            lines.append(
                f"Condition: the {t['axis']} gain depends on column `{t['test'][8:]}`: "
                f"{_fmt(t['gain_start'])} at {_fmt(lo)}, {_fmt(t['gain_end'])} at {_fmt(hi)} "
                "(the fitted model holds the log's mean condition)."
            )
        for t in s["drift"]:
            lines.append(
                f"Drift: the {t['axis']} gain changes over the log, from "
                f"{_fmt(t['gain_start'])} in its first episode to {_fmt(t['gain_end'])} in its "
                "last (file order): non-stationary, e.g. a battery draining; the fitted model "
                "holds its mean."
            )
        if s["structure_left"]:
            h = s["heldout"]
            lines.append(
                "\nThe residuals keep structure that no named effect explains: a learned "
                "residual model (`residual_model.json`, usable as `NOISE=`) scores on the "
                f"held-out episodes NLL/step {_fmt(h['extended_nll'])} -> "
                f"{_fmt(h['residual_nll'])}, RMSE {_fmt(h['extended_rmse'])} -> "
                f"{_fmt(h['residual_rmse'])} (one-step, measured previous velocity)."
            )
        else:
            lines.append(
                "\nNo structure left beyond drift and conditions: the residuals are white "
                "and unpredictable."
            )
    if "measurement" in report:
        m = report["measurement"]
        sigma, vstd = m["pose_sigma"], m["velocity_std"]
        lines += [
            "",
            "## Measurement noise (pose log)",
            "",
            f"Velocities derived from poses at {m['dt']} s steps (boundary regressions of "
            f"+-{m['half_window_s']:.3g} s): {m['steps_kept']} of {m['steps_commanded']} "
            f"commanded steps kept in {m['segments']} segments ({m['steps_dropped']} dropped "
            "at pose dropouts).",
            "",
            f"Pose noise: x {_fmt(sigma['x_m'])} m, y {_fmt(sigma['y_m'])} m, yaw "
            f"{_fmt(sigma['yaw_rad'])} rad ({m['windows']} local fits). It adds a velocity "
            f"noise of vx {_fmt(vstd['vx'])}, vy {_fmt(vstd['vy'])} m/s, wz "
            f"{_fmt(vstd['wz'])} rad/s to every step, which model.json leaves out: its noise "
            "scales are the robot's own (the fit to the measured steps is "
            "`extended_model_as_measured` in report.json).",
        ]
    lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    lines += [
        "",
        "## Extended model",
        "",
        "Use it with `NOISE=<this dir>/model.json`.",
        "",
        "```json",
        json.dumps(report["extended_model"], indent=2),
        "```",
        "",
    ]
    return "\n".join(lines)


def write_report(
    a: Analysis,
    log: Log,
    out: str | Path,
    source: str,
    base_spec: str,
    derivation: Derivation | None = None,
) -> Path:
    """Writes report.json, report.md, model.json and residual PNGs into ``out``.

    With the ``derivation`` of a pose log, the report gains its measurement section and
    the derived velocity log (``derived_log.csv``), and model.json is the fitted model
    with the measurement noise taken out (:func:`~legnav_jax.discrepancy.poses.
    actuation_only`); the model as fitted to the measured steps stays in report.json.

    Files are written into a temporary folder first and moved into ``out`` only when all
    exist, report.json last, so a failure never leaves a half-written report.
    """
    from legnav_jax.discrepancy.plots import residual_plots

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.tmp"))
    try:
        report = report_dict(a, source, base_spec)
        names = []
        if derivation is not None:
            velocity_std = derivation.noise.velocity_std
            report["measurement"] = _clean(derivation.to_dict())
            report["extended_model_as_measured"] = report["extended_model"]
            report["extended_model"] = actuation_only(a.diagnosis.model, velocity_std).to_dict()
            d = derivation.log
            write_log(tmp / "derived_log.csv", d.cmd, d.vel, d.dt, d.mask, list(d.episodes))
            names.append("derived_log.csv")
        if a.residual is not None:
            residual = a.residual
            if derivation is not None:
                residual = dataclasses.replace(
                    residual, base=actuation_only(residual.base, derivation.noise.velocity_std)
                )
            (tmp / "residual_model.json").write_text(json.dumps(_clean(residual.to_dict())))
            names.append("residual_model.json")
        plots = residual_plots(log, a.base, a.diagnosis.model, tmp)
        (tmp / "report.md").write_text(report_markdown(report, plots))
        (tmp / "model.json").write_text(json.dumps(report["extended_model"], indent=2))
        (tmp / "report.json").write_text(json.dumps(report, indent=2))
        out.mkdir(exist_ok=True)
        for name in [*names, *plots, "report.md", "model.json", "report.json"]:
            os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out / "report.json"
