"""Antipodal-detection evaluation of QD, QD:ROT, QD:GC and GPD on held-out objects (the library
of ``python -m stack.evaluate``).

Protocol (the paper's "Antipodal Detection Experiments"):

1. Test data. ``object_set`` (a named set or a folder of meshes) gives ``objects``
   instances drawn with ``seed``; each is scaled at random and seen from ``views`` cameras
   on a 0.5 m sphere, and ``samples`` (100) points are drawn from each cloud. This is
   :func:`stack.data.generate.generate` with every object in the test split, written to
   ``eval_data`` (default ``data/eval/<set>-o<objects>-v<views>-s<samples>-seed<seed>``, with
   ``-<hand name>`` appended for a hand other than the 2F-85), so it is made once, in parallel
   (``workers``), and resumes if stopped. The labels of all 196
   hypotheses at every sampled point are part of it. Instances must be new: a named set with
   the seed of the weights' training data makes the same instances, and every evaluated mesh
   is compared (sha256) with the training dataset's when that dataset is on disk
   (:func:`check_new_instances`); an overlap is an error.
2. Each method runs on each view at the same sampled points, the methods interleaved view by
   view (so load on the machine hits them alike), each call timed whole (both stages): ``qd``,
   ``qd-rot``, ``qd-gc`` (:class:`stack.detection.qd.QDDetector`, every candidate kept: ``n_keep`` off)
   and ``gpd`` (:class:`stack.detection.gpd.GPDCandidateGenerator` at those points, scored by GC:
   :class:`GPDAtSamples`). The first view is run once untimed first (compilation). Everything
   uses ``hand`` (``--hand FILE``, default the 2F-85): the test views' labels, the detectors,
   GPD's candidates and their labels; weights made for another hand are refused.
3. Labels: a QD-family candidate is a (point, orientation) hypothesis pushed exactly as in
   the data, so its label is the stored one; a GPD candidate is labelled with
   :func:`stack.groundtruth.labels.label_grasps` on the true mesh, the same rule.
**Table-top scenes** (``scenes`` > 0, ``--scenes N``): the test data are N scenes of the
object set's instances laid on the table (:mod:`stack.data.scenes`: ``views`` wrist-camera views
each, ``samples`` points above the table, every instance in the test split), and every label is
the scene's (:func:`stack.groundtruth.labels.label_scene_grasps`: one object in the closing
region, antipodal on it, the whole hand free of every object and the table): the stored ones
for the QD family, the scene's objects rebuilt from the manifest (their instances, scales and
poses) for GPD and the peers. The per-category rows are then by the scenes' object count.

4. Metrics (:mod:`stack.evaluation.metrics`, :func:`method_metrics`): precision/recall over each
   method's candidates, average precision, precision/DPS (DPS = candidates output at a threshold
   / the method's total seconds), the DPS at precision 0.9, per category the average precision
   and the maximum precision at recall >= 0.1. Plots (:func:`plot_benchmark`): ``pr.png``,
   ``pdps.png``, ``per_category.png``.
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from tqdm import tqdm

from stack.data.dataset import Dataset, DatasetError
from stack.data.generate import BadInput, generate, make_config
from stack.detection.gpd import GPDCandidateGenerator
from stack.detection.hypotheses import orientation_set
from stack.detection.interface import DetectorError, Observation
from stack.detection.networks import WeightsError, metadata_path
from stack.detection.qd import DEFAULT_WEIGHTS, QDDetector, QDParams, make_peer_detector
from stack.evaluation.metrics import (
    average_precision,
    dps_at_precision,
    max_precision,
    precision_at_recall,
    precision_recall,
)
from stack.geometry.hand import HandGeometry, default_hand
from stack.groundtruth.labels import label_grasps, label_scene_grasps
from stack.groundtruth.render import random_scale
from stack.objects import make_object_set

METHODS = ("qd", "qd-rot", "qd-gc", "gpd")
#: The peers (optional packages, README "Peer detectors"): asked for by name in ``--methods``.
PEER_METHODS = ("gpg", "gpg-gc", "contact-graspnet")
COLORS = {"qd": "tab:blue", "qd-rot": "tab:green", "qd-gc": "tab:orange", "gpd": "tab:red",
          "gpg": "tab:brown", "gpg-gc": "tab:purple", "contact-graspnet": "tab:gray"}
LABELS = {"qd": "QD", "qd-rot": "QD:ROT", "qd-gc": "QD:GC", "gpd": "GPD", "gpg": "GPG",
          "gpg-gc": "GPG+GC", "contact-graspnet": "CGN"}


#: The cap on a scene view's stored cloud (2 mm voxels of the 50 x 50 cm around the objects:
#: about what the detector keeps of the loop's cloud there).
SCENE_CLOUD_POINTS = 60_000


class BenchmarkError(ValueError):
    """Arguments or inputs that make the evaluation meaningless; the message says why."""


def parse_methods(text: str) -> list[str]:
    """``--methods``: comma-separated names of :data:`METHODS` and :data:`PEER_METHODS`;
    ValueError naming unknown ones."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    known = METHODS + PEER_METHODS
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise ValueError(f"unknown method(s) {bad}; choose from {', '.join(known)}")
    return names


class GPDAtSamples:
    """GPD's candidates at given sample points, scored by GC (timed as one call)."""

    def __init__(self, hand, gc_scorer, seed: int):
        self.generator = GPDCandidateGenerator(hand, n_samples=10**6, seed=seed)
        self.scorer = gc_scorer
        self.last_timing: dict[str, float] = {}

    def detect(self, points_C: np.ndarray, sample_rows: np.ndarray):
        t0 = time.perf_counter()
        mask = np.zeros(len(points_C), bool)
        mask[sample_rows] = True
        g = self.generator.generate(points_C, sample_mask=mask)
        t1 = time.perf_counter()
        scores = self.scorer(points_C, g) if len(g) else np.zeros(0)
        self.last_timing = {"candidates": t1 - t0, **self.scorer.last_timing,
                            "total": time.perf_counter() - t0}
        return g, scores


def run_peer(detector, points_C: np.ndarray, sample_rows: np.ndarray, X_OC: np.ndarray):
    """A peer's grasps on one test view, every one it keeps: GPG (``gpg``, ``gpg-gc``) searches at
    the view's sample points, as GPD does; Contact-GraspNet samples the cloud its own way (FPS),
    in the object's frame O as its world (+z_O up; no table)."""
    if hasattr(detector, "detect_at"):
        return detector.detect_at(points_C, sample_rows)
    return detector.detect(Observation(points_C=points_C, X_WC=X_OC, table_z=None))


@dataclasses.dataclass(frozen=True)
class BenchmarkConfig:
    """One evaluation (the flags of ``python -m stack.evaluate``; these are their defaults).

    Attributes:
      object_set: a named set or a folder of meshes.
      objects, views, samples: object instances, views per object, points sampled per view.
      methods: from :data:`METHODS` and :data:`PEER_METHODS`.
      seed: the seed of the instances, views and samples (not the training data's).
      weights: a folder with rot.pt and gc.pt (None: the shipped models/qd).
      eval_data: where the test views go (None: data/eval/...).
      hand: the hand to evaluate with (None: the 2F-85's); the weights must be made for it.
      workers: processes making the views; threads: torch threads.
      quiet: no progress bars.
      command: the command line recorded in the results.
      fast, bf16: :class:`QDParams`' path and precision for the QD methods and GC (default: the
        fast kernels, the precision chosen for this CPU); ``benchmarks/bench_qd_accuracy.py``
        sets them to compare the paths' accuracy.
      scenes: 0: isolated objects; N > 0: N table-top scenes of ``objects`` instances
        (``views`` per scene; module docstring).
    """

    object_set: str
    objects: int = 45
    views: int = 20
    samples: int = 100
    methods: tuple[str, ...] = METHODS
    seed: int = 1
    weights: str | None = None
    eval_data: str | None = None
    hand: HandGeometry | None = None
    workers: int = min(2, os.cpu_count() or 1)
    threads: int = min(2, os.cpu_count() or 1)
    quiet: bool = False
    command: str = ""
    fast: bool = True
    bf16: bool | None = None
    scenes: int = 0

    def validate(self) -> None:
        """Raises BenchmarkError when a count is below 1 (or ``scenes`` below 0)."""
        if self.objects < 1 or self.views < 1 or self.samples < 1:
            raise BenchmarkError("--objects, --views and --samples must be >= 1")
        if self.scenes < 0:
            raise BenchmarkError("--scenes must be >= 0 (0: isolated objects)")


def check_new_instances(eval_ds, weights_meta: dict) -> dict:
    """Compares the evaluated meshes with the training data's; BenchmarkError on overlap."""
    folder = weights_meta.get("data", {}).get("folder")
    out = {"training_data": folder, "checked": False, "overlap": 0}
    if not folder:
        return out
    try:
        train_ds = Dataset(folder, allow_incomplete=True)
    except DatasetError:
        return out
    used = {o["mesh_sha256"] for o in train_ds.objects("train")}
    mine = {o["mesh_sha256"] for o in eval_ds.objects()}
    out["checked"] = True
    out["overlap"] = len(used & mine)
    if out["overlap"]:
        raise BenchmarkError(f"{out['overlap']} evaluated object(s) are training instances of the weights "
                             f"({folder}); evaluate on new instances (another --seed or object set)")
    return out


def eval_data_folder(cfg: BenchmarkConfig) -> Path:
    """Where the test views go: ``cfg.eval_data``, else ``data/eval/<set>-o<objects>-v<views>-
    s<samples>-seed<seed>``, with ``-<hand name>`` appended for a hand other than the 2F-85 (so
    views labelled for two hands never share a folder)."""
    if cfg.eval_data:
        return Path(cfg.eval_data)
    suffix = "" if cfg.hand is None or cfg.hand == default_hand() else f"-{cfg.hand.name}"
    scenes = f"-scenes{cfg.scenes}" if cfg.scenes else ""
    return Path("data/eval") / (f"{Path(str(cfg.object_set)).name}-o{cfg.objects}{scenes}-v{cfg.views}-"
                                f"s{cfg.samples}-seed{cfg.seed}{suffix}")


def make_eval_data(cfg: BenchmarkConfig) -> Path:
    """Generates (or resumes) the test views in :func:`eval_data_folder`, labelled with the
    config's hand; returns the folder."""
    hand = default_hand() if cfg.hand is None else cfg.hand
    folder = eval_data_folder(cfg)
    try:
        data_cfg = make_config(cfg.object_set, views=cfg.views, samples=cfg.samples, objects=cfg.objects,
                               seed=cfg.seed, chunk_size=cfg.views, split=(0.0, 0.0, 1.0), gc_per_view=0,
                               max_cloud_points=SCENE_CLOUD_POINTS if cfg.scenes else 8192, noise_std=0.0,
                               scenes=cfg.scenes)
        generate(data_cfg, folder, hand=hand, workers=cfg.workers, progress=not cfg.quiet)
    except BadInput as e:
        raise BenchmarkError(str(e)) from None
    return folder


def _curve(scores, labels, seconds: float, max_points: int = 200) -> list[dict]:
    thr, p, r, n = precision_recall(scores, labels)
    if len(thr) > max_points:
        keep = np.unique(np.r_[np.linspace(0, len(thr) - 1, max_points).round().astype(int)])
        thr, p, r, n = thr[keep], p[keep], r[keep], n[keep]
    return [{"threshold": float(t), "precision": float(a), "recall": float(b), "dps": float(c / seconds)}
            for t, a, b, c in zip(thr, p, r, n)]


def method_metrics(records: dict, categories_of: dict) -> dict:
    """Metrics per method from ``records[method] = {"scores", "labels", "category", "seconds"}``."""
    out = {}
    for m, rec in records.items():
        s, y = np.asarray(rec["scores"], float), np.asarray(rec["labels"], bool)
        cat = np.asarray(rec["category"])
        secs = float(rec["seconds"])
        per_cat = {}
        for c in sorted(set(categories_of.values())):
            sel = cat == c
            per_cat[c] = {"candidates": int(sel.sum()), "positives": int(y[sel].sum()),
                          "average_precision": _num(average_precision(s[sel], y[sel])),
                          "max_precision": _num(max_precision(s[sel], y[sel]))}
        timing = {k: v / max(rec["views"], 1) for k, v in rec["timing"].items()}
        out[m] = {
            "average_precision": _num(average_precision(s, y)),
            "dps": len(s) / secs if secs > 0 else None,
            "dps_at_precision_0.9": dps_at_precision(s, y, secs, 0.9),
            "candidates": len(s), "positives": int(y.sum()),
            "positive_rate": _num(y.mean()) if len(y) else None,
            "seconds": secs, "views": rec["views"],
            "seconds_per_view": secs / max(rec["views"], 1),
            "stage_seconds_per_view": timing,
            "precision_at_recall": {f"{r:.1f}": _num(precision_at_recall(s, y, r))
                                    for r in (0.1, 0.3, 0.5, 0.7, 0.9)},
            "curve": _curve(s, y, secs),
            "per_category": per_cat,
        }
    return out


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else x


def plot_benchmark(results: dict, folder) -> list[str]:
    """pr.png, pdps.png, per_category.png; returns their paths."""
    import matplotlib  # here: only runs with --plots pay for loading it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the backend is chosen

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    methods = results["methods"]
    n_obj = len(results["objects"])
    subtitle = f"{results['config']['object_set']}: {n_obj} new objects, {results['views']} views, " \
               f"{results['config']['samples']} points per view"
    paths = []
    fig, ax = plt.subplots(figsize=(6, 5))
    for m, r in methods.items():
        c = r["curve"]
        ap = r["average_precision"]
        ax.plot([q["recall"] for q in c], [q["precision"] for q in c], color=COLORS[m],
                label=f"{LABELS[m]} (AP {ap:.3f})" if ap is not None else f"{LABELS[m]} (no positives)")
    ax.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02),
           title="Precision / recall (antipodal ground truth)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    fig.text(0.5, 0.005, subtitle, ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    paths.append(str(folder / "pr.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 5))
    for m, r in methods.items():
        c = r["curve"]
        d9 = r["dps_at_precision_0.9"]
        ax.plot([q["dps"] for q in c], [q["precision"] for q in c], color=COLORS[m],
                label=f"{LABELS[m]} (DPS at P>=0.9: {d9:.0f})" if d9 else f"{LABELS[m]} (P<0.9)")
    ax.axhline(0.9, color="gray", lw=0.8, ls="--")
    ax.set_xscale("log")
    top = max((q["dps"] for r in methods.values() for q in r["curve"]), default=10.0)
    ax.set_xlim(max(top * 1e-4, 1e-3), top * 1.5)
    ax.set(xlabel="detections per second (both stages, 2 CPU cores)", ylabel="precision", ylim=(0, 1.02),
           title="Precision / detections per second")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower left")
    fig.text(0.5, 0.005, subtitle, ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    paths.append(str(folder / "pdps.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    cats = sorted({c for r in methods.values() for c in r["per_category"]})
    fig, axes = plt.subplots(2, 1, figsize=(max(6, 0.7 * len(cats) + 2), 7), sharex=True)
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(cats))
    for ax, key, name in ((axes[0], "max_precision", "max precision (recall >= 0.1)"),
                          (axes[1], "average_precision", "average precision")):
        for k, (m, r) in enumerate(methods.items()):
            vals = [r["per_category"][c][key] or 0.0 for c in cats]
            ax.bar(x + (k - (len(methods) - 1) / 2) * width, vals, width, color=COLORS[m], label=LABELS[m])
        ax.set(ylabel=name, ylim=(0, 1.05))
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_title("Per category: maximum precision and average precision")
    axes[0].legend(loc="upper center", bbox_to_anchor=(0.5, 1.32), ncol=len(methods), frameon=False)
    axes[1].set_xticks(x, cats, rotation=45, ha="right")
    fig.text(0.5, 0.005, subtitle, ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    paths.append(str(folder / "per_category.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def run_benchmark(cfg: BenchmarkConfig) -> dict:
    """Runs the evaluation of the module docstring; returns the results dict.

    Raises:
      BenchmarkError: unusable weights or object set, instances of the weights' training data.
    """
    torch.set_num_threads(cfg.threads)
    hand = default_hand() if cfg.hand is None else cfg.hand
    weights = Path(cfg.weights) if cfg.weights else DEFAULT_WEIGHTS
    params = QDParams(n_samples=cfg.samples, n_keep=None, min_sample_height=None, fast=cfg.fast,
                      bf16=cfg.bf16)
    try:
        dets = {m: QDDetector.load(weights, hand=hand, mode=m, params=params, seed=cfg.seed)
                for m in cfg.methods if m in METHODS and m != "gpd"}
        gc_det = dets.get("qd") or dets.get("qd-gc") or QDDetector.load(weights, hand=hand, mode="qd-gc",
                                                                        params=params)
        gc_meta_path = metadata_path(weights / "gc.pt")
        meta = json.loads(gc_meta_path.read_text()) if gc_meta_path.is_file() else {}
    except WeightsError as e:
        raise BenchmarkError(str(e)) from None
    if "gpd" in cfg.methods:
        gpd = GPDAtSamples(hand, gc_det.gc, cfg.seed)
    peers = {}
    try:
        for m in (m for m in cfg.methods if m in PEER_METHODS):
            peers[m] = make_peer_detector(m, hand=hand, weights_dir=weights, params=params, seed=cfg.seed)
    except DetectorError as e:
        raise BenchmarkError(str(e)) from None

    train_folder = meta.get("data", {}).get("folder")
    if (str(cfg.object_set) == meta.get("data", {}).get("object_set") and train_folder
            and cfg.eval_data is None and (Path(train_folder) / "manifest.json").is_file()):
        # A named set with the training data's seed makes its very instances (before any
        # view is rendered, so say it now; the mesh checksums below catch the rest).
        tcfg = json.loads((Path(train_folder) / "manifest.json").read_text()).get("config", {})
        if int(tcfg.get("seed", -1)) == cfg.seed and tcfg.get("object_set") == cfg.object_set:
            raise BenchmarkError(f"--seed {cfg.seed} makes the training instances of {train_folder}; "
                                 "choose another seed")
    folder = make_eval_data(cfg)
    ds = Dataset(folder)
    if not ds.check_orientation_set(orientation_set()):
        raise BenchmarkError(f"{folder} was labelled with another orientation set than the code's; "
                             "delete it and rerun to remake it")
    overlap = check_new_instances(ds, meta)
    rot_meta_path = metadata_path(weights / "rot.pt")
    if rot_meta_path.is_file():
        rot_meta = json.loads(rot_meta_path.read_text())
        if rot_meta.get("data", {}).get("folder") != meta.get("data", {}).get("folder"):
            overlap = {"gc": overlap, "rot": check_new_instances(ds, rot_meta)}

    views, meshes, scene_objects = [], {}, {}
    if cfg.scenes:
        instances = make_object_set(cfg.object_set, cfg.objects, cfg.seed)
    for entry in ds.chunks("test"):      # each chunk read once: its views and its mesh
        c = ds.load_chunk(entry)
        if cfg.scenes:                   # the scene's objects, scaled and posed as in the data
            k = int(entry["object"])
            scene_objects[k] = ([random_scale(instances[j].mesh, np.random.default_rng([cfg.seed, 10, j]))
                                 for j in entry["scene_objects"]], np.asarray(entry["X_WO"], float))
            for v in ds._views_of_chunk(entry, c):
                v["category"] = f"{len(entry['scene_objects'])} objects"
                views.append(v)
            continue
        views.extend(ds._views_of_chunk(entry, c))
        meshes[int(entry["object"])] = trimesh.Trimesh(c["mesh_vertices_O"], c["mesh_faces"], process=False)
    if not views:
        raise BenchmarkError(f"{folder} holds no usable views")

    records = {m: {"scores": [], "labels": [], "category": [], "seconds": 0.0, "views": 0, "timing": {}}
               for m in cfg.methods}
    mismatch = {m: 0 for m in cfg.methods}
    cats = {}

    def run(m, v, timed=True):
        p = v["points_C"].astype(np.float64)
        sample = v["sample_indices"]
        if m == "gpd" or m in peers:
            t = time.perf_counter()
            if m == "gpd":
                g, scores = gpd.detect(p, sample)
                timing = gpd.last_timing
            else:
                g = run_peer(peers[m], p, sample, v["X_OC"])
                scores, timing = g.scores, dict(peers[m].last_timing)
            dt = time.perf_counter() - t
            if not len(g):
                labels = np.zeros(0, bool)
            elif cfg.scenes:
                objs, X_WO = scene_objects[v["object"]]
                X_CW = np.linalg.inv(v["X_OC"])
                labels = label_scene_grasps(objs, np.einsum("ij,njk->nik", X_CW, X_WO), g.poses, hand,
                                            table_up_C=v["X_OC"][2, :3],
                                            table_offset_C=-v["X_OC"][2, 3]).labels
            else:
                labels = label_grasps(meshes[v["object"]], np.linalg.inv(v["X_OC"]), g.poses, hand)
        else:
            d = dets[m]
            t = time.perf_counter()
            g = d.detect_cloud(p, sample_indices=sample)
            dt = time.perf_counter() - t
            timing = d.last_timing
            scores = g.scores
            row_of = np.full(len(p), -1, np.int64)
            row_of[sample] = np.arange(len(sample))
            k = row_of[g.info["sample_index"]]
            o = g.info["orientation_index"]
            labels = v["labels"][k, o]
            if timed:
                mismatch[m] += int((~v["valid"][k, o]).sum())
        if timed:
            r = records[m]
            r["scores"].append(np.asarray(scores, float))
            r["labels"].append(np.asarray(labels, bool))
            r["category"].append(np.full(len(scores), v["category"], object))
            r["seconds"] += dt
            r["views"] += 1
            for key, val in timing.items():
                r["timing"][key] = r["timing"].get(key, 0.0) + val

    for m in cfg.methods:                      # compile and warm up, untimed
        run(m, views[0], timed=False)
    for v in tqdm(views, desc="evaluating", unit="view", disable=cfg.quiet):
        cats[v["object"]] = v["category"]
        for m in cfg.methods:
            run(m, v)
    for m in cfg.methods:
        r = records[m]
        for key in ("scores", "labels", "category"):
            r[key] = np.concatenate(r[key]) if r[key] else np.zeros(0)
    results = {
        "config": {"object_set": str(cfg.object_set), "objects": cfg.objects, "scenes": cfg.scenes,
                   "views_per_object": cfg.views,
                   "samples": cfg.samples, "seed": cfg.seed, "weights": str(weights),
                   "eval_data": str(folder), "threads": cfg.threads, "methods": list(cfg.methods),
                   "hand": hand.to_dict(), "command": cfg.command,
                   "qd_path": "fast" if cfg.fast else "reference",
                   "precision": {m: ("fp32" if m in ("gpg", "contact-graspnet")
                                     else (dets[m] if m in dets else gc_det).precision)
                                 for m in cfg.methods}},
        "views": len(views),
        "objects": [{"index": o["index"], "name": o["name"], "category": o["category"],
                     "mesh_sha256": o["mesh_sha256"]} for o in ds.objects("test")],
        "new_instances": overlap,
        "label_mismatches": mismatch,
        "methods": method_metrics(records, cats),
    }
    results["comparisons"] = comparisons(results["methods"])
    return results


def comparisons(methods: dict) -> dict:
    """The checks the paper's claims invite, from the per-method metrics."""
    out = {}
    ap = {m: r["average_precision"] for m, r in methods.items()}
    if "qd" in ap and "qd-gc" in ap and None not in (ap["qd"], ap["qd-gc"]):
        out["ap_qd_minus_qd_gc"] = ap["qd"] - ap["qd-gc"]
    if "qd" in methods and "gpd" in methods:
        diffs = {}
        for r in ("0.1", "0.3", "0.5", "0.7", "0.9"):
            a, b = methods["qd"]["precision_at_recall"][r], methods["gpd"]["precision_at_recall"][r]
            diffs[r] = None if a is None or b is None else a - b
        out["precision_qd_minus_gpd_at_recall"] = diffs
    d = {m: r["dps_at_precision_0.9"] for m, r in methods.items()}
    if d.get("qd") and d.get("qd-gc"):
        out["dps_ratio_qd_over_qd_gc_at_precision_0.9"] = d["qd"] / d["qd-gc"]
    return out


def format_benchmark(results: dict) -> str:
    """The printed table: per method AP, precision at recall 0.5, candidates, positive rate,
    seconds per view, DPS and DPS at precision 0.9."""
    rows = [(f"{'method':8s} {'AP':>6s} {'P@R.5':>6s} {'cand.':>8s} {'pos.%':>6s} {'s/view':>7s} "
             f"{'DPS':>8s} {'DPS@P.9':>8s}")]
    for m, r in results["methods"].items():
        d9 = r["dps_at_precision_0.9"]
        p5 = r["precision_at_recall"]["0.5"]
        rows.append(f"{LABELS[m]:8s} {r['average_precision'] or float('nan'):6.3f} "
                    f"{p5 if p5 is not None else float('nan'):6.3f} {r['candidates']:8d} "
                    f"{100 * (r['positive_rate'] or 0):6.1f} {r['seconds_per_view']:7.3f} "
                    f"{r['dps'] or 0:8.0f} {d9 if d9 else float('nan'):8.0f}")
    return "\n".join(rows)
