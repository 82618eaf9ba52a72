"""Reads a dataset written by ``python -m stack.generate_data``: manifest, chunks, ROT and GC samples.

Usage::

    ds = Dataset("data/qd300")                 # validates the manifest; refuses an incomplete one
    ds.objects("train")                        # [{"index", "name", "category", "split", ...}]
    for view in ds.rot_views("train"):         # one dict per rendered view
        view["points_C"], view["normals_C"]    # (M, 3) float32 cloud in the camera frame C
        view["sample_indices"]                 # (K,) rows of the cloud that were sampled
        view["labels"], view["valid"]          # (K, 196) bool, orientation j = approach*4 + rot
    gc = ds.gc_samples("val")                  # dict of arrays over all the split's views
    gc["poses_CG"], gc["labels"]               # (G, 4, 4) float32 X_CG, (G,) bool

The file format is documented in :mod:`stack.data.format`. Orientation j of a label column
is ``stack.detection.hypotheses.orientation_set()[j]``; the manifest's ``config.orientation_set_sha256``
says which set it was (:meth:`Dataset.check_orientation_set` compares it with the code's).
"""
from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from stack.data.format import CHUNK_KEYS, FORMAT, FORMAT_VERSION, MANIFEST_NAME, orientation_checksum
from stack.geometry.hand import HandGeometry
from stack.io.files import file_sha256

SPLITS = ("train", "val", "test")


class DatasetError(ValueError):
    """A folder that is not a usable dataset; the message says why and what to do."""


class Dataset:
    """A generated grasp dataset (read-only).

    Args:
      directory: the folder given as ``--out`` to ``stack.generate_data``.
      allow_incomplete: read the chunks finished so far of a run that has not completed
        (otherwise an incomplete dataset is a DatasetError).
      verify: check every chunk's sha256 against the manifest when it is read.

    Raises:
      DatasetError: no folder, no manifest, a manifest of another format, missing keys, an
        incomplete dataset (unless allowed), or a chunk file that is missing.
    """

    def __init__(self, directory, *, allow_incomplete: bool = False, verify: bool = False):
        self.directory = Path(directory)
        self.verify = verify
        path = self.directory / MANIFEST_NAME
        if not self.directory.is_dir():
            raise DatasetError(f"dataset folder {self.directory} does not exist; make one with "
                               "python -m stack.generate_data --out DIR ...")
        if not path.is_file():
            raise DatasetError(f"{self.directory} holds no {MANIFEST_NAME}: not a dataset written by "
                               "stack.generate_data")
        try:
            m = json.loads(path.read_text())
        except ValueError as e:
            raise DatasetError(f"{path} is not valid JSON ({e})") from None
        if m.get("format") != FORMAT or m.get("format_version") != FORMAT_VERSION:
            raise DatasetError(f"{path}: format {m.get('format')!r} v{m.get('format_version')}, "
                               f"expected {FORMAT!r} v{FORMAT_VERSION}")
        for key in ("config", "objects", "chunks", "totals", "complete", "chunks_expected"):
            if key not in m:
                raise DatasetError(f"{path} has no {key!r} entry")
        if not m["complete"] and not allow_incomplete:
            raise DatasetError(
                f"{self.directory} is incomplete ({len(m['chunks'])} of {m['chunks_expected']} chunks): "
                "rerun the stack.generate_data command that made it to finish it, or pass "
                "allow_incomplete=True to read what is there")
        for cid, entry in m["chunks"].items():
            if not (self.directory / entry["file"]).is_file():
                raise DatasetError(f"chunk {cid}: {entry['file']} is missing from {self.directory}; "
                                   "rerun the generate_data command to remake it")
        self.manifest = m
        self.config = m["config"]
        self.totals = m["totals"]

    @property
    def complete(self) -> bool:
        return bool(self.manifest["complete"])

    @property
    def hand(self) -> HandGeometry:
        """The HandGeometry the labels were made with."""
        return HandGeometry.from_dict(self.config["hand"])

    def check_orientation_set(self, rotations: np.ndarray) -> bool:
        """True if ``rotations`` is the orientation set the labels' columns refer to."""
        return orientation_checksum(rotations) == self.config["orientation_set_sha256"]

    @staticmethod
    def _check_split(split):
        if split is not None and split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS} or None (all), got {split!r}")

    def objects(self, split: str | None = None) -> list[dict]:
        """Object entries (index, name, category, split, source, mesh_sha256) of a split (None: all)."""
        self._check_split(split)
        return [o for o in self.manifest["objects"] if split is None or o["split"] == split]

    def chunks(self, split: str | None = None) -> list[dict]:
        """Manifest entries of the finished chunks of a split, in chunk order (adds ``id``)."""
        self._check_split(split)
        return [{"id": cid, **e} for cid, e in sorted(self.manifest["chunks"].items())
                if split is None or e["split"] == split]

    def load_chunk(self, entry: dict) -> dict[str, np.ndarray]:
        """Every array of one chunk (keys: ``stack.data.format.CHUNK_KEYS``)."""
        path = self.directory / entry["file"]
        if self.verify and file_sha256(path) != entry["sha256"]:
            raise DatasetError(f"{path}: sha256 differs from the manifest (corrupt); rerun the "
                               "generate_data command to remake it")
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in CHUNK_KEYS}
        except (OSError, KeyError, ValueError) as e:
            raise DatasetError(f"{path} cannot be read ({e}); "
                               "rerun the generate_data command to remake it") from None
        return arrays

    def rot_views(self, split: str | None = None) -> Iterator[dict]:
        """One dict per kept view of the split, in chunk then view order.

        Keys: ``object`` (index), ``name``, ``category``, ``split``, ``view`` (index),
        ``X_OC`` (4, 4), ``points_C``, ``normals_C`` (M, 3) float32, ``sample_indices`` (K,)
        int32, ``labels``, ``valid`` (K, 196) bool.
        """
        for entry in self.chunks(split):
            yield from self._views_of_chunk(entry)

    def _views_of_chunk(self, entry: dict, arrays: dict | None = None) -> Iterator[dict]:
        c = self.load_chunk(entry) if arrays is None else arrays
        off = c["cloud_offsets"]
        for j, v in enumerate(c["view_index"]):
            yield {
                "object": int(entry["object"]), "name": entry["name"], "category": entry["category"],
                "split": entry["split"], "view": int(v), "X_OC": c["X_OC"][j],
                "points_C": c["points_C"][off[j]:off[j + 1]], "normals_C": c["normals_C"][off[j]:off[j + 1]],
                "sample_indices": c["sample_indices"][j], "labels": c["rot_labels"][j],
                "valid": c["rot_valid"][j],
            }

    def gc_samples(self, split: str | None = None) -> dict[str, np.ndarray]:
        """The balanced GC poses of a split, concatenated over its chunks.

        Returns keys ``poses_CG`` (G, 4, 4) float32 (X_CG in the view's camera frame),
        ``labels`` (G,) bool, and the view each came from: ``object``, ``view``, ``sample``
        (row of that view's ``sample_indices``), ``orientation`` (G,) int32. The GC image of a
        pose is made from the cloud of (object, view) in :meth:`rot_views`.
        """
        parts = {k: [] for k in ("poses_CG", "labels", "object", "view", "sample", "orientation")}
        for entry in self.chunks(split):
            c = self.load_chunk(entry)
            parts["poses_CG"].append(c["gc_poses_CG"])
            parts["labels"].append(c["gc_labels"])
            parts["object"].append(np.full(len(c["gc_labels"]), int(entry["object"]), np.int32))
            parts["view"].append(c["gc_view"])
            parts["sample"].append(c["gc_sample"])
            parts["orientation"].append(c["gc_orientation"])
        empty = {"poses_CG": np.zeros((0, 4, 4), np.float32), "labels": np.zeros(0, bool)}
        return {k: (np.concatenate(v) if v else empty.get(k, np.zeros(0, np.int32)))
                for k, v in parts.items()}

    def view_cloud(self, object_index: int, view_index: int) -> dict:
        """The rot_views dict of one (object, view); KeyError if that view was not kept."""
        for entry in self.chunks():
            if entry["object"] == object_index and view_index in entry["views"]:
                for d in self._views_of_chunk(entry):
                    if d["view"] == view_index:
                        return d
        raise KeyError(f"no kept view {view_index} of object {object_index} in {self.directory}")

    def __repr__(self) -> str:
        t = self.totals
        return (f"Dataset({str(self.directory)!r}: {len(self.manifest['objects'])} objects, "
                f"{t['views']} views, {t['rot_labels']} ROT labels, {t['gc_poses']} GC poses"
                f"{'' if self.complete else ', INCOMPLETE'})")

