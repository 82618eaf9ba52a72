"""Training ROT and GC on a dataset of ``python -m stack.generate_data`` (the library of
``python -m stack.train``).

What it does:

1. Builds the network inputs of the train and val splits from the stored clouds
   (:mod:`stack.detection.descriptors`): ROT, one 3 x 32 x 32 crop per sampled point with its 196 labels
   (an invalid hypothesis, one the push cannot place, is a negative: no grasp exists there);
   GC, one 4 x 32 x 32 image per stored GC pose with its label, plus ``--gc-extra-per-view``
   (150) hypotheses per view drawn uniformly from the valid ones, labelled by the stored ROT
   labels (the stored poses alone, 100 a view, over-fitted by the sixth epoch). They are cached as float16 in
   ``DATA/cache/`` (keyed by the inputs' geometry and the dataset's chunk checksums,
   :func:`cache_key`), so a second run starts at once.
2. Trains with the paper's recipe: SGD, momentum 0.9, learning rate 0.01 decayed x0.96 after
   every epoch, batch 64; loss: ROT multi-label binary cross entropy over the 196 outputs, GC
   binary cross entropy. A progress bar per epoch; the validation metrics after each (loss,
   average precision over the valid hypotheses / poses, ROT: precision of each point's top 20
   orientations, GC: accuracy at 0.5).
3. After every epoch writes a checkpoint ``OUT.ckpt`` (weights, optimiser, history). Run the
   same command again after a stop and it resumes after the last finished epoch; the result is
   the same as an uninterrupted run (the batch order of epoch e is drawn from ``(seed, e)``).
   A checkpoint made with other arguments is refused with the differences.
4. Writes the weights ``OUT`` (.pt) and ``OUT.json`` beside it: architecture, input geometry, hand,
   orientation-set checksum, the dataset (folder, manifest checksum, objects per split), the
   command, seed, epochs, the validation history and final metrics.

The hand is the dataset's (its manifest's ``config.hand``, the hand ``stack.generate_data
--hand`` labelled it with): GC's images are cut with it and the weights record it, so
:func:`stack.detection.networks.load_network` refuses them for any other hand. ``TrainConfig.hand``
(``--hand``) only checks: a dataset made for another hand is a TrainError naming the fields.

Several datasets (``--data A --data B``, ``TrainConfig.data`` a tuple) train one network on
their union: each split's inputs are those of every dataset, concatenated in the given order
(each cached in its own folder), so the validation metrics are over the union; the datasets must
share the hand and, for ROT, the orientation set. The weights' ``data`` record then describes the
first dataset, with the union's sample counts, and lists every dataset in ``data.parts`` with
its own counts and validation metrics at the end. The union is built by copying one dataset's
inputs at a time and freeing them, so it needs about their memory once, plus one dataset's.

The same seed gives the same weights (bit for bit on the same machine and thread count).
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import time
import zipfile
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from stack.data.dataset import Dataset, DatasetError
from stack.data.format import MANIFEST_NAME, orientation_checksum
from stack.detection.descriptors import GCInput, RotInput, cloud_normals, gc_images, rot_inputs
from stack.detection.hypotheses import orientation_set
from stack.detection.networks import generate_config, make_network, metadata_path, predict, save_weights
from stack.evaluation.metrics import average_precision
from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import PointGrid
from stack.geometry.push import push_pairs
from stack.io.files import atomic_write

#: The ``format`` of the checkpoints this trainer writes and resumes from.
CHECKPOINT_FORMAT = "qd-train-checkpoint-1"


class TrainError(ValueError):
    """A training run that cannot go on; the message says why and what to do."""


# --------------------------------------------------------------------------------------------
# Inputs from a dataset.


def inputs_code_sha256() -> str:
    """sha256 of the sources that make the networks' inputs (the descriptors, the push, the
    normals): part of the cache key and of a checkpoint's arguments, so an edit to them never
    reuses inputs made by the old code."""
    here = Path(__file__).resolve().parent.parent   # stack/
    h = hashlib.sha256()
    for name in ("detection/descriptors.py", "detection/hypotheses.py", "geometry/push.py",
                 "geometry/hand_collision.py", "geometry/normals.py"):
        h.update(name.encode() + b"\0" + (here / name).read_bytes())
    return h.hexdigest()


def cache_key(ds: Dataset, kind: str, split: str, input_cfg, extra: dict | None = None) -> str:
    """The name of a split's cached inputs: a hash of what shapes them (kind, split, input
    geometry, :func:`inputs_code_sha256`, ``extra``) and of the split's chunk checksums."""
    h = hashlib.sha256()
    h.update(json.dumps({"kind": kind, "split": split, "input": input_cfg.to_dict(), "v": 1,
                         "code": inputs_code_sha256(), **(extra or {})}, sort_keys=True).encode())
    for c in ds.chunks(split):
        h.update(str(c["sha256"]).encode())
    return h.hexdigest()[:16]


def rot_arrays(ds: Dataset, split: str, cfg: RotInput | None = None, *, progress: bool = False
               ) -> dict[str, np.ndarray]:
    """ROT inputs of a split: ``x`` (N, 3, S, S) float16, ``y`` (N, 196) bool labels,
    ``valid`` (N, 196) bool, ``object`` (N,) int32 (one row per sampled point). ``cfg`` None:
    the default :class:`RotInput`."""
    cfg = RotInput() if cfg is None else cfg
    xs, ys, vs, objs = [], [], [], []
    for entry in tqdm(ds.chunks(split), desc=f"ROT inputs ({split})", disable=not progress, unit="chunk"):
        for v in ds._views_of_chunk(entry):
            p = v["points_C"].astype(np.float64)
            xs.append(rot_inputs(p, p[v["sample_indices"]], cfg).astype(np.float16))
            ys.append(v["labels"] & v["valid"])
            vs.append(v["valid"])
            objs.append(np.full(len(v["labels"]), v["object"], np.int32))
    S = cfg.size
    if not xs:
        return {"x": np.zeros((0, 3, S, S), np.float16), "y": np.zeros((0, 196), bool),
                "valid": np.zeros((0, 196), bool), "object": np.zeros(0, np.int32)}
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "valid": np.concatenate(vs),
            "object": np.concatenate(objs)}


def gc_arrays(ds: Dataset, split: str, cfg: GCInput | None = None, *, extra_per_view: int = 0,
              seed: int = 0, progress: bool = False) -> dict[str, np.ndarray]:
    """GC inputs of a split: ``x`` (N, 4, S, S) float16, ``y`` (N,) bool, ``object`` (N,).

    Each view gives its stored balanced GC poses and, with ``extra_per_view``, that many more
    hypotheses drawn uniformly from the view's valid (point, orientation) pairs (their labels
    are the stored ROT labels, their poses pushed again exactly as the data pipeline did), so
    GC also learns the natural mix of positives it meets when it classifies every hypothesis.
    ``cfg`` None: the default :class:`GCInput`.
    """
    cfg = GCInput() if cfg is None else cfg

    hand = ds.hand
    rotations = orientation_set()
    S = cfg.size
    # One preallocated array (at most gc_per_view + extra per view), not a list to concatenate:
    # the paper-scale train split is 8 GB of float16 and a concatenation would need twice that.
    per_view = int(ds.config.get("gc_per_view", 100)) + int(extra_per_view)
    bound = sum(len(e["views"]) for e in ds.chunks(split)) * per_view
    x_out = np.zeros((bound, 4, S, S), np.float16)
    ys, objs = [], []
    n = 0
    for entry in tqdm(ds.chunks(split), desc=f"GC inputs ({split})", disable=not progress, unit="chunk"):
        c = ds.load_chunk(entry)
        off = c["cloud_offsets"]
        for j, v in enumerate(c["view_index"]):
            sel = np.flatnonzero(c["gc_view"] == v)
            p = c["points_C"][off[j]:off[j + 1]].astype(np.float64)
            poses = c["gc_poses_CG"][sel].astype(np.float64)
            labels = c["gc_labels"][sel]
            grid = PointGrid.build(p)
            if extra_per_view:
                valid = np.flatnonzero(c["rot_valid"][j].ravel())
                rng = np.random.default_rng([seed, 31, int(entry["object"]), int(v)])
                pick = rng.choice(valid, min(extra_per_view, len(valid)), replace=False)
                k, o = pick // len(rotations), pick % len(rotations)
                centers = p[c["sample_indices"][j][k]]
                extra, ok = push_pairs(None, centers, rotations[o], hand, grid=grid)
                poses = np.concatenate([poses, extra[ok]])
                labels = np.concatenate([labels, c["rot_labels"][j][k, o][ok]])
            if len(poses) == 0:
                continue
            normals = cloud_normals(p, cfg.normal_radius, grid=grid)
            img = gc_images(p, normals, poses, hand, cfg, grid=grid)
            x_out[n:n + len(labels)] = img.images
            n += len(labels)
            ys.append(labels)
            objs.append(np.full(len(labels), int(entry["object"]), np.int32))
    if not ys:
        return {"x": np.zeros((0, 4, S, S), np.float16), "y": np.zeros(0, bool),
                "object": np.zeros(0, np.int32)}
    return {"x": x_out[:n], "y": np.concatenate(ys), "object": np.concatenate(objs)}


def cached_arrays(ds: Dataset, kind: str, split: str, input_cfg, *, cache_dir=None,
                  progress: bool = False, gc_extra_per_view: int = 0) -> dict[str, np.ndarray]:
    """:func:`rot_arrays` / :func:`gc_arrays`, read from or written to the cache folder
    (default ``DATA/cache``; ``""`` disables it)."""
    if kind == "rot":
        def build():
            return rot_arrays(ds, split, input_cfg, progress=progress)
        extra = {}
    else:
        def build():
            return gc_arrays(ds, split, input_cfg, extra_per_view=gc_extra_per_view, progress=progress)
        extra = {"extra_per_view": gc_extra_per_view} if gc_extra_per_view else {}
    if cache_dir == "":
        return build()
    folder = Path(cache_dir) if cache_dir is not None else ds.directory / "cache"
    path = folder / f"{kind}_{split}_{cache_key(ds, kind, split, input_cfg, extra)}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            path.unlink(missing_ok=True)   # a torn cache file: rebuild it
    arrays = build()
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: np.savez(f, **arrays))
    return arrays


# --------------------------------------------------------------------------------------------
# Training.


def _batches(n: int, batch: int, seed: int, epoch: int) -> list[np.ndarray]:
    order = np.random.default_rng([seed, 77, epoch]).permutation(n)
    return [order[i:i + batch] for i in range(0, n, batch)]


def evaluate_split(net, kind: str, arrays: dict, *, top_k: int = 20) -> dict:
    """Validation metrics of a network on inputs from :func:`cached_arrays`."""
    x, y = arrays["x"], arrays["y"]
    if len(x) == 0:
        return {"samples": 0}
    probs = np.concatenate([predict(net, x[i:i + 4096].astype(np.float32)) for i in range(0, len(x), 4096)])
    eps = 1e-7
    yt = y.astype(np.float32).reshape(probs.shape)
    bce = -(yt * np.log(probs + eps) + (1 - yt) * np.log(1 - probs + eps))
    out = {"samples": len(x)}
    if kind == "rot":
        valid = arrays["valid"]
        out["loss"] = float(bce.mean())
        out["average_precision"] = average_precision(probs[valid], y[valid])
        top = np.argsort(-probs, axis=1)[:, :top_k]
        rows = np.arange(len(x))[:, None]
        has = valid.any(axis=1)
        out[f"top{top_k}_precision"] = float(y[rows, top][has].mean()) if has.any() else float("nan")
        out["positive_rate"] = float(y[valid].mean()) if valid.any() else float("nan")
    else:
        p = probs[:, 0]
        out["loss"] = float(bce.mean())
        out["average_precision"] = average_precision(p, y)
        out["accuracy"] = float(((p >= 0.5) == y).mean())
        out["positive_rate"] = float(y.mean())
    return out


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run (the flags of ``python -m stack.train``; these are their defaults).

    Attributes:
      kind: ``rot`` or ``gc``.
      data: a dataset folder of ``stack.generate_data``, or a tuple of several (trained on their
        union).
      out: the weights file to write (.pt; its .pt.json and a .ckpt go beside it).
      epochs, seed, batch, lr, momentum: the SGD recipe; lr_decay: the learning-rate factor per epoch.
      max_train: train on at most this many samples (0: all).
      gc_extra_per_view: GC: hypotheses per view added to the stored balanced poses (0: none).
      threads: torch threads.
      cache: folder of cached inputs (None: DATA/cache; "": none).
      hand: the hand the weights must be for (None: the dataset's); another hand than the
        dataset's is a TrainError.
      quiet: no progress bars or lines.
      command: the command line recorded in the weights' metadata.
    """

    kind: str
    data: str | tuple[str, ...]
    out: str
    epochs: int = 8
    seed: int = 0
    batch: int = 64
    lr: float = 0.01
    momentum: float = 0.9
    lr_decay: float = 0.96
    max_train: int = 0
    gc_extra_per_view: int = 150
    threads: int = min(2, os.cpu_count() or 1)
    cache: str | None = None
    hand: HandGeometry | None = None
    quiet: bool = False
    command: str = ""

    @property
    def datasets(self) -> tuple[str, ...]:
        """The dataset folders, in order."""
        return (self.data,) if isinstance(self.data, str) else tuple(self.data)

    def validate(self) -> None:
        """Raises TrainError when a number is out of range or no dataset is given."""
        if not self.datasets or len(set(map(str, self.datasets))) != len(self.datasets):
            raise TrainError(f"--data needs one or more different dataset folders, got {list(self.datasets)}")
        if (self.epochs < 1 or self.batch < 1 or not self.lr > 0 or self.threads < 1 or self.max_train < 0
                or self.gc_extra_per_view < 0):
            raise TrainError("--epochs, --batch and --threads must be >= 1, --lr > 0, --max-train and "
                             "--gc-extra-per-view >= 0")


def _config(cfg: TrainConfig, sums: list[str], input_cfg) -> dict:
    """What a checkpoint must have been made with to be resumed (``sums``: each dataset's
    manifest sha256; one dataset: as before several existed, so older checkpoints resume)."""
    folders = [str(Path(d).resolve()) for d in cfg.datasets]
    return {"kind": cfg.kind, "data": folders[0] if len(folders) == 1 else folders,
            "manifest_sha256": sums[0] if len(sums) == 1 else sums,
            "seed": cfg.seed, "batch": cfg.batch, "lr": cfg.lr, "momentum": cfg.momentum,
            "lr_decay": cfg.lr_decay, "max_train": cfg.max_train, "input": input_cfg.to_dict(),
            "threads": cfg.threads, "inputs_code_sha256": inputs_code_sha256(),
            **({"gc_extra_per_view": cfg.gc_extra_per_view} if cfg.kind == "gc" else {})}


def _open_dataset(cfg: TrainConfig, folder: str) -> Dataset:
    """A dataset of the run, checked: readable, its hand usable and the one of ``--hand``, and
    for ROT labelled with the code's orientation set."""
    try:
        ds = Dataset(folder)
    except DatasetError as e:
        raise TrainError(str(e)) from None
    try:
        data_hand = ds.hand
    except ValueError as e:
        raise TrainError(f"{folder}: the manifest's hand is not usable ({e})") from None
    if cfg.hand is not None and (diff := cfg.hand.differences(data_hand)):
        raise TrainError(f"--hand {cfg.hand.name!r} is not the hand {folder} was made with "
                         f"({data_hand.name!r}): {'; '.join(diff)} (this hand vs the data's); make a "
                         "dataset with python -m stack.generate_data --hand FILE, or leave --hand out")
    if cfg.kind == "rot" and not ds.check_orientation_set(orientation_set()):
        raise TrainError(f"{folder} was labelled with another orientation set than the code's; "
                         "regenerate it with this version of stack.generate_data")
    return ds


def _concatenated(arrays: list[dict]) -> dict:
    """The inputs of several datasets, one after another (one dataset: unchanged), copied into
    one array per field; ``arrays`` is emptied as it goes, so that each dataset's inputs are
    freed once copied (GC's train split of three datasets is 10 GB of float16: a plain
    concatenation held it twice)."""
    if len(arrays) == 1:
        return arrays.pop()
    total = sum(len(a["x"]) for a in arrays)
    out = {k: np.empty((total,) + v.shape[1:], v.dtype) for k, v in arrays[0].items()}
    n = 0
    while arrays:
        a = arrays.pop(0)
        m = len(a["x"])
        for k in out:
            out[k][n:n + m] = a[k]
        n += m
        del a
    return out


def _data_record(ds: Dataset, folder: str, manifest_sha256: str, counts: dict) -> dict:
    """What the weights' metadata says of one dataset (``counts``: its samples per split)."""
    return {"folder": str(folder), "manifest_sha256": manifest_sha256,
            "object_set": ds.config.get("object_set"),
            "objects": {s: len(ds.objects(s)) for s in ("train", "val", "test")},
            "train_samples": counts["train"], "val_samples": counts["val"],
            "totals": ds.totals, "generate_config": generate_config(ds.config)}


def train(cfg: TrainConfig) -> dict:
    """Runs one training (see the module docstring); returns the weights' metadata.

    Raises:
      TrainError: an unusable dataset, a checkpoint made with other arguments or for more epochs.
    """
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)
    cfg.validate()
    datasets = [_open_dataset(cfg, folder) for folder in cfg.datasets]
    ds, data_hand = datasets[0], datasets[0].hand
    for other, folder in zip(datasets[1:], cfg.datasets[1:]):
        if diff := other.hand.differences(data_hand):
            raise TrainError(f"{folder} was made with another hand than {cfg.datasets[0]}: "
                             f"{'; '.join(diff)}; train on datasets of one hand")
    rotations = orientation_set()
    input_cfg = RotInput() if cfg.kind == "rot" else GCInput()
    out = Path(cfg.out)
    ckpt_path = out.with_suffix(".ckpt")
    sums = [hashlib.sha256((ds.directory / MANIFEST_NAME).read_bytes()).hexdigest() for ds in datasets]
    config = _config(cfg, sums, input_cfg)
    progress = not cfg.quiet

    t0 = time.perf_counter()
    extra = cfg.gc_extra_per_view if cfg.kind == "gc" else 0
    train_parts, val_parts = [], []
    for d in datasets:
        for split, parts in (("train", train_parts), ("val", val_parts)):
            parts.append(cached_arrays(d, cfg.kind, split, input_cfg, cache_dir=cfg.cache,
                                       progress=progress, gc_extra_per_view=extra))
    # each dataset's sample counts, and where its validation samples lie in the union
    counts = [{"train": len(t["x"]), "val": len(v["x"])} for t, v in zip(train_parts, val_parts)]
    val_ends = np.cumsum([c["val"] for c in counts])
    train_a = _concatenated(train_parts)
    val_a = _concatenated(val_parts)
    if len(train_a["x"]) == 0:
        raise TrainError(f"{', '.join(map(str, cfg.datasets))}: no {cfg.kind.upper()} training samples in "
                         "the train split")
    if cfg.max_train and len(train_a["x"]) > cfg.max_train:
        keep = np.sort(np.random.default_rng([cfg.seed, 5]).choice(len(train_a["x"]), cfg.max_train,
                                                                    replace=False))
        train_a = {k: v[keep] for k, v in train_a.items()}
    inputs_s = time.perf_counter() - t0
    if progress:
        print(f"{cfg.kind}: {len(train_a['x'])} training and {len(val_a['x'])} validation samples "
              f"({inputs_s:.1f} s to build or load the inputs)", flush=True)

    torch.manual_seed(cfg.seed)
    net = make_network(cfg.kind, input_cfg.size)
    opt = torch.optim.SGD(net.parameters(), lr=cfg.lr, momentum=cfg.momentum)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=cfg.lr_decay)
    history, start = [], 0
    if ckpt_path.is_file():
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        if ck.get("format") != CHECKPOINT_FORMAT:
            raise TrainError(f"{ckpt_path} is not a checkpoint of this trainer; "
                             "delete it or choose another --out")
        diff = [f"{k}: checkpoint {ck['config'].get(k)!r}, now {v!r}" for k, v in config.items()
                if ck["config"].get(k) != v]
        if diff:
            raise TrainError(f"{ckpt_path} was made with other arguments ({'; '.join(diff)}); delete it "
                             "to start over or choose another --out")
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        history, start = ck["history"], ck["epoch"]
        if start > cfg.epochs:
            raise TrainError(f"{ckpt_path} has already trained {start} epochs, more than --epochs "
                             f"{cfg.epochs}; pass --epochs {start} or more, or another --out")
        if progress:
            print(f"resuming from {ckpt_path} after epoch {start}", flush=True)

    x_all, y_all = train_a["x"], train_a["y"]
    loss_fn = torch.nn.BCEWithLogitsLoss()
    for epoch in range(start, cfg.epochs):
        net.train()
        t_ep = time.perf_counter()
        batches = _batches(len(x_all), cfg.batch, cfg.seed, epoch)
        bar = tqdm(batches, desc=f"{cfg.kind} epoch {epoch + 1}/{cfg.epochs}", disable=not progress,
                   unit="batch", mininterval=2.0)
        total, n_seen = 0.0, 0
        for b in bar:
            xb = torch.from_numpy(x_all[b].astype(np.float32))
            yb = torch.from_numpy(y_all[b].astype(np.float32).reshape(len(b), -1))
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(net(xb), yb)
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
            n_seen += len(b)
            if n_seen % (64 * 200) < len(b):
                bar.set_postfix(loss=f"{total / n_seen:.4f}")
        lr = opt.param_groups[0]["lr"]
        sched.step()
        metrics = evaluate_split(net, cfg.kind, val_a)
        rec = {"epoch": epoch + 1, "lr": lr, "train_loss": total / max(n_seen, 1),
               "seconds": time.perf_counter() - t_ep, "val": metrics}
        history.append(rec)
        if progress:
            print(f"{cfg.kind} epoch {epoch + 1}: train loss {rec['train_loss']:.4f}, val "
                  + ", ".join(f"{k} {v:.4f}" for k, v in metrics.items() if isinstance(v, float))
                  + f" ({rec['seconds']:.0f} s)", flush=True)
        checkpoint = {"format": CHECKPOINT_FORMAT, "config": config, "model": net.state_dict(),
                      "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": epoch + 1,
                      "history": history}
        atomic_write(ckpt_path, functools.partial(torch.save, checkpoint))

    data_meta = _data_record(ds, cfg.datasets[0], sums[0], counts[0])
    data_meta.update(train_samples=len(x_all), val_samples=len(val_a["x"]))
    if len(datasets) > 1:
        data_meta["parts"] = [
            {**_data_record(d, folder, sha, c),
             "val_metrics": evaluate_split(net, cfg.kind,
                                           {k: v[end - c["val"]:end] for k, v in val_a.items()})}
            for d, folder, sha, c, end in zip(datasets, cfg.datasets, sums, counts, val_ends)]
    meta = {
        "kind": cfg.kind,
        "input": input_cfg.to_dict(),
        "hand": data_hand.to_dict(),
        "orientation_set_sha256": orientation_checksum(rotations) if cfg.kind == "rot" else None,
        "outputs": len(rotations) if cfg.kind == "rot" else 1,
        "data": data_meta,
        "training": {"command": cfg.command,
                     "seed": cfg.seed, "epochs": cfg.epochs, "batch": cfg.batch, "lr": cfg.lr,
                     "momentum": cfg.momentum, "lr_decay": cfg.lr_decay, "threads": cfg.threads,
                     "optimizer": "SGD", "torch": str(torch.__version__),
                     **({"gc_extra_per_view": cfg.gc_extra_per_view} if cfg.kind == "gc" else {}),
                     "inputs_code_sha256": config["inputs_code_sha256"]},
        "history": history,
        "metrics": {"val": history[-1]["val"] if history else {}},
    }
    save_weights(out, net, meta)
    if progress:
        print(f"wrote {out} and {metadata_path(out)}", flush=True)
    return meta
