"""The 2F-85 model (robotiq_2f85.sdf) against the hand geometry the detector uses.

Every number is read back from the parsed MultibodyPlant / SceneGraph (shapes, poses, joints,
actuators), never from the SDF text, and compared with ``hand_geometry.yaml`` and
``wrist_camera.yaml``. Fast: one short coupler simulation, no contact.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml
from pydrake.geometry import Box, Cylinder, Role
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from models import MODELS_DIR, add_to_package_map
from stack.geometry.hand import HandGeometry

GRIPPER_DIR = MODELS_DIR / "robotiq_2f85"
SDF_PATH = GRIPPER_DIR / "robotiq_2f85.sdf"
CAMERA_FILE = GRIPPER_DIR / "wrist_camera.yaml"
Q_CLOSED = 0.0425  # m, left/right_finger_joint upper limit (pads touching)
TOL = 1e-9


def _load(time_step: float = 0.002):
    """Parses the gripper (strict: any parser warning is an error) and welds its base to W."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="sap"), builder)
    parser = Parser(plant)
    parser.SetStrictParsing()
    add_to_package_map(parser.package_map())
    instance, = parser.AddModels(str(SDF_PATH))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("robotiq_base", instance))
    plant.Finalize()
    return builder, plant, scene_graph, instance


@pytest.fixture(scope="module")
def model():
    builder, plant, scene_graph, instance = _load()
    diagram = builder.Build()
    return diagram, plant, scene_graph, instance


@pytest.fixture(scope="module")
def hand() -> HandGeometry:
    return HandGeometry.load(GRIPPER_DIR / "hand_geometry.yaml")


def _boxes_in_base(plant, scene_graph, instance, q: float) -> dict[str, np.ndarray]:
    """Axis-aligned bounds [[xmin, ymin, zmin], [xmax, ymax, zmax]] in robotiq_base of every
    proximity box of the gripper, keyed by geometry name (without the model scope), at joint
    position q for both fingers."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, instance, [q, q])
    inspector = scene_graph.model_inspector()
    base = plant.GetFrameByName("robotiq_base", instance)
    bounds = {}
    for body_index in plant.GetBodyIndices(instance):
        body = plant.get_body(body_index)
        X_BaseBody = plant.CalcRelativeTransform(context, base, body.body_frame())
        for gid in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body_index), Role.kProximity):
            shape = inspector.GetShape(gid)
            if not isinstance(shape, Box):
                continue
            X_BaseGeom = X_BaseBody @ inspector.GetPoseInFrame(gid)
            half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
            corners = np.array([X_BaseGeom @ (half * np.array(s))
                                for s in itertools.product((-1, 1), repeat=3)])
            name = inspector.GetName(gid).split("::")[-1]
            bounds[name] = np.array([corners.min(axis=0), corners.max(axis=0)])
    return bounds


def test_model_parses_with_the_names_the_station_uses(model):
    _, plant, _, instance = model
    assert plant.GetModelInstanceName(instance) == "robotiq_2f85"
    for frame in ("robotiq_base", "grasp_frame", "camera_optical", "left_finger", "right_finger"):
        assert plant.HasFrameNamed(frame, instance), f"frame {frame} missing from the 2F-85 model"
    for joint in ("left_finger_joint", "right_finger_joint"):
        assert plant.HasJointNamed(joint, instance), f"joint {joint} missing"
    assert plant.num_positions(instance) == 2


def test_pads_and_fingers_match_hand_geometry(model, hand):
    _, plant, scene_graph, instance = model
    open_ = _boxes_in_base(plant, scene_graph, instance, 0.0)
    for name in ("left_pad_collision", "right_pad_collision", "left_finger_collision",
                 "right_finger_collision", "palm_collision"):
        assert name in open_, f"proximity box {name} missing; have {sorted(open_)}"
    lp, rp = open_["left_pad_collision"], open_["right_pad_collision"]
    lf, rf = open_["left_finger_collision"], open_["right_finger_collision"]
    assert lp[0, 1] > 0 > rp[1, 1], "the left finger must be on +y of robotiq_base"

    np.testing.assert_allclose(lp[0, 1] - rp[1, 1], hand.max_aperture, atol=TOL,
                               err_msg="pad separation at q=0 != max_aperture")
    outer = max(lp[1, 1], lf[1, 1]) - min(rp[0, 1], rf[0, 1])
    np.testing.assert_allclose(outer, hand.outer_diameter, atol=TOL,
                               err_msg="outer faces at q=0 are not outer_diameter apart")
    for side, (pad, finger) in (("left", (lp, lf)), ("right", (rp, rf))):
        np.testing.assert_allclose(max(pad[1, 1], finger[1, 1]) - min(pad[0, 1], finger[0, 1]),
                                   hand.finger_width, atol=TOL,
                                   err_msg=f"{side} finger thickness != finger_width")
        for what, b in (("pad", pad), ("finger", finger)):
            np.testing.assert_allclose(b[1, 2] - b[0, 2], hand.finger_depth, atol=TOL,
                                       err_msg=f"{side} {what} length along z != finger_depth")
            np.testing.assert_allclose(b[1, 0] - b[0, 0], hand.hand_height, atol=TOL,
                                       err_msg=f"{side} {what} width along x != hand_height")
        assert pad[0, 1] < finger[0, 1] if side == "left" else pad[1, 1] > finger[1, 1], (
            f"the {side} pad is not on the inner face of its finger")

    closed = _boxes_in_base(plant, scene_graph, instance, Q_CLOSED)
    np.testing.assert_allclose(
        closed["left_pad_collision"][0, 1] - closed["right_pad_collision"][1, 1],
        hand.min_aperture, atol=TOL, err_msg="pad separation at q=0.0425 != min_aperture")
    q_half = 0.01
    half = _boxes_in_base(plant, scene_graph, instance, q_half)
    np.testing.assert_allclose(
        half["left_pad_collision"][0, 1] - half["right_pad_collision"][1, 1],
        0.085 - 2 * q_half, atol=TOL, err_msg="opening width != 0.085 - 2 q")

    palm = open_["palm_collision"]
    np.testing.assert_allclose(palm[1, 2] - palm[0, 2], hand.palm_depth, atol=TOL,
                               err_msg="palm box thickness != palm_depth")
    np.testing.assert_allclose(palm[1, 2], hand.z_tool0_to_G - hand.finger_depth / 2, atol=TOL,
                               err_msg="palm does not end where the fingers begin")
    np.testing.assert_allclose(palm[1, :2] - palm[0, :2], [hand.hand_height, hand.outer_diameter],
                               atol=TOL, err_msg="palm x/y extents != hand_height/outer_diameter")


def test_grasp_frame_is_the_centre_of_the_closing_region(model, hand):
    _, plant, scene_graph, instance = model
    context = plant.CreateDefaultContext()
    X_BG = plant.CalcRelativeTransform(context, plant.GetFrameByName("robotiq_base", instance),
                                       plant.GetFrameByName("grasp_frame", instance))
    np.testing.assert_allclose(X_BG.GetAsMatrix4(), hand.X_tool0_G(), atol=TOL,
                               err_msg="grasp_frame pose in robotiq_base != hand.X_tool0_G()")
    for q in (0.0, 0.02):
        b = _boxes_in_base(plant, scene_graph, instance, q)
        lp, rp = b["left_pad_collision"], b["right_pad_collision"]
        centre = [(lp[0, 0] + lp[1, 0]) / 2, (lp[0, 1] + rp[1, 1]) / 2, (lp[0, 2] + lp[1, 2]) / 2]
        np.testing.assert_allclose(centre, X_BG.translation(), atol=TOL,
                                   err_msg=f"grasp_frame is not midway between the pads at q={q}")


def test_body_parts_are_the_models_other_solids(model, hand):
    # Every proximity geometry of robotiq_base other than the palm (the chassis, the camera
    # bracket, the camera) is one of hand_geometry.yaml's body parts, with its shape, its
    # centre in G and its size, and the yaml lists no part the model lacks.
    _, plant, scene_graph, instance = model
    context = plant.CreateDefaultContext()
    inspector = scene_graph.model_inspector()
    base = plant.GetBodyByName("robotiq_base", instance)
    X_GBase = plant.CalcRelativeTransform(context, plant.GetFrameByName("grasp_frame", instance),
                                          base.body_frame())
    solids = {}
    for gid in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(base.index()), Role.kProximity):
        name = inspector.GetName(gid).split("::")[-1]
        if name == "palm_collision":
            continue
        X_GGeom = X_GBase @ inspector.GetPoseInFrame(gid)
        np.testing.assert_allclose(X_GGeom.rotation().matrix(), np.eye(3), atol=TOL,
                                   err_msg=f"{name} is turned in G: a body part's edges lie along G's axes")
        shape = inspector.GetShape(gid)
        if isinstance(shape, Box):
            solids[name] = ("box", X_GGeom.translation(), [shape.width(), shape.depth(), shape.height()])
        elif isinstance(shape, Cylinder):
            d = 2 * shape.radius()
            solids[name] = ("cylinder", X_GGeom.translation(), [d, d, shape.length()])
        else:
            pytest.fail(f"{name} is a {type(shape).__name__}: a body part is a box or a cylinder")
    assert len(solids) == 3 and len(hand.body) == len(solids), (sorted(solids), [p.name for p in hand.body])
    for name, (shape, centre, size) in solids.items():
        match = [p for p in hand.body if p.shape == shape and np.allclose(p.center, centre, atol=TOL)
                 and np.allclose(p.size, size, atol=TOL)]
        assert len(match) == 1, (f"{name}: no body part in hand_geometry.yaml is {shape} at {centre}, "
                                 f"size {size}")


def test_joints_actuator_and_mass(model):
    _, plant, _, instance = model
    left = plant.GetJointByName("left_finger_joint", instance)
    right = plant.GetJointByName("right_finger_joint", instance)
    for joint in (left, right):
        np.testing.assert_allclose([joint.position_lower_limits()[0], joint.position_upper_limits()[0]],
                                   [0.0, Q_CLOSED], err_msg=f"{joint.name()} limits != [0, 0.0425]")
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(instance)]
    assert [a.joint().name() for a in actuators] == ["left_finger_joint"], (
        "expected exactly one actuator, on left_finger_joint")
    actuator = actuators[0]
    assert actuator.has_controller(), "left_finger_joint actuator has no PD gains (drake:controller_gains)"
    gains = actuator.get_controller_gains()
    assert gains.p > 0 and gains.d > 0
    # The coupler splits the actuator force between the two pads (measured in
    # test_gripper_physics.py): both must be inside the datasheet's 20-235 N grip force.
    for force in (actuator.effort_limit(), actuator.effort_limit() / 2):
        assert 20.0 <= force <= 235.0, f"grip force {force} N outside the 2F-85's 20-235 N"
    # The PD saturates (full grip force) once the command is 2.5 mm or more past the contact.
    assert gains.p * 0.0025 >= actuator.effort_limit()
    assert plant.get_desired_state_input_port(instance).size() == 2

    base_mass = plant.GetBodyByName("robotiq_base", instance).default_mass()
    total = sum(plant.get_body(i).default_mass() for i in plant.GetBodyIndices(instance))
    assert 0.78 <= base_mass <= 1.0, f"base mass {base_mass} kg (datasheet 0.78 + camera)"
    assert 0.85 <= total <= 1.1, f"total gripper mass {total} kg is implausible"


def test_pads_are_compliant_hydroelastic(model):
    """Compliant pads, as stiff at the surface as a 4 mm rubber pad at 2e6 Pa, whose pressure keeps
    growing across the whole finger: a compliant box's pressure stops growing at its mid-plane,
    and a 4 mm box let held objects pivot out once an edge reached 2 mm (README.md, "Contact")."""
    _, plant, scene_graph, instance = model
    inspector = scene_graph.model_inspector()
    pads = [g for g in inspector.GetAllGeometryIds(Role.kProximity)
            if inspector.GetName(g).endswith("_pad_collision")]
    assert len(pads) == 2
    boxes = _boxes_in_base(plant, scene_graph, instance, 0.0)
    for gid in pads:
        props = inspector.GetProximityProperties(gid)
        assert props.HasProperty("hydroelastic", "compliance_type")
        modulus = props.GetProperty("hydroelastic", "hydroelastic_modulus")
        name = inspector.GetName(gid).split("::")[-1]
        pad = boxes[name]
        finger = boxes[name.replace("_pad_", "_finger_")]
        thickness = pad[1, 1] - pad[0, 1]
        span = max(pad[1, 1], finger[1, 1]) - min(pad[0, 1], finger[0, 1])
        np.testing.assert_allclose(thickness, span, atol=TOL,
                                   err_msg=f"{name}'s compliant box does not span the finger")
        stiffness = modulus / (0.5 * thickness)
        assert 5e8 <= stiffness <= 2e9, f"{name}: surface stiffness {stiffness:.3g} Pa/m ({modulus} Pa)"
        friction = props.GetProperty("material", "coulomb_friction")
        np.testing.assert_allclose([friction.static_friction(), friction.dynamic_friction()],
                                   [1.0, 1.0], err_msg="pad friction")


def test_right_finger_follows_the_left_one():
    """The drake:mimic coupler (SAP): command the left finger only; the right one follows."""
    builder, plant, _, instance = _load(time_step=0.005)
    q_desired = 0.02
    command = builder.AddSystem(ConstantVectorSource([q_desired, 0.0]))
    builder.Connect(command.get_output_port(), plant.get_desired_state_input_port(instance))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    left = plant.GetJointByName("left_finger_joint", instance)
    right = plant.GetJointByName("right_finger_joint", instance)
    for t in (0.1, 0.3, 2.0):
        simulator.AdvanceTo(t)
        q_left, q_right = left.get_translation(plant_context), right.get_translation(plant_context)
        assert q_left > 1e-3, f"left finger did not move by t={t}: PD actuator off?"
        np.testing.assert_allclose(q_right, q_left, atol=1e-5,
                                   err_msg=f"right finger does not follow the left at t={t}")
    np.testing.assert_allclose(q_left, q_desired, atol=2e-4, err_msg="left finger missed its command")


def _camera():
    with open(CAMERA_FILE) as f:
        camera = yaml.safe_load(f)
    assert set(camera) == {"width", "height", "fov_x_deg", "depth_min", "depth_max", "parent_frame"}
    return camera


def _project(camera, p_C: np.ndarray) -> np.ndarray:
    """Pinhole projection (Drake camera convention) of points (N, 3) in C to pixels (N, 2)."""
    fx = camera["width"] / 2 / np.tan(np.radians(camera["fov_x_deg"]) / 2)
    return np.column_stack([fx * p_C[:, 0] / p_C[:, 2] + camera["width"] / 2,
                            fx * p_C[:, 1] / p_C[:, 2] + camera["height"] / 2])


def _in_image(camera, p_C: np.ndarray) -> np.ndarray:
    uv = _project(camera, p_C)
    return ((p_C[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera["width"])
            & (uv[:, 1] >= 0) & (uv[:, 1] < camera["height"]))


def test_wrist_camera_sees_under_the_gripper_not_the_fingers(model, hand):
    _, plant, scene_graph, instance = model
    camera = _camera()
    assert (camera["width"], camera["height"]) == (640, 480)
    assert 55 <= camera["fov_x_deg"] <= 60
    assert 0 < camera["depth_min"] < 0.3 < 1.0 < camera["depth_max"]
    scope, frame_name = camera["parent_frame"].split("::")
    assert scope == "robotiq_2f85" and plant.HasFrameNamed(frame_name, instance)

    context = plant.CreateDefaultContext()
    X_BC = plant.CalcRelativeTransform(context, plant.GetFrameByName("robotiq_base", instance),
                                       plant.GetFrameByName(frame_name, instance))
    offset = np.linalg.norm(X_BC.translation()[:2])
    assert 0.06 <= offset <= 0.09, f"camera {offset} m from the approach axis"
    view_tilt = np.degrees(np.arccos(X_BC.rotation().matrix()[2, 2]))
    assert view_tilt <= 10, f"camera looks {view_tilt} deg away from the approach direction"

    X_CB = X_BC.inverse()
    # Table points straight under the hand, 0.30-0.50 m from the flange: in view.
    for z in (0.30, 0.40, 0.50):
        p_C = (X_CB @ np.array([[0.0, 0.0, z]]).T).T
        assert _in_image(camera, p_C).all(), f"the approach axis at {z} m is out of the image"
    # Finger boxes, open and closed: out of view.
    for q in (0.0, Q_CLOSED):
        for name, b in _boxes_in_base(plant, scene_graph, instance, q).items():
            if "finger" not in name and "pad" not in name:
                continue
            # A grid through the box (corners alone could miss an edge crossing the view).
            grid = np.array(list(itertools.product(*(np.linspace(b[0, i], b[1, i], 7)
                                                     for i in range(3)))))
            p_C = (X_CB @ grid.T).T
            assert not _in_image(camera, p_C).any(), f"{name} is in the camera's view at q={q}"
