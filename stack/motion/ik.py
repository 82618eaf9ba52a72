"""Arm motions of a pick: the viewpoint, straight-line approaches and lifts, timed moves.

All poses are of the UR5 flange ``tool0`` in the arm's base frame B unless a name says
otherwise; joint angles in radians.
"""
from __future__ import annotations

import numpy as np

from stack.motion import timing as trajectory
from stack.motion import ur5 as kin


class MotionError(RuntimeError):
    """A motion that the arm cannot make; the message says which and why."""


def look_down_camera_pose(p_WC: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """X_WC of a camera at ``p_WC`` looking straight down (-z_W), image x along
    (cos yaw, sin yaw, 0)."""
    X = np.eye(4)
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    X[:3, 0] = x
    X[:3, 1] = np.cross(z, x)
    X[:3, 2] = z
    X[:3, 3] = p_WC
    return X


def look_down_tool_pose(p_W_tool0: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """X_W_tool0 with the flange pointing straight down (z_tool0 = -z_W) at ``p_W_tool0``."""
    return look_down_camera_pose(p_W_tool0, yaw)


def solve_ik(X_B_tool0: np.ndarray, q_seed: np.ndarray, what: str) -> np.ndarray:
    """The IK solution nearest ``q_seed``; MotionError naming ``what`` when there is none."""
    q = kin.ik_closest(np.asarray(X_B_tool0, float), np.asarray(q_seed, float), kin.Q_LOWER, kin.Q_UPPER)
    if q is None:
        p = np.round(np.asarray(X_B_tool0)[:3, 3], 3)
        raise MotionError(f"no IK solution for the {what} (tool0 at {p.tolist()} m in the arm "
                          f"base frame): out of the UR5's reach or its joint limits")
    return np.asarray(q, float)


def cartesian_line(q_start: np.ndarray, X_B_start: np.ndarray, X_B_end: np.ndarray,
                   *, step: float = 0.02, max_joint_jump: float = 0.5,
                   what: str = "straight-line move") -> np.ndarray:
    """Joint waypoints (K, 6) along the straight line between two flange poses that keep the
    orientation of ``X_B_end`` (positions interpolated), each solved from the previous one.

    Raises MotionError when a waypoint has no solution or the arm would jump branches.
    """
    p0 = np.asarray(X_B_start)[:3, 3]
    p1 = np.asarray(X_B_end)[:3, 3]
    n = max(2, int(np.ceil(np.linalg.norm(p1 - p0) / step)) + 1)
    qs = [np.asarray(q_start, float)]
    for s in np.linspace(0.0, 1.0, n)[1:]:
        X = np.array(X_B_end, float)
        X[:3, 3] = (1 - s) * p0 + s * p1
        q = solve_ik(X, qs[-1], what)
        if np.max(np.abs(q - qs[-1])) > max_joint_jump:
            raise MotionError(f"the {what} passes near a singularity (a joint would jump by "
                              f"{np.max(np.abs(q - qs[-1])):.2f} rad)")
        qs.append(q)
    return np.array(qs)


def timed(waypoints: np.ndarray, speed_fraction: float) -> trajectory.JointTrajectory:
    """A toppra-timed trajectory through ``waypoints`` at a fraction of the UR5's limits."""
    return trajectory.time_path(np.asarray(waypoints, float), kin.V_MAX * speed_fraction,
                                kin.A_MAX * speed_fraction)
