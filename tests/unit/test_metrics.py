"""stack.evaluation.metrics against brute force and hand-worked cases."""
import numpy as np
import pytest

from stack.evaluation.metrics import (
    average_precision,
    dps_at_precision,
    max_precision,
    precision_at_recall,
    precision_dps,
    precision_recall,
    score_thresholds,
)


def brute_pr(scores, labels):
    out = []
    for t in sorted(set(scores), reverse=True):
        sel = scores >= t
        tp = (labels & sel).sum()
        out.append((t, tp / sel.sum(), tp / labels.sum(), sel.sum()))
    return np.array(out)


def test_curve_matches_brute_force_with_ties():
    rng = np.random.default_rng(0)
    s = rng.integers(0, 20, 300) / 20.0
    y = rng.random(300) < 0.3 + 0.5 * s
    thr, p, r, n = precision_recall(s, y)
    ref = brute_pr(s, y)
    np.testing.assert_allclose(np.c_[thr, p, r, n], ref)
    ap = average_precision(s, y)
    assert ap == pytest.approx(np.sum(np.diff(np.r_[0, ref[:, 2]]) * ref[:, 1]))


def test_hand_worked_values():
    s = np.array([0.9, 0.8, 0.7, 0.6])
    y = np.array([True, False, True, False])
    # thresholds: 0.9 -> P 1, R .5; 0.8 -> .5, .5; 0.7 -> 2/3, 1; 0.6 -> .5, 1
    assert average_precision(s, y) == pytest.approx(0.5 * 1 + 0.5 * 2 / 3)
    assert max_precision(s, y, min_recall=0.6) == pytest.approx(2 / 3)
    assert precision_at_recall(s, y, 0.5) == 1.0
    thr, p, dps = precision_dps(s, y, 2.0)
    np.testing.assert_allclose(thr, s)
    np.testing.assert_allclose(p, [1.0, 0.5, 2 / 3, 0.5])
    np.testing.assert_allclose(dps, [0.5, 1.0, 1.5, 2.0])
    assert dps_at_precision(s, y, 2.0, 0.9) == 0.5
    assert dps_at_precision(s, y, 2.0, 0.6) == 1.5
    assert dps_at_precision(np.array([0.5]), np.array([False]), 1.0, 0.9) is None
    assert np.isnan(average_precision(s, np.zeros(4, bool)))
    assert len(precision_recall([], [])[0]) == 0
    with pytest.raises(ValueError):
        precision_recall([0.1, 0.2], [True])


def test_perfect_and_random_rankings():
    y = np.r_[np.ones(50, bool), np.zeros(150, bool)]
    assert average_precision(-np.arange(200.0), y) == pytest.approx(1.0)
    rng = np.random.default_rng(1)
    aps = [average_precision(rng.random(200), y) for _ in range(50)]
    assert abs(np.mean(aps) - 0.25) < 0.04


def test_precision_dps_at_given_thresholds():
    """The physics curves' thresholds (every distinct score and 0): the same values as the
    distinct-score curve where they meet, NaN precision where nothing is output, NaN DPS
    without time."""
    s = np.array([0.9, 0.8, 0.8, 0.6])
    y = np.array([True, False, True, False])
    thr = score_thresholds(s)
    np.testing.assert_array_equal(thr, [0.9, 0.8, 0.6, 0.0])
    t, p, dps = precision_dps(s, y, 4.0, thresholds=thr)
    np.testing.assert_array_equal(t, thr)
    np.testing.assert_allclose(p, [1.0, 2 / 3, 0.5, 0.5])
    np.testing.assert_allclose(dps, [0.25, 0.75, 1.0, 1.0])
    _, p_default, dps_default = precision_dps(s, y, 4.0)
    np.testing.assert_array_equal(p_default, p[:3])
    np.testing.assert_array_equal(dps_default, dps[:3])
    _, p, dps = precision_dps(s, y, 0.0, thresholds=[0.95, 0.5])
    assert np.isnan(p[0]) and p[1] == 0.5 and np.isnan(dps).all()
    _, p, dps = precision_dps([], [], 1.0, thresholds=score_thresholds([]))
    assert len(p) == 1 and np.isnan(p[0]) and dps[0] == 0.0
    assert dps_at_precision(s, y, 0.0, 0.5) is None
