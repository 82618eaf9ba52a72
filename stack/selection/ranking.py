"""Choosing one grasp to execute: reachability (IK) and ranking heuristics.

Grasps come in W. The hand is symmetric, so each grasp also stands for its twin turned by pi
about the approach; both are tried and the twin whose arm configuration is nearer to the
current one is kept. A grasp is reachable when the UR5 has an IK solution within its joint
limits for the grasp and for the pre-grasp pose (``pregrasp_distance`` behind it along the
approach) on the same arm branch, and both configurations are collision-free with the fixed
environment (``config_ok``).
"""
# (no "from __future__ import annotations": the scenario loads RankingWeights with
# yaml_load_typed, which reads the field types at run time)
import dataclasses
from collections.abc import Callable

import numpy as np

from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry
from stack.motion import ur5 as kin

TWO_PI = 2.0 * np.pi
R_Z_PI = np.diag([-1.0, -1.0, 1.0, 1.0])  # turn by pi about z_G


@dataclasses.dataclass
class RankingWeights:
    """Weights of the ranking key (higher key first); all terms lie in about [0, 1]."""

    score: float = 1.0
    # grasp height above the table, per 0.1 m
    height: float = 0.5
    # verticality of the approach: -z_G . z_W
    vertical: float = 0.5
    # opening needed, as a fraction of the aperture (penalised)
    width: float = 0.2


@dataclasses.dataclass
class GraspPlan:
    """A reachable grasp and the arm configurations that execute it.

    Attributes:
      X_WG: 4x4 grasp pose (possibly the pi-twin of the detector's).
      width: opening width needed, metres.
      score: the detector's score.
      index: index of the grasp in the batch given to ``select_grasp``.
      q_pregrasp, q_grasp: (6,) UR5 joint angles, radians.
      rank_key: the ranking key it won with.
      group: the selection group it came from ("all" here; the hierarchy adds others).
      seen: whether its closing region lies inside the camera's view (the hierarchy's view
        check, :func:`stack.selection.hierarchy.in_view`; True without it).
    """

    X_WG: np.ndarray
    width: float
    score: float
    index: int
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    rank_key: float
    group: str = "all"
    seen: bool = True


def nearest_branch_solutions(solutions: np.ndarray, q_seed: np.ndarray,
                             q_lower: np.ndarray = kin.Q_LOWER,
                             q_upper: np.ndarray = kin.Q_UPPER) -> tuple[np.ndarray, np.ndarray]:
    """For IK solutions (N, B, 6) (NaN = none), shifts each joint by multiples of 2 pi to the
    value nearest ``q_seed`` within the limits, and picks per pose the branch nearest the
    seed.

    Returns:
      q (N, 6) (NaN rows where no branch is valid) and the distance (N,) (inf where none).
    """
    S = np.asarray(solutions, float)
    q_seed = np.broadcast_to(np.asarray(q_seed, float), S.shape[:1] + (6,))
    shifts = np.array([-TWO_PI, 0.0, TWO_PI])
    cand = S[..., None] + shifts  # (N, B, 6, 3)
    ok = (cand >= q_lower[None, None, :, None] - 1e-9) & (cand <= q_upper[None, None, :, None] + 1e-9)
    d = np.abs(cand - q_seed[:, None, :, None])
    d = np.where(ok & np.isfinite(cand), d, np.inf)
    k = np.argmin(d, axis=-1)  # (N, B, 6)
    q = np.take_along_axis(cand, k[..., None], axis=-1)[..., 0]
    dj = np.take_along_axis(d, k[..., None], axis=-1)[..., 0]  # (N, B, 6)
    dist = np.sqrt(np.sum(dj ** 2, axis=-1))  # inf if any joint has no valid value
    b = np.argmin(dist, axis=1)
    best = dist[np.arange(len(S)), b]
    q_best = q[np.arange(len(S)), b]
    q_best[~np.isfinite(best)] = np.nan
    return q_best, best


def ranking_keys(grasps_W: Grasps, hand: HandGeometry, table_z: float,
                 weights: RankingWeights) -> np.ndarray:
    """The heuristic ranking key of each grasp (higher is better)."""
    height = (grasps_W.positions[:, 2] - table_z) / 0.1
    vertical = -grasps_W.approaches[:, 2]
    width = grasps_W.widths / hand.max_aperture
    return (weights.score * grasps_W.scores + weights.height * height
            + weights.vertical * vertical - weights.width * width)


def plan_reachable(grasps_W: Grasps, *, hand: HandGeometry, q_seed: np.ndarray,
                   X_WB: np.ndarray | None = None, pregrasp_distance: float = 0.1,
                   config_ok: Callable[[np.ndarray], bool] | None = None,
                   keys: np.ndarray | None = None) -> list[GraspPlan]:
    """IK for every grasp (and its pi-twin) and its pre-grasp; the reachable ones, best key
    first. ``X_WB`` is the UR5 base pose in W (None: the identity)."""
    n = len(grasps_W)
    if n == 0:
        return []
    X_WB = np.eye(4) if X_WB is None else X_WB
    keys = np.zeros(n) if keys is None else np.asarray(keys, float)
    X_BW = np.linalg.inv(X_WB)
    X_G_tool0 = np.linalg.inv(hand.X_tool0_G())
    poses = np.concatenate([grasps_W.poses, grasps_W.poses @ R_Z_PI])  # (2n, 4, 4)
    back = np.eye(4)
    back[2, 3] = -pregrasp_distance
    X_B_tool0 = X_BW @ poses @ X_G_tool0
    X_B_tool0_pre = X_BW @ poses @ back @ X_G_tool0
    q_grasp, d_grasp = nearest_branch_solutions(kin.ik_batch(X_B_tool0), q_seed)
    q_pre, d_pre = nearest_branch_solutions(kin.ik_batch(X_B_tool0_pre), np.nan_to_num(q_grasp))
    ok = np.isfinite(d_grasp) & np.isfinite(d_pre) & (d_pre < 1.0)  # same branch: a short move
    # Of a grasp and its twin, keep the reachable one nearer the seed.
    d = np.where(ok, d_grasp, np.inf).reshape(2, n)
    pick = np.argmin(d, axis=0)
    plans = []
    for i in np.argsort(-keys, kind="stable"):
        j = pick[i] * n + i
        if not np.isfinite(d[pick[i], i]):
            continue
        if config_ok is not None and not (config_ok(q_grasp[j]) and config_ok(q_pre[j])):
            # try the other twin before giving up on this grasp
            j2 = (1 - pick[i]) * n + i
            if not (np.isfinite(d[1 - pick[i], i]) and config_ok(q_grasp[j2]) and config_ok(q_pre[j2])):
                continue
            j = j2
        plans.append(GraspPlan(X_WG=poses[j], width=float(grasps_W.widths[i]),
                               score=float(grasps_W.scores[i]), index=int(i),
                               q_pregrasp=q_pre[j].copy(), q_grasp=q_grasp[j].copy(),
                               rank_key=float(keys[i])))
    return plans


def select_grasp(grasps_W: Grasps, *, hand: HandGeometry, q_seed: np.ndarray, table_z: float = 0.0,
                 X_WB: np.ndarray | None = None, pregrasp_distance: float = 0.1,
                 config_ok: Callable[[np.ndarray], bool] | None = None,
                 weights: RankingWeights | None = None,
                 chunk: int = 32) -> tuple[list[GraspPlan], str]:
    """Reachable grasp plans, best first, or an empty list with the reason ("no_grasp" or
    "unreachable").

    Grasps are checked in ranking order in chunks of ``chunk``; the first chunk holding any
    reachable grasp gives the answer, so IK and collision checks run only as far as needed.
    Indices in the plans refer to ``grasps_W``. ``X_WB`` None: the identity; ``weights`` None:
    the default :class:`RankingWeights`.
    """
    if len(grasps_W) == 0:
        return [], "no_grasp"
    X_WB = np.eye(4) if X_WB is None else X_WB
    weights = RankingWeights() if weights is None else weights
    keys = ranking_keys(grasps_W, hand, table_z, weights)
    order = np.argsort(-keys, kind="stable")
    for start in range(0, len(order), chunk):
        idx = order[start:start + chunk]
        plans = plan_reachable(grasps_W.subset(idx), hand=hand, q_seed=q_seed, X_WB=X_WB,
                               pregrasp_distance=pregrasp_distance, config_ok=config_ok,
                               keys=keys[idx])
        if plans:
            for p in plans:
                p.index = int(idx[p.index])
            return plans, ""
    return [], "unreachable"
