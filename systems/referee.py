"""The referee of a simulated round: judges each attempt and the round from the true body poses.

Simulation only: a hardware station has no true poses, and the task planner runs without it.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from stack.io.shared import SharedValue
from stack.pick import judge
from stack.pick.cycle import Verdict
from systems.scene import TableTop


@dataclasses.dataclass
class RefereeMemory(SharedValue):
    """The referee's state: the attempt being judged and the judgements so far. ``_update``
    never modifies a memory (it makes a new one, copying what it changes), so Drake's copies
    of the state share it (:class:`SharedValue`)."""

    attempt: dict | None = None  # what is judged of the attempt in progress
    target_start: np.ndarray | None = None
    at_close: dict = dataclasses.field(default_factory=dict)  # followed objects: name -> (p_GO, z)
    held_at_drop: list = dataclasses.field(default_factory=list)
    judged: list = dataclasses.field(default_factory=list)  # one dict per finished attempt
    # a success not yet confirmed where its objects came to rest: (index in judged, name -> (p_GO, z))
    pending: tuple | None = None
    in_hand_at_end: list = dataclasses.field(default_factory=list)  # objects in the open hand at the end
    round_end: str = ""


class Referee(LeafSystem):
    """Judges the pick cycle by today's rules (:mod:`stack.pick.judge`).

    .. pydrake_system::
        name: Referee
        input_ports:
        - body_poses
        - cycle_events
        output_ports:
        - verdict
        - judgements

    At every tick of the task planner (``period``) it reads the planner's ``cycle_events`` of
    that tick and the true poses at that time: which object an attempt aims at, how far the
    target was pushed before the close, which objects the hand held after the lift and at the
    drop point, which ones it carried off the table and which it knocked off, and why an
    attempt failed; a success is confirmed where its objects came to rest, at the next attempt's
    start or the round's end (``stuck_in_hand`` otherwise, :func:`stack.pick.judge.came_to_rest`).
    ``verdict`` (:class:`stack.pick.cycle.Verdict`) is what the planner is told
    (held after the lift, delivered, table clear), computed from the poses at the time it is
    evaluated; ``judgements`` is the :class:`RefereeMemory` (``judged``: one dict per finished
    attempt, the fields :func:`stack.pick.judge.merge_attempt` merges into the attempt records).

    Args:
      station: the :class:`systems.station.Station` (object bodies, gripper body, grasp frame).
      table: the table top (:class:`systems.scene.TableTop`): objects over its footprint are on it.
      lift_height: the planner's lift, m (an object held after the lift rose by half of it).
      held_distance: how much farther from G than at the close a held object may be, m.
      period: the task planner's period, s.
    """

    def __init__(self, station, *, table: TableTop, lift_height: float, held_distance: float,
                 period: float = 0.02):
        super().__init__()
        plant = station.plant
        self._gripper_base = int(plant.GetBodyByName("robotiq_base", station.gripper).index())
        self._X_base_G = station.X_base_G
        self._objects = [(int(b.index()), o.name, o.category)
                         for b, o in zip(station.object_bodies, station.objects)]
        self._category = {name: c for _, name, c in self._objects}
        self._table = (np.asarray(table.center_xy, float), np.asarray(table.size_xy, float))
        self._lift_rise = 0.5 * float(lift_height)
        self._held_distance = float(held_distance)
        self._poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self._events = self.DeclareAbstractInputPort("cycle_events", Value([]))
        self._memory_index = self.DeclareAbstractState(Value(RefereeMemory()))
        judged_from = {self.abstract_state_ticket(self._memory_index)}
        self.DeclareAbstractOutputPort(
            "verdict", lambda: Value(Verdict()), self._calc_verdict,
            prerequisites_of_calc=judged_from | {self.input_port_ticket(self._poses.get_index())})
        self.DeclareAbstractOutputPort("judgements", lambda: Value(RefereeMemory()), self._calc_judgements,
                                       prerequisites_of_calc=judged_from)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def memory(self, context) -> RefereeMemory:
        """The referee's state in ``context`` (this system's context)."""
        return context.get_abstract_state(self._memory_index).get_value()

    # ------------------------------------------------------------------ the truth, now
    def _p_WO(self, poses) -> dict:
        return {name: poses[body].translation().copy() for body, name, _ in self._objects}

    def _p_GO(self, poses) -> dict:
        X_WG = poses[self._gripper_base].GetAsMatrix4() @ self._X_base_G
        return judge.centres_in_grasp_frame(X_WG, self._p_WO(poses))

    def _held(self, poses, at_close: dict, min_rise: float) -> list[str]:
        return judge.held_objects(self._p_GO(poses), self._p_WO(poses), at_close,
                                  held_distance=self._held_distance, min_rise=min_rise)

    def _on_table(self, poses) -> list[str]:
        return [name for body, name, _ in self._objects
                if judge.object_on_table(poses[body].GetAsMatrix4(), *self._table)]

    # ------------------------------------------------------------------ outputs
    def _calc_verdict(self, context, output):
        m = self.memory(context)
        poses = self._poses.Eval(context)
        on_table = self._on_table(poses)
        held = bool(self._held(poses, m.at_close, self._lift_rise))
        delivered = any(n not in on_table for n in m.held_at_drop)
        output.set_value(Verdict(held_after_lift=held, delivered=delivered, table_clear=not on_table))

    def _calc_judgements(self, context, output):
        output.set_value(self.memory(context))

    # ------------------------------------------------------------------ judging, tick by tick
    def _update(self, context, state):
        if not self._events.HasValue(context):
            return
        events = self._events.Eval(context)
        if not events:
            return
        poses = self._poses.Eval(context)
        m = dataclasses.replace(self.memory(context))
        m.judged = list(m.judged)
        for e in events:
            self._judge(m, e, poses)
        state.get_mutable_abstract_state(self._memory_index).set_value(m)

    def _confirm(self, m: RefereeMemory, poses) -> list[str]:
        """Judges the pending success where its objects came to rest (:func:`judge.came_to_rest`);
        returns the objects that did not leave (on the table again or in the open hand)."""
        if m.pending is None:
            return []
        k, delivered = m.pending
        m.pending = None
        removed, stuck = judge.came_to_rest(delivered, self._p_GO(poses), self._p_WO(poses),
                                            self._on_table(poses), held_distance=self._held_distance)
        if stuck:
            a = {**m.judged[k], "removed": removed, "stuck_in_hand": stuck}
            if not removed:
                a.update(success=False, failure_reason="stuck_in_hand")
            m.judged[k] = a
        return stuck

    def _judge(self, m: RefereeMemory, e, poses) -> None:
        if e.kind == "attempt_started":
            self._confirm(m, poses)
            target = judge.target_of(e.data["X_WG"], e.data.get("label"), self._p_WO(poses))
            m.attempt = {"object": target, "category": self._category[target],
                         "on_table_before": self._on_table(poses)}
            m.target_start, m.at_close, m.held_at_drop = None, {}, []
        elif e.kind == "pregrasp_reached":
            m.target_start = self._p_WO(poses)[m.attempt["object"]]
        elif e.kind == "closed":
            p = self._p_WO(poses)[m.attempt["object"]]
            moved = None if m.target_start is None else float(np.linalg.norm(p - m.target_start))
            m.attempt = {**m.attempt, "target_moved_m": moved}
            m.at_close = judge.followed_at_close(self._p_GO(poses), self._p_WO(poses))
        elif e.kind == "lift_done":
            m.attempt = {**m.attempt, "held_after_lift": self._held(poses, m.at_close, self._lift_rise)}
        elif e.kind == "carry_done":
            on_table = set(self._on_table(poses))
            m.held_at_drop = [n for n in self._held(poses, m.at_close, None) if n not in on_table]
            m.attempt = {**m.attempt, "held_at_drop": list(m.held_at_drop)}
        elif e.kind == "released":
            on_table = set(self._on_table(poses))
            m.attempt = {**m.attempt, "removed": [n for n in m.held_at_drop if n not in on_table]}
        elif e.kind == "attempt_ended":
            a = m.attempt
            after = self._on_table(poses)
            removed = a.get("removed", [])
            knocked = sorted(set(a.get("on_table_before", [])) - set(after) - set(removed))
            released = e.data["sensed"] in ("", "slipped")  # the attempt reached the drop point
            success = released and bool(removed)
            # the planner's "" (it thought the object delivered) with nothing removed is a slip
            sensed = "slipped" if released else e.data["sensed"]
            reason = "" if success else judge.failure_reason(
                sensed, target=a["object"], target_moved_m=a.get("target_moved_m"), knocked=knocked)
            m.judged.append({**a, "success": success, "failure_reason": reason, "on_table_after": after,
                             "knocked_off": knocked})
            if success:
                m.pending = (len(m.judged) - 1, {n: m.at_close[n] for n in removed})
            m.attempt, m.target_start, m.at_close, m.held_at_drop = None, None, {}, []
        elif e.kind == "round_ended":
            on_table = self._on_table(poses)
            m.in_hand_at_end = [n for n in self._confirm(m, poses) if n not in on_table]
            m.round_end = e.data["reason"]
