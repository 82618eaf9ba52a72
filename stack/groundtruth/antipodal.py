"""Ground-truth antipodal labels for parallel-jaw grasps on points with surface normals.

The label (docs/DESIGN.md, "Ground truth") is the paper's: a grasp is positive iff the hand is
collision-free and the grasp is antipodal under soft contacts. Here, for a grasp pose X_FG
(frames and boxes of :mod:`stack.geometry.hand` / :mod:`stack.geometry.hand_collision`; +z_G approach, +y_G
closing, left finger on the -y side):

  1. collision-free: no point inside either finger (fully open), the palm or a part of the
     hand's body (:attr:`HandGeometry.body`, :func:`stack.geometry.hand_collision.body_collides`);
  2. the closing region (fully open) holds at least ``min_points`` points;
  3. closing the fingers, each stops at the outermost closing-region point on its side: the
     left finger at ``y_min``, the right finger at ``y_max`` (in G). The needed width
     ``y_max - y_min`` must be < ``max_aperture`` (always true once 1. holds: kept explicit);
  4. contact candidates are the closing-region points within ``contact_distance`` of each
     extreme (``y <= y_min + contact_distance`` on the left, ``y >= y_max - contact_distance``
     on the right); each side needs at least one candidate whose outward unit normal n lies in
     the friction cone about the closing axis: the left finger pushes along +y_G, so its
     contact needs ``-n . y_G >= cos(atan(mu))``; the right one ``n . y_G >= cos(atan(mu))``.

Defaults: friction coefficient mu = 0.5 (cone half-angle atan(0.5) = 26.57 deg), contact
distance 3 mm (twice the default 1.5 mm spacing of mesh samples, so a side always has some).

Points and normals are in any frame F (metres; normals unit, outward). The work is a numba
kernel over grasps (parallel), one pass per grasp over the grid cells that can meet its hand
(:class:`stack.geometry.hand_collision.PointGrid`; each column of cells clipped to the hand's box).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import trimesh
from numba import njit, prange

from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import PointGrid, as_poses, body_collides

DEFAULT_FRICTION_COEFFICIENT = 0.5
DEFAULT_CONTACT_DISTANCE = 0.003   # m
DEFAULT_MIN_POINTS = 2
DEFAULT_SURFACE_SPACING = 0.0015   # m, mean spacing of mesh surface samples


@dataclasses.dataclass
class AntipodalResult:
    """Per-grasp outcome of :func:`antipodal_check`; every array has length N.

    Attributes:
      labels: bool, the ground-truth label (all of the conditions below).
      collision: bool, a point lies inside a finger (fully open), the palm or the body.
      num_closing: int, number of points in the closing region.
      width: float, needed opening ``y_max - y_min`` (m) over the closing-region points
        (0 where there are none).
      y_center: float, ``(y_min + y_max) / 2`` in G (m): the shift along +y_G that would centre
        the grasp on its closing-region points (0 where there are none).
      left_ok, right_ok: bool, the side has a contact candidate inside the friction cone.
    """

    labels: np.ndarray
    collision: np.ndarray
    num_closing: np.ndarray
    width: np.ndarray
    y_center: np.ndarray
    left_ok: np.ndarray
    right_ok: np.ndarray


_PAD = 1e-9  # m, padding of the cell ranges (not of the hand's boxes)


@njit(cache=True, inline='always')
def _column_z_range(ux, uy, uz, uc, h, x0, x1, y0, y1, zlo, zhi):
    """Clips [zlo, zhi] to the z values (F) at which the column x in [x0, x1], y in [y0, y1]
    can meet the slab |u . p - uc| <= h (u = (ux, uy, uz) a unit axis of G in F); conservative
    (each slab on its own); returns lo > hi when the column misses the slab."""
    a0 = ux * x0
    a1 = ux * x1
    b0 = uy * y0
    b1 = uy * y1
    wlo = min(a0, a1) + min(b0, b1) - uc
    whi = max(a0, a1) + max(b0, b1) - uc
    if abs(uz) < 1e-12:
        if whi < -h or wlo > h:
            return 1.0, 0.0
        return zlo, zhi
    lo = (-h - whi) / uz
    hi = (h - wlo) / uz
    if uz < 0:
        lo, hi = hi, lo
    return max(lo, zlo), min(hi, zhi)


@njit(cache=True, parallel=True)
def _antipodal_kernel(pts, nrm, origin, cs, dims, cell_start, poses, a, fw, hh, fd, pd, od2,
                      cos_cone, contact_distance, min_points, unoriented, check_collision, out_f,
                      out_i):
    """out_f[n] = (width, y_center); out_i[n] = (collision, num_closing, left_ok, right_ok).

    One pass over the samples near each hand: the grid columns (ix, iy) under the F-frame
    box of the hand, each clipped in z to where it can meet the hand's box (three slabs in G),
    so about as many samples are visited as the hand's box holds. The contact test needs no
    second pass: the left finger has a candidate in its cone iff the smallest y among the
    closing-region samples whose normal is in the left cone (g_min) is <= y_min +
    contact_distance; the right one likewise with g_max >= y_max - contact_distance.
    """
    n_grasps = poses.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    zlo_hand = -fd - pd
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    for n in prange(n_grasps):
        r00 = poses[n, 0, 0]
        r01 = poses[n, 0, 1]
        r02 = poses[n, 0, 2]
        r10 = poses[n, 1, 0]
        r11 = poses[n, 1, 1]
        r12 = poses[n, 1, 2]
        r20 = poses[n, 2, 0]
        r21 = poses[n, 2, 1]
        r22 = poses[n, 2, 2]
        tx = poses[n, 0, 3]
        ty = poses[n, 1, 3]
        tz = poses[n, 2, 3]
        # The box to visit, in G: centre (0, 0, cz), half extents (hx, hy, hzz), padded by
        # _PAD so that rounding cannot drop a sample that lies on the hand's faces.
        if check_collision:
            cz = 0.5 * (zlo_hand + fd)
            hx = hh + _PAD
            hy = max(a + fw, od2) + _PAD
            hzz = 0.5 * (fd - zlo_hand) + _PAD
        else:
            cz = 0.0
            hx = hh + _PAD
            hy = a + _PAD
            hzz = fd + _PAD
        c0 = tx + r02 * cz
        c1 = ty + r12 * cz
        c2 = tz + r22 * cz
        ex = abs(r00) * hx + abs(r01) * hy + abs(r02) * hzz
        ey = abs(r10) * hx + abs(r11) * hy + abs(r12) * hzz
        ez = abs(r20) * hx + abs(r21) * hy + abs(r22) * hzz
        uc0 = r00 * c0 + r10 * c1 + r20 * c2
        uc1 = r01 * c0 + r11 * c1 + r21 * c2
        uc2 = r02 * c0 + r12 * c1 + r22 * c2
        ix0 = max(int(math.floor((c0 - ex - ox) / cs)), 0)
        ix1 = min(int(math.floor((c0 + ex - ox) / cs)), nx - 1)
        iy0 = max(int(math.floor((c1 - ey - oy) / cs)), 0)
        iy1 = min(int(math.floor((c1 + ey - oy) / cs)), ny - 1)
        zmin_box = c2 - ez
        zmax_box = c2 + ez
        hit = False
        count = 0
        y_min = np.inf
        y_max = -np.inf
        g_min = np.inf
        g_max = -np.inf
        a_fw = a + fw
        for ix in range(ix0, ix1 + 1):
            if hit:
                break
            x0 = ox + ix * cs - _PAD
            x1 = x0 + cs + 2.0 * _PAD
            for iy in range(iy0, iy1 + 1):
                y0 = oy + iy * cs - _PAD
                y1 = y0 + cs + 2.0 * _PAD
                zl, zh = _column_z_range(r00, r10, r20, uc0, hx, x0, x1, y0, y1, zmin_box, zmax_box)
                if zl > zh:
                    continue
                zl, zh = _column_z_range(r01, r11, r21, uc1, hy, x0, x1, y0, y1, zl, zh)
                if zl > zh:
                    continue
                zl, zh = _column_z_range(r02, r12, r22, uc2, hzz, x0, x1, y0, y1, zl, zh)
                if zl > zh:
                    continue
                iz0 = max(int(math.floor((zl - oz) / cs)), 0)
                iz1 = min(int(math.floor((zh - oz) / cs)), nz - 1)
                if iz0 > iz1:
                    continue
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + iz0], cell_start[base + iz1 + 1]):
                    px = pts[k, 0] - tx
                    py = pts[k, 1] - ty
                    pz = pts[k, 2] - tz
                    x = r00 * px + r10 * py + r20 * pz
                    if abs(x) > hh:
                        continue
                    z = r02 * px + r12 * py + r22 * pz
                    if z < zlo_hand or z > fd:
                        continue
                    y = r01 * px + r11 * py + r21 * pz
                    ay = abs(y)
                    if z >= -fd and ay <= a:
                        count += 1
                        y_min = min(y_min, y)
                        y_max = max(y_max, y)
                        nyg = r01 * nrm[k, 0] + r11 * nrm[k, 1] + r21 * nrm[k, 2]
                        if unoriented:
                            nyg = abs(nyg)
                            if nyg >= cos_cone:
                                g_min = min(g_min, y)
                                g_max = max(g_max, y)
                        else:
                            if -nyg >= cos_cone:
                                g_min = min(g_min, y)
                            if nyg >= cos_cone:
                                g_max = max(g_max, y)
                    if check_collision and ((z <= -fd and ay <= od2)
                                            or (ay >= a and ay <= a_fw and z >= -fd)):
                        hit = True
                        break
                if hit:
                    break
        out_i[n, 0] = 1 if hit else 0
        out_i[n, 1] = count
        out_i[n, 2] = 0
        out_i[n, 3] = 0
        if count == 0:
            out_f[n, 0] = 0.0
            out_f[n, 1] = 0.0
            continue
        out_f[n, 0] = y_max - y_min
        out_f[n, 1] = 0.5 * (y_max + y_min)
        if hit or count < min_points:
            continue
        out_i[n, 2] = 1 if g_min <= y_min + contact_distance else 0
        out_i[n, 3] = 1 if g_max >= y_max - contact_distance else 0


def antipodal_check(points_F, normals_F: np.ndarray, poses_FG: np.ndarray,
                    hand: HandGeometry, *,
                    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                    contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                    min_points: int = DEFAULT_MIN_POINTS,
                    check_collision: bool = True,
                    unoriented_normals: bool = False,
                    grid: PointGrid | None = None) -> AntipodalResult:
    """Antipodal and collision test of N grasps on a point set, with the details.

    Args:
      points_F: (M, 3) points in frame F (metres); ignored when ``grid`` is given.
      normals_F: (M, 3) their outward surface normals in F (normalised here), in the order of
        ``points_F`` (the order the grid was built from).
      poses_FG: (N, 4, 4) or (4, 4) grasp poses X_FG.
      hand: the hand geometry (fingers fully open for the collision and closing region).
      friction_coefficient: mu; the friction cone's half-angle is atan(mu).
      contact_distance: points within this distance (m, along y_G) of a finger's extreme
        closing-region point are that finger's contact candidates.
      min_points: fewer closing-region points than this is a negative.
      check_collision: False skips condition 1 (the caller has checked collisions, perhaps
        against more points than these).
      unoriented_normals: True ignores the normals' sign (for clouds whose normals may point
        inwards); a candidate then qualifies if ``|n . y_G| >= cos(atan(mu))``.
      grid: a PointGrid built from ``points_F`` to reuse; built here if None.
    Returns:
      AntipodalResult (labels and the reasons behind them).
    """
    poses = as_poses(poses_FG)
    n = len(poses)
    if grid is None:
        grid = PointGrid.build(points_F)
    nrm = np.asarray(normals_F, dtype=float).reshape(-1, 3)
    if len(nrm) != len(grid):
        raise ValueError(f"antipodal_check: {len(grid)} points but {len(nrm)} normals")
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    nrm = np.ascontiguousarray(nrm[grid.order])
    out_f = np.zeros((n, 2))
    out_i = np.zeros((n, 4), np.int64)
    if n and len(grid):
        _antipodal_kernel(grid.points, nrm, grid.origin, grid.cell_size, grid.dims,
                          grid.cell_start, poses, 0.5 * hand.max_aperture, hand.finger_width,
                          0.5 * hand.hand_height, 0.5 * hand.finger_depth, hand.palm_depth,
                          0.5 * hand.outer_diameter,
                          math.cos(math.atan(friction_coefficient)), float(contact_distance),
                          int(min_points), bool(unoriented_normals), bool(check_collision),
                          out_f, out_i)
    collision = out_i[:, 0].astype(bool)
    if check_collision and hand.body and n and len(grid):
        collision |= body_collides(grid, poses, hand, todo=~collision)
    num_closing = out_i[:, 1]
    left_ok = out_i[:, 2].astype(bool)
    right_ok = out_i[:, 3].astype(bool)
    width = out_f[:, 0]
    labels = (~collision & (num_closing >= min_points) & (width < hand.max_aperture)
              & left_ok & right_ok)
    return AntipodalResult(labels, collision, num_closing, width, out_f[:, 1], left_ok, right_ok)


def antipodal_labels(points_F, normals_F: np.ndarray, poses_FG: np.ndarray, hand: HandGeometry,
                     *, friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                     contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                     min_points: int = DEFAULT_MIN_POINTS, check_collision: bool = True,
                     unoriented_normals: bool = False,
                     grid: PointGrid | None = None) -> np.ndarray:
    """(N,) bool ground-truth labels: collision-free and antipodal (see the module docstring).

    Arguments as :func:`antipodal_check` (points and normals in F, metres; poses X_FG).
    """
    return antipodal_check(points_F, normals_F, poses_FG, hand,
                           friction_coefficient=friction_coefficient,
                           contact_distance=contact_distance, min_points=min_points,
                           check_collision=check_collision,
                           unoriented_normals=unoriented_normals, grid=grid).labels


# --------------------------------------------------------------------------------------------
# Mesh surfaces.


def sample_surface(mesh: trimesh.Trimesh, spacing: float = DEFAULT_SURFACE_SPACING,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points on a mesh surface at about one per ``spacing**2`` of area, with face normals.

    Stratified by face: face f gets ``floor(area_f / spacing**2)`` points plus one more with
    probability equal to the remainder, each uniform on the triangle, so small faces are not
    starved and the count is close to ``area / spacing**2``. Deterministic for a seed.

    Args:
      mesh: the surface, in its own frame O (metres); face normals taken as outward.
      spacing: mean distance between neighbouring samples (m).
      seed: random seed.
    Returns:
      ``(points_O, normals_O)``, each (K, 3), in the mesh's frame.
    """
    rng = np.random.default_rng(seed)
    tris = np.asarray(mesh.triangles, dtype=float)
    areas = np.asarray(mesh.area_faces, dtype=float)
    expected = areas / spacing ** 2
    counts = np.floor(expected).astype(np.int64)
    counts += rng.random(len(areas)) < (expected - counts)
    face = np.repeat(np.arange(len(areas)), counts)
    u, v = rng.random((2, len(face)))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    t = tris[face]
    points = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    normals = np.asarray(mesh.face_normals, dtype=float)[face]
    return points, normals


def transform_points(X_FO: np.ndarray, points_O: np.ndarray, normals_O: np.ndarray | None = None):
    """Points (and normals, rotated only) from frame O to F given X_FO (4x4)."""
    X = np.asarray(X_FO, dtype=float)
    points_F = points_O @ X[:3, :3].T + X[:3, 3]
    if normals_O is None:
        return points_F
    return points_F, normals_O @ X[:3, :3].T


def antipodal_labels_from_mesh(mesh: trimesh.Trimesh, X_FO: np.ndarray, poses_FG: np.ndarray,
                               hand: HandGeometry, *, spacing: float = DEFAULT_SURFACE_SPACING,
                               seed: int = 0, **kwargs) -> np.ndarray:
    """(N,) bool labels of grasps X_FG on a mesh posed at X_FO (4x4), from dense samples.

    The surface is sampled by :func:`sample_surface` (``spacing`` m, ``seed``), moved into F,
    and labelled by :func:`antipodal_labels`; ``kwargs`` go to it (friction_coefficient,
    contact_distance, min_points, check_collision).
    """
    points_O, normals_O = sample_surface(mesh, spacing, seed)
    points_F, normals_F = transform_points(X_FO, points_O, normals_O)
    return antipodal_labels(points_F, normals_F, poses_FG, hand, **kwargs)


__all__ = ["AntipodalResult", "antipodal_check", "antipodal_labels", "antipodal_labels_from_mesh",
           "sample_surface", "transform_points", "DEFAULT_FRICTION_COEFFICIENT",
           "DEFAULT_CONTACT_DISTANCE"]
