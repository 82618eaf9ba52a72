"""Point-set tests against the hand's boxes: collision, closing-region membership.

Frames and boxes are those of :mod:`stack.geometry.hand` (and docs/DESIGN.md). In the grasp frame G
(+z_G approach, +y_G closing, origin at the centre of the closing region), with hand height
``h``, finger width ``f``, finger depth ``d``, palm depth ``p``, outer diameter ``D`` and the
inner (pad) faces of the fingers at ``|y| = a`` (``a = max_aperture / 2`` fully open):

  - closing region:  |x| <= h/2, |y| <= a,          |z| <= d/2
  - left finger:     |x| <= h/2, -a - f <= y <= -a, |z| <= d/2   (the finger on the -y side)
  - right finger:    |x| <= h/2,  a <= y <= a + f,  |z| <= d/2   (the finger on the +y side)
  - palm:            |x| <= h/2, |y| <= D/2,        -d/2 - p <= z <= -d/2

All boxes are closed; a point exactly on a pad face counts both as in the closing region and
in the finger (a set of measure zero for sampled surfaces).

The hand's body (:attr:`HandGeometry.body`: the 2F-85's chassis, camera bracket and camera,
behind the palm) collides as well, in :func:`hand_collides` (unless ``body=False``),
:func:`points_in_hand`'s ``body`` mask and :func:`hand_corners_G` / :func:`lowest_height`:
each part a closed box ``|x - cx| <= sx/2, |y - cy| <= sy/2, |z - cz| <= sz/2`` or a cylinder
``(x - cx)^2 + (y - cy)^2 <= (sx/2)^2, |z - cz| <= sz/2`` (:func:`body_collides`: one more
pass, over the grid cells each part's own bounds meet, for the grasps the fingers and palm
left free).

Batch tests take points in some frame F and grasp poses X_FG. They do not test every point
against every grasp: the points are bucketed once into a uniform grid (:class:`PointGrid`, a
CSR layout in cell order), and each grasp visits only the cells overlapping the F-frame
axis-aligned box that bounds its hand. That pre-selection is tighter than a bounding sphere
and, unlike ``scipy.spatial.cKDTree.query_ball_point`` (which returns Python lists: about
370 ms for 300 queries of radius 7.5 cm in 100 k points on this CPU), it runs entirely in
numba. Build a grid once per cloud and pass it instead of the points when one cloud meets
several grasp batches.

The kernels run in parallel over grasps (numba, ``parallel=True``; compiled once and cached
in ``__pycache__``, about 10 s cold). With numba's OpenMP threading layer, do not fork a
process after calling them (use the "spawn" start method for multiprocessing).

Units: metres throughout.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from stack.geometry.hand import HandGeometry

# Cells along one grid axis are this size unless the cloud's extent would need too many.
DEFAULT_CELL_SIZE = 0.01
_MAX_CELLS = 4_000_000


# --------------------------------------------------------------------------------------------
# Single grasp, points already in G.


class HandMasks(NamedTuple):
    """Membership of points (in G) in the hand's boxes; each an (M,) bool array (``body``: in
    any of the hand's body parts; all False for a hand without them)."""

    closing: np.ndarray
    left_finger: np.ndarray
    right_finger: np.ndarray
    palm: np.ndarray
    body: np.ndarray

    @property
    def collision(self) -> np.ndarray:
        """(M,) True where a point is inside a finger, the palm or the body."""
        return self.left_finger | self.right_finger | self.palm | self.body


def body_parts_array(hand: HandGeometry, inflate: float = 0.0) -> np.ndarray:
    """(P, 7) the hand's body parts as the kernels take them: ``[shape, cx, cy, cz, hx, hy,
    hz]`` in G, shape 0 a box (half sizes h), 1 a cylinder along z_G (radius hx), each grown by
    ``inflate`` on every side."""
    out = np.zeros((len(hand.body), 7))
    for i, p in enumerate(hand.body):
        out[i, 0] = 0.0 if p.shape == "box" else 1.0
        out[i, 1:4] = p.center
        out[i, 4:7] = p.half_extents + float(inflate)
    return out


def _in_body(p: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """(M,) whether each point (in G) lies in any part of ``parts`` (:func:`body_parts_array`)."""
    inside = np.zeros(len(p), bool)
    for shape, cx, cy, cz, hx, hy, hz in parts:
        d = p - [cx, cy, cz]
        in_z = np.abs(d[:, 2]) <= hz
        if shape == 0.0:
            inside |= in_z & (np.abs(d[:, 0]) <= hx) & (np.abs(d[:, 1]) <= hy)
        else:
            inside |= in_z & (d[:, 0] ** 2 + d[:, 1] ** 2 <= hx * hx)
    return inside


def finger_inner_half_width(hand: HandGeometry, width=None, margin: float = 0.0) -> np.ndarray | float:
    """Distance |y| (m) from the closing-region centre to each finger's pad face.

    ``width=None`` means fully open (``max_aperture / 2``); otherwise ``width / 2 + margin``,
    clipped to ``[min_aperture / 2, max_aperture / 2]`` (the fingers cannot open further).
    """
    if width is None:
        return 0.5 * hand.max_aperture
    a = 0.5 * np.asarray(width, dtype=float) + margin
    return np.clip(a, 0.5 * hand.min_aperture, 0.5 * hand.max_aperture)


def points_in_hand(points_G: np.ndarray, hand: HandGeometry, width: float | None = None,
                   margin: float = 0.0) -> HandMasks:
    """Which points (in the grasp frame G, metres) lie in each of the hand's boxes.

    Args:
      points_G: (M, 3) points expressed in G.
      hand: the hand geometry.
      width: opening (m) between the pads; None: fully open. The fingers' pad faces are at
        ``|y| = width / 2 + margin`` (see :func:`finger_inner_half_width`) and the closing
        region shrinks with them.
      margin: added to each side of ``width / 2``; ignored when ``width`` is None.
    Returns:
      HandMasks with (M,) bool arrays: closing, left_finger (-y), right_finger (+y), palm,
      body.
    """
    p = np.asarray(points_G, dtype=float).reshape(-1, 3)
    a = float(finger_inner_half_width(hand, width, margin))
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    hh, fd = 0.5 * hand.hand_height, 0.5 * hand.finger_depth
    in_x = np.abs(x) <= hh
    in_depth = in_x & (np.abs(z) <= fd)
    closing = in_depth & (np.abs(y) <= a)
    left = in_depth & (y <= -a) & (y >= -a - hand.finger_width)
    right = in_depth & (y >= a) & (y <= a + hand.finger_width)
    palm = in_x & (np.abs(y) <= 0.5 * hand.outer_diameter) & (z <= -fd) & (z >= -fd - hand.palm_depth)
    return HandMasks(closing, left, right, palm, _in_body(p, body_parts_array(hand)))


# --------------------------------------------------------------------------------------------
# The grid.


def _grid_shape(lo: np.ndarray, hi: np.ndarray, cell_size: float) -> tuple[float, np.ndarray]:
    """Cell size and cell counts of a grid over the bounds [lo, hi]."""
    extent = np.maximum(hi - lo, 1e-9)
    cs = float(cell_size)
    volume_cells = np.prod(extent / cs + 1.0)
    if volume_cells > _MAX_CELLS:
        cs *= (volume_cells / _MAX_CELLS) ** (1.0 / 3.0) * 1.01
    return cs, np.floor(extent / cs).astype(np.int64) + 1


@njit(cache=True)
def _bounds(p):
    """(lo, hi): the per-axis min and max of (M >= 1, 3) points, in one pass."""
    lo = p[0].copy()
    hi = p[0].copy()
    for i in range(1, p.shape[0]):
        for d in range(3):
            v = p[i, d]
            if v < lo[d]:
                lo[d] = v
            if v > hi[d]:
                hi[d] = v
    return lo, hi


@njit(cache=True)
def _bucket(p, lo, cs, dims, order, cell_start, points):
    """Counting sort of points by cell (x-major, z fastest), stable: fills ``order`` (the
    cloud row of each sorted point), ``cell_start`` (zeroed, CSR offsets) and ``points``."""
    n = p.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        ix = min(int(np.floor((p[i, 0] - lo[0]) / cs)), dims[0] - 1)
        iy = min(int(np.floor((p[i, 1] - lo[1]) / cs)), dims[1] - 1)
        iz = min(int(np.floor((p[i, 2] - lo[2]) / cs)), dims[2] - 1)
        k = (ix * dims[1] + iy) * dims[2] + iz
        key[i] = k
        cell_start[k + 1] += 1
    for c in range(1, cell_start.shape[0]):
        cell_start[c] += cell_start[c - 1]
    fill = cell_start[:-1].copy()
    for i in range(n):
        j = fill[key[i]]
        fill[key[i]] = j + 1
        order[j] = i
        for d in range(3):
            points[j, d] = p[i, d]


@dataclasses.dataclass(frozen=True)
class PointGrid:
    """Points of one cloud in frame F bucketed into a uniform grid of cubic cells.

    Attributes:
      points: (M, 3) the points (F, metres), reordered by cell (x-major, z fastest), so the
        points of the cells (ix, iy, iz0..iz1) are one contiguous run.
      order: (M,) index of each reordered point in the cloud the grid was built from.
      origin: (3,) F-frame corner of cell (0, 0, 0).
      cell_size: edge of a cell, metres.
      dims: (3,) number of cells along x, y, z.
      cell_start: (nx*ny*nz + 1,) CSR offsets: the points of cell k are
        ``points[cell_start[k]:cell_start[k + 1]]``.
    """

    points: np.ndarray
    order: np.ndarray
    origin: np.ndarray
    cell_size: float
    dims: np.ndarray
    cell_start: np.ndarray

    @classmethod
    def build(cls, points_F: np.ndarray, cell_size: float = DEFAULT_CELL_SIZE) -> PointGrid:
        """Buckets (M, 3) finite points; the cell grows if the extent would need > 4 M cells.

        One numba pass for the bounds and a counting sort by cell (stable, so the grid is
        identical to :meth:`build_reference`'s argsort, about 5x faster at 100 k points)."""
        p = np.ascontiguousarray(np.asarray(points_F, dtype=float).reshape(-1, 3))
        if len(p) == 0:
            return cls._empty(p, cell_size)
        lo, hi = _bounds(p)
        cs, dims = _grid_shape(lo, hi, cell_size)
        order = np.empty(len(p), np.int64)
        cell_start = np.zeros(int(np.prod(dims)) + 1, np.int64)
        points = np.empty_like(p)
        _bucket(p, lo, cs, dims, order, cell_start, points)
        return cls(points, order, lo, cs, dims, cell_start)

    @classmethod
    def build_reference(cls, points_F: np.ndarray, cell_size: float = DEFAULT_CELL_SIZE) -> PointGrid:
        """:meth:`build` as numpy did it before (bounds by ``min``/``max``, a stable argsort of
        the cell keys): the same grid, kept as the reference of the tests and of
        ``benchmarks/bench_qd.py``'s old path."""
        p = np.ascontiguousarray(np.asarray(points_F, dtype=float).reshape(-1, 3))
        if len(p) == 0:
            return cls._empty(p, cell_size)
        lo, hi = p.min(axis=0), p.max(axis=0)
        cs, dims = _grid_shape(lo, hi, cell_size)
        ijk = np.minimum(np.floor((p - lo) / cs).astype(np.int64), dims - 1)
        key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
        order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=int(np.prod(dims)))
        cell_start = np.zeros(len(counts) + 1, np.int64)
        np.cumsum(counts, out=cell_start[1:])
        return cls(np.ascontiguousarray(p[order]), order.astype(np.int64), lo.astype(float), cs,
                   dims, cell_start)

    @classmethod
    def _empty(cls, p: np.ndarray, cell_size: float) -> PointGrid:
        return cls(p, np.zeros(0, np.int64), np.zeros(3), float(cell_size), np.ones(3, np.int64),
                   np.zeros(2, np.int64))

    def __len__(self) -> int:
        return len(self.points)


def as_grid(points_F) -> PointGrid:
    """A PointGrid for ``points_F`` ((M, 3) array, or a PointGrid returned as is)."""
    return points_F if isinstance(points_F, PointGrid) else PointGrid.build(points_F)


def as_poses(poses_FG: np.ndarray) -> np.ndarray:
    """(N, 4, 4) C-contiguous float64 poses from (4, 4) or (N, 4, 4)."""
    return np.ascontiguousarray(np.asarray(poses_FG, dtype=float).reshape(-1, 4, 4))


@njit(cache=True)
def _cell_ranges(R, t, cx, cy, cz, hx, hy, hz, origin, cs, dims):
    """Cell index ranges covering the F-frame AABB of a G-frame box (centre c, half h),
    clipped to the grid; an axis that misses the grid gets the empty range (0, -1)."""
    out = np.empty(6, np.int64)
    for i in range(3):
        c = R[i, 0] * cx + R[i, 1] * cy + R[i, 2] * cz + t[i]
        h = abs(R[i, 0]) * hx + abs(R[i, 1]) * hy + abs(R[i, 2]) * hz
        lo = int(np.floor((c - h - origin[i]) / cs))
        hi = int(np.floor((c + h - origin[i]) / cs))
        if lo < 0:
            lo = 0
        if hi > dims[i] - 1:
            hi = dims[i] - 1
        if lo > hi:  # the box misses the grid on this axis: an empty range (and no read
            lo = 0   # of cell_start outside its bounds)
            hi = -1
        out[2 * i] = lo
        out[2 * i + 1] = hi
    return out


@njit(cache=True)
def _hand_bounds(a, fw, hh, fd, pd, od2, inflate):
    """Centre z and half extents (x, y, z) in G of the box bounding the hand's boxes."""
    ymax = max(a + fw, od2) + inflate
    zlo = -fd - pd - inflate
    zhi = fd + inflate
    return 0.5 * (zlo + zhi), hh + inflate, ymax, 0.5 * (zhi - zlo)


@njit(cache=True, parallel=True)
def _collides_kernel(pts, origin, cs, dims, cell_start, poses, a_arr, fw, hh, fd, pd, od2, inflate):
    n_grasps = poses.shape[0]
    out = np.zeros(n_grasps, np.bool_)
    ny, nz = dims[1], dims[2]
    for n in prange(n_grasps):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        a = a_arr[n]
        bz, bx, by, bhz = _hand_bounds(a, fw, hh, fd, pd, od2, inflate)
        rg = _cell_ranges(R, t, 0.0, 0.0, bz, bx, by, bhz, origin, cs, dims)
        hit = False
        x_lim = hh + inflate
        z_tip = fd + inflate
        y_in = a - inflate
        y_out = a + fw + inflate
        y_palm = od2 + inflate
        z_palm_lo = -fd - pd - inflate
        z_palm_hi = -fd + inflate
        for ix in range(rg[0], rg[1] + 1):
            if hit:
                break
            for iy in range(rg[2], rg[3] + 1):
                if hit:
                    break
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    x = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
                    if abs(x) > x_lim:
                        continue
                    z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    if z < z_palm_lo or z > z_tip:
                        continue
                    y = abs(R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz)
                    if (z <= z_palm_hi and y <= y_palm) or (y >= y_in and y <= y_out and z >= -z_tip):
                        hit = True
                        break
        out[n] = hit
    return out


@njit(cache=True, parallel=True)
def _body_kernel(pts, origin, cs, dims, cell_start, poses, parts, todo):
    """Per grasp n with ``todo[n]``: whether any point lies in one of ``parts``
    (:func:`body_parts_array`), visiting for each part the grid cells its own F-frame bounds
    meet."""
    n_grasps = poses.shape[0]
    out = np.zeros(n_grasps, np.bool_)
    ny, nz = dims[1], dims[2]
    for n in prange(n_grasps):
        if not todo[n]:
            continue
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        hit = False
        for q in range(parts.shape[0]):
            if hit:
                break
            cyl = parts[q, 0] > 0.5
            cx, cy, cz = parts[q, 1], parts[q, 2], parts[q, 3]
            hx, hy, hz = parts[q, 4], parts[q, 5], parts[q, 6]
            rg = _cell_ranges(R, t, cx, cy, cz, hx, hy, hz, origin, cs, dims)
            for ix in range(rg[0], rg[1] + 1):
                if hit:
                    break
                for iy in range(rg[2], rg[3] + 1):
                    if hit:
                        break
                    base = (ix * ny + iy) * nz
                    for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                        dx = pts[k, 0] - t[0]
                        dy = pts[k, 1] - t[1]
                        dz = pts[k, 2] - t[2]
                        z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz - cz
                        if abs(z) > hz:
                            continue
                        x = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz - cx
                        y = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz - cy
                        if cyl:
                            inside = x * x + y * y <= hx * hx
                        else:
                            inside = abs(x) <= hx and abs(y) <= hy
                        if inside:
                            hit = True
                            break
        out[n] = hit
    return out


def body_collides(points_F, poses_FG: np.ndarray, hand: HandGeometry, *, inflate: float = 0.0,
                  todo: np.ndarray | None = None) -> np.ndarray:
    """Whether any point lies inside one of the hand's body parts, for each of N grasps.

    Args:
      points_F: (M, 3) points in frame F (metres), or a :class:`PointGrid` of them.
      poses_FG: (N, 4, 4) or (4, 4) grasp poses X_FG.
      hand: the hand geometry; without body parts nothing collides.
      inflate: grows every part by this much on every side (metres).
      todo: (N,) bool, the grasps to test (the others come back False); None: all.
    Returns:
      (N,) bool.
    """
    poses = as_poses(poses_FG)
    n = len(poses)
    todo = np.ones(n, bool) if todo is None else np.ascontiguousarray(np.asarray(todo, bool).reshape(n))
    if n == 0 or not hand.body or not todo.any():
        return np.zeros(n, bool)
    grid = as_grid(points_F)
    if len(grid) == 0:
        return np.zeros(n, bool)
    return _body_kernel(grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start, poses,
                        body_parts_array(hand, inflate), todo)


def hand_collides(points_F, poses_FG: np.ndarray, hand: HandGeometry, widths=None,
                  margin: float = 0.0, *, inflate: float = 0.0, body: bool = True) -> np.ndarray:
    """Whether any point lies inside a finger, the palm or (with ``body``) a body part, for
    each of N grasps.

    Args:
      points_F: (M, 3) points in frame F (metres), or a :class:`PointGrid` of them.
      poses_FG: (N, 4, 4) or (4, 4) grasp poses X_FG.
      hand: the hand geometry.
      widths: None: fingers fully open (pad faces at ``|y| = max_aperture / 2``); else (N,)
        (or a scalar) openings, and each grasp's pad faces are at ``|y| = width / 2 + margin``,
        clipped to the hand's range (a pre-grasp opening with ``margin`` of clearance per side).
      margin: see ``widths``; ignored when ``widths`` is None.
      inflate: grows every finger and palm box by this much on every side (metres), for
        instance half the spacing of a sampled surface so that a box cannot slip between
        samples. The closing region's outer limits are unchanged. The body parts grow too.
      body: also test the hand's body parts (:func:`body_collides`, on the grasps the fingers
        and the palm leave free); False: the fingers and the palm only.
    Returns:
      (N,) bool, True where the hand at that pose collides with the points.
    """
    grid = as_grid(points_F)
    poses = as_poses(poses_FG)
    n = len(poses)
    if widths is None:
        a = np.full(n, 0.5 * hand.max_aperture)
    else:
        a = np.broadcast_to(finger_inner_half_width(hand, widths, margin), (n,)).astype(float)
    if n == 0 or len(grid) == 0:
        return np.zeros(n, bool)
    hit = _collides_kernel(grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start,
                           poses, np.ascontiguousarray(a), hand.finger_width,
                           0.5 * hand.hand_height, 0.5 * hand.finger_depth, hand.palm_depth,
                           0.5 * hand.outer_diameter, float(inflate))
    if body and hand.body:
        hit |= body_collides(grid, poses, hand, inflate=inflate, todo=~hit)
    return hit


@njit(cache=True, parallel=True)
def _closing_kernel(pts, order, origin, cs, dims, cell_start, poses, a, hh, fd, indptr, indices,
                    fill):
    """Counts (fill=False) or writes (fill=True) the closing-region points of each grasp."""
    n_grasps = poses.shape[0]
    ny, nz = dims[1], dims[2]
    counts = np.zeros(n_grasps, np.int64)
    for n in prange(n_grasps):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        c = 0
        start = indptr[n] if fill else 0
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
                    if fill:
                        indices[start + c] = order[k]
                    c += 1
        if fill:
            indices[start:start + c] = np.sort(indices[start:start + c])
        counts[n] = c
    return counts


def closing_region_points(points_F, poses_FG: np.ndarray, hand: HandGeometry
                          ) -> tuple[np.ndarray, np.ndarray]:
    """The points inside each grasp's closing region (fingers fully open), as CSR.

    Args:
      points_F: (M, 3) points in frame F (metres), or a :class:`PointGrid` of them.
      poses_FG: (N, 4, 4) or (4, 4) grasp poses X_FG.
      hand: the hand geometry.
    Returns:
      ``(indptr, indices)``: (N + 1,) int64 offsets and int64 indices into ``points_F`` (the
      original order), ascending per grasp; grasp n's points are
      ``points_F[indices[indptr[n]:indptr[n + 1]]]``.
    """
    grid = as_grid(points_F)
    poses = as_poses(poses_FG)
    n = len(poses)
    if n == 0 or len(grid) == 0:
        return np.zeros(n + 1, np.int64), np.zeros(0, np.int64)
    args = (grid.points, grid.order, grid.origin, grid.cell_size, grid.dims, grid.cell_start,
            poses, 0.5 * hand.max_aperture, 0.5 * hand.hand_height, 0.5 * hand.finger_depth)
    indptr = np.zeros(n + 1, np.int64)
    counts = _closing_kernel(*args, indptr, np.zeros(0, np.int64), False)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(indptr[-1], np.int64)
    _closing_kernel(*args, indptr, indices, True)
    return indptr, indices


@njit(cache=True, parallel=True)
def _closing_any_kernel(pts, selected, origin, cs, dims, cell_start, poses, a, hh, fd):
    n_grasps = poses.shape[0]
    ny, nz = dims[1], dims[2]
    out = np.zeros(n_grasps, np.bool_)
    for n in prange(n_grasps):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        found = False
        for ix in range(rg[0], rg[1] + 1):
            if found:
                break
            for iy in range(rg[2], rg[3] + 1):
                if found:
                    break
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    if not selected[k]:
                        continue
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
                    if abs(y) <= a:
                        found = True
                        break
        out[n] = found
    return out


def closing_region_any(points_F, poses_FG: np.ndarray, hand: HandGeometry,
                       point_mask: np.ndarray | None = None) -> np.ndarray:
    """Whether each grasp's closing region (fingers fully open) holds any selected point.

    Args:
      points_F: (M, 3) points in frame F (metres), or a :class:`PointGrid` of them.
      poses_FG: (N, 4, 4) or (4, 4) grasp poses X_FG.
      hand: the hand geometry.
      point_mask: (M,) bool over the points in their original order (None: all), for instance
        "belongs to another object". Stops at the first point found, so it is cheaper than
        :func:`closing_region_points` when only existence matters.
    Returns:
      (N,) bool.
    """
    grid = as_grid(points_F)
    poses = as_poses(poses_FG)
    n = len(poses)
    if n == 0 or len(grid) == 0:
        return np.zeros(n, bool)
    if point_mask is None:
        selected = np.ones(len(grid), np.bool_)
    else:
        point_mask = np.asarray(point_mask, dtype=bool).reshape(-1)
        if len(point_mask) != len(grid):
            raise ValueError(f"closing_region_any: {len(grid)} points but a mask of {len(point_mask)}")
        selected = np.ascontiguousarray(point_mask[grid.order])
    return _closing_any_kernel(grid.points, selected, grid.origin, grid.cell_size, grid.dims,
                               grid.cell_start, poses, 0.5 * hand.max_aperture,
                               0.5 * hand.hand_height, 0.5 * hand.finger_depth)


#: Sides of the polygon that stands in for a cylindrical body part's circles in
#: :func:`hand_corners_G`; circumscribed, so it reaches at most r (1 / cos(pi / n) - 1) further
#: out than the circle (0.7 mm for the 2F-85's 37.5 mm chassis).
CYLINDER_SIDES = 16


def hand_corners_G(hand: HandGeometry, *, body: bool = True) -> np.ndarray:
    """(K, 3) corners in G of the fully open hand's solids, metres.

    The lowest of these in the world bounds the hand from below (used for table checks):
    8 corners of the box |x| <= h/2, |y| <= D/2, |z| <= d/2 covering both fingers, 8 of the
    palm, and with ``body`` 8 of each body box and the vertices of a prism circumscribing each
    body cylinder (:data:`CYLINDER_SIDES` sides; K = 16 without body parts).
    """
    hh, od, fd = 0.5 * hand.hand_height, 0.5 * hand.outer_diameter, 0.5 * hand.finger_depth
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    out = [s * [hh, od, fd], s * [hh, od, 0.5 * hand.palm_depth] + [0.0, 0.0, -fd - 0.5 * hand.palm_depth]]
    for p in hand.body if body else ():
        h = p.half_extents
        if p.shape == "box":
            out.append(s * h + p.center)
            continue
        angle = 2.0 * np.pi * np.arange(CYLINDER_SIDES) / CYLINDER_SIDES
        r = h[0] / np.cos(np.pi / CYLINDER_SIDES)
        ring = np.stack([r * np.cos(angle), r * np.sin(angle), np.zeros_like(angle)], axis=1)
        out += [ring + p.center + [0.0, 0.0, -h[2]], ring + p.center + [0.0, 0.0, h[2]]]
    return np.concatenate(out)


def lowest_height(poses_FG: np.ndarray, hand: HandGeometry, up_F=(0.0, 0.0, 1.0), *,
                  body: bool = True) -> np.ndarray:
    """(N,) height along ``up_F`` of the lowest corner of each open hand (fingers, palm and,
    with ``body``, the body parts: :func:`hand_corners_G`): the selection's and
    ``stack.detect``'s table checks."""
    P = np.asarray(poses_FG, float).reshape(-1, 4, 4)
    pts = np.einsum("nij,kj->nki", P[:, :3, :3], hand_corners_G(hand, body=body)) + P[:, None, :3, 3]
    return (pts @ np.asarray(up_F, float)).min(axis=1)


__all__ = ["CYLINDER_SIDES", "HandMasks", "PointGrid", "as_grid", "body_collides", "body_parts_array",
           "closing_region_any", "closing_region_points",
           "finger_inner_half_width", "hand_collides", "hand_corners_G", "lowest_height", "points_in_hand"]
