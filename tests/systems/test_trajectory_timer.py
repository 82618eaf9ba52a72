"""systems.trajectory_timer: the pick's paths timed, as a Drake system and as Drake trajectories."""
import numpy as np
import pytest
from pydrake.common.value import AbstractValue

from stack.motion import moves
from stack.motion import timing as tr
from stack.motion.ur5 import A_MAX, V_MAX
from systems.trajectory_timer import TrajectoryTimer, to_piecewise_polynomial


def test_explicit_gridpoints_and_piecewise_polynomial():
    rng = np.random.default_rng(4)
    W = rng.uniform(-1.0, 1.0, size=(4, 6))
    traj = tr.time_path(W, V_MAX, A_MAX, gridpoints=50)
    v_peak, a_peak = traj.max_abs_velocity_acceleration()
    assert np.all(v_peak <= V_MAX * (1 + 1e-6)) and np.all(a_peak <= A_MAX * (1 + 1e-6))
    pp = to_piecewise_polynomial(traj)
    assert pp.rows() == 6 and pp.end_time() == pytest.approx(traj.duration)
    t = np.linspace(0.0, traj.duration, 301)
    np.testing.assert_allclose(pp.vector_values(t).T, traj.value(t), atol=1e-12)
    np.testing.assert_allclose(pp.derivative(1).vector_values(t).T, traj.velocity(t), atol=1e-9)


def test_zero_length_trajectory_becomes_a_constant_drake_one():
    q = np.array([0.1, -1.0, 1.2, -1.7, -1.57, 0.3])
    pp = to_piecewise_polynomial(tr.time_path(np.stack([q, q]), V_MAX, A_MAX))
    np.testing.assert_allclose(pp.value(0.0).ravel(), q)
    assert pp.end_time() > 0.0


def test_timer_times_the_view_path_and_keeps_a_path_error():
    timer = TrajectoryTimer(speed_fraction=0.5, slow_speed_fraction=0.15)
    context = timer.CreateDefaultContext()
    q0, q1 = np.zeros(6), np.full(6, 0.3)
    timer.GetInputPort("view_path").FixValue(
        context, AbstractValue.Make(moves.JointPath("view", np.array([q0, q1]))))
    move = timer.GetOutputPort("view_trajectory").Eval(context)
    assert move.error == "" and move.trajectory.duration > 0
    np.testing.assert_allclose(move.trajectory.value(move.trajectory.duration), q1, atol=1e-12)
    slow = tr.time_path(np.array([q0, q1]), V_MAX * 0.5, A_MAX * 0.5)
    assert move.trajectory.duration == pytest.approx(slow.duration)
    timer.GetInputPort("view_path").FixValue(
        context,
        AbstractValue.Make(moves.JointPath("view", None, error="the viewpoint move would hit the table")))
    move = timer.GetOutputPort("view_trajectory").Eval(context)
    assert move.trajectory is None and "would hit the table" in move.error
