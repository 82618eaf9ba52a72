"""Grasp selection as a Drake system: detections in, one reachable grasp plan out."""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from stack.selection.hierarchy import HierarchyConfig, refine, select_hierarchical
from stack.selection.ranking import GraspPlan, RankingWeights, select_grasp


@dataclasses.dataclass
class Selection:
    """Reachable grasp plans, best first (empty, with the reason, when there is none), and
    the detection they came from."""

    plans: list[GraspPlan]
    reason: str
    detection: object  # systems.grasp_detector.Detection
    select_s: float
    refined: object = None  # stack.selection.hierarchy.Refined when the hierarchy ran
    detail: str = ""  # when there is no plan: what the detector and the selection found


class GraspSelector(LeafSystem):
    """Chooses the best reachable grasp of a detection (:func:`stack.selection.ranking.select_grasp`).

    .. pydrake_system::
        name: GraspSelector
        input_ports:
        - detection
        - ur5.state
        output_ports:
        - selection

    IK is seeded from the arm's current configuration; ``config_ok(q)`` (an
    :class:`systems.arm_collision.ArmCollisionChecker`'s) rejects configurations that hit the
    table, pedestal or floor. With ``hierarchy`` (a
    :class:`stack.selection.hierarchy.HierarchyConfig`) the grasps are first centred, pushed,
    clustered and checked against the detection's cloud and the table, and chosen group by
    group (:func:`stack.selection.hierarchy.select_hierarchical`); without, all are ranked at once.
    """

    def __init__(self, hand, *, X_WB=np.eye(4), table_z=0.0, pregrasp_distance=0.1,
                 config_ok=None, weights: RankingWeights = RankingWeights(),
                 hierarchy: HierarchyConfig | None = None):
        super().__init__()
        self._hand = hand
        self._X_WB = np.asarray(X_WB, float)
        self._table_z = table_z
        self._pregrasp = pregrasp_distance
        self._config_ok = config_ok
        self._weights = weights
        self._hierarchy = hierarchy
        self._detection = self.DeclareAbstractInputPort("detection", Value(object()))
        self._state = self.DeclareVectorInputPort("ur5.state", 12)
        self.DeclareAbstractOutputPort("selection", lambda: Value(object()), self._calc)

    def _calc(self, context, output):
        detection = self._detection.Eval(context)
        q = self._state.Eval(context)[:6]
        t0 = time.perf_counter()
        refined = None
        kwargs = {"X_WB": self._X_WB, "pregrasp_distance": self._pregrasp,
                  "config_ok": self._config_ok, "weights": self._weights}
        if detection.error:
            plans, reason = [], "detector_error"
        elif self._hierarchy is not None and len(detection.grasps_W):
            refined = refine(detection.points_W, detection.grasps_W, self._hand, self._hierarchy,
                             table_z=self._table_z)
            plans, reason = select_hierarchical(refined, hand=self._hand, q_seed=q, table_z=self._table_z,
                                                score_threshold=self._hierarchy.score_threshold, **kwargs)
        else:
            plans, reason = select_grasp(detection.grasps_W, hand=self._hand, q_seed=q,
                                        table_z=self._table_z, **kwargs)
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
        output.set_value(Selection(plans, reason, detection, time.perf_counter() - t0, refined, detail))
