"""Surface normals of a cloud, from the covariance of each point's neighbours.

GPD's normal estimate (PCL ``NormalEstimationOMP`` with a radius, flipped towards the view
point): for each query point, the covariance of the cloud points within ``radius``; its
smallest-eigenvalue eigenvector, oriented so that ``n . (viewpoint - p) >= 0`` (one seen
edge-on by its largest component, :func:`face_viewpoint`). Points with fewer
than 3 neighbours get no normal. The neighbourhood sums run in numba over a
:class:`stack.geometry.hand_collision.PointGrid`; GPD's local frames
(:func:`stack.detection.gpd.estimate_local_frames`) reuse the same kernels. GC's images and
the network inputs take their normals from here (:func:`stack.detection.descriptors.cloud_normals`).

Units: metres; frames as the points'.
"""
from __future__ import annotations

import ctypes

import numpy as np
from numba import njit, prange
from numba.extending import get_cython_function_address

from stack.geometry.hand_collision import PointGrid

# LAPACK's dsyevd, the routine behind numpy.linalg.eigh, from scipy's Cython export (scipy's
# OpenBLAS, the same bits as numpy's on the tests' covariances), to call from numba kernels;
# passed to them as an argument so that numba can cache them.
_DSYEVD = ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * 11))(
    get_cython_function_address("scipy.linalg.cython_lapack", "dsyevd"))
_EIG_CHUNK = 64   # queries per task of the parallel normals kernel (one LAPACK workspace each)

# Neighbourhood kernels on a PointGrid (points in grid order).


@njit(cache=True)
def _cube_cells(q, r, origin, cs, dims):
    """Cell index ranges (lo, hi per axis) covering the cube |p - q|_inf <= r, clipped; an
    axis that misses the grid gets the empty range (0, -1)."""
    out = np.empty(6, np.int64)
    for i in range(3):
        lo = int(np.floor((q[i] - r - origin[i]) / cs))
        hi = int(np.floor((q[i] + r - origin[i]) / cs))
        if lo < 0:
            lo = 0
        if hi > dims[i] - 1:
            hi = dims[i] - 1
        if lo > hi:
            lo = 0
            hi = -1
        out[2 * i] = lo
        out[2 * i + 1] = hi
    return out


@njit(inline="always")
def _moments_at(pts, origin, cs, dims, cell_start, q, radius):
    """The count and the sums of v, v v^T (upper triangle), v = p - q, over the grid points p
    with |p - q| <= radius, visited in grid order: :func:`_moments_kernel`'s sums, in its
    order (so the same bits)."""
    ny, nz = dims[1], dims[2]
    r2 = radius * radius
    qx, qy, qz = q[0], q[1], q[2]
    rg = _cube_cells(q, radius, origin, cs, dims)
    c = 0
    ax = ay = az = 0.0
    axx = axy = axz = ayy = ayz = azz = 0.0
    for ix in range(rg[0], rg[1] + 1):
        for iy in range(rg[2], rg[3] + 1):
            base = (ix * ny + iy) * nz
            for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                dx = pts[k, 0] - qx
                dy = pts[k, 1] - qy
                dz = pts[k, 2] - qz
                if dx * dx + dy * dy + dz * dz > r2:
                    continue
                c += 1
                ax += dx
                ay += dy
                az += dz
                axx += dx * dx
                axy += dx * dy
                axz += dx * dz
                ayy += dy * dy
                ayz += dy * dz
                azz += dz * dz
    return c, ax, ay, az, axx, axy, axz, ayy, ayz, azz


@njit(cache=True, parallel=True)
def _moments_kernel(pts, origin, cs, dims, cell_start, queries, radius, values, use_values):
    """Per query q, over the grid points p with |p - q| <= radius: the count, and the first
    and second moments of v, where v = values[p] (use_values) or v = p - q."""
    n_q = queries.shape[0]
    ny, nz = dims[1], dims[2]
    count = np.zeros(n_q, np.int64)
    s1 = np.zeros((n_q, 3))
    s2 = np.zeros((n_q, 3, 3))
    r2 = radius * radius
    for i in prange(n_q):
        qx, qy, qz = queries[i, 0], queries[i, 1], queries[i, 2]
        rg = _cube_cells(queries[i], radius, origin, cs, dims)
        c = 0
        ax = ay = az = 0.0
        axx = axy = axz = ayy = ayz = azz = 0.0
        for ix in range(rg[0], rg[1] + 1):
            for iy in range(rg[2], rg[3] + 1):
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - qx
                    dy = pts[k, 1] - qy
                    dz = pts[k, 2] - qz
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    if use_values:
                        dx = values[k, 0]
                        dy = values[k, 1]
                        dz = values[k, 2]
                    c += 1
                    ax += dx
                    ay += dy
                    az += dz
                    axx += dx * dx
                    axy += dx * dy
                    axz += dx * dz
                    ayy += dy * dy
                    ayz += dy * dz
                    azz += dz * dz
        count[i] = c
        s1[i, 0] = ax
        s1[i, 1] = ay
        s1[i, 2] = az
        s2[i, 0, 0] = axx
        s2[i, 0, 1] = s2[i, 1, 0] = axy
        s2[i, 0, 2] = s2[i, 2, 0] = axz
        s2[i, 1, 1] = ayy
        s2[i, 1, 2] = s2[i, 2, 1] = ayz
        s2[i, 2, 2] = azz
    return count, s1, s2


@njit(cache=True, parallel=True)
def _normals_kernel(pts, origin, cs, dims, cell_start, queries, radius, min_count, dsyevd, vec, count):
    """Per query with at least ``min_count`` neighbours: ``vec``, the smallest-eigenvalue
    eigenvector of the neighbours' covariance, by LAPACK's dsyevd as numpy.linalg.eigh runs
    it (lower triangle, column-major, the workspace it asks for), the covariance in the
    arithmetic of :func:`estimate_normals_reference`; zero elsewhere. ``count[i]``: the
    neighbours; -1 where dsyevd failed."""
    n_q = queries.shape[0]
    for chunk in prange((n_q + _EIG_CHUNK - 1) // _EIG_CHUNK):
        flags = np.array([86, 76], np.uint8)              # "V" (vectors), "L" (lower)
        ints = np.array([3, 3, -1, -1, 0], np.int32)      # n, lda, lwork, liwork, info
        a = np.zeros(9)
        w = np.empty(3)
        work = np.empty(1)
        iwork = np.empty(1, np.int32)
        dsyevd(flags[0:].ctypes, flags[1:].ctypes, ints[0:].ctypes, a.ctypes, ints[1:].ctypes, w.ctypes,
               work.ctypes, ints[2:].ctypes, iwork.ctypes, ints[3:].ctypes, ints[4:].ctypes)
        ints[2] = np.int32(work[0])
        ints[3] = iwork[0]
        work = np.empty(ints[2])
        iwork = np.empty(ints[3], np.int32)
        for i in range(chunk * _EIG_CHUNK, min(n_q, (chunk + 1) * _EIG_CHUNK)):
            c, ax, ay, az, axx, axy, axz, ayy, ayz, azz = _moments_at(
                pts, origin, cs, dims, cell_start, queries[i], radius)
            count[i] = c
            vec[i, 0] = vec[i, 1] = vec[i, 2] = 0.0
            if c < min_count:
                continue
            cf = float(max(c, 1))
            mx, my, mz = ax / cf, ay / cf, az / cf
            a[0] = axx / cf - mx * mx
            a[1] = a[3] = axy / cf - mx * my
            a[2] = a[6] = axz / cf - mx * mz
            a[4] = ayy / cf - my * my
            a[5] = a[7] = ayz / cf - my * mz
            a[8] = azz / cf - mz * mz
            ints[4] = 0
            dsyevd(flags[0:].ctypes, flags[1:].ctypes, ints[0:].ctypes, a.ctypes, ints[1:].ctypes,
                   w.ctypes, work.ctypes, ints[2:].ctypes, iwork.ctypes, ints[3:].ctypes, ints[4:].ctypes)
            if ints[4] != 0:
                count[i] = -1
                continue
            vec[i, 0] = a[0]
            vec[i, 1] = a[1]
            vec[i, 2] = a[2]


def _grid_of(points_or_grid) -> PointGrid:
    return points_or_grid if isinstance(points_or_grid, PointGrid) else PointGrid.build(points_or_grid)


def _grid_args(grid: PointGrid):
    return grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start


#: A normal within this angle's sine of perpendicular to the view ray faces neither way.
EDGE_ON_SINE = 1e-9


def face_viewpoint(normals: np.ndarray, to_view: np.ndarray) -> np.ndarray:
    """(Q, 3) unit ``normals`` flipped to face the viewpoint, ``n . to_view >= 0``.

    An eigenvector's sign is LAPACK's choice, and two builds (numpy's and scipy's, on an
    AVX-512 CPU) choose differently. A normal seen edge-on, perpendicular to the view ray
    within :data:`EDGE_ON_SINE`, has no side to face, so its sign is set by the normal alone:
    its largest component (the first of equal ones) is made positive. Either way ``n`` and
    ``-n`` give the same result."""
    n = np.asarray(normals, float)
    v = np.asarray(to_view, float)
    dot = np.einsum("ij,ij->i", n, v)
    edge_on = np.abs(dot) <= EDGE_ON_SINE * np.linalg.norm(v, axis=1)
    lead = n[np.arange(len(n)), np.argmax(np.abs(n), axis=1)]
    flip = np.where(edge_on, lead < 0, dot < 0)
    return np.where(flip[:, None], -n, n)


def estimate_normals(points_C, radius: float, *, query_points=None, viewpoint_C=(0.0, 0.0, 0.0),
                     min_neighbours: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Surface normals from the covariance of the points within ``radius``.

    Args:
      points_C: (M, 3) finite points in C (metres), or a :class:`PointGrid` of them.
      radius: neighbourhood radius, metres.
      query_points: (Q, 3) where to estimate (default: every point of the cloud, in the order
        given; a PointGrid's own point order if a grid was passed).
      viewpoint_C: the camera position in C; each normal is flipped to face it,
        ``n . (viewpoint - q) >= 0`` (:func:`face_viewpoint`; one seen edge-on by a rule of its own).
      min_neighbours: fewer cloud points within ``radius`` (the query point included when it
        is a cloud point) give no normal.
    Returns:
      ``(normals, ok)``: (Q, 3) unit normals (zero where not ok) and (Q,) bool.

    One numba kernel parallel over the queries: the neighbourhood sums, the covariance and
    its eigenvectors (LAPACK's dsyevd, as numpy.linalg.eigh calls it), bit for bit those of
    :func:`estimate_normals_reference`.
    """
    grid = _grid_of(points_C)
    if query_points is not None:
        queries = np.asarray(query_points, float)
    else:
        queries = grid.points if isinstance(points_C, PointGrid) else np.asarray(points_C, float)
    queries = np.ascontiguousarray(queries.reshape(-1, 3))
    if len(queries) == 0 or len(grid) == 0:
        return np.zeros((len(queries), 3)), np.zeros(len(queries), bool)
    min_count = max(int(min_neighbours), 3)
    normals = np.empty((len(queries), 3))
    count = np.empty(len(queries), np.int64)
    _normals_kernel(*_grid_args(grid), queries, float(radius), min_count, _DSYEVD, normals, count)
    if (count < 0).any():
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    ok = count >= min_count
    normals = face_viewpoint(normals, np.asarray(viewpoint_C, float).reshape(3) - queries)
    normals[~ok] = 0.0
    return normals, ok


def estimate_normals_reference(points_C, radius: float, *, query_points=None, viewpoint_C=(0.0, 0.0, 0.0),
                               min_neighbours: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """:func:`estimate_normals` with the sums by :func:`_moments_kernel` and the
    eigenvectors by ``numpy.linalg.eigh``, as before (the reference path)."""
    grid = _grid_of(points_C)
    if query_points is not None:
        queries = np.asarray(query_points, float)
    else:
        queries = grid.points if isinstance(points_C, PointGrid) else np.asarray(points_C, float)
    queries = np.ascontiguousarray(queries.reshape(-1, 3))
    if len(queries) == 0 or len(grid) == 0:
        return np.zeros((len(queries), 3)), np.zeros(len(queries), bool)
    count, s1, s2 = _moments_kernel(*_grid_args(grid), queries, float(radius), np.zeros((1, 3)), False)
    ok = count >= max(int(min_neighbours), 3)
    c = np.maximum(count, 1).astype(float)
    mean = s1 / c[:, None]
    cov = s2 / c[:, None, None] - mean[:, :, None] * mean[:, None, :]
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    normals = face_viewpoint(normals, np.asarray(viewpoint_C, float).reshape(3) - queries)
    normals[~ok] = 0.0
    return normals, ok
