"""Objects that fell off the table and landed on the floor are frozen; the others are not."""
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from stack.objects import make_object
from stack.pick.cycle import Mode
from systems.freeze import HAND_FRAMES, ObjectFreezer
from systems.station import MakeStation


def _pose(xyz):
    X = np.eye(4)
    X[:3, 3] = xyz
    return X


def _station_holding_still(scenario, objects, X_WO):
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
    return station, simulator


def test_only_objects_landed_below_the_table_are_frozen(scenario):
    objects = [make_object("box", 0, name="on_table"), make_object("box", 1, name="on_floor"),
               make_object("box", 2, name="falling")]
    cx, cy = 0.5, 0.0
    rest = [-float(o.mesh.bounds[0, 2]) + 0.001 for o in objects]  # origin above the bottom face
    # resting on the table; resting on the floor beside it (its top at z = -0.75); dropped
    # from 1.3 m beside the table, falling past the table top at t = 0.6 s
    X_WO = [_pose([cx, cy, rest[0]]), _pose([cx, -0.7, -0.75 + rest[1]]), _pose([cx, 0.7, 1.3])]
    station, simulator = _station_holding_still(scenario, objects, X_WO)
    freezer = ObjectFreezer(station, resting=False)
    simulator.AdvanceTo(0.5)
    freezer.update(context := simulator.get_mutable_context(), Mode.CARRY)
    assert freezer.frozen() == []  # slow below the table once: it may be at the top of a bounce
    simulator.AdvanceTo(0.6)  # the first two have landed; the third is falling below the top
    plant, context = station.plant, simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    v_falling = plant.EvalBodySpatialVelocityInWorld(plant_context, station.object_bodies[2]).translational()
    assert np.linalg.norm(v_falling) > 1.0 and station.object_poses(context)[2][2, 3] < -0.3
    freezer.update(context, Mode.CARRY)
    assert freezer.frozen() == ["on_floor"]
    before = station.object_poses(context)
    simulator.AdvanceTo(2.4)
    freezer.update(context, Mode.CARRY)
    simulator.AdvanceTo(2.5)
    after = station.object_poses(context)
    np.testing.assert_array_equal(after[1], before[1])  # frozen: not a bit moved
    assert after[2][2, 3] < -0.6  # the falling one went on falling to the floor
    freezer.update(context, Mode.CARRY)  # ... and now has landed there (slow at two checks)
    assert abs(after[0][2, 3] - before[0][2, 3]) < 1e-3 and after[0][2, 3] > 0  # still on the table
    assert freezer.frozen() == ["on_floor", "falling"] == freezer.fallen


def test_an_object_that_keeps_moving_below_the_table_is_frozen_after_a_while(scenario):
    """A capsule dropped off the table rolled on the point-contact floor and spun up until the
    simulation diverged: below the table for fallen_checks checks, it is frozen however fast."""
    objects = [make_object("capsule", 0, name="rolling")]
    rest = -float(objects[0].mesh.bounds[0, 2]) + 0.001
    station, simulator = _station_holding_still(scenario, objects, [_pose([0.5, -0.7, -0.75 + rest])])
    freezer = ObjectFreezer(station, resting=False, fallen_checks=3)
    plant, context = station.plant, simulator.get_mutable_context()
    for k in range(3):
        simulator.AdvanceTo(0.1 * (k + 1))
        plant_context = plant.GetMyMutableContextFromRoot(context)
        plant.SetFreeBodySpatialVelocity(plant_context, station.object_bodies[0],
                                         _spatial_velocity([1.0, 0.0, 0.0], w=[0.0, 80.0, 0.0]))
        freezer.update(context, Mode.CARRY)
        assert freezer.frozen() == ([] if k < 2 else ["rolling"]), k
    before = station.object_poses(context)[0]
    simulator.AdvanceTo(0.6)
    np.testing.assert_array_equal(station.object_poses(context)[0], before)


def test_objects_at_rest_away_from_the_hand_freeze_and_wake_when_something_moves(scenario):
    objects = [make_object("box", 0, name="a"), make_object("box", 1, name="b")]
    rest = [-float(o.mesh.bounds[0, 2]) + 0.001 for o in objects]
    # a and b at opposite corners of the table; b the nearer to the hand at q_home
    X_WO = [_pose([0.25, -0.3, rest[0]]), _pose([0.75, 0.3, rest[1]])]
    station, simulator = _station_holding_still(scenario, objects, X_WO)
    simulator.AdvanceTo(0.5)
    context = simulator.get_mutable_context()
    plant = station.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    hand = np.array([plant.GetFrameByName(name, station.gripper if model == "gripper" else station.ur5)
                     .CalcPoseInWorld(plant_context).translation() for name, model in HAND_FRAMES])
    d = [np.min(np.linalg.norm(hand - X[:3, 3], axis=1)) for X in station.object_poses(context)]
    assert d[1] < d[0] and d[1] > 0.3  # both beyond the default clearance

    freezer = ObjectFreezer(station)
    freezer.update(context, Mode.CLOSE)  # the fingers closing on a target: nothing frozen
    assert freezer.frozen() == []
    freezer.update(context, Mode.CARRY)
    assert freezer.frozen() == ["a", "b"] and freezer.freezes == 2
    before = station.object_poses(context)
    simulator.AdvanceTo(1.0)
    np.testing.assert_array_equal(station.object_poses(context)[0], before[0])
    freezer.update(context, Mode.LIFT)  # the target rising with the hand: all wake
    assert freezer.frozen() == [] and freezer.wakes == 0
    assert not any(j.is_locked(plant_context) for j in freezer._joints.values())

    # b within the hand's clearance is not frozen; when it moves, the frozen a wakes early
    near = ObjectFreezer(station, hand_clearance=0.5 * (d[0] + d[1]))
    near.update(context, Mode.PREGRASP)
    assert near.frozen() == ["a"]
    plant.SetFreeBodySpatialVelocity(plant_context, station.object_bodies[1],
                                     _spatial_velocity([0.3, 0.0, 0.0]))
    near.update(context, Mode.PREGRASP)
    assert near.frozen() == [] and near.wakes == 1
    simulator.AdvanceTo(2.0)  # b slid and stopped on the table, the contacts with it are back
    assert abs(station.object_poses(context)[1][2, 3] - before[1][2, 3]) < 2e-3
    assert station.object_poses(context)[1][0, 3] > before[1][0, 3] + 0.002
    near.update(context, Mode.RELEASE)
    assert near.frozen() == ["a"]


def _spatial_velocity(v, w=(0.0, 0.0, 0.0)):
    from pydrake.multibody.math import SpatialVelocity  # only these tests need it

    return SpatialVelocity(np.asarray(w, float), np.asarray(v, float))
