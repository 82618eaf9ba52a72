"""The pick cycle: the state machine that a task planner runs, from what a robot can sense.

Modes: MOVE_TO_VIEW -> OBSERVE -> DETECT -> PREGRASP -> APPROACH -> CLOSE -> LIFT -> CARRY
-> RELEASE -> (MOVE_TO_VIEW ...) -> DONE, with CHANGE_VIEW (a closer look or a search look, below)
between DETECT and MOVE_TO_VIEW. :func:`step` advances the cycle by one planner tick:
it takes the memory of the last tick, the time and what the robot senses now (:class:`Senses`:
the arm's joint angles, the gripper's opening, the view move and, when the arm looks, the timed
pick of the best executable grasp), and returns the new memory and the :class:`Event` s of the
tick. It is a pure function: ``systems.task_planner.TaskPlanner`` runs it in a Drake periodic
update, tests run it on hand-made senses.

What the cycle senses about grasps (:class:`Verdict`) comes from a referee in simulation (the
true body poses, ``stack.pick.judge``) or, without one, from the gripper: after the lift the
hand holds something when the fingers stopped ``holding_width`` or more apart; an attempt
succeeded when the hand still held it at the drop point; the table is never known to be clear.

A look of the camera that yields no executable grasp is not an attempt: it is recorded in
``empty_observations`` as ``no_grasp`` (none found, or none collision-free) or ``unreachable``
(none with an IK solution and a path), with the detail, and the arm looks elsewhere (the search
looks, below) or again.

**A closer look** (``CycleConfig.look_closer``): when the best executable grasp of a look from
the viewpoint reaches out of the camera's view (its plan's ``seen`` is False: the cloud is blind
there, see :mod:`stack.selection.hierarchy`), the cycle does not execute it at once: it sets
``CycleMemory.look_at`` to the grasp's position and goes to CHANGE_VIEW, where the view move
(``Senses.view_move``) now leads to a viewpoint above that position, looking down (at the
viewpoint's height, or lower where the arm cannot reach that: ``systems.pick_ik``). From there
it observes and detects again, and executes what that look finds (out of view or not: it looks
closer once). When the closer viewpoint cannot be reached, the grasp of the first look is
executed. A closer look that finds nothing executable (``CycleConfig.closer_fallback``; the
scenario's ``planner.closer_fallback``, on by default) does not end the observation: the
viewpoint's look had found an executable grasp. The arm goes back to the viewpoint and looks
again, without looking closer; that look tries the grasps out of view last
(``CycleMemory.unseen_last``) and executes the best executable grasp it finds, in view or not
(attempts record ``after_empty_closer``); when that look finds nothing either, the search
looks follow as after any empty look from the viewpoint, and the observation's reason is
``unreachable`` if the closer look or a later one saw grasps it could not execute. Without the
fallback the closer look is an empty observation, after which the arm goes back to the
viewpoint. Attempts record ``in_view``, ``looked_closer`` and, when the closer view was out of
reach, ``closer_look_error``.

**Search looks** (``CycleConfig.search_looks``): the viewpoint's image need not cover the whole
table top (:mod:`stack.pick.views`), and objects that lie beyond it are never seen from there.
When a look from the viewpoint yields no executable grasp, the cycle looks from each search
position in turn (the camera above it, looking down, as for a closer look) and executes the first
executable grasp one of them finds (attempts record ``searched``; no closer look is taken from a
search view). A search view the arm cannot reach is skipped (recorded in ``empty_observations``
as ``view_out_of_reach``, not a look). Only when the viewpoint and all its search looks found
nothing does the observation count as empty, as ``unreachable`` when one of its looks saw grasps
none of which could be executed, else ``no_grasp``; the arm then goes back to the viewpoint.
Every look without a grasp is recorded in ``empty_observations`` with its ``view``
(``viewpoint``, ``closer`` or ``search``).

The round ends when the table is clear, after ``max_empty_observations`` observations in a row
without an executable grasp (the end reason is the last one's: ``no_grasp`` or
``unreachable``), after ``max_consecutive_failures`` failed attempts in a row, after
``max_attempts`` attempts, when the detector cannot run (``detector_error: ...``) or when a
move cannot be made between attempts (``motion_error: ...``).
"""
from __future__ import annotations

import copy
import dataclasses
import enum
import time
from typing import Protocol

import numpy as np

from stack.io.shared import SharedValue
from stack.motion.ik import MotionError

#: Seconds a finished trajectory is given to settle before the next mode.
TRAJECTORY_MARGIN = 0.05
#: Seconds after the gripper opened before the drop is judged.
RELEASE_WAIT = 0.6


class Mode(enum.Enum):
    START = "start"
    MOVE_TO_VIEW = "move_to_view"
    OBSERVE = "observe"
    DETECT = "detect"
    CHANGE_VIEW = "change_view"
    PREGRASP = "pregrasp"
    APPROACH = "approach"
    CLOSE = "close"
    LIFT = "lift"
    CARRY = "carry"
    RELEASE = "release"
    DONE = "done"


@dataclasses.dataclass(frozen=True)
class Verdict:
    """What the cycle is told about grasps at a tick.

    Attributes:
      held_after_lift: the hand holds an object (asked when the lift ends).
      delivered: the attempt succeeded (asked when the gripper has opened at the drop point).
      table_clear: no object is left on the table (asked before each look and attempt end).
    """

    held_after_lift: bool = False
    delivered: bool = False
    table_clear: bool = False


@dataclasses.dataclass(frozen=True)
class CycleConfig:
    """The cycle's numbers (``systems.scenario.PlannerConfig`` and the hand make one)."""

    settle_time: float = 0.3
    close_time: float = 0.8
    open_time: float = 0.4
    max_consecutive_failures: int = 3
    max_empty_observations: int = 3
    max_attempts: float = float("inf")
    max_aperture: float = 0.085
    holding_width: float = 0.002
    round_index: int = 0
    look_closer: bool = False
    #: a closer look that finds nothing: look again from the viewpoint (module docstring)
    closer_fallback: bool = False
    #: camera positions (x, y in W) of the search looks, in the order taken (module docstring)
    search_looks: tuple = ()


@dataclasses.dataclass(frozen=True)
class Look(SharedValue):
    """One look of the camera: what was seen and what the cycle chose (shared, never copied).

    Attributes:
      t: time of the look, s.
      pick: the ``stack.motion.moves.TimedPick`` of the look (detection, selection, IK, timing).
      executed: whether it started an attempt.
      reason: when not executed: "no_grasp: ..." or "unreachable: ...".
      view: where the camera looked from: "viewpoint", "closer" (a closer look) or "search".
    """

    t: float
    pick: object
    executed: bool
    reason: str = ""
    view: str = "viewpoint"


@dataclasses.dataclass(frozen=True)
class Event(SharedValue):
    """Something the cycle did at a tick, for the referee, the detector and the logger.

    ``kind``: "look", "look_closer" and "look_search" (``at``: where the camera goes next;
    ``index``: the search position's), "look_again" (back to the viewpoint after a closer look
    found nothing), "attempt_started", "pregrasp_reached", "closed",
    "lift_done", "carry_done", "released", "attempt_ended" or "round_ended". ``attempt``: the attempt's
    index (-1 for none); ``data``: the kind's details (the plan and the grasp's label for
    "attempt_started"; ``success``, ``sensed`` reason and ``motion_error`` for
    "attempt_ended"; ``reason`` for "round_ended").
    """

    kind: str
    t: float
    attempt: int = -1
    data: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class CycleMemory(SharedValue):
    """The cycle's state. :func:`step` never modifies a memory (it makes a new one, copying
    what it changes), so Drake's copies of the state share it (:class:`SharedValue`) instead of
    deep-copying the round's attempts at every simulation step."""

    mode: Mode = Mode.START
    mode_start: float = 0.0
    traj: object = None  # stack.motion.timing.JointTrajectory being followed, or None
    traj_start: float = 0.0
    q_hold: np.ndarray = None
    gripper_width: float = 0.085
    # the attempt in progress
    attempt: dict | None = None
    pick: object = None  # the last attempt's stack.motion.moves.TimedPick (its moves, timed)
    holding_at_drop: bool = False
    # the round
    attempts: list = dataclasses.field(default_factory=list)
    consecutive_failures: int = 0
    done_reason: str = ""
    observations: int = 0
    empty_observations: list = dataclasses.field(default_factory=list)
    consecutive_empty: int = 0
    last_look: Look | None = None
    # a closer look (module docstring): the position (W, m) the next view move looks down at
    # (None: the viewpoint), whether the arm is at such a view, and the pick held meanwhile
    look_at: np.ndarray | None = None
    closer: bool = False
    pending: tuple | None = None
    # whether the closer look of this observation found nothing (the viewpoint's look again,
    # with ``closer_fallback``: no closer look from it)
    closer_empty: bool = False
    # search looks (module docstring): whether this observation has gone on to its search
    # views (the arm at one, moving to one, or skipping one out of reach), the index of the
    # next search position, and the observation's reason so far ("unreachable" wins)
    searching: bool = False
    search_next: int = 0
    search_reason: str = ""

    @property
    def view(self) -> str:
        """Where the camera looks from now: "search" (a search view), "closer" (a closer look)
        or "viewpoint"."""
        return "search" if self.searching else "closer" if self.closer else "viewpoint"

    @property
    def unseen_last(self) -> bool:
        """Whether this look tries the grasps out of the camera's view last (the selector's
        ``demote_unseen``): a closer look, or the viewpoint's look after a closer look found
        nothing (a look from the viewpoint otherwise keeps them in their groups, to look closer)."""
        return self.closer or self.closer_empty

    def desired_q(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The arm's desired joint positions and velocities at time t."""
        if self.traj is not None:
            return self.traj.state_at(t - self.traj_start)
        return self.q_hold, np.zeros(6)


class Senses(Protocol):
    """What the cycle reads at a tick (each called only when needed: a look is expensive)."""

    def arm_q(self) -> np.ndarray:
        """(6,) measured joint angles, rad."""

    def gripper_width(self) -> float:
        """Measured opening, m."""

    def verdict(self) -> Verdict | None:
        """The referee's verdict now, or None without a referee."""

    def view_move(self):
        """The timed move (``stack.motion.moves.TimedMove``) from the measured arm state to the
        viewpoint, or, when the memory's ``look_at`` is set, to the viewpoint above it."""

    def look(self):
        """The ``stack.motion.moves.TimedPick`` of what the camera sees now."""


def step(memory: CycleMemory, t: float, senses: Senses, cfg: CycleConfig) -> tuple[CycleMemory, list[Event]]:
    """One tick of the cycle (module docstring): the new memory and the tick's events.
    ``memory`` is not modified."""
    m = copy.copy(memory)
    m.attempts = list(m.attempts)
    if m.attempt is not None:
        m.attempt = dict(m.attempt)
    events: list[Event] = []
    try:
        _step(m, t, senses, cfg, events)
    except MotionError as e:
        # A move that cannot be made ends the attempt (counted) or, between attempts, the round.
        _hold_at_end(m)
        m.gripper_width = cfg.max_aperture
        in_attempt = m.attempt is not None
        at_lift_end = m.mode == Mode.LIFT  # the carry could not be made: the arm is at the lift's end
        if in_attempt:
            m.attempt["motion_error"] = str(e)
            _finish_attempt(m, t, False, "motion_error", events)
        if in_attempt and at_lift_end:
            try:
                _next_or_done(m, t, senses, cfg, events, "back_to_view")
            except MotionError as e2:
                _end_round(m, t, f"motion_error: {e2}", events)
        elif m.mode != Mode.DONE:  # between attempts, or somewhere no prepared move leads back from
            _end_round(m, t, f"motion_error: {e}", events)
    return m, events


def _start(m: CycleMemory, mode: Mode, t: float, traj=None) -> None:
    m.mode, m.mode_start = mode, t
    if traj is not None:
        m.traj, m.traj_start = traj, t


def _hold_at_end(m: CycleMemory) -> None:
    if m.traj is not None:
        m.q_hold = m.traj.value(m.traj.duration)
        m.traj = None


def _traj_done(m: CycleMemory, t: float) -> bool:
    return m.traj is None or t - m.traj_start >= m.traj.duration + TRAJECTORY_MARGIN


def _trajectory(move):
    """The trajectory of a timed move; MotionError with its reason when it has none."""
    if move.trajectory is None:
        raise MotionError(move.error)
    return move.trajectory


def _held_after_lift(senses: Senses, cfg: CycleConfig) -> bool:
    v = senses.verdict()
    return v.held_after_lift if v is not None else senses.gripper_width() >= cfg.holding_width


def _table_clear(senses: Senses) -> bool:
    v = senses.verdict()
    return v is not None and v.table_clear


def _finish_attempt(m: CycleMemory, t: float, success: bool, reason: str, events: list[Event]) -> None:
    a = m.attempt
    a.update(success=bool(success), failure_reason="" if success else reason, t_end=t)
    m.attempts.append(a)
    events.append(Event("attempt_ended", t, a["attempt"], {"success": bool(success), "sensed": reason,
                                                          "motion_error": a.get("motion_error", "")}))
    m.consecutive_failures = 0 if success else m.consecutive_failures + 1
    m.attempt, m.holding_at_drop = None, False  # m.pick stays: its moves lead back to the view


def _end_round(m: CycleMemory, t: float, reason: str, events: list[Event]) -> None:
    m.done_reason = reason
    _start(m, Mode.DONE, t)
    events.append(Event("round_ended", t, -1, {"reason": reason}))


def _next_or_done(m: CycleMemory, t: float, senses: Senses, cfg: CycleConfig, events: list[Event],
                  return_move: str) -> None:
    if _table_clear(senses):
        return _end_round(m, t, "cleared", events)
    if m.consecutive_failures >= cfg.max_consecutive_failures:
        return _end_round(m, t, f"{m.consecutive_failures}_failures_in_a_row", events)
    if len(m.attempts) >= cfg.max_attempts:
        return _end_round(m, t, "max_attempts", events)
    _start(m, Mode.MOVE_TO_VIEW, t, _trajectory(m.pick.moves[return_move]))


def _step(m: CycleMemory, t: float, senses: Senses, cfg: CycleConfig, events: list[Event]) -> None:
    if m.q_hold is None:
        m.q_hold = np.asarray(senses.arm_q(), float).copy()
    mode = m.mode
    elapsed = t - m.mode_start
    i = -1 if m.attempt is None else m.attempt["attempt"]

    if mode == Mode.START:
        m.gripper_width = cfg.max_aperture
        _start(m, Mode.MOVE_TO_VIEW, t, _trajectory(senses.view_move()))
    elif mode == Mode.MOVE_TO_VIEW:
        if _traj_done(m, t):
            _hold_at_end(m)
            _start(m, Mode.OBSERVE, t)
    elif mode == Mode.OBSERVE:
        if elapsed >= cfg.settle_time:
            _start(m, Mode.DETECT, t)
    elif mode == Mode.DETECT:
        _detect(m, t, senses, cfg, events)
    elif mode == Mode.CHANGE_VIEW:
        _change_view(m, t, senses, cfg, events)
    elif mode in (Mode.PREGRASP, Mode.APPROACH):
        if _traj_done(m, t):
            _hold_at_end(m)
            if mode == Mode.PREGRASP:
                events.append(Event("pregrasp_reached", t, i))
                _start(m, Mode.APPROACH, t, _trajectory(m.pick.moves["approach"]))
            else:
                m.gripper_width = 0.0
                _start(m, Mode.CLOSE, t)
    elif mode == Mode.CLOSE:
        if elapsed >= cfg.close_time:
            m.attempt["width_after_close"] = float(senses.gripper_width())
            events.append(Event("closed", t, i))
            _start(m, Mode.LIFT, t, _trajectory(m.pick.moves["lift"]))
    elif mode == Mode.LIFT:
        if _traj_done(m, t):
            _hold_at_end(m)
            events.append(Event("lift_done", t, i))
            if not _held_after_lift(senses, cfg):
                _finish_attempt(m, t, False, "missed", events)
                m.gripper_width = cfg.max_aperture
                _next_or_done(m, t, senses, cfg, events, "back_to_view")
            else:
                _start(m, Mode.CARRY, t, _trajectory(m.pick.moves["carry"]))
    elif mode == Mode.CARRY:
        if _traj_done(m, t):
            _hold_at_end(m)
            events.append(Event("carry_done", t, i))
            m.holding_at_drop = senses.gripper_width() >= cfg.holding_width
            m.gripper_width = cfg.max_aperture
            _start(m, Mode.RELEASE, t)
    elif mode == Mode.RELEASE:
        if elapsed >= cfg.open_time + RELEASE_WAIT:
            events.append(Event("released", t, i))
            v = senses.verdict()
            delivered = v.delivered if v is not None else m.holding_at_drop
            _finish_attempt(m, t, delivered, "" if delivered else "slipped", events)
            _next_or_done(m, t, senses, cfg, events, "return_to_view")


def _detect(m: CycleMemory, t: float, senses: Senses, cfg: CycleConfig, events: list[Event]) -> None:
    if _table_clear(senses):
        return _end_round(m, t, "cleared", events)
    t0 = time.perf_counter()
    view = m.view
    pick = senses.look()
    m.observations += 1
    events.append(Event("look", t))
    choice = pick.choice
    selection = choice.selection
    detection = selection.detection
    # The moves to the grasp and away from it must be timed for the plan to be executed; the
    # carry and the returns keep their errors until the cycle reaches them.
    untimed = None if choice.paths is None else next(
        (mv for k in ("to_pregrasp", "approach", "lift") if (mv := pick.moves[k]).trajectory is None), None)
    if choice.paths is None:
        plan_error = choice.reason
    else:
        plan_error = f"unreachable: {untimed.error}" if untimed else ""
    if choice.paths is not None and untimed is None:
        plan = choice.paths.plan
        if cfg.look_closer and not plan.seen and not m.closer and not m.closer_empty:
            m.look_at = np.asarray(plan.X_WG, float)[:3, 3].copy()
            m.pending = (pick, time.perf_counter() - t0)
            m.last_look = Look(t, pick, False, "out_of_view: looking closer", view)
            events.append(Event("look_closer", t, -1, {"at": m.look_at.copy()}))
            return _start(m, Mode.CHANGE_VIEW, t)
        return _begin_attempt(m, t, pick, time.perf_counter() - t0, cfg, events)
    if detection.error:  # a detector that cannot run will not run on a second look either
        m.last_look = Look(t, pick, False, plan_error, view)
        return _end_round(m, t, f"detector_error: {detection.error}", events)
    reason = "no_grasp" if plan_error == "no_grasp" else "unreachable"
    detail = (selection.detail if reason == "no_grasp" or plan_error == "unreachable"
              else f"{len(selection.plans)} reachable grasp(s), none with an executable motion; "
                   f"the last: {plan_error.removeprefix('unreachable: ')}")
    m.last_look = Look(t, pick, False, f"{reason}: {detail}", view)
    _record_empty(m, t, reason, detail, view, candidates=len(detection.grasps_W),
                  detect_s=detection.detect_s, select_s=selection.select_s)
    if m.searching or not m.closer:  # the viewpoint's look or one of its search looks
        m.search_reason = "unreachable" if "unreachable" in (reason, m.search_reason) else reason
        if m.search_next < len(cfg.search_looks):
            return _search_next(m, t, cfg, events)
        reason = m.search_reason
    elif cfg.closer_fallback:  # a closer look found nothing: the viewpoint's look again, no closer look
        # (the observation goes on: its reason so far is the closer look's, "unreachable" wins)
        m.look_at, m.closer_empty, m.search_reason = None, True, reason
        events.append(Event("look_again", t, -1, {"after": "closer"}))
        return _start(m, Mode.CHANGE_VIEW, t)
    _observation_empty(m, t, reason, cfg, events)


def _record_empty(m: CycleMemory, t: float, reason: str, detail: str, view: str, **counts) -> None:
    m.empty_observations = list(m.empty_observations) + [
        {"t": t, "reason": reason, "detail": detail, "view": view,
         **{"candidates": 0, "detect_s": 0.0, "select_s": 0.0, **counts}}]


def _search_next(m: CycleMemory, t: float, cfg: CycleConfig, events: list[Event]) -> None:
    """To the next search view (CHANGE_VIEW plans the move to it on the next tick)."""
    xy = cfg.search_looks[m.search_next]
    m.search_next += 1
    m.searching, m.closer_empty = True, False   # a search view demotes grasps out of view itself
    m.look_at = np.array([float(xy[0]), float(xy[1]), 0.0])
    events.append(Event("look_search", t, -1, {"at": m.look_at.copy(), "index": m.search_next - 1}))
    _start(m, Mode.CHANGE_VIEW, t)


def _observation_empty(m: CycleMemory, t: float, reason: str, cfg: CycleConfig, events: list[Event]) -> None:
    """An observation (the viewpoint's look, its search looks or a closer look) found nothing."""
    m.searching, m.search_next, m.search_reason, m.closer_empty = False, 0, "", False
    m.consecutive_empty += 1
    if m.consecutive_empty >= cfg.max_empty_observations:
        return _end_round(m, t, reason, events)
    if m.closer:  # nothing from up close or from a search view: back to the viewpoint to look again
        m.look_at = None
        return _start(m, Mode.CHANGE_VIEW, t)
    _start(m, Mode.OBSERVE, t)  # look again (a detector that samples may find another grasp)


def _begin_attempt(m: CycleMemory, t: float, pick, plan_s: float, cfg: CycleConfig,
                   events: list[Event], closer_error: str = "") -> None:
    """Starts the attempt at the plan of ``pick`` (its first three moves timed)."""
    selection = pick.choice.selection
    detection = selection.detection
    plan = pick.choice.paths.plan
    view = m.view
    trajs = [pick.moves[k].trajectory for k in ("to_pregrasp", "approach", "lift")]
    labels = detection.grasps_W.info.get("object_name")
    m.pick = pick
    m.attempt = {
        "round": cfg.round_index, "attempt": len(m.attempts),
        "X_WG": np.round(plan.X_WG, 6).tolist(), "width": plan.width, "score": plan.score,
        "group": plan.group, "t_start": t, "detect_s": detection.detect_s,
        "select_s": selection.select_s, "plan_s": plan_s,
        "candidates": len(detection.grasps_W), "q_grasp": np.round(plan.q_grasp, 6).tolist(),
        "trajectory_s": float(sum(tr.duration for tr in trajs)),
        "empty_observations_before": m.consecutive_empty,
        "in_view": bool(getattr(plan, "seen", True)), "looked_closer": m.closer and not m.searching,
        "searched": m.searching, "after_empty_closer": m.closer_empty,
    }
    if closer_error:
        m.attempt["closer_look_error"] = closer_error
    m.consecutive_empty = 0
    m.look_at, m.closer, m.pending = None, False, None   # every attempt returns to the viewpoint
    m.searching, m.search_next, m.search_reason, m.closer_empty = False, 0, "", False
    m.last_look = Look(t, pick, True, view=view)
    events.append(Event("attempt_started", t, m.attempt["attempt"], {
        "X_WG": plan.X_WG, "label": None if labels is None else str(labels[plan.index])}))
    # Pre-shape: open only as wide as the grasp needs (the detector checked that hand).
    m.gripper_width = float(np.clip(plan.width, 0.0, cfg.max_aperture))
    _start(m, Mode.PREGRASP, t, trajs[0])


def _change_view(m: CycleMemory, t: float, senses: Senses, cfg: CycleConfig, events: list[Event]) -> None:
    """CHANGE_VIEW: the view move planned for the memory's ``look_at`` (set on the last tick),
    to the viewpoint above it or back to the viewpoint. A closer view that cannot be reached
    executes the grasp the cycle held for it instead (the arm has not moved); a search view
    that cannot be reached is skipped."""
    move = senses.view_move()
    if move.trajectory is None and m.pending is not None:
        pick, plan_s = m.pending
        m.look_at, m.pending = None, None
        return _begin_attempt(m, t, pick, plan_s, cfg, events, closer_error=move.error)
    if move.trajectory is None and m.searching and m.look_at is not None:
        _record_empty(m, t, "view_out_of_reach", move.error, "search")
        if m.search_next < len(cfg.search_looks):
            return _search_next(m, t, cfg, events)
        # none left; the arm is where the last look was taken (m.closer says whether that was
        # the viewpoint), and the observation found nothing
        m.look_at = None
        return _observation_empty(m, t, m.search_reason, cfg, events)
    m.closer, m.pending = m.look_at is not None, None
    _start(m, Mode.MOVE_TO_VIEW, t, _trajectory(move))
