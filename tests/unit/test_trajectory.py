"""stack.motion.timing: toppra timing under joint velocity/acceleration limits."""
from __future__ import annotations

import numpy as np
import pytest

from stack.motion import timing as tr
from stack.motion.ur5 import A_MAX, V_MAX

DT = 1e-4


def finite_difference_peaks(traj):
    t = np.arange(0.0, traj.duration + DT, DT)
    q = traj.value(t)
    v = np.diff(q, axis=0) / DT
    a = np.diff(q, 2, axis=0) / DT**2
    return np.abs(v).max(axis=0), np.abs(a).max(axis=0)


@pytest.fixture(scope="module")
def random_paths():
    rng = np.random.default_rng(0)
    return [rng.uniform(-2.0, 2.0, size=(k, 6)) for k in (2, 3, 5)]


@pytest.mark.parametrize("index", [0, 1, 2], ids=["K2", "K3", "K5"])
def test_limits_waypoints_rest(random_paths, index):
    W = random_paths[index]
    v_max = V_MAX * np.array([1.0, 1.0, 0.8, 1.2, 1.2, 1.5])
    a_max = A_MAX * np.array([1.0, 0.7, 1.0, 1.5, 1.5, 2.0])
    traj = tr.time_path(W, v_max, a_max)
    assert traj.duration > 0
    v_fd, a_fd = finite_difference_peaks(traj)
    assert np.all(v_fd <= v_max * 1.001), f"velocity {v_fd} exceeds {v_max}"
    assert np.all(a_fd <= a_max * 1.01 + 1e-3), f"acceleration {a_fd} exceeds {a_max}"
    v_peak, a_peak = traj.max_abs_velocity_acceleration()
    assert np.all(v_peak <= v_max * (1 + 1e-6)) and np.all(a_peak <= a_max * (1 + 1e-6))
    # Some joint reaches a limit (time-optimal), not a timid trajectory.
    assert max(np.max(v_peak / v_max), np.max(a_peak / a_max)) > 0.99
    # Passes through every waypoint, in order.
    hits = [int(np.argmin(np.abs(traj.positions - w).max(axis=1))) for w in W]
    for w, i in zip(W, hits):
        np.testing.assert_allclose(traj.positions[i], w, atol=1e-9, err_msg="waypoint missed")
    assert hits == sorted(hits) and hits[0] == 0 and hits[-1] == len(traj.times) - 1
    # Starts and ends at rest; clamped outside [0, T].
    np.testing.assert_allclose(traj.value(0.0), W[0], atol=1e-12)
    np.testing.assert_allclose(traj.value(traj.duration), W[-1], atol=1e-12)
    np.testing.assert_allclose(traj.value(-1.0), W[0], atol=1e-12)
    np.testing.assert_allclose(traj.value(traj.duration + 1.0), W[-1], atol=1e-12)
    for t in (0.0, traj.duration, -1.0, traj.duration + 1.0):
        np.testing.assert_allclose(traj.velocity(t), 0.0, atol=1e-12, err_msg=f"moving at t={t}")
    # velocity() is the derivative of value().
    t = np.linspace(0.01, traj.duration - 0.01, 50)
    np.testing.assert_allclose(traj.velocity(t), (traj.value(t + 1e-6) - traj.value(t - 1e-6)) / 2e-6,
                               atol=1e-5)


def test_two_waypoints_give_a_straight_line():
    W = np.array([[0.0, -1.0, 1.0, 0.0, 0.5, 0.0], [1.0, -2.0, 2.0, 0.5, -0.5, 3.0]])
    traj = tr.time_path(W, V_MAX, A_MAX)
    d = W[1] - W[0]
    lam = (traj.positions - W[0]) @ d / (d @ d)
    np.testing.assert_allclose(traj.positions, W[0] + lam[:, None] * d, atol=1e-9)
    assert np.all(np.diff(lam) >= -1e-12), "the line is not traversed monotonically"


def test_single_joint_move_is_near_time_optimal():
    W = np.zeros((2, 6))
    W[1, 2] = 3.0
    traj = tr.time_path(W, V_MAX, A_MAX)
    v, a = V_MAX[2], A_MAX[2]
    optimal = 3.0 / v + v / a                      # accelerate, cruise, decelerate
    assert optimal <= traj.duration * 1.0001
    assert traj.duration == pytest.approx(optimal, rel=0.02)


def test_degenerate_paths():
    q = np.array([0.1, -1.0, 1.2, -1.7, -1.57, 0.3])
    traj = tr.time_path(np.stack([q, q, q]), V_MAX, A_MAX)
    assert traj.duration == 0.0
    np.testing.assert_allclose(traj.value(0.5), q)
    np.testing.assert_allclose(traj.velocity(0.5), 0.0)
    # Repeated interior waypoints are merged, not a crash.
    W = np.stack([q, q, q + 0.5, q + 0.5, q + 1.0])
    traj = tr.time_path(W, V_MAX, A_MAX)
    np.testing.assert_allclose(traj.value(traj.duration), q + 1.0, atol=1e-12)
    assert np.abs(traj.positions - (q + 0.5)).max(axis=1).min() < 1e-9


def test_bad_input_raises():
    W = np.zeros((2, 6))
    W[1] = 1.0
    cases = [
        (dict(waypoints=W[:1]), "K >= 2"),
        (dict(waypoints=np.zeros(6)), "K >= 2"),
        (dict(waypoints=np.array([[0.0] * 6, [np.nan] * 6])), "finite"),
        (dict(v_max=-V_MAX), "v_max must be finite and positive"),
        (dict(a_max=np.zeros(6)), "a_max must be finite and positive"),
        (dict(v_max=V_MAX[:5]), r"v_max must have shape \(6,\)"),
        (dict(gridpoints=1), "gridpoints"),
    ]
    for overrides, message in cases:
        kwargs = dict(waypoints=W, v_max=V_MAX, a_max=A_MAX) | overrides
        gridpoints = kwargs.pop("gridpoints", None)
        with pytest.raises(ValueError, match=message):
            tr.time_path(kwargs["waypoints"], kwargs["v_max"], kwargs["a_max"], gridpoints=gridpoints)


def test_state_at_is_value_and_velocity_bit_for_bit():
    rng = np.random.default_rng(3)
    for m in (1, 2, 7, 40):
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.002, 0.05, m - 1))])
        traj = tr.JointTrajectory(times, rng.normal(size=(m, 6)), rng.normal(size=(m, 6)))
        for t in np.concatenate([rng.uniform(-0.1, times[-1] + 0.1, 300), times]):
            q, v = traj.state_at(t)
            np.testing.assert_array_equal(q, traj.value(t))
            np.testing.assert_array_equal(v, traj.velocity(t))
