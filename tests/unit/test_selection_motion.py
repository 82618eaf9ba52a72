"""Grasp selection (IK reachability, twins, ranking) and the pick's arm motions."""
import numpy as np
import pytest

from stack.geometry.grasp import Grasps, make_pose
from stack.geometry.hand import default_hand
from stack.motion import ik as motion
from stack.motion import ur5 as kin
from stack.selection.ranking import RankingWeights, nearest_branch_solutions, ranking_keys, select_grasp

HAND = default_hand()
Q_VIEW = np.array([3.11, -1.47, 1.06, -1.16, -1.66, -0.03])


def _grasps(positions, approaches, closings, scores):
    poses = [make_pose(a, c, p) for p, a, c in zip(positions, approaches, closings)]
    return Grasps(np.array(poses), np.full(len(poses), 0.04), np.asarray(scores, float))


def test_nearest_branch_picks_the_seed_branch_and_shifts_by_two_pi():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        sols = kin.ik_batch(kin.fk(q)[None])
        q_best, d = nearest_branch_solutions(sols, q)
        np.testing.assert_allclose(q_best[0], q, atol=1e-6)
        assert d[0] < 1e-6
    # A seed near +2pi on the last joint pulls the solution up by 2 pi, inside the limits.
    q = np.array([3.0, -1.5, 1.5, -1.5, -1.5, -0.2])
    seed = q.copy()
    seed[5] += 2 * np.pi
    q_best, _ = nearest_branch_solutions(kin.ik_batch(kin.fk(q)[None]), seed)
    assert abs(q_best[0, 5] - (-0.2 + 2 * np.pi)) < 1e-6


def test_select_reachable_grasp_and_report_unreachable():
    down, y = [0, 0, -1], [0, 1, 0]
    near = _grasps([[0.5, 0.0, 0.05]], [down], [y], [0.5])
    plans, reason = select_grasp(near, hand=HAND, q_seed=Q_VIEW)
    assert reason == "" and len(plans) == 1
    plan = plans[0]
    X = kin.fk(plan.q_grasp) @ HAND.X_tool0_G()
    # the plan executes the grasp or its pi-twin about the approach
    np.testing.assert_allclose(X[:3, 3], [0.5, 0.0, 0.05], atol=1e-6)
    np.testing.assert_allclose(X[:3, 2], down, atol=1e-6)
    assert abs(abs(X[:3, 1] @ y) - 1) < 1e-6
    X_pre = kin.fk(plan.q_pregrasp) @ HAND.X_tool0_G()
    np.testing.assert_allclose(X_pre[:3, 3], [0.5, 0.0, 0.15], atol=1e-6)

    far = _grasps([[1.5, 0.0, 0.05]], [down], [y], [0.9])
    plans, reason = select_grasp(far, hand=HAND, q_seed=Q_VIEW)
    assert plans == [] and reason == "unreachable"
    assert select_grasp(Grasps.empty(), hand=HAND, q_seed=Q_VIEW) == ([], "no_grasp")


def test_config_check_rejects_and_ranking_orders():
    down, y = [0, 0, -1], [0, 1, 0]
    g = _grasps([[0.5, 0.0, 0.05], [0.45, 0.1, 0.12]], [down, down], [y, y], [0.5, 0.5])
    keys = ranking_keys(g, HAND, 0.0, RankingWeights())
    assert keys[1] > keys[0], "the higher grasp ranks first"
    plans, _ = select_grasp(g, hand=HAND, q_seed=Q_VIEW)
    assert [p.index for p in plans] == [1, 0]
    plans, reason = select_grasp(g, hand=HAND, q_seed=Q_VIEW, config_ok=lambda q: False)
    assert plans == [] and reason == "unreachable"


def test_cartesian_line_keeps_orientation_and_fails_clearly():
    X0 = motion.look_down_tool_pose(np.array([0.5, 0.0, 0.35]))
    X1 = motion.look_down_tool_pose(np.array([0.5, 0.0, 0.20]))
    q0 = motion.solve_ik(X0, Q_VIEW, "start")
    qs = motion.cartesian_line(q0, X0, X1)
    for s, q in zip(np.linspace(0, 1, len(qs)), qs):
        X = kin.fk(q)
        np.testing.assert_allclose(X[:3, :3], X1[:3, :3], atol=1e-6)
        np.testing.assert_allclose(X[:3, 3], (1 - s) * X0[:3, 3] + s * X1[:3, 3], atol=1e-6)
    traj = motion.timed(qs, 0.2)
    np.testing.assert_allclose(traj.value(traj.duration), qs[-1], atol=1e-9)
    with pytest.raises(motion.MotionError, match="out of the UR5's reach"):
        motion.cartesian_line(q0, X0, motion.look_down_tool_pose(np.array([1.5, 0.0, 0.2])))
