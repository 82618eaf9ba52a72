"""Physics of the 2F-85 model: a closed grasp holds a 0.5 kg object under gravity.

The gripper is welded in the world pointing down (approach = -z_W). The object starts centred
in the closing region with its weight cancelled by an applied force (the docs/DESIGN.md trial:
"gravity off, close, gravity on"), the fingers close on a position command, then the force is
removed and the object must stay put. SAP + hydroelastic contact (compliant pads against a
rigid-hydroelastic object), as the station runs it.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import AddRigidHydroelasticProperties, Box, Cylinder, ProximityProperties, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from models import MODELS_DIR, add_to_package_map

SDF_PATH = MODELS_DIR / "robotiq_2f85" / "robotiq_2f85.sdf"
OBJECT_MASS = 0.5          # kg (docs/DESIGN.md physics trials)
TIME_STEP = 0.002          # s, the physics trials' step until 2026-12-17
# ... and the steps the loop and the physics trials use now (systems.scenario,
# systems.physics_trial.TrialConfig): the grasp must hold the same at each
TIME_STEPS = (TIME_STEP, 0.004, 0.005)
T_CLOSE = 1.0              # s, fingers close with the object's weight cancelled
T_END = 2.0                # s, then 1 s with gravity on the object
Z_GRASP_W = 0.35           # m, height of the grasp frame above the world origin
CLOSED_Q = 0.0425          # m, the fully-closed command for left_finger_joint


@dataclasses.dataclass
class GraspOutcome:
    """What one simulated grasp did; lengths in metres, forces in newtons."""
    slip_z: float               # object drop after gravity came on (+ = down)
    drift: float                # |object displacement| after gravity came on
    tilt_rad: float             # object rotation after gravity came on
    q_left: float
    q_right: float
    penetration: float          # (object half width) - (pad inner face to centre), deepest pad
    pad_force_left: float       # squeeze force on the object from each pad (along the closing axis)
    pad_force_right: float
    rtf: float                  # simulated seconds per wall-clock second


def _run_grasp(shape, half_width: float, time_step: float = TIME_STEP, *,
               near_rigid_threshold: float = 1.0) -> GraspOutcome:
    """Closes on ``shape`` with its weight cancelled until T_CLOSE, then holds it under gravity
    until T_END (SAP's ``near_rigid_threshold``: Drake's default, or the loop's)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="sap",
                             contact_model="hydroelastic_with_fallback",
                             sap_near_rigid_threshold=near_rigid_threshold), builder)
    parser = Parser(plant)
    add_to_package_map(parser.package_map())
    gripper, = parser.AddModels(str(SDF_PATH))
    # Base +z (approach) points down, so G sits Z_GRASP_W above the world origin.
    X_WB = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, Z_GRASP_W + 0.150])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("robotiq_base", gripper), X_WB)

    obj_instance = plant.AddModelInstance("object")
    obj = plant.AddRigidBody("object", obj_instance,
                             SpatialInertia.SolidBoxWithMass(OBJECT_MASS, 0.05, 0.05, 0.05)
                             if isinstance(shape, Box) else
                             SpatialInertia.SolidCylinderWithMass(OBJECT_MASS, shape.radius(),
                                                                  shape.length(), [0, 0, 1]))
    props = ProximityProperties()
    AddRigidHydroelasticProperties(0.005, props)
    props.AddProperty("material", "coulomb_friction", CoulombFriction(1.0, 1.0))
    # Cylinder axis along x_W (= x_G): a lying cylinder grasped from above.
    X_OS = RigidTransform() if isinstance(shape, Box) else RigidTransform(
        RotationMatrix.MakeYRotation(np.pi / 2), [0, 0, 0])
    plant.RegisterCollisionGeometry(obj, X_OS, shape, "object_collision", props)
    plant.Finalize()

    command = builder.AddSystem(ConstantVectorSource([CLOSED_Q, 0.0]))
    builder.Connect(command.get_output_port(), plant.get_desired_state_input_port(gripper))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    X_WO0 = RigidTransform([0.0, 0.0, Z_GRASP_W])
    plant.SetFreeBodyPose(plant_context, obj, X_WO0)
    weight = OBJECT_MASS * 9.81
    antigravity = ExternallyAppliedSpatialForce()
    antigravity.body_index = obj.index()
    antigravity.p_BoBq_B = np.zeros(3)
    antigravity.F_Bq_W = SpatialForce(np.zeros(3), [0.0, 0.0, weight])
    force_port = plant.get_applied_spatial_force_input_port()
    force_port.FixValue(plant_context, AbstractValue.Make([antigravity]))

    wall0 = time.perf_counter()
    simulator.AdvanceTo(T_CLOSE)
    X_WO_closed = plant.EvalBodyPoseInWorld(plant_context, obj)
    antigravity.F_Bq_W = SpatialForce(np.zeros(3), np.zeros(3))  # gravity on
    force_port.FixValue(plant_context, AbstractValue.Make([antigravity]))
    simulator.AdvanceTo(T_END)
    wall = time.perf_counter() - wall0

    X_WO = plant.EvalBodyPoseInWorld(plant_context, obj)
    dp = X_WO.translation() - X_WO_closed.translation()
    tilt = (X_WO_closed.rotation().inverse() @ X_WO.rotation()).ToAngleAxis().angle()
    q_left = plant.GetJointByName("left_finger_joint", gripper).get_translation(plant_context)
    q_right = plant.GetJointByName("right_finger_joint", gripper).get_translation(plant_context)

    # Squeeze force per pad: the contact force on the object from each pad, along y_W.
    inspector = scene_graph.model_inspector()
    pad_ids = {}
    for side in ("left", "right"):
        body = plant.GetBodyByName(f"{side}_finger", gripper)
        for gid in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity):
            if inspector.GetName(gid).endswith(f"{side}_pad_collision"):
                pad_ids[gid] = side
    forces = {"left": 0.0, "right": 0.0}
    results = plant.get_contact_results_output_port().Eval(plant_context)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        # F_Ac_W acts on the body of geometry M; flip it when the pad is N.
        for gid, sign in ((surface.id_M(), 1.0), (surface.id_N(), -1.0)):
            if gid in pad_ids:
                forces[pad_ids[gid]] += abs(sign * info.F_Ac_W().translational()[1])

    # The pads' inner faces are at +-(0.0425 - q) from the grasp axis (y_W = -y_B here).
    gap_left = 0.0425 - q_left
    gap_right = 0.0425 - q_right
    offset_y = X_WO.translation()[1]
    penetration = max(half_width - (gap_left + offset_y), half_width - (gap_right - offset_y))
    return GraspOutcome(slip_z=-dp[2], drift=float(np.linalg.norm(dp)), tilt_rad=tilt,
                        q_left=q_left, q_right=q_right, penetration=penetration,
                        pad_force_left=forces["left"], pad_force_right=forces["right"],
                        rtf=T_END / wall)


OBJECTS = {
    "box_5cm": (Box(0.05, 0.05, 0.05), 0.025),
    "cylinder_3cm": (Cylinder(0.015, 0.08), 0.015),
}


def _loop_plant():
    from systems.scenario import Scenario  # the loop's own plant settings (step, SAP's threshold)

    c = Scenario().plant_config
    return c.time_step, c.sap_near_rigid_threshold


# (time step, SAP's near-rigid threshold): Drake's default threshold at each step, and the loop's
PLANTS = [(ts, 1.0) for ts in TIME_STEPS] + [_loop_plant()]


@pytest.mark.parametrize("time_step,near_rigid", PLANTS)
@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_closed_gripper_holds_half_kilo_object(name, time_step, near_rigid):
    shape, half_width = OBJECTS[name]
    out = _run_grasp(shape, half_width, time_step, near_rigid_threshold=near_rigid)
    print(f"\n{name}: slip {out.drift * 1e3:.3f} mm, tilt {np.degrees(out.tilt_rad):.3f} deg, "
          f"q {out.q_left:.5f}/{out.q_right:.5f} m, penetration {out.penetration * 1e3:.2f} mm, "
          f"pad force {out.pad_force_left:.1f}/{out.pad_force_right:.1f} N, "
          f"real-time factor {out.rtf:.1f}")
    np.testing.assert_allclose(out.q_right, out.q_left, atol=5e-4,
                               err_msg="the right finger does not follow the left (coupler)")
    np.testing.assert_allclose(0.085 - out.q_left - out.q_right, 2 * half_width, atol=2e-3,
                               err_msg="the fingers did not close on the object")
    assert out.drift < 3e-3, f"{name} moved {out.drift * 1e3:.2f} mm once gravity came on"
    assert out.tilt_rad < np.radians(3.0), f"{name} turned {np.degrees(out.tilt_rad):.2f} deg"
    assert out.penetration < 1e-3, f"pads sank {out.penetration * 1e3:.2f} mm into {name}"
    # 100 N at the actuator, halved by the coupler between the two pads.
    for side, f in (("left", out.pad_force_left), ("right", out.pad_force_right)):
        assert 20.0 <= f <= 235.0, f"{side} pad squeezes {name} with {f:.1f} N, outside 20-235 N"
        np.testing.assert_allclose(f, 50.0, rtol=0.1, err_msg=f"{side} pad force is not ~50 N")
