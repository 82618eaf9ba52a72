"""Dense clutter the way the paper made it: objects dropped into a box, the box turned over
on the table and lifted away, the objects left to settle.

This runs in a diagram of its own (table, floor, a PD-driven box rig and the objects; no
robot), and hands the settled object poses to the station.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from systems.scenario import Scenario
from systems.station import _proximity, add_environment, add_objects


def _add_box_rig(plant, scenario: Scenario):
    """An open box on a vertical slide and a hinge about x, both PD-driven."""
    c = scenario.clutter
    sx, sy, depth = c.box_inner_size
    wall = 0.01
    carriage = plant.AddRigidBody("box_carriage", SpatialInertia.SolidBoxWithMass(0.5, 0.05, 0.05, 0.05))
    box = plant.AddRigidBody("dump_box", SpatialInertia.SolidBoxWithMass(2.0, sx, sy, depth))
    cx, cy = scenario.table.center_xy
    # The slide's zero puts the box centre on the table top above the table centre.
    rig_base = plant.AddFrame(FixedOffsetFrame("rig_base", plant.world_frame(),
                                               RigidTransform([cx, cy, 0.0])))
    slide = plant.AddJoint(PrismaticJoint("box_lift", rig_base, carriage.body_frame(), [0, 0, 1]))
    hinge = plant.AddJoint(RevoluteJoint("box_flip", carriage.body_frame(), box.body_frame(),
                                         [1, 0, 0]))
    props = _proximity(0.3)
    # Bottom and four walls, in the box frame whose origin is the box centre.
    pieces = {
        "bottom": (Box(sx + 2 * wall, sy + 2 * wall, wall), [0, 0, -0.5 * depth - 0.5 * wall]),
        "wall_xp": (Box(wall, sy + 2 * wall, depth), [0.5 * sx + 0.5 * wall, 0, 0]),
        "wall_xn": (Box(wall, sy + 2 * wall, depth), [-0.5 * sx - 0.5 * wall, 0, 0]),
        "wall_yp": (Box(sx, wall, depth), [0, 0.5 * sy + 0.5 * wall, 0]),
        "wall_yn": (Box(sx, wall, depth), [0, -0.5 * sy - 0.5 * wall, 0]),
    }
    for name, (shape, p) in pieces.items():
        plant.RegisterCollisionGeometry(box, RigidTransform(p), shape, name, props)
        plant.RegisterVisualGeometry(box, RigidTransform(p), shape, name + "_visual",
                                     np.array([0.2, 0.4, 0.8, 0.5]))
    for joint, (kp, kd) in ((slide, (2.0e4, 2.0e3)), (hinge, (2.0e3, 2.0e2))):
        actuator = plant.AddJointActuator(joint.name() + "_actuator", joint, effort_limit=1e4)
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    return carriage, box, slide, hinge, (cx, cy)


def make_clutter(scenario: Scenario, objects, rng: np.random.Generator, *, recorder=None,
                 sdf_dir: Path | None = None) -> list[np.ndarray]:
    """Simulates the box-dump and returns each object's settled pose X_WO (4x4).

    Objects that bounce off the table are returned where they came to rest; the caller
    decides what counts as placed (see :func:`on_table`).
    """
    c = scenario.clutter
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=c.time_step, discrete_contact_approximation="sap",
                                  contact_model=scenario.plant_config.contact_model)
    plant, scene_graph = AddMultibodyPlant(config, builder)
    add_environment(plant, scenario)
    carriage, box, slide, hinge, (cx, cy) = _add_box_rig(plant, scenario)
    tmp = None
    if sdf_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="qd_clutter_")
        sdf_dir = Path(tmp.name)
    bodies = add_objects(plant, list(objects), scenario, sdf_dir)
    plant.Finalize()

    # The box rig's schedule: hold upright while objects fall in, turn over, lift away.
    z0 = c.box_center_height
    t1 = c.fill_time
    t2 = t1 + c.turn_time
    t3 = t2 + c.lift_time
    times = [0.0, t1, t2, t2 + 0.3, t3]
    z = [z0, z0, z0, z0, z0 + 0.8]
    flip = [0.0, 0.0, np.pi, np.pi, np.pi]
    traj = PiecewisePolynomial.FirstOrderHold(times, np.vstack([z, flip]))
    source = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    # TrajectorySource outputs [q; qdot] which is the desired-state layout for both joints.
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(
        plant.GetModelInstanceByName("DefaultModelInstance")))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    slide.set_translation(plant_context, z0)
    hinge.set_angle(plant_context, 0.0)

    # Drop positions: a grid over the box opening, in layers.
    sx, sy, depth = c.box_inner_size
    per_layer = 4
    offsets = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], float) * 0.25 * np.array([sx, sy])
    for i, body in enumerate(bodies):
        layer, slot = divmod(i, per_layer)
        xy = offsets[slot] + rng.uniform(-0.01, 0.01, 2)
        zc = z0 - 0.5 * depth + c.drop_height + layer * c.drop_spacing
        rpy = RollPitchYaw(rng.uniform(-np.pi, np.pi, 3))
        plant.SetFreeBodyPose(plant_context, body,
                              RigidTransform(rpy, [cx + xy[0], cy + xy[1], zc]))
    simulator.Initialize()
    t_end = t3 + c.settle_time
    step = 0.05
    t = 0.0
    while t < t_end - 1e-9:
        t = min(t + step, t_end)
        simulator.AdvanceTo(t)
        if recorder is not None:
            recorder.set_time(t)
            recorder.log_body_poses({plant.get_body(b.index()).name():
                                     plant.EvalBodyPoseInWorld(plant_context, b).GetAsMatrix4()
                                     for b in bodies})
    poses = [plant.EvalBodyPoseInWorld(plant_context, b).GetAsMatrix4() for b in bodies]
    if tmp is not None:
        tmp.cleanup()
    return poses
