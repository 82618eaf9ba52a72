"""The task planner of a clutter round: the pick cycle (:mod:`stack.pick.cycle`) as a Drake system."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from stack.motion.moves import PickChoice, TimedMove, TimedPick
from stack.pick.cycle import CycleConfig, CycleMemory, Verdict, step
from stack.selection.selector import Selection


class _PortSenses:
    """The cycle's senses, read from the planner's input ports in one context (lazily)."""

    def __init__(self, planner: TaskPlanner, context):
        self._p, self._c = planner, context

    def arm_q(self):
        return self._p._state.Eval(self._c)[:6]

    def gripper_width(self):
        return float(self._p._width.Eval(self._c)[0])

    def verdict(self):
        port = self._p._verdict
        return port.Eval(self._c) if port.HasValue(self._c) else None

    def view_move(self):
        return self._p._view.Eval(self._c)

    def look(self):
        return self._p._pick.Eval(self._c)


class TaskPlanner(LeafSystem):
    """Sequences the pick cycle from what the robot senses.

    .. pydrake_system::
        name: TaskPlanner
        input_ports:
        - ur5.state
        - gripper.width
        - view_trajectory
        - pick_trajectories
        - verdict (optional: a referee's, in simulation)
        output_ports:
        - ur5.desired_state
        - gripper.command
        - cycle_events
        - cycle_status

    Every ``period`` seconds an unrestricted update runs one step of the cycle
    (:func:`stack.pick.cycle.step`) and keeps its memory (:class:`stack.pick.cycle.CycleMemory`)
    as this system's abstract state. ``ur5.desired_state`` (12) is read off the trajectory being
    followed at the context's time; ``gripper.command`` (1) is the opening width, m.
    ``cycle_status`` is the memory (the attempts so far, the last look, why the round ended);
    ``cycle_events`` the :class:`stack.pick.cycle.Event` s of the step at the context's time
    (what a referee or a detector with a random stream acts on, at the same tick; none between
    ticks). Systems that read ``cycle_events`` must update at the same period.

    Inputs: ``ur5.state`` (12) and ``gripper.width`` (1, m) from the station;
    ``view_trajectory`` and ``pick_trajectories`` from a
    :class:`systems.trajectory_timer.TrajectoryTimer`; ``verdict``
    (:class:`stack.pick.cycle.Verdict`) from a :class:`systems.referee.Referee`. Without a
    verdict the planner judges grasps by the gripper's opening (``cycle.holding_width``).

    Args:
      cycle: the cycle's :class:`stack.pick.cycle.CycleConfig`.
      q_home: the arm's configuration before the first move, rad.
      period: seconds between steps.
    """

    def __init__(self, cycle: CycleConfig, *, q_home, period: float = 0.02):
        super().__init__()
        self._cfg = cycle
        self.period = float(period)
        self._state = self.DeclareVectorInputPort("ur5.state", 12)
        self._width = self.DeclareVectorInputPort("gripper.width", 1)
        self._view = self.DeclareAbstractInputPort("view_trajectory", Value(TimedMove("view", None)))
        self._pick = self.DeclareAbstractInputPort(
            "pick_trajectories", Value(TimedPick(PickChoice(Selection.empty(), None), {})))
        self._verdict = self.DeclareAbstractInputPort("verdict", Value(Verdict()))
        self._memory_index = self.DeclareAbstractState(
            Value(CycleMemory(q_hold=np.asarray(q_home, float).copy(), gripper_width=cycle.max_aperture)))
        memory = {self.abstract_state_ticket(self._memory_index)}
        self._step = self.DeclareCacheEntry(
            description="the cycle's step at this time",
            value_producer=ValueProducer(allocate=lambda: Value((CycleMemory(), [])), calc=self._calc_step),
            prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort("ur5.desired_state", 12, self._calc_desired_state,
                                     prerequisites_of_calc=memory | {self.time_ticket()})
        self.DeclareVectorOutputPort("gripper.command", 1, self._calc_gripper, prerequisites_of_calc=memory)
        self.DeclareAbstractOutputPort("cycle_events", lambda: Value([]), self._calc_events,
                                       prerequisites_of_calc={self._step.ticket()})
        self.DeclareAbstractOutputPort("cycle_status", lambda: Value(CycleMemory()), self._calc_status,
                                       prerequisites_of_calc=memory)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._update)

    @property
    def cycle_config(self) -> CycleConfig:
        """The cycle's numbers (:class:`stack.pick.cycle.CycleConfig`)."""
        return self._cfg

    def memory(self, context) -> CycleMemory:
        """The cycle's memory in ``context`` (this system's context)."""
        return context.get_abstract_state(self._memory_index).get_value()

    def _on_tick(self, t: float) -> bool:
        return abs(t - round(t / self.period) * self.period) <= 1e-9

    def _calc_step(self, context, value):
        t = context.get_time()
        if not self._on_tick(t):  # the cycle steps at its ticks only, whoever asks in between
            value.set_value((self.memory(context), []))
            return
        value.set_value(step(self.memory(context), t, _PortSenses(self, context), self._cfg))

    def _update(self, context, state):
        memory, _ = self._step.Eval(context)
        state.get_mutable_abstract_state(self._memory_index).set_value(memory)

    def _calc_events(self, context, output):
        output.set_value(self._step.Eval(context)[1])

    def _calc_status(self, context, output):
        output.set_value(self.memory(context))

    def _calc_desired_state(self, context, output: BasicVector):
        q, v = self.memory(context).desired_q(context.get_time())
        output.SetFromVector(np.concatenate([q, v]))

    def _calc_gripper(self, context, output: BasicVector):
        output.SetFromVector([self.memory(context).gripper_width])
