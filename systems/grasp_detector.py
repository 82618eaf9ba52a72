"""The grasp detector as a Drake system: any :class:`stack.detection.interface.GraspDetector` inside."""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from stack.geometry.cloud import transform_points
from stack.detection.interface import GraspDetector, GroundTruthObject, Observation
from stack.geometry.grasp import Grasps


@dataclasses.dataclass
class Detection:
    """One detection: the cloud it saw and the grasps it found (in W).

    Attributes:
      grasps_W: the detector's grasps, in W, best first.
      points_W: (M, 3) the cloud, W.
      X_WC: 4x4 camera pose.
      visible_objects: names of the ground-truth objects given to the detector.
      detect_s: wall time of the detector call, seconds.
      error: a message when the detector could not run (then grasps_W is empty).
      reason: why a detector that ran found no grasp (its ``last_reason``: an empty cloud,
        nothing above the table, ...), else "".
    """

    grasps_W: Grasps
    points_W: np.ndarray
    X_WC: np.ndarray
    visible_objects: list
    detect_s: float
    error: str = ""
    depth: np.ndarray | None = None
    reason: str = ""


def object_on_table(X_WO: np.ndarray, table_center_xy, table_size_xy, margin: float = 0.0) -> bool:
    """Is the object's origin above the table top's footprint (and not fallen below it)?"""
    p = np.asarray(X_WO)[:3, 3]
    half = 0.5 * np.asarray(table_size_xy) + margin
    return bool(np.all(np.abs(p[:2] - np.asarray(table_center_xy)) <= half) and p[2] > -0.05)


class GraspDetectorSystem(LeafSystem):
    """Runs a grasp detector on the wrist camera's cloud.

    .. pydrake_system::
        name: GraspDetectorSystem
        input_ports:
        - point_cloud_W
        - X_WC
        - body_poses
        - depth_image (optional: kept with the detection for the recording)
        output_ports:
        - detection

    ``body_poses`` feeds the ground truth that only the oracle reads (objects whose origin
    is over the table). The output is computed lazily: the camera renders and the detector
    runs only when someone (the task planner) evaluates ``detection``.
    """

    def __init__(self, detector: GraspDetector, *, object_meshes=(), object_body_indices=(),
                 object_names=(), table_center_xy=(0.5, 0.0), table_size_xy=(0.6, 0.7),
                 table_z: float = 0.0):
        super().__init__()
        self._detector = detector
        self._gt = list(zip(object_meshes, object_body_indices, object_names))
        self._table = (np.asarray(table_center_xy, float), np.asarray(table_size_xy, float))
        self._table_z = table_z
        self._cloud = self.DeclareAbstractInputPort("point_cloud_W", Value(PointCloud(0)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", Value(RigidTransform()))
        self._body_poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self._depth = self.DeclareAbstractInputPort("depth_image", Value(ImageDepth32F(1, 1)))
        self.DeclareAbstractOutputPort("detection", lambda: Value(object()), self._calc)

    def _calc(self, context, output):
        points_W = np.asarray(self._cloud.Eval(context).xyzs()).T.copy()
        X_WC = self._X_WC.Eval(context).GetAsMatrix4()
        gt = None
        if self._detector.name == "oracle":
            poses = self._body_poses.Eval(context)
            gt = []
            for mesh, body_index, name in self._gt:
                X_WO = poses[int(body_index)].GetAsMatrix4()
                if object_on_table(X_WO, *self._table):
                    gt.append(GroundTruthObject(mesh, X_WO, name))
        points_C = transform_points(np.linalg.inv(X_WC), points_W)
        obs = Observation(points_C=points_C, X_WC=X_WC, table_z=self._table_z, ground_truth=gt)
        t0 = time.perf_counter()
        error = ""
        try:
            grasps_C = self._detector.detect(obs)
            grasps_W = grasps_C.transformed(X_WC, "W")
        except Exception as e:  # a detector failure ends in an empty detection, with the reason
            grasps_W, error = Grasps.empty("W"), f"{type(e).__name__}: {e}"
        depth = (np.array(self._depth.Eval(context).data[..., 0])
                 if self._depth.HasValue(context) else None)
        reason = "" if error or len(grasps_W) else (getattr(self._detector, "last_reason", "")
                                                   or "the detector returned no grasp")
        output.set_value(Detection(grasps_W=grasps_W, points_W=points_W, X_WC=X_WC,
                                   visible_objects=[g.name for g in (gt or [])],
                                   detect_s=time.perf_counter() - t0, error=error, depth=depth,
                                   reason=reason))
