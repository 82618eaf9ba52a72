"""The QD grasp detector and its ablations, behind :class:`stack.detection.interface.GraspDetector`.

Usage::

    from stack.detection.qd import QDDetector
    detector = QDDetector.load()                   # the shipped weights in models/qd/
    grasps = detector.detect_cloud(points_C)       # (M, 3) cloud in the camera frame C
    grasps.poses, grasps.widths, grasps.scores     # X_CG (N, 4, 4), metres, GC probabilities
    detector.last_timing                           # seconds per stage of that call
    detector.last_counts                           # points, samples and hands placed by the push
    detector.last_reason                           # why a result is empty ("" otherwise)

Modes (``mode``; the name on the command line and in results):

``qd`` (the paper's robot pipeline)
  Draw ``n_samples`` (500) points; ROT scores all 196 orientations of each from its three
  height-map crops; keep each point's ``top_k`` (20) orientations; draw ``n_classify`` (300) of
  those ``n_samples * top_k`` (point, orientation) hypotheses uniformly without replacement;
  push each to contact (:func:`stack.geometry.push.push_pairs`, dropping those the push cannot
  place); GC scores the GC image of each; keep the best ``n_keep`` (150), and return them
  scored by GC times the contact factor (``QDParams.contact_weight``: a hand whose closing
  region shows few points facing its fingers loses up to 30 %), best first.
``qd-rot`` (ROT alone)
  Every (point, orientation) hypothesis, scored by ROT; the best ``n_keep`` that the push
  places (pushed in score order until enough are found; ``n_keep=None`` pushes all).
``qd-gc`` (GC alone)
  Every hypothesis pushed; GC on each one placed; the best ``n_keep``.
``gpd``
  The GPD baseline's geometric candidates (:class:`stack.detection.gpd.GPDDetector`) scored by GC
  (:class:`GCScorer`), built by :func:`make_qd_detector`.

Samples are drawn from points at least ``min_sample_height`` above the table when the
observation gives ``X_WC`` and ``table_z`` (all points still count for the push and GC's
images), and from a fresh ``default_rng(seed)`` per call unless ``sample_indices`` or an
``rng`` is given, so the same cloud gives the same grasps. Points farther than ``max_depth``
from the camera are dropped (the networks were trained on clouds 0.5 m away); a cloud denser
than ``max_points`` is voxel-downsampled at ``voxel`` first.

Bad input never raises in the middle of a run: an empty cloud, too few finite points, only
NaNs, everything beyond ``max_depth``, nothing above the table each give an empty result and
say why in ``last_reason``. A cloud of the wrong shape is a DetectorError; weights for another
hand or orientation set fail at :meth:`QDDetector.load` with a WeightsError naming the field.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from numba import njit

from models import MODELS_DIR
from stack.data.format import orientation_checksum
from stack.detection.descriptors import (
    GCInput,
    RotInput,
    aligned_fraction,
    centring,
    closing_region_mask,
    cloud_normals,
    cloud_normals_reference,
    gc_images,
    grasp_widths,
    pad_clearances,
    rot_crops,
    rot_crops_reference,
    rot_height_maps,
    rot_height_maps_reference,
)
from stack.detection.gpd import GPDDetector
from stack.detection.hypotheses import orientation_set
from stack.detection.interface import PEERS, DetectorError, GraspDetector, Observation
from stack.detection.networks import choose_precision, load_network, predict, predict_reference
from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry, default_hand
from stack.geometry.hand_collision import PointGrid, hand_collides
from stack.geometry.push import push_pairs

#: the shipped weights (``rot.pt``, ``gc.pt``; see models/qd/README.md).
DEFAULT_WEIGHTS = MODELS_DIR / "qd"
MODES = ("qd", "qd-rot", "qd-gc")
MIN_POINTS = 20


#: The largest standoff QD takes (m): a hand backed off farther has left its closing region.
MAX_STANDOFF = 0.02
#: The largest pad clearance QD checks (m).
MAX_PAD_CLEARANCE = 0.02


@dataclasses.dataclass
class QDParams:
    """The detector's numbers (the paper's robot pipeline by default)."""

    n_samples: int = 500
    top_k: int = 20
    n_classify: int = 300
    n_keep: int | None = 150
    min_sample_height: float | None = 0.01
    max_depth: float = 1.5
    max_points: int = 40_000
    voxel: float = 0.002
    width_margin: float = 0.005
    # The networks' precision: None (default) chosen per network from what the CPU has
    # (stack.detection.networks.choose_precision: bf16 with AMX or AVX512-BF16, fp32 without;
    # the choice is in QDDetector.precision); False fp32; True bfloat16.
    bf16: bool | None = None
    # False: every stage by its reference implementation (the code before the fast kernels,
    # kept for benchmarks/bench_qd.py's side-by-side and the tests; the same grasps in fp32).
    fast: bool = True
    # When the table is known (X_WC and table_z), points lower than this above it are left out
    # of the networks' inputs (ROT's height maps, GC's images and widths), which were trained
    # on objects alone; the push still sees them, so no hand goes through the table. None:
    # the networks see the whole cloud.
    network_min_height: float | None = None
    # Each returned hand is moved back this far along its approach after scoring (m). The push
    # stops a lattice step (2 mm) short of the cloud, so the palm sits 0-2 mm from the object;
    # a standoff leaves room for the error of a real approach. 0: the pushed pose, as scored.
    # 1 mm (the default since 2026-12-24, with the centring): on the validation objects, the
    # physics trials' palm collisions 95 -> 29 of 400 and physics precision 0.688 -> 0.800, the
    # loop's clutter and pile validation rounds 95.9 -> 96.4 % pooled (docs/RESULTS.md, "QD's
    # hands centred on their points, and a 1 mm standoff"); 3 mm had cost the clutter rounds 10
    # points.
    standoff: float = 0.001
    # Each returned hand is moved along its closing axis onto the middle of its closing-region
    # points after scoring (the selection's step 1, :func:`center_grasps`), where that leaves
    # the whole hand free of the cloud. QD's hand sits on its sampled point, so the object lies
    # to one side of the closing region, and the near pad starts inside it when the pose is off
    # by a few millimetres. False: the hand on its sampled point, as scored.
    center: bool = True
    # Each kept hand's score (GC's best ``n_keep``; qd-rot, scored by ROT, is left alone) is
    # scaled down when little of what it closes on faces its fingers in the cloud: by
    # ``contact_weight * (1 - min(1, f / contact_fraction))``, where f is the share of its
    # closing-region points whose normals lie within ``contact_angle`` deg of the closing axis
    # (:func:`stack.detection.descriptors.aligned_fraction`, at the pose GC scored), then the
    # kept hands are ranked again. On training-stream physics trials a low f told drops from
    # holds better than GC's score (tools/contact_alignment_study.py).
    # 0: GC's score as it is. The default, 0.3 with contact_angle 35 (the labels' cone), was
    # chosen on validation objects and rounds (docs/RESULTS.md, "Hands whose contacts face the
    # fingers"): physics validation 289 of 320 grasps held against 277, the loop level on fresh
    # rounds, isolated level after a confirmation (its first rule's isolated clause had failed
    # by one stuck prism); 25 deg had cost the pile 4 points.
    contact_weight: float = 0.3
    contact_fraction: float = 0.05
    contact_angle: float = 35.0
    # Each returned hand's score (qd-rot's, ROT's, is left alone) is multiplied by
    # ``1 - pad_weight`` when its fully open fingers (as a physics trial starts them) come
    # within ``pad_clearance`` of the cloud GC sees, at the returned pose: a closing-region
    # point that near a pad's inner face (the visible extent nearly fills the aperture), or a
    # point beyond a pad face that near a finger (:func:`stack.detection.descriptors.pad_clearances`);
    # then the hands are ranked again. Points lower than ``min_sample_height`` above a known
    # table are left out (the selection's table checks handle the table). On validation physics
    # trials, hands within 3 mm held 3 of 10 (inner) and 0 of 5 (outer), against 280 of 301
    # beyond 5 mm (tools/pad_clearance_study.py); tried at 0.5, it gained 2 grasps of 160 on
    # fresh seeds where its rule asked for 4 (docs/loop_pad/prereg.md). 0: off.
    pad_clearance: float = 0.003
    pad_weight: float = 0.0

    def validate(self) -> None:
        if self.n_samples < 1 or self.top_k < 1 or self.n_classify < 1:
            raise ValueError("QDParams: n_samples, top_k and n_classify must be >= 1")
        if self.n_keep is not None and self.n_keep < 1:
            raise ValueError("QDParams: n_keep must be >= 1 or None (all)")
        if not (self.max_depth > 0 and self.voxel > 0 and self.max_points > 0):
            raise ValueError("QDParams: max_depth, voxel and max_points must be > 0")
        if not 0.0 <= self.contact_weight <= 1.0:
            raise ValueError(f"QDParams: contact_weight must be in [0, 1], got {self.contact_weight}")
        if not (self.contact_fraction > 0.0 and 0.0 < self.contact_angle < 90.0):
            raise ValueError("QDParams: contact_fraction must be > 0 and contact_angle in (0, 90) deg")
        if not 0.0 <= self.pad_weight <= 1.0:
            raise ValueError(f"QDParams: pad_weight must be in [0, 1], got {self.pad_weight}")
        if not 0.0 <= self.pad_clearance <= MAX_PAD_CLEARANCE:
            raise ValueError(f"QDParams: pad_clearance must be in [0, {MAX_PAD_CLEARANCE}] m, "
                             f"got {self.pad_clearance}")
        if not 0.0 <= self.standoff <= MAX_STANDOFF:
            raise ValueError(f"QDParams: standoff must be in [0, {MAX_STANDOFF}] m, got {self.standoff}")


@njit(cache=True)
def _finite_near_rows(p, max_depth2, out):
    """Rows of finite points within the depth limit (squared distance), in order; their count
    and the count of finite ones."""
    n = 0
    n_finite = 0
    for i in range(p.shape[0]):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            continue
        n_finite += 1
        if x * x + y * y + z * z <= max_depth2:
            out[n] = i
            n += 1
    return n, n_finite


@njit(cache=True)
def _voxel_keys(p, voxel):
    n = p.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = p[0, d]
        hi[d] = p[0, d]
    for i in range(n):
        for d in range(3):
            lo[d] = min(lo[d], p[i, d])
            hi[d] = max(hi[d], p[i, d])
    dims = np.empty(3, np.int64)
    for d in range(3):
        dims[d] = int(np.floor((hi[d] - lo[d]) / voxel)) + 1
    keys = np.empty(n, np.int64)
    for i in range(n):
        ix = int(np.floor((p[i, 0] - lo[0]) / voxel))
        iy = int(np.floor((p[i, 1] - lo[1]) / voxel))
        iz = int(np.floor((p[i, 2] - lo[2]) / voxel))
        keys[i] = (ix * dims[1] + iy) * dims[2] + iz
    return keys


@njit(cache=True)
def _first_per_voxel(p, rows, n, voxel):
    """Keeps, in place and in order, the first of ``rows[:n]`` (rows of ``p``) in every
    ``voxel`` cube of the lattice anchored at their lower bounds; returns how many are kept.

    The cubes and keys are :func:`_voxel_keys`'s; the first of each is found with an open-
    addressing hash set of the keys (one pass, no sort)."""
    lo = np.empty(3)
    hi = np.empty(3)
    r0 = rows[0]
    for d in range(3):
        lo[d] = p[r0, d]
        hi[d] = p[r0, d]
    for t in range(n):
        r = rows[t]
        for d in range(3):
            lo[d] = min(lo[d], p[r, d])
            hi[d] = max(hi[d], p[r, d])
    dims = np.empty(3, np.int64)
    for d in range(3):
        dims[d] = int(np.floor((hi[d] - lo[d]) / voxel)) + 1
    bits = 4
    while (1 << bits) < 2 * n:
        bits += 1
    mask = (1 << bits) - 1
    shift = np.uint64(64 - bits)
    golden = np.uint64(0x9E3779B97F4A7C15)   # Fibonacci hashing
    table = np.full(1 << bits, -1, np.int64)
    kept = 0
    for t in range(n):
        r = rows[t]
        ix = int(np.floor((p[r, 0] - lo[0]) / voxel))
        iy = int(np.floor((p[r, 1] - lo[1]) / voxel))
        iz = int(np.floor((p[r, 2] - lo[2]) / voxel))
        key = (ix * dims[1] + iy) * dims[2] + iz
        h = np.int64((np.uint64(key) * golden) >> shift)
        while True:
            k = table[h]
            if k == key:
                break
            if k == -1:
                table[h] = key
                rows[kept] = r
                kept += 1
                break
            h = (h + 1) & mask
    return kept


def _as_cloud(points_C) -> np.ndarray:
    try:
        p = np.ascontiguousarray(np.asarray(points_C, dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise DetectorError(f"qd: a cloud must be an (M, 3) array of numbers: {e}") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise DetectorError(f"qd: a cloud must be an (M, 3) array, got shape {p.shape}")
    return p


def _unusable(n_all: int, n_finite: int, n: int, params: QDParams) -> str:
    if n_finite == 0:
        return (f"the cloud has no finite points ({n_all} rows, all NaN/inf)" if n_all
                else "the cloud is empty")
    if n == 0:
        return (f"all {n_finite} finite points are farther than max_depth = "
                f"{params.max_depth} m from the camera")
    return ""


def _clean_cloud(points_C, params: QDParams, *, downsample: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, str]:
    """Finite points within max_depth: (points, their rows in the input, reason if unusable).

    ``downsample``: and of those, when there are more than ``max_points``, the first (in the
    cloud's order) of every ``voxel`` cube (:func:`_downsample`'s result) in the same pass
    over the rows, without sorting or copying the whole cloud."""
    p = _as_cloud(points_C)
    rows = np.empty(len(p), np.int64)
    n, n_finite = _finite_near_rows(p, float(params.max_depth) ** 2, rows)
    reason = _unusable(len(p), n_finite, n, params)
    if reason:
        return p[:0], rows[:0], reason
    if downsample and n > params.max_points:
        n = _first_per_voxel(p, rows, n, float(params.voxel))
    rows = rows[:n]
    return p[rows], rows, ""


def _clean_cloud_reference(points_C, params: QDParams) -> tuple[np.ndarray, np.ndarray, str]:
    """:func:`_clean_cloud` without downsampling, as before (the reference path)."""
    p = _as_cloud(points_C)
    rows = np.empty(len(p), np.int64)
    n, n_finite = _finite_near_rows(p, float(params.max_depth) ** 2, rows)
    reason = _unusable(len(p), n_finite, n, params)
    if reason:
        return p[:0], rows[:0], reason
    rows = rows[:n]
    return p[rows], rows, ""


def _network_cloud(points_C, params: QDParams, *, downsample: bool = True
                   ) -> tuple[np.ndarray, np.ndarray, str]:
    """The cloud :meth:`QDDetector.detect_cloud` works on: finite points within max_depth and,
    with ``downsample``, the first of every voxel when there are more than ``max_points``, by the
    fast path or the reference one (``params.fast``); (points, their rows, reason if unusable)."""
    if params.fast:
        return _clean_cloud(points_C, params, downsample=downsample)
    p, rows, reason = _clean_cloud_reference(points_C, params)
    if reason or not downsample:
        return p, rows, reason
    return (*_downsample(p, rows, params), "")


def _downsample(p: np.ndarray, rows: np.ndarray, params: QDParams) -> tuple[np.ndarray, np.ndarray]:
    """The first point (in the cloud's order) of every ``voxel`` cube, when there are more
    than ``max_points`` (by a stable sort of the voxel keys: the reference path)."""
    if len(p) <= params.max_points:
        return p, rows
    keys = _voxel_keys(p, float(params.voxel))
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    first = order[np.r_[True, k[1:] != k[:-1]]]
    first.sort()
    return p[first], rows[first]


class GCScorer:
    """GC as a scorer of any grasps in a cloud (``scorer(points_C, grasps) -> scores``).

    Estimates normals at the points in the grasps' closing regions, makes the GC images and
    runs the network. ``last_timing`` holds the seconds of its stages. ``config`` None: the
    default :class:`GCInput`.
    """

    def __init__(self, net, hand: HandGeometry, config: GCInput | None = None, *,
                 bf16: bool | None = None, fast: bool = True):
        config = GCInput() if config is None else config
        self.net, self.hand, self.config, self.bf16, self.fast = net, hand, config, bf16, fast
        self.last_timing: dict[str, float] = {}

    @property
    def precision(self) -> str:
        """"bf16" or "fp32": the one asked for, or (``bf16`` None) the one chosen for this CPU."""
        if self.bf16 is None:
            return choose_precision(self.net.arch, batch=256)["choice"]
        return "bf16" if self.bf16 else "fp32"

    def closing_normals(self, points_C, poses_CG: np.ndarray, grid: PointGrid) -> np.ndarray:
        """(M, 3) the cloud's normals at the points in the closing regions of poses X_CG (the
        rest zero), as GC's images take them."""
        p = np.asarray(points_C, float) if points_C is not None else None
        mask = closing_region_mask(grid, poses_CG, self.hand)
        return (cloud_normals if self.fast else cloud_normals_reference)(
            p, self.config.normal_radius, grid=grid, mask=mask)

    def score_poses(self, points_C, poses_CG: np.ndarray, *, grid: PointGrid | None = None,
                    normals: np.ndarray | None = None):
        """(scores (N,), GraspImages) of poses X_CG in a finite cloud; ``normals``: those of
        :meth:`closing_normals` for these poses, when the caller has them."""
        t0 = time.perf_counter()
        build = PointGrid.build if self.fast else PointGrid.build_reference
        grid = grid if grid is not None else build(points_C)
        p = np.asarray(points_C, float) if points_C is not None else None
        if normals is None:
            normals = self.closing_normals(p, poses_CG, grid)
        t1 = time.perf_counter()
        images = gc_images(p, normals, poses_CG, self.hand, self.config, grid=grid)
        t2 = time.perf_counter()
        run = predict if self.fast else predict_reference
        scores = run(self.net, images.images, bf16=self.precision == "bf16")[:, 0].astype(float)
        t3 = time.perf_counter()
        self.last_timing = {"normals": t1 - t0, "gc_images": t2 - t1, "gc": t3 - t2}
        return scores, images

    def __call__(self, points_C, grasps: Grasps) -> np.ndarray:
        return self.score_poses(np.asarray(points_C, float), grasps.poses)[0]


class QDDetector(GraspDetector):
    """QD, QD:ROT or QD:GC (see the module docstring).

    Args:
      hand: the hand geometry the weights were trained for.
      rot_net, gc_net: networks (:func:`stack.detection.networks.load_network`); a mode that needs one
        it was not given raises ValueError.
      mode: "qd", "qd-rot" or "qd-gc".
      params: :class:`QDParams`.
      rot_input, gc_input: the inputs' geometry (as recorded with the weights); None: the
        default :class:`RotInput` / :class:`GCInput`.
      seed: seed of the sample draw.
    """

    def __init__(self, hand: HandGeometry, rot_net=None, gc_net=None, *, mode: str = "qd",
                 params: QDParams | None = None, rot_input: RotInput | None = None,
                 gc_input: GCInput | None = None, seed: int = 0):
        if mode not in MODES:
            raise ValueError(f"QDDetector mode must be one of {MODES}, got {mode!r}")
        if mode in ("qd", "qd-rot") and rot_net is None:
            raise ValueError(f"mode {mode!r} needs the ROT network")
        if mode in ("qd", "qd-gc") and gc_net is None:
            raise ValueError(f"mode {mode!r} needs the GC network")
        self.hand, self.rot_net, self.mode, self.name = hand, rot_net, mode, mode
        self.params = params or QDParams()
        self.params.validate()
        rot_input = RotInput() if rot_input is None else rot_input
        gc_input = GCInput() if gc_input is None else gc_input
        self.rot_input, self.gc_input, self.seed = rot_input, gc_input, int(seed)
        self.gc = (GCScorer(gc_net, hand, gc_input, bf16=self.params.bf16, fast=self.params.fast)
                   if gc_net is not None else None)
        self.rotations = orientation_set()
        self.last_timing: dict[str, float] = {}
        self.last_counts: dict[str, int] = {}
        self.last_reason = ""

    @property
    def precision(self) -> dict[str, str]:
        """Each network's precision, "fp32" or "bf16" (``params.bf16`` None: the choice made
        for this CPU, :func:`stack.detection.networks.choose_precision`, on first use)."""
        out = {}
        if self.rot_net is not None:
            b = self.params.bf16
            out["rot"] = (choose_precision(self.rot_net.arch, batch=self.params.n_samples)["choice"]
                          if b is None else ("bf16" if b else "fp32"))
        if self.gc is not None:
            out["gc"] = self.gc.precision
        return out

    @classmethod
    def load(cls, weights_dir=None, *, hand: HandGeometry | None = None, mode: str = "qd",
             params: QDParams | None = None, seed: int = 0) -> QDDetector:
        """A detector with the weights in ``weights_dir`` (default: the shipped ones).

        Raises:
          stack.detection.networks.WeightsError: missing weights, or weights made for another hand,
            input geometry or orientation set.
        """
        folder = Path(weights_dir) if weights_dir is not None else DEFAULT_WEIGHTS
        hand = hand or default_hand()
        rot_net = gc_net = None
        if mode in ("qd", "qd-rot"):
            rot_net, _ = load_network(folder / "rot.pt", "rot", hand=hand, input_config=RotInput(),
                                      orientation_sha256=orientation_checksum(orientation_set()))
        if mode in ("qd", "qd-gc"):
            gc_net, _ = load_network(folder / "gc.pt", "gc", hand=hand, input_config=GCInput())
        return cls(hand, rot_net, gc_net, mode=mode, params=params, seed=seed)

    # ------------------------------------------------------------------------------------

    def detect(self, observation: Observation, rng: np.random.Generator | None = None) -> Grasps:
        return self.detect_cloud(observation.points_C, X_WC=observation.X_WC, table_z=observation.table_z,
                                 rng=rng)

    def _empty(self, reason: str, timing: dict) -> Grasps:
        self.last_reason = reason
        self.last_timing = {**timing, "total": sum(timing.values())}
        g = Grasps.empty("C")
        g.info.update(sample_index=np.zeros(0, np.int64), orientation_index=np.zeros(0, np.int64),
                      rot_score=np.zeros(0))
        return g

    def detect_cloud(self, points_C, *, X_WC=None, table_z: float | None = None,
                     sample_indices=None, rng: np.random.Generator | None = None) -> Grasps:
        """Grasps in C, best first.

        Args:
          points_C: (M, 3) cloud in the camera frame, metres (NaN rows are dropped).
          X_WC, table_z: camera pose and table height, to sample only above the table.
          sample_indices: rows of ``points_C`` to use as the sampled points (instead of a draw).
          rng: generator of the draws (default: a fresh ``default_rng(seed)``).
        Returns:
          Grasps (frame "C") with ``info``: ``sample_index`` (row in ``points_C``),
          ``orientation_index`` (into :func:`stack.detection.hypotheses.orientation_set`), ``rot_score``
          (NaN for qd-gc), ``center_shift`` (with ``center``: the move along y_G), ``moved_G`` (how
          far each hand left the pose it was scored at, in its own axes) and, with
          ``contact_weight``, ``gc_score`` (GC's own) and ``aligned_fraction``; with ``pad_weight``,
          ``pad_clearance`` (the smaller of the two clearances, m). ``last_timing`` and
          ``last_reason`` describe the call.
        """
        P = self.params
        precision = self.precision   # chosen before the clock starts (a calibration on first use)
        self.last_counts = {}
        timing: dict[str, float] = {}
        t0 = time.perf_counter()
        p, rows, reason = _network_cloud(points_C, P, downsample=sample_indices is None)
        if reason:
            return self._empty(reason, timing)
        if len(p) < MIN_POINTS:
            return self._empty(f"the cloud has {len(p)} usable points, fewer than {MIN_POINTS}", timing)
        rng = np.random.default_rng(self.seed) if rng is None else rng
        if sample_indices is not None:
            wanted = np.asarray(sample_indices, np.int64).reshape(-1)
            local_of = np.full(len(np.asarray(points_C)), -1, np.int64)
            local_of[rows] = np.arange(len(rows))
            bad = (wanted < 0) | (wanted >= len(local_of))
            local = local_of[np.where(bad, 0, wanted)]
            if bad.any() or (local < 0).any():
                raise DetectorError("qd: sample_indices must be rows of finite points within max_depth; "
                                    f"{int((bad | (local < 0)).sum())} are not")
            p_all, rows_all = p, rows
        else:
            p_all, rows_all = p, rows
            cand = np.arange(len(p_all))
            if P.min_sample_height is not None and X_WC is not None and table_z is not None:
                X = np.asarray(X_WC, float)
                height = p_all @ X[2, :3] + X[2, 3] - float(table_z)
                cand = np.flatnonzero(height >= P.min_sample_height)
                if len(cand) == 0:
                    return self._empty(f"no point lies {P.min_sample_height} m or more above the table "
                                       "(nothing to grasp in view)", timing)
            local = np.sort(rng.choice(cand, P.n_samples, replace=False)) if len(cand) > P.n_samples else cand
        build = PointGrid.build if P.fast else PointGrid.build_reference
        grid = build(p_all)
        centers = p_all[local]
        n, R = len(centers), len(self.rotations)
        p_net, grid_net = p_all, grid
        above = self._network_points(p_all, X_WC, table_z)
        if not above.all():
            p_net = p_all[above]
            grid_net = build(p_net)
        timing["prepare"] = time.perf_counter() - t0

        rot_scores = None
        if self.rot_net is not None:
            t = time.perf_counter()
            maps = (rot_height_maps if P.fast else rot_height_maps_reference)(p_net, self.rot_input)
            timing["height_maps"] = time.perf_counter() - t
            t = time.perf_counter()
            crops = (rot_crops if P.fast else rot_crops_reference)(maps, centers, self.rot_input)
            timing["crops"] = time.perf_counter() - t
            t = time.perf_counter()
            run = predict if P.fast else predict_reference
            rot_scores = run(self.rot_net, crops, bf16=precision["rot"] == "bf16").astype(float)
            timing["rot"] = time.perf_counter() - t

        # The hypotheses to push: (point, orientation) pairs.
        if self.mode == "qd":
            k = min(P.top_k, R)
            top = (np.argpartition(-rot_scores, k - 1, axis=1)[:, :k] if k < R
                   else np.tile(np.arange(R), (n, 1)))
            pi = np.repeat(np.arange(n), k)
            oi = top.reshape(-1)
            if len(pi) > P.n_classify:
                pick = np.sort(rng.choice(len(pi), P.n_classify, replace=False))
                pi, oi = pi[pick], oi[pick]
        else:
            pi = np.repeat(np.arange(n), R)
            oi = np.tile(np.arange(R), n)

        t = time.perf_counter()
        if self.mode == "qd-rot" and P.n_keep is not None:
            order = np.argsort(-rot_scores[pi, oi], kind="stable")
            poses_l, keep_l, pushed = [], [], 0
            found = 0
            chunk = 2 * P.n_keep
            while pushed < len(order) and found < P.n_keep:
                sl = order[pushed:pushed + chunk]
                ps, ok = push_pairs(None, centers[pi[sl]], self.rotations[oi[sl]], self.hand, grid=grid)
                poses_l.append(ps[ok])
                keep_l.append(sl[ok])
                found += int(ok.sum())
                pushed += len(sl)
                chunk *= 2
            sel = np.concatenate(keep_l)[:P.n_keep]
            poses = np.concatenate(poses_l)[:P.n_keep]
            pi, oi = pi[sel], oi[sel]
        else:
            poses, ok = push_pairs(None, centers[pi], self.rotations[oi], self.hand, grid=grid)
            poses, pi, oi = poses[ok], pi[ok], oi[ok]
        timing["push"] = time.perf_counter() - t
        self.last_counts = {"points": len(p_all), "samples": n, "placed": len(poses)}
        if len(poses) == 0:
            return self._empty(f"no hypothesis at the {n} sampled points could be pushed to contact", timing)

        if self.mode == "qd-rot":
            t = time.perf_counter()
            scores = rot_scores[pi, oi]
            widths = grasp_widths(None, poses, self.hand, P.width_margin, grid=grid_net)
            timing["widths"] = time.perf_counter() - t
        else:
            t = time.perf_counter()
            normals = self.gc.closing_normals(p_net, poses, grid_net)
            t_normals = time.perf_counter() - t
            scores, images = self.gc.score_poses(p_net, poses, grid=grid_net, normals=normals)
            timing.update(self.gc.last_timing)
            timing["normals"] += t_normals
            widths = images.widths(self.hand, P.width_margin)
        order = np.argsort(-scores, kind="stable")
        if P.n_keep is not None:
            order = order[:P.n_keep]
        scores = scores[order]
        contact_info = {}
        if P.contact_weight > 0.0 and self.mode != "qd-rot":
            # on the hands as GC scored them (before the centring), with GC's normals
            t = time.perf_counter()
            factor, aligned = self._contact_factor(grid_net, normals, poses[order])
            scaled = scores * factor
            rank = np.argsort(-scaled, kind="stable")
            contact_info = {"gc_score": scores[rank], "aligned_fraction": aligned[rank]}
            order, scores = order[rank], scaled[rank]
            timing["contact"] = time.perf_counter() - t
        info = {"sample_index": rows_all[local[pi[order]]].astype(np.int64),
                "orientation_index": oi[order].astype(np.int64),
                "rot_score": (rot_scores[pi[order], oi[order]] if rot_scores is not None
                              else np.full(len(order), np.nan)), **contact_info}
        poses, widths = poses[order], widths[order]
        if P.center:
            t = time.perf_counter()
            poses, widths, shift = center_grasps(grid_net, grid, poses, widths, self.hand, P.width_margin)
            info["center_shift"] = shift
            timing["center"] = time.perf_counter() - t
        self.last_reason = ""
        self.last_timing = {**timing, "total": time.perf_counter() - t0}
        if P.standoff > 0.0:
            poses = poses.copy()
            poses[:, :3, 3] -= P.standoff * poses[:, :3, 2]
        # how far each hand left the pose GC scored, in its own axes (y_G: the centring, z_G: the standoff)
        moved = np.zeros((len(poses), 3))
        moved[:, 1] = info.get("center_shift", 0.0)
        moved[:, 2] = -P.standoff
        info["moved_G"] = moved
        if P.pad_weight > 0.0 and self.mode != "qd-rot":
            t = time.perf_counter()
            factor, clearance = self._pad_factor(p_net, poses, X_WC, table_z)
            rank = np.argsort(-(scores * factor), kind="stable")
            scores = (scores * factor)[rank]
            poses, widths = poses[rank], widths[rank]
            info = {k: v[rank] for k, v in info.items()}
            info["pad_clearance"] = clearance[rank]
            timing["pad"] = time.perf_counter() - t
            self.last_timing = {**timing, "total": time.perf_counter() - t0}
        return Grasps(poses, widths, scores, "C", info)

    def _pad_factor(self, p: np.ndarray, poses_CG: np.ndarray, X_WC, table_z
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(factor, clearance) of hands ``poses_CG`` as they stand, fingers fully open, in the
        cloud ``p`` without the table's points: see ``QDParams.pad_weight``."""
        P = self.params
        if P.min_sample_height is not None and X_WC is not None and table_z is not None:
            X = np.asarray(X_WC, float)
            p = p[p @ X[2, :3] + X[2, 3] - float(table_z) >= P.min_sample_height]
        grid = (PointGrid.build if P.fast else PointGrid.build_reference)(p)
        inner, outer = pad_clearances(grid, poses_CG, self.hand, max(2.0 * P.pad_clearance, 0.005))
        clearance = np.minimum(inner, outer)
        return np.where(clearance <= P.pad_clearance, 1.0 - P.pad_weight, 1.0), clearance

    def _contact_factor(self, grid: PointGrid, normals: np.ndarray, poses_CG: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """(factor, aligned fraction) of hands ``poses_CG`` (as GC scored them) in the cloud GC
        sees (its grid and :meth:`GCScorer.closing_normals`): see ``QDParams.contact_weight``."""
        P = self.params
        frac, _ = aligned_fraction(grid, normals, poses_CG, self.hand, P.contact_angle)
        return 1.0 - P.contact_weight * (1.0 - np.minimum(1.0, frac / P.contact_fraction)), frac

    def _network_points(self, p: np.ndarray, X_WC, table_z) -> np.ndarray:
        """(M,) True for the points the networks see: all but those lower than
        ``network_min_height`` above the table, where the table is known."""
        P = self.params
        if P.network_min_height is None or X_WC is None or table_z is None:
            return np.ones(len(p), bool)
        X = np.asarray(X_WC, float)
        return p @ X[2, :3] + X[2, 3] - float(table_z) >= P.network_min_height

    def score(self, observation: Observation, grasps: Grasps) -> np.ndarray | None:
        """QD's scores of given hands: GC's, times the contact factor when ``contact_weight``
        is set, times the pad factor when ``pad_weight`` is; None for qd-rot, whose scores are
        ROT's.

        The hands are in C, in the form :meth:`detect` returns them. Each is moved forward by
        the standoff first, which :meth:`detect` takes after scoring; a hand the selection
        pushed forward since is then scored that much past where it stands. A centred hand is
        scored where it is, so its factors are measured there, not at the pose :meth:`detect`
        scored. The pad factor is measured where each hand stands. The cloud is the one GC sees
        in :meth:`detect`: finite, within ``max_depth``, downsampled, above
        ``network_min_height``."""
        if self.gc is None or self.mode == "qd-rot":
            return None
        if len(grasps) == 0:
            return np.zeros(0)
        P = self.params
        p, _, reason = _network_cloud(observation.points_C, P)
        if reason:
            raise DetectorError(f"qd: cannot score hands in this cloud: {reason}")
        p = p[self._network_points(p, observation.X_WC, observation.table_z)]
        poses = np.array(grasps.poses, float)
        poses[:, :3, 3] += P.standoff * poses[:, :3, 2]
        grid = (PointGrid.build if P.fast else PointGrid.build_reference)(p)
        normals = self.gc.closing_normals(p, poses, grid)
        scores, _ = self.gc.score_poses(p, poses, grid=grid, normals=normals)
        if P.contact_weight > 0.0:
            scores = scores * self._contact_factor(grid, normals, poses)[0]
        if P.pad_weight > 0.0:
            scores = scores * self._pad_factor(p, np.asarray(grasps.poses, float), observation.X_WC,
                                               observation.table_z)[0]
        return scores


def center_grasps(points, obstacles, poses_CG: np.ndarray, widths: np.ndarray, hand: HandGeometry,
                  margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grasps moved along their closing axes y_G onto the middle of their closing-region points
    (fingers fully open), each opening to the points' span plus ``margin`` a side, where the
    moved hand (fingers open, palm, body) is free of ``obstacles``; the others unchanged.

    Args:
      points: the closing regions' points (a cloud or :class:`PointGrid`, frame C).
      obstacles: what the moved hand must not touch (the whole cloud, table included).
      poses_CG, widths: (N, 4, 4) grasps and their (N,) openings.
    Returns:
      ``(poses, widths, shift)``: the grasps, their openings and the (N,) move along y_G (m; 0
      where unchanged).
    """
    shift, span, _ = centring(points, poses_CG, hand, margin)
    moved = poses_CG.copy()
    moved[:, :3, 3] += shift[:, None] * moved[:, :3, 1]
    todo = np.flatnonzero(shift != 0.0)
    if len(todo):
        hit = hand_collides(obstacles, moved[todo], hand)
        shift[todo[hit]] = 0.0
        moved[todo[hit]] = poses_CG[todo[hit]]
    return moved, np.where(shift != 0.0, span, widths), shift


def make_qd_detector(name: str, *, hand: HandGeometry | None = None, weights_dir=None,
                     params: QDParams | None = None, seed: int = 0) -> GraspDetector:
    """``qd``, ``qd-rot``, ``qd-gc`` (:class:`QDDetector`) or ``gpd`` (GPD candidates scored by
    the shipped GC) with the weights in ``weights_dir`` (default the shipped ones)."""
    hand = hand or default_hand()
    if name in MODES:
        return QDDetector.load(weights_dir, hand=hand, mode=name, params=params, seed=seed)
    P = params or QDParams()
    if name == "gpd":
        return GPDDetector(hand, scorer=load_gc_scorer(weights_dir, hand, P), max_grasps=P.n_keep,
                           n_samples=P.n_samples, seed=seed, scorer_min_height=P.network_min_height)
    if name in PEERS:
        return make_peer_detector(name, hand=hand, weights_dir=weights_dir, params=P, seed=seed)
    raise DetectorError(f"unknown QD detector {name!r}; available: {', '.join(MODES + ('gpd',) + PEERS)}")


def load_gc_scorer(weights_dir, hand: HandGeometry, params: QDParams) -> GCScorer:
    """GC of the weights in ``weights_dir`` (None: the shipped ones) as a scorer of any grasps."""
    folder = Path(weights_dir) if weights_dir is not None else DEFAULT_WEIGHTS
    gc_net, _ = load_network(folder / "gc.pt", "gc", hand=hand, input_config=GCInput())
    return GCScorer(gc_net, hand, bf16=params.bf16, fast=params.fast)


def require_peer(name: str) -> None:
    """Raises :class:`stack.detection.gpg.PeerUnavailable` now if ``name`` is a peer whose packages
    do not load (a command checks before its first round); nothing for any other name."""
    if name in ("gpg", "gpg-gc"):
        from stack.detection.gpg import load_gpg  # the peers' modules load on demand (optional)
        load_gpg()
    elif name == "contact-graspnet":
        from stack.detection.contact_graspnet import require_cgn  # on demand (optional packages)
        require_cgn()


def make_peer_detector(name: str, *, hand: HandGeometry, weights_dir=None, params: QDParams | None = None,
                       seed: int = 0) -> GraspDetector:
    """``contact-graspnet``, ``gpg`` or ``gpg-gc`` (GPG's candidates scored by GC of the weights in
    ``weights_dir``), keeping ``params.n_keep`` grasps and, for GPG, drawing ``params.n_samples``
    samples at least ``params.min_sample_height`` above the table, as the ``gpd`` baseline does.
    A peer that is not installed raises :class:`stack.detection.gpg.PeerUnavailable`."""
    P = params or QDParams()
    require_peer(name)   # before the GC weights: say first that a peer is missing
    if name == "contact-graspnet":
        from stack.detection.contact_graspnet import ContactGraspNetDetector  # the peers' modules load
        return ContactGraspNetDetector(hand, max_grasps=P.n_keep, seed=seed)
    if name in ("gpg", "gpg-gc"):
        from stack.detection.gpg import GPGDetector  # on demand (optional packages)
        scorer = load_gc_scorer(weights_dir, hand, P) if name == "gpg-gc" else None
        return GPGDetector(hand, scorer=scorer, n_samples=P.n_samples, max_grasps=P.n_keep, seed=seed,
                           min_sample_height=P.min_sample_height,
                           scorer_min_height=P.network_min_height if scorer is not None else None)
    raise DetectorError(f"unknown peer detector {name!r}; available: {', '.join(PEERS)}")


__all__ = ["DEFAULT_WEIGHTS", "MODES", "GCScorer", "QDDetector", "QDParams", "load_gc_scorer",
           "make_peer_detector", "make_qd_detector", "require_peer"]
