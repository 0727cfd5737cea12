"""Residual plots of a diagnosis (matplotlib, Agg backend, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from legnav_jax.discrepancy.model import AXES, MAX_DELAY, ExtendedModel, predict_mean  # noqa: E402
from legnav_jax.velocity_log import Log  # noqa: E402

_UNITS = ("m/s", "m/s", "rad/s")


def residual_plots(log: Log, base: ExtendedModel, extended: ExtendedModel, out: Path) -> list[str]:
    """Writes three PNGs into ``out`` and returns their file names.

    ``residual_vs_command.png``: measured minus base prediction against each axis's
    command, with the extended model's correction; ``residual_qq.png``: normal Q-Q plots
    of the base residuals (heavy tails bend away from the line); ``residual_lag_corr.png``:
    correlation of the base residual with the command 0..MAX_DELAY steps earlier (latency
    and lag show up at lags > 0).
    """
    m = log.mask
    base_mean, ext_mean = predict_mean(base, log.cmd), predict_mean(extended, log.cmd)
    resid = log.vel - base_mean
    names = []

    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    for a, ax in enumerate(axs):
        c, r = log.cmd[..., a][m], resid[..., a][m]
        ax.scatter(c, r, s=4, alpha=0.4, label="measured - base")
        order = np.argsort(c)
        ax.plot(
            c[order], (ext_mean - base_mean)[..., a][m][order], "r.", ms=2, label="extended - base"
        )
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set(xlabel=f"cmd_{AXES[a]} ({_UNITS[a]})", ylabel=f"residual {AXES[a]}", title=AXES[a])
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    names.append("residual_vs_command.png")
    fig.savefig(out / names[-1], dpi=90)
    plt.close(fig)

    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    for a, ax in enumerate(axs):
        stats.probplot(resid[..., a][m], dist="norm", plot=ax)
        ax.set_title(f"{AXES[a]}: base residual Q-Q")
    fig.tight_layout()
    names.append("residual_qq.png")
    fig.savefig(out / names[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.8))
    lags = np.arange(MAX_DELAY + 1)
    for a in range(3):
        corr = []
        for k in lags:
            x = log.cmd[:, : log.cmd.shape[1] - k, a]
            y = resid[:, k:, a]
            keep = m[:, k:] & m[:, : m.shape[1] - k]
            ok = keep.sum() > 2 and np.std(x[keep]) > 0 and np.std(y[keep]) > 0
            corr.append(float(np.corrcoef(x[keep], y[keep])[0, 1]) if ok else 0.0)
        ax.plot(lags, corr, "o-", label=AXES[a])
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set(xlabel="command lag (steps)", ylabel="corr(cmd(t - k), residual(t))")
    ax.legend()
    fig.tight_layout()
    names.append("residual_lag_corr.png")
    fig.savefig(out / names[-1], dpi=90)
    plt.close(fig)
    return names
