"""Dense clutter the way the paper made it: objects dropped into a box, the box turned over
on the table and lifted away, the objects left to settle.

This runs in a diagram of its own (the scene's models: table, pedestal, floor; the box rig of
``models/scene/clutter_box.sdf``; the objects; no robot), and hands the settled object poses
to the station. :func:`dump_outcome` sorts the settled poses: on the table, fallen off, or
still in the lifted box.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from stack.pick.judge import object_on_table
from systems.scenario import Scenario
from systems.scene import (
    TableTop,
    add_clutter_box,
    add_objects,
    add_scene,
    box_inner_size,
    make_parser,
    table_top,
)

#: An object whose origin ends higher than this above the table top (m) after the dump stayed
#: in the lifted box, wedged between its walls (the box is lifted by 0.8 m; its opening ends
#: about 0.89 m up, its centre 0.97 m). No object resting on the table or on another reaches it
#: (the largest are 17 cm long). On clutter seed 185 a book stayed in the box at 0.89 m; counted
#: as on the table, it fell onto it at 3.9 m/s when the round began, bounced off spinning, and
#: the simulation diverged at 0.7 s with no attempt made (tools/dump_box_check.py: 7 of 70 dumps).
IN_BOX_HEIGHT = 0.4


def make_clutter(scenario: Scenario, objects, rng: np.random.Generator, *, recorder=None,
                 sdf_dir: Path | None = None) -> list[np.ndarray]:
    """Simulates the box-dump and returns each object's settled pose X_WO (4x4).

    Objects that bounce off the table, or stay in the lifted box, are returned where they are;
    the caller decides what counts as placed (:func:`dump_outcome`).
    """
    c = scenario.clutter
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=c.time_step, discrete_contact_approximation="sap",
                                  contact_model=scenario.plant_config.contact_model)
    plant, scene_graph = AddMultibodyPlant(config, builder)
    # The same scene models as the station's, then the box rig (models/scene/clutter_box.sdf:
    # an open box on a vertical slide and a hinge about x, both PD-driven), then the objects.
    parser = make_parser(plant)
    add_scene(plant, scenario, parser)
    box = add_clutter_box(plant, scenario, parser)
    slide = plant.GetJointByName("box_lift", box)
    hinge = plant.GetJointByName("box_flip", box)
    sx, sy, depth = box_inner_size(plant, scene_graph, box)
    top = table_top(scenario)
    cx, cy = top.center_xy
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
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(box))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    slide.set_translation(plant_context, z0)
    hinge.set_angle(plant_context, 0.0)

    # Drop positions: a grid over the box opening, in layers.
    per_layer = 4
    offsets = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], float) * 0.25 * np.array([sx, sy])
    for i, body in enumerate(bodies):
        layer, slot = divmod(i, per_layer)
        xy = offsets[slot] + rng.uniform(-0.01, 0.01, 2)
        zc = top.z + z0 - 0.5 * depth + c.drop_height + layer * c.drop_spacing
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


def dump_outcome(X_WO, top: TableTop) -> list[str]:
    """Where each settled object of a dump is: ``"table"`` (above the table top's footprint and
    lower than :data:`IN_BOX_HEIGHT` above it: placed), ``"box"`` (above the footprint, higher:
    still in the lifted box) or ``"off"`` (fell off the table: outside the footprint, or more
    than 5 cm below z = 0, :func:`stack.pick.judge.object_on_table`, which assumes the table top
    at z = 0 as the scene does)."""
    out = []
    for X in X_WO:
        if not object_on_table(X, top.center_xy, top.size_xy):
            out.append("off")
        else:
            out.append("box" if np.asarray(X)[2, 3] - top.z > IN_BOX_HEIGHT else "table")
    return out
