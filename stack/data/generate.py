"""Training data for ROT and GC: rendered single views of randomly scaled objects, labelled grasps.

The library of ``python -m stack.generate_data``; the files it writes are described in
:mod:`stack.data.format`, and :class:`stack.data.dataset.Dataset` reads them.

What it does, per object instance i (``make_object_set(object_set, objects, seed)``, object i
scaled by ``random_scale`` with ``default_rng([seed, 10, i])``) and per view v of ``views``
(camera poses X_OC on a sphere of ``radius`` 0.5 m, ``view_poses`` with ``default_rng([seed, 11,
i])``): render the cloud in the camera frame C, drop non-finite points, keep at most
``max_cloud_points`` of them (a seeded uniform subset, in their original order), sample
``samples`` of the kept points without replacement, and for each sampled point and each of the
196 orientations of ``orientation_set()`` push the hand to contact with the kept cloud and label
the resulting pose against the scaled mesh (``label_grasps``: collision-free and antipodal). A
push that finds no pose is label 0 with ``rot_valid`` False. The hand is ``--hand FILE`` (default
the Robotiq 2F-85's, :func:`stack.geometry.hand.default_hand`): the push, the labels and so the
GC set are made with it, and the manifest records it (``config.hand``). The objects, their
scales, the views and the sampled points do not depend on the hand, so datasets made for two
hands with the same arguments hold the same clouds. Every random draw of view v comes
from ``SeedSequence([seed, 12, i, v])`` (noise, cloud cap, point sample, GC subset), so the data
never depends on worker scheduling, on interruptions, or on which other chunks exist.

GC set, per view: a balanced subset of the valid poses, ``k = min(#positives, #negatives,
gc_per_view // 2)`` positives and as many negatives, drawn without replacement (seeded); a view
without positives (or without negatives) contributes no GC pose. With the defaults (100 per
view) a paper-scale run (300 objects x 20 views) gives at most 600 k GC poses, the paper's size.

Split by object instance (``--split train,val,test`` fractions): objects are shuffled within
each category (seeded), categories laid end to end in a seeded order, and each object in turn
goes to the split furthest below its quota (largest deficit ``(p+1) f_s - n_s``): the totals are
the fractions to within one object and each category is spread over the splits as evenly as its
count allows. Train, val and test never share an instance; the split is stored per object.

Chunk size: one chunk per object (``--chunk-size`` = views, the default 20) keeps the manifest
small; the manifest is rewritten after every chunk, so thousands of tiny chunks cost more in
manifest writes than in data. A kill loses at most the chunks in flight (one per worker).

Resume: run the same command again. Chunks whose file matches the manifest's sha256 are kept;
a missing, corrupt or half-written chunk is made again; leftover ``*.tmp`` files are removed.
Every file is written to a temporary name, fsynced and renamed, so a killed run loses at most
the chunks in flight, and a resumed run writes the same bytes an uninterrupted one would. Other
arguments (or another ``--hand``) into an existing DIR are refused, naming what differs.

Workers: each chunk is a task of :func:`stack.executor.tasks.run_tasks`, the executor that physics
trials use too. ``--workers 1`` runs in this process; more is a process pool with the ``spawn``
start method (numba's OpenMP threads must not be forked), each worker with ``NUMBA_NUM_THREADS =
OMP_NUM_THREADS = max(1, cpus // workers)`` unless set already; ``--ray-address`` makes the
chunks on a running Ray cluster. A chunk that fails (raises, or its worker dies twice more)
does not stop the others: the run ends with status 1 naming it, and a rerun makes it again.
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import json
import logging
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from stack.data.format import (
    CHUNK_DIR,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_NAME,
    chunk_arrays,
    chunk_counts,
    code_version,
    label_kwargs,
    npz_bytes,
    orientation_checksum,
    view_record,
)
from stack.executor.tasks import run_tasks
from stack.geometry.depth_noise import NAMED as NAMED_NOISE
from stack.geometry.depth_noise import depth_noise
from stack.geometry.hand import HandGeometry, default_hand
from stack.io.files import atomic_write, file_sha256
from stack.objects import load_mesh_dir, make_object_set, mesh_digest, object_set_names

#: Environment variable naming a module to use in place of the real hypotheses/render/labels
#: functions (tests use it to run the pipeline fast in subprocesses; see ``load_backend``).
BACKEND_ENV = "QD_GENERATE_DATA_BACKEND"

#: The labeller's friction coefficient by default, the paper's mu = 0.5: the value of
#: ``stack.groundtruth.antipodal.DEFAULT_FRICTION_COEFFICIENT``, written here so that this module
#: need not load numba (a test checks the two agree).
DEFAULT_FRICTION_COEFFICIENT = 0.5


class BadInput(ValueError):
    """Arguments or inputs that cannot make a dataset (exit status 2)."""


class ConfigMismatch(BadInput):
    """The output directory holds a dataset made with other arguments."""


class ChunkFailed(RuntimeError):
    """A task raised; the message names the chunk and holds the worker's traceback."""


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """Everything that shapes the data (stored in the manifest and compared on resume).

    Attributes:
      object_set: a named set (``household``, ``bbbcm``) or a folder of meshes (absolute path).
      views: camera views per object.
      samples: points sampled per view's cloud.
      objects: object instances.
      seed: the one seed every random stream derives from (0 is a seed).
      chunk_size: views per chunk file.
      split: (train, val, test) fractions, summing to 1.
      gc_per_view: most GC poses kept per view (half positive, half negative).
      max_cloud_points: cap on the stored (and pushed-against) cloud per view.
      noise_std: Gaussian depth noise passed to ``render_view``, metres.
      depth_noise: the camera's noise model passed to ``render_view``, a name of
        :data:`stack.geometry.depth_noise.NAMED` ("none": exact depth).
      radius: camera sphere radius, metres (isolated objects).
      scenes: 0: isolated objects (one chunk per object and group of views); N > 0: N
        table-top scenes of the objects instead (:mod:`stack.data.scenes`; ``views`` per scene).
      scene_objects: (fewest, most) objects per scene.
      label_friction: the friction coefficient mu of the labels' antipodal test (the friction
        cone's half-angle is atan(mu)); the default is the labeller's, the paper's 0.5.
    """

    object_set: str
    views: int
    samples: int
    objects: int
    seed: int = 0
    chunk_size: int = 20
    split: tuple[float, float, float] = (0.7, 0.15, 0.15)
    gc_per_view: int = 100
    max_cloud_points: int = 8192
    noise_std: float = 0.0
    radius: float = 0.5
    scenes: int = 0
    scene_objects: tuple[int, int] = (1, 10)
    depth_noise: str = "none"
    label_friction: float = DEFAULT_FRICTION_COEFFICIENT

    def validate(self) -> None:
        """Raises BadInput naming the first argument out of range."""
        for name in ("views", "samples", "objects", "chunk_size"):
            if getattr(self, name) < 1:
                raise BadInput(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.gc_per_view < 0:
            raise BadInput(f"--gc-per-view must be >= 0, got {self.gc_per_view}")
        if self.max_cloud_points < self.samples:
            raise BadInput(f"--max-cloud-points ({self.max_cloud_points}) must be >= "
                           f"--samples ({self.samples})")
        if len(self.split) != 3 or min(self.split) < 0 or abs(sum(self.split) - 1.0) > 1e-6:
            raise BadInput(f"--split needs three fractions >= 0 summing to 1 (train,val,test), "
                           f"got {self.split}")
        if not self.noise_std >= 0 or not self.radius > 0:
            raise BadInput(f"need --noise-std >= 0 and radius > 0, got {self.noise_std}, {self.radius}")
        if self.scenes < 0:
            raise BadInput(f"--scenes must be >= 0 (0: isolated objects), got {self.scenes}")
        lo, hi = self.scene_objects
        if self.scenes and not 1 <= lo <= hi:
            raise BadInput(f"--scene-objects needs 1 <= fewest <= most, got {lo},{hi}")
        if self.depth_noise not in NAMED_NOISE:
            raise BadInput(f"--depth-noise: unknown model {self.depth_noise!r}; "
                           f"use one of {sorted(NAMED_NOISE)}")
        if not (math.isfinite(self.label_friction) and self.label_friction > 0):
            raise BadInput(f"--label-friction must be a friction coefficient > 0, got {self.label_friction}")

    def to_dict(self) -> dict:
        """The fields as the manifest stores them; a dataset of isolated objects has no scene
        keys, one with exact depth no ``depth_noise``, and one labelled at the labeller's default
        friction no ``label_friction`` (so that datasets made before those existed resume; the
        manifest's ``function_defaults`` holds that default)."""
        d = dataclasses.asdict(self)
        if self.depth_noise == "none":
            del d["depth_noise"]
        if self.label_friction == DEFAULT_FRICTION_COEFFICIENT:
            del d["label_friction"]
        else:
            d["label_friction"] = float(self.label_friction)
        d["split"] = [float(x) for x in self.split]
        if self.scenes:
            d["scene_objects"] = [int(x) for x in self.scene_objects]
        else:
            del d["scenes"], d["scene_objects"]
        return d


# ------------------------------------------------------------------------------------------
# The functions this module calls (hypotheses, the push, rendering, labels), loaded lazily.


class Backend:
    """The geometric functions a task needs, from ``stack.detection.hypotheses``, ``stack.geometry.push``,
    ``stack.groundtruth.render`` and ``stack.groundtruth.labels`` (or from the module named by
    ``$QD_GENERATE_DATA_BACKEND``)."""

    def __init__(self, module_name: str | None = None):
        if module_name:
            m = importlib.import_module(module_name)
            hyp = push = ren = lab = m
        else:
            # Imported here, not at the top: a stand-in backend (the tests') never loads open3d
            # and the numba kernels, which cost seconds in every worker process.
            from stack.detection import hypotheses as hyp
            from stack.geometry import push
            from stack.groundtruth import labels as lab
            from stack.groundtruth import render as ren
        self.name = module_name or "stack"
        self.orientation_set = hyp.orientation_set
        self.push_to_contact = push.push_to_contact
        self.view_poses = ren.view_poses
        self.render_view = ren.render_view
        self.random_scale = ren.random_scale
        self.RenderError = ren.RenderError
        self.label_grasps = lab.label_grasps

    def defaults(self) -> dict:
        """The keyword defaults of the push and the labels (step, friction, contact distance...),
        stored in the manifest: they shape the labels as much as the arguments do."""
        out = {}
        for fn in (self.push_to_contact, self.label_grasps, self.render_view):
            params = {}
            for name, p in inspect.signature(fn).parameters.items():
                if (p.default is not inspect.Parameter.empty
                        and isinstance(p.default, (int, float, str, bool))):
                    params[name] = p.default
            out[fn.__name__] = params
        return out


_BACKEND: Backend | None = None


def load_backend() -> Backend:
    """The process's backend (the real modules unless ``$QD_GENERATE_DATA_BACKEND`` is set)."""
    global _BACKEND
    if _BACKEND is None:
        _BACKEND = Backend(os.environ.get(BACKEND_ENV) or None)
    return _BACKEND


# ------------------------------------------------------------------------------------------
# Objects and splits.


def load_objects(object_set: str, count: int, seed: int):
    """(objects, rejected [(path, reason)]) from ``make_object_set``; BadInput when unusable."""
    rejected: list[tuple[str, str]] = []

    class _Catch(logging.Handler):
        def emit(self, record):
            # sets.py logs "object set %s: skipped %s: %s" % (directory, path, reason).
            if isinstance(record.args, tuple) and len(record.args) == 3:
                rejected.append((str(record.args[1]), str(record.args[2])))

    sets_log = logging.getLogger("stack.objects.sets")
    handler = _Catch(level=logging.WARNING)
    sets_log.addHandler(handler)
    try:
        objects = make_object_set(object_set, count, seed)
    except (ValueError, OSError) as e:  # unknown set, missing/empty folder, no usable mesh
        raise BadInput(str(e)) from None
    finally:
        sets_log.removeHandler(handler)
    for path, reason in rejected:
        print(f"generate_data: warning: skipped mesh {path}: {reason}", file=sys.stderr)
    if not objects:
        raise BadInput(f"object set {object_set!r} gave no objects")
    return objects, rejected


def assign_splits(categories: list[str], fractions, seed: int) -> list[str]:
    """Split name ("train", "val", "test") per object, by instance; see the module doc."""
    names = ("train", "val", "test")
    f = np.asarray(fractions, dtype=np.float64)
    rng = np.random.default_rng([seed, 4])
    cats = sorted(set(categories))
    cat_order = [cats[i] for i in rng.permutation(len(cats))]
    order = []
    for c in cat_order:
        members = [i for i, ci in enumerate(categories) if ci == c]
        order.extend(members[j] for j in rng.permutation(len(members)))
    counts = np.zeros(3)
    split = [""] * len(categories)
    for p, i in enumerate(order):
        s = int(np.argmax((p + 1) * f - counts - np.where(f > 0, 0.0, np.inf)))
        counts[s] += 1
        split[i] = names[s]
    return split


# ------------------------------------------------------------------------------------------
# One chunk: an object and a group of its views.


def view_rngs(seed: int, object_index: int, view_index: int) -> list[np.random.Generator]:
    """The four generators of one view: render noise, cloud cap, point sample, GC subset."""
    return [np.random.default_rng(s)
            for s in np.random.SeedSequence([seed, 12, object_index, view_index]).spawn(4)]


def make_chunk(spec: dict) -> tuple[str, bytes, dict]:
    """Renders and labels the views of one chunk.

    Args:
      spec: ``chunk_id``, ``object_index``, ``vertices``/``faces`` (the unscaled mesh),
        ``views`` (view indices), ``config`` (``DataConfig.to_dict()``), ``hand`` (dict).

    Returns:
      (chunk_id, the chunk's npz bytes, stats for the manifest entry).
    """
    B = load_backend()
    cfg = DataConfig(**{**spec["config"], "split": tuple(spec["config"]["split"])})
    if cfg.scenes:
        # here, not at the top: it loads open3d and the numba kernels (see Backend)
        from stack.data.scenes import make_scene_chunk

        return make_scene_chunk(spec)
    hand = HandGeometry.from_dict(spec["hand"])
    i = int(spec["object_index"])
    # a stand-in backend (the tests') need not know the keyword when the depth is exact
    noise_model = {} if cfg.depth_noise == "none" else {"depth_noise": depth_noise(cfg.depth_noise)}
    friction = label_kwargs(spec["config"])
    mesh = trimesh.Trimesh(spec["vertices"], spec["faces"], process=False)
    try:
        mesh = B.random_scale(mesh, np.random.default_rng([cfg.seed, 10, i]))
        bad_mesh = None
    except B.RenderError as e:  # empty, non-finite or degenerate: every view of it is skipped
        bad_mesh = str(e)
    X_OC_all = np.asarray(B.view_poses(cfg.views, radius=cfg.radius,
                                       rng=np.random.default_rng([cfg.seed, 11, i])))
    rotations = np.asarray(B.orientation_set())
    R = len(rotations)
    K = cfg.samples

    kept, skipped, nan_dropped = [], [], 0
    for v in spec["views"]:
        rng_noise, rng_cap, rng_sample, rng_gc = view_rngs(cfg.seed, i, v)
        X_OC = X_OC_all[v]
        if bad_mesh is not None:
            skipped.append({"view": int(v), "kind": "bad_mesh", "reason": bad_mesh})
            continue
        try:
            view = B.render_view(mesh, X_OC, noise_std=cfg.noise_std, rng=rng_noise, **noise_model)
        except B.RenderError as e:
            skipped.append({"view": int(v), "kind": "out_of_frame", "reason": str(e)})
            continue
        points = np.asarray(view.points_C, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(view.normals_C, dtype=np.float64).reshape(-1, 3)
        finite = np.isfinite(points).all(axis=1) & np.isfinite(normals).all(axis=1)
        nan_dropped += int((~finite).sum())
        points, normals = points[finite], normals[finite]
        if len(points) > cfg.max_cloud_points:
            keep = np.sort(rng_cap.choice(len(points), cfg.max_cloud_points, replace=False))
            points, normals = points[keep], normals[keep]
        if len(points) < K:
            skipped.append({"view": int(v), "kind": "too_few_points",
                            "reason": f"cloud has {len(points)} finite points, fewer than --samples {K}"})
            continue
        # float32 is what is stored; push and label from the stored values, so the stored
        # data reproduces the poses.
        points = points.astype(np.float32)
        normals = normals.astype(np.float32)
        sample = rng_sample.choice(len(points), K, replace=False).astype(np.int32)
        centers = points[sample].astype(np.float64)
        poses, valid = B.push_to_contact(points.astype(np.float64), centers, rotations, hand)
        poses = np.asarray(poses)
        valid = np.asarray(valid, dtype=bool).reshape(K, R)
        labels = np.zeros((K, R), dtype=bool)
        if valid.any():
            X_CO = np.linalg.inv(X_OC)
            labels[valid] = np.asarray(B.label_grasps(mesh, X_CO, poses[valid], hand, **friction),
                                       dtype=bool)
        kept.append(view_record(v, X_OC, points, normals, sample, labels, valid, poses, rng_gc,
                                cfg.gc_per_view))

    arrays = chunk_arrays(i, mesh.vertices, mesh.faces, kept, K, R)
    stats = {"scale": float(mesh.metadata.get("scale", float("nan"))),
             **chunk_counts(arrays, skipped, nan_dropped)}
    return spec["chunk_id"], npz_bytes(list(arrays.items())), stats


# ------------------------------------------------------------------------------------------
# The run.

_TOTAL_KEYS = ("points", "rot_labels", "rot_valid", "rot_positives", "gc_poses", "gc_positives",
               "nan_points_dropped")


def _totals(chunks: dict) -> dict:
    def summed(entries):
        t = {k: 0 for k in _TOTAL_KEYS}
        t["views"] = t["views_skipped"] = 0
        reasons: dict[str, int] = {}
        for e in entries:
            for k in _TOTAL_KEYS:
                t[k] += e[k]
            t["views"] += len(e["views"])
            t["views_skipped"] += len(e["skipped_views"])
            for s in e["skipped_views"]:
                reasons[s["kind"]] = reasons.get(s["kind"], 0) + 1
        t["views_skipped_by_reason"] = reasons
        return t

    out = summed(chunks.values())
    out["by_split"] = {s: summed([e for e in chunks.values() if e["split"] == s])
                       for s in ("train", "val", "test")}
    return out


def _diff(old: dict, new: dict, prefix="") -> list[str]:
    lines = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "<absent>"), new.get(k, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            lines += _diff(a, b, prefix + k + ".")
        elif a != b:
            lines.append(f"  {prefix}{k}: {a!r} in the existing dataset, {b!r} now")
    return lines


def _remove_temp_files(out_dir: Path) -> None:
    for d in (out_dir, out_dir / CHUNK_DIR):
        if d.is_dir():
            for p in d.glob("*.tmp"):
                p.unlink(missing_ok=True)


def generate(cfg: DataConfig, out_dir, *, hand: HandGeometry | None = None, workers: int = 1,
             progress: bool = True, task_fn=None, max_chunks: int | None = None,
             ray_address: str | None = None, task_timeout: float | None = None) -> dict:
    """Makes (or resumes) the dataset ``cfg`` in ``out_dir``; returns the final manifest.

    The chunks are tasks of :func:`stack.executor.tasks.run_tasks`: in this process (``workers=1``),
    on a process pool of ``workers``, or on Ray (``ray_address``: "auto" or HOST:PORT of a
    running cluster). A chunk that raises, whose worker dies (after retries) or that runs past
    ``task_timeout`` s does not stop the others; once they are done, the run fails with
    ChunkFailed naming it (and a rerun makes it again).

    Args:
      cfg: what to make.
      out_dir: the dataset folder (created if missing).
      hand: the hand the hypotheses are pushed and labelled with (None: the 2F-85's); an
        existing dataset made with another hand is refused (ConfigMismatch naming the fields).
      workers: processes; 1 runs in this process.
      progress: show a tqdm bar on stderr.
      task_fn: replaces :func:`make_chunk` (tests; picklable for ``workers > 1``).
      max_chunks: stop after making this many chunks (tests and benchmarks; the manifest then
        says ``complete: false`` and a rerun resumes).

    Raises:
      BadInput / ConfigMismatch: see the module doc (exit status 2 from the CLI).
      OSError: a write failed; the temporary file is gone and a rerun resumes.
      ChunkFailed: a task raised.
    """
    cfg.validate()
    task_fn = task_fn or make_chunk
    out_dir = Path(out_dir)
    manifest_path = out_dir / MANIFEST_NAME
    if out_dir.exists() and not out_dir.is_dir():
        raise BadInput(f"--out {out_dir} is a file, not a folder")
    if not manifest_path.exists() and out_dir.exists() and any(out_dir.iterdir()):
        raise BadInput(f"{out_dir} is not empty and holds no {MANIFEST_NAME}; choose an empty or new --out")
    objects, rejected = load_objects(cfg.object_set, cfg.objects, cfg.seed)
    splits = assign_splits([o.category for o in objects], cfg.split, cfg.seed)
    hand = default_hand() if hand is None else hand
    B = load_backend()
    config = {**cfg.to_dict(), "hand": hand.to_dict(),
              "orientation_set_sha256": orientation_checksum(B.orientation_set()),
              "function_defaults": B.defaults()}
    if B.name != "stack":
        config["backend"] = B.name
    object_entries = [
        {"index": i, "name": o.name, "category": o.category, "split": splits[i], "source": o.source,
         "mesh_sha256": mesh_digest(o.mesh)} for i, o in enumerate(objects)]
    code = code_version()

    done: dict[str, dict] = {}
    runs: list[dict] = []
    redone = 0
    if manifest_path.exists():
        try:
            old = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as e:
            raise BadInput(f"{manifest_path} cannot be read ({e}); remove {out_dir} to start over") from None
        if old.get("format") != FORMAT or old.get("format_version") != FORMAT_VERSION:
            raise ConfigMismatch(f"{manifest_path} is not a {FORMAT} v{FORMAT_VERSION} manifest; "
                                 "choose another --out")
        lines = _diff(old.get("config", {}), config)
        old_hand = old.get("config", {}).get("hand", {})
        if old_hand != config["hand"]:
            lines.insert(0, f"  the hand: the dataset was made for {old_hand.get('name')!r}, this run's is "
                            f"{hand.name!r} (pass --hand with the file it was made with)")
        if not lines and old.get("objects") != object_entries:
            lines.append("  objects: the object set gives other objects "
                         "(names, categories, meshes or splits)")
        if lines:
            raise ConfigMismatch(
                f"{out_dir} holds a dataset made with other arguments:\n" + "\n".join(lines) +
                f"\nRun with the same arguments to resume it, or remove {out_dir} (or pick another "
                "--out) to start over.")
        if old.get("code", {}).get("sources_sha256") != code["sources_sha256"]:
            print(f"generate_data: warning: the code changed since {out_dir} was started "
                  f"(git {old.get('code', {}).get('git_commit')} -> {code['git_commit']}); "
                  "chunks made before and after may differ", file=sys.stderr)
        for cid, entry in old.get("chunks", {}).items():
            if file_sha256(out_dir / entry["file"]) == entry["sha256"]:
                done[cid] = entry
            else:
                redone += 1
                print(f"generate_data: warning: chunk {entry['file']} is missing or does not match its "
                      "sha256; it will be made again", file=sys.stderr)
        runs = list(old.get("runs", []))
    (out_dir / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    _remove_temp_files(out_dir)

    specs = []
    scenes = []
    if cfg.scenes:   # the scenes' splits and objects (stack.data.scenes)
        # here, not at the top: it loads open3d and the numba kernels (see Backend)
        from stack.data.scenes import scene_members

        scene_splits = assign_splits(["scene"] * cfg.scenes, cfg.split, cfg.seed)
        for i in range(cfg.scenes):
            pool = [j for j in range(len(objects)) if splits[j] == scene_splits[i]]
            members = scene_members(cfg.seed, i, pool, cfg.scene_objects) if pool else []
            scenes.append({"index": i, "split": scene_splits[i], "objects": members})
            for first in range(0, cfg.views, cfg.chunk_size):
                views = list(range(first, min(cfg.views, first + cfg.chunk_size)))
                specs.append({"chunk_id": f"s{i:04d}_v{views[0]:03d}-{views[-1]:03d}", "scene_index": i,
                              "object_indices": members,
                              "meshes": [(np.asarray(objects[j].mesh.vertices),
                                          np.asarray(objects[j].mesh.faces)) for j in members],
                              "views": views, "config": cfg.to_dict(), "hand": hand.to_dict(),
                              "entry": {"object": i, "name": f"scene{i:04d}", "category": "scene",
                                        "split": scene_splits[i]}})
    for i, o in enumerate(objects if not cfg.scenes else ()):
        for first in range(0, cfg.views, cfg.chunk_size):
            views = list(range(first, min(cfg.views, first + cfg.chunk_size)))
            specs.append({"chunk_id": f"o{i:04d}_v{views[0]:03d}-{views[-1]:03d}", "object_index": i,
                          "vertices": np.asarray(o.mesh.vertices), "faces": np.asarray(o.mesh.faces),
                          "views": views, "config": cfg.to_dict(), "hand": hand.to_dict(),
                          "entry": {"object": i, "name": o.name, "category": o.category, "split": splits[i]}})
    expected = {s["chunk_id"] for s in specs}
    done = {cid: e for cid, e in done.items() if cid in expected}
    todo = [s for s in specs if s["chunk_id"] not in done]
    if max_chunks is not None:
        todo = todo[:max_chunks]

    started = time.time()
    this_run = {"started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
                "chunks_kept": len(done), "chunks_redone": redone, "chunks_made": 0, "workers": workers,
                "code": code, "ended": "running"}

    def manifest(chunks: dict) -> dict:
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "config": config, "code": code,
            "objects": object_entries, **({"scenes": scenes} if cfg.scenes else {}),
            "rejected_meshes": [{"path": p, "reason": r} for p, r in rejected],
            "chunks": {cid: chunks[cid] for cid in sorted(chunks)},
            "totals": _totals(chunks),
            "chunks_expected": len(specs), "chunks_done": len(chunks),
            "complete": len(chunks) == len(specs),
            "runs": runs + [this_run],
        }

    def save_manifest():
        atomic_write(manifest_path, (json.dumps(manifest(done), indent=1) + "\n").encode())

    try:
        save_manifest()
    except OSError as e:
        raise OSError(e.errno, f"cannot write {manifest_path}: {e.strerror or e}") from e
    if done:
        print(f"generate_data: resuming {out_dir}: {len(done)} of {len(specs)} chunks complete, "
              f"{len(todo)} to make", file=sys.stderr)

    entry_of_chunk = {s["chunk_id"]: s["entry"] for s in specs}

    def record(cid: str, data: bytes, stats: dict) -> None:
        path = out_dir / CHUNK_DIR / f"{cid}.npz"
        try:
            atomic_write(path, data)
        except OSError as e:
            raise OSError(e.errno, f"cannot write chunk {path.name} into {out_dir}: {e.strerror or e}; "
                          "the half-written file was removed") from e
        done[cid] = {"file": f"{CHUNK_DIR}/{cid}.npz", **entry_of_chunk[cid], **stats,
                     "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        this_run["chunks_made"] += 1
        save_manifest()

    bar = tqdm(total=len(todo), unit="chunk", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    labels_made = 0
    t0 = time.perf_counter()

    def advance(stats):
        nonlocal labels_made
        labels_made += stats["rot_labels"]
        bar.update(1)
        bar.set_postfix(labels=labels_made,
                        labels_per_s=f"{labels_made / max(time.perf_counter() - t0, 1e-9):.0f}")

    class ChunkSink:
        """The executor's sink: a finished chunk is written and entered in the manifest at once;
        a failed one is remembered (not stored, so a rerun makes it again)."""

        def __init__(self):
            self.failed: list[dict] = []

        def __contains__(self, key):
            return key in done

        def add(self, rec):
            if rec["ok"]:
                cid, data, stats = rec["result"]
                record(cid, data, stats)
                advance(stats)
            else:
                self.failed.append(rec)
                bar.update(1)

    sink = ChunkSink()
    try:  # (SIGTERM arrives here as KeyboardInterrupt: run_tasks turns it into one)
        run_tasks(task_fn, [(s["chunk_id"], (s,)) for s in todo], sink, workers=workers,
                  ray_address=ray_address, progress=False, task_timeout=task_timeout)
        if sink.failed:
            first = sink.failed[0]
            raise ChunkFailed(f"{len(sink.failed)} chunk(s) failed "
                              f"({', '.join(r['key'] for r in sink.failed[:5])}"
                              f"{', ...' if len(sink.failed) > 5 else ''}); the first, {first['key']}: "
                              f"{first['reason']}\n{first.get('traceback', '')}")
    except BaseException as e:
        # Say in the manifest how this run ended, if the disk still takes it.
        this_run["ended"] = ("interrupted" if isinstance(e, KeyboardInterrupt)
                             else f"failed: {type(e).__name__}")
        try:
            save_manifest()
        except OSError:
            pass
        raise
    finally:
        bar.close()
    this_run["ended"] = "complete" if len(done) == len(specs) else "stopped (--max-chunks)"
    this_run["elapsed_s"] = round(time.time() - started, 3)
    save_manifest()
    m = manifest(done)
    m["elapsed_s_this_run"] = this_run["elapsed_s"]
    return m


def make_config(object_set: str, *, views: int, samples: int = 100, objects: int | None = None, seed: int = 0,
                chunk_size: int = 20, split=(0.7, 0.15, 0.15), gc_per_view: int = 100,
                max_cloud_points: int = 8192, noise_std: float = 0.0, scenes: int = 0,
                scene_objects=(1, 10), depth_noise: str = "none",
                label_friction: float = DEFAULT_FRICTION_COEFFICIENT) -> DataConfig:
    """The DataConfig of these arguments: a folder of meshes made absolute, and ``objects`` by
    default 300 for a named set, one per usable mesh of a folder. BadInput for an object set
    that is neither a named set nor a folder, or a folder without usable meshes."""
    count = objects
    if object_set not in object_set_names():
        d = Path(object_set)
        if not d.is_dir():
            raise BadInput(f"unknown object set {object_set!r}: not one of the named sets "
                           f"({', '.join(object_set_names())}) and not a directory of meshes")
        object_set = str(d.resolve())
        if count is None:  # one instance per usable mesh (loads the folder once more to count them)
            try:
                count = len(load_mesh_dir(d)[0])
            except (ValueError, OSError) as e:
                raise BadInput(str(e)) from None
    elif count is None:
        count = 300
    return DataConfig(object_set=object_set, views=views, samples=samples, objects=count,
                      seed=seed, chunk_size=chunk_size, split=tuple(split),
                      gc_per_view=gc_per_view, max_cloud_points=max_cloud_points,
                      noise_std=noise_std, scenes=scenes, scene_objects=tuple(scene_objects),
                      depth_noise=depth_noise, label_friction=float(label_friction))
