"""Writes a run to a rerun ``.rrd`` file: scene, robot, sensing, grasps and outcomes.

One :class:`Recorder` per run. It owns a ``rr.RecordingStream`` whose only sink is a file
(no viewer, no network), so it works headless and in tests; open the file later with
``python -m stack.replay FILE.rrd --open`` or ``rerun FILE.rrd``.

Detail: a recorder is ``compact`` (the default: what a person looks at) or ``full``
(:data:`RECORDING_DETAILS`; ``--rrd-full`` on the commands that run rounds). Both hold every
attempt, look, plan, metric, mesh and text line exactly; they differ in the bulky streams:

  - clouds: compact keeps one point (the first) per 5 mm voxel (:data:`COMPACT_CLOUD_VOXEL`),
    full every point; both then keep a random subset above the caller's cap.
  - depth images: compact keeps every 2nd pixel of every 2nd row (:data:`COMPACT_DEPTH_STRIDE`)
    in millimetres (uint16), full every pixel in metres (float32).
  - body poses: compact logs a body's pose when it moved by 1 mm or 0.5 deg since it was last
    logged (:data:`COMPACT_POSE_TOLERANCE`), as a quaternion; full logs every pose it is given,
    as a 3x3 matrix.

rerun shows an entity's latest logged value, so a compact pose is never more than the tolerance
from the true one. Rows are gathered into chunks for :data:`FLUSH_TICK_S` seconds of wall time
(rerun's default is 0.2 s, which with a pose stream every 0.1 s of simulated time made chunks
of about three rows, each carrying its ~2 KB schema: most of a round's file); a run that is
killed loses at most that much of its recording's end.

Timelines:
  - ``sim_time``: simulated time, a duration in seconds (:meth:`Recorder.set_time`).
  - ``attempt``: a sequence, the index of the grasp attempt (:meth:`Recorder.set_attempt`).
  rerun also stamps every row with the wall clock (``log_time``).
  rerun keeps the current time per thread: set it from the thread that logs.

Entity paths (all 3D data is expressed in the world frame W, z up, metres):
  - ``world/objects/<name>``: static Mesh3D in the body frame B, posed over time by a
    Transform3D X_WB (:meth:`log_meshes_static`, :meth:`log_body_poses`). A mesh that never
    gets a pose (the table) is drawn with its vertices taken as given in W.
  - ``world/robot/<link>``: Transform3D X_WL over time, static axes (and optional static
    Mesh3D in the link frame L) (:meth:`log_robot_links`, :meth:`log_robot_link_meshes`).
  - ``world/cloud``: Points3D in W (:meth:`log_cloud`).
  - ``camera``: Transform3D X_WC of the camera frame C (+z forward, +x right, +y down);
    ``camera/depth``: Pinhole and DepthImage in metres (:meth:`log_depth_image`).
  - ``world/grasps/candidates``: LineStrips3D, one hand outline per grasp, coloured by score;
    ``world/grasps/chosen``: the selected grasp's outline (:meth:`log_grasps`,
    :meth:`log_chosen_grasp`).
  - ``world/grasps/clusters/inliers`` and ``world/grasps/clusters/centers``: the selection
    hierarchy's clusters (inliers coloured by cluster, centres thick and cyan);
    ``world/grasps/refined``: the refined (centred, pushed) collision-free grasps that are in no
    cluster, coloured by score (:meth:`log_selection`).
  - ``world/plan/tool0_path``: the timed trajectories of the chosen grasp (to pre-grasp,
    approach, lift) as tool0 paths in W; ``plan``: AnyValues ``plan_json`` with the group, the
    IK solutions and the trajectories' durations (:meth:`log_plan`).
  - ``observations``: AnyValues ``observation_json``, one per look of the wrist camera (the
    candidates, the selection's outcome and reason, timings), read back by
    :func:`stack.io.readback.read_observations` (:meth:`log_observation`).
  - ``log/attempts``: TextLog, one line per attempt; ``attempts``: AnyValues with the field
    ``attempt_json``, the attempt dict as JSON, read back by :func:`stack.io.readback.read_attempts`.
  - ``metrics/<key>``: Scalars (:meth:`log_metrics`); ``log/messages``: TextLog (:meth:`log_text`).
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr
from scipy.spatial.transform import Rotation

from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry
from stack.io.files import json_default

SIM_TIME = "sim_time"
ATTEMPT = "attempt"
ATTEMPTS_ENTITY = "attempts"
ATTEMPT_JSON_FIELD = "attempt_json"
ATTEMPTS_LOG_ENTITY = "log/attempts"
OBSERVATIONS_ENTITY = "observations"
OBSERVATION_JSON_FIELD = "observation_json"
PLAN_ENTITY = "plan"
PLAN_JSON_FIELD = "plan_json"
CENTER_GRASP_COLOR = (0, 220, 255, 255)   # cyan: cluster centres
METRICS_PREFIX = "metrics"
CLOUD_ENTITY = "world/cloud"
DEPTH_ENTITY = "camera/depth"
OBJECTS_PREFIX = "world/objects"
ROBOT_PREFIX = "world/robot"

#: The recorder's detail levels (module docstring); the first is the default.
RECORDING_DETAILS = ("compact", "full")
#: Compact clouds keep one point (the first) per voxel of this edge, metres.
COMPACT_CLOUD_VOXEL = 0.005
#: Compact depth images keep every n-th pixel of every n-th row (half resolution).
COMPACT_DEPTH_STRIDE = 2
#: A compact recording logs a body's pose again once it moved by this much: (metres, radians).
COMPACT_POSE_TOLERANCE = (0.001, np.deg2rad(0.5))
#: Seconds of wall time rows are gathered into one chunk per entity before they are written.
FLUSH_TICK_S = 20.0

CHOSEN_GRASP_COLOR = (255, 0, 255, 255)   # magenta: not on the score colormap
PLAIN_GRASP_COLOR = (60, 120, 255, 255)   # candidates when not coloured by score

# Red (low score) -> yellow -> green (high score), RGB at evenly spaced stops on [0, 1].
_SCORE_COLORMAP = np.array([[215, 25, 28], [253, 174, 97], [255, 255, 191],
                            [166, 217, 106], [26, 150, 65]], dtype=float)


def score_colors(scores: np.ndarray) -> np.ndarray:
    """(N, 4) uint8 RGBA colours for scores, red (low) to green (high).

    Scores that all lie in [0, 1] (probabilities) are mapped as they are, so that colours mean
    the same from frame to frame; any other batch is min-max normalised.
    """
    s = np.asarray(scores, dtype=float).reshape(-1)
    if len(s) == 0:
        return np.zeros((0, 4), np.uint8)
    s = np.where(np.isfinite(s), s, 0.0)
    if s.min() < 0.0 or s.max() > 1.0:
        span = s.max() - s.min()
        s = (s - s.min()) / span if span > 0 else np.full_like(s, 0.5)
    stops = np.linspace(0.0, 1.0, len(_SCORE_COLORMAP))
    rgb = np.stack([np.interp(s, stops, _SCORE_COLORMAP[:, c]) for c in range(3)], axis=1)
    return np.concatenate([rgb, np.full((len(s), 1), 255.0)], axis=1).round().astype(np.uint8)


def hand_outline_G(hand: HandGeometry, width: float | None = None,
                   stem_length: float = 0.04) -> np.ndarray:
    """(11, 3) polyline of the hand's outline in the grasp frame G, metres.

    The outline lies in the y_G-z_G plane (x_G = 0): a short stem along -z_G (behind the palm,
    showing the approach), the palm box's back edge, both fingers (outer face, tip, inner face)
    and the front of the palm between the fingers, i.e. the boxes of :mod:`stack.geometry.hand`.

    Args:
      hand: the hand geometry.
      width: distance between the inner finger faces; None draws the fully open hand
        (``hand.max_aperture``). Clipped to [hand.min_aperture, hand.max_aperture].
      stem_length: length of the approach stem behind the palm, metres.
    """
    if width is None:
        width = hand.max_aperture
    a = 0.5 * float(np.clip(width, hand.min_aperture, hand.max_aperture))  # inner face, |y|
    r = a + hand.finger_width                                              # outer face, |y|
    front = 0.5 * hand.finger_depth                  # finger tips, z
    back = -0.5 * hand.finger_depth                  # finger roots = front of the palm, z
    palm = back - hand.palm_depth                    # back of the palm, z
    yz = [(0.0, palm - stem_length), (0.0, palm), (r, palm), (r, front), (a, front), (a, back),
          (-a, back), (-a, front), (-r, front), (-r, palm), (0.0, palm)]
    pts = np.zeros((len(yz), 3))
    pts[:, 1:] = yz
    return pts


def hand_outlines_W(X_WG: np.ndarray, hand: HandGeometry, widths: np.ndarray | None = None,
                    ) -> np.ndarray:
    """(N, 11, 3) hand outlines in W for N grasp poses X_WG (N, 4, 4).

    ``widths`` (N,) sets each grasp's finger opening (see :func:`hand_outline_G`); None draws
    every hand fully open.
    """
    X_WG = np.asarray(X_WG, dtype=float).reshape(-1, 4, 4)
    n = len(X_WG)
    if widths is None:
        p_G = np.broadcast_to(hand_outline_G(hand), (n, 11, 3))
    else:
        widths = np.asarray(widths, dtype=float).reshape(n)
        a = 0.5 * np.clip(widths, hand.min_aperture, hand.max_aperture)
        # The outline's y coordinates are +-a or +-(a + finger_width) or 0: scale the unit
        # pattern per grasp rather than looping in Python.
        open_G = hand_outline_G(hand)
        a0 = 0.5 * hand.max_aperture
        y0 = open_G[:, 1]
        is_outer = np.isclose(np.abs(y0), a0 + hand.finger_width)
        sign = np.sign(y0)
        y = sign[None, :] * (a[:, None] + np.where(is_outer, hand.finger_width, 0.0)[None, :])
        p_G = np.broadcast_to(open_G, (n, 11, 3)).copy()
        p_G[:, :, 1] = y
    return np.einsum("nij,nkj->nki", X_WG[:, :3, :3], p_G) + X_WG[:, None, :3, 3]


def _rgba(color, n: int | None = None) -> np.ndarray | None:
    """Colour(s) as uint8 RGBA; floats are taken in [0, 1], integers in [0, 255]."""
    if color is None:
        return None
    c = np.asarray(color)
    if c.dtype.kind == "f":
        c = np.clip(c * 255.0, 0, 255).round()
    c = c.astype(np.uint8)
    if c.shape[-1] == 3:
        c = np.concatenate([c, np.full(c.shape[:-1] + (1,), 255, np.uint8)], axis=-1)
    return c


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3), for shading in the viewer."""
    tri = vertices[faces]
    n_f = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n_v = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(n_v, faces[:, k], n_f)
    norm = np.linalg.norm(n_v, axis=1, keepdims=True)
    return n_v / np.where(norm > 0, norm, 1.0)


def voxel_rows(points: np.ndarray, voxel: float) -> np.ndarray:
    """Sorted rows of ``points`` (M, 3) that are the first of their voxel (cubes of edge
    ``voxel`` metres): the rule of :func:`stack.geometry.cloud.voxel_downsample`."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, np.int64)
    ijk = np.floor(p / voxel).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    keys = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


def _pose_moved(X_old: np.ndarray, X_new: np.ndarray, tolerance: tuple[float, float]) -> bool:
    """Whether X_new is farther than ``tolerance`` (metres, radians) from X_old."""
    if np.linalg.norm(X_new[:3, 3] - X_old[:3, 3]) > tolerance[0]:
        return True
    cos = 0.5 * (np.trace(X_old[:3, :3].T @ X_new[:3, :3]) - 1.0)
    return bool(np.arccos(np.clip(cos, -1.0, 1.0)) > tolerance[1])


def _part(name: str) -> str:
    """One entity-path part for a body or link name (escapes '/', spaces, ...)."""
    return rr.escape_entity_path_part(str(name))


class Recorder:
    """Logs one run to an ``.rrd`` file; usable as a context manager.

    Args:
      path: output file (its folder is created). None gives a disabled recorder whose calls
        all return at once, so callers need no ``if recorder`` checks.
      application_id: rerun application id (groups recordings in the viewer).
      recording_id: rerun recording id; None lets rerun pick a random one.
      detail: "compact" (the default) or "full" (:data:`RECORDING_DETAILS`, the module
        docstring).

    Every method accepts empty inputs (no points, no grasps, no bodies) without raising.
    Logging after :meth:`close` raises RuntimeError.
    """

    def __init__(self, path: str | Path | None, application_id: str = "qd_stack",
                 recording_id: str | None = None, detail: str = RECORDING_DETAILS[0]):
        if detail not in RECORDING_DETAILS:
            raise ValueError(f"Recorder: detail must be one of {RECORDING_DETAILS}, got {detail!r}")
        self.path = None if path is None else Path(path)
        self.enabled = self.path is not None
        self.detail = detail
        self.compact = detail == "compact"
        self._closed = False
        self._links_with_axes: set[str] = set()
        self._static_meshes: dict[str, str] = {}   # entity -> fingerprint of the mesh logged there
        self._last_pose: dict[str, np.ndarray] = {}  # entity -> the pose last logged (compact)
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id,
                                       default_enabled=self.enabled,
                                       batcher_config=rr.ChunkBatcherConfig(flush_tick=FLUSH_TICK_S))
        if not self.enabled:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec.save(str(self.path))
        # W is z-up; at the root so that "world/..." and "camera/..." share one 3D space.
        self._rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # ---------------------------------------------------------------- life cycle

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Flushes everything to the file and closes it (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.enabled:
            self._rec.flush()
            self._rec.disconnect()  # ends the file sink: writes the footer and closes the file

    def _active(self) -> bool:
        if self._closed:
            raise RuntimeError(f"Recorder({self.path}) is closed")
        return self.enabled

    @property
    def stream(self) -> rr.RecordingStream:
        """The underlying stream, for logging anything this class does not cover."""
        return self._rec

    # ---------------------------------------------------------------- time

    def set_time(self, t_sim: float) -> None:
        """Sets the ``sim_time`` timeline to ``t_sim`` seconds of simulated time."""
        if self._active():
            self._rec.set_time(SIM_TIME, duration=float(t_sim))

    def set_attempt(self, attempt_index: int) -> None:
        """Sets the ``attempt`` sequence timeline (the index of the grasp attempt)."""
        if self._active():
            self._rec.set_time(ATTEMPT, sequence=int(attempt_index))

    # ---------------------------------------------------------------- scene and robot

    def log_meshes_static(self, meshes: Mapping[str, tuple], prefix: str = OBJECTS_PREFIX
                          ) -> None:
        """Logs meshes once (static), at ``<prefix>/<name>``.

        A mesh equal to the one this recorder already logged at the same entity (the robot's
        links, once per round of a run) is not written again.

        Args:
          meshes: name -> (vertices (V, 3) in the body frame B, metres; faces (F, 3) int;
            colour: RGB(A), floats in [0, 1] or ints in [0, 255], or None).
          prefix: parent entity ("world/objects" for bodies, "world/robot" for links).
        """
        if not self._active():
            return
        for name, (vertices, faces, color) in meshes.items():
            v = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
            f = np.asarray(faces, dtype=np.uint32).reshape(-1, 3)
            if len(v) == 0 or len(f) == 0:
                continue
            entity = f"{prefix}/{_part(name)}"
            rgba = _rgba(color)
            fingerprint = hashlib.sha256(v.tobytes() + f.tobytes()
                                         + (b"" if rgba is None else rgba.tobytes())).hexdigest()
            if self._static_meshes.get(entity) == fingerprint:
                continue
            self._static_meshes[entity] = fingerprint
            self._rec.log(entity,
                          rr.Mesh3D(vertex_positions=v, triangle_indices=f,
                                    vertex_normals=_vertex_normals(v, f.astype(np.int64)),
                                    albedo_factor=rgba),
                          static=True)

    def log_body_poses(self, X_WB: Mapping[str, np.ndarray], prefix: str = OBJECTS_PREFIX
                       ) -> None:
        """Logs each body's pose X_WB (4x4, metres) at the current time, at ``<prefix>/<name>``.

        The static mesh logged there by :meth:`log_meshes_static` moves with it. A compact
        recorder logs a body only when it moved by :data:`COMPACT_POSE_TOLERANCE` since it last
        logged it, and as a quaternion; a full one logs every pose as a 3x3 matrix. A pose that
        is not finite (a simulation that diverged) is not logged: the body stays where it was
        last seen.
        """
        if not self._active():
            return
        for name, X in X_WB.items():
            X = np.asarray(X, dtype=float).reshape(4, 4)
            if not np.isfinite(X).all():
                continue
            entity = f"{prefix}/{_part(name)}"
            if not self.compact:
                self._rec.log(entity, rr.Transform3D(translation=X[:3, 3], mat3x3=X[:3, :3]))
                continue
            last = self._last_pose.get(entity)
            if last is not None and not _pose_moved(last, X, COMPACT_POSE_TOLERANCE):
                continue
            self._last_pose[entity] = X
            q = rr.Quaternion(xyzw=Rotation.from_matrix(X[:3, :3]).as_quat())
            self._rec.log(entity, rr.Transform3D(translation=X[:3, 3], quaternion=q))

    def log_robot_links(self, X_WL: Mapping[str, np.ndarray], axis_length: float = 0.05
                        ) -> None:
        """Logs each robot link's frame X_WL (4x4, metres) at the current time.

        At ``world/robot/<link>``; the first time a link is seen it also gets static axes of
        ``axis_length`` metres (x red, y green, z blue) so the arm is visible without meshes.
        """
        if not self._active():
            return
        for name in X_WL:
            if name not in self._links_with_axes:
                self._links_with_axes.add(name)
                self._rec.log(f"{ROBOT_PREFIX}/{_part(name)}",
                              rr.TransformAxes3D(axis_length), static=True)
        self.log_body_poses(X_WL, prefix=ROBOT_PREFIX)

    def log_robot_link_meshes(self, meshes: Mapping[str, tuple]) -> None:
        """Logs link meshes once: name -> (vertices (V, 3) in the link frame L, faces, colour)."""
        self.log_meshes_static(meshes, prefix=ROBOT_PREFIX)

    # ---------------------------------------------------------------- sensing

    def log_cloud(self, points_W: np.ndarray, colors: np.ndarray | None = None,
                  path: str = CLOUD_ENTITY, radius: float = 0.002, max_points: int | None = None
                  ) -> None:
        """Logs a point cloud (M, 3) in W, metres, at the current time.

        Non-finite points are dropped. A compact recorder keeps one point per
        :data:`COMPACT_CLOUD_VOXEL` voxel (the first, in the cloud's order). Then, above
        ``max_points`` (None: no cap), a random subset of that many (the same for the same
        cloud). ``colors`` (M, 3|4): floats in [0, 1] or uint8; None lets the viewer choose.
        ``radius`` in metres. An empty cloud logs an empty batch, which clears the previous
        cloud from the view.
        """
        if not self._active():
            return
        p = np.asarray(points_W, dtype=np.float32).reshape(-1, 3)
        rows = np.flatnonzero(np.isfinite(p).all(axis=1))
        if self.compact:
            rows = rows[voxel_rows(p[rows], COMPACT_CLOUD_VOXEL)]
        if max_points is not None and len(rows) > max_points:
            rows = np.sort(np.random.default_rng(0).choice(rows, int(max_points), replace=False))
        c = None
        if colors is not None:
            c = _rgba(np.asarray(colors).reshape(len(p), -1))
            c = c if len(rows) == len(p) else c[rows]
        if len(rows) != len(p):
            p = p[rows]
        self._rec.log(path, rr.Points3D(p, colors=c, radii=rr.Radius.ui_points(1.5)
                                        if radius is None else float(radius)))

    def log_depth_image(self, depth: np.ndarray, path: str = DEPTH_ENTITY,
                        X_WC: np.ndarray | None = None, intrinsics: tuple | None = None) -> None:
        """Logs a depth image (H, W) in metres at the current time.

        Pixels that are not finite or not positive (Drake's too-near 0 and too-far inf) are
        stored as 0, which rerun treats as "no depth". A compact recorder keeps every
        :data:`COMPACT_DEPTH_STRIDE`-th pixel of every such row, in millimetres (uint16; the
        Pinhole's intrinsics scaled to match); a full one every pixel, float32 metres.

        Args:
          depth: (H, W) depths along the camera's z axis, metres.
          path: entity of the image; its Pinhole goes there too.
          X_WC: optional 4x4 pose of the camera frame C (+z forward, +x right, +y down, as in
            Drake) in W, logged as a Transform3D at the parent of ``path`` ("camera"), or at
            ``path`` itself when it has no parent.
          intrinsics: optional (fx, fy, cx, cy, width, height), pixels.
        """
        if not self._active():
            return
        d = np.asarray(depth, dtype=np.float32)
        if d.ndim != 2 or d.size == 0:
            return
        d = np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0))
        k = COMPACT_DEPTH_STRIDE if self.compact else 1
        if k > 1:
            d = d[::k, ::k]
        parent = path.rsplit("/", 1)[0] if "/" in path.strip("/") else path
        if X_WC is not None:
            X = np.asarray(X_WC, dtype=float).reshape(4, 4)
            self._rec.log(parent, rr.Transform3D(translation=X[:3, 3], mat3x3=X[:3, :3]))
        if intrinsics is not None:
            fx, fy, cx, cy, width, height = intrinsics
            if k > 1:  # pixel i of the kept ones is pixel k * i: centres (i + 0.5) <- (k i + 0.5)
                fx, fy = fx / k, fy / k
                cx, cy = (cx - 0.5) / k + 0.5, (cy - 0.5) / k + 0.5
                width, height = d.shape[1], d.shape[0]
            self._rec.log(path, rr.Pinhole(focal_length=[float(fx), float(fy)],
                                           principal_point=[float(cx), float(cy)],
                                           width=int(width), height=int(height),
                                           camera_xyz=rr.ViewCoordinates.RDF,
                                           image_plane_distance=0.1))
        if self.compact:
            mm = np.rint(np.minimum(d, np.float32(65.535)) * 1000.0).astype(np.uint16)
            self._rec.log(path, rr.DepthImage(mm, meter=1000.0))
        else:
            self._rec.log(path, rr.DepthImage(d, meter=1.0))

    # ---------------------------------------------------------------- grasps

    def log_grasps(self, grasps: Grasps, hand: HandGeometry,
                   path: str = "world/grasps/candidates", color_by_score: bool = True,
                   X_WF: np.ndarray | None = None, at_width: bool = False,
                   radius: float = 0.0008) -> None:
        """Draws each grasp as the hand's outline (see :func:`hand_outline_G`), in one batch.

        Args:
          grasps: poses X_FG; F must be "W" unless ``X_WF`` is given.
          hand: the hand geometry the grasps were made for.
          path: entity path.
          color_by_score: colour red (low) to green (high) by score (:func:`score_colors`);
            otherwise all blue.
          X_WF: optional 4x4 pose of the grasps' frame F in W.
          at_width: draw the fingers at each grasp's width instead of fully open.
          radius: line radius, metres.

        Zero grasps log an empty batch (clearing the previous candidates).
        """
        if not self._active():
            return
        poses = grasps.poses
        if len(grasps) and grasps.frame != "W":
            if X_WF is None:
                raise ValueError(f"log_grasps: grasps are in frame {grasps.frame!r}; pass X_WF")
        if X_WF is not None:
            poses = np.einsum("ij,njk->nik", np.asarray(X_WF, float), poses)
        strips = hand_outlines_W(poses, hand, grasps.widths if at_width else None)
        if color_by_score:
            colors = score_colors(grasps.scores)
        else:
            colors = np.tile(np.array(PLAIN_GRASP_COLOR, np.uint8), (len(grasps), 1))
        self._rec.log(path, rr.LineStrips3D(strips.astype(np.float32), colors=colors,
                                            radii=float(radius)))

    def log_chosen_grasp(self, X_WG: np.ndarray | None, width: float | None, hand: HandGeometry,
                         path: str = "world/grasps/chosen", radius: float = 0.002) -> None:
        """Draws the selected grasp X_WG (4x4) in magenta, fingers at ``width`` metres.

        ``width`` None draws the open hand; ``X_WG`` None clears the chosen grasp.
        """
        if not self._active():
            return
        if X_WG is None:
            self._rec.log(path, rr.LineStrips3D(np.zeros((0, 11, 3), np.float32)))
            return
        widths = None if width is None else np.array([float(width)])
        strips = hand_outlines_W(np.asarray(X_WG, float).reshape(1, 4, 4), hand, widths)
        self._rec.log(path, rr.LineStrips3D(strips.astype(np.float32),
                                            colors=[CHOSEN_GRASP_COLOR], radii=float(radius)))

    def log_selection(self, refined, hand: HandGeometry, path: str = "world/grasps") -> None:
        """Draws what the selection hierarchy made of a detection (a
        :class:`stack.selection.hierarchy.Refined` in W): cluster inliers coloured by cluster, the
        cluster centres in cyan, and the other collision-free refined grasps by score. None
        clears the three entities."""
        if not self._active():
            return
        empty = rr.LineStrips3D(np.zeros((0, 11, 3), np.float32))
        if refined is None:
            for sub in ("clusters/inliers", "clusters/centers", "refined"):
                self._rec.log(f"{path}/{sub}", empty)
            return
        g, labels = refined.grasps, np.asarray(refined.labels)
        inl = np.flatnonzero(labels >= 0)
        if len(inl):
            palette = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200],
                                [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230]], np.uint8)
            colors = np.concatenate([palette[labels[inl] % len(palette)],
                                     np.full((len(inl), 1), 255, np.uint8)], axis=1)
            strips = hand_outlines_W(g.poses[inl], hand, g.widths[inl])
            self._rec.log(f"{path}/clusters/inliers", rr.LineStrips3D(
                strips.astype(np.float32), colors=colors, radii=0.0008))
        else:
            self._rec.log(f"{path}/clusters/inliers", empty)
        c = refined.centers
        if len(c):
            strips = hand_outlines_W(c.poses, hand, c.widths)
            self._rec.log(f"{path}/clusters/centers", rr.LineStrips3D(
                strips.astype(np.float32), colors=[CENTER_GRASP_COLOR], radii=0.0015))
        else:
            self._rec.log(f"{path}/clusters/centers", empty)
        rest = np.flatnonzero((labels < 0) & np.asarray(refined.free, bool))
        if len(rest):
            self.log_grasps(g.subset(rest), hand, path=f"{path}/refined", at_width=True)
        else:
            self._rec.log(f"{path}/refined", empty)

    def log_plan(self, plan: Mapping | None, tool0_paths_W: list | None = None,
                 path: str = "world/plan/tool0_path") -> None:
        """Logs the chosen grasp's plan: ``plan`` a JSON-like dict (group, score, IK solutions,
        durations) at ``plan``; ``tool0_paths_W`` a list of (K, 3) tool0 positions, one per
        timed trajectory, drawn as line strips. None clears both."""
        if not self._active():
            return
        if plan is None:
            self._rec.log(path, rr.LineStrips3D(np.zeros((0, 2, 3), np.float32)))
            self._rec.log(PLAN_ENTITY, rr.AnyValues(**{PLAN_JSON_FIELD: "null"}))
            return
        self._rec.log(PLAN_ENTITY,
                      rr.AnyValues(**{PLAN_JSON_FIELD: json.dumps(dict(plan), default=json_default)}))
        if tool0_paths_W:
            colors = np.array([[255, 160, 0, 255], [255, 0, 255, 255], [0, 200, 120, 255]], np.uint8)
            self._rec.log(path, rr.LineStrips3D([np.asarray(p, np.float32) for p in tool0_paths_W],
                                                colors=colors[np.arange(len(tool0_paths_W)) % 3],
                                                radii=0.002))

    def log_observation(self, observation: Mapping) -> None:
        """Logs one look of the camera (a JSON-like dict) at ``observations``, for
        :func:`stack.io.readback.read_observations`."""
        if not self._active():
            return
        self._rec.log(OBSERVATIONS_ENTITY, rr.AnyValues(
            **{OBSERVATION_JSON_FIELD: json.dumps(dict(observation), default=json_default)}))

    # ---------------------------------------------------------------- outcomes and text

    def log_attempt(self, attempt: Mapping) -> None:
        """Logs one grasp attempt's outcome at the current time.

        ``attempt`` is a JSON-like dict, for instance with keys round, attempt, object,
        category, success, failure_reason, X_WG (4x4 as nested lists), timings (dict of
        seconds). It is written twice: a readable TextLog line at ``log/attempts`` and, for
        reading back, an AnyValues field ``attempt_json`` at ``attempts``.
        :func:`stack.io.readback.read_attempts` returns dicts equal to what was logged for JSON
        types (str, int, float, bool, None, lists, dicts with str keys); numpy arrays and
        scalars come back as lists and Python numbers, tuples as lists.
        """
        if not self._active():
            return
        text = json.dumps(dict(attempt), default=json_default)
        self._rec.log(ATTEMPTS_ENTITY, rr.AnyValues(**{ATTEMPT_JSON_FIELD: text}))
        ok = bool(attempt.get("success", False))
        line = (f"round {attempt.get('round', '?')} attempt {attempt.get('attempt', '?')}: "
                f"{attempt.get('object', '?')} ({attempt.get('category', '?')}) "
                + ("success" if ok else f"FAILED: {attempt.get('failure_reason') or 'unknown'}"))
        self._rec.log(ATTEMPTS_LOG_ENTITY, rr.TextLog(
            line, level=rr.TextLogLevel.INFO if ok else rr.TextLogLevel.WARN))

    def log_metrics(self, metrics: Mapping[str, float]) -> None:
        """Logs scalars at ``metrics/<key>`` at the current time (a '/' in a key nests)."""
        if not self._active():
            return
        for key, value in metrics.items():
            self._rec.log(f"{METRICS_PREFIX}/{key.strip('/')}", rr.Scalars(float(value)))

    def log_text(self, message: str, level: str = "INFO", path: str = "log/messages") -> None:
        """Logs a text line; ``level`` is one of TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL."""
        if not self._active():
            return
        self._rec.log(path, rr.TextLog(str(message), level=str(level).upper()))
