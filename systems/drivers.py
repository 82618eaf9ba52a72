"""The station's drives: the systems between its exported ports and the plant's actuation.

* the UR5: MultibodyPlant's own PD actuators (SAP) track ``ur5.desired_state``; on top,
  :class:`GravityCompensation` feeds forward the torques that hold the arm against gravity,
  computed from :func:`make_arm_control_plant` (the arm with the gripper lumped on its flange);
* the 2F-85: :class:`GripperCommandToDesiredState` turns an opening width into the finger
  slide's desired state, :class:`FingerStateToWidth` turns the finger state back into the
  measured width;
* :func:`set_drive_gains`: the scenario's PD gains and the gripper's force limit on the
  plant's actuators.
"""
from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PdControllerGains, SpatialInertia
from pydrake.systems.framework import LeafSystem

from stack.motion import ur5 as ur5_kinematics
from systems.scenario import Scenario
from systems.scene import UR5_URL, make_parser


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


def lumped_gripper_inertia(plant: MultibodyPlant, gripper) -> SpatialInertia:
    """Spatial inertia of all gripper bodies about tool0's origin, in tool0, at the default
    (open) configuration."""
    context = plant.CreateDefaultContext()
    tool0 = plant.GetFrameByName("tool0")
    return plant.CalcSpatialInertia(context, tool0, plant.GetBodyIndices(gripper))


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


def _actuators(plant, instance) -> list:
    """The joint actuators of a model instance (works before Finalize, unlike
    GetJointActuatorIndices(instance))."""
    return [plant.get_joint_actuator(k) for k in plant.GetJointActuatorIndices()
            if plant.get_joint_actuator(k).model_instance() == instance]


def set_drive_gains(plant: MultibodyPlant, ur5, gripper, scenario: Scenario) -> None:
    """Joint-level drives, before Finalize: the scenario's PD gains on the UR5's actuators
    (``arm.kp``, ``arm.kd``), and on the finger slide its gains and force limit
    (``gripper.kp``, ``gripper.kd``, ``gripper.force_limit``), replacing the models' own."""
    arm = scenario.arm
    actuators = {a.joint().name(): a for a in _actuators(plant, ur5)}
    for i, name in enumerate(ur5_kinematics.JOINT_NAMES):
        actuators[name].set_controller_gains(PdControllerGains(p=arm.kp[i], d=arm.kd[i]))
    for a in _actuators(plant, gripper):
        a.set_controller_gains(PdControllerGains(p=scenario.gripper.kp, d=scenario.gripper.kd))
        a.set_effort_limit(scenario.gripper.force_limit)
