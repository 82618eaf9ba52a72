"""IK for the pick as a Drake system: grasp plans in, the joint paths of the pick out."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from stack.motion import moves
from stack.motion.ik import MotionError
from stack.pick.cycle import CycleMemory
from stack.selection.selector import Selection

#: How much lower than the viewpoint a closer look may take the camera, in the order tried (m).
CLOSER_VIEW_DROPS = (0.0, 0.1, 0.2)


class PickIK(LeafSystem):
    """The joint paths of the first executable grasp plan, and of the move to the viewpoint.

    .. pydrake_system::
        name: PickIK
        input_ports:
        - selection
        - ur5.state
        - cycle_status (optional)
        output_ports:
        - view_path
        - pick_paths

    ``view_path`` (:class:`stack.motion.moves.JointPath`): from the measured arm configuration to
    the viewpoint or, when the planner's ``cycle_status`` (:class:`stack.pick.cycle.CycleMemory`)
    has a ``look_at``, to a viewpoint above it, at the viewpoint's height or lower where the arm
    cannot reach that (a closer look, :meth:`_closer_view`; the error of the path says when
    there is none). ``pick_paths``
    (:class:`stack.motion.moves.PickChoice`): the paths of the first plan of ``selection`` that
    can be executed (to the pre-grasp, the straight approach and lift, the carry to the drop
    point and the moves back to the viewpoint;
    :func:`stack.motion.moves.pick_paths`), or none with the reason. Both are computed when
    evaluated (the task planner asks for ``pick_paths`` when it looks).

    Args:
      hand: the hand geometry (its tool0 -> G offset).
      X_tool0_C: the wrist camera's pose in the flange frame, 4x4.
      view_position: where the camera looks down from (W), m.
      drop_position: where tool0 drops objects (W), m.
      q_home: the seed of the viewpoint's IK, rad.
      lift_height: the lift above the grasp, m.
      checker: an :class:`systems.arm_collision.ArmCollisionChecker` (or None: no checks).

    Raises:
      MotionError: when the viewpoint or the drop point cannot be reached, or the drop point
        puts the arm in collision.
    """

    def __init__(self, hand, *, X_tool0_C: np.ndarray, view_position, drop_position, q_home,
                 lift_height: float, checker=None):
        super().__init__()
        self.q_view = moves.viewpoint_configuration(view_position, X_tool0_C, q_home)
        self._X_tool0_C, self._view_z = np.asarray(X_tool0_C, float), float(view_position[2])
        self.q_drop = moves.drop_configuration(drop_position, self.q_view)
        if checker is not None and not checker.config_ok(self.q_drop):
            raise MotionError(f"the drop point {np.asarray(drop_position).tolist()} puts the arm in "
                              "collision; move planner.drop_position")
        self._kwargs = dict(X_tool0_G=hand.X_tool0_G(), lift_height=lift_height, q_view=self.q_view,
                            q_drop=self.q_drop, path_ok=None if checker is None else checker.path_ok,
                            config_ok=None if checker is None else checker.config_ok)
        self._selection = self.DeclareAbstractInputPort("selection", Value(Selection.empty()))
        self._state = self.DeclareVectorInputPort("ur5.state", 12)
        self._status = self.DeclareAbstractInputPort("cycle_status", Value(CycleMemory()))
        state = {self.input_port_ticket(p.get_index()) for p in (self._state, self._status)}
        self.DeclareAbstractOutputPort("view_path", lambda: Value(moves.JointPath("view", None)),
                                       self._calc_view, prerequisites_of_calc=state)
        self.DeclareAbstractOutputPort("pick_paths", lambda: Value(moves.PickChoice(Selection.empty(), None)),
                                       self._calc_pick, prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc_view(self, context, output):
        q = self._state.Eval(context)[:6]
        status = self._status.Eval(context) if self._status.HasValue(context) else None
        look_at = None if status is None else status.look_at
        try:
            q_to, what = self.q_view, "viewpoint"
            if look_at is not None:
                what = "search viewpoint" if status.searching else "closer viewpoint"
                q_to = self._closer_view(look_at)
            waypoints = moves.joint_move(q, q_to, q_view=self.q_view, path_ok=self._kwargs["path_ok"],
                                         what=what)
            path = moves.JointPath("view", waypoints)
        except MotionError as e:
            path = moves.JointPath("view", None, error=str(e))
        output.set_value(path)

    def _closer_view(self, look_at) -> np.ndarray:
        """The configuration that puts the camera above ``look_at`` looking down, at the
        viewpoint's height or, out of the arm's reach there, at each of
        :data:`CLOSER_VIEW_DROPS` lower; MotionError when none can be reached without collision."""
        config_ok, errors = self._kwargs["config_ok"], []
        for drop in CLOSER_VIEW_DROPS:
            p = [float(look_at[0]), float(look_at[1]), self._view_z - drop]
            try:
                q = moves.viewpoint_configuration(p, self._X_tool0_C, self.q_view)
            except MotionError as e:
                errors.append(str(e))
                continue
            if config_ok is None or config_ok(q):
                return q
            errors.append(f"the camera at {np.round(p, 3).tolist()} puts the arm in collision")
        raise MotionError(f"no viewpoint above {np.round(look_at[:2], 3).tolist()}: " + "; ".join(errors))

    def _calc_pick(self, context, output):
        selection = self._selection.Eval(context)
        paths, reason = moves.first_executable_pick(self._state.Eval(context)[:6], selection.plans,
                                                    **self._kwargs)
        output.set_value(moves.PickChoice(selection, paths,
                                          "" if paths is not None else reason or selection.reason))
