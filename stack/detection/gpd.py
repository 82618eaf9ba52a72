"""GPD-style geometric grasp candidates (the baseline of the paper's comparison).

The candidate generator of ten Pas, Gualtieri, Saenko and Platt, "Grasp Pose Detection in
Point Clouds" (IJRR 2017), as released in ``atenpas/gpd`` (``candidate/`` : FrameEstimator,
LocalFrame, HandSet, FingerHand), re-built in numpy/numba on this project's hand boxes
(:mod:`stack.geometry.hand`, :mod:`stack.geometry.hand_collision`). A learned classifier (GC, a later issue)
scores the candidates; until then they all get the same score.

Everything is in the camera frame C (z forward, x right, y down; the camera at the origin),
metres and radians.

The steps, exactly:

1. **Surface normals** (GPD: PCL ``NormalEstimationOMP`` with a radius, flipped towards the
   view point). For each cloud point that step 2 needs, the covariance of the points within
   ``normal_radius``; its smallest-eigenvalue eigenvector, oriented so that
   ``n . (viewpoint - p) > 0``. Points with fewer than 3 neighbours get no normal.
2. **Local reference frames** (GPD: ``LocalFrame::findAverageNormalAxis``). For each sample
   point s, the normals of the points within ``frame_radius`` (GPD's ``nn_radius``, 1 cm);
   with ``N = sum n n^T``: the frame normal is N's largest-eigenvalue eigenvector (flipped to
   agree with the neighbours' mean normal, hence towards the camera); the *curvature axis* is
   N's smallest-eigenvalue eigenvector, the direction along which the normals do not turn:
   the minor principal curvature direction, a cylinder's axis; the binormal is
   ``curvature_axis x normal``. (The normal-covariance form is GPD's; a point-covariance
   largest eigenvector, the other common choice, is ill-conditioned on patches smaller than
   a cylinder's radius.) On a plane the curvature axis is any tangent direction.
3. **Hand search** (GPD: ``HandSet::evalHands`` with ``hand_axes = [2]``, ``deepen_hand``;
   ``FingerHand``). For each sample and each of ``n_orientations`` angles
   ``theta = linspace(-pi/2, pi/2, n_orientations + 1)[:-1]`` (GPD's default set) the hand
   is rotated about the curvature axis:
   approach ``z_G = -n cos(theta) + b sin(theta)``, closing axis
   ``y_G = n sin(theta) + b cos(theta)``, ``x_G = y_G x z_G =`` the curvature axis (so the
   hand's height lies along it and the fingers close across it). Along the approach, the
   hand's *bite* is how far its fingertips reach past the sample point. Then:

   a. at ``bite = init_bite`` (GPD's 1 cm), ``n_placements`` lateral finger placements: the
      closing-region centre at ``y = offset_j`` from the sample,
      ``offset_j = -a + (j + 1/2) 2a / n_placements`` (``a = max_aperture / 2``), so the sample
      sits at evenly spaced positions between the open pads; a placement is free when no cloud
      point lies in either finger box or in the palm box (the boxes of :mod:`stack.geometry.hand`,
      fingers fully open);
   b. of the free placements, GPD's choice: the middle one, index ``free[ceil(k/2) - 1]``
      (``keep_all_placements=True`` keeps every free placement instead);
   c. the hand is pushed forward along the approach in ``deepen_step`` (5 mm) steps up to
      ``max_bite`` (default: the finger depth, the sample reaching the palm) and stops at the
      last pose whose fingers and palm are still collision-free (GPD's ``deepenHand``): it
      goes as far onto the object as it can, never touching the cloud; a hand that touches
      nothing ends at the deepest step. This is the shared lattice push of
      :mod:`stack.geometry.push` (no back-off, ``no_contact="farthest"``, the search's boxes,
      all grown by 1e-9 m), run by the search kernel with the push's own point-by-point
      building blocks on the points it already gathered for the sample: the same offsets as
      :func:`stack.geometry.push.push_offsets` (paired) gives;
   d. kept if the closing region at that pose holds at least ``min_points`` points.

   The opening width is the symmetric opening that clears the closing-region points about
   G, ``2 max |y_G| + 2 width_margin``, capped at ``max_aperture`` (the 2F-85 closes
   symmetrically about G; the same convention as :mod:`stack.detection.oracle`). GPD's width, the
   points' extent ``max y - min y``, is kept as ``info["points_extent"]``.

Where this departs from GPD, and why:

- GPD rejects an orientation outright when any neighbourhood point in the hand-height slab
  lies behind the finger base, at any lateral distance (a crude stand-in for the hand's back);
  here the palm box of the hand model is tested instead, so that a candidate is exactly
  "fingers and palm free" for :func:`stack.geometry.hand_collision.hand_collides`
  (``palm_clearance`` lengthens the palm box backwards, towards GPD's stricter rule).
- GPD's placements run over ``[-a, a + finger_width]`` with both ends on a pad face (and so
  always in collision with the sample itself); here they are evenly spaced strictly inside.
- GPD needs >= 1 point in the closing region; here ``min_points`` (default 5), since a
  handful of points is too few for the GC image.
- Normals only for the points whose normals the frames use (GPD: the whole cloud); no voxel
  filter or workspace crop of the cloud (do it before, e.g. :func:`stack.geometry.cloud.voxel_downsample`).
- All boxes are inflated by 1e-9 m in the search, so that a point on a box face in
  floating-point round-off counts as a collision.

Input: an (M, 3) array; anything else raises :class:`stack.detection.interface.DetectorError`. Rows with
NaN or inf are dropped; a cloud with no usable point (empty, all NaN, fewer than 3 finite
points) or no sample with a frame gives an empty batch.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numba import njit, prange

from stack.detection.interface import DetectorError, GraspDetector, Observation
from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import PointGrid
from stack.geometry.normals import _cube_cells, _grid_args, _moments_kernel, estimate_normals
from stack.geometry.push import (
    add_collision_offsets,
    point_in_swept_box,
    push_boxes,
    resolve_offset,
    swept_box,
)

# Boxes grow by this much in the search (see the module docstring).
_EPS = 1e-9
# The fewest finite points for which a cloud is worth searching (a covariance needs 3).
_MIN_CLOUD_POINTS = 3
# Score of every candidate before a classifier scores them.
UNIFORM_SCORE = 0.5


# --------------------------------------------------------------------------------------------
# Neighbourhood kernels on a PointGrid (points in grid order).


@njit(cache=True)
def _mark_neighbours(pts, origin, cs, dims, cell_start, queries, radius):
    """(M,) bool over the grid points: within ``radius`` of some query."""
    ny, nz = dims[1], dims[2]
    mask = np.zeros(pts.shape[0], np.bool_)
    r2 = radius * radius
    for i in range(queries.shape[0]):
        q = queries[i]
        rg = _cube_cells(q, radius, origin, cs, dims)
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - q[0]
                    dy = pts[k, 1] - q[1]
                    dz = pts[k, 2] - q[2]
                    if dx * dx + dy * dy + dz * dz <= r2:
                        mask[k] = True
    return mask


# --------------------------------------------------------------------------------------------
# Normals and local reference frames.


def _as_cloud(points) -> np.ndarray:
    """(M, 3) float64 from an array-like; DetectorError for any other shape."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise DetectorError(f"gpd: a cloud must be an (M, 3) array of numbers: {e}") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise DetectorError(f"gpd: a cloud must be an (M, 3) array, got shape {p.shape}")
    return p


@dataclasses.dataclass(frozen=True)
class LocalFrames:
    """GPD's local reference frames at sample points, in C.

    Attributes:
      sample_indices: (S,) index of each sample in the cloud the frames were computed on.
      samples: (S, 3) the sample points, metres.
      normals: (S, 3) unit surface normals, towards the camera.
      binormals: (S, 3) ``curvature_axes x normals``.
      curvature_axes: (S, 3) minor principal curvature directions (a cylinder's axis).
    """

    sample_indices: np.ndarray
    samples: np.ndarray
    normals: np.ndarray
    binormals: np.ndarray
    curvature_axes: np.ndarray

    def __len__(self) -> int:
        return len(self.samples)

    @property
    def rotations(self) -> np.ndarray:
        """(S, 3, 3) right-handed frames, columns [normal, binormal, curvature_axis]."""
        return np.stack([self.normals, self.binormals, self.curvature_axes], axis=2)


def estimate_local_frames(points_C, sample_indices, *, normal_radius: float = 0.015,
                          frame_radius: float = 0.01, viewpoint_C=(0.0, 0.0, 0.0),
                          grid: PointGrid | None = None) -> LocalFrames:
    """Normal, binormal and curvature axis at each sample, GPD's way (module docstring, 1-2).

    Args:
      points_C: (M, 3) finite points in C, metres.
      sample_indices: (S,) indices of the sample points in ``points_C``.
      normal_radius: radius of the point-covariance normal estimate, metres.
      frame_radius: radius of the neighbourhood whose normals make a sample's frame, metres.
      viewpoint_C: the camera position in C.
      grid: a PointGrid of ``points_C`` (built when None).
    Returns:
      LocalFrames for the samples that have one (a sample with no neighbour normal has none,
      and is left out; ``sample_indices`` says which remain).
    """
    p = np.asarray(points_C, float).reshape(-1, 3)
    idx = np.asarray(sample_indices, np.int64).reshape(-1)
    grid = PointGrid.build(p) if grid is None else grid
    samples = np.ascontiguousarray(p[idx])
    empty = LocalFrames(idx[:0], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    if len(idx) == 0 or len(grid) == 0:
        return empty
    # Normals only where the frames will read them: the points within frame_radius of a sample.
    needed = _mark_neighbours(*_grid_args(grid), samples, float(frame_radius))
    normals_grid = np.zeros((len(grid), 3))
    normals_grid[needed], _ = estimate_normals(grid, normal_radius, query_points=grid.points[needed],
                                               viewpoint_C=viewpoint_C)
    count, s1, s2 = _moments_kernel(*_grid_args(grid), samples, float(frame_radius),
                                    np.ascontiguousarray(normals_grid), True)
    has_normals = np.linalg.norm(s1, axis=1) > 1e-12
    ok = (count > 0) & has_normals
    _, vecs = np.linalg.eigh(s2[ok])
    normals = vecs[:, :, 2]
    flip = np.einsum("ij,ij->i", normals, s1[ok]) < 0
    normals = np.where(flip[:, None], -normals, normals)
    curvature = vecs[:, :, 0]
    binormals = np.cross(curvature, normals)
    return LocalFrames(idx[ok], samples[ok], normals, binormals, curvature)


# --------------------------------------------------------------------------------------------
# Hand search.


@njit(cache=True)
def _placement_collides(x, y, n_pts, bite, yc, a, fw, fd, pd, od2, eps):
    """Whether any of the first n_pts points (hand-frame approach x, lateral y; already inside
    the hand-height slab) lies in a finger box or the palm box of the hand whose fingertips
    are at x = bite and whose closing-region centre is at y = yc."""
    f_lo = bite - fd - eps
    f_hi = bite + eps
    p_lo = bite - fd - pd - eps
    p_hi = bite - fd + eps
    a_lo = a - eps
    a_hi = a + fw + eps
    o_hi = od2 + eps
    for k in range(n_pts):
        xk = x[k]
        if xk > f_hi or xk < p_lo:
            continue
        ady = abs(y[k] - yc)
        if xk >= f_lo and ady >= a_lo and ady <= a_hi:
            return True
        if xk <= p_hi and ady <= o_hi:
            return True
    return False


@njit(cache=True)
def _slab_points(pts, origin, cs, dims, cell_start, q, frame, slab, reach2, r3):
    """The cloud points near sample q that a hand rotated about its curvature axis can meet:
    those in the hand-height slab ``|w| <= slab`` and within ``sqrt(reach2)`` of q in the
    cutting plane, as (u, v, w), their coordinates along the frame's normal, binormal and
    curvature axis (the first k_n entries of each array)."""
    ny, nz = dims[1], dims[2]
    rg = _cube_cells(q, r3, origin, cs, dims)
    # Pass 1: count the points of the cells; pass 2: keep those in the slab and within reach.
    total = 0
    for ix in range(rg[0], rg[1] + 1):
        for iy in range(rg[2], rg[3] + 1):
            base = (ix * ny + iy) * nz
            total += cell_start[base + rg[5] + 1] - cell_start[base + rg[4]]
    u = np.empty(total)
    v = np.empty(total)
    w = np.empty(total)
    k_n = 0
    for ix in range(rg[0], rg[1] + 1):
        for iy in range(rg[2], rg[3] + 1):
            base = (ix * ny + iy) * nz
            for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                dx = pts[k, 0] - q[0]
                dy = pts[k, 1] - q[1]
                dz = pts[k, 2] - q[2]
                wk = frame[0, 2] * dx + frame[1, 2] * dy + frame[2, 2] * dz
                if abs(wk) > slab:
                    continue
                uk = frame[0, 0] * dx + frame[1, 0] * dy + frame[2, 0] * dz
                vk = frame[0, 1] * dx + frame[1, 1] * dy + frame[2, 1] * dz
                if uk * uk + vk * vk > reach2:
                    continue
                u[k_n] = uk
                v[k_n] = vk
                w[k_n] = wk
                k_n += 1
    return u, v, w, k_n


@njit(cache=True, parallel=True)
def _hand_search_kernel(pts, origin, cs, dims, cell_start, samples, frames, angles, offsets,
                        hh, a, fw, fd, pd, od2, init_bite, reach, all_placements, eps,
                        boxes, step, n_steps):
    """GPD's hand search (module docstring, steps 3a-d) for every sample and orientation.

    The points are gathered once per sample (:func:`_slab_points`) and rotated once per
    orientation; the free placements at ``init_bite`` (3a-b), the push of each chosen one
    (3c) and its closing region (3d) all read them. The push is the shared rule of
    :mod:`stack.geometry.push` (its point-by-point building blocks, on the points' coordinates
    in G of the hand at init_bite: ``x_G = w``, ``|y_G| = |y - yc|``, ``z_G = x - (init_bite -
    fd / 2)``), with no back-off, at most ``n_steps`` steps of ``step``, the farthest step
    when nothing is touched, and the boxes ``boxes`` (:func:`stack.geometry.push.push_boxes`
    of the search's hand, grown by eps). ``reach`` (:meth:`GPDCandidateGenerator._search`)
    covers the box the hand sweeps at every orientation and placement, so every cloud point
    that counts for the push is among the gathered ones.

    Returns, per (sample, orientation, slot) (slot 0 only, GPD's middle free placement,
    unless all_placements: every free one): the placement index (-1: none), the bite, the
    count of the cloud points in the closing region at the pushed pose (shrunk by eps, so each
    point counted is surely in it) and their min/max lateral coordinate relative to the
    closing-region centre (0 when none).
    """
    n_s = samples.shape[0]
    n_o = angles.shape[0]
    n_p = offsets.shape[0]
    n_slot = n_p if all_placements else 1
    place = np.full((n_s, n_o, n_slot), -1, np.int64)
    bites = np.zeros((n_s, n_o, n_slot))
    counts = np.zeros((n_s, n_o, n_slot), np.int64)
    y_lo = np.zeros((n_s, n_o, n_slot))
    y_hi = np.zeros((n_s, n_o, n_slot))
    slab = hh + eps
    reach2 = reach * reach
    r3 = math.sqrt(reach2 + slab * slab)
    # The push's boxes (the closing region is 3d's own, shrunk by eps).
    a_in, a_out, hh_g, tip, base, front, pd_g, od2_g, _, _, _ = boxes
    y_max, z_lo, z_hi = swept_box(a_out, tip, front, pd_g, od2_g, step, 0, n_steps)
    inv_step = 1.0 / step
    z0 = init_bite - 0.5 * fd   # G's origin at init_bite, along the approach from the sample
    for s in prange(n_s):
        u, v, w, k_n = _slab_points(pts, origin, cs, dims, cell_start, samples[s], frames[s],
                                    slab, reach2, r3)
        x = np.empty(k_n)
        y = np.empty(k_n)
        free = np.zeros(n_p, np.bool_)
        coll = np.zeros(n_steps + 2, np.int32)
        for o in range(n_o):
            ct = math.cos(angles[o])
            st = math.sin(angles[o])
            for k in range(k_n):
                x[k] = -u[k] * ct + v[k] * st
                y[k] = u[k] * st + v[k] * ct
            n_free = 0
            for j in range(n_p):
                free[j] = not _placement_collides(x, y, k_n, init_bite, offsets[j], a, fw, fd, pd,
                                                  od2, eps)
                if free[j]:
                    n_free += 1
            if n_free == 0:
                continue
            # GPD: the middle free placement, free[ceil(n_free / 2) - 1].
            middle = (n_free + 1) // 2 - 1
            i_free = -1
            slot = 0
            for j in range(n_p):
                if not free[j]:
                    continue
                i_free += 1
                if not all_placements and i_free != middle:
                    continue
                yc = offsets[j]
                # 3c: the push (GPD's deepenHand) from the pose at init_bite.
                coll[:] = 0
                for k in range(k_n):
                    zg = x[k] - z0
                    yg = abs(y[k] - yc)
                    if point_in_swept_box(w[k], yg, zg, hh_g, y_max, z_lo, z_hi):
                        add_collision_offsets(coll, yg, zg, a_in, a_out, tip, base, front, pd_g,
                                              od2_g, inv_step, 0, n_steps)
                # NO_FREE_OFFSET would mean a collision at init_bite where the free test saw
                # none: only a point on a box face within round-off of both tests can do that;
                # such a hand keeps its init_bite (offset 0), as when its first step collides.
                kstar, _ = resolve_offset(coll, 0, n_steps, True)
                bite = init_bite + kstar * step
                # 3d: the closing region at the pushed pose.
                c = 0
                lo = 1e300
                hi = -1e300
                zc_lo = bite - fd + eps
                zc_hi = bite - eps
                for k in range(k_n):
                    if x[k] < zc_lo or x[k] > zc_hi or abs(w[k]) > hh - eps:
                        continue
                    yg = y[k] - yc
                    if abs(yg) > a - eps:
                        continue
                    c += 1
                    if yg < lo:
                        lo = yg
                    if yg > hi:
                        hi = yg
                place[s, o, slot] = j
                bites[s, o, slot] = bite
                counts[s, o, slot] = c
                y_lo[s, o, slot] = lo if c > 0 else 0.0
                y_hi[s, o, slot] = hi if c > 0 else 0.0
                slot += 1
    return place, bites, counts, y_lo, y_hi


def orientation_angles(n_orientations: int) -> np.ndarray:
    """GPD's hand rotations about the curvature axis: ``linspace(-pi/2, pi/2, n + 1)[:-1]``."""
    return np.linspace(-0.5 * np.pi, 0.5 * np.pi, int(n_orientations) + 1)[:-1]


def placement_offsets(hand: HandGeometry, n_placements: int) -> np.ndarray:
    """(P,) lateral offsets (m) of the closing-region centre from the sample point, evenly
    spaced strictly between the open pads: ``-a + (j + 1/2) 2a / P``, ``a = max_aperture/2``."""
    a = 0.5 * hand.max_aperture
    return -a + (np.arange(int(n_placements)) + 0.5) * (2.0 * a / int(n_placements))


class GPDCandidateGenerator:
    """GPD's geometric grasp candidates in a single-view cloud (see the module docstring).

    Args:
      hand: the hand geometry (:func:`stack.geometry.hand.default_hand`).
      n_samples: sample points drawn uniformly at random, without replacement, from the
        finite points (all of them when there are fewer).
      n_orientations: hand rotations about each sample's curvature axis (GPD: 8).
      n_placements: lateral finger placements per orientation (GPD: 10).
      normal_radius: radius of the per-point normal estimate, metres.
      frame_radius: radius of the neighbourhood whose normals make a sample's frame (GPD's
        ``nn_radius``: 0.01 m).
      init_bite: how far past the sample the fingertips reach before the push (GPD: 0.01 m).
      deepen_step: step of the push along the approach (GPD: 0.005 m; at most the palm depth).
      max_bite: the deepest bite (default: the finger depth, GPD's ``hand_depth``).
      min_points: the fewest cloud points in the closing region of a kept candidate.
      width_margin: clearance per side added to the needed opening, metres.
      palm_clearance: extra length (m) of the palm box behind the palm during the search
        (0: the hand model's palm; larger is closer to GPD's stricter back-of-hand test).
      keep_all_placements: keep every free placement of an orientation, each pushed forward
        on its own (default: GPD's one, the middle free placement).
      viewpoint_C: the camera position in C (normals face it).
      seed: seed of the sample draw; every ``generate`` call without an ``rng`` draws from a
        fresh ``np.random.default_rng(seed)``, so the same cloud gives the same candidates.
    """

    def __init__(self, hand: HandGeometry, *, n_samples: int = 500, n_orientations: int = 8,
                 n_placements: int = 10, normal_radius: float = 0.015, frame_radius: float = 0.01,
                 init_bite: float = 0.01, deepen_step: float = 0.005, max_bite: float | None = None,
                 min_points: int = 5, width_margin: float = 0.005, palm_clearance: float = 0.0,
                 keep_all_placements: bool = False, viewpoint_C=(0.0, 0.0, 0.0), seed: int = 0):
        if n_samples < 1 or n_orientations < 1 or n_placements < 1:
            raise ValueError("gpd: n_samples, n_orientations and n_placements must be >= 1")
        if not (normal_radius > 0 and frame_radius > 0 and deepen_step > 0):
            raise ValueError("gpd: normal_radius, frame_radius and deepen_step must be > 0")
        if palm_clearance < 0 or width_margin < 0 or min_points < 0:
            raise ValueError("gpd: palm_clearance, width_margin and min_points must be >= 0")
        if deepen_step > hand.palm_depth + palm_clearance:
            # The push's own rule (stack.geometry.push.push_offsets): a coarser step could
            # jump through the palm.
            raise ValueError(f"gpd: deepen_step {deepen_step} m is coarser than the palm depth "
                             f"{hand.palm_depth + palm_clearance} m")
        self.hand = hand
        self.n_samples = int(n_samples)
        self.n_orientations = int(n_orientations)
        self.n_placements = int(n_placements)
        self.normal_radius = float(normal_radius)
        self.frame_radius = float(frame_radius)
        self.init_bite = float(init_bite)
        self.deepen_step = float(deepen_step)
        self.max_bite = float(hand.finger_depth if max_bite is None else max_bite)
        if self.max_bite < self.init_bite:
            raise ValueError(f"gpd: max_bite {self.max_bite} < init_bite {self.init_bite}")
        self.min_points = int(min_points)
        self.width_margin = float(width_margin)
        self.palm_clearance = float(palm_clearance)
        self.keep_all_placements = bool(keep_all_placements)
        self.viewpoint_C = np.asarray(viewpoint_C, float).reshape(3)
        self.seed = int(seed)
        self.angles = orientation_angles(self.n_orientations)
        self.offsets = placement_offsets(hand, self.n_placements)

    def generate(self, points_C, *, sample_mask=None, rng: np.random.Generator | None = None) -> Grasps:
        """Candidates in C, in sample order (then orientation), all scored UNIFORM_SCORE.

        Args:
          points_C: (M, 3) cloud in C, metres; NaN/inf rows are dropped.
          sample_mask: (M,) bool, which points may be samples (all when None); every finite
            point still counts for collisions and closing regions.
          rng: the sample draw's generator (default: a fresh one from ``seed``).
        Returns:
          Grasps in frame "C" with info arrays: ``sample_index`` (row of the sample in
          ``points_C``), ``orientation_index``, ``angle`` (rad), ``placement_index``,
          ``bite`` (m), ``n_closing_points``, ``points_extent`` (GPD's width, m) and
          ``sample_normal_C`` ((N, 3), the frame normal at the sample).
        Raises:
          DetectorError: ``points_C`` (or ``sample_mask``) has the wrong shape.
        """
        p_all = _as_cloud(points_C)
        finite = np.isfinite(p_all).all(axis=1)
        rows = np.flatnonzero(finite)
        p = np.ascontiguousarray(p_all[finite])
        if sample_mask is not None:
            sample_mask = np.asarray(sample_mask, dtype=bool).reshape(-1)
            if len(sample_mask) != len(p_all):
                raise DetectorError(f"gpd: sample_mask has {len(sample_mask)} entries for "
                                    f"{len(p_all)} points")
            candidates = np.flatnonzero(sample_mask[finite])
        else:
            candidates = np.arange(len(p))
        if len(p) < _MIN_CLOUD_POINTS or len(candidates) == 0:
            return self._empty()
        rng = np.random.default_rng(self.seed) if rng is None else rng
        if len(candidates) > self.n_samples:
            chosen = np.sort(rng.choice(candidates, size=self.n_samples, replace=False))
        else:
            chosen = candidates
        grid = PointGrid.build(p)
        frames = estimate_local_frames(p, chosen, normal_radius=self.normal_radius,
                                       frame_radius=self.frame_radius, viewpoint_C=self.viewpoint_C,
                                       grid=grid)
        if len(frames) == 0:
            return self._empty()
        return self._search(grid, frames, rows)

    def _empty(self) -> Grasps:
        g = Grasps.empty("C")
        g.info.update(sample_index=np.zeros(0, np.int64), orientation_index=np.zeros(0, np.int64),
                      angle=np.zeros(0), placement_index=np.zeros(0, np.int64), bite=np.zeros(0),
                      n_closing_points=np.zeros(0, np.int64), points_extent=np.zeros(0),
                      sample_normal_C=np.zeros((0, 3)))
        return g

    def _search(self, grid: PointGrid, frames: LocalFrames, rows: np.ndarray) -> Grasps:
        hand = self.hand
        a = 0.5 * hand.max_aperture
        od2 = 0.5 * hand.outer_diameter
        pd = hand.palm_depth + self.palm_clearance
        n_steps = int(math.floor((self.max_bite - self.init_bite) / self.deepen_step + 1e-9))
        x_far = max(self.init_bite + n_steps * self.deepen_step,
                    hand.finger_depth + pd - self.init_bite)
        reach = math.hypot(x_far, np.abs(self.offsets).max() + od2) + 1e-6
        R = np.ascontiguousarray(frames.rotations)
        samples = np.ascontiguousarray(frames.samples)
        # 3a-d: the free placements at init_bite, each pushed forward by the shared push
        # rule, and their closing regions.
        place, bites, counts, y_lo, y_hi = _hand_search_kernel(
            *_grid_args(grid), samples, R, self.angles, self.offsets, 0.5 * hand.hand_height, a,
            hand.finger_width, hand.finger_depth, pd, od2, self.init_bite, reach,
            self.keep_all_placements, _EPS,
            push_boxes(dataclasses.replace(hand, palm_depth=pd), _EPS), self.deepen_step, n_steps)
        s, o, k = np.nonzero(place >= 0)
        if len(s) == 0:
            return self._empty()
        j = place[s, o, k]
        bite, counts, y_lo, y_hi = bites[s, o, k], counts[s, o, k], y_lo[s, o, k], y_hi[s, o, k]
        keep = counts >= self.min_points
        if not keep.any():
            return self._empty()
        s, o, j, bite, counts, lo, hi = (v[keep] for v in (s, o, j, bite, counts, y_lo, y_hi))
        approach, closing = self._hand_axes(frames, s, o)
        n, c = frames.normals[s], frames.curvature_axes[s]
        theta = self.angles[o]
        poses = np.tile(np.eye(4), (len(s), 1, 1))
        poses[:, :3, 0] = c
        poses[:, :3, 1] = closing
        poses[:, :3, 2] = approach
        poses[:, :3, 3] = (frames.samples[s] + (bite - 0.5 * hand.finger_depth)[:, None] * approach
                           + self.offsets[j][:, None] * closing)
        widths = np.minimum(2.0 * np.maximum(np.abs(lo), np.abs(hi)) + 2.0 * self.width_margin,
                            hand.max_aperture)
        widths = np.maximum(widths, hand.min_aperture)
        info = dict(sample_index=rows[frames.sample_indices[s]], orientation_index=o.astype(np.int64),
                    angle=theta, placement_index=j.astype(np.int64), bite=bite,
                    n_closing_points=counts, points_extent=hi - lo,
                    sample_normal_C=n)
        return Grasps(poses, widths, np.full(len(s), UNIFORM_SCORE), "C", info)

    def _hand_axes(self, frames: LocalFrames, s: np.ndarray, o: np.ndarray):
        """(approach, closing), (N, 3) each, of the hands of samples s at orientations o."""
        theta = self.angles[o]
        n, b = frames.normals[s], frames.binormals[s]
        ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
        return -n * ct + b * st, n * st + b * ct


#: scorer(points_C, candidates) -> (N,) scores, higher is better (the GC network, later).
Scorer = Callable[[np.ndarray, Grasps], np.ndarray]


class GPDDetector(GraspDetector):
    """The GPD baseline behind the detector interface: geometric candidates, then a scorer.

    ``detect`` returns the candidates of :class:`GPDCandidateGenerator` in C, best first.
    Samples are drawn only from points at least ``min_sample_height`` above the table plane
    (GPD's ``sample_above_plane``; all finite points still count for collisions), using the
    observation's ``X_WC`` and ``table_z``; None samples everywhere.

    Args:
      hand: the hand geometry.
      scorer: ``scorer(points_C, candidates) -> (N,) scores`` (the GC network, a later issue),
        called with the finite points of the cloud in C; None: every candidate scores
        UNIFORM_SCORE (0.5) and the order is the generator's.
      max_grasps: keep at most this many, best first (None: all).
      min_sample_height: see above, metres.
      scorer_min_height: with the table known, the scorer sees only the points at least this
        high above it (the candidates are still made against the whole cloud); None: all.
      generator: a ready GPDCandidateGenerator; else one is built from ``generator_kwargs``
        (the keyword arguments of GPDCandidateGenerator, ``seed`` included).
    """

    name = "gpd"

    def __init__(self, hand: HandGeometry, *, scorer: Scorer | None = None,
                 max_grasps: int | None = None, min_sample_height: float | None = 0.01,
                 scorer_min_height: float | None = None,
                 generator: GPDCandidateGenerator | None = None, **generator_kwargs):
        if generator is not None and generator_kwargs:
            raise ValueError("gpd: pass either a generator or its keyword arguments, not both")
        self.generator = generator or GPDCandidateGenerator(hand, **generator_kwargs)
        self.scorer = scorer
        self.max_grasps = max_grasps
        self.min_sample_height = min_sample_height
        self.scorer_min_height = scorer_min_height

    def detect(self, observation: Observation, rng: np.random.Generator | None = None) -> Grasps:
        points_C = _as_cloud(observation.points_C)
        mask = None
        if self.min_sample_height is not None and observation.X_WC is not None:
            X_WC = np.asarray(observation.X_WC, float)
            with np.errstate(invalid="ignore"):
                height = points_C @ X_WC[2, :3] + X_WC[2, 3] - observation.table_z
                mask = height >= self.min_sample_height
        grasps = self.generator.generate(points_C, sample_mask=mask, rng=rng)
        if len(grasps) and self.scorer is not None:
            grasps = Grasps(grasps.poses, grasps.widths, self._score(points_C, observation, grasps), "C",
                            grasps.info)
        grasps = grasps.sorted_by_score()
        if self.max_grasps is not None:
            grasps = grasps.subset(np.arange(min(int(self.max_grasps), len(grasps))))
        return grasps

    @property
    def precision(self) -> dict[str, str]:
        """``{"gc": ...}``: the GC scorer's arithmetic (empty for a scorer without one)."""
        p = getattr(self.scorer, "precision", None)
        return {"gc": p} if isinstance(p, str) else {}

    def score(self, observation: Observation, grasps: Grasps) -> np.ndarray | None:
        """The scorer's scores of given hands (in C) in ``observation``, on the points
        :meth:`detect` gives it; None without a scorer."""
        if self.scorer is None:
            return None
        if len(grasps) == 0:
            return np.zeros(0)
        return self._score(_as_cloud(observation.points_C), observation, grasps)

    def _score(self, points_C: np.ndarray, observation: Observation, grasps: Grasps) -> np.ndarray:
        keep = np.isfinite(points_C).all(axis=1)
        if self.scorer_min_height is not None and observation.X_WC is not None:
            X_WC = np.asarray(observation.X_WC, float)
            with np.errstate(invalid="ignore"):
                height = points_C @ X_WC[2, :3] + X_WC[2, 3] - observation.table_z
                keep &= height >= self.scorer_min_height
        scores = np.asarray(self.scorer(points_C[keep], grasps), float).reshape(-1)
        if len(scores) != len(grasps):
            raise DetectorError(f"gpd: the scorer returned {len(scores)} scores for "
                                f"{len(grasps)} candidates")
        return scores


__all__ = ["GPDCandidateGenerator", "GPDDetector", "LocalFrames", "Scorer", "UNIFORM_SCORE",
           "estimate_local_frames", "estimate_normals", "orientation_angles", "placement_offsets"]
