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
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    Box,
    ClippingRange,
    CollisionFilterDeclaration,
    DepthRange,
    DepthRenderCamera,
    GeometrySet,
    MakeRenderEngineVtk,
    ProximityProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    AddRigidHydroelasticProperties,
    AddCompliantHydroelasticProperties,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import PdControllerGains, SpatialInertia
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, RgbdSensor
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.common.value import Value

import models
from stack.motion import ur5 as ur5_kinematics
from stack.geometry.cloud import Intrinsics, depth_to_points, transform_points
from stack.geometry.hand import HandGeometry, default_hand
from systems.scenario import Scenario

UR5_URL = "package://qd_models/ur5/ur5.urdf"
GRIPPER_URL = "package://qd_models/robotiq_2f85/robotiq_2f85.sdf"
GRIPPER_JOINT = "left_finger_joint"
RENDERER = "vtk"


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves ``package://qd_models``."""
    parser = Parser(plant)
    models.add_to_package_map(parser.package_map())
    return parser


def _proximity(friction: float, hydro: str = "none", modulus: float = 1e7) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(friction, friction), properties=props)
    if hydro == "rigid":
        AddRigidHydroelasticProperties(resolution_hint=0.02, properties=props)
    elif hydro == "compliant":
        AddCompliantHydroelasticProperties(resolution_hint=0.02, hydroelastic_modulus=modulus,
                                           properties=props)
    return props


def add_environment(plant: MultibodyPlant, scenario: Scenario) -> None:
    """The table (compliant top, so objects rest on hydroelastic patches), the robot's
    pedestal and the floor that catches dropped objects, all fixed to the world."""
    t = scenario.table
    world = plant.world_body()
    sx, sy = t.size_xy
    X_WT = RigidTransform([t.center_xy[0], t.center_xy[1], -0.5 * t.thickness])
    table = Box(sx, sy, t.thickness)
    plant.RegisterCollisionGeometry(world, X_WT, table, "table",
                                    _proximity(t.friction, "compliant", 1e7))
    plant.RegisterVisualGeometry(world, X_WT, table, "table_visual", np.array([0.55, 0.4, 0.3, 1.0]))
    ped = Box(0.16, 0.16, t.height)
    X_WP = RigidTransform([0.0, 0.0, -0.5 * t.height - 0.001])
    plant.RegisterCollisionGeometry(world, X_WP, ped, "pedestal", _proximity(0.5))
    plant.RegisterVisualGeometry(world, X_WP, ped, "pedestal_visual", np.array([0.3, 0.3, 0.3, 1.0]))
    # A thick slab rather than a HalfSpace (which Drake warns about for deformable contact).
    X_WF = RigidTransform([0.0, 0.0, -t.height - 0.05])
    floor = Box(6.0, 6.0, 0.1)
    plant.RegisterCollisionGeometry(world, X_WF, floor, "floor", _proximity(0.8))
    plant.RegisterVisualGeometry(world, X_WF, floor, "floor_visual", np.array([0.85, 0.85, 0.85, 1.0]))


def add_objects(plant: MultibodyPlant, objects, scenario: Scenario, sdf_dir: Path) -> list:
    """Adds each ObjectModel as a free body; returns their bodies, in order."""
    bodies = []
    if not objects:
        return bodies
    from stack.objects import write_sdf

    parser = make_parser(plant)
    o = scenario.objects
    for obj in objects:
        sdf = write_sdf(obj, sdf_dir, friction=o.friction, hydroelastic=o.hydroelastic,
                        hydroelastic_modulus=o.hydroelastic_modulus)
        (instance,) = parser.AddModels(str(sdf))
        body_indices = plant.GetBodyIndices(instance)
        bodies.append(plant.get_body(body_indices[0]))
    return bodies


def _actuators(plant, instance) -> list:
    """The joint actuators of a model instance (works before Finalize, unlike
    GetJointActuatorIndices(instance))."""
    return [plant.get_joint_actuator(k) for k in plant.GetJointActuatorIndices()
            if plant.get_joint_actuator(k).model_instance() == instance]


def filter_gripper_wrist_collisions(plant, scene_graph, ur5, gripper, context=None) -> None:
    """The gripper is bolted to the flange: its geometry may touch the wrist links by design,
    so collisions between the gripper and the three wrist links are filtered out."""
    wrist = GeometrySet()
    for name in ("wrist_1_link", "wrist_2_link", "wrist_3_link"):
        wrist.Add(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name, ur5)))
    hand = GeometrySet()
    for b in plant.GetBodyIndices(gripper):
        hand.Add(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    manager = (scene_graph.collision_filter_manager() if context is None
               else scene_graph.collision_filter_manager(context))
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(wrist, hand))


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
    sdf_dir: object  # keeps the objects' generated SDF files alive

    def object_poses(self, context) -> list[np.ndarray]:
        """X_WO of every object, 4x4, in the order of ``objects``."""
        plant_context = self.plant.GetMyContextFromRoot(context)
        return [self.plant.EvalBodyPoseInWorld(plant_context, b).GetAsMatrix4()
                for b in self.object_bodies]


class GripperCommandToDesiredState(LeafSystem):
    """Opening width command (m) -> desired [q, v] of the finger slide.

    .. pydrake_system::
        name: GripperCommandToDesiredState
        input_ports:
        - width
        output_ports:
        - desired_state
    """

    def __init__(self, max_aperture: float, min_aperture: float = 0.0):
        super().__init__()
        self._max = max_aperture
        self._min = min_aperture
        self._width = self.DeclareVectorInputPort("width", 1)
        self.DeclareVectorOutputPort("desired_state", 2, self._calc)

    def _calc(self, context, output):
        w = float(np.clip(self._width.Eval(context)[0], self._min, self._max))
        output.SetFromVector([0.5 * (self._max - w), 0.0])


class FingerStateToWidth(LeafSystem):
    """Gripper state -> measured opening width (m)."""

    def __init__(self, max_aperture: float, num_positions: int):
        super().__init__()
        self._max = max_aperture
        self._state = self.DeclareVectorInputPort("gripper_state", 2 * num_positions)
        self.DeclareVectorOutputPort("width", 1, self._calc)

    def _calc(self, context, output):
        q = self._state.Eval(context)[0]
        output.SetFromVector([self._max - 2.0 * q])


class GravityCompensation(LeafSystem):
    """Arm state -> the joint torques that hold the arm against gravity, from a model plant.

    .. pydrake_system::
        name: GravityCompensation
        input_ports:
        - ur5.state
        output_ports:
        - tau_g

    Owns its model plant (Drake's InverseDynamics only borrows one, which a Python caller
    can free too early).
    """

    def __init__(self, control_plant: MultibodyPlant):
        super().__init__()
        self._plant = control_plant
        self._context = control_plant.CreateDefaultContext()
        n = control_plant.num_positions()
        self._state = self.DeclareVectorInputPort("ur5.state", 2 * n)
        self.DeclareVectorOutputPort("tau_g", n, self._calc)

    def _calc(self, context, output):
        self._plant.SetPositions(self._context, self._state.Eval(context)[: self._plant.num_positions()])
        output.SetFromVector(-self._plant.CalcGravityGeneralizedForces(self._context))


class SelectFirst(LeafSystem):
    """Keeps the first n entries of a vector (arm state -> arm positions)."""

    def __init__(self, size: int, n: int):
        super().__init__()
        self._in = self.DeclareVectorInputPort("u", size)
        self.DeclareVectorOutputPort("y", n, lambda c, o: o.SetFromVector(self._in.Eval(c)[:n]))


class DepthToPointCloud(LeafSystem):
    """Wrist camera depth image + camera pose -> point cloud in W.

    .. pydrake_system::
        name: DepthToPointCloud
        input_ports:
        - depth_image
        - X_WC
        output_ports:
        - point_cloud_W

    Wraps :func:`stack.geometry.cloud.depth_to_points`; optional depth noise is seeded by the
    scenario's seed and the time of the picture, so runs repeat.
    """

    def __init__(self, intrinsics: Intrinsics, depth_min: float, depth_max: float,
                 noise_std: float = 0.0, seed: int = 0):
        super().__init__()
        self._K = intrinsics
        self._range = (depth_min, depth_max)
        self._noise = noise_std
        self._seed = seed
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", Value(ImageDepth32F(intrinsics.width, intrinsics.height)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", Value(RigidTransform()))
        self.DeclareAbstractOutputPort("point_cloud_W", lambda: Value(PointCloud(0)), self._calc)

    def _calc(self, context, output):
        depth = self._depth.Eval(context).data
        rng = np.random.default_rng([self._seed, int(round(context.get_time() * 1000))])
        p_C = depth_to_points(depth, self._K, depth_min=self._range[0], depth_max=self._range[1],
                              noise_std=self._noise, rng=rng)
        p_W = transform_points(self._X_WC.Eval(context).GetAsMatrix4(), p_C)
        cloud = PointCloud(len(p_W), Fields(BaseField.kXYZs))
        cloud.mutable_xyzs()[:] = p_W.T
        output.set_value(cloud)


def _lumped_gripper_inertia(plant: MultibodyPlant, gripper) -> SpatialInertia:
    """Spatial inertia of all gripper bodies about tool0's origin, in tool0, at the default
    (open) configuration."""
    context = plant.CreateDefaultContext()
    tool0 = plant.GetFrameByName("tool0")
    return plant.CalcSpatialInertia(context, tool0, plant.GetBodyIndices(gripper))


def _add_overview_camera(builder, scene_graph, scenario: Scenario) -> None:
    """A fixed colour camera looking at the table from the front corner, for pictures of a run
    (exported as ``overview.color_image``)."""
    from pydrake.geometry import ColorRenderCamera

    cx, cy = scenario.table.center_xy
    eye = np.array([cx + 0.75, cy - 0.65, 0.65])
    target = np.array([cx - 0.05, cy, 0.0])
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


def make_arm_control_plant(M_tool0_gripper: SpatialInertia) -> MultibodyPlant:
    """The UR5 with the gripper lumped into one rigid body on its flange: the model that
    gravity compensation uses (it never sees the objects)."""
    plant = MultibodyPlant(0.0)
    parser = make_parser(plant)
    (ur5,) = parser.AddModels(url=UR5_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", ur5))
    body = plant.AddRigidBody("gripper_lumped", ur5, M_tool0_gripper)
    plant.WeldFrames(plant.GetFrameByName("tool0", ur5), body.body_frame())
    plant.Finalize()
    return plant


def MakeStation(scenario: Scenario, objects=(), X_WO=None, *, q_ur5=None) -> Station:
    """Builds the station diagram.

    Args:
      scenario: the scenario (plant config, table, arm and gripper drive, camera).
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

    (ur5,) = parser.AddModels(url=UR5_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", ur5))
    (gripper,) = parser.AddModels(url=GRIPPER_URL)
    plant.WeldFrames(plant.GetFrameByName("tool0", ur5),
                     plant.GetFrameByName("robotiq_base", gripper))
    add_environment(plant, scenario)

    sdf_dir = tempfile.TemporaryDirectory(prefix="qd_objects_")
    object_bodies = add_objects(plant, list(objects), scenario, Path(sdf_dir.name))

    # Joint-level drives: MultibodyPlant's implicit PD (SAP) with the scenario's gains.
    arm = scenario.arm
    actuators = {a.joint().name(): a for a in _actuators(plant, ur5)}
    for i, name in enumerate(ur5_kinematics.JOINT_NAMES):
        actuators[name].set_controller_gains(PdControllerGains(p=arm.kp[i], d=arm.kd[i]))
    hand = default_hand()
    for a in _actuators(plant, gripper):
        a.set_controller_gains(PdControllerGains(p=scenario.gripper.kp, d=scenario.gripper.kd))
        a.set_effort_limit(scenario.gripper.force_limit)

    plant.Finalize()
    filter_gripper_wrist_collisions(plant, scene_graph, ur5, gripper)

    # Initial configuration.
    plant.SetDefaultPositions(ur5, np.asarray(q_ur5 if q_ur5 is not None else arm.q_home, float))
    if X_WO is not None:
        if len(X_WO) != len(object_bodies):
            raise ValueError(f"MakeStation: {len(object_bodies)} objects but {len(X_WO)} poses")
        for body, X in zip(object_bodies, X_WO):
            plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(np.asarray(X)))
    else:
        cx, cy = scenario.table.center_xy
        for i, body in enumerate(object_bodies):
            plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform([cx, cy, 0.1 + 0.12 * i]))

    # Gravity compensation from a model plant: tau_g(q) fed forward into the PD actuators.
    control_plant = make_arm_control_plant(_lumped_gripper_inertia(plant, gripper))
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
                                            scenario.random_seed))
    builder.Connect(sensor.depth_image_32F_output_port(), to_cloud.GetInputPort("depth_image"))
    builder.Connect(sensor.body_pose_in_world_output_port(), to_cloud.GetInputPort("X_WC"))
    builder.ExportOutput(to_cloud.get_output_port(), "camera.point_cloud_W")

    if scenario.overview_camera:
        _add_overview_camera(builder, scene_graph, scenario)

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
                   X_tool0_C=X_tool0_C, X_base_G=X_base_G, sdf_dir=sdf_dir)
