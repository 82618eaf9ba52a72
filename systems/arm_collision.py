"""Collision checking of arm configurations against the fixed environment.

A planning model (the UR5, the gripper and the scenario's fixed scene, the same model files
as the station's: the table, pedestal and floor; no objects, which the grasp selection checks
against the cloud instead) behind Drake's
``SceneGraphCollisionChecker``.
"""
from __future__ import annotations

import numpy as np
from pydrake.common import Parallelism
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

import models
from systems.scenario import Scenario
from systems.scene import add_robot, add_scene, filter_gripper_wrist_collisions


class ArmCollisionChecker:
    """``config_ok(q_arm)``: is the UR5 at ``q_arm`` (6,) free of collision with itself and
    the environment, with ``padding`` metres to spare? ``edge_ok(q0, q1)`` checks the
    straight joint-space segment between two configurations."""

    def __init__(self, scenario: Scenario, *, padding: float = 0.003, edge_step: float = 0.05):
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        parser = builder.parser()
        models.add_to_package_map(parser.package_map())
        ur5, gripper = add_robot(plant, parser)
        add_scene(plant, scenario, parser)
        plant.Finalize()
        filter_gripper_wrist_collisions(plant, builder.scene_graph(), ur5, gripper)
        self._n = plant.num_positions()
        self._q_rest = plant.GetPositions(plant.CreateDefaultContext())
        self._arm_slice = slice(plant.GetJointByName("shoulder_pan_joint", ur5).position_start(),
                                plant.GetJointByName("shoulder_pan_joint", ur5).position_start() + 6)
        self._checker = SceneGraphCollisionChecker(
            model=builder.Build(), robot_model_instances=[ur5, gripper],
            edge_step_size=edge_step, env_collision_padding=padding, self_collision_padding=0.0,
            implicit_context_parallelism=Parallelism(1))  # serial: one context, no log noise

    def _full(self, q_arm: np.ndarray) -> np.ndarray:
        q = self._q_rest.copy()
        q[self._arm_slice] = q_arm
        return q

    def config_ok(self, q_arm: np.ndarray) -> bool:
        """True when the arm at ``q_arm`` touches nothing."""
        return bool(self._checker.CheckConfigCollisionFree(self._full(np.asarray(q_arm, float))))

    def edge_ok(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """True when the straight joint-space move from q0 to q1 touches nothing."""
        return bool(self._checker.CheckEdgeCollisionFree(self._full(q0), self._full(q1)))

    def path_ok(self, qs: np.ndarray) -> bool:
        """True when every segment of the joint path (K, 6) is collision-free."""
        return all(self.edge_ok(a, b) for a, b in zip(qs[:-1], qs[1:]))
