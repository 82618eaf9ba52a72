"""Objects that fell off the table and landed on the floor are frozen; the others are not."""
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from stack.objects import make_object
from systems.freeze import FallenObjectFreezer
from systems.station import MakeStation


def _pose(xyz):
    X = np.eye(4)
    X[:3, 3] = xyz
    return X


def test_only_objects_landed_below_the_table_are_frozen(scenario):
    objects = [make_object("box", 0, name="on_table"), make_object("box", 1, name="on_floor"),
               make_object("box", 2, name="falling")]
    cx, cy = 0.5, 0.0
    rest = [-float(o.mesh.bounds[0, 2]) + 0.001 for o in objects]  # origin above the bottom face
    # resting on the table; resting on the floor beside it (its top at z = -0.75); dropped
    # from 1.3 m beside the table, falling past the table top at t = 0.6 s
    X_WO = [_pose([cx, cy, rest[0]]), _pose([cx, -0.7, -0.75 + rest[1]]), _pose([cx, 0.7, 1.3])]
    station = MakeStation(scenario, objects, X_WO)
    builder = DiagramBuilder()
    s = builder.AddSystem(station.diagram)
    q = np.asarray(scenario.arm.q_home, float)
    hold = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(6)])))
    builder.Connect(hold.get_output_port(), s.GetInputPort("ur5.desired_state"))
    builder.Connect(builder.AddSystem(ConstantVectorSource([0.085])).get_output_port(),
                    s.GetInputPort("gripper.command"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    freezer = FallenObjectFreezer(station)
    simulator.AdvanceTo(0.6)  # the first two have landed; the third is falling below the top
    plant, context = station.plant, simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    v_falling = plant.EvalBodySpatialVelocityInWorld(plant_context, station.object_bodies[2]).translational()
    assert np.linalg.norm(v_falling) > 1.0 and station.object_poses(context)[2][2, 3] < -0.3
    assert freezer.update(context) == ["on_floor"]
    assert freezer.update(context) == []  # once
    before = station.object_poses(context)
    simulator.AdvanceTo(2.5)
    after = station.object_poses(context)
    np.testing.assert_array_equal(after[1], before[1])  # frozen: not a bit moved
    assert after[2][2, 3] < -0.6  # the falling one went on falling to the floor
    assert freezer.update(context) == ["falling"]  # ... and now has landed there
    assert abs(after[0][2, 3] - before[0][2, 3]) < 1e-3 and after[0][2, 3] > 0  # still on the table
    assert freezer.frozen == ["on_floor", "falling"]
