"""Objects nothing can move: frozen where they lie, so the simulator stops paying for them.

Two kinds of object cost the simulation every step and cannot change the round:

* **Fallen objects.** An object that fell (or was dropped) off the table and landed on the
  floor cannot come back: the table top is 0.75 m above the floor and nothing moves objects
  there. As the floor has point contact, a box there rocks on its corners for good (1-2
  rad/s), so it never even comes to rest. Frozen for the rest of the round once it has moved
  slower than 0.1 m/s at two checks in a row (the top of a bounce is slow only for a moment),
  or 0.3 s after it went below the table however it moves (a capsule that hit the floor
  spinning made the simulation diverge).
* **Objects at rest away from the hand.** An object lying still on the table, farther than
  ``hand_clearance`` from the hand and the wrist, stays still while nothing moves near it.
  Frozen until the hand or the wrist comes within that distance of a frozen object, or a live
  object moves above the table (the one being grasped, one dropped onto the table): then all
  wake, and those that still qualify are frozen again. Never while the fingers close and lift
  (the cycle's modes CLOSE and LIFT), when the target and its neighbours move.

Freezing locks the object's floating joint (SAP drops locked degrees of freedom, and a
contact between two bodies without any is no constraint) and filters its collisions with
the other frozen objects and the fixed scene (no contact geometry either). Live bodies (the
arm, the hand, the object it holds, anything moving) still collide with a frozen object, which
acts as if it were welded where it lies. The referee, the recorder and the round's count of
removed objects see its pose as before.

:class:`ObjectFreezer` runs between ``Simulator.AdvanceTo`` calls (it changes the context from
outside the simulation, as a caller may); :func:`systems.pick_loop.run_round` calls it every
``FREEZE_CHECK_PERIOD`` simulated seconds when the scenario's ``objects.freeze`` says so.
"""
from __future__ import annotations

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.multibody.tree import BodyIndex

from stack.pick.cycle import Mode
from stack.pick.judge import object_on_table

#: Simulated seconds between two checks (the loop advances the simulator by this much).
FREEZE_CHECK_PERIOD = 0.1
#: The cycle's modes in which nothing is frozen at rest (the hand is moving the target).
HANDS_ON = frozenset({Mode.CLOSE, Mode.LIFT})
#: The bodies whose origins count as "the hand and the wrist" for the clearance.
HAND_FRAMES = (("grasp_frame", "gripper"), ("robotiq_base", "gripper"), ("wrist_3_link", "ur5"),
               ("wrist_2_link", "ur5"), ("wrist_1_link", "ur5"), ("forearm_link", "ur5"))


class ObjectFreezer:
    """Freezes fallen objects for good, and objects at rest on the table away from the hand.

    Args:
      station: the round's :class:`systems.station.Station`.
      resting: also freeze objects at rest on the table away from the hand (else only the
        fallen ones).
      drop_below: an object has fallen when its origin is this far below the table top, m,
      landed_speed: ... and it has landed: its origin moves slower than this (rocking on the
        floor moves it a few cm/s; a fall from the table reaches 3.8 m/s), m/s.
      fallen_checks: ... or it has been below the table at this many checks in a row (0.3 s:
        by then a fall from there has reached the floor), however it moves: a capsule dropped
        at the drop point hit the point-contact floor at 4 m/s, came off it spinning at 110
        rad/s, and its spin grew threefold a step until the pose was NaN and the round ended.
      rest_speed, rest_rate: an object on the table is at rest below these, m/s and rad/s;
        a live object above the table faster than ``2 * rest_speed`` wakes the frozen ones.
      hand_clearance: an object whose origin is nearer than this to the origin of one of
        ``HAND_FRAMES`` (the grasp frame, the gripper's base, the three wrist links, the
        elbow) is not frozen at rest, and a frozen one that comes this near wakes all, m.
        Between two checks (0.1 s) the hand moves up to about 0.12 m in the fastest moves
        (half the UR5's joint speed at a 0.8 m reach), 0.04 m in the approach and the lift.
    """

    def __init__(self, station, *, resting: bool = True, drop_below: float = 0.3, landed_speed: float = 0.1,
                 fallen_checks: int = 3, rest_speed: float = 0.005, rest_rate: float = 0.05,
                 hand_clearance: float = 0.3):
        self._plant = station.plant
        self._scene_graph = station.scene_graph
        self._table = (station.table.center_xy, station.table.size_xy)
        self._z_fallen = station.table.z - drop_below
        self._resting = resting
        self._landed_speed = landed_speed
        self._fallen_checks = int(fallen_checks)
        self._rest_speed, self._rest_rate = rest_speed, rest_rate
        self._hand_clearance = hand_clearance
        instances = {"gripper": station.gripper, "ur5": station.ur5}
        self._hand_frames = [self._plant.GetFrameByName(name, instances[model])
                             for name, model in HAND_FRAMES]
        self._bodies = list(station.object_bodies)
        self._joints = {}
        for body in self._bodies:
            for j in self._plant.GetJointIndices(body.model_instance()):
                joint = self._plant.get_joint(j)
                if joint.child_body().index() == body.index() and joint.num_velocities() == 6:
                    self._joints[body.index()] = joint
        self._geometries = {b.index(): self._plant.GetCollisionGeometriesForBody(b) for b in self._bodies}
        bodies = [self._plant.get_body(BodyIndex(b)) for b in range(self._plant.num_bodies())]
        self._fixed = [g for b in bodies if self._plant.IsAnchored(b)
                       for g in self._plant.GetCollisionGeometriesForBody(b)]
        self._fallen: list = []              # bodies frozen for good, in the order they landed
        self._slow_below: set = set()        # indices of bodies below the table slow at the last check
        self._checks_below: dict = {}        # index -> checks in a row below the table
        self._resting_frozen: list = []      # bodies frozen at rest on the table (until woken)
        self._filters: list = []             # the transient filter declarations of those
        self.freezes = 0                     # objects frozen at rest, counted over the round
        self.wakes = 0                       # wakes because a live object moved above the table

    @property
    def fallen(self) -> list[str]:
        """The names of the objects frozen for good (fallen), in the order they landed."""
        return [b.name() for b in self._fallen]

    def frozen(self) -> list[str]:
        """The names of the objects frozen now."""
        return self.fallen + [b.name() for b in self._resting_frozen]

    def update(self, root_context, mode: Mode | None) -> None:
        """Freezes and wakes what the rules say at this moment; ``mode`` is the cycle's."""
        plant_context = self._plant.GetMyMutableContextFromRoot(root_context)
        sg_context = self._scene_graph.GetMyMutableContextFromRoot(root_context)
        manager = self._scene_graph.collision_filter_manager(sg_context)
        may_rest = self._resting and mode not in HANDS_ON
        p_hand = np.array([f.CalcPoseInWorld(plant_context).translation() for f in self._hand_frames])
        fallen = {b.index() for b in self._fallen}
        resting = {b.index() for b in self._resting_frozen}
        landed, at_rest, moving_above_table, hand_near_frozen = [], [], False, False
        slow_below, checks_below = set(), {}
        for body in self._bodies:
            if body.index() not in self._joints or body.index() in fallen:
                continue
            X = self._plant.EvalBodyPoseInWorld(plant_context, body).GetAsMatrix4()
            p = X[:3, 3]
            clear = np.min(np.linalg.norm(p_hand - p, axis=1)) > self._hand_clearance
            if body.index() in resting:
                if clear:
                    at_rest.append(body)
                else:
                    hand_near_frozen = True
                continue
            V = self._plant.EvalBodySpatialVelocityInWorld(plant_context, body)
            speed, rate = np.linalg.norm(V.translational()), np.linalg.norm(V.rotational())
            if p[2] < self._z_fallen:
                # slow at two checks in a row: landed (the top of a bounce is slow only for a moment);
                # below for fallen_checks checks in a row: frozen however it moves
                checks_below[body.index()] = self._checks_below.get(body.index(), 0) + 1
                if speed < self._landed_speed:
                    if body.index() in self._slow_below:
                        landed.append(body)
                    slow_below.add(body.index())
                if checks_below[body.index()] >= self._fallen_checks and body not in landed:
                    landed.append(body)
            elif object_on_table(X, *self._table):
                if speed < self._rest_speed and rate < self._rest_rate:
                    if clear:
                        at_rest.append(body)
                elif speed > 2 * self._rest_speed:
                    moving_above_table = True
        if self._resting_frozen and (not may_rest or moving_above_table or hand_near_frozen):
            self._wake(plant_context, manager, early=may_rest and moving_above_table)
        self._slow_below, self._checks_below = slow_below, checks_below
        for body in landed:  # for good: its filter (against the fixed scene and the fallen) stays
            self._lock(plant_context, manager, body, self._fallen)
            self._fallen.append(body)
        if may_rest and not moving_above_table:
            resting = {b.index() for b in self._resting_frozen}
            for body in at_rest:
                if body.index() not in resting:
                    self._filters.append(self._lock(plant_context, manager, body,
                                                    self._fallen + self._resting_frozen))
                    self._resting_frozen.append(body)
                    self.freezes += 1

    def _lock(self, plant_context, manager, body, frozen: list):
        """Locks ``body`` and filters its collisions with the fixed scene and the ``frozen``
        bodies (a transient declaration: returns its id)."""
        self._joints[body.index()].Lock(plant_context)
        mine = GeometrySet(self._geometries[body.index()])
        others = GeometrySet(self._fixed + [g for b in frozen for g in self._geometries[b.index()]])
        return manager.ApplyTransient(CollisionFilterDeclaration().ExcludeBetween(mine, others))

    def _wake(self, plant_context, manager, *, early: bool) -> None:
        for fid in reversed(self._filters):
            manager.RemoveDeclaration(fid)
        for body in self._resting_frozen:
            self._joints[body.index()].Unlock(plant_context)
        self._filters, self._resting_frozen = [], []
        self.wakes += int(early)
