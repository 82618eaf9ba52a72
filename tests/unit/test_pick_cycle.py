"""stack.pick.cycle: the pick cycle stepped on hand-made senses, without a simulator."""
from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from stack.detection.interface import Detection
from stack.geometry.grasp import Grasps, make_pose
from stack.motion import moves
from stack.motion.timing import time_path
from stack.pick.cycle import CycleConfig, CycleMemory, Mode, Verdict, step
from stack.selection.ranking import GraspPlan
from stack.selection.selector import Selection

PERIOD = 0.02
CFG = CycleConfig(max_attempts=4, round_index=3)
Q0 = np.zeros(6)
Q_VIEW = np.full(6, 0.2)


def _move(what, q0, q1, error=""):
    if error:
        return moves.TimedMove(what, None, error)
    return moves.TimedMove(what, time_path(np.array([q0, q1]), 3.0, 8.0))


def _pick(carry_error="", n_grasps=1, **move_errors) -> moves.TimedPick:
    grasps = Grasps(make_pose([0, 0, -1], [0, 1, 0], [0.5, 0.0, 0.05])[None].repeat(n_grasps, 0),
                    [0.04] * n_grasps, [0.9] * n_grasps)
    detection = Detection(grasps_W=grasps, points_W=np.zeros((5, 3)), X_WC=np.eye(4), visible_objects=[],
                          detect_s=0.01)
    if n_grasps == 0:
        selection = Selection([], "no_grasp", detection, 0.002, detail="the detector returned no grasp")
        return moves.TimedPick(moves.PickChoice(selection, None, "no_grasp"), {})
    plan = GraspPlan(X_WG=grasps.poses[0], width=0.04, score=0.9, index=0, q_pregrasp=np.full(6, 0.3),
                     q_grasp=np.full(6, 0.35), rank_key=1.0, group="cluster_centers")
    selection = Selection([plan], "", detection, 0.002)
    q_lift = np.full(6, 0.32)
    timed = {"to_pregrasp": _move("to_pregrasp", Q_VIEW, plan.q_pregrasp),
             "approach": _move("approach", plan.q_pregrasp, plan.q_grasp),
             "lift": _move("lift", plan.q_grasp, q_lift),
             "carry": _move("carry", q_lift, np.full(6, -0.5), carry_error),
             "back_to_view": _move("back_to_view", q_lift, Q_VIEW),
             "return_to_view": _move("return_to_view", np.full(6, -0.5), Q_VIEW)}
    for k, error in move_errors.items():
        timed[k] = moves.TimedMove(k, None, error)
    paths = moves.PickPaths(plan, *[moves.JointPath(k, np.zeros((2, 6))) for k in moves.PickPaths.MOVES])
    return moves.TimedPick(moves.PickChoice(selection, paths), timed)


@dataclasses.dataclass
class FakeSenses:
    """Senses a test sets: the gripper opening, a verdict (None: no referee), the next look."""

    width: float = 0.0
    verdict_now: Verdict | None = dataclasses.field(default_factory=Verdict)
    next_look: moves.TimedPick = dataclasses.field(default_factory=_pick)
    looks: int = 0

    def arm_q(self):
        return Q0

    def gripper_width(self):
        return self.width

    def verdict(self):
        return self.verdict_now

    def view_move(self):
        return _move("view", Q0, Q_VIEW)

    def look(self):
        self.looks += 1
        return self.next_look


def run(senses, memory=None, *, until, t0=0.0, max_ticks=5000, cfg=CFG):
    """Steps every PERIOD until ``until(memory, events)``; returns (memory, time, every event)."""
    m = memory or CycleMemory(q_hold=Q0.copy())
    t, seen = t0, []
    for _ in range(max_ticks):
        m, events = step(m, t, senses, cfg)
        seen += events
        if until(m, events):
            return m, t, seen
        t = round(t + PERIOD, 10)
    raise AssertionError(f"never reached; mode {m.mode}, events {[e.kind for e in seen]}")


def ended(m, events):
    return any(e.kind == "attempt_ended" for e in events)


def test_a_successful_pick_runs_every_mode_in_order_and_reports_each_step():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=True, delivered=True))
    modes = []

    def until(m, events):
        if not modes or modes[-1] != m.mode:
            modes.append(m.mode)
        return ended(m, events)

    m, t, seen = run(senses, until=until)
    assert modes == [Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.PREGRASP, Mode.APPROACH, Mode.CLOSE,
                     Mode.LIFT, Mode.CARRY, Mode.RELEASE, Mode.MOVE_TO_VIEW]
    kinds = [e.kind for e in seen]
    assert kinds == ["look", "attempt_started", "pregrasp_reached", "closed", "lift_done", "carry_done",
                     "released", "attempt_ended"]
    a = m.attempts[0]
    assert a["success"] and a["failure_reason"] == "" and a["round"] == 3 and a["attempt"] == 0
    assert a["group"] == "cluster_centers" and a["candidates"] == 1 and a["t_end"] == t
    assert seen[1].data["label"] is None and np.allclose(seen[1].data["X_WG"], a["X_WG"])
    assert m.gripper_width == CFG.max_aperture and m.consecutive_failures == 0
    # the memory it was given is untouched
    m2, _ = step(m, t + PERIOD, senses, CFG)
    assert len(m.attempts) == 1 and m2 is not m


def test_the_gripper_is_preshaped_closed_and_opened():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=True, delivered=True))
    widths = {}

    def until(m, events):
        widths.setdefault(m.mode, m.gripper_width)
        return ended(m, events)

    run(senses, until=until)
    assert widths[Mode.PREGRASP] == pytest.approx(0.04)      # open only as wide as the grasp needs
    assert widths[Mode.CLOSE] == 0.0 and widths[Mode.RELEASE] == CFG.max_aperture


def test_an_empty_hand_after_the_lift_is_a_miss_and_the_arm_looks_again():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=False))
    m, t, seen = run(senses, until=ended)
    assert m.attempts[0]["failure_reason"] == "missed" and not m.attempts[0]["success"]
    assert m.mode == Mode.MOVE_TO_VIEW and m.traj is senses.next_look.moves["back_to_view"].trajectory
    assert "carry_done" not in [e.kind for e in seen] and m.consecutive_failures == 1


def test_without_a_referee_the_gripper_opening_decides():
    held = FakeSenses(width=0.03, verdict_now=None)
    m, _, _ = run(held, until=ended)
    assert m.attempts[0]["success"] and m.attempts[0]["width_after_close"] == 0.03
    empty = FakeSenses(width=0.0, verdict_now=None)
    m, _, _ = run(empty, until=ended)
    assert m.attempts[0]["failure_reason"] == "missed"


def test_failures_in_a_row_end_the_round():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=False))
    m, _, seen = run(senses, until=lambda m, e: m.mode == Mode.DONE)
    assert len(m.attempts) == CFG.max_consecutive_failures == 3
    assert m.done_reason == "3_failures_in_a_row" and seen[-1].kind == "round_ended"


def test_a_clear_table_ends_the_round_before_the_camera_looks():
    senses = FakeSenses(verdict_now=Verdict(table_clear=True))
    m, _, seen = run(senses, until=lambda m, e: m.mode == Mode.DONE)
    assert m.done_reason == "cleared" and senses.looks == 0 and m.attempts == []


def test_looks_without_a_grasp_are_recorded_and_end_the_round():
    senses = FakeSenses(next_look=_pick(n_grasps=0))
    m, _, seen = run(senses, until=lambda m, e: m.mode == Mode.DONE)
    assert m.done_reason == "no_grasp" and m.attempts == []
    assert senses.looks == CFG.max_empty_observations == len(m.empty_observations)
    assert m.empty_observations[0]["detail"] == "the detector returned no grasp"
    assert m.last_look is not None and not m.last_look.executed
    assert m.last_look.reason == "no_grasp: the detector returned no grasp"


def test_a_carry_that_cannot_be_made_ends_the_attempt_as_a_motion_error():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=True),
                        next_look=_pick(carry_error="the carry move would hit"))
    m, _, seen = run(senses, until=ended)
    a = m.attempts[0]
    assert a["failure_reason"] == "motion_error" and a["motion_error"] == "the carry move would hit"
    assert m.mode == Mode.MOVE_TO_VIEW and m.gripper_width == CFG.max_aperture
    assert seen[-1].data["sensed"] == "motion_error"


def test_an_unreachable_viewpoint_ends_the_round_at_once():
    class NoView(FakeSenses):
        def view_move(self):
            return _move("view", Q0, Q_VIEW, error="no IK solution for the viewpoint")

    m, _ = step(CycleMemory(q_hold=Q0.copy()), 0.0, NoView(), CFG)
    assert m.mode == Mode.DONE and m.done_reason == "motion_error: no IK solution for the viewpoint"


def test_the_desired_arm_state_follows_the_trajectory_then_holds_its_end():
    senses = FakeSenses()
    m, _ = step(CycleMemory(q_hold=Q0.copy()), 0.0, senses, CFG)
    q, v = m.desired_q(0.0)
    np.testing.assert_allclose(q, Q0)
    q, v = m.desired_q(m.traj.duration + 1.0)
    np.testing.assert_allclose(q, Q_VIEW)
    np.testing.assert_allclose(v, 0.0)


def done(m, events):
    return m.mode == Mode.DONE


def test_max_attempts_end_the_round():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=True, delivered=True))
    m, _, _ = run(senses, until=done)
    assert m.done_reason == "max_attempts" and len(m.attempts) == CFG.max_attempts == 4
    assert all(a["success"] for a in m.attempts)


def test_a_detector_error_ends_the_round_at_the_first_look():
    detection = Detection(grasps_W=Grasps.empty("W"), points_W=np.zeros((0, 3)), X_WC=np.eye(4),
                          visible_objects=[], detect_s=0.01, error="DetectorError: a bad cloud")
    selection = Selection([], "detector_error", detection, 0.0, detail="DetectorError: a bad cloud")
    senses = FakeSenses(next_look=moves.TimedPick(moves.PickChoice(selection, None, "detector_error"), {}))
    m, _, seen = run(senses, until=done)
    assert m.done_reason == "detector_error: DetectorError: a bad cloud" and senses.looks == 1
    assert [e.kind for e in seen] == ["look", "round_ended"] and m.last_look.reason == "detector_error"


def test_a_return_that_cannot_be_made_ends_the_round_after_the_attempt():
    miss = FakeSenses(verdict_now=Verdict(held_after_lift=False), next_look=_pick(back_to_view="no way back"))
    m, _, _ = run(miss, until=done)
    assert [a["failure_reason"] for a in m.attempts] == ["missed"]
    assert m.done_reason == "motion_error: no way back"
    drop = FakeSenses(verdict_now=Verdict(held_after_lift=True, delivered=True),
                      next_look=_pick(return_to_view="no way back"))
    m, _, _ = run(drop, until=done)
    assert [a["success"] for a in m.attempts] == [True] and m.done_reason == "motion_error: no way back"


def test_a_carry_and_a_return_that_cannot_be_made():
    senses = FakeSenses(verdict_now=Verdict(held_after_lift=True),
                        next_look=_pick(carry_error="no carry", back_to_view="no way back"))
    m, _, seen = run(senses, until=done)
    assert [(a["failure_reason"], a["motion_error"]) for a in m.attempts] == [("motion_error", "no carry")]
    assert m.done_reason == "motion_error: no way back"
    assert [e.kind for e in seen][-3:] == ["lift_done", "attempt_ended", "round_ended"]


def test_a_grasp_whose_approach_cannot_be_timed_is_an_unreachable_look():
    senses = FakeSenses(next_look=_pick(approach="the approach move could not be timed: toppra"))
    m, _ = step(CycleMemory(q_hold=Q0.copy(), mode=Mode.DETECT), 1.0, senses, CFG)
    assert m.attempts == [] and m.attempt is None and m.mode == Mode.OBSERVE
    e = m.empty_observations[0]
    assert e["reason"] == "unreachable" and "could not be timed" in e["detail"], e


def test_a_step_never_modifies_the_memory_it_was_given():
    # CycleMemory is shared, not copied, when Drake copies the state (SharedValue): that is
    # exact only while no step changes a memory in place. Walk a pick, a miss and a look
    # without a grasp and compare each memory before and after the step that read it.
    senses = FakeSenses(width=0.03)
    m = CycleMemory(q_hold=Q0.copy())
    assert copy.deepcopy(m) is m
    t = 0.0
    for k in range(1500):
        if k == 700:
            senses.verdict_now = Verdict(held_after_lift=False)
        before = pickle.dumps(m)
        new, _ = step(m, t, senses, CFG)
        assert pickle.dumps(m) == before, f"step changed its input memory at t = {t}"
        m, t = new, round(t + PERIOD, 10)
        if m.mode == Mode.DONE:
            break
    assert len(m.attempts) >= 2


# A closer look: the best grasp of a look reaches out of the camera's view.
Q_CLOSE = np.full(6, 0.25)
LOOK_CLOSER = dataclasses.replace(CFG, look_closer=True)


def _pick_in(group: str, **kw) -> moves.TimedPick:
    """A pick whose plan came from ``group``, out of the camera's view when that is "out_of_view"."""
    pick = _pick(**kw)
    if pick.choice.paths is not None:
        pick.choice.paths.plan.group = group
        pick.choice.paths.plan.seen = group != "out_of_view"
    return pick


@dataclasses.dataclass
class CloserSenses(FakeSenses):
    """FakeSenses whose view move leads above the memory's ``look_at`` when it is set."""

    memory: CycleMemory | None = None
    closer_error: str = ""
    later_looks: list = dataclasses.field(default_factory=list)

    def view_move(self):
        if self.memory is not None and self.memory.look_at is not None:
            return _move("view", Q_VIEW, Q_CLOSE, self.closer_error)
        return _move("view", Q0, Q_VIEW)

    def look(self):
        pick = self.next_look
        if self.later_looks:
            self.next_look = self.later_looks.pop(0)
        self.looks += 1
        return pick


def run_closer(senses, cfg, *, until):
    """:func:`run`, the senses shown each tick's memory (its ``look_at``); returns (memory, every
    event, the modes in order)."""
    modes = []

    def watch(m, events):
        senses.memory = m
        if not modes or modes[-1] != m.mode:
            modes.append(m.mode)
        return until(m, events)

    m, _, seen = run(senses, until=watch, cfg=cfg)
    return m, seen, modes


def started(m, events):
    return any(e.kind == "attempt_started" for e in events)


def test_a_grasp_out_of_view_is_looked_at_from_above_first():
    senses = CloserSenses(next_look=_pick_in("out_of_view"), later_looks=[_pick_in("cluster_centers")])
    m, seen, modes = run_closer(senses, LOOK_CLOSER, until=started)
    assert modes == [Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW,
                     Mode.OBSERVE, Mode.DETECT, Mode.PREGRASP]
    assert [e.kind for e in seen] == ["look", "look_closer", "look", "attempt_started"]
    np.testing.assert_allclose(seen[1].data["at"], [0.5, 0.0, 0.05])       # the grasp's position
    assert senses.looks == 2 and m.attempt["group"] == "cluster_centers" and m.attempt["looked_closer"]
    assert m.last_look.view == "closer"
    # the attempt returns to the viewpoint: the next view move is the plain one again
    assert m.look_at is None and not m.closer and m.pending is None
    # the arm went to the closer view (Q_CLOSE) before the second look
    assert np.allclose(m.q_hold, Q_CLOSE)


def test_a_closer_look_is_taken_once_and_its_grasp_executed_even_out_of_view():
    senses = CloserSenses(next_look=_pick_in("out_of_view"), later_looks=[_pick_in("out_of_view")])
    m, seen, _ = run_closer(senses, LOOK_CLOSER, until=started)
    assert senses.looks == 2 and m.attempt["group"] == "out_of_view" and m.attempt["looked_closer"]
    assert [e.kind for e in seen].count("look_closer") == 1


def test_a_closer_view_out_of_reach_executes_the_first_looks_grasp():
    senses = CloserSenses(next_look=_pick_in("out_of_view"), closer_error="no IK for the closer viewpoint")
    m, seen, modes = run_closer(senses, LOOK_CLOSER, until=started)
    assert senses.looks == 1 and modes[-2:] == [Mode.CHANGE_VIEW, Mode.PREGRASP]
    assert not m.attempt["looked_closer"]
    assert m.attempt["closer_look_error"] == "no IK for the closer viewpoint"
    assert m.look_at is None and m.pending is None


def test_a_closer_look_that_finds_nothing_goes_back_to_the_viewpoint():
    senses = CloserSenses(next_look=_pick_in("out_of_view"),
                          later_looks=[_pick(n_grasps=0), _pick_in("score_above")])
    m, seen, modes = run_closer(senses, LOOK_CLOSER, until=started)
    assert modes == [Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW,
                     Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW, Mode.OBSERVE,
                     Mode.DETECT, Mode.PREGRASP]
    assert m.empty_observations[0]["reason"] == "no_grasp" and senses.looks == 3
    assert not m.attempt["looked_closer"] and m.attempt["group"] == "score_above"


FALLBACK = dataclasses.replace(LOOK_CLOSER, closer_fallback=True, max_empty_observations=1)


def test_a_closer_look_that_finds_nothing_ends_a_one_look_round_without_the_fallback():
    senses = CloserSenses(next_look=_pick_in("out_of_view"), later_looks=[_pick(n_grasps=0)])
    cfg = dataclasses.replace(FALLBACK, closer_fallback=False)
    m, seen, _ = run_closer(senses, cfg, until=lambda m, ev: m.mode == Mode.DONE)
    assert m.done_reason == "no_grasp" and senses.looks == 2 and not m.attempts


def test_with_the_fallback_the_viewpoint_looks_again_and_executes_its_grasp_out_of_view():
    """The closer look found nothing, which does not end the observation (the viewpoint's look had
    an executable grasp): back to the viewpoint, a look that tries grasps out of view last and
    takes no closer look, and its best grasp executed though out of view."""
    unseen_last = []
    senses = CloserSenses(next_look=_pick_in("out_of_view"),
                          later_looks=[_pick(n_grasps=0), _pick_in("out_of_view")])
    m, seen, modes = run_closer(senses, FALLBACK, until=lambda m, ev: unseen_last.append(
        (m.mode, m.view, m.unseen_last)) or started(m, ev))
    assert modes == [Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW,
                     Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW, Mode.OBSERVE,
                     Mode.DETECT, Mode.PREGRASP]
    assert [e.kind for e in seen] == ["look", "look_closer", "look", "look_again", "look", "attempt_started"]
    assert senses.looks == 3 and m.done_reason == ""
    assert [e["view"] for e in m.empty_observations] == ["closer"]   # recorded, not counted
    assert m.consecutive_empty == 0 and m.attempt["empty_observations_before"] == 0
    a = m.attempt
    assert a["group"] == "out_of_view" and a["after_empty_closer"] and not a["looked_closer"]
    assert not a["in_view"] and m.last_look.view == "viewpoint"
    # the viewpoint's second look tries grasps out of view last; its first kept them in their groups
    assert (Mode.OBSERVE, "viewpoint", False) in unseen_last
    assert (Mode.OBSERVE, "closer", True) in unseen_last
    assert unseen_last[-2] == (Mode.DETECT, "viewpoint", True)
    assert not m.closer_empty and not m.unseen_last                  # cleared by the attempt


def test_with_the_fallback_an_empty_second_look_from_the_viewpoint_is_the_empty_observation():
    senses = CloserSenses(next_look=_pick_in("out_of_view"),
                          later_looks=[_pick(n_grasps=0), _pick(n_grasps=0)])
    m, seen, _ = run_closer(senses, FALLBACK, until=lambda m, ev: m.mode == Mode.DONE)
    assert m.done_reason == "no_grasp" and senses.looks == 3 and not m.attempts
    assert [e["view"] for e in m.empty_observations] == ["closer", "viewpoint"]
    assert not m.closer_empty


def test_without_look_closer_a_grasp_out_of_view_is_executed_at_once():
    senses = CloserSenses(next_look=_pick_in("out_of_view"))
    m, seen, _ = run_closer(senses, CFG, until=started)
    assert senses.looks == 1 and m.attempt["group"] == "out_of_view" and not m.attempt["looked_closer"]


# Search looks: the viewpoint's look finds nothing; the cycle looks over the rest of the table.
SEARCH = dataclasses.replace(CFG, look_closer=True, search_looks=((0.5, 0.29), (0.5, -0.29)))


@dataclasses.dataclass
class SearchSenses(CloserSenses):
    """CloserSenses whose view move to a search position fails for the positions in ``out_of_reach``."""

    out_of_reach: tuple = ()

    def view_move(self):
        m = self.memory
        if m is not None and m.look_at is not None and tuple(np.round(m.look_at[:2], 3)) in self.out_of_reach:
            return _move("view", Q_VIEW, Q_CLOSE, "no IK for the search viewpoint")
        return super().view_move()


def round_ended(m, events):
    return any(e.kind == "round_ended" for e in events)


def test_an_empty_look_is_followed_by_the_search_looks_and_their_grasp_is_executed():
    senses = SearchSenses(next_look=_pick(n_grasps=0),
                          later_looks=[_pick(n_grasps=0), _pick_in("out_of_view")])
    m, seen, modes = run_closer(senses, SEARCH, until=started)
    assert [e.kind for e in seen] == ["look", "look_search", "look", "look_search", "look", "attempt_started"]
    np.testing.assert_allclose(seen[1].data["at"], [0.5, 0.29, 0.0])
    np.testing.assert_allclose(seen[3].data["at"], [0.5, -0.29, 0.0])
    # no closer look from a search view, even for a grasp out of its view
    assert m.attempt["searched"] and not m.attempt["looked_closer"] and m.attempt["group"] == "out_of_view"
    assert m.last_look.executed and m.last_look.view == "search"
    assert [o["view"] for o in m.empty_observations] == ["viewpoint", "search"]
    # the viewpoint's look and the first search look are one observation, not two empty ones
    assert m.attempt["empty_observations_before"] == 0 and m.consecutive_empty == 0
    assert not m.searching and m.search_next == 0 and m.look_at is None and not m.closer


def test_a_round_ends_only_when_the_viewpoint_and_every_search_look_found_nothing():
    cfg = dataclasses.replace(SEARCH, max_empty_observations=1)
    senses = SearchSenses(next_look=_pick(n_grasps=0))
    m, seen, _ = run_closer(senses, cfg, until=round_ended)
    assert senses.looks == 3 and m.done_reason == "no_grasp" and m.consecutive_empty == 1
    assert [o["view"] for o in m.empty_observations] == ["viewpoint", "search", "search"]
    # without search looks the same round ends at the first look
    senses = SearchSenses(next_look=_pick(n_grasps=0))
    m, _, _ = run_closer(senses, dataclasses.replace(cfg, search_looks=()), until=round_ended)
    assert senses.looks == 1 and m.done_reason == "no_grasp"


def test_after_an_empty_search_the_arm_goes_back_to_the_viewpoint_and_searches_again():
    cfg = dataclasses.replace(SEARCH, max_empty_observations=2)
    senses = SearchSenses(next_look=_pick(n_grasps=0), later_looks=[_pick(n_grasps=0)] * 2 + [_pick()])
    m, seen, modes = run_closer(senses, cfg, until=started)
    # viewpoint, 2 search looks, back (CHANGE_VIEW with no look_at), viewpoint again: its grasp
    assert senses.looks == 4 and m.attempt["empty_observations_before"] == 1
    assert modes[-5:] == [Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.PREGRASP]
    assert np.allclose(m.q_hold, Q_VIEW)                  # back at the viewpoint before the grasp
    assert not m.attempt["searched"] and [e.kind for e in seen].count("look_search") == 2


def test_a_search_view_out_of_reach_is_skipped():
    senses = SearchSenses(next_look=_pick(n_grasps=0), later_looks=[_pick()], out_of_reach=((0.5, 0.29),))
    m, seen, _ = run_closer(senses, SEARCH, until=started)
    assert senses.looks == 2 and m.attempt["searched"]
    skipped = m.empty_observations[1]
    assert skipped["view"] == "search" and skipped["reason"] == "view_out_of_reach"
    assert "no IK for the search viewpoint" in skipped["detail"]
    searches = [e.data["at"] for e in seen if e.kind == "look_search"]
    np.testing.assert_allclose(searches, [[0.5, 0.29, 0.0], [0.5, -0.29, 0.0]])  # on to the second


def test_when_no_search_view_can_be_reached_the_viewpoint_looks_again():
    cfg = dataclasses.replace(SEARCH, max_empty_observations=2)
    senses = SearchSenses(next_look=_pick(n_grasps=0), later_looks=[_pick()],
                          out_of_reach=((0.5, 0.29), (0.5, -0.29)))
    m, seen, modes = run_closer(senses, cfg, until=started)
    # the arm never left the viewpoint: no move back, straight to the next look from there
    assert modes == [Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.OBSERVE,
                     Mode.DETECT, Mode.PREGRASP]
    assert senses.looks == 2 and not m.attempt["searched"] and m.attempt["empty_observations_before"] == 1
    assert [o["reason"] for o in m.empty_observations] == ["no_grasp"] + ["view_out_of_reach"] * 2
    # in the pile's rule the round ends on that observation, with the viewpoint look's reason
    senses = SearchSenses(next_look=_pick(n_grasps=0), out_of_reach=((0.5, 0.29), (0.5, -0.29)))
    m, _, _ = run_closer(senses, dataclasses.replace(SEARCH, max_empty_observations=1), until=round_ended)
    assert senses.looks == 1 and m.done_reason == "no_grasp"


def test_after_a_search_look_the_next_view_out_of_reach_leads_back_to_the_viewpoint():
    cfg = dataclasses.replace(SEARCH, max_empty_observations=2)
    senses = SearchSenses(next_look=_pick(n_grasps=0), later_looks=[_pick(n_grasps=0), _pick()],
                          out_of_reach=((0.5, -0.29),))
    m, seen, modes = run_closer(senses, cfg, until=started)
    # viewpoint (empty), to the first search view (empty), the second out of reach: back, look
    assert modes == [Mode.MOVE_TO_VIEW, Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW,
                     Mode.OBSERVE, Mode.DETECT, Mode.CHANGE_VIEW, Mode.MOVE_TO_VIEW, Mode.OBSERVE,
                     Mode.DETECT, Mode.PREGRASP]
    assert senses.looks == 3 and not m.attempt["searched"] and m.attempt["empty_observations_before"] == 1
    assert np.allclose(m.q_hold, Q_VIEW)                  # the move back ended at the viewpoint
    assert [o["view"] for o in m.empty_observations] == ["viewpoint", "search", "search"]


def test_an_observation_is_unreachable_when_any_of_its_looks_saw_grasps_it_could_not_execute():
    cfg = dataclasses.replace(SEARCH, max_empty_observations=1)
    unreachable = _pick(to_pregrasp="no path to the pre-grasp")
    for looks, want in (([unreachable, _pick(n_grasps=0), _pick(n_grasps=0)], "unreachable"),
                        ([_pick(n_grasps=0), _pick(n_grasps=0), unreachable], "unreachable"),
                        ([_pick(n_grasps=0)] * 3, "no_grasp")):
        senses = SearchSenses(next_look=looks[0], later_looks=list(looks[1:]))
        m, _, _ = run_closer(senses, cfg, until=round_ended)
        assert senses.looks == 3 and m.done_reason == want
        assert [o["reason"] for o in m.empty_observations] == [
            "unreachable" if pk is unreachable else "no_grasp" for pk in looks]


SEARCH_FALLBACK = dataclasses.replace(SEARCH, closer_fallback=True, max_empty_observations=1)


def test_with_the_fallback_an_empty_second_viewpoint_look_goes_on_to_the_search_looks():
    """closer look: unreachable; the viewpoint again: nothing; a search look: a grasp, executed as
    a search look's (not as the fallback's)."""
    senses = SearchSenses(next_look=_pick_in("out_of_view"),
                          later_looks=[_pick(approach="no path"), _pick(n_grasps=0), _pick_in("score_above")])
    m, seen, _ = run_closer(senses, SEARCH_FALLBACK, until=started)
    assert [e.kind for e in seen] == ["look", "look_closer", "look", "look_again", "look", "look_search",
                                      "look", "attempt_started"]
    assert [o["view"] for o in m.empty_observations] == ["closer", "viewpoint"]
    a = m.attempt
    assert a["searched"] and not a["after_empty_closer"] and a["empty_observations_before"] == 0
    assert not m.closer_empty and m.done_reason == ""


def test_with_the_fallback_the_closer_looks_unreachable_is_the_observations_reason():
    """Every look of the observation empty: it is "unreachable" when the closer look saw grasps
    it could not execute, though the later looks saw none."""
    senses = SearchSenses(next_look=_pick_in("out_of_view"),
                          later_looks=[_pick(approach="no path")] + [_pick(n_grasps=0)] * 3)
    m, seen, _ = run_closer(senses, SEARCH_FALLBACK, until=round_ended)
    assert senses.looks == 5 and not m.attempts
    assert [o["reason"] for o in m.empty_observations] == ["unreachable", "no_grasp", "no_grasp", "no_grasp"]
    assert [o["view"] for o in m.empty_observations] == ["closer", "viewpoint", "search", "search"]
    assert m.done_reason == "unreachable" and not m.closer_empty
