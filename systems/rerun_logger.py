"""A sink that records a run into a rerun ``.rrd`` file (after Drake's VideoWriter).

Each period it logs the true poses of the objects and of the robot's links; each time the
task planner observes it logs the depth image, the cloud, the candidate grasps and the chosen
one; each finished attempt, its record and the running metrics.
"""
from __future__ import annotations

import numpy as np
import trimesh
from pydrake.common.value import Value
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from stack.io.recording import Recorder


def shape_to_trimesh(shape) -> trimesh.Trimesh | None:
    """A Drake shape as a triangle mesh in its geometry frame (None for unsupported ones)."""
    if isinstance(shape, Box):
        return trimesh.creation.box(extents=[shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Cylinder):
        return trimesh.creation.cylinder(radius=shape.radius(), height=shape.length(), sections=16)
    if isinstance(shape, Capsule):
        return trimesh.creation.capsule(height=shape.length(), radius=shape.radius(), count=[12, 12])
    if isinstance(shape, Sphere):
        return trimesh.creation.icosphere(subdivisions=1, radius=shape.radius())
    if isinstance(shape, (Mesh, Convex)):
        try:
            return trimesh.load(shape.filename(), force="mesh").apply_scale(shape.scale())
        except Exception:
            return None
    return None


def body_meshes(plant, scene_graph, model_instances, role=Role.kIllustration) -> dict:
    """name -> (vertices, faces, colour) of each body's geometries of ``role``, in its frame."""
    inspector = scene_graph.model_inspector()
    out = {}
    for instance in model_instances:
        for index in plant.GetBodyIndices(instance):
            body = plant.get_body(index)
            frame_id = plant.GetBodyFrameIdIfExists(index)
            if frame_id is None:
                continue
            parts = []
            for gid in inspector.GetGeometries(frame_id, role):
                mesh = shape_to_trimesh(inspector.GetShape(gid))
                if mesh is not None:
                    mesh.apply_transform(inspector.GetPoseInFrame(gid).GetAsMatrix4())
                    parts.append(mesh)
            if parts:
                merged = trimesh.util.concatenate(parts)
                out[body.name()] = (np.asarray(merged.vertices), np.asarray(merged.faces),
                                    [0.6, 0.6, 0.65, 1.0])
    return out


def tool0_path(traj, samples: int = 25) -> np.ndarray:
    """(samples, 3) tool0 positions along a timed joint trajectory (UR5 base frame = W)."""
    from stack.motion import ur5 as kin

    ts = np.linspace(0.0, float(traj.duration), samples)
    return kin.fk_batch(np.array([traj.value(t) for t in ts]))[:, :3, 3]


class RerunLogger(LeafSystem):
    """Records the run.

    .. pydrake_system::
        name: RerunLogger
        input_ports:
        - body_poses

    Args:
      recorder: a :class:`stack.io.recording.Recorder` (owned by the caller, who closes it).
      station: the station (bodies, meshes, hand).
      planner: the :class:`systems.task_planner.TaskPlanner` whose events it drains.
      period: seconds between pose logs.
      round_index: prefixes the objects' entity names (``r<round>_<name>``).
      time_offset: added to the simulation time on the recording's ``sim_time`` timeline, so
        that the rounds of a run follow each other.
    """

    def __init__(self, recorder: Recorder, station, planner, *, period: float = 0.1,
                 max_cloud_points: int = 20000, time_offset: float = 0.0, round_index: int = 0):
        super().__init__()
        self._t0 = float(time_offset)
        self._rec = recorder
        self._planner = planner
        self._hand = station.hand
        self._max_points = max_cloud_points
        plant = station.plant
        # Entity names carry the round, so the rounds of one recording do not overwrite each
        # other's meshes.
        prefix = f"r{round_index}_"
        self._round = int(round_index)
        self._objects = [(int(b.index()), prefix + o.name)
                         for b, o in zip(station.object_bodies, station.objects)]
        self._robot = [(int(i), plant.get_body(i).name())
                       for inst in (station.ur5, station.gripper) for i in plant.GetBodyIndices(inst)]
        self._gripper_base = int(plant.GetBodyByName("robotiq_base", station.gripper).index())
        K = station.intrinsics
        self._intrinsics = (K.fx, K.fy, K.cx, K.cy, K.width, K.height)
        self._successes = 0
        self._attempts = 0
        self._n_objects = len(self._objects)
        self._poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)
        # Static geometry, once.
        self._rec.log_meshes_static({prefix + o.name: (np.asarray(o.mesh.vertices),
                                                       np.asarray(o.mesh.faces), None)
                                     for o in station.objects})
        self._rec.log_robot_link_meshes(body_meshes(plant, station.scene_graph,
                                                    [station.ur5, station.gripper]))

    def _publish(self, context):
        t = context.get_time()
        self._rec.set_time(self._t0 + t)
        poses = self._poses.Eval(context)
        self._rec.log_body_poses({name: poses[i].GetAsMatrix4() for i, name in self._objects})
        self._rec.log_robot_links({name: poses[i].GetAsMatrix4() for i, name in self._robot})
        for event in self._planner.drain_events():
            self._log_event(event)

    def _log_event(self, event: dict):
        self._rec.set_time(self._t0 + event["t"])
        kind = event["kind"]
        if kind == "observation":
            pts = event["points_W"]
            if len(pts) > self._max_points:
                pts = pts[np.random.default_rng(0).choice(len(pts), self._max_points, replace=False)]
            self._rec.log_cloud(pts)
            if event.get("depth") is not None:
                self._rec.log_depth_image(event["depth"], X_WC=event["X_WC"], intrinsics=self._intrinsics)
            self._rec.log_grasps(event["grasps_W"], self._hand)
            refined = event.get("refined")
            self._rec.log_selection(refined, self._hand)
            plan = event["plan"]
            self._rec.log_chosen_grasp(None if plan is None else plan.X_WG,
                                       None if plan is None else plan.width, self._hand)
            trajs = event.get("trajectories") or []
            if plan is None:
                self._rec.log_plan(None)
            else:
                self._rec.log_plan({
                    "round": self._round, "group": plan.group, "score": plan.score, "width": plan.width,
                    "X_WG": plan.X_WG, "q_pregrasp": plan.q_pregrasp, "q_grasp": plan.q_grasp,
                    "trajectories": ["to_pregrasp", "approach", "lift"][:len(trajs)],
                    "durations_s": [float(tr.duration) for tr in trajs]},
                    [tool0_path(tr) for tr in trajs])
            n_clusters = 0 if refined is None else len(refined.centers)
            self._rec.log_observation({
                "round": self._round, "t": event["t"], "candidates": len(event["grasps_W"]),
                "points": len(event["points_W"]), "clusters": n_clusters,
                "collision_free": None if refined is None else int(np.sum(refined.free) + np.sum(refined.free_centers)),
                "executed": plan is not None, "group": None if plan is None else plan.group,
                "reason": event["reason"] if plan is None else "", "detect_s": event["detect_s"],
                "select_s": event["select_s"], "error": event.get("error", "")})
            msg = (f"observation: {len(event['grasps_W'])} candidates, {n_clusters} clusters, detect "
                   f"{event['detect_s'] * 1e3:.0f} ms, select {event['select_s'] * 1e3:.0f} ms")
            if plan is None:
                msg += f"; no grasp executed ({event['reason']})"
            else:
                msg += (f"; chose a grasp from {plan.group} (score {plan.score:.2f}, width "
                        f"{plan.width * 1e3:.0f} mm), trajectories {sum(d.duration for d in trajs):.1f} s")
            self._rec.log_text(msg, level="INFO" if plan is not None else "WARN")
        elif kind == "attempt":
            a = event["attempt"]
            self._rec.set_attempt(int(a["attempt"]))
            self._rec.log_attempt(a)
            self._attempts += 1
            self._successes += int(a["success"])
            self._rec.log_metrics({"attempts": self._attempts, "successes": self._successes,
                                   "grasp_success_rate": self._successes / self._attempts})
        elif kind == "done":
            self._rec.log_text(f"round over: {event['reason']}")
