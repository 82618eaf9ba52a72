"""Toppra timing as a Drake system: joint paths in, timed trajectories out."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem
from pydrake.trajectories import PiecewisePolynomial

from stack.motion import moves
from stack.motion.timing import JointTrajectory
from stack.selection.selector import Selection

#: Duration given to a zero-length path when a Drake trajectory needs two breaks (s).
MIN_PIECEWISE_DURATION = 1e-6


class TrajectoryTimer(LeafSystem):
    """Times the pick's joint paths by TOPP-RA under the UR5's limits (:func:`stack.motion.moves.time_pick`).

    .. pydrake_system::
        name: TrajectoryTimer
        input_ports:
        - view_path
        - pick_paths
        output_ports:
        - view_trajectory
        - pick_trajectories

    ``view_trajectory``: a :class:`stack.motion.moves.TimedMove`; ``pick_trajectories``: a
    :class:`stack.motion.moves.TimedPick` (every move of the pick timed; a move that cannot be
    made keeps its error). Moves run at ``speed_fraction`` of the joint speed and acceleration
    limits, the straight approach and lift at ``slow_speed_fraction``.
    """

    def __init__(self, *, speed_fraction: float, slow_speed_fraction: float):
        super().__init__()
        self._speeds = (speed_fraction, slow_speed_fraction)
        self._view = self.DeclareAbstractInputPort("view_path", Value(moves.JointPath("view", None)))
        self._pick = self.DeclareAbstractInputPort(
            "pick_paths", Value(moves.PickChoice(Selection.empty(), None)))
        self.DeclareAbstractOutputPort(
            "view_trajectory", lambda: Value(moves.TimedMove("view", None)), self._calc_view,
            prerequisites_of_calc={self.input_port_ticket(self._view.get_index())})
        self.DeclareAbstractOutputPort(
            "pick_trajectories",
            lambda: Value(moves.TimedPick(moves.PickChoice(Selection.empty(), None), {})),
            self._calc_pick, prerequisites_of_calc={self.input_port_ticket(self._pick.get_index())})

    def _calc_view(self, context, output):
        output.set_value(moves.time_move(self._view.Eval(context), *self._speeds))

    def _calc_pick(self, context, output):
        output.set_value(moves.time_pick(self._pick.Eval(context), *self._speeds))


def to_piecewise_polynomial(traj: JointTrajectory):
    """The same trajectory as a Drake ``PiecewisePolynomial.CubicHermite`` (rows = joints).

    A zero-length trajectory becomes a constant one of ``MIN_PIECEWISE_DURATION`` seconds,
    since Drake needs two breaks.
    """
    times, P, V = traj.times, traj.positions, traj.velocities
    if len(times) == 1:
        times = np.array([0.0, MIN_PIECEWISE_DURATION])
        P = np.repeat(P, 2, axis=0)
        V = np.zeros_like(P)
    return PiecewisePolynomial.CubicHermite(times, P.T, V.T)
