"""Objects that have left the game: frozen where they lie, so the simulator stops paying for them.

An object that fell (or was dropped) off the table and lies on the floor below cannot come back
to the table: the table top is 0.75 m above the floor and nothing moves objects there.
Simulating it costs all the same: its contacts with the floor and with the other dropped
objects enter every step's contact geometry and SAP problem, and as the floor has point
contact, a box there rocks on its corners for good (1-2 rad/s), never coming to rest.
:class:`FallenObjectFreezer` locks the floating joint of such an object (SAP drops locked degrees
of freedom) and filters its collisions with everything (no contact geometry either). The
referee, the recorder and the round's count of removed objects see its pose as before; it
simply stays where it landed.

It runs between ``Simulator.AdvanceTo`` calls (it changes the context from outside the
simulation, as a caller may), see :func:`systems.pick_loop.run_round`.
"""
from __future__ import annotations

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role


class FallenObjectFreezer:
    """Freezes the objects that have landed well below the table top.

    Args:
      station: the round's :class:`systems.station.Station`.
      drop_below: an object counts as fallen when its origin is this far below the table top, m,
      landed_speed: ... and it has landed: its origin moves slower than this (rocking on the
        floor moves it a few cm/s; a fall from the table reaches 3.8 m/s), m/s.
    """

    def __init__(self, station, *, drop_below: float = 0.3, landed_speed: float = 0.1):
        self._plant = station.plant
        self._scene_graph = station.scene_graph
        self._z_max = station.table.z - drop_below
        self._landed_speed = landed_speed
        self._bodies = list(station.object_bodies)
        self._joints = {}
        for body in self._bodies:
            for j in self._plant.GetJointIndices(body.model_instance()):
                joint = self._plant.get_joint(j)
                if joint.child_body().index() == body.index() and joint.num_velocities() == 6:
                    self._joints[body.index()] = joint
        self.frozen: list[str] = []

    def update(self, root_context) -> list[str]:
        """Freezes the objects that have landed below the table since the last call; returns
        their names."""
        plant_context = self._plant.GetMyMutableContextFromRoot(root_context)
        new = []
        for body in self._bodies:
            joint = self._joints.get(body.index())
            if joint is None or joint.is_locked(plant_context):
                continue
            p = self._plant.EvalBodyPoseInWorld(plant_context, body).translation()
            if p[2] > self._z_max:
                continue
            V = self._plant.EvalBodySpatialVelocityInWorld(plant_context, body)
            if np.linalg.norm(V.translational()) > self._landed_speed:
                continue
            new.append(body)
        if not new:
            return []
        sg_context = self._scene_graph.GetMyMutableContextFromRoot(root_context)
        everything = GeometrySet(self._scene_graph.model_inspector().GetAllGeometryIds(Role.kProximity))
        for body in new:
            self._joints[body.index()].Lock(plant_context)
            mine = GeometrySet(self._plant.GetCollisionGeometriesForBody(body))
            self._scene_graph.collision_filter_manager(sg_context).Apply(
                CollisionFilterDeclaration().ExcludeBetween(mine, everything))
            self.frozen.append(body.name())
        return [b.name() for b in new]
