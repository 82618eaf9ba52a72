"""The dataset format: a manifest and chunk files (written by :mod:`stack.data.generate`, read
by :class:`stack.data.dataset.Dataset`).

Output directory::

    DIR/manifest.json            # format, config, objects, chunks, totals, complete
    DIR/chunks/o0003_v000-019.npz # one chunk = one object x a group of ``chunk-size`` views
    DIR/chunks/s0003_v000-009.npz # scene data (``--scenes``): one scene x a group of views

In scene data (:mod:`stack.data.scenes`) ``object_index`` is the scene's index, O is the scene's
frame (the table top at z = 0), the mesh is the scene's objects merged, and the manifest adds
``scenes`` (index, split, the object instances drawn) and, per chunk, the objects placed
(``scene_objects``, their ``X_WO``) and those that found no room (``scene_objects_left_out``).

Chunk files are ``.npz`` archives (``np.load`` reads them) written by :func:`npz_bytes`: stored
(uncompressed) members with fixed timestamps and a fixed key order, so equal arrays give equal
bytes. Keys, with n = views kept in the chunk, K = ``samples``, R = 196, P = kept points of all
n views, G = GC poses of the chunk:

=================  =================  =====================================================
key                shape, dtype       meaning
=================  =================  =====================================================
object_index       (), int32          object i
mesh_vertices_O    (Nv, 3) float64    the scaled mesh, object frame O (labels were made on it)
mesh_faces         (Nf, 3) int32
view_index         (n,) int32         view v of each kept view (skipped views are absent)
X_OC               (n, 4, 4) float64  camera pose in O
cloud_offsets      (n+1,) int64       view j's cloud is rows cloud_offsets[j]:cloud_offsets[j+1]
points_C           (P, 3) float32     the kept cloud in the camera frame C, metres
normals_C          (P, 3) float32     unit normals, oriented towards the camera
sample_indices     (n, K) int32       sampled points, indices into the view's own cloud rows
rot_labels         (n, K, R) bool     ground truth per sampled point and orientation
rot_valid          (n, K, R) bool     push to contact found a pose (False -> label False)
gc_poses_CG        (G, 4, 4) float32  balanced GC poses X_CG in the view's camera frame
gc_labels          (G,) bool
gc_view            (G,) int32         view v of each GC pose
gc_sample          (G,) int32         row of sample_indices (which sampled point)
gc_orientation     (G,) int32         orientation index (approach * 4 + rotation)
=================  =================  =====================================================

Skipped views are listed in the chunk's manifest entry (view, kind, reason) and counted in the
totals by kind: ``out_of_frame`` (``render_view`` raised ``RenderError``: the object is out of
the frame), ``too_few_points`` (fewer finite points than ``samples``), ``bad_mesh`` (the scaled
mesh is degenerate: ``random_scale`` raised ``RenderError``; every view of that object). Meshes
that ``make_object_set`` rejects when loading a folder never become objects; they are listed
under ``rejected_meshes``.

Manifest (``manifest.json``, rewritten atomically after every finished chunk): ``format``,
``format_version``, ``config`` (every argument that shapes the data, the hand geometry dict, the
orientation set's sha256, the keyword defaults of ``push_to_contact`` / ``label_grasps`` /
``render_view``: push step, friction coefficient, contact distance...), ``code`` (git commit and
a sha256 of the source files, :func:`code_version`; a change is warned about on resume, not
refused), ``objects`` (index, name, category, split, source, mesh_sha256), ``rejected_meshes``
(path, reason), ``chunks`` (per chunk: file, object, name, category, split, views,
skipped_views, nan_points_dropped, counts of ROT labels / valid / positives and GC poses /
positives, bytes, sha256), ``totals`` (sums, per split too), ``chunks_expected``,
``chunks_done``, ``complete``, and ``runs``: one entry per invocation (start time, chunks kept
from before, chunks redone because their file was missing or corrupt, chunks made, workers,
code version, how it ended: complete / interrupted / failed).
"""
from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path

import numpy as np

from stack.io.files import git_state

FORMAT = "qd-grasp-dataset"
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
CHUNK_DIR = "chunks"
#: Chunk keys, in the order they are written (a fixed order keeps the bytes fixed).
CHUNK_KEYS = (
    "object_index", "mesh_vertices_O", "mesh_faces", "view_index", "X_OC", "cloud_offsets",
    "points_C", "normals_C", "sample_indices", "rot_labels", "rot_valid", "gc_poses_CG",
    "gc_labels", "gc_view", "gc_sample", "gc_orientation",
)
#: Source files (relative to ``stack/``) whose bytes make up the code fingerprint stored in the
#: manifest: the format, the generator and the geometry it calls.
_SOURCE_FILES = ("data/format.py", "data/generate.py", "detection/hypotheses.py", "geometry/push.py",
                 "groundtruth/render.py", "groundtruth/labels.py", "geometry/hand.py",
                 "geometry/hand_collision.py", "groundtruth/antipodal.py", "data/scenes.py",
                 "groundtruth/table_scene.py")


def orientation_checksum(rotations: np.ndarray) -> str:
    """sha256 of the orientation set as float64 bytes (shape included)."""
    R = np.ascontiguousarray(rotations, dtype=np.float64)
    return hashlib.sha256(repr(R.shape).encode() + R.tobytes()).hexdigest()


def code_version() -> dict:
    """Git commit of the repository (``unknown`` outside git) and a sha256 of the source files."""
    here = Path(__file__).resolve().parent.parent   # stack/
    h = hashlib.sha256()
    for name in _SOURCE_FILES:
        p = here / name
        if p.is_file():
            h.update(name.encode() + b"\0" + p.read_bytes())
    return {"git_commit": git_state(here)["git_commit"], "sources_sha256": h.hexdigest()}


def label_kwargs(config: dict) -> dict:
    """The keywords the labellers get from a manifest's ``config`` (``DataConfig.to_dict()``):
    ``friction_coefficient`` where it holds a ``label_friction``, i.e. one that is not the
    labeller's default (so that a stand-in backend, the tests', need not know the keyword)."""
    if "label_friction" not in config:
        return {}
    return {"friction_coefficient": float(config["label_friction"])}


def npz_bytes(arrays: list[tuple[str, np.ndarray]]) -> bytes:
    """An ``.npz`` archive of ``arrays`` (in this order) whose bytes depend only on the arrays.

    ``np.savez`` stamps each member with the current time; here every member is stored
    uncompressed with the zip epoch (1980-01-01) as its time and fixed attributes.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, arr in arrays:
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def view_record(view: int, X_OC: np.ndarray, points: np.ndarray, normals: np.ndarray, sample: np.ndarray,
                labels: np.ndarray, valid: np.ndarray, poses: np.ndarray, rng_gc: np.random.Generator,
                gc_per_view: int) -> dict:
    """One kept view as a chunk stores it, with its GC set: a balanced subset of the valid
    hypotheses, ``k = min(#positives, #negatives, gc_per_view // 2)`` of each, drawn without
    replacement from ``rng_gc`` (none when either kind is missing).

    ``labels`` and ``valid`` are (K, R) over the sampled points and the orientations; ``poses``
    the (K, R, 4, 4) pushed poses X_CG (a label counts only where the push was valid)."""
    K, R = valid.shape
    labels = labels & valid
    pos = np.flatnonzero(labels.ravel())
    neg = np.flatnonzero((valid & ~labels).ravel())
    k = min(len(pos), len(neg), gc_per_view // 2)
    gc_flat = (np.sort(np.concatenate([rng_gc.choice(pos, k, replace=False),
                                       rng_gc.choice(neg, k, replace=False)]))
               if k else np.zeros(0, np.int64))
    return dict(view=int(view), X_OC=X_OC, points=points, normals=normals, sample=sample, labels=labels,
                valid=valid, gc_poses=poses.reshape(K * R, 4, 4)[gc_flat].astype(np.float32),
                gc_labels=labels.ravel()[gc_flat], gc_sample=(gc_flat // R).astype(np.int32),
                gc_orientation=(gc_flat % R).astype(np.int32))


def chunk_arrays(index: int, mesh_vertices, mesh_faces, kept: list[dict], samples: int,
                 orientations: int) -> dict[str, np.ndarray]:
    """The arrays of a chunk (keys :data:`CHUNK_KEYS`, in order) from its kept views
    (:func:`view_record`), ``samples`` points and ``orientations`` per view."""
    n, K, R = len(kept), samples, orientations
    offsets = np.zeros(n + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(d["points"]) for d in kept])

    def cat(key, shape, dtype):
        return np.concatenate([d[key] for d in kept]).astype(dtype) if kept else np.zeros(shape, dtype)

    arrays = {
        "object_index": np.asarray(index, dtype=np.int32),
        "mesh_vertices_O": np.asarray(mesh_vertices, dtype=np.float64).reshape(-1, 3),
        "mesh_faces": np.asarray(mesh_faces, dtype=np.int32).reshape(-1, 3),
        "view_index": np.asarray([d["view"] for d in kept], dtype=np.int32),
        "X_OC": np.asarray([d["X_OC"] for d in kept], dtype=np.float64).reshape(n, 4, 4),
        "cloud_offsets": offsets,
        "points_C": cat("points", (0, 3), np.float32),
        "normals_C": cat("normals", (0, 3), np.float32),
        "sample_indices": np.asarray([d["sample"] for d in kept], dtype=np.int32).reshape(n, K),
        "rot_labels": np.asarray([d["labels"] for d in kept], dtype=bool).reshape(n, K, R),
        "rot_valid": np.asarray([d["valid"] for d in kept], dtype=bool).reshape(n, K, R),
        "gc_poses_CG": cat("gc_poses", (0, 4, 4), np.float32),
        "gc_labels": cat("gc_labels", (0,), bool),
        "gc_view": (np.concatenate([np.full(len(d["gc_labels"]), d["view"], np.int32) for d in kept])
                    if kept else np.zeros(0, np.int32)),
        "gc_sample": cat("gc_sample", (0,), np.int32),
        "gc_orientation": cat("gc_orientation", (0,), np.int32),
    }
    assert tuple(arrays) == CHUNK_KEYS
    return arrays


def chunk_counts(arrays: dict[str, np.ndarray], skipped: list[dict], nan_dropped: int) -> dict:
    """The counts a chunk's manifest entry holds (``views``, ``skipped_views``, points, ROT
    labels / valid / positives, GC poses / positives) from its arrays."""
    n, K, R = arrays["rot_labels"].shape
    return {
        "views": [int(v) for v in arrays["view_index"]],
        "skipped_views": skipped,
        "nan_points_dropped": nan_dropped,
        "points": int(arrays["cloud_offsets"][-1]),
        "rot_labels": int(n * K * R),
        "rot_valid": int(arrays["rot_valid"].sum()),
        "rot_positives": int(arrays["rot_labels"].sum()),
        "gc_poses": len(arrays["gc_labels"]),
        "gc_positives": int(arrays["gc_labels"].sum()),
    }
