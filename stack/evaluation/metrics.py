"""Precision, recall, average precision and detections per second for scored grasp lists.

A method's output over a run is a list of candidates, each with a score and a ground-truth
label. Thresholding the scores at t outputs the candidates scoring >= t:

  precision(t) = TP(t) / (TP(t) + FP(t)),   recall(t) = TP(t) / P,

where P is the number of positives among the candidates the method scored (each method's own
candidate set: the paper's "standard definitions"; a method never gets credit for a positive
it did not propose). ``average_precision`` is the step-wise area under the precision/recall
curve, ``sum_i (R_i - R_{i-1}) P_i`` over the distinct thresholds (scikit-learn's rule).
Detections per second at t are the candidates output at t divided by the wall time of the
whole run, both stages included (the paper's DPS).
"""
from __future__ import annotations

import numpy as np


def precision_recall(scores, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The curve over the distinct thresholds, highest first.

    Returns:
      ``(thresholds, precision, recall, n_output)``, each (T,): at threshold ``thresholds[i]``
      the method outputs ``n_output[i]`` candidates with that precision and recall. Empty
      arrays when there are no candidates; recall is NaN when there is no positive.
    """
    s = np.asarray(scores, float).reshape(-1)
    y = np.asarray(labels, bool).reshape(-1)
    if len(s) != len(y):
        raise ValueError(f"precision_recall: {len(s)} scores and {len(y)} labels")
    if len(s) == 0:
        z = np.zeros(0)
        return z, z, z, np.zeros(0, np.int64)
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    tp = np.cumsum(y)
    n = np.arange(1, len(s) + 1)
    last = np.r_[np.flatnonzero(np.diff(s) != 0), len(s) - 1]   # end of each tie block
    P = tp[-1]
    precision = tp[last] / n[last]
    recall = tp[last] / P if P > 0 else np.full(len(last), np.nan)
    return s[last], precision, recall, n[last].astype(np.int64)


def average_precision(scores, labels) -> float:
    """Area under the step precision/recall curve; NaN without positives."""
    _, p, r, _ = precision_recall(scores, labels)
    if len(r) == 0 or not np.isfinite(r).all():
        return float("nan")
    return float(np.sum(np.diff(np.r_[0.0, r]) * p))


def max_precision(scores, labels, *, min_recall: float = 0.1) -> float:
    """Best precision over thresholds whose recall is at least ``min_recall`` (NaN if none)."""
    _, p, r, _ = precision_recall(scores, labels)
    ok = np.isfinite(r) & (r >= min_recall)
    return float(p[ok].max()) if ok.any() else float("nan")


def score_thresholds(scores) -> np.ndarray:
    """Every distinct score and 0, highest first: the thresholds of a curve that ends with every
    candidate output (the physics curves')."""
    return np.unique(np.r_[np.asarray(scores, float).reshape(-1), 0.0])[::-1]


def precision_dps(scores, labels, seconds: float, thresholds=None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(thresholds, precision, dps)``: at each threshold t, the candidates scoring >= t, their
    precision and their count per second of ``seconds`` (the run's wall time: DPS).

    ``thresholds`` default to the distinct scores, highest first (:func:`precision_recall`'s);
    given (e.g. :func:`score_thresholds`), the precision at a threshold no candidate reaches is
    NaN. DPS is NaN when ``seconds`` is not positive.
    """
    s = np.asarray(scores, float).reshape(-1)
    y = np.asarray(labels, bool).reshape(-1)
    if thresholds is None:
        thresholds, precision, _, n = precision_recall(s, y)
    else:
        thresholds = np.asarray(thresholds, float)
        n = np.zeros(len(thresholds), np.int64)
        precision = np.full(len(thresholds), np.nan)
        for i, t in enumerate(thresholds):
            out = s >= t
            n[i] = out.sum()
            if n[i]:
                precision[i] = float(y[out].mean())
    dps = n / float(seconds) if seconds > 0 else np.full(len(n), np.nan)
    return thresholds, precision, dps


def dps_at_precision(scores, labels, seconds: float, precision: float = 0.9) -> float | None:
    """The most detections per second among thresholds with precision >= ``precision``
    (None when no threshold reaches it, or without a positive ``seconds``)."""
    if not seconds > 0:
        return None
    _, p, dps = precision_dps(scores, labels, seconds)
    ok = p >= precision
    return float(dps[ok].max()) if ok.any() else None


def precision_at_recall(scores, labels, recall: float) -> float:
    """Precision at the first threshold whose recall reaches ``recall`` (NaN if never)."""
    _, p, r, _ = precision_recall(scores, labels)
    ok = np.flatnonzero(np.isfinite(r) & (r >= recall))
    return float(p[ok[0]]) if len(ok) else float("nan")


__all__ = ["average_precision", "dps_at_precision", "max_precision", "precision_at_recall",
           "precision_dps", "precision_recall", "score_thresholds"]
