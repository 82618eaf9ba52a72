"""Fine-tuning GC on physics trial outcomes, keeping it on its antipodal data (the library of
``python -m stack.finetune_gc``).

What it does:

1. Reads each physics run of :mod:`stack.evaluation.physics` (its configuration, the grasps and
   views in ``RESULTS.detections.npz`` and the trials in ``RESULTS.trials.jsonl``), renders each
   view again (the same camera, so the same cloud) and makes the GC image of every trial's pose
   as the detector scored it (QD's pushed pose, before its centring and standoff), labelled by the trial's
   outcome (held or not). A label's perturbed poses are regenerated from its seed, each a sample
   (:func:`physics_samples`).
2. Holds out every ``val_every``-th object of each category and run (default 5) as the
   physics validation split; the others are the physics training split (:func:`validation_objects`).
3. Starts from the ``base`` weights (the shipped GC) and trains on the physics training split
   mixed with ``mix`` antipodal samples per physics sample, drawn afresh each epoch from the
   GC training inputs of ``mix_data`` (the dataset the base was trained on, read from its
   input cache without loading it, :func:`npz_memmap`), so GC keeps what it knew. SGD with
   momentum, batch 64.
4. Reports after each epoch, for the base and the fine-tuned network: on the physics validation
   split, the average precision and accuracy and the re-ranking precision (per view and detector,
   the share held among the ``top`` best scored of its labelled grasps, the quantity the
   physics evaluation measures); on ``mix_data``'s validation inputs (a fixed draw of
   ``antipodal_val`` samples), the average precision (what it forgot).
5. Writes ``out`` (``gc.pt`` with its ``.json`` and ``.md`` provenance) and copies the base
   folder's ROT weights beside it, so ``out``'s folder is a complete weights folder for
   ``physics_eval --weights`` or :meth:`stack.detection.qd.QDDetector.load`.

The same arguments give the same weights (deterministic torch, seeded draws, same thread count).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import os
import shutil
import struct
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from stack.data.dataset import Dataset, DatasetError
from stack.detection.descriptors import GCInput, closing_region_mask, cloud_normals, gc_images
from stack.detection.networks import load_network, metadata_path, predict, save_weights
from stack.detection.qd import DEFAULT_WEIGHTS
from stack.evaluation.physics import label_seed, perturbations, run_command, run_files, run_objects
from stack.executor.tasks import read_records
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import PointGrid
from stack.groundtruth.render import render_view
from stack.learning.trainer import cache_key, evaluate_split


class FinetuneError(ValueError):
    """Inputs the fine-tuning cannot use; the message says which and what to do."""


def npz_memmap(path, name: str) -> np.ndarray:
    """A read-only memory map of array ``name`` of an uncompressed ``.npz`` (as ``np.savez``
    writes), so a many-GB cache is sampled without loading it."""
    path = Path(path)
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(name + ".npy")
        if info.compress_type != zipfile.ZIP_STORED:
            raise FinetuneError(f"{path}: {name} is compressed; cannot map it")
    with open(path, "rb") as f:
        f.seek(info.header_offset)
        head = f.read(30)
        n_name, n_extra = struct.unpack("<HH", head[26:30])
        f.seek(info.header_offset + 30 + n_name + n_extra)
        version = np.lib.format.read_magic(f)
        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                else np.lib.format.read_array_header_2_0)
        shape, fortran, dtype = read(f)
        offset = f.tell()
    return np.memmap(path, dtype=dtype, mode="r", shape=shape, offset=offset, order="F" if fortran else "C")


# --------------------------------------------------------------------------------------------
# Physics samples.


def physics_samples(results_path, hand, *, progress: bool = False) -> dict[str, np.ndarray]:
    """GC images of the trials of one physics_eval run: ``x`` (N, 4, S, S) float16, ``y`` (N,)
    held, ``object``, ``view``, ``rank`` (in its detection), ``method``, ``perturbed``, ``category`` (N,)."""
    results_path = Path(results_path)
    files = run_files(results_path)
    cfg_path, det_path, trials_path = files["config"], files["detections"], files["trials"]
    for p in (cfg_path, det_path, trials_path):
        if not p.is_file():
            raise FinetuneError(f"{p} is missing: --physics takes the --results path of a physics_eval run "
                                "(made by this version, which writes RESULTS.detections.npz)")
    cfg = json.loads(cfg_path.read_text())
    det = dict(np.load(det_path, allow_pickle=False))
    records, _, _, _ = read_records(trials_path)
    objects = run_objects(cfg["object_set"], cfg["objects"], cfg["seed"], cfg.get("instances", "test"))
    gc_cfg = GCInput()
    xs, ys, meta = [], [], {k: [] for k in ("object", "view", "rank", "method", "perturbed", "category")}
    views = sorted({(int(o), int(v)) for o, v in zip(det["object"], det["view"])})
    for o, v in tqdm(views, desc=f"GC images ({results_path.name})", unit="view", disable=not progress,
                     file=sys.stderr):
        rows = np.flatnonzero((det["object"] == o) & (det["view"] == v))
        X_OC = det["X_OC"][rows[0]]
        poses_O, labels, info = [], [], []
        for r in rows:
            rec = records.get(str(det["key"][r]))
            if rec is None or not rec.get("ok"):
                continue
            outcomes = rec["result"]["outcomes"]
            pose, scored = det["pose_OG"][r], det["scored_OG"][r]
            # the standoff and the centring, if any: the scored pose in the labelled one's frame
            back_G = pose[:3, :3].T @ (scored[:3, 3] - pose[:3, 3])
            poses = [pose]
            if len(outcomes) > 1:
                seed = label_seed(cfg["seed"], o, v, int(det["rank"][r]))
                poses += perturbations(pose, np.random.default_rng(seed), len(outcomes) - 1)
            for j, (P, out) in enumerate(zip(poses, outcomes)):
                Q = np.array(P, float)
                Q[:3, 3] += Q[:3, :3] @ back_G
                poses_O.append(Q)
                labels.append(out == "held")
                info.append((int(det["rank"][r]), str(det["method"][r]), j > 0))
        if not poses_O:
            continue
        view = render_view(objects[o].mesh, X_OC)
        p = np.asarray(view.points_C, float)
        X_CG = np.einsum("ij,njk->nik", np.linalg.inv(X_OC), np.stack(poses_O))
        grid = PointGrid.build(p)
        mask = closing_region_mask(grid, X_CG, hand)
        normals = cloud_normals(p, gc_cfg.normal_radius, grid=grid, mask=mask)
        xs.append(gc_images(p, normals, X_CG, hand, gc_cfg, grid=grid).images.astype(np.float16))
        ys += labels
        for rank, m, pert in info:
            meta["object"].append(o)
            meta["view"].append(v)
            meta["rank"].append(rank)
            meta["method"].append(m)
            meta["perturbed"].append(pert)
            meta["category"].append(objects[o].category)
    if not xs:
        raise FinetuneError(f"{trials_path} has no finished trials of the grasps in {det_path}")
    return {"x": np.concatenate(xs), "y": np.array(ys, bool), "object": np.array(meta["object"], np.int32),
            "view": np.array(meta["view"], np.int32), "rank": np.array(meta["rank"], np.int32),
            "method": np.array(meta["method"], dtype=str), "perturbed": np.array(meta["perturbed"], bool),
            "category": np.array(meta["category"], dtype=str)}


def validation_objects(s: dict, every: int) -> np.ndarray:
    """(N,) True for the samples of the held-out objects: of each run and category, every
    ``every``-th object in index order, starting at the category's own offset (its place in
    sorted order), so that small runs hold out some categories' objects and not others'. (Named
    sets deal categories round-robin, so every ``every``-th object overall could all be of one
    category.)"""
    out = np.zeros(len(s["object"]), bool)
    for src in np.unique(s["source"]):
        for ci, c in enumerate(np.unique(s["category"])):
            k = (s["source"] == src) & (s["category"] == c)
            objs = np.unique(s["object"][k])
            held = objs[[(p + ci) % every == 0 for p in range(len(objs))]]
            out |= k & np.isin(s["object"], held)
    return out


def _shown(path) -> str:
    """A path as a reader should see it: relative to the working folder when inside it."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def physics_source(results) -> dict:
    """A physics run's provenance: its results path, configuration and the command that made it."""
    results = Path(results)
    cfg = json.loads(run_files(results)["config"].read_text())
    detectors = ["qd", "gpd"]
    if results.is_file():
        r = json.loads(results.read_text())
        detectors = r.get("detectors") or list(r.get("methods") or detectors)
    return {"results": str(results), "config": cfg, "detectors": detectors,
            "command": run_command(cfg, detectors, str(results))}


# --------------------------------------------------------------------------------------------
# Metrics.


def rerank_precision(scores, held, groups, top: int) -> float:
    """Mean over groups (a view and detector) of the share held among the ``top`` best scored."""
    vals = []
    for g in np.unique(groups):
        i = np.flatnonzero(groups == g)
        best = i[np.argsort(-scores[i], kind="stable")[:top]]
        vals.append(held[best].mean())
    return float(np.mean(vals)) if vals else float("nan")


def physics_metrics(net, s: dict, top: int) -> dict:
    """GC's validation metrics (:func:`stack.learning.trainer.evaluate_split`) on physics samples, and the
    re-ranking precision of the ``top`` best per view and detector, overall and per detector."""
    if len(s["x"]) == 0:
        return {"samples": 0}
    out = evaluate_split(net, "gc", s)
    p = predict(net, s["x"].astype(np.float32))[:, 0]
    y = s["y"]
    unpert = ~s["perturbed"]
    groups = np.array([f"{m}/{o}/{v}" for m, o, v in zip(s["method"], s["object"], s["view"])])
    out[f"top{top}_precision"] = rerank_precision(p[unpert], y[unpert], groups[unpert], top)
    for m in sorted(set(s["method"])):
        k = unpert & (s["method"] == m)
        out[f"top{top}_precision_{m}"] = rerank_precision(p[k], y[k], groups[k], top)
    return out


# --------------------------------------------------------------------------------------------


def _antipodal_cache(data_dir, split: str, extra_per_view: int, samples: int | None = None):
    """(x, y, path): memory maps of the GC inputs that stack.learning.trainer cached for a split of a
    dataset: the cache this code would make, or else the cache file holding exactly ``samples``
    samples (the count the base's record gives: the very inputs it was trained on)."""
    try:
        ds = Dataset(data_dir)
    except DatasetError as e:
        raise FinetuneError(str(e)) from None
    extra = {"extra_per_view": extra_per_view} if extra_per_view else {}
    path = ds.directory / "cache" / f"gc_{split}_{cache_key(ds, 'gc', split, GCInput(), extra)}.npz"
    if not path.is_file() and samples:
        for other in sorted((ds.directory / "cache").glob(f"gc_{split}_*.npz")):
            try:
                if len(npz_memmap(other, "y")) == samples:
                    path = other
                    break
            except (KeyError, OSError, ValueError, zipfile.BadZipFile):
                continue
    if not path.is_file():
        raise FinetuneError(f"no GC input cache of the {split} split in {ds.directory / 'cache'}; "
                            f"make it with python -m stack.train gc --data {data_dir} "
                            f"--gc-extra-per-view {extra_per_view} "
                            "(its first step), or pass --mix 0 --antipodal-val 0")
    return npz_memmap(path, "x"), npz_memmap(path, "y"), path


@dataclasses.dataclass(frozen=True)
class FinetuneConfig:
    """One fine-tuning (the flags of ``python -m stack.finetune_gc``; these are their defaults).

    Attributes:
      physics: ``--results`` paths of physics_eval runs.
      out: the weights file to write (gc.pt; ROT is copied beside it).
      base: the GC weights to start from.
      mix_data: the base's dataset (its GC input cache).
      mix: antipodal samples per physics sample and epoch.
      antipodal_val: antipodal validation samples (a fixed draw).
      epochs, lr, momentum, batch, seed: the SGD run.
      val_every: every Nth object of each category is physics validation.
      top: the re-ranking precision of the best N per view.
      threads: torch threads.
      quiet: no progress bars or lines.
      command: the command line recorded in the weights' metadata.
    """

    physics: tuple[str, ...]
    out: str
    base: str = str(DEFAULT_WEIGHTS / "gc.pt")
    mix_data: str = "data/scenes300_mu07"   # the default base's dataset (models/qd/README.md)
    mix: float = 4.0
    antipodal_val: int = 20000
    epochs: int = 5
    lr: float = 0.002
    momentum: float = 0.9
    batch: int = 64
    val_every: int = 5
    top: int = 5
    seed: int = 0
    threads: int = min(2, os.cpu_count() or 1)
    quiet: bool = False
    command: str = ""

    def validate(self) -> None:
        """Raises FinetuneError when a number is out of range."""
        if (self.epochs < 1 or self.batch < 1 or not self.lr > 0 or self.mix < 0 or self.val_every < 2
                or self.top < 1):
            raise FinetuneError("--epochs, --batch, --top >= 1, --lr > 0, --mix >= 0, --val-every >= 2")


def finetune(cfg: FinetuneConfig) -> dict:
    """Runs one fine-tuning (see the module docstring); returns the weights' metadata.

    Raises:
      FinetuneError: unusable base weights, physics runs or antipodal input cache.
    """
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)
    hand = default_hand()
    progress = not cfg.quiet
    base_path = Path(cfg.base)
    try:
        net, base_meta = load_network(base_path, "gc", hand=hand, input_config=GCInput())
    except ValueError as e:
        raise FinetuneError(str(e)) from None
    base_net = copy.deepcopy(net)
    t0 = time.perf_counter()
    parts = []
    for i, r in enumerate(cfg.physics):
        s = physics_samples(r, hand, progress=progress)
        s["source"] = np.full(len(s["y"]), i, np.int32)
        parts.append(s)
    allp = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    is_val = validation_objects(allp, cfg.val_every)
    train_p = {k: v[~is_val] for k, v in allp.items()}
    val_p = {k: v[is_val] for k, v in allp.items()}
    # views are told apart by source too (two runs' object 3 are different objects)
    for s in (train_p, val_p):
        s["object"] = s["object"] + 1000 * s["source"]
    if len(train_p["y"]) == 0 or len(val_p["y"]) == 0:
        raise FinetuneError(f"{len(allp['y'])} physics samples leave an empty split; label more objects "
                            f"(every {cfg.val_every}th object is validation)")
    x_mix = y_mix = None
    anti_val = None
    if cfg.mix > 0 or cfg.antipodal_val > 0:
        extra = int(base_meta.get("training", {}).get("gc_extra_per_view", 0))
        d = base_meta.get("data", {})
        x_mix, y_mix, mix_path = _antipodal_cache(cfg.mix_data, "train", extra, d.get("train_samples"))
        xv, yv, _ = _antipodal_cache(cfg.mix_data, "val", extra, d.get("val_samples"))
        if progress:
            print(f"antipodal mix: {len(y_mix)} samples in {mix_path}", flush=True)
        pick = np.sort(np.random.default_rng([cfg.seed, 3]).choice(len(yv), min(cfg.antipodal_val, len(yv)),
                                                                     replace=False))
        anti_val = {"x": np.asarray(xv[pick]), "y": np.asarray(yv[pick])}
    inputs_s = time.perf_counter() - t0
    if progress:
        print(f"physics samples: {len(train_p['y'])} training ({train_p['y'].mean():.2f} held), "
              f"{len(val_p['y'])} validation ({val_p['y'].mean():.2f} held); {inputs_s:.0f} s", flush=True)

    def report(n):
        r = {"physics_val": physics_metrics(n, val_p, cfg.top)}
        if anti_val is not None:
            r["antipodal_val"] = evaluate_split(n, "gc", anti_val)
        return r

    base_report = report(base_net)
    history = []
    opt = torch.optim.SGD(net.parameters(), lr=cfg.lr, momentum=cfg.momentum)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    n_p = len(train_p["y"])
    for epoch in range(cfg.epochs):
        rng = np.random.default_rng([cfg.seed, 41, epoch])
        n_mix = int(cfg.mix * n_p) if x_mix is not None else 0
        mix_rows = np.sort(rng.choice(len(y_mix), n_mix, replace=False)) if n_mix else np.zeros(0, int)
        x_e = np.concatenate([train_p["x"], np.asarray(x_mix[mix_rows])]) if n_mix else train_p["x"]
        y_e = np.concatenate([train_p["y"], np.asarray(y_mix[mix_rows])]) if n_mix else train_p["y"]
        order = rng.permutation(len(y_e))
        net.train()
        total, seen, t_ep = 0.0, 0, time.perf_counter()
        for i in tqdm(range(0, len(order), cfg.batch), desc=f"fine-tune epoch {epoch + 1}/{cfg.epochs}",
                      disable=not progress, unit="batch", mininterval=2.0, file=sys.stderr):
            b = order[i:i + cfg.batch]
            xb = torch.from_numpy(x_e[b].astype(np.float32))
            yb = torch.from_numpy(y_e[b].astype(np.float32).reshape(-1, 1))
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(net(xb), yb)
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
            seen += len(b)
        net.eval()
        rec = {"epoch": epoch + 1, "train_loss": total / max(seen, 1), "samples": int(len(y_e)),
               "seconds": time.perf_counter() - t_ep, **report(net)}
        history.append(rec)
        if progress:
            pv = rec["physics_val"]
            av = rec.get("antipodal_val", {})
            print(f"epoch {epoch + 1}: loss {rec['train_loss']:.4f}; "
                  f"physics val AP {pv['average_precision']:.3f}, "
                  f"top{cfg.top} {pv[f'top{cfg.top}_precision']:.3f}; antipodal val AP "
                  f"{av.get('average_precision', float('nan')):.3f}", flush=True)
    out = Path(cfg.out)
    meta = {k: v for k, v in base_meta.items() if k not in ("history", "metrics", "architecture")}
    meta["training"] = {
        "command": cfg.command,
        "seed": cfg.seed, "epochs": cfg.epochs, "batch": cfg.batch, "lr": cfg.lr, "momentum": cfg.momentum,
        "lr_decay": 1.0, "threads": cfg.threads, "optimizer": "SGD", "torch": str(torch.__version__),
        "finetuned_from": {"path": _shown(base_path), "training": base_meta.get("training"),
                           "metrics": base_meta.get("metrics")},
        "mix": cfg.mix, "val_every": cfg.val_every,
    }
    meta["data"] = {**base_meta.get("data", {}),
                    "physics": [physics_source(r) for r in cfg.physics],
                    "physics_train_samples": int(n_p), "physics_val_samples": int(len(val_p["y"]))}
    meta["history"] = history
    meta["metrics"] = {"val": {**{f"physics_{k}": v for k, v in history[-1]["physics_val"].items()},
                               **{f"antipodal_{k}": v
                                  for k, v in history[-1].get("antipodal_val", {}).items()}},
                       "base": base_report}
    save_weights(out, net, meta)
    rot = base_path.with_name("rot.pt")
    if out.parent.resolve() != base_path.parent.resolve():
        for f in (rot, metadata_path(rot), rot.with_name("rot.pt.md")):
            if f.is_file():
                shutil.copyfile(f, out.with_name(f.name))
    if progress:
        print(f"wrote {out} (and the base ROT beside it)", flush=True)
        b = base_report["physics_val"]
        print(f"base GC on physics val: AP {b['average_precision']:.3f}, top{cfg.top} "
              f"{b[f'top{cfg.top}_precision']:.3f}; antipodal val AP "
              f"{base_report.get('antipodal_val', {}).get('average_precision', float('nan')):.3f}")
    return meta
