"""The grasp detector as a Drake system: any :class:`stack.detection.interface.GraspDetector` inside."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from stack.detection.interface import Detection, GraspDetector, GroundTruthObject, detect_in_world
from stack.geometry.cloud import Intrinsics
from stack.pick.judge import object_on_table
from systems.scene import TableTop


class GraspDetectorSystem(LeafSystem):
    """Runs a grasp detector on the wrist camera's cloud.

    .. pydrake_system::
        name: GraspDetectorSystem
        input_ports:
        - point_cloud_W
        - X_WC
        - depth_image (optional: kept with the detection for the recording)
        - body_poses (optional: the ground truth only the oracle reads)
        - cycle_events (optional: the task planner's, see below)
        output_ports:
        - detection

    ``detection`` (:class:`stack.detection.interface.Detection`) is computed when someone
    evaluates it (the task planner, when it looks): the camera renders and the detector runs
    only then. ``body_poses`` feeds the ground truth that only the oracle reads (the objects whose
    origin is over the table).

    A detector that draws from one random stream across calls (``random_stream``: the oracle)
    keeps the stream's state in this system's Context; the state moves on at each planner tick
    whose ``cycle_events`` hold a "look", so that every look draws afresh and a re-evaluation of
    the same look gives the same grasps. Other detectors are pure functions of the cloud.

    Args:
      detector: the detector.
      object_meshes, object_body_indices, object_names: the ground truth (the oracle).
      table: the table top (:class:`systems.scene.TableTop`); None: the plane z = 0, and the
        oracle is given every object.
      period: the task planner's period, s (the ticks at which ``cycle_events`` are read).
      intrinsics: the camera's (:class:`stack.geometry.cloud.Intrinsics`): each detection keeps
        its image's bounds (``Detection.view_bounds``), which the selection's view check reads;
        None: the selection takes the cloud's extent.
    """

    def __init__(self, detector: GraspDetector, *, object_meshes=(), object_body_indices=(),
                 object_names=(), table: TableTop | None = None, period: float = 0.02,
                 intrinsics: Intrinsics | None = None):
        super().__init__()
        self._view_bounds = None if intrinsics is None else intrinsics.view_bounds()
        self._detector = detector
        self._gt = list(zip(object_meshes, object_body_indices, object_names))
        self._table = table
        self._table_z = 0.0 if table is None else table.z
        self._cloud = self.DeclareAbstractInputPort("point_cloud_W", Value(PointCloud(0)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", Value(RigidTransform()))
        self._depth = self.DeclareAbstractInputPort("depth_image", Value(ImageDepth32F(1, 1)))
        self._body_poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self._events = self.DeclareAbstractInputPort("cycle_events", Value([]))
        sources = {self.input_port_ticket(p.get_index()) for p in (self._cloud, self._X_WC, self._depth,
                                                                   self._body_poses)}
        self._rng_index = None
        if detector.random_stream:
            state = np.random.default_rng(getattr(detector, "seed", 0)).bit_generator.state
            self._rng_index = self.DeclareAbstractState(Value(state))
            sources.add(self.abstract_state_ticket(self._rng_index))
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._advance_stream)
        self._detection = self.DeclareAbstractOutputPort(
            "detection", lambda: Value(Detection.empty()), self._calc, prerequisites_of_calc=sources)

    def _calc(self, context, output):
        points_W = np.asarray(self._cloud.Eval(context).xyzs()).T.copy()
        X_WC = self._X_WC.Eval(context).GetAsMatrix4()
        ground_truth = None
        if self._detector.reads_ground_truth:
            poses = self._body_poses.Eval(context)
            ground_truth = []
            for mesh, body_index, name in self._gt:
                X_WO = poses[int(body_index)].GetAsMatrix4()
                if self._table is None or object_on_table(X_WO, self._table.center_xy, self._table.size_xy):
                    ground_truth.append(GroundTruthObject(mesh, X_WO, name))
        depth = np.array(self._depth.Eval(context).data[..., 0]) if self._depth.HasValue(context) else None
        rng_state = (None if self._rng_index is None
                     else context.get_abstract_state(self._rng_index).get_value())
        output.set_value(detect_in_world(self._detector, points_W, X_WC, table_z=self._table_z,
                                         ground_truth=ground_truth, depth=depth, rng_state=rng_state,
                                         view_bounds=self._view_bounds))

    def _advance_stream(self, context, state):
        if not self._events.HasValue(context):
            return
        if any(e.kind == "look" for e in self._events.Eval(context)):
            after = self._detection.Eval(context).rng_state
            state.get_mutable_abstract_state(self._rng_index).set_value(after)
