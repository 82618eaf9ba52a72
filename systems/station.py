"""The simulated station: UR5 + Robotiq 2F-85 + wrist depth camera + table + objects.

``MakeStation(scenario, objects, X_WO)`` returns a :class:`Station` whose ``diagram`` is one
Drake Diagram with named, exported ports, so that it composes into a caller's own diagram:

.. pydrake_system::
    name: station
    input_ports:
    - ur5.desired_state
    - gripper.command
    output_ports:
    - ur5.state
    - ur5.position
    - gripper.state
    - gripper.width
    - camera.depth_image
    - camera.X_WC
    - camera.point_cloud_W
    - body_poses
    - contact_results
    - query_object
    - plant_state

``ur5.desired_state`` (12): joint positions and velocities that the UR5's PD-controlled
actuators track (MultibodyPlant's own implicit PD under SAP), on top of gravity compensation
computed from a model of the arm with the gripper lumped on its flange. ``gripper.command`` (1):
the opening width, metres (0 closed, 0.085 open); the finger slide tracks it with the force
limit of ``scenario.gripper.force_limit``. ``camera.point_cloud_W``: a Drake ``PointCloud`` of
the wrist camera's depth image in W. ``gripper.width``: the measured opening, metres.

This module only wires the diagram: what the plant holds comes from :mod:`systems.scene`
(the robot and the scene's model files, the objects), the drives from :mod:`systems.drivers`,
the cloud from :mod:`systems.cloud_source`. ``Station.table`` is the table top as the loaded
table model has it (:func:`systems.scene.read_table_top`).
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from stack.geometry.cloud import Intrinsics
from stack.geometry.depth_noise import depth_noise
from stack.geometry.hand import HandGeometry, default_hand
from systems.cloud_source import DepthToPointCloud
from systems.drivers import (
    FingerStateToWidth,
    GravityCompensation,
    GripperCommandToDesiredState,
    SelectFirst,
    lumped_gripper_inertia,
    make_arm_control_plant,
    set_drive_gains,
)
from systems.scenario import Scenario
from systems.scene import (
    TableTop,
    add_objects,
    add_robot,
    add_scene,
    filter_gripper_wrist_collisions,
    make_parser,
    read_table_top,
)

RENDERER = "vtk"


@dataclasses.dataclass
class Station:
    """Handles on a built station. ``diagram`` is the composable Drake Diagram."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: object
    ur5: object  # ModelInstanceIndex
    gripper: object  # ModelInstanceIndex
    object_bodies: list
    objects: list  # stack.objects.ObjectModel, in the order of object_bodies
    hand: HandGeometry
    intrinsics: Intrinsics
    X_tool0_C: np.ndarray  # wrist camera pose in the flange frame
    X_base_G: np.ndarray  # grasp frame in the gripper's base frame
    table: TableTop  # the table top, read from the loaded table model
    sdf_dir: object  # keeps the objects' generated SDF files alive

    def object_poses(self, context) -> list[np.ndarray]:
        """X_WO of every object, 4x4, in the order of ``objects``."""
        plant_context = self.plant.GetMyContextFromRoot(context)
        return [self.plant.EvalBodyPoseInWorld(plant_context, b).GetAsMatrix4()
                for b in self.object_bodies]


def _add_overview_camera(builder, scene_graph, table: TableTop) -> None:
    """A fixed colour camera looking at the table from the front corner, for pictures of a run
    (exported as ``overview.color_image``)."""
    cx, cy = table.center_xy
    eye = np.array([cx + 0.75, cy - 0.65, table.z + 0.65])
    target = np.array([cx - 0.05, cy, table.z])
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X_WB = RigidTransform(RotationMatrix(np.column_stack([x, y, z])), eye)
    core = RenderCameraCore(RENDERER, CameraInfo(640, 480, np.deg2rad(55.0)), ClippingRange(0.05, 5.0),
                            RigidTransform())
    sensor = builder.AddNamedSystem("overview_camera", RgbdSensor(
        scene_graph.world_frame_id(), X_WB, ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(0.06, 4.9))))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    builder.ExportOutput(sensor.color_image_output_port(), "overview.color_image")


def MakeStation(scenario: Scenario, objects=(), X_WO=None, *, q_ur5=None) -> Station:
    """Builds the station diagram.

    Args:
      scenario: the scenario (plant config, scene, arm and gripper drive, camera).
      objects: ``stack.objects.ObjectModel`` s to add as free bodies.
      X_WO: their initial poses (4x4 each, W); default: stacked above the table.
      q_ur5: the arm's initial joint angles (default ``scenario.arm.q_home``).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    scene_graph.set_config(scenario.scene_graph_config)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    parser = make_parser(plant)

    # The robot, then the fixed scene (table < pedestal < floor), then the objects: this
    # order of registration is the order of contacts (geometry ids).
    ur5, gripper = add_robot(plant, parser)
    add_scene(plant, scenario, parser)
    sdf_dir = tempfile.TemporaryDirectory(prefix="qd_objects_")
    object_bodies = add_objects(plant, list(objects), scenario, Path(sdf_dir.name))

    # Joint-level drives: MultibodyPlant's implicit PD (SAP) with the scenario's gains.
    set_drive_gains(plant, ur5, gripper, scenario)
    hand = default_hand()

    plant.Finalize()
    filter_gripper_wrist_collisions(plant, scene_graph, ur5, gripper)
    table = read_table_top(plant, scene_graph)

    # Initial configuration.
    plant.SetDefaultPositions(ur5, np.asarray(q_ur5 if q_ur5 is not None else scenario.arm.q_home,
                                              float))
    if X_WO is not None:
        if len(X_WO) != len(object_bodies):
            raise ValueError(f"MakeStation: {len(object_bodies)} objects but {len(X_WO)} poses")
        for body, X in zip(object_bodies, X_WO):
            plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(np.asarray(X)))
    else:
        cx, cy = table.center_xy
        for i, body in enumerate(object_bodies):
            plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform([cx, cy, table.z + 0.1 + 0.12 * i]))

    # Gravity compensation from a model plant: tau_g(q) fed forward into the PD actuators.
    control_plant = make_arm_control_plant(lumped_gripper_inertia(plant, gripper))
    gravity = builder.AddNamedSystem("gravity_compensation", GravityCompensation(control_plant))
    builder.Connect(plant.get_state_output_port(ur5), gravity.get_input_port())
    builder.Connect(gravity.get_output_port(), plant.get_actuation_input_port(ur5))

    # Arm ports.
    builder.ExportInput(plant.get_desired_state_input_port(ur5), "ur5.desired_state")
    builder.ExportOutput(plant.get_state_output_port(ur5), "ur5.state")
    q_arm = builder.AddNamedSystem("ur5_position", SelectFirst(12, 6))
    builder.Connect(plant.get_state_output_port(ur5), q_arm.get_input_port())
    builder.ExportOutput(q_arm.get_output_port(), "ur5.position")

    # Gripper ports: width command -> finger slide desired state.
    cmd = builder.AddNamedSystem("gripper_command",
                                 GripperCommandToDesiredState(hand.max_aperture, hand.min_aperture))
    builder.Connect(cmd.get_output_port(), plant.get_desired_state_input_port(gripper))
    builder.ExportInput(cmd.get_input_port(), "gripper.command")
    builder.ExportOutput(plant.get_state_output_port(gripper), "gripper.state")
    width = builder.AddNamedSystem("gripper_width",
                                   FingerStateToWidth(hand.max_aperture, plant.num_positions(gripper)))
    builder.Connect(plant.get_state_output_port(gripper), width.get_input_port())
    builder.ExportOutput(width.get_output_port(), "gripper.width")

    # Wrist depth camera on the bracket.
    cam = scenario.camera
    K = Intrinsics.from_fov(cam.width, cam.height, cam.fov_x_deg)
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    camera_frame = plant.GetFrameByName("camera_optical", gripper)
    core = RenderCameraCore(RENDERER, CameraInfo(K.width, K.height, K.fx, K.fy, K.cx, K.cy),
                            ClippingRange(0.05, 5.0), RigidTransform())
    depth_camera = DepthRenderCamera(core, DepthRange(0.06, 4.0))
    sensor = builder.AddNamedSystem(
        "wrist_camera",
        RgbdSensor(plant.GetBodyFrameIdOrThrow(camera_frame.body().index()),
                   camera_frame.GetFixedPoseInBodyFrame(), depth_camera, show_window=False))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    builder.ExportOutput(sensor.depth_image_32F_output_port(), "camera.depth_image")
    builder.ExportOutput(sensor.body_pose_in_world_output_port(), "camera.X_WC")
    to_cloud = builder.AddNamedSystem(
        "depth_to_cloud", DepthToPointCloud(K, cam.depth_min, cam.depth_max, cam.depth_noise,
                                            scenario.random_seed, noise_model=depth_noise(cam.noise_model)))
    builder.Connect(sensor.depth_image_32F_output_port(), to_cloud.GetInputPort("depth_image"))
    builder.Connect(sensor.body_pose_in_world_output_port(), to_cloud.GetInputPort("X_WC"))
    builder.ExportOutput(to_cloud.get_output_port(), "camera.point_cloud_W")

    if scenario.overview_camera:
        _add_overview_camera(builder, scene_graph, table)

    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")

    diagram = builder.Build()
    diagram.set_name("station")

    plant_context = plant.CreateDefaultContext()
    # (Frame.CalcPose(context, M) is the pose of the frame in M.)
    X_tool0_C = camera_frame.CalcPose(plant_context, plant.GetFrameByName("tool0", ur5)).GetAsMatrix4()
    X_base_G = plant.GetFrameByName("grasp_frame", gripper).CalcPose(
        plant_context, plant.GetFrameByName("robotiq_base", gripper)).GetAsMatrix4()
    return Station(diagram=diagram, plant=plant, scene_graph=scene_graph, ur5=ur5, gripper=gripper,
                   object_bodies=object_bodies, objects=list(objects), hand=hand, intrinsics=K,
                   X_tool0_C=X_tool0_C, X_base_G=X_base_G, table=table, sdf_dir=sdf_dir)
