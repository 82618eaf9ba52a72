"""Grasp selection as a Drake system: a detection in, reachable grasp plans out."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from stack.detection.interface import Detection
from stack.pick.cycle import CycleMemory
from stack.selection.hierarchy import HierarchyConfig
from stack.selection.ranking import RankingWeights
from stack.selection.selector import Selection, select


class GraspSelector(LeafSystem):
    """The reachable grasp plans of a detection, best first (:func:`stack.selection.selector.select`).

    .. pydrake_system::
        name: GraspSelector
        input_ports:
        - detection
        - ur5.state
        - cycle_status (optional)
        output_ports:
        - selection

    ``detection``: a :class:`stack.detection.interface.Detection`; ``ur5.state`` (12): the arm's
    joint positions and velocities, whose positions seed IK; ``selection``: a
    :class:`stack.selection.selector.Selection`. ``config_ok(q)`` (an
    :class:`systems.arm_collision.ArmCollisionChecker`'s) rejects configurations that hit the
    table, pedestal or floor. With ``hierarchy`` (a :class:`stack.selection.hierarchy.HierarchyConfig`)
    the grasps are first centred, pushed, clustered and checked against the detection's cloud and
    the table, and chosen group by group; without, all are ranked at once. ``cycle_status``
    (optional: a :class:`stack.pick.cycle.CycleMemory`, the task planner's) says which grasps
    failed earlier in the round; grasps near them are tried last (``failed_W`` of
    :func:`stack.selection.selector.select`) when the hierarchy's ``retry_distance``, or without
    a hierarchy ``retry``'s, is above 0 (by default 4 cm, any orientation: the robot moves on
    from a failed spot). With ``look_closer`` (the
    planner's closer look, :mod:`stack.pick.cycle`) a look from the viewpoint keeps the grasps
    out of the camera's view in their groups (the cycle looks closer when the best is one of
    them); a closer look, the viewpoint's look after a closer look found nothing
    (``CycleMemory.unseen_last``), and every look without ``look_closer``, try them last. ``scorer``:
    the detector, to score the hands the hierarchy lifts off the table (``select``'s ``scorer``).
    """

    def __init__(self, hand, *, X_WB=None, table_z=0.0, pregrasp_distance=0.1,
                 config_ok=None, weights: RankingWeights | None = None,
                 hierarchy: HierarchyConfig | None = None, retry: HierarchyConfig | None = None,
                 look_closer: bool = False, scorer=None):
        super().__init__()
        X_WB = np.eye(4) if X_WB is None else np.asarray(X_WB, float)
        weights = RankingWeights() if weights is None else weights
        self._kwargs = dict(hand=hand, hierarchy=hierarchy, weights=weights, X_WB=X_WB,
                            table_z=table_z, pregrasp_distance=pregrasp_distance, config_ok=config_ok,
                            retry=retry if retry is not None else hierarchy, scorer=scorer)
        self._look_closer = bool(look_closer)
        self._detection = self.DeclareAbstractInputPort("detection", Value(Detection.empty()))
        self._state = self.DeclareVectorInputPort("ur5.state", 12)
        self._status = self.DeclareAbstractInputPort("cycle_status", Value(CycleMemory()))
        self.DeclareAbstractOutputPort("selection", lambda: Value(Selection.empty()), self._calc,
                                       prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, output):
        failed, unseen_last = None, False
        if self._status.HasValue(context):
            status = self._status.Eval(context)
            failed = np.array([a["X_WG"] for a in status.attempts if not a["success"]],
                              float).reshape(-1, 4, 4)
            unseen_last = status.unseen_last
        output.set_value(select(self._detection.Eval(context), q_seed=self._state.Eval(context)[:6],
                                failed_W=failed, demote_unseen=not self._look_closer or unseen_last,
                                **self._kwargs))
