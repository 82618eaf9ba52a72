"""A sink that records a run into a rerun ``.rrd`` file (after Drake's VideoWriter).

Each ``period`` it logs the true poses of the objects and of the robot's links; from the task
planner's ``cycle_status`` it logs each look of the camera (the depth image, the cloud, the
candidate grasps, the hierarchy's groups, the chosen grasp and the planned tool paths), each
finished attempt (its record, merged with the referee's judgement when there is one) and the
running metrics, and the end of the round. It reads only its input ports.
"""
from __future__ import annotations

import numpy as np
import trimesh
from pydrake.common.value import Value
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from stack.io.recording import Recorder
from stack.motion import ur5 as kin
from stack.pick.cycle import CycleMemory, Mode
from stack.pick.judge import merge_attempt
from systems.referee import RefereeMemory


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
    ts = np.linspace(0.0, float(traj.duration), samples)
    return kin.fk_batch(np.array([traj.value(t) for t in ts]))[:, :3, 3]


class RerunLogger(LeafSystem):
    """Records the run.

    .. pydrake_system::
        name: RerunLogger
        input_ports:
        - body_poses
        - cycle_status
        - judgements (optional: a referee's)

    Args:
      recorder: a :class:`stack.io.recording.Recorder` (owned by the caller, who closes it).
      station: the station (bodies, meshes, hand, camera intrinsics).
      period: seconds between pose logs (0: none); a compact recorder writes only the bodies
        that moved (:meth:`stack.io.recording.Recorder.log_body_poses`).
      cycle_period: the task planner's period, s: at each of its ticks the logger records what
        the planner's ``cycle_status`` shows happened at the tick before (a look, an attempt's end,
        the round's end; each happens at a tick and shows in the status from then on).
      max_cloud_points: the most points of a look's cloud recorded (a random subset above it;
        a compact recorder first keeps one per 5 mm voxel).
      round_index: prefixes the objects' entity names (``r<round>_<name>``).
      time_offset: added to the simulation time on the recording's ``sim_time`` timeline, so
        that the rounds of a run follow each other.

    A forced publish logs the poses and what the last update did, if no publish followed it (call it
    once, at the end of a run).
    """

    def __init__(self, recorder: Recorder, station, *, period: float = 0.1, cycle_period: float = 0.02,
                 max_cloud_points: int = 20000, time_offset: float = 0.0, round_index: int = 0):
        super().__init__()
        self._t0 = float(time_offset)
        self._rec = recorder
        self._hand = station.hand
        self._max_points = max_cloud_points
        self._cycle_period = float(cycle_period)
        plant = station.plant
        # Entity names carry the round, so the rounds of one recording do not overwrite each
        # other's meshes.
        prefix = f"r{round_index}_"
        self._round = int(round_index)
        self._objects = [(int(b.index()), prefix + o.name)
                         for b, o in zip(station.object_bodies, station.objects)]
        self._robot = [(int(i), plant.get_body(i).name())
                       for inst in (station.ur5, station.gripper) for i in plant.GetBodyIndices(inst)]
        K = station.intrinsics
        self._intrinsics = (K.fx, K.fy, K.cx, K.cy, K.width, K.height)
        self._poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self._status = self.DeclareAbstractInputPort("cycle_status", Value(CycleMemory()))
        self._judgements = self.DeclareAbstractInputPort("judgements", Value(RefereeMemory()))
        if period > 0:
            self.DeclarePeriodicPublishEvent(period, 0.0, self._publish_poses)
        self.DeclarePeriodicPublishEvent(self._cycle_period, 0.0, self._publish_cycle)
        self.DeclareForcedPublishEvent(self._publish_end)
        # Static geometry, once.
        self._rec.log_meshes_static({prefix + o.name: (np.asarray(o.mesh.vertices),
                                                       np.asarray(o.mesh.faces), None)
                                     for o in station.objects})
        self._rec.log_robot_link_meshes(body_meshes(plant, station.scene_graph,
                                                    [station.ur5, station.gripper]))

    def _publish_poses(self, context):
        self._rec.set_time(self._t0 + context.get_time())
        poses = self._poses.Eval(context)
        self._rec.log_body_poses({name: poses[i].GetAsMatrix4() for i, name in self._objects})
        self._rec.log_robot_links({name: poses[i].GetAsMatrix4() for i, name in self._robot})

    def _publish_cycle(self, context):
        # What happened at the previous tick: Drake publishes at a time at the end of the step
        # that reaches it, before the updates at that time (the next step's start), so a publish
        # at a tick sees the state as the tick before left it: each tick's events, exactly once.
        t = context.get_time()
        self._log_events(context, t - 1.5 * self._cycle_period, t - 0.5 * self._cycle_period)

    def _publish_end(self, context):
        # The end of a run: the poses, and events of the current tick if its update ran and no
        # publish followed (a simulation that failed after it); in a normal stop there are none.
        self._publish_poses(context)
        t = context.get_time()
        self._log_events(context, t - 0.5 * self._cycle_period, t)

    def _log_events(self, context, lo: float, hi: float):
        m = self._status.Eval(context)
        look = m.last_look
        if look is not None and lo <= look.t <= hi:
            self._log_look(look)
        judged = (self._judgements.Eval(context).judged if self._judgements.HasValue(context) else [])
        for k, a in enumerate(m.attempts):
            if lo <= a["t_end"] <= hi:
                records = [merge_attempt(p, judged[j] if j < len(judged) else None)
                           for j, p in enumerate(m.attempts[:k + 1])]
                self._log_attempt(records[-1], sum(int(r["success"]) for r in records), k + 1)
        if m.mode == Mode.DONE and lo <= m.mode_start <= hi:
            self._rec.set_time(self._t0 + m.mode_start)
            self._rec.log_text(f"round over: {m.done_reason}")

    def _log_attempt(self, a: dict, successes: int, attempts: int):
        self._rec.set_time(self._t0 + a["t_end"])
        self._rec.set_attempt(int(a["attempt"]))
        self._rec.log_attempt(a)
        self._rec.log_metrics({"attempts": attempts, "successes": successes,
                               "grasp_success_rate": successes / attempts})

    def _log_look(self, look):
        self._rec.set_time(self._t0 + look.t)
        choice = look.pick.choice
        selection = choice.selection
        detection = selection.detection
        self._rec.log_cloud(detection.points_W, max_points=self._max_points)
        if detection.depth is not None:
            self._rec.log_depth_image(detection.depth, X_WC=detection.X_WC, intrinsics=self._intrinsics)
        self._rec.log_grasps(detection.grasps_W, self._hand)
        refined = selection.refined
        self._rec.log_selection(refined, self._hand)
        plan = look.pick.plan if look.executed else None
        self._rec.log_chosen_grasp(None if plan is None else plan.X_WG,
                                   None if plan is None else plan.width, self._hand)
        names = ("to_pregrasp", "approach", "lift")
        trajs = [look.pick.moves[k].trajectory for k in names] if plan is not None else []
        if plan is None:
            self._rec.log_plan(None)
        else:
            self._rec.log_plan({
                "round": self._round, "group": plan.group, "score": plan.score, "width": plan.width,
                "X_WG": plan.X_WG, "q_pregrasp": plan.q_pregrasp, "q_grasp": plan.q_grasp,
                "trajectories": list(names), "durations_s": [float(tr.duration) for tr in trajs]},
                [tool0_path(tr) for tr in trajs])
        n_clusters = 0 if refined is None else len(refined.centers)
        self._rec.log_observation({
            "round": self._round, "t": look.t, "candidates": len(detection.grasps_W),
            "points": len(detection.points_W), "clusters": n_clusters,
            "collision_free": (None if refined is None
                               else int(np.sum(refined.free) + np.sum(refined.free_centers))),
            "executed": plan is not None, "group": None if plan is None else plan.group,
            "view": look.view,
            "reason": look.reason if plan is None else "", "detect_s": detection.detect_s,
            "select_s": selection.select_s, "error": detection.error})
        where = {"closer": " (closer look)", "search": " (search look)"}.get(look.view, "")
        msg = (f"observation{where}: {len(detection.grasps_W)} candidates, {n_clusters} clusters, detect "
               f"{detection.detect_s * 1e3:.0f} ms, select {selection.select_s * 1e3:.0f} ms")
        if plan is None:
            msg += f"; no grasp executed ({look.reason})"
        else:
            msg += (f"; chose a grasp from {plan.group} (score {plan.score:.2f}, width "
                    f"{plan.width * 1e3:.0f} mm), trajectories {sum(tr.duration for tr in trajs):.1f} s")
        self._rec.log_text(msg, level="INFO" if plan is not None else "WARN")
