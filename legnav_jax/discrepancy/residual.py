"""What the named effects leave in the residuals: tests for structure, a drift test, and
a learned residual model fitted with optax when structure is left.

* **Whiteness** (:func:`whiteness`): the fitted model's standardised residuals of every
  axis, autocorrelated within episodes at lags 1..``lags`` (pooled Box-Pierce: Q = sum_k
  N_k rho_k^2, chi^2 with ``lags`` dof under white noise).
* **Predictability** (:func:`predictability`): a regression of each axis's standardised
  residual on the residual model's features (commands now and before, the previous
  velocity, |command|) and their products with the command, F-tested: structure that is
  not autocorrelated (a speed- or turn-dependent gain) shows here.
* **Drift** (:func:`drift`): a gain that changes over the log (a battery draining over a
  day of logging): the residual regressed on command x the episode's position in the
  log (file order, 0 first, 1 last), t-tested; reported as the gain at the start and at
  the end.
* **Conditions** (:func:`conditions`): the same against every extra numeric column the
  log has (payload, terrain roughness, battery voltage): a gain that depends on it,
  reported as the gain at its lowest and highest value.

When a test is significant (Holm over all of them), :func:`fit_residual` fits
:class:`~legnav_jax.actuation.residual.ResidualModel` on the training episodes (adamw,
full batch, the best of periodic checks on a validation part kept) and
:func:`residual_scores` measures it on the held-out ones: one-step NLL and RMSE, with the
measured previous velocity as the feature (teacher forcing).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from scipy import stats

from legnav_jax.actuation.residual import AXIS_NAMES, ResidualMLP, ResidualModel, features
from legnav_jax.discrepancy.diagnose import holm
from legnav_jax.discrepancy.fit import residual_logpdf
from legnav_jax.discrepancy.model import AXES, ExtendedModel, predict_mean, predict_scale
from legnav_jax.velocity_log import Log

MIN_SCALE = 1e-6


@dataclasses.dataclass(frozen=True)
class ResidualConfig:
    """How the residual model is fitted.

    Attributes:
      hidden: widths of the MLP's tanh layers.
      steps: full-batch adamw steps.
      learning_rate: adamw's learning rate.
      weight_decay: adamw's decoupled weight decay.
      check_every: steps between validation checks (the best check's params are kept).
      val_fraction: share of the training episodes used only for those checks.
      seed: parameter initialisation and validation split.
    """

    hidden: tuple[int, ...] = (16,)
    steps: int = 2000
    learning_rate: float = 1e-3
    weight_decay: float = 1e-2
    check_every: int = 25
    val_fraction: float = 0.2
    seed: int = 0


def step_features(log: Log) -> np.ndarray:
    """[E, T, 12] unscaled features of every step (previous command and velocity zero
    on an episode's first step, as at run time)."""
    prev_cmd, prev_vel = np.zeros_like(log.cmd), np.zeros_like(log.vel)
    prev_cmd[:, 1:], prev_vel[:, 1:] = log.cmd[:, :-1], log.vel[:, :-1]
    return np.asarray(features(log.cmd, prev_cmd, prev_vel))


def standardised(model: ExtendedModel, log: Log) -> tuple[np.ndarray, np.ndarray]:
    """(residual [E, T, 3], its scale [E, T, 3]) of the model's mean on the log."""
    r = log.vel - predict_mean(model, log.cmd)
    return r, np.maximum(predict_scale(model, log.cmd), MIN_SCALE)


def whiteness(model: ExtendedModel, log: Log, lags: int = 10) -> list[dict[str, Any]]:
    """Per axis: pooled Box-Pierce statistic and p-value of the standardised residuals."""
    r, s = standardised(model, log)
    z = np.where(log.mask[..., None], r / s, 0.0)
    out = []
    for a, axis in enumerate(AXES):
        za = z[..., a] - z[..., a][log.mask].mean() * log.mask
        var = float(np.sum(za * za))
        q = 0.0
        for k in range(1, lags + 1):
            both = log.mask[:, k:] & log.mask[:, :-k]
            n_k = int(both.sum())
            if n_k < 2 or var == 0:
                continue
            rho = float(np.sum(za[:, k:] * za[:, :-k] * both)) / var * log.steps / n_k
            q += n_k * rho * rho
        out.append(
            {
                "test": "whiteness",
                "axis": axis,
                "statistic": q,
                "df": lags,
                "p_value": float(stats.chi2.sf(q, lags)),
            }
        )
    return out


def predictability(model: ExtendedModel, log: Log) -> list[dict[str, Any]]:
    """Per axis: F-test of the standardised residual on features and feature x command."""
    r, s = standardised(model, log)
    x = step_features(log)[log.mask]
    x = x / np.maximum(x.std(0), 1e-9)
    out = []
    for a, axis in enumerate(AXES):
        y = (r / s)[log.mask][:, a]
        design = np.column_stack([np.ones(len(y)), x, x * x[:, a : a + 1]])
        design = design[:, np.linalg.norm(design, axis=0) > 0]
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        rss1 = float(np.sum((y - design @ coef) ** 2))
        rss0 = float(np.sum((y - y.mean()) ** 2))
        df1, df2 = design.shape[1] - 1, len(y) - design.shape[1]
        f = ((rss0 - rss1) / df1) / max(rss1 / df2, 1e-300) if df2 > 0 else 0.0
        out.append(
            {
                "test": "predictability",
                "axis": axis,
                "statistic": f,
                "df": df1,
                "p_value": float(stats.f.sf(f, df1, df2)) if df2 > 0 else 1.0,
                "explained": 1.0 - rss1 / max(rss0, 1e-300),
            }
        )
    return out


def _gain_trend(
    model: ExtendedModel, log: Log, covariate: np.ndarray, test: str
) -> list[dict[str, Any]]:
    """Per axis: does the axis's gain change with ``covariate`` [E, T]? The residual
    regressed on command x (covariate - its mean), weighted by the noise scale, t-tested;
    the gain at the covariate's lowest and highest values."""
    r, s = standardised(model, log)
    cov = covariate[log.mask]
    centre, low, high = float(cov.mean()), float(cov.min()), float(cov.max())
    out = []
    for a, (axis, p) in enumerate(zip(AXES, model.axes, strict=True)):
        w = 1.0 / s[..., a][log.mask]
        c = log.cmd[..., a][log.mask]
        y = r[..., a][log.mask]
        design = np.column_stack([np.ones_like(c), c, c * (cov - centre)]) * w[:, None]
        coef, *_ = np.linalg.lstsq(design, y * w, rcond=None)
        dof = len(y) - 3
        sigma2 = float(np.sum((y * w - design @ coef) ** 2)) / max(dof, 1)
        var = float((sigma2 * np.linalg.pinv(design.T @ design))[2, 2])
        t = float(coef[2] / math.sqrt(var)) if var > 0 else 0.0
        gain = p.gain + coef[1]
        out.append(
            {
                "test": test,
                "axis": axis,
                "statistic": t,
                "df": dof,
                "p_value": float(2 * stats.t.sf(abs(t), dof)) if var > 0 else 1.0,
                "gain_per_unit": float(coef[2]),
                "gain_start": float(gain + coef[2] * (low - centre)),
                "gain_end": float(gain + coef[2] * (high - centre)),
                "range": [low, high],
            }
        )
    return out


def drift(model: ExtendedModel, log: Log) -> list[dict[str, Any]]:
    """Per axis: the gain's change over the log (each episode's position in the file,
    0 first, 1 last): ``gain_start`` / ``gain_end`` at its first and last episode."""
    position = np.linspace(0.0, 1.0, len(log.episodes))[:, None] * np.ones(log.mask.shape)
    return _gain_trend(model, log, position, "drift")


def conditions(model: ExtendedModel, log: Log) -> list[dict[str, Any]]:
    """Per extra column of the log that varies (payload, terrain, battery...) and axis:
    the gain's change with it, ``gain_start`` / ``gain_end`` at its lowest and highest."""
    out = []
    for name, column in sorted(log.extras.items()):
        if np.ptp(column[log.mask]) > 0:
            out += _gain_trend(model, log, column, f"gain vs {name}")
    return out


def fit_residual(
    model: ExtendedModel, log: Log, config: ResidualConfig = ResidualConfig()
) -> ResidualModel:
    """The residual model of ``model`` fitted on ``log`` (see the module docstring)."""
    r, s = standardised(model, log)
    feats = step_features(log)
    scale = np.maximum(feats[log.mask].std(0), 1e-3).astype(np.float32)
    rng = np.random.default_rng(config.seed)
    n = len(log.episodes)
    val = np.zeros(n, bool)
    if n >= 5:
        val[rng.permutation(n)[: max(1, int(round(config.val_fraction * n)))]] = True
    fit_mask = log.mask & ~val[:, None]
    val_mask = log.mask & val[:, None]
    x = jnp.asarray(feats / scale, jnp.float32)
    y, s_j = jnp.asarray(r, jnp.float32), jnp.asarray(s, jnp.float32)
    net = ResidualMLP(config.hidden)
    params = net.init(jax.random.key(config.seed), x[:1, 0])["params"]
    tx = optax.adamw(config.learning_rate, weight_decay=config.weight_decay)
    check_mask = val_mask if val.any() else fit_mask

    dofs = [p.dof for p in model.axes]

    def axis_loss(p, mask):
        """[3] mean negative log-likelihood (up to constants) of each axis under its own
        law: squared error for a Gaussian axis, Student-t's log1p for a heavy-tailed
        one (whose outliers would rule a squared error)."""
        z = (y - net.apply({"params": p}, x)) / s_j
        nll = jnp.stack(
            [
                0.5 * z[..., a] ** 2
                if math.isinf(dof)
                else 0.5 * (dof + 1.0) * jnp.log1p(z[..., a] ** 2 / dof)
                for a, dof in enumerate(dofs)
            ],
            -1,
        )
        m = jnp.asarray(mask, jnp.float32)[..., None]
        return jnp.sum(nll * m, axis=(0, 1)) / jnp.maximum(jnp.sum(m), 1.0)

    def loss(p, mask):
        return jnp.sum(axis_loss(p, mask))

    @jax.jit
    def train(params):
        def chunk(carry, _):
            p, opt, best, best_p = carry

            def step(c, _):
                p, opt = c
                g = jax.grad(loss)(p, fit_mask)
                updates, opt = tx.update(g, opt, p)
                return (optax.apply_updates(p, updates), opt), None

            (p, opt), _ = jax.lax.scan(step, (p, opt), None, length=config.check_every)
            v = axis_loss(p, check_mask)
            better = v < best  # [3]: each axis's MLP is kept at its own best check
            best_p = {
                a: jax.tree.map(lambda n, o, b=better[k]: jnp.where(b, n, o), p[a], best_p[a])
                for k, a in enumerate(AXIS_NAMES)
            }
            return (p, opt, jnp.minimum(v, best), best_p), v

        start = (params, tx.init(params), axis_loss(params, check_mask), params)
        (_, _, best, best_p), curve = jax.lax.scan(
            chunk, start, None, length=max(1, config.steps // config.check_every)
        )
        return best_p, best, curve

    best_params, best_loss, curve = train(params)
    # The noise left, measured where the MLP was not fitted (its fit part would be too
    # small by what it overfits): each axis's scale factor by maximum likelihood under
    # the axis's own law (an RMS would be ruled by the outliers of a heavy tail).
    left = np.asarray(y - net.apply({"params": best_params}, x))[check_mask]
    scales = s[check_mask]
    grid = np.exp(np.linspace(np.log(0.2), np.log(5.0), 161))
    factor = np.array(
        [
            grid[
                np.argmax(
                    [residual_logpdf(left[:, a], f * scales[:, a], p.dof).sum() for f in grid]
                )
            ]
            for a, p in enumerate(model.axes)
        ],
        np.float32,
    )
    return ResidualModel(
        base=model,
        params=jax.device_get(best_params),
        feature_scale=scale,
        noise_factor=factor,
        hidden=config.hidden,
        fit={
            "config": dataclasses.asdict(config),
            "train_episodes": int((~val).sum()),
            "validation_episodes": int(val.sum()),
            "validation_loss": dict(zip(AXES, np.asarray(best_loss).tolist(), strict=True)),
            "validation_curve": np.asarray(curve).tolist(),
        },
    )


def residual_scores(model: ExtendedModel, residual: ResidualModel, log: Log) -> dict[str, Any]:
    """One-step NLL per step (3 axes summed) and RMSE of ``model`` and ``residual`` on
    ``log`` (the residual model's previous velocity is the measured one)."""
    r, s = standardised(model, log)
    correction = np.asarray(residual.correction(jnp.asarray(step_features(log), jnp.float32)))
    rr = r - correction
    out: dict[str, Any] = {"steps": log.steps}
    for name, res, scale in (("extended", r, s), ("residual", rr, s * residual.noise_factor)):
        nll = -sum(
            float(residual_logpdf(res[..., a][log.mask], scale[..., a][log.mask], p.dof).sum())
            for a, p in enumerate(model.axes)
        )
        err = res[log.mask]
        out[f"{name}_nll"] = nll / log.steps
        out[f"{name}_rmse"] = float(np.sqrt(np.mean(err * err)))
        out[f"{name}_rmse_axes"] = dict(
            zip(AXES, np.sqrt(np.mean(err * err, 0)).tolist(), strict=True)
        )
    return out


def structure(
    model: ExtendedModel, log: Log, alpha: float, config: ResidualConfig = ResidualConfig()
) -> dict[str, Any]:
    """The residual tests of ``model`` on ``log`` (the training episodes), Holm-adjusted
    together at family-wise level ``alpha``; the residual model when a whiteness or
    predictability test is significant.

    Returns:
      {"tests": [...], "structure_left": bool, "drift": [significant drift tests],
      "residual_model": ResidualModel or None}.
    """
    tests = (
        whiteness(model, log)
        + predictability(model, log)
        + drift(model, log)
        + conditions(model, log)
    )
    adjusted = holm(np.array([t["p_value"] for t in tests]))
    for t, p in zip(tests, adjusted, strict=True):
        t["p_holm"] = float(p)
        t["significant"] = bool(p < alpha)
    trends = ("drift",) + tuple(t["test"] for t in tests if t["test"].startswith("gain vs "))
    left = any(t["significant"] for t in tests if t["test"] not in trends)
    return {
        "tests": tests,
        "structure_left": left,
        "drift": [t for t in tests if t["test"] == "drift" and t["significant"]],
        "conditions": [t for t in tests if t["test"].startswith("gain vs ") and t["significant"]],
        "residual_model": fit_residual(model, log, config) if left else None,
    }
