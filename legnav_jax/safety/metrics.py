"""Scores of the safety heads on held-out rollouts (numpy, host side).

Precision, recall and F1 at a threshold; ROC AUC by the rank statistic (Mann-Whitney U,
ties averaged; no library of the project's provides it: scikit-learn is not a
dependency); the best recall reachable at a precision floor; and for the fall predictor
the lead time of its warnings: for each held-out fall at step f, the first step t in
``[f - horizon, f]`` whose probability is above the threshold, lead = f - t steps (0.01 s
each); a fall with no warning in that window is missed.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata

from legnav_jax.safety.data import SAMPLE_DT


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve of ``scores`` [N] for binary ``labels`` [N] (NaN when one
    class is missing): the probability that a random positive scores above a random
    negative, ties counting one half."""
    scores, labels = np.asarray(scores, np.float64), np.asarray(labels, bool)
    positives, negatives = int(labels.sum()), int((~labels).sum())
    if positives == 0 or negatives == 0:
        return float("nan")
    ranks = rankdata(scores)
    u = ranks[labels].sum() - positives * (positives + 1) / 2
    return float(u / (positives * negatives))


def binary_scores(scores: np.ndarray, labels: np.ndarray, threshold: float = 0.5) -> dict:
    """Precision, recall, F1 (at ``threshold``), ROC AUC and the counts.

    Precision is NaN without a predicted positive, recall without a positive.
    """
    scores, labels = np.asarray(scores, np.float64), np.asarray(labels, bool)
    predicted = scores >= threshold
    tp = int((predicted & labels).sum())
    fp = int((predicted & ~labels).sum())
    fn = int((~predicted & labels).sum())
    precision = tp / (tp + fp) if tp + fp else float("nan")
    recall = tp / (tp + fn) if tp + fn else float("nan")
    f1 = (
        2 * precision * recall / (precision + recall)
        if tp and np.isfinite(precision) and np.isfinite(recall)
        else 0.0
    )
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "roc_auc": roc_auc(scores, labels),
        "samples": int(labels.size),
        "positives": int(labels.sum()),
    }


def recall_at_precision(scores: np.ndarray, labels: np.ndarray, floor: float) -> dict:
    """The highest recall of any threshold whose precision is at least ``floor``, and
    that threshold (NaN, recall 0, when none reaches it)."""
    scores, labels = np.asarray(scores, np.float64), np.asarray(labels, bool)
    if not labels.any():
        return {"recall": float("nan"), "threshold": float("nan")}
    order = np.argsort(-scores, kind="stable")
    s, y = scores[order], labels[order]
    tp, fp = np.cumsum(y), np.cumsum(~y)
    last = np.r_[s[1:] != s[:-1], True]  # a threshold admits all tied scores at once
    precision, recall = tp[last] / (tp[last] + fp[last]), tp[last] / labels.sum()
    ok = precision >= floor
    if not ok.any():
        return {"recall": 0.0, "threshold": float("nan")}
    best = np.argmax(np.where(ok, recall, -1.0))
    return {"recall": float(recall[best]), "threshold": float(s[last][best])}


def fall_lead_times(
    prob: np.ndarray, fall_step: np.ndarray, horizon: int, threshold: float = 0.5
) -> dict:
    """Lead time of the fall warnings.

    Args:
      prob: [T, E] fall probability at every step (NaN where unknown).
      fall_step: [E] each episode's first fallen step (T: no fall).
      horizon: the fall label's window, steps.
      threshold: warning threshold.

    Returns:
      falls, warned (share with a warning in the window), lead times in s (median,
      10th percentile), and the share warned at least 0.5 s ahead.
    """
    prob, fall_step = np.asarray(prob), np.asarray(fall_step)
    steps = prob.shape[0]
    leads = []
    for e in np.nonzero(fall_step < steps)[0]:
        f = int(fall_step[e])
        window = prob[max(0, f - horizon) : f + 1, e]
        warned = np.nonzero(np.nan_to_num(window, nan=0.0) >= threshold)[0]
        leads.append((f - (max(0, f - horizon) + warned[0])) * SAMPLE_DT if warned.size else None)
    found = np.asarray([x for x in leads if x is not None])
    n = len(leads)
    return {
        "falls": n,
        "warned": (len(found) / n) if n else float("nan"),
        "lead_median_s": float(np.median(found)) if found.size else float("nan"),
        "lead_p10_s": float(np.percentile(found, 10)) if found.size else float("nan"),
        "warned_0p5s": float((found >= 0.5).sum() / n) if n else float("nan"),
    }


def by_condition(
    scores: np.ndarray, labels: np.ndarray, groups: dict[str, np.ndarray], threshold: float
) -> dict:
    """:func:`binary_scores` within each value of each grouping (``name -> [N]`` values)."""
    out = {}
    for name, values in groups.items():
        values = np.asarray(values)
        out[name] = {
            _key(v): binary_scores(scores[values == v], labels[values == v], threshold)
            for v in np.unique(values)
        }
    return out


def _key(value) -> str:
    return f"{float(value):g}" if np.issubdtype(np.asarray(value).dtype, np.number) else str(value)
