"""The one detector interface: a single-view cloud in, scored grasps out.

Every detector (the ground-truth oracle here; QD, QD:ROT, QD:GC and the GPD baseline later)
implements :class:`GraspDetector`, so the evaluation harness, the Drake diagram and the
command line can swap them.
"""
from __future__ import annotations

import abc
import dataclasses

import numpy as np

from stack.geometry.grasp import Grasps


@dataclasses.dataclass
class GroundTruthObject:
    """An object's true mesh and pose, for detectors allowed to cheat (the oracle).

    Attributes:
      mesh: trimesh.Trimesh in the object frame O.
      X_WO: 4x4 pose of O in W.
      name: the object's name.
    """

    mesh: object
    X_WO: np.ndarray
    name: str


@dataclasses.dataclass
class Observation:
    """What a detector sees.

    Attributes:
      points_C: (M, 3) points in the camera frame C (z forward, x right, y down), metres.
      X_WC: 4x4 camera pose in W.
      table_z: height of the support plane in W (its normal is +z_W).
      ground_truth: the true objects, or None (only the oracle reads it).
    """

    points_C: np.ndarray
    X_WC: np.ndarray
    table_z: float = 0.0
    ground_truth: list[GroundTruthObject] | None = None


class DetectorError(RuntimeError):
    """A detector that cannot run on its input; the message says what to do."""


class GraspDetector(abc.ABC):
    """Finds grasps in an observation.

    ``detect`` returns grasps in the camera frame C (``Grasps.frame == "C"``), best first,
    with widths (metres) and scores (higher is better). It returns an empty batch, never
    raises, when the cloud holds nothing to grasp; it raises :class:`DetectorError` only for
    input it cannot interpret.
    """

    #: short name used on the command line and in results ("oracle", "qd", ...).
    name: str = "detector"

    @abc.abstractmethod
    def detect(self, observation: Observation) -> Grasps:
        """Grasps in C for ``observation``."""


class OracleDetector(GraspDetector):
    """Ground-truth grasps: antipodal and collision-free on the true meshes and poses.

    It ignores the cloud and plans on the objects it is given (the station passes those
    still on the table). A reference for the learned detectors, and the way to test the motion
    stack without perception.
    """

    name = "oracle"

    def __init__(self, hand, *, max_grasps_per_object: int = 20, approach_cone_deg: float = 60.0,
                 friction_coefficient: float = 0.5, seed: int = 0):
        from stack.detection.oracle import OracleGraspPlanner

        self._planner = OracleGraspPlanner(hand, max_grasps_per_object=max_grasps_per_object,
                                           approach_cone_deg=approach_cone_deg,
                                           friction_coefficient=friction_coefficient, seed=seed)
        self._rng = np.random.default_rng(seed)

    def detect(self, observation: Observation) -> Grasps:
        if observation.ground_truth is None:
            raise DetectorError("the oracle detector needs ground-truth objects in the observation")
        objects = [(o.mesh, np.asarray(o.X_WO, float), o.name) for o in observation.ground_truth]
        if not objects:
            return Grasps.empty("C")
        grasps_W = self._planner.plan(objects, observation.table_z, rng=self._rng)
        X_CW = np.linalg.inv(np.asarray(observation.X_WC, float))
        return grasps_W.transformed(X_CW, "C").sorted_by_score()


DETECTORS = ("oracle", "qd", "qd-rot", "qd-gc", "gpd")


def make_detector(config, hand, *, seed: int = 0) -> GraspDetector:
    """The detector named by ``config.name`` (a ``systems.scenario.DetectorConfig``).

    ``oracle``: ground-truth grasps from the true meshes and poses; ``qd``, ``qd-rot``,
    ``qd-gc``: :class:`stack.detection.qd.QDDetector` and its ablations; ``gpd``: the GPD-style
    geometric candidates scored by GC. The learned ones load the weights in
    ``config.weights`` (empty: the shipped ``models/qd``).
    """
    if config.name == "oracle":
        return OracleDetector(hand, max_grasps_per_object=config.max_grasps_per_object,
                              approach_cone_deg=config.approach_cone_deg,
                              friction_coefficient=config.friction_coefficient, seed=seed)
    if config.name in ("qd", "qd-rot", "qd-gc", "gpd"):
        from stack.detection.networks import WeightsError
        from stack.detection.qd import make_qd_detector

        try:
            from stack.detection.qd import QDParams

            params = QDParams(network_min_height=getattr(config, "network_min_height", None))
            return make_qd_detector(config.name, hand=hand, weights_dir=getattr(config, "weights", "") or None,
                                    seed=seed, params=params)
        except WeightsError as e:
            raise DetectorError(str(e)) from None
    raise DetectorError(f"unknown detector {config.name!r}; available: {', '.join(DETECTORS)}")
