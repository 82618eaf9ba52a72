"""The joint-space paths of a pick: every move the arm makes between two looks of the camera.

A pick of a grasp plan (:class:`stack.selection.ranking.GraspPlan`) is six moves, all
solved at the moment the plan is chosen, before the arm moves:

  to_pregrasp   the current configuration -> the plan's pre-grasp (a joint move)
  approach      pre-grasp -> grasp, tool0 on a straight line (slow)
  lift          grasp -> ``lift_height`` straight up (slow)
  carry         the lift's end -> the drop configuration (a joint move)
  back_to_view  after a grasp that held nothing: the lift's end -> the viewpoint
  return_to_view after the drop: the drop configuration -> the viewpoint

A joint move (:func:`joint_move`) is the straight joint-space segment when ``path_ok`` accepts
it; else one through the viewpoint (high above the table); else one that first retreats tool0
15 cm straight up, or turns the hand to look down in place, then goes on directly or through
the viewpoint. The first three moves decide whether a plan can be executed at all (a
:class:`MotionError` there means: try the next plan, :func:`first_executable_pick`); the last
three are kept with their error, if any, which the pick cycle raises when it reaches that move.

``path_ok(waypoints) -> bool`` (the fixed scene: table, pedestal, floor, the arm itself) and
``config_ok(q) -> bool`` come from the caller (``systems.arm_collision.ArmCollisionChecker``
in the simulation); None accepts everything.

Joint angles in radians; poses of tool0 in the arm's base frame B (= W here).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from stack.io.shared import SharedValue
from stack.motion import ur5 as kin
from stack.motion.ik import (
    MotionError,
    cartesian_line,
    look_down_camera_pose,
    look_down_tool_pose,
    solve_ik,
    timed,
)
from stack.motion.timing import DUPLICATE_TOLERANCE

PathCheck = Callable[[np.ndarray], bool]

#: Consecutive waypoints closer than this (rad, max-norm) are one: the timing's own tolerance.
SAME_WAYPOINT = DUPLICATE_TOLERANCE
#: How far tool0 retreats straight up before a joint move that would hit the scene (m).
RETREAT_HEIGHT = 0.15
#: How far above its place the hand turns to look down before such a move (m).
REORIENT_HEIGHT = 0.05


@dataclasses.dataclass(frozen=True)
class JointPath(SharedValue):
    """Waypoints of one move and how fast it runs, or why the move cannot be made.

    Attributes:
      what: the move's name ("to_pregrasp", "approach", ...).
      waypoints: (K, 6) joint angles, rad, K >= 2; None when ``error``.
      slow: True for the straight-line moves near the object (timed at the approach speed).
      error: the :class:`MotionError` message when the move cannot be made, else "".
    """

    what: str
    waypoints: np.ndarray | None
    slow: bool = False
    error: str = ""

    @property
    def end(self) -> np.ndarray:
        """Where the arm rests after the move (the timed trajectory ends exactly here)."""
        return end_of(self.waypoints)


@dataclasses.dataclass(frozen=True)
class PickPaths(SharedValue):
    """The paths of one pick (module docstring), for ``plan``."""

    plan: object  # stack.selection.ranking.GraspPlan
    to_pregrasp: JointPath
    approach: JointPath
    lift: JointPath
    carry: JointPath
    back_to_view: JointPath
    return_to_view: JointPath

    MOVES = ("to_pregrasp", "approach", "lift", "carry", "back_to_view", "return_to_view")

    def paths(self) -> list[JointPath]:
        return [getattr(self, name) for name in self.MOVES]


def end_of(waypoints: np.ndarray) -> np.ndarray:
    """The configuration a timed move through ``waypoints`` ends at: its last waypoint, or
    the first when all coincide (a zero-length move stays where it starts)."""
    Q = np.asarray(waypoints, float)
    keep = np.concatenate([[True], np.abs(np.diff(Q, axis=0)).max(axis=1) > SAME_WAYPOINT])
    return Q[keep][-1].copy()


def viewpoint_configuration(view_position, X_tool0_C: np.ndarray, q_home) -> np.ndarray:
    """The arm configuration that puts the wrist camera at ``view_position`` (W), looking
    straight down, nearest ``q_home``; MotionError when there is none."""
    X_WC = look_down_camera_pose(np.asarray(view_position, float))
    return solve_ik(X_WC @ np.linalg.inv(X_tool0_C), np.asarray(q_home, float), "viewpoint")


def drop_configuration(drop_position, q_view: np.ndarray) -> np.ndarray:
    """The configuration that puts tool0 at ``drop_position`` (W) pointing down, seeded from the
    viewpoint turned about the base towards the drop point, so that IK keeps the viewpoint's arm
    branch (elbow up, wrist down); MotionError when there is none."""
    p_drop = np.asarray(drop_position, float)
    p_view = kin.fk(q_view)[:3, 3]
    q_seed = np.asarray(q_view, float).copy()
    q_seed[0] += np.arctan2(p_drop[1], p_drop[0]) - np.arctan2(p_view[1], p_view[0])
    return solve_ik(look_down_tool_pose(p_drop), q_seed, "drop point")


def drop_turned_as(q_drop: np.ndarray, q_lift_end: np.ndarray) -> np.ndarray:
    """The drop configuration with the last wrist joint where the lift leaves it.

    At the drop, tool0 has only to point down at the drop point: its turn about its own axis
    (the last joint) is free. Keeping that joint still spares the held object the wrist's spin
    during the carry (up to 1.6 rad/s on top of the arm's turn, a load on grasps far from the
    object's centre of mass) and shortens the carry: over 10 oracle rounds 15 % less simulated
    time, the same outcomes (docs/RESULTS.md, "Why objects slipped")."""
    q = np.array(q_drop, float)
    q[5] = float(q_lift_end[5])
    return q


def joint_move(q0, q1, *, q_view: np.ndarray, path_ok: PathCheck | None, what: str) -> np.ndarray:
    """Waypoints (K, 6) of a move from q0 to q1 that ``path_ok`` accepts (module docstring);
    MotionError when none of the alternatives is accepted."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)

    def candidates():
        yield np.array([q0, q1])
        yield np.array([q0, q_view, q1])
        X0 = kin.fk(q0)
        X_up = X0.copy()
        X_up[2, 3] += RETREAT_HEIGHT
        try:
            q_up = solve_ik(X_up, q0, "retreat")
            yield np.array([q0, q_up, q1])
            yield np.array([q0, q_up, q_view, q1])
        except MotionError:
            pass
        # turn the hand to look down a little above where it is (a tilted wrist swinging
        # round can hit the forearm), on the viewpoint's arm branch
        try:
            q_re = solve_ik(look_down_tool_pose(X0[:3, 3] + [0.0, 0.0, REORIENT_HEIGHT]), q_view,
                            "re-orientation")
            yield np.array([q0, q_re, q1])
            yield np.array([q0, q_re, q_view, q1])
        except MotionError:
            pass

    for waypoints in candidates():
        waypoints = waypoints[np.r_[True, np.any(np.abs(np.diff(waypoints, axis=0)) > SAME_WAYPOINT, axis=1)]]
        if len(waypoints) < 2:
            waypoints = np.array([q0, q1])
        if path_ok is None or path_ok(waypoints):
            return waypoints
    raise MotionError(f"the {what} move would hit the table, the pedestal or the arm itself "
                      f"(from q = {np.round(q0, 3).tolist()}, direct, through the viewpoint, "
                      f"after a retreat or a re-orientation)")


def _kept(what: str, fn, *, slow: bool = False) -> JointPath:
    """A move whose failure is kept as the path's error instead of raised."""
    try:
        return JointPath(what, fn(), slow)
    except MotionError as e:
        return JointPath(what, None, slow, str(e))


def pick_paths(q: np.ndarray, plan, *, X_tool0_G: np.ndarray, lift_height: float, q_view: np.ndarray,
               q_drop: np.ndarray, path_ok: PathCheck | None = None,
               config_ok: Callable[[np.ndarray], bool] | None = None) -> PickPaths:
    """The paths of picking ``plan`` from configuration ``q``.

    Raises MotionError when the plan cannot be executed: no collision-free joint move to its
    pre-grasp, no IK along the straight approach or lift, or (with ``config_ok``) a
    configuration on them that hits the scene (a tilted grasp low over the table can swing
    the wrist into it). The carry and the returns to the viewpoint keep their errors.
    """
    X_G_tool0 = np.linalg.inv(X_tool0_G)
    X_pre = kin.fk(plan.q_pregrasp)
    X_grasp = plan.X_WG @ X_G_tool0
    X_lift = X_grasp.copy()
    X_lift[2, 3] += lift_height
    to_pre = joint_move(q, plan.q_pregrasp, q_view=q_view, path_ok=path_ok, what="pre-grasp")
    approach = cartesian_line(plan.q_pregrasp, X_pre, X_grasp, what="approach")
    lift = cartesian_line(approach[-1], X_grasp, X_lift, what="lift")
    if config_ok is not None:
        for name, path in (("approach", approach), ("lift", lift)):
            if not all(config_ok(qk) for qk in path):
                raise MotionError(f"the {name} would put the arm in collision")
    lift_end = end_of(lift)
    q_drop = drop_turned_as(q_drop, lift_end)
    carry = _kept("carry", lambda: joint_move(lift_end, q_drop, q_view=q_view, path_ok=path_ok, what="carry"))
    back = _kept("back_to_view", lambda: joint_move(lift_end, q_view, q_view=q_view, path_ok=path_ok,
                                                    what="viewpoint"))
    drop_end = q_drop if carry.error else carry.end
    ret = _kept("return_to_view", lambda: joint_move(drop_end, q_view, q_view=q_view, path_ok=path_ok,
                                                     what="viewpoint"))
    return PickPaths(plan, JointPath("to_pregrasp", to_pre), JointPath("approach", approach, True),
                     JointPath("lift", lift, True), carry, back, ret)


def first_executable_pick(q: np.ndarray, plans, **kwargs) -> tuple[PickPaths | None, str]:
    """The paths of the first plan that can be executed (:func:`pick_paths`), and "" ; or None
    and the last plan's reason ("unreachable: ...")."""
    error = ""
    for plan in plans:
        try:
            return pick_paths(q, plan, **kwargs), ""
        except MotionError as e:
            error = f"unreachable: {e}"
    return None, error


@dataclasses.dataclass(frozen=True)
class PickChoice(SharedValue):
    """What the IK made of a selection: the paths of the first executable plan, or None and why.

    Attributes:
      selection: the :class:`stack.selection.selector.Selection` the plans came from.
      paths: the chosen plan's :class:`PickPaths`, or None.
      reason: when ``paths`` is None: the selection's reason ("no_grasp", "unreachable",
        "detector_error") or the last plan's "unreachable: <why>".
    """

    selection: object
    paths: PickPaths | None
    reason: str = ""


@dataclasses.dataclass(frozen=True)
class TimedMove(SharedValue):
    """One move as a timed trajectory (``stack.motion.timing.JointTrajectory``), or its error."""

    what: str
    trajectory: object | None
    error: str = ""


@dataclasses.dataclass(frozen=True)
class TimedPick(SharedValue):
    """A :class:`PickChoice` with every move of its paths timed (``moves`` by name)."""

    choice: PickChoice
    moves: dict

    @property
    def plan(self):
        return None if self.choice.paths is None else self.choice.paths.plan


def time_move(path: JointPath, speed_fraction: float, slow_speed_fraction: float) -> TimedMove:
    """``path`` timed by toppra at a fraction of the UR5's limits (``slow_...`` for slow moves);
    a path that cannot be timed keeps the reason as its error, like a path that cannot be made."""
    if path.error:
        return TimedMove(path.what, None, path.error)
    try:
        speed = slow_speed_fraction if path.slow else speed_fraction
        return TimedMove(path.what, timed(path.waypoints, speed))
    except RuntimeError as e:  # toppra found no timing: the move cannot be made, as a path error
        return TimedMove(path.what, None, f"the {path.what} move could not be timed: {e}")


def time_pick(choice: PickChoice, speed_fraction: float, slow_speed_fraction: float) -> TimedPick:
    """Every move of ``choice`` timed (none when it holds no paths)."""
    moves = {} if choice.paths is None else {
        p.what: time_move(p, speed_fraction, slow_speed_fraction) for p in choice.paths.paths()}
    return TimedPick(choice, moves)
