"""UR5 (CB3) forward and closed-form inverse kinematics, pure numpy.

Frames: ``base`` is the arm's ``base_link`` = DH frame 0 (z up, through the shoulder-pan
axis, at the mounting face); ``tool0`` is DH frame 6 (the flange, z out of it). Joint angles
are the DH angles with zero offsets, the same numbers as the joints of ``models/ur5/ur5.urdf``
(q_urdf == q_dh). Note that ROS ``ur_description``'s base_link is this frame turned by pi
about z. Units: metres, radians.

The inverse kinematics is the standard closed form for arms with three parallel middle
axes (shoulder lift, elbow, wrist 1): q1 from the wrist-centre, q5 from the flange height
along the shoulder axis, q6 from the orientation, then a planar 2-link problem for q2, q3
and q4. There are up to 8 solutions: shoulder left/right x wrist up/down x elbow up/down.
Each is checked by forward kinematics, so a returned solution is exact to ~1e-9.
"""
from __future__ import annotations

import numpy as np
import yaml

from models import MODELS_DIR

# The arm's numbers live beside its model (models/ur5/ur5_parameters.yaml; the URDF is made
# from the same file).
_P = yaml.safe_load((MODELS_DIR / "ur5" / "ur5_parameters.yaml").read_text())
DH_D = np.array(_P["dh_d"], float)            # m
DH_A = np.array(_P["dh_a"], float)            # m
DH_ALPHA = np.array(_P["dh_alpha_half_pi"], float) * (np.pi / 2)
D1, D4, D5, D6 = DH_D[[0, 3, 4, 5]]
A2, A3 = DH_A[[1, 2]]

JOINT_NAMES = tuple(_P["joints"])
#: Position limits, rad (the UR5's +-360 deg on every joint; same as the URDF).
Q_LOWER = np.full(6, -2.0 * np.pi * _P["position_limit_turns"])
Q_UPPER = np.full(6, 2.0 * np.pi * _P["position_limit_turns"])
#: Velocity limits, rad/s.
V_MAX = np.full(6, float(_P["velocity_limit"]))
#: Acceleration limits, rad/s^2 (UR publishes none: see the parameter file).
A_MAX = np.full(6, float(_P["acceleration_limit"]))
#: Joint torque limits, N m (data sheet: 150 for base, shoulder, elbow; 28 for the wrists).
TORQUE_MAX = np.array(_P["effort_limits"], float)

#: Solutions whose FK misses the target by more than this (m, and rad-ish on the rotation
#: matrix entries) are dropped as unreachable.
IK_TOLERANCE = 1e-6
_SINGULAR_SIN_Q5 = 1e-10


def _dh_batch(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """(..., 4, 4) transforms Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def fk_batch(Q: np.ndarray) -> np.ndarray:
    """Forward kinematics for many configurations.

    Args:
      Q: (N, 6) joint angles, rad (any leading shape (..., 6) works).
    Returns:
      (N, 4, 4) X_base_tool0, metres.
    """
    Q = np.asarray(Q, dtype=float)
    if Q.shape[-1] != 6:
        raise ValueError(f"fk_batch expects (..., 6) joint angles, got shape {Q.shape}")
    X = _dh_batch(Q[..., 0], DH_D[0], DH_A[0], DH_ALPHA[0])
    for i in range(1, 6):
        X = X @ _dh_batch(Q[..., i], DH_D[i], DH_A[i], DH_ALPHA[i])
    return X


def fk(q) -> np.ndarray:
    """X_base_tool0 (4x4, metres) at joint angles q (6,), rad."""
    q = np.asarray(q, dtype=float)
    if q.shape != (6,):
        raise ValueError(f"fk expects 6 joint angles, got shape {q.shape}")
    return fk_batch(q[None])[0]


def _wrap(q: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (q + np.pi) % (2.0 * np.pi) - np.pi


def ik_batch(X_base_tool0: np.ndarray, q6_if_singular=0.0) -> np.ndarray:
    """All closed-form IK branches for many flange poses (vectorised).

    Args:
      X_base_tool0: (N, 4, 4) desired poses of tool0 in base_link, metres.
      q6_if_singular: scalar or (N,) value for q6 where the wrist is singular (q5 = 0 or pi,
        the wrist-1 and wrist-3 axes aligned, so only q4 + q6 or q4 - q6 is determined).
    Returns:
      (N, 8, 6) joint angles in [-pi, pi), rad. Branch b = 4*i1 + 2*i5 + i3 (shoulder,
      wrist, elbow sign choices). Rows of a branch that has no solution (target out of
      reach, or inside the cylinder of radius d4 about the base axis) are NaN.
    """
    X = np.asarray(X_base_tool0, dtype=float)
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise ValueError(f"ik_batch expects (N, 4, 4) poses, got shape {X.shape}")
    n = X.shape[0]
    q6_default = np.broadcast_to(np.asarray(q6_if_singular, dtype=float), (n,))
    R, p = X[:, :3, :3], X[:, :3, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        p5 = p - D6 * R[:, :, 2]                              # wrist centre (DH frame 5 origin)
        r = np.hypot(p5[:, 0], p5[:, 1])
        phi = np.arctan2(p5[:, 1], p5[:, 0])
        ratio = D4 / r
        ratio = np.where((ratio > 1.0) & (ratio < 1.0 + 1e-12), 1.0, ratio)
        psi = np.arccos(ratio)                                # NaN where r < d4
        q1 = phi[:, None] + np.pi / 2 + np.array([1.0, -1.0])[None] * psi[:, None]   # (N, 2)
        s1, c1 = np.sin(q1), np.cos(q1)
        # q5: flange position along z1 = (s1, -c1, 0) is d4 + d6 cos q5.
        c5 = (p[:, None, 0] * s1 - p[:, None, 1] * c1 - D4) / D6
        c5 = np.where(np.abs(c5) <= 1.0 + 1e-9, np.clip(c5, -1.0, 1.0), np.nan)
        q5 = np.arccos(c5)[:, :, None] * np.array([1.0, -1.0])[None, None]        # (N, 2, 2)
        s5 = np.sin(q5)
        # q6: z1 in tool0 coordinates is (s5 c6, -s5 s6, c5).
        ax = (R[:, None, 0, 0] * s1 - R[:, None, 1, 0] * c1)[:, :, None]
        ay = (R[:, None, 0, 1] * s1 - R[:, None, 1, 1] * c1)[:, :, None]
        sgn = np.sign(s5)
        singular = np.abs(s5) < _SINGULAR_SIN_Q5
        q6 = np.where(singular, q6_default[:, None, None], np.arctan2(-ay * sgn, ax * sgn))
        # Planar problem: X_1_4 = inv(X_0_1) X_0_6 inv(X_4_5 X_5_6).
        X01 = _dh_batch(q1, DH_D[0], DH_A[0], DH_ALPHA[0])                       # (N, 2, 4, 4)
        X45 = _dh_batch(q5, DH_D[4], DH_A[4], DH_ALPHA[4])                       # (N, 2, 2, 4, 4)
        X56 = _dh_batch(q6, DH_D[5], DH_A[5], DH_ALPHA[5])
        X46 = X45 @ X56
        X14 = (_inv(X01)[:, :, None] @ X[:, None, None]) @ _inv(X46)             # (N, 2, 2, 4, 4)
        px, py = X14[..., 0, 3], X14[..., 1, 3]
        c3 = (px * px + py * py - A2 * A2 - A3 * A3) / (2.0 * A2 * A3)
        c3 = np.where(np.abs(c3) <= 1.0 + 1e-9, np.clip(c3, -1.0, 1.0), np.nan)
        q3 = np.arccos(c3)[..., None] * np.array([1.0, -1.0])                    # (N, 2, 2, 2)
        s3 = np.sin(q3)
        q2 = (np.arctan2(py, px)[..., None]
              - np.arctan2(A3 * s3, A2 + A3 * np.cos(q3)))
        q234 = np.arctan2(X14[..., 1, 0], X14[..., 0, 0])[..., None]
        q4 = q234 - q2 - q3
        shape = (n, 2, 2, 2)
        Q = np.stack([np.broadcast_to(q1[:, :, None, None], shape),
                      q2, q3, q4,
                      np.broadcast_to(q5[:, :, :, None], shape),
                      np.broadcast_to(q6[:, :, :, None], shape)], axis=-1).reshape(n, 8, 6)
        Q = _wrap(Q)
        bad = ~np.all(np.isfinite(Q), axis=-1)
        Q[bad] = 0.0
        err = np.abs(fk_batch(Q)[..., :3, :] - X[:, None, :3, :]).max(axis=(-1, -2))
    Q[bad | ~(err <= IK_TOLERANCE)] = np.nan
    return Q


def _inv(X: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    R = np.swapaxes(X[..., :3, :3], -1, -2)
    out = np.zeros_like(X)
    out[..., :3, :3] = R
    out[..., :3, 3] = -(R @ X[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def ik_all(X_base_tool0: np.ndarray, q6_if_singular: float = 0.0) -> np.ndarray:
    """All distinct IK solutions of one flange pose.

    Args:
      X_base_tool0: (4, 4) pose of tool0 in base_link, metres.
      q6_if_singular: q6 to use at a wrist singularity (rad).
    Returns:
      (K, 6) joint angles in [-pi, pi), rad, K in 0..8 (duplicates, as at an elbow or
      shoulder singularity, removed). Every one is inside Q_LOWER..Q_UPPER; adding 2*pi to
      any joint gives another valid solution within the +-2*pi limits (see ``ik_closest``).
    """
    X = np.asarray(X_base_tool0, dtype=float)
    if X.shape != (4, 4):
        raise ValueError(f"ik_all expects a (4, 4) pose, got shape {X.shape}")
    Q = ik_batch(X[None], q6_if_singular)[0]
    Q = Q[np.all(np.isfinite(Q), axis=1)]
    keep = []
    for q in Q:
        if not any(np.max(np.abs(_wrap(q - k))) < 1e-9 for k in keep):
            keep.append(q)
    return np.array(keep).reshape(-1, 6)


def closest_in_limits(Q: np.ndarray, q_seed, q_lower=Q_LOWER, q_upper=Q_UPPER):
    """Shifts each joint of each solution by a multiple of 2*pi to be nearest q_seed within
    [q_lower, q_upper].

    Args:
      Q: (..., 6) solutions (NaN allowed), rad.
    Returns:
      (..., 6) shifted solutions; NaN in rows where some joint has no shift inside the limits.
    """
    Q = np.asarray(Q, dtype=float)
    seed = np.asarray(q_seed, dtype=float)
    lo, hi = np.asarray(q_lower, dtype=float), np.asarray(q_upper, dtype=float)
    two_pi = 2.0 * np.pi
    with np.errstate(invalid="ignore"):
        near = Q + two_pi * np.round((seed - Q) / two_pi)
        # If the nearest shift is outside the limits, the next one towards the range may fit.
        near = np.where(near > hi, near - two_pi, near)
        near = np.where(near < lo, near + two_pi, near)
        ok = (near >= lo - 1e-12) & (near <= hi + 1e-12)
    near = np.where(ok, np.clip(near, lo, hi), np.nan)
    return np.where(np.all(np.isfinite(near), axis=-1, keepdims=True), near, np.nan)


def ik_closest(X_base_tool0: np.ndarray, q_seed, q_lower=Q_LOWER, q_upper=Q_UPPER,
               weights=None):
    """The IK solution nearest a seed, over all branches and 2*pi shifts within limits.

    Args:
      X_base_tool0: (4, 4) desired tool0 pose in base_link, metres.
      q_seed: (6,) reference configuration (usually the current one), rad. At a wrist
        singularity its q6 is kept.
      q_lower, q_upper: (6,) joint limits, rad.
      weights: (6,) non-negative weights of the distance sum_i w_i (q_i - seed_i)^2;
        default all ones.
    Returns:
      (6,) joint angles, rad, or None if no branch is reachable within the limits.
    """
    seed = np.asarray(q_seed, dtype=float).reshape(6)
    w = np.ones(6) if weights is None else np.asarray(weights, dtype=float).reshape(6)
    Q = ik_batch(np.asarray(X_base_tool0, dtype=float).reshape(1, 4, 4), seed[5])[0]
    Q = closest_in_limits(Q, seed, q_lower, q_upper)
    cost = np.where(np.all(np.isfinite(Q), axis=1), np.nansum(w * (Q - seed) ** 2, axis=1),
                    np.inf)
    best = int(np.argmin(cost))
    return None if not np.isfinite(cost[best]) else Q[best].copy()
