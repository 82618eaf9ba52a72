"""The two networks' inputs: ROT's height-map crops and GC's 4-channel grasp images.

ROT input (:func:`rot_height_maps`, :func:`rot_crops`)
  The paper: "a three-view orthographic representation of the entire (partial view) point
  cloud expressed in the reference frame of the camera and centered on a point of interest";
  per sampled point, "a fixed-size rectangle in each of the three orthographic projections
  centered on the sampled point", stacked as a 3-channel image. Here:

  - View ``a`` looks along camera axis ``a`` (z, then x, then y) from its negative side; its
    map is over the other two axes (z: (x, y); x: (y, z); y: (x, z), in that order as rows,
    columns) with square cells of ``cell`` metres, and holds in each cell the largest
    ``-p_a`` of its points (the surface seen from that side; the z view is the camera's own).
    The maps cover the whole cloud plus half a crop of margin, and the point of interest
    (default the cloud's centroid) lies at a cell centre.
  - A point's crop is the ``size x size`` window of each map around the point's cell. Each
    occupied cell holds ``0.5 + (h - h_p) / (size * cell)`` clipped to [1/255, 1] (``h_p``:
    the point's own ``-p_a``, so the crop is the same wherever the point is), an empty cell 0.
    The window is ``size * cell`` on a side and as deep.

  Sizes (:class:`RotInput`): 32 x 32 cells of 3.5 mm, an 11.2 cm window, the hand's full
  outer width (10.5 cm) around the point in every view. The paper's 60 x 60 costs 3.6x the
  convolutions for the same window (the networks' latency on two cores is what bounds QD's;
  ``benchmarks/bench_qd.py``), and the dataset's clouds (about 1 mm between points at 0.5 m)
  fill 3.5 mm cells without holes.

GC input (:func:`gc_images`)
  The paper: "the points in [the closing] region are orthographically projected onto a plane
  parallel to the hand's approach axis. A height map of these points makes up the first
  channel and the average surface normal at each of these points makes up three more
  channels." Here the closing region is that of :mod:`stack.geometry.hand_collision` (fingers fully
  open: ``|x_G| <= h/2, |y_G| <= a, |z_G| <= d/2``) and the plane is the hand's own y-z plane
  (closing axis and approach, normal x_G). Image rows run along +z_G (row 0 at the palm end,
  ``z = -d/2``), columns along +y_G (``y = -a`` to ``a``), ``size x size`` cells. Channel 0
  holds the largest ``0.5 + x_G / h`` in a cell (in (0, 1], 1/255 at least when occupied,
  0 empty); channels 1-3 the mean of the cell's unit normals in G (empty: 0). Normals are
  estimated from the cloud (:func:`stack.geometry.normals.estimate_normals`, radius
  :data:`NORMAL_RADIUS`) in training and at run time alike, so the network never sees the
  renderer's exact normals. Sizes (:class:`GCInput`): 32 x 32.

Both are array work: the maps are two numba passes over the cloud (bounds and centroid; the
three maps), the crops one numba pass, the GC images one numba kernel
parallel over grasps over a :class:`stack.geometry.hand_collision.PointGrid`
(``benchmarks/bench_qd.py`` has the times). The numpy versions they replaced are kept as
``*_reference`` (the same values, for the tests and the benchmark's old path).

Units: metres.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit, prange

from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import PointGrid, _cell_ranges, as_grid, as_poses
from stack.geometry.normals import estimate_normals, estimate_normals_reference

#: radius of the normal estimate behind GC's normal channels, metres.
NORMAL_RADIUS = 0.01
_OCCUPIED_MIN = 1.0 / 255.0
# (view axis, row axis, column axis) of the three ROT views.
VIEW_AXES = ((2, 0, 1), (0, 1, 2), (1, 0, 2))


@dataclasses.dataclass(frozen=True)
class RotInput:
    """Geometry of ROT's input: ``size x size`` crops of ``cell``-metre cells, 3 channels."""

    size: int = 32
    cell: float = 0.0035

    @property
    def shape(self) -> tuple[int, int, int]:
        return (3, self.size, self.size)

    @property
    def window(self) -> float:
        """Side (and depth) of a crop, metres."""
        return self.size * self.cell

    def validate(self) -> None:
        if self.size < 12 or self.size % 2:
            raise ValueError(f"RotInput.size must be an even number >= 12, got {self.size}")
        if not self.cell > 0:
            raise ValueError(f"RotInput.cell must be > 0, got {self.cell}")

    def to_dict(self) -> dict:
        return {"size": self.size, "cell": self.cell}


@dataclasses.dataclass(frozen=True)
class GCInput:
    """Geometry of GC's input: ``size x size`` images of the closing region, 4 channels."""

    size: int = 32
    normal_radius: float = NORMAL_RADIUS

    @property
    def shape(self) -> tuple[int, int, int]:
        return (4, self.size, self.size)

    def validate(self) -> None:
        if self.size < 12:
            raise ValueError(f"GCInput.size must be >= 12, got {self.size}")
        if not self.normal_radius > 0:
            raise ValueError(f"GCInput.normal_radius must be > 0, got {self.normal_radius}")

    def to_dict(self) -> dict:
        return {"size": self.size, "normal_radius": self.normal_radius}


# --------------------------------------------------------------------------------------------
# ROT: height maps and crops.


@dataclasses.dataclass(frozen=True)
class HeightMaps:
    """The three orthographic height maps of one cloud (see the module docstring).

    Attributes:
      maps: tuple of 3 (H_a, W_a) float32 arrays, -inf where a cell is empty.
      origin: (3,) camera-frame corner of cell (0, 0) along each axis (the same for every view).
      cell: cell size, metres.
    """

    maps: tuple
    origin: np.ndarray
    cell: float


@njit(cache=True)
def _max_map(p, ax, ar, ac, origin, inv_cs, out):
    for k in range(p.shape[0]):
        i = int(np.floor((p[k, ar] - origin[ar]) * inv_cs))
        j = int(np.floor((p[k, ac] - origin[ac]) * inv_cs))
        h = -p[k, ax]
        out[i, j] = max(out[i, j], h)


@njit(cache=True)
def _bounds_and_sum(p):
    """(lo, hi, sum) of (M >= 1, 3) points in one pass; the sum accumulates row by row, as
    numpy's ``p.sum(axis=0)`` does, so ``sum / M`` is ``p.mean(axis=0)`` to the bit."""
    lo = p[0].copy()
    hi = p[0].copy()
    s = np.zeros(3)
    for i in range(p.shape[0]):
        for d in range(3):
            v = p[i, d]
            lo[d] = min(lo[d], v)
            hi[d] = max(hi[d], v)
            s[d] += v
    return lo, hi, s


@njit(cache=True)
def _max_maps(p, origin, inv_cs, m0, m1, m2):
    """The three views' maps (:data:`VIEW_AXES`) in one pass over the points."""
    for k in range(p.shape[0]):
        x, y, z = p[k, 0], p[k, 1], p[k, 2]
        ix = int(np.floor((x - origin[0]) * inv_cs))
        iy = int(np.floor((y - origin[1]) * inv_cs))
        iz = int(np.floor((z - origin[2]) * inv_cs))
        m0[ix, iy] = max(m0[ix, iy], np.float32(-z))
        m1[iy, iz] = max(m1[iy, iz], np.float32(-x))
        m2[ix, iz] = max(m2[ix, iz], np.float32(-y))


def _map_frame(center, lo, hi, config: RotInput):
    cs = float(config.cell)
    pad = config.size // 2 + 1
    # Corner on the lattice of cell centres through the point of interest.
    n_lo = np.ceil((center - lo) / cs - 0.5) + pad
    origin = center - (n_lo + 0.5) * cs
    dims = (np.floor((hi - origin) / cs).astype(np.int64) + 1 + pad)
    return cs, origin, dims


def rot_height_maps(points_C: np.ndarray, config: RotInput = RotInput(), *,
                    center_C: np.ndarray | None = None) -> HeightMaps:
    """The three height maps of a cloud in C (finite (M, 3) points, M >= 1).

    One numba pass for the bounds and the centroid, one for the three maps (the same maps as
    :func:`rot_height_maps_reference`)."""
    p = np.ascontiguousarray(np.asarray(points_C, dtype=np.float64).reshape(-1, 3))
    if len(p) == 0:
        raise ValueError("rot_height_maps: the cloud is empty")
    lo, hi, total = _bounds_and_sum(p)
    center = total / len(p) if center_C is None else np.asarray(center_C, float).reshape(3)
    cs, origin, dims = _map_frame(center, lo, hi, config)
    maps = tuple(np.full((int(dims[ar]), int(dims[ac])), -np.inf, np.float32) for _, ar, ac in VIEW_AXES)
    _max_maps(p, origin, 1.0 / cs, *maps)
    return HeightMaps(maps, origin, cs)


def rot_height_maps_reference(points_C: np.ndarray, config: RotInput = RotInput(), *,
                              center_C: np.ndarray | None = None) -> HeightMaps:
    """:func:`rot_height_maps` with numpy's bounds and mean and one pass per view, as before
    (the reference path)."""
    p = np.ascontiguousarray(np.asarray(points_C, dtype=np.float64).reshape(-1, 3))
    if len(p) == 0:
        raise ValueError("rot_height_maps: the cloud is empty")
    center = p.mean(axis=0) if center_C is None else np.asarray(center_C, float).reshape(3)
    cs, origin, dims = _map_frame(center, p.min(axis=0), p.max(axis=0), config)
    maps = []
    for ax, ar, ac in VIEW_AXES:
        m = np.full((int(dims[ar]), int(dims[ac])), -np.inf, np.float32)
        _max_map(p, ax, ar, ac, origin, 1.0 / cs, m)
        maps.append(m)
    return HeightMaps(tuple(maps), origin, cs)


@njit(cache=True)
def _crop_kernel(q, m0, m1, m2, origin, inv_cs, S, depth, out):
    """Every crop's three channels (views :data:`VIEW_AXES`, maps m0, m1, m2) in
    :func:`rot_crops_reference`'s float32 arithmetic. Serial: 1.5 M values take about a
    millisecond, less than a parallel loop's start costs on a busy machine."""
    lo_v = np.float32(_OCCUPIED_MIN)
    one = np.float32(1.0)
    mid = np.float32(0.5)
    half = S // 2
    for n in range(q.shape[0]):
        for c in range(3):   # VIEW_AXES, spelled out
            if c == 0:
                m, ax, ar, ac = m0, 2, 0, 1
            elif c == 1:
                m, ax, ar, ac = m1, 0, 1, 2
            else:
                m, ax, ar, ac = m2, 1, 0, 2
            H, W = m.shape
            i = int(np.floor((q[n, ar] - origin[ar]) * inv_cs))
            j = int(np.floor((q[n, ac] - origin[ac]) * inv_cs))
            h = np.float32(-q[n, ax])
            for r in range(S):
                row = min(max(i + r - half, 0), H - 1)
                for s in range(S):
                    col = min(max(j + s - half, 0), W - 1)
                    w = m[row, col]
                    if np.isfinite(w):
                        v = (w - h) / depth + mid
                        out[n, c, r, s] = min(max(v, lo_v), one)
                    else:
                        out[n, c, r, s] = np.float32(0.0)


def rot_crops(maps: HeightMaps, points_C: np.ndarray, config: RotInput = RotInput()) -> np.ndarray:
    """(N, 3, size, size) float32 crops centred on points of the cloud the maps were made of.

    Only such points are guaranteed a window inside the maps (their margin is half a crop);
    for a point outside the cloud's bounds the window is clamped to the maps' edge cells.
    One numba pass (the same values as :func:`rot_crops_reference`).
    """
    q = np.ascontiguousarray(np.asarray(points_C, dtype=np.float64).reshape(-1, 3))
    S = config.size
    out = np.empty((len(q), 3, S, S), np.float32)
    if len(q) == 0:
        return out
    _crop_kernel(q, *maps.maps, maps.origin, 1.0 / maps.cell, S, np.float32(S * maps.cell), out)
    return out


def rot_crops_reference(maps: HeightMaps, points_C: np.ndarray, config: RotInput = RotInput()) -> np.ndarray:
    """:func:`rot_crops` by a numpy fancy-index gather, as before (the reference path)."""
    q = np.asarray(points_C, dtype=np.float64).reshape(-1, 3)
    S = config.size
    out = np.zeros((len(q), 3, S, S), np.float32)
    if len(q) == 0:
        return out
    inv_cs = 1.0 / maps.cell
    off = np.arange(S) - S // 2
    depth = S * maps.cell
    for c, ((ax, ar, ac), m) in enumerate(zip(VIEW_AXES, maps.maps)):
        i = np.floor((q[:, ar] - maps.origin[ar]) * inv_cs).astype(np.int64)
        j = np.floor((q[:, ac] - maps.origin[ac]) * inv_cs).astype(np.int64)
        rows = np.clip(i[:, None] + off, 0, m.shape[0] - 1)
        cols = np.clip(j[:, None] + off, 0, m.shape[1] - 1)
        window = m[rows[:, :, None], cols[:, None, :]]
        rel = (window - (-q[:, ax, None, None]).astype(np.float32)) / np.float32(depth) + np.float32(0.5)
        occupied = np.isfinite(window)
        out[:, c] = np.where(occupied, np.clip(rel, _OCCUPIED_MIN, 1.0), 0.0)
    return out


def rot_inputs(points_C: np.ndarray, sample_points_C: np.ndarray, config: RotInput = RotInput(),
               *, center_C: np.ndarray | None = None) -> np.ndarray:
    """Height maps of ``points_C`` and the crops at ``sample_points_C``: (N, 3, S, S) float32."""
    return rot_crops(rot_height_maps(points_C, config, center_C=center_C), sample_points_C, config)


# --------------------------------------------------------------------------------------------
# GC: grasp images.


@njit(cache=True, parallel=True)
def _gc_kernel(pts, nrm, origin, cs, dims, cell_start, poses, a, hh, fd, S, out, y_lo, y_hi, count):
    n_grasps = poses.shape[0]
    ny, nz = dims[1], dims[2]
    for n in prange(n_grasps):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        cnt = np.zeros((S, S), np.float32)
        lo = 1e9
        hi = -1e9
        c = 0
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    x = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
                    if abs(x) > hh:
                        continue
                    z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    if abs(z) > fd:
                        continue
                    y = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
                    if abs(y) > a:
                        continue
                    row = min(int((z + fd) / (2.0 * fd) * S), S - 1)
                    col = min(int((y + a) / (2.0 * a) * S), S - 1)
                    h = max(0.5 + 0.5 * x / hh, 1.0 / 255.0)
                    out[n, 0, row, col] = max(out[n, 0, row, col], h)
                    for d in range(3):
                        out[n, 1 + d, row, col] += (R[0, d] * nrm[k, 0] + R[1, d] * nrm[k, 1]
                                                    + R[2, d] * nrm[k, 2])
                    cnt[row, col] += 1.0
                    lo = min(lo, y)
                    hi = max(hi, y)
                    c += 1
        for i in range(S):
            for j in range(S):
                if cnt[i, j] > 0:
                    for d in range(1, 4):
                        out[n, d, i, j] /= cnt[i, j]
        y_lo[n] = lo
        y_hi[n] = hi
        count[n] = c


@dataclasses.dataclass(frozen=True)
class GraspImages:
    """GC images of N grasps and what the kernel saw of each closing region.

    Attributes:
      images: (N, 4, S, S) float32.
      count: (N,) points in each closing region.
      y_min, y_max: (N,) extent of those points along the closing axis y_G (0 when none).
    """

    images: np.ndarray
    count: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray

    def widths(self, hand: HandGeometry, margin: float = 0.005) -> np.ndarray:
        """Opening each grasp needs (:func:`opening_widths`)."""
        return opening_widths(self.count, self.y_min, self.y_max, hand, margin)


def opening_widths(count, y_min, y_max, hand: HandGeometry, margin: float = 0.005) -> np.ndarray:
    """Opening that clears the closing-region points with ``margin`` a side (GPD's width rule).

    The fingers open symmetrically about G (pads at y = +-w/2), so the width is
    ``2 max(|y_min|, |y_max|) + 2 margin``, clamped to [min_aperture, max_aperture]; the full
    aperture where the region is empty. (Centring a grasp on its points first, as the grasp
    selection does, makes it the points' span plus the margins.)
    """
    half = np.maximum(np.abs(np.asarray(y_min, float)), np.abs(np.asarray(y_max, float)))
    w = 2.0 * half + 2.0 * margin
    w = np.where(np.asarray(count) > 0, w, hand.max_aperture)
    return np.clip(w, hand.min_aperture, hand.max_aperture)


@njit(cache=True, parallel=True)
def _extent_kernel(pts, origin, cs, dims, cell_start, poses, a, hh, fd, y_lo, y_hi, z_lo, count):
    ny, nz = dims[1], dims[2]
    for n in prange(poses.shape[0]):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        lo = 1e9
        hi = -1e9
        zmin = 1e9
        c = 0
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    if abs(R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz) > hh:
                        continue
                    z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    if abs(z) > fd:
                        continue
                    y = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
                    if abs(y) > a:
                        continue
                    lo = min(lo, y)
                    hi = max(hi, y)
                    zmin = min(zmin, z)
                    c += 1
        count[n] = c
        y_lo[n] = lo if c else 0.0
        y_hi[n] = hi if c else 0.0
        z_lo[n] = zmin if c else 0.0


def closing_extents(points_C, poses_CG: np.ndarray, hand: HandGeometry, *,
                    grid: PointGrid | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What lies in each grasp's closing region (fingers fully open), without the images.

    Returns:
      ``(count, y_min, y_max, z_min)``: (N,) points, their extent along the closing axis y_G
      and their smallest z_G (the palm is at ``z_G = -finger_depth / 2``); zeros where empty.
    """
    grid = as_grid(points_C) if grid is None else grid
    poses = as_poses(poses_CG)
    n = len(poses)
    y_lo, y_hi, z_lo, count = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, np.int64)
    if n and len(grid):
        _extent_kernel(grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start, poses,
                       0.5 * hand.max_aperture, 0.5 * hand.hand_height, 0.5 * hand.finger_depth,
                       y_lo, y_hi, z_lo, count)
    return count, y_lo, y_hi, z_lo


def centring(points_C, poses_CG: np.ndarray, hand: HandGeometry, margin: float = 0.005, *,
             grid: PointGrid | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How to centre each grasp on its closing-region points (fingers fully open): the detector's
    and the selection's one rule.

    Returns:
      ``(shift, width, has)``: (N,) the move along y_G onto the middle of the points' extent (0
      where the region is empty), the opening there (the extent plus ``margin`` a side, clamped
      to the hand's range) and whether the region holds points.
    """
    count, y_lo, y_hi, _ = closing_extents(points_C, poses_CG, hand, grid=grid)
    has = count > 0
    shift = np.where(has, 0.5 * (y_lo + y_hi), 0.0)
    width = np.clip(y_hi - y_lo + 2.0 * margin, hand.min_aperture, hand.max_aperture)
    return shift, width, has


def grasp_widths(points_C, poses_CG: np.ndarray, hand: HandGeometry, margin: float = 0.005, *,
                 grid: PointGrid | None = None) -> np.ndarray:
    """(N,) opening widths of grasps in a cloud (:func:`opening_widths`), without the images."""
    count, y_lo, y_hi, _ = closing_extents(points_C, poses_CG, hand, grid=grid)
    return opening_widths(count, y_lo, y_hi, hand, margin)


def cloud_normals(points_C, radius: float = NORMAL_RADIUS, *, grid: PointGrid | None = None,
                  mask: np.ndarray | None = None) -> np.ndarray:
    """(M, 3) normals of a cloud in C facing the camera (zero where too few neighbours), in the
    cloud's order; only rows where ``mask`` is True are estimated (the rest are zero)."""
    return _cloud_normals(estimate_normals, points_C, radius, grid, mask)


def cloud_normals_reference(points_C, radius: float = NORMAL_RADIUS, *, grid: PointGrid | None = None,
                            mask: np.ndarray | None = None) -> np.ndarray:
    """:func:`cloud_normals` by :func:`stack.geometry.normals.estimate_normals_reference` (the
    reference path)."""
    return _cloud_normals(estimate_normals_reference, points_C, radius, grid, mask)


def _cloud_normals(estimate, points_C, radius, grid, mask) -> np.ndarray:
    p = np.asarray(points_C, float).reshape(-1, 3)
    grid = grid if grid is not None else PointGrid.build(p)
    out = np.zeros((len(p), 3))
    rows = np.arange(len(p)) if mask is None else np.flatnonzero(mask)
    if len(rows):
        out[rows] = estimate(grid, radius, query_points=p[rows])[0]
    return out


def gc_images(points_C, normals_C: np.ndarray, poses_CG: np.ndarray, hand: HandGeometry,
              config: GCInput = GCInput(), *, grid: PointGrid | None = None) -> GraspImages:
    """GC images of grasps ``poses_CG`` ((N, 4, 4) X_CG) in a cloud with normals.

    Args:
      points_C: (M, 3) finite cloud in C (may be None when ``grid`` is given).
      normals_C: (M, 3) normals of those points in the cloud's order (:func:`cloud_normals`).
      poses_CG: grasp poses.
      hand: the hand geometry (fully open).
      config: image size.
      grid: a PointGrid of ``points_C`` to reuse.
    """
    grid = as_grid(points_C) if grid is None else grid
    poses = as_poses(poses_CG)
    n, S = len(poses), int(config.size)
    out = np.zeros((n, 4, S, S), np.float32)
    y_lo, y_hi, count = np.zeros(n), np.zeros(n), np.zeros(n, np.int64)
    if n and len(grid):
        nrm = np.asarray(normals_C, float).reshape(-1, 3)
        if len(nrm) != len(grid):
            raise ValueError(f"gc_images: {len(nrm)} normals for {len(grid)} points")
        nrm = np.ascontiguousarray(nrm[grid.order])
        _gc_kernel(grid.points, nrm, grid.origin, grid.cell_size, grid.dims, grid.cell_start, poses,
                   0.5 * hand.max_aperture, 0.5 * hand.hand_height, 0.5 * hand.finger_depth, S, out,
                   y_lo, y_hi, count)
    empty = count == 0
    y_lo[empty] = 0.0
    y_hi[empty] = 0.0
    return GraspImages(out, count, y_lo, y_hi)


@njit(cache=True, parallel=True)
def _mark_kernel(pts, origin, cs, dims, cell_start, poses, a, hh, fd, mark):
    ny, nz = dims[1], dims[2]
    for n in prange(poses.shape[0]):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    if mark[k]:
                        continue
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    if abs(R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz) > hh:
                        continue
                    if abs(R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz) > fd:
                        continue
                    if abs(R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz) > a:
                        continue
                    mark[k] = True   # every writer writes True: a benign race


@njit(cache=True, parallel=True)
def _aligned_kernel(pts, nrm, origin, cs, dims, cell_start, poses, a, hh, fd, cos_max, total, aligned):
    ny, nz = dims[1], dims[2]
    for n in prange(poses.shape[0]):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        c = 0
        m = 0
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    if abs(R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz) > hh:
                        continue
                    if abs(R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz) > fd:
                        continue
                    if abs(R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz) > a:
                        continue
                    norm2 = nrm[k, 0] ** 2 + nrm[k, 1] ** 2 + nrm[k, 2] ** 2
                    if norm2 == 0.0:
                        continue   # no normal (too few neighbours)
                    c += 1
                    ny_g = R[0, 1] * nrm[k, 0] + R[1, 1] * nrm[k, 1] + R[2, 1] * nrm[k, 2]
                    if abs(ny_g) >= cos_max * np.sqrt(norm2):
                        m += 1
        total[n] = c
        aligned[n] = m


def aligned_fraction(grid: PointGrid, normals: np.ndarray, poses_CG: np.ndarray, hand: HandGeometry,
                     max_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """How much of what each grasp closes on faces its fingers, as the cloud shows it.

    Args:
      grid: the cloud (frame C).
      normals: (M, 3) its normals in the grid's source order (:func:`cloud_normals`; rows of
        zeros have none and are left out).
      poses_CG: (N, 4, 4) grasps (fingers fully open).
      max_angle_deg: a point counts as aligned when its normal is within this angle of the
        closing axis y_G, either way.
    Returns:
      ``(fraction, count)``: (N,) the aligned share of the closing-region points that have a
      normal (0 where none has), and how many have one.
    """
    poses = as_poses(poses_CG)
    n = len(poses)
    nrm = np.asarray(normals, float).reshape(-1, 3)
    if len(nrm) != len(grid):
        raise ValueError(f"aligned_fraction: {len(grid)} points but {len(nrm)} normals")
    total, aligned = np.zeros(n, np.int64), np.zeros(n, np.int64)
    if n and len(grid):
        nrm = np.ascontiguousarray(nrm[grid.order])
        _aligned_kernel(grid.points, nrm, grid.origin, grid.cell_size, grid.dims, grid.cell_start, poses,
                        0.5 * hand.max_aperture, 0.5 * hand.hand_height, 0.5 * hand.finger_depth,
                        float(np.cos(np.radians(max_angle_deg))), total, aligned)
    return np.where(total > 0, aligned / np.maximum(total, 1), 0.0), total


@njit(cache=True, parallel=True)
def _pad_clearance_kernel(pts, origin, cs, dims, cell_start, poses, a, od, hh, fd, reach, inner, outer):
    ny, nz = dims[1], dims[2]
    for n in prange(poses.shape[0]):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh + reach, od + reach, fd + reach, origin, cs, dims)
        lo_in = reach
        lo_out = reach
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    x = abs(R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz)
                    y = abs(R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz)
                    z = abs(R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz)
                    if y < a:
                        if x <= hh and z <= fd and a - y < lo_in:
                            lo_in = a - y
                        continue
                    ex = max(x - hh, 0.0)
                    ey = max(y - od, 0.0)
                    ez = max(z - fd, 0.0)
                    d = np.sqrt(ex * ex + ey * ey + ez * ez)
                    if d < lo_out:
                        lo_out = d
        inner[n] = lo_in
        outer[n] = lo_out


def pad_clearances(grid: PointGrid, poses_CG: np.ndarray, hand: HandGeometry, reach: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """How near the cloud comes to each grasp's fully open fingers.

    Args:
      grid: the cloud (frame C).
      poses_CG: (N, 4, 4) grasps (fingers fully open, as a physics trial starts them).
      reach: how far to look (m); a clearance of ``reach`` or more is returned as ``reach``.
    Returns:
      ``(inner, outer)``, each (N,) metres: the least distance from a closing-region point to a
      pad's inner face (the room the visible extent leaves the open fingers), and from a point
      outside the closing region (beyond a pad face, ``|y_G| >= aperture / 2``) to a finger box
      (0: the point is in a finger).
    """
    poses = as_poses(poses_CG)
    n = len(poses)
    inner, outer = np.full(n, float(reach)), np.full(n, float(reach))
    if n and len(grid):
        _pad_clearance_kernel(grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start, poses,
                              0.5 * hand.max_aperture, 0.5 * hand.outer_diameter, 0.5 * hand.hand_height,
                              0.5 * hand.finger_depth, float(reach), inner, outer)
    return inner, outer


def closing_region_mask(grid: PointGrid, poses_CG: np.ndarray, hand: HandGeometry) -> np.ndarray:
    """(M,) bool in the grid's source order: points inside any grasp's closing region."""
    poses = as_poses(poses_CG)
    mark = np.zeros(len(grid), np.bool_)
    if len(poses) and len(grid):
        _mark_kernel(grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start, poses,
                     0.5 * hand.max_aperture, 0.5 * hand.hand_height, 0.5 * hand.finger_depth, mark)
    out = np.zeros(len(grid), bool)
    out[grid.order] = mark
    return out


__all__ = [
    "NORMAL_RADIUS",
    "VIEW_AXES",
    "GCInput",
    "GraspImages",
    "HeightMaps",
    "RotInput",
    "aligned_fraction",
    "centring",
    "closing_region_mask",
    "cloud_normals",
    "cloud_normals_reference",
    "gc_images",
    "grasp_widths",
    "opening_widths",
    "pad_clearances",
    "rot_crops",
    "rot_crops_reference",
    "rot_height_maps",
    "rot_height_maps_reference",
    "rot_inputs",
]
