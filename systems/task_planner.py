"""The task planner of a clutter round: a state machine over the pick cycle.

Modes: MOVE_TO_VIEW -> OBSERVE -> DETECT -> PREGRASP -> APPROACH -> CLOSE -> LIFT -> CARRY
-> RELEASE -> (MOVE_TO_VIEW ... ) -> DONE. The mode, the active trajectory and the round's
bookkeeping live in the system's abstract state, updated by a periodic unrestricted update;
the arm's desired state is read off the active trajectory at the context's time.

Outcomes are judged from the plant's true body poses: an object is held when it stayed with
the hand since the fingers closed (its centre no farther from the grasp frame than then, plus
``held_distance``, and risen by half the lift height); an attempt succeeds when an object was still
held when the arm reached the drop point, and it left the table when the gripper opened.
Failure reasons of an attempt: ``missed`` (nothing held after the lift),
``collision_on_approach`` (nothing held and the target was pushed > 2 cm before the fingers
closed), ``knocked_off`` (nothing held and the target left the table), ``slipped`` (held after
the lift, lost before the drop), ``motion_error`` (a move could not be made). An observation
without an executable grasp is not an attempt; it is recorded in ``empty_observations`` as
``no_grasp`` (none found, or none collision-free) or ``unreachable`` (none with an IK solution
and a path), with the detail, and the arm re-observes.

The round ends when the table is clear, after ``max_empty_observations`` observations in a
row without an executable grasp (the end reason is the last one's: ``no_grasp`` or
``unreachable``), after ``max_consecutive_failures`` failed attempts in a row, or after
``max_attempts_factor x objects`` attempts.
"""
from __future__ import annotations

import copy
import dataclasses
import enum
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from stack.motion import ik as motion
from stack.motion import ur5 as kin
from stack.geometry.grasp import Grasps
from systems.grasp_detector import object_on_table


class Mode(enum.Enum):
    START = "start"
    MOVE_TO_VIEW = "move_to_view"
    OBSERVE = "observe"
    DETECT = "detect"
    PREGRASP = "pregrasp"
    APPROACH = "approach"
    CLOSE = "close"
    LIFT = "lift"
    CARRY = "carry"
    RELEASE = "release"
    DONE = "done"


@dataclasses.dataclass
class PlannerMemory:
    """The planner's abstract state (kept small: it is copied at every update)."""

    mode: Mode = Mode.START
    mode_start: float = 0.0
    traj: object = None  # stack.motion.timing.JointTrajectory or None
    traj_start: float = 0.0
    q_hold: np.ndarray = None
    gripper_width: float = 0.085
    # the attempt in progress
    attempt: dict | None = None
    plan: object = None  # stack.selection.ranking.GraspPlan
    queued: list = dataclasses.field(default_factory=list)  # trajectories still to run
    target_start: np.ndarray | None = None
    held_after_lift: list = dataclasses.field(default_factory=list)
    p_GO_at_close: dict = dataclasses.field(default_factory=dict)
    # the round
    attempts: list = dataclasses.field(default_factory=list)
    consecutive_failures: int = 0
    done_reason: str = ""
    observations: int = 0
    empty_observations: list = dataclasses.field(default_factory=list)
    consecutive_empty: int = 0


class TaskPlanner(LeafSystem):
    """The pick cycle as a state machine.

    .. pydrake_system::
        name: TaskPlanner
        input_ports:
        - ur5.state
        - gripper.width
        - body_poses
        - selection
        output_ports:
        - ur5.desired_state
        - gripper.command
        - memory

    Args:
      station: the :class:`systems.station.Station` (for body indices, hand, camera mount).
      scenario: the scenario (planner, arm, table settings).
      checker: an :class:`systems.arm_collision.ArmCollisionChecker` for joint-space moves, or None.
      round_index: written into each attempt record.
    """

    def __init__(self, station, scenario, *, checker=None, round_index: int = 0):
        super().__init__()
        self._cfg = scenario.planner
        self._arm = scenario.arm
        self._table = (np.asarray(station.table.center_xy, float),
                       np.asarray(station.table.size_xy, float))
        self._hand = station.hand
        self._checker = checker
        self._round = round_index
        plant = station.plant
        self._gripper_base = int(plant.GetBodyByName("robotiq_base", station.gripper).index())
        self._X_base_G = station.X_base_G
        self._objects = [(int(b.index()), o.name, o.category)
                         for b, o in zip(station.object_bodies, station.objects)]
        self._n_objects = len(self._objects)
        # Fixed configurations: the viewpoint and the drop point.
        X_WC = motion.look_down_camera_pose(np.asarray(self._cfg.view_position, float))
        q_home = np.asarray(self._arm.q_home, float)
        self.q_view = motion.solve_ik(X_WC @ np.linalg.inv(station.X_tool0_C), q_home, "viewpoint")
        # The drop: seeded from the viewpoint turned about the base towards the drop point, so
        # that IK keeps the same arm branch (elbow up, wrist down).
        p_drop = np.asarray(self._cfg.drop_position, float)
        p_view = kin.fk(self.q_view)[:3, 3]
        q_seed = self.q_view.copy()
        q_seed[0] += np.arctan2(p_drop[1], p_drop[0]) - np.arctan2(p_view[1], p_view[0])
        self.q_drop = motion.solve_ik(motion.look_down_tool_pose(p_drop), q_seed, "drop point")
        if checker is not None and not checker.config_ok(self.q_drop):
            raise motion.MotionError(f"the drop point {p_drop.tolist()} puts the arm in collision; "
                                     "move planner.drop_position")
        self._outbox: list[dict] = []  # heavy payloads (clouds, grasps) for the logger

        self._state = self.DeclareVectorInputPort("ur5.state", 12)
        self._width = self.DeclareVectorInputPort("gripper.width", 1)
        self._poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self._selection = self.DeclareAbstractInputPort("selection", Value(object()))
        self._memory_index = self.DeclareAbstractState(Value(PlannerMemory(q_hold=q_home)))
        self.DeclareVectorOutputPort("ur5.desired_state", 12, self._calc_desired_state)
        self.DeclareVectorOutputPort("gripper.command", 1, self._calc_gripper)
        self.DeclareAbstractOutputPort("memory", lambda: Value(PlannerMemory()), self._calc_memory)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._cfg.period, 0.0, self._update)

    # ------------------------------------------------------------------ outputs
    def memory(self, context) -> PlannerMemory:
        """The planner's state in ``context`` (this system's context)."""
        return context.get_abstract_state(self._memory_index).get_value()

    def drain_events(self) -> list[dict]:
        """Heavy per-attempt payloads (cloud, candidates, chosen grasp) since the last call."""
        out, self._outbox = self._outbox, []
        return out

    def _calc_memory(self, context, output):
        output.set_value(self.memory(context))

    def _calc_desired_state(self, context, output: BasicVector):
        m = self.memory(context)
        if m.traj is not None:
            t = context.get_time() - m.traj_start
            output.SetFromVector(np.concatenate([m.traj.value(t), m.traj.velocity(t)]))
        else:
            output.SetFromVector(np.concatenate([m.q_hold, np.zeros(6)]))

    def _calc_gripper(self, context, output: BasicVector):
        output.SetFromVector([self.memory(context).gripper_width])

    # ------------------------------------------------------------------ helpers
    def _X_WG(self, poses) -> np.ndarray:
        return poses[self._gripper_base].GetAsMatrix4() @ self._X_base_G

    def _p_GO(self, poses) -> dict:
        """Every object's centre in the grasp frame G."""
        X_GW = np.linalg.inv(self._X_WG(poses))
        return {name: X_GW[:3, :3] @ poses[body].translation() + X_GW[:3, 3]
                for body, name, _ in self._objects}

    def _held(self, poses, at_close: dict, min_rise: float) -> list[str]:
        """Objects that stayed with the hand since the fingers closed: their centre is no
        farther from the grasp frame than it was then (plus ``held_distance``; an object may
        swing in the fingers) and it rose by at least ``min_rise`` above where it lay."""
        now = self._p_GO(poses)
        held = []
        for body, name, _ in self._objects:
            if name not in at_close:
                continue
            p_GO, z0 = at_close[name]
            near = np.linalg.norm(now[name]) < np.linalg.norm(p_GO) + self._cfg.held_distance
            rose = poses[body].translation()[2] - z0 > min_rise
            if near and rose:
                held.append(name)
        return held

    def _on_table(self, poses) -> list[str]:
        return [name for body, name, _ in self._objects
                if object_on_table(poses[body].GetAsMatrix4(), *self._table)]

    def _start(self, m: PlannerMemory, mode: Mode, t: float, traj=None):
        m.mode, m.mode_start = mode, t
        if traj is not None:
            m.traj, m.traj_start = traj, t

    def _hold_at_end(self, m: PlannerMemory):
        if m.traj is not None:
            m.q_hold = m.traj.value(m.traj.duration)
            m.traj = None

    def _traj_done(self, m: PlannerMemory, t: float) -> bool:
        return m.traj is None or t - m.traj_start >= m.traj.duration + 0.05

    def _move(self, q0, q1, what: str):
        """A timed joint-space move from q0 to q1; if the straight joint path would hit the
        table or pedestal, one through the viewpoint configuration (high above the table); if
        that hits too (a tilted wrist low over the table), one that first retreats tool0 15 cm
        straight up, or turns the hand to look down in place, then goes on directly or through
        the viewpoint."""
        q0, q1 = np.asarray(q0, float), np.asarray(q1, float)

        def candidates():
            yield np.array([q0, q1])
            yield np.array([q0, self.q_view, q1])
            X0 = kin.fk(q0)
            X_up = X0.copy()
            X_up[2, 3] += 0.15
            try:
                q_up = motion.solve_ik(X_up, q0, "retreat")
                yield np.array([q0, q_up, q1])
                yield np.array([q0, q_up, self.q_view, q1])
            except motion.MotionError:
                pass
            # turn the hand to look down 5 cm above where it is (a tilted wrist swinging
            # round can hit the forearm), on the viewpoint's arm branch
            try:
                q_re = motion.solve_ik(motion.look_down_tool_pose(X0[:3, 3] + [0.0, 0.0, 0.05]), self.q_view,
                                       "re-orientation")
                yield np.array([q0, q_re, q1])
                yield np.array([q0, q_re, self.q_view, q1])
            except motion.MotionError:
                pass

        for waypoints in candidates():
            waypoints = waypoints[np.r_[True, np.any(np.abs(np.diff(waypoints, axis=0)) > 1e-9, axis=1)]]
            if len(waypoints) < 2:
                waypoints = np.array([q0, q1])
            if self._checker is None or self._checker.path_ok(waypoints):
                return motion.timed(waypoints, self._arm.speed_fraction)
        raise motion.MotionError(f"the {what} move would hit the table, the pedestal or the arm itself "
                                 f"(from q = {np.round(q0, 3).tolist()}, direct, through the viewpoint, "
                                 f"after a retreat or a re-orientation)")

    def _finish_attempt(self, m: PlannerMemory, t: float, success: bool, reason: str, poses):
        a = m.attempt
        after = self._on_table(poses)
        # Objects that left the table during the attempt other than by the drop.
        knocked = sorted(set(a.get("on_table_before", [])) - set(after) - set(a.get("removed", [])))
        if not success and reason in ("missed", "collision_on_approach") and a.get("object") in knocked:
            reason = "knocked_off"
        a.update(success=bool(success), failure_reason="" if success else reason, t_end=t,
                 on_table_after=after, knocked_off=knocked)
        m.attempts.append(a)
        self._outbox.append({"kind": "attempt", "attempt": copy.deepcopy(a), "t": t})
        m.consecutive_failures = 0 if success else m.consecutive_failures + 1
        m.attempt, m.plan, m.queued, m.held_after_lift = None, None, [], []

    def _end_round(self, m: PlannerMemory, t: float, reason: str):
        m.done_reason = reason
        self._start(m, Mode.DONE, t)
        self._outbox.append({"kind": "done", "reason": reason, "t": t})

    # ------------------------------------------------------------------ the state machine
    def _update(self, context, state):
        m = copy.copy(self.memory(context))
        try:
            self._step(context, m)
        except motion.MotionError as e:
            # A move that cannot be made ends the attempt (counted) or, between attempts, the round.
            t = context.get_time()
            poses = self._poses.Eval(context)
            self._hold_at_end(m)
            m.gripper_width = self._hand.max_aperture
            if m.attempt is not None:
                m.attempt["motion_error"] = str(e)
                self._finish_attempt(m, t, False, "motion_error", poses)
                try:
                    self._next_or_done(m, t, poses)
                except motion.MotionError as e2:
                    self._end_round(m, t, f"motion_error: {e2}")
            else:
                self._end_round(m, t, f"motion_error: {e}")
        state.get_mutable_abstract_state(self._memory_index).set_value(m)

    def _step(self, context, m: PlannerMemory):
        m.attempts = list(m.attempts)
        t = context.get_time()
        q = self._state.Eval(context)[:6]
        if m.q_hold is None:
            m.q_hold = q.copy()
        mode = m.mode
        elapsed = t - m.mode_start

        if mode == Mode.START:
            m.gripper_width = self._hand.max_aperture
            self._start(m, Mode.MOVE_TO_VIEW, t, self._move(q, self.q_view, "viewpoint"))
        elif mode == Mode.MOVE_TO_VIEW:
            if self._traj_done(m, t):
                self._hold_at_end(m)
                self._start(m, Mode.OBSERVE, t)
        elif mode == Mode.OBSERVE:
            if elapsed >= self._cfg.settle_time:
                self._start(m, Mode.DETECT, t)
        elif mode == Mode.DETECT:
            self._detect(context, m, t, q)
        elif mode in (Mode.PREGRASP, Mode.APPROACH):
            if self._traj_done(m, t):
                self._hold_at_end(m)
                if mode == Mode.PREGRASP:
                    poses = self._poses.Eval(context)
                    m.target_start = self._target_position(m, poses)
                    self._start(m, Mode.APPROACH, t, m.queued.pop(0))
                else:
                    m.gripper_width = 0.0
                    self._start(m, Mode.CLOSE, t)
        elif mode == Mode.CLOSE:
            if elapsed >= self._cfg.close_time:
                m.attempt["width_after_close"] = float(self._width.Eval(context)[0])
                poses = self._poses.Eval(context)
                m.attempt["target_moved_m"] = self._target_moved(m, poses)
                z = {name: poses[body].translation()[2] for body, name, _ in self._objects}
                m.p_GO_at_close = {n: (p, z[n]) for n, p in self._p_GO(poses).items()
                                   if np.linalg.norm(p) < 0.3}
                self._start(m, Mode.LIFT, t, m.queued.pop(0))
        elif mode == Mode.LIFT:
            if self._traj_done(m, t):
                self._hold_at_end(m)
                poses = self._poses.Eval(context)
                m.held_after_lift = self._held(poses, m.p_GO_at_close, 0.5 * self._cfg.lift_height)
                m.attempt["held_after_lift"] = list(m.held_after_lift)
                if not m.held_after_lift:
                    moved = m.attempt.get("target_moved_m") or 0.0
                    reason = "collision_on_approach" if moved > 0.02 else "missed"
                    self._finish_attempt(m, t, False, reason, poses)
                    m.gripper_width = self._hand.max_aperture
                    self._next_or_done(m, t, poses)
                else:
                    self._start(m, Mode.CARRY, t, self._move(m.q_hold, self.q_drop, "carry"))
        elif mode == Mode.CARRY:
            if self._traj_done(m, t):
                self._hold_at_end(m)
                poses = self._poses.Eval(context)
                m.attempt["held_at_drop"] = self._held(poses, m.p_GO_at_close, 0.05)
                m.gripper_width = self._hand.max_aperture
                self._start(m, Mode.RELEASE, t)
        elif mode == Mode.RELEASE:
            if elapsed >= self._cfg.open_time + 0.6:
                poses = self._poses.Eval(context)
                on_table = set(self._on_table(poses))
                dropped = [n for n in m.attempt.get("held_at_drop", []) if n not in on_table]
                m.attempt["removed"] = dropped
                if dropped:
                    self._finish_attempt(m, t, True, "", poses)
                else:
                    self._finish_attempt(m, t, False, "slipped", poses)
                self._next_or_done(m, t, poses)

    def _target_position(self, m, poses):
        name = m.attempt.get("object")
        for body, n, _ in self._objects:
            if n == name:
                return poses[body].translation().copy()
        return None

    def _target_moved(self, m, poses):
        if m.target_start is None:
            return None
        p = self._target_position(m, poses)
        return None if p is None else float(np.linalg.norm(p - m.target_start))

    def _next_or_done(self, m: PlannerMemory, t: float, poses):
        n_attempts = len(m.attempts)
        if not self._on_table(poses):
            return self._end_round(m, t, "cleared")
        if m.consecutive_failures >= self._cfg.max_consecutive_failures:
            return self._end_round(m, t, f"{m.consecutive_failures}_failures_in_a_row")
        if n_attempts >= self._cfg.max_attempts_factor * self._n_objects:
            return self._end_round(m, t, "max_attempts")
        self._start(m, Mode.MOVE_TO_VIEW, t, self._move(m.q_hold, self.q_view, "viewpoint"))

    def _detect(self, context, m: PlannerMemory, t: float, q):
        poses = self._poses.Eval(context)
        if not self._on_table(poses):
            return self._end_round(m, t, "cleared")
        t0 = time.perf_counter()
        selection = self._selection.Eval(context)
        m.observations += 1
        detection = selection.detection
        event = {"kind": "observation", "t": t, "points_W": detection.points_W,
                 "X_WC": detection.X_WC, "grasps_W": detection.grasps_W, "plan": None,
                 "reason": selection.reason, "detect_s": detection.detect_s,
                 "select_s": selection.select_s, "error": detection.error,
                 "depth": detection.depth, "refined": selection.refined, "trajectories": None,
                 "detail": selection.detail}
        self._outbox.append(event)
        plan_error = selection.reason
        for plan in selection.plans:
            try:
                trajs = self._trajectories(q, plan)
            except motion.MotionError as e:
                plan_error = f"unreachable: {e}"
                continue
            event["plan"] = plan
            event["trajectories"] = trajs
            target = self._target_of(plan, detection.grasps_W, poses)
            m.plan = plan
            m.queued = trajs[1:]
            m.attempt = {
                "round": self._round, "attempt": len(m.attempts), "object": target[0],
                "category": target[1], "X_WG": np.round(plan.X_WG, 6).tolist(),
                "width": plan.width, "score": plan.score, "group": plan.group, "t_start": t,
                "detect_s": detection.detect_s, "select_s": selection.select_s,
                "plan_s": time.perf_counter() - t0, "candidates": len(detection.grasps_W),
                "q_grasp": np.round(plan.q_grasp, 6).tolist(),
                "trajectory_s": float(sum(tr.duration for tr in trajs)),
                "on_table_before": self._on_table(poses),
                "empty_observations_before": m.consecutive_empty,
            }
            m.consecutive_empty = 0
            # Pre-shape: open only as wide as the grasp needs (the detector checked that hand).
            m.gripper_width = float(np.clip(plan.width, 0.0, self._hand.max_aperture))
            self._start(m, Mode.PREGRASP, t, trajs[0])
            return
        if detection.error:  # a detector that cannot run will not run on a second look either
            return self._end_round(m, t, f"detector_error: {detection.error}")
        reason = "no_grasp" if plan_error == "no_grasp" else "unreachable"
        detail = (selection.detail if reason == "no_grasp" or plan_error == "unreachable"
                  else f"{len(selection.plans)} reachable grasp(s), none with an executable motion; "
                       f"the last: {plan_error.removeprefix('unreachable: ')}")
        event["reason"] = f"{reason}: {detail}"
        m.empty_observations = list(m.empty_observations) + [
            {"t": t, "reason": reason, "detail": detail, "candidates": len(detection.grasps_W),
             "detect_s": detection.detect_s, "select_s": selection.select_s}]
        m.consecutive_empty += 1
        if m.consecutive_empty >= self._cfg.max_empty_observations:
            return self._end_round(m, t, reason)
        self._start(m, Mode.OBSERVE, t)  # look again: a stochastic detector samples afresh

    def _target_of(self, plan, grasps_W: Grasps, poses):
        """(name, category) of the object a grasp is meant for: the detector's label when it
        has one (the oracle), else the object whose centre is nearest the grasp."""
        names = grasps_W.info.get("object_name")
        if names is not None:
            name = str(names[plan.index])
            for _, n, c in self._objects:
                if n == name:
                    return n, c
        p = plan.X_WG[:3, 3]
        d = [np.linalg.norm(poses[b].translation() - p) for b, _, _ in self._objects]
        _, n, c = self._objects[int(np.argmin(d))]
        return n, c

    def _trajectories(self, q, plan) -> list:
        """[to pre-grasp, approach, lift] for a plan; MotionError when one cannot be made."""
        X_G_tool0 = np.linalg.inv(self._hand.X_tool0_G())
        X_pre = kin.fk(plan.q_pregrasp)
        X_grasp = plan.X_WG @ X_G_tool0
        X_lift = X_grasp.copy()
        X_lift[2, 3] += self._cfg.lift_height
        to_pre = self._move(q, plan.q_pregrasp, "pre-grasp")
        approach = motion.cartesian_line(plan.q_pregrasp, X_pre, X_grasp, what="approach")
        lift = motion.cartesian_line(approach[-1], X_grasp, X_lift, what="lift")
        if self._checker is not None:
            # A straight line can still swing the wrist into the arm or the table (a tilted
            # grasp low over the table): such a plan is not executable; the next one is tried.
            for name, path in (("approach", approach), ("lift", lift)):
                if not all(self._checker.config_ok(q) for q in path):
                    raise motion.MotionError(f"the {name} would put the arm in collision")
        slow = self._arm.approach_speed_fraction
        return [to_pre, motion.timed(approach, slow), motion.timed(lift, slow)]
