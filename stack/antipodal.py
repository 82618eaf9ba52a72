"""Ground-truth antipodal labels for parallel-jaw grasps on points with surface normals.

The label (DESIGN.md, "Ground truth") is the paper's: a grasp is positive iff the hand is
collision-free and the grasp is antipodal under soft contacts. Here, for a grasp pose X_FG
(frames and boxes of :mod:`stack.hand` / :mod:`stack.hand_collision`; +z_G approach, +y_G
closing, left finger on the -y side):

  1. collision-free: no point inside either finger (fully open) or the palm;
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
kernel over grasps (parallel), each visiting only the grid cells near its hand
(:class:`stack.hand_collision.PointGrid`).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import trimesh
from numba import njit, prange

from stack.hand import HandGeometry
from stack.hand_collision import PointGrid, as_poses, _cell_ranges, _hand_bounds

DEFAULT_FRICTION_COEFFICIENT = 0.5
DEFAULT_CONTACT_DISTANCE = 0.003   # m
DEFAULT_MIN_POINTS = 2
DEFAULT_SURFACE_SPACING = 0.0015   # m, mean spacing of mesh surface samples


@dataclasses.dataclass
class AntipodalResult:
    """Per-grasp outcome of :func:`antipodal_check`; every array has length N.

    Attributes:
      labels: bool, the ground-truth label (all of the conditions below).
      collision: bool, a point lies inside a finger (fully open) or the palm.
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


@njit(cache=True, parallel=True)
def _antipodal_kernel(pts, nrm, origin, cs, dims, cell_start, poses, a, fw, hh, fd, pd, od2,
                      cos_cone, contact_distance, min_points, unoriented, check_collision, out_f,
                      out_i):
    """out_f[n] = (width, y_center); out_i[n] = (collision, num_closing, left_ok, right_ok)."""
    n_grasps = poses.shape[0]
    ny, nz = dims[1], dims[2]
    for n in prange(n_grasps):
        R = poses[n, :3, :3]
        t = poses[n, :3, 3]
        bz, bx, by, bhz = _hand_bounds(a, fw, hh, fd, pd, od2, 0.0)
        if check_collision:
            rg = _cell_ranges(R, t, 0.0, 0.0, bz, bx, by, bhz, origin, cs, dims)
        else:
            rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        # Pass 1: collision and the closing-region extremes along y.
        hit = False
        count = 0
        y_min = np.inf
        y_max = -np.inf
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
                    if abs(x) > hh:
                        continue
                    z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    if z < -fd - pd or z > fd:
                        continue
                    y = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
                    ay = abs(y)
                    if z >= -fd and ay <= a:
                        count += 1
                        if y < y_min:
                            y_min = y
                        if y > y_max:
                            y_max = y
                    if check_collision and ((z <= -fd and ay <= od2)
                                            or (ay >= a and ay <= a + fw and z >= -fd)):
                        hit = True
                        break
        out_i[n, 0] = 1 if hit else 0
        out_i[n, 1] = count
        if count == 0:
            out_f[n, 0] = 0.0
            out_f[n, 1] = 0.0
            continue
        out_f[n, 0] = y_max - y_min
        out_f[n, 1] = 0.5 * (y_max + y_min)
        if hit or count < min_points:
            continue
        # Pass 2: friction cones at the contact candidates, only over the closing region.
        rg = _cell_ranges(R, t, 0.0, 0.0, 0.0, hh, a, fd, origin, cs, dims)
        left_ok = False
        right_ok = False
        y_left = y_min + contact_distance
        y_right = y_max - contact_distance
        for ix in range(rg[0], rg[1] + 1):
            if left_ok and right_ok:
                break
            for iy in range(rg[2], rg[3] + 1):
                if left_ok and right_ok:
                    break
                base = (ix * ny + iy) * nz
                for k in range(cell_start[base + rg[4]], cell_start[base + rg[5] + 1]):
                    dx = pts[k, 0] - t[0]
                    dy = pts[k, 1] - t[1]
                    dz = pts[k, 2] - t[2]
                    y = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
                    if y > y_left and y < y_right:
                        continue
                    x = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
                    if abs(x) > hh:
                        continue
                    z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    if abs(z) > fd or abs(y) > a:
                        continue
                    ny_G = R[0, 1] * nrm[k, 0] + R[1, 1] * nrm[k, 1] + R[2, 1] * nrm[k, 2]
                    if unoriented:
                        ny_G = abs(ny_G)
                        if ny_G >= cos_cone:
                            if y <= y_left:
                                left_ok = True
                            if y >= y_right:
                                right_ok = True
                    else:
                        if y <= y_left and -ny_G >= cos_cone:
                            left_ok = True
                        if y >= y_right and ny_G >= cos_cone:
                            right_ok = True
                    if left_ok and right_ok:
                        break
        out_i[n, 2] = 1 if left_ok else 0
        out_i[n, 3] = 1 if right_ok else 0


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
