"""GPG, the original C++ candidate generator of GPD, behind the detector interface.

GPG (ten Pas, Gualtieri, Saenko and Platt, "Grasp Pose Detection in Point Clouds", IJRR 2017;
the ``gpg`` library GPD grew from) is built from the ``grasp-pose-generator`` 1.0.1 source
distribution against Debian's PCL, Eigen and Boost by ``tools/peers/install.sh`` (``QD_PEERS=1
./venv-run ...``), with this project's binding (``tools/peers/gpg_binding.cpp``): GPG's sources
are compiled unchanged; the binding lets the caller choose the sample points and exposes GPG's
own antipodal labels, which the shipped binding computes but hides. Two detectors:

* ``gpg``: GPG's candidates ranked by GPG's own geometric antipodal test (its
  ``Antipodal::evaluateGrasp``, the labels GPD was trained on): score 1 for a full antipodal
  grasp, 0.5 for a half (indeterminate) one, 0 otherwise; ties keep GPG's order.
* ``gpg-gc``: the same candidates scored by our GC network (the shipped weights), the pipeline of
  our ``gpd`` baseline with GPG's candidates in place of ours.

What GPG does, on the cloud in C (the camera at the origin, which GPG takes as the view point
its normals face): voxelises at 3 mm (each voxel's point at the voxel's lower corner),
estimates normals (PCL, OpenMP), builds local frames at the samples (1 cm radius), and searches
8 hand orientations about each sample's curvature axis with the hand's finger placements and its
push forward (GPD's ``deepenHand``); it keeps the hands whose fingers and palm are free and whose
closing region holds points. GPD's own configuration files leave the statistical outlier
removal off (``remove_outliers = 0``), and so does this adapter: the shipped binding turns it on
(50 neighbours, 1 sigma), which on a dense camera cloud removes the sparser faces seen at grazing
angles, and the hands then go through them (on the box test scene, 46 % of GPG's hands collided
with the camera's cloud with it, 5 % without, all of those by less than 1.5 mm: the voxel
snapping). Its hand is ours: finger width, outer diameter, hand depth (our
finger depth) and height from the hand file, GPD's 1 cm initial bite.

Samples: ``n_samples`` finite points at least ``min_sample_height`` above the table (GPD's
``sample_above_plane``), drawn with the detector's seeded generator exactly as our ``gpd``
baseline draws them, so both search the same kind of points.

Frames (GPG -> ours): GPG's hand frame has columns [approach, binormal, axis] and its
``bottom`` is the centre of the hand's base between the fingers; G (docs/DESIGN.md) has +z_G the
approach, +y_G the closing axis (GPG's binormal), x_G = y_G x z_G = -axis, and its origin half a
finger depth in front of the base: ``p_G = bottom + finger_depth / 2 * approach``. Widths: the
symmetric opening that clears the closing-region points about G plus a 5 mm margin a side (the
convention of our other detectors, :func:`stack.detection.descriptors.grasp_widths`); GPG's own
width is kept in ``info["gpg_width"]`` (GPG measures its closing-region points' extent along row 0
of its hand frame, which is the approach, not the closing axis). GPG's hands are free of the cloud
with the fingers fully open, so every candidate fits the hand's aperture (85 mm for the 2F-85).
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time

import numpy as np

from stack.detection.descriptors import closing_extents, opening_widths
from stack.detection.interface import DetectorError, GraspDetector, Observation
from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry

#: How a user installs the peers (the README's "Peer detectors"): both, GPG, Contact-GraspNet.
INSTALL_HINT = "install the peer detectors with: QD_PEERS=1 ./venv-run true (README, 'Peer detectors')"
INSTALL_HINT_GPG = "install it with: QD_PEERS=gpg ./venv-run true (README, 'Peer detectors')"
INSTALL_HINT_CGN = "install it with: QD_PEERS=cgn ./venv-run true (README, 'Peer detectors')"
#: GPD's initial bite: how far the fingertips reach past the sample before the push, metres.
INIT_BITE = 0.01
#: Scores of ``gpg``'s ranking by GPG's antipodal labels.
FULL_SCORE, HALF_SCORE, NONE_SCORE = 1.0, 0.5, 0.0


class PeerUnavailable(DetectorError):
    """A peer detector whose package is not installed (or does not load); says how to install."""


def load_gpg():
    """The ``grasp_pose_generator`` module with this project's binding, or PeerUnavailable."""
    try:
        import grasp_pose_generator as gpg  # optional peer package (tools/peers/install.sh)
    except (ImportError, OSError) as e:
        raise PeerUnavailable(f"gpg: the GPG library is not installed ({e}); {INSTALL_HINT_GPG}") from None
    if not hasattr(gpg, "generate_grasps_at"):
        raise PeerUnavailable("gpg: grasp_pose_generator is the package's own binding, which cannot take "
                              f"sample points or give GPG's labels; {INSTALL_HINT_GPG} "
                              "(it builds our binding)")
    return gpg


@contextlib.contextmanager
def _quiet_stdout():
    """GPG prints a dozen lines per call on the C++ stdout: send fd 1 to a temporary file."""
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def gpg_poses(bottoms: np.ndarray, approaches: np.ndarray, binormals: np.ndarray,
              hand: HandGeometry) -> np.ndarray:
    """(N, 4, 4) X_CG from GPG's hand bases, approach and binormal (closing) directions in C."""
    z = approaches / np.linalg.norm(approaches, axis=1, keepdims=True)
    y = binormals - z * np.sum(binormals * z, axis=1, keepdims=True)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    poses = np.tile(np.eye(4), (len(z), 1, 1))
    poses[:, :3, 0] = np.cross(y, z)
    poses[:, :3, 1] = y
    poses[:, :3, 2] = z
    poses[:, :3, 3] = bottoms + 0.5 * hand.finger_depth * z
    return poses


class GPGDetector(GraspDetector):
    """GPG's candidates in C, best first (module docstring); ``scorer`` None: ``gpg``, else
    ``gpg-gc`` (``scorer(points_C, grasps) -> scores``, our GC).

    Args:
      hand: the hand geometry (its numbers go to GPG).
      scorer: None (GPG's antipodal labels) or a GC scorer.
      n_samples: sample points per cloud.
      min_sample_height: samples at least this high above the table (None: anywhere).
      scorer_min_height: the scorer sees the points at least this high above the table.
      max_grasps: keep at most this many, best first (None: all).
      threads: GPG's OpenMP threads (0: every core).
      seed: the samples' generator's seed (a fresh one per call: the same cloud, the same grasps).
    """

    def __init__(self, hand: HandGeometry, *, scorer=None, n_samples: int = 500,
                 min_sample_height: float | None = 0.01, scorer_min_height: float | None = None,
                 max_grasps: int | None = 150, threads: int = 0, seed: int = 0):
        self.gpg = load_gpg()
        self.hand, self.scorer = hand, scorer
        self.name = "gpg" if scorer is None else "gpg-gc"
        self.n_samples, self.min_sample_height = int(n_samples), min_sample_height
        self.scorer_min_height, self.max_grasps = scorer_min_height, max_grasps
        self.threads, self.seed = int(threads), seed
        self.last_reason = ""
        self.last_timing: dict[str, float] = {}
        self.last_counts: dict[str, int] = {}

    def _heights(self, points_C, observation: Observation):
        X_WC = np.asarray(observation.X_WC, float)
        with np.errstate(invalid="ignore"):
            return points_C @ X_WC[2, :3] + X_WC[2, 3] - observation.table_z

    def detect(self, observation: Observation, rng: np.random.Generator | None = None) -> Grasps:
        p = np.asarray(observation.points_C, float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise DetectorError(f"gpg: a cloud must be an (M, 3) array, got shape {p.shape}")
        p = p[np.isfinite(p).all(axis=1)]
        mask = np.ones(len(p), bool)
        self.last_timing, self.last_counts = {}, {}
        if (self.min_sample_height is not None and observation.X_WC is not None
                and observation.table_z is not None):
            mask = self._heights(p, observation) >= self.min_sample_height
        candidates = np.flatnonzero(mask)
        if len(p) < 3 or len(candidates) == 0:
            self.last_reason = "no point above the table to sample" if len(p) >= 3 else "the cloud is empty"
            return Grasps.empty("C")
        rng = np.random.default_rng(self.seed) if rng is None else rng
        if len(candidates) > self.n_samples:
            candidates = np.sort(rng.choice(candidates, size=self.n_samples, replace=False))
        return self.detect_at(p, candidates, observation=observation)

    def detect_at(self, points_C: np.ndarray, sample_indices: np.ndarray, *,
                  observation: Observation | None = None) -> Grasps:
        """GPG's candidates at the given samples of a finite cloud in C, scored and best first."""
        h = self.hand
        t0 = time.perf_counter()
        with _quiet_stdout():
            raw = self.gpg.generate_grasps_at(
                np.ascontiguousarray(points_C, np.float32), np.ascontiguousarray(points_C[sample_indices]),
                finger_width=h.finger_width, hand_outer_diameter=h.outer_diameter,
                hand_depth=h.finger_depth, hand_height=h.hand_height, init_bite=INIT_BITE,
                num_threads=self.threads, remove_outliers=False, voxelize=True)
        t1 = time.perf_counter()
        self.last_counts = {"candidates": len(raw)}
        self.last_timing = {"gpg": t1 - t0}
        if not raw:
            self.last_reason = "GPG found no candidate"
            return Grasps.empty("C")
        bottoms = np.array([g.get_grasp_bottom() for g in raw])
        poses = gpg_poses(bottoms, np.array([g.get_grasp_approach() for g in raw]),
                          np.array([g.get_grasp_binormal() for g in raw]), h)
        full = np.array([g.is_full_antipodal() for g in raw])
        half = np.array([g.is_half_antipodal() for g in raw])
        count, y_lo, y_hi, _ = closing_extents(points_C, poses, h)
        widths = opening_widths(count, y_lo, y_hi, h)
        scores = np.where(full, FULL_SCORE, np.where(half, HALF_SCORE, NONE_SCORE))
        info = {"gpg_width": np.array([g.get_grasp_width() for g in raw]),
                "gpg_full_antipodal": full, "gpg_half_antipodal": half,
                "sample_C": np.array([g.get_sample() for g in raw])}
        grasps = Grasps(poses, widths, scores, "C", info)
        if len(grasps) and self.scorer is not None:
            grasps = Grasps(grasps.poses, grasps.widths, self._score(points_C, observation, grasps), "C",
                            grasps.info)
            self.last_timing["gc"] = time.perf_counter() - t1
        grasps = grasps.sorted_by_score()
        if self.max_grasps is not None:
            grasps = grasps.subset(np.arange(min(int(self.max_grasps), len(grasps))))
        self.last_reason = ""
        return grasps

    def score(self, observation: Observation, grasps: Grasps) -> np.ndarray | None:
        """``gpg-gc``: GC's scores of given hands (in C) on the points :meth:`detect` gives it;
        ``gpg`` (antipodal labels, no scorer): None."""
        if self.scorer is None:
            return None
        if len(grasps) == 0:
            return np.zeros(0)
        p = np.asarray(observation.points_C, float)
        return self._score(p[np.isfinite(p).all(axis=1)], observation, grasps)

    def _score(self, points_C: np.ndarray, observation: Observation | None, grasps: Grasps) -> np.ndarray:
        keep = np.ones(len(points_C), bool)
        if (self.scorer_min_height is not None and observation is not None
                and observation.X_WC is not None and observation.table_z is not None):
            keep = self._heights(points_C, observation) >= self.scorer_min_height
        return np.asarray(self.scorer(points_C[keep], grasps), float).reshape(-1)


__all__ = ["GPGDetector", "INSTALL_HINT", "INSTALL_HINT_CGN", "INSTALL_HINT_GPG", "PeerUnavailable",
           "gpg_poses", "load_gpg"]
