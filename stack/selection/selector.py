"""From a detection to reachable grasp plans, best first: the paper's hierarchy or one ranking.

With a :class:`stack.selection.hierarchy.HierarchyConfig` the grasps are centred, pushed,
clustered and checked against the cloud and the table, then chosen group by group
(:func:`stack.selection.hierarchy.select_hierarchical`); without, all are ranked at once
(:func:`stack.selection.ranking.select_grasp`). IK is seeded from the arm's configuration
``q_seed``; ``config_ok(q)`` rejects configurations that hit the fixed scene.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable

import numpy as np

from stack.detection.interface import Observation
from stack.geometry.cloud import transform_points
from stack.geometry.hand import HandGeometry
from stack.io.shared import SharedValue
from stack.selection.hierarchy import HierarchyConfig, near_failed, refine, select_hierarchical
from stack.selection.ranking import GraspPlan, RankingWeights, select_grasp

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Selection(SharedValue):
    """Reachable grasp plans, best first (empty, with the reason, when there is none), and
    the detection they came from.

    Attributes:
      plans: the plans, best first.
      reason: "" or, when there is no plan, "no_grasp", "unreachable" or "detector_error".
      detection: the :class:`stack.detection.interface.Detection` selected from.
      select_s: wall time of the selection, seconds.
      refined: the hierarchy's :class:`stack.selection.hierarchy.Refined` when it ran.
      detail: when there is no plan, what the detector and the selection found.
    """

    plans: list[GraspPlan]
    reason: str
    detection: object
    select_s: float
    refined: object = None
    detail: str = ""

    @classmethod
    def empty(cls) -> Selection:
        return cls([], "no_grasp", None, 0.0)


def select(detection, *, hand: HandGeometry, q_seed: np.ndarray, hierarchy: HierarchyConfig | None,
           weights: RankingWeights | None = None, X_WB: np.ndarray | None = None, table_z: float = 0.0,
           pregrasp_distance: float = 0.1,
           config_ok: Callable[[np.ndarray], bool] | None = None, failed_W=None,
           retry: HierarchyConfig | None = None, demote_unseen: bool = True, scorer=None) -> Selection:
    """The reachable plans of ``detection`` (a :class:`stack.detection.interface.Detection`).

    ``weights`` None: the default :class:`RankingWeights`; ``X_WB`` None: the identity.
    ``failed_W``: (K, 4, 4) poses of grasps that failed earlier in the round; grasps near them
    are tried last (:func:`stack.selection.hierarchy.near_failed`, with the hierarchy's
    ``retry_distance`` and ``retry_angle_deg``; without a hierarchy, ``retry`` gives them, by
    default the hierarchy's defaults: 4 cm, any orientation). ``demote_unseen``: see
    :func:`stack.selection.hierarchy.select_hierarchical`. ``scorer``: the
    :class:`stack.detection.interface.GraspDetector` that made the detection, to score the hands
    the hierarchy lifts off the table again (its ``score``; ``lift_rescore``); None: they keep
    their scores."""
    t0 = time.perf_counter()
    weights = RankingWeights() if weights is None else weights
    X_WB = np.eye(4) if X_WB is None else X_WB
    refined = None
    kwargs = {"X_WB": X_WB, "pregrasp_distance": pregrasp_distance, "config_ok": config_ok,
              "weights": weights}
    if detection.error:
        plans, reason = [], "detector_error"
    elif hierarchy is not None and len(detection.grasps_W):
        refined = refine(detection.points_W, detection.grasps_W, hand, hierarchy, table_z=table_z,
                         failed_F=failed_W, X_FC=detection.X_WC,
                         view_bounds_C=detection.view_bounds,
                         rescore=_rescorer(scorer, detection, table_z, hierarchy))
        plans, reason = select_hierarchical(refined, hand=hand, q_seed=q_seed, table_z=table_z,
                                            score_threshold=hierarchy.score_threshold,
                                            demote_unseen=demote_unseen, **kwargs)
    else:
        plans, reason = _untried_first(detection.grasps_W, failed_W, retry or HierarchyConfig(),
                                       hand=hand, q_seed=q_seed, table_z=table_z, **kwargs)
    detail = ""
    if not plans:
        n = len(detection.grasps_W)
        if detection.error:
            detail = detection.error
        elif n == 0:
            detail = detection.reason or "the detector returned no grasp"
        elif refined is not None:
            free = int(refined.free.sum() + refined.free_centers.sum())
            detail = (f"{n} detected, {free} of {len(refined.free) + len(refined.free_centers)} "
                      f"refined grasps and cluster centres collision-free, none reachable"
                      if reason == "unreachable" else
                      f"{n} detected, none collision-free after refinement")
        else:
            detail = f"{n} detected, none reachable"
    return Selection(plans, reason, detection, time.perf_counter() - t0, refined, detail)


def _rescorer(detector, detection, table_z: float, hierarchy: HierarchyConfig | None = None):
    """``rescore(grasps_W) -> scores or None``: ``detector.score`` on the detection's cloud; None
    without a detector or camera pose, or where ``hierarchy`` lifts no hand or scores none again.
    A scorer that fails leaves the scores as they were (None), with a warning: the selection
    goes on, as a detector that cannot score."""
    if detector is None or detection.X_WC is None:
        return None
    if hierarchy is not None and not (hierarchy.lift_max > 0 and hierarchy.lift_rescore):
        return None

    def rescore(grasps_W):
        X_WC = np.asarray(detection.X_WC, float)
        X_CW = np.linalg.inv(X_WC)
        obs = Observation(points_C=transform_points(X_CW, detection.points_W), X_WC=X_WC, table_z=table_z)
        try:
            return detector.score(obs, grasps_W.transformed(X_CW, "C"))
        except Exception as e:  # the lifted hands keep their scores; the round goes on
            _log.warning("%s could not score %d lifted hands again (%s: %s); they keep their scores",
                         getattr(detector, "name", "the detector"), len(grasps_W), type(e).__name__, e)
            return None
    return rescore


def _untried_first(grasps_W, failed_W, retry: HierarchyConfig, **kwargs):
    """:func:`select_grasp` on the grasps away from ``failed_W`` first, then on the others."""
    tried = near_failed(grasps_W, np.zeros((0, 4, 4)) if failed_W is None else failed_W,
                        distance=retry.retry_distance, angle_deg=retry.retry_angle_deg)
    if not tried.any():
        return select_grasp(grasps_W, **kwargs)
    reason = "no_grasp"
    for idx in (np.flatnonzero(~tried), np.flatnonzero(tried)):
        if len(idx) == 0:
            continue
        plans, reason = select_grasp(grasps_W.subset(idx), **kwargs)
        if plans:
            for p in plans:
                p.index = int(idx[p.index])
            return plans, ""
    return [], reason
