"""The table under the objects: a plane fitted to a cloud by RANSAC, and the frame it defines.

A plane is ``n . p + d = 0`` with a unit normal ``n``, both in the cloud's frame (the camera
frame C for :func:`fit_table_plane`). The normal points to the camera's side (``d > 0``: the
camera's origin lies above the plane), so ``n . p + d`` is a point's height above it.

:func:`fit_table_plane` finds planes one after another (RANSAC on a seeded subsample, the
inliers refined by least squares on the whole cloud, then taken out) and keeps the table: of
the planes with points above them (objects), the largest; a plane farther from the camera that
holds at least ``farther_fraction`` (half) of its inliers wins instead, so the top of a large
box seen beside a small patch of table is not taken for the table. A plane with nothing above
it is no table (an empty scene, or the floor beyond it seen alone).
"""
from __future__ import annotations

import dataclasses

import numpy as np


class PlaneError(ValueError):
    """No table plane in a cloud; the message says why."""


@dataclasses.dataclass(frozen=True)
class Plane:
    """``normal . p + offset = 0`` in the frame of the cloud it was fitted to.

    Attributes:
      normal: (3,) unit normal, pointing to the camera's side (the origin's).
      offset: the origin's height above the plane, metres (> 0 for a fitted plane).
      inliers: points within the fit's distance of the plane.
      above: points higher than the fit's ``min_height`` above it.
    """

    normal: np.ndarray
    offset: float
    inliers: int = 0
    above: int = 0

    def heights(self, points: np.ndarray) -> np.ndarray:
        """(M,) signed heights of points above the plane, metres."""
        return np.asarray(points, float) @ self.normal + self.offset

    def frame(self) -> np.ndarray:
        """X_FT: the 4x4 pose of a table frame T in the plane's frame F.

        z_T is the normal, the origin is the foot of F's origin on the plane, x_T is F's x
        axis laid onto the plane (F's y axis when x is too close to the normal), y_T = z_T x
        x_T. A point's z in T is its height above the plane.
        """
        z = np.asarray(self.normal, float)
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
        if np.linalg.norm(x) < 0.1:
            x = np.array([0.0, 1.0, 0.0]) - z[1] * z
        x /= np.linalg.norm(x)
        X = np.eye(4)
        X[:3, 0], X[:3, 1], X[:3, 2] = x, np.cross(z, x), z
        X[:3, 3] = -self.offset * z
        return X

    def transformed(self, X_AF: np.ndarray) -> Plane:
        """The same plane expressed in frame A, given X_AF (a rigid 4x4)."""
        X = np.asarray(X_AF, float)
        n_A = X[:3, :3] @ self.normal
        return Plane(n_A, float(self.offset - n_A @ X[:3, 3]), self.inliers, self.above)

    def to_dict(self) -> dict:
        return {"normal": [float(v) for v in self.normal], "offset": float(self.offset),
                "inliers": int(self.inliers), "above": int(self.above)}


def plane_from_height(X_WF: np.ndarray, z: float) -> Plane:
    """The horizontal plane ``z_W = z`` expressed in frame F (for a table given by its height)."""
    X = np.asarray(X_WF, float)
    return Plane(np.array([0.0, 0.0, 1.0]), -float(z)).transformed(np.linalg.inv(X))


def _ransac(points: np.ndarray, distance: float, iterations: int,
            rng: np.random.Generator) -> tuple[np.ndarray, float] | None:
    """The plane (normal, offset) through three of ``points`` with the most inliers."""
    n = len(points)
    if n < 3:
        return None
    tri = points[rng.integers(0, n, size=(iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    if not ok.any():
        return None
    normals = normals[ok] / norm[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    counts = np.zeros(len(normals), np.int64)
    for start in range(0, len(normals), 64):  # (64, n) distances at a time
        sl = slice(start, start + 64)
        counts[sl] = (np.abs(points @ normals[sl].T + offsets[sl]) <= distance).sum(axis=0)
    best = int(np.argmax(counts))
    return normals[best], float(offsets[best])


def _refine(points: np.ndarray, normal: np.ndarray, offset: float, distance: float,
            rounds: int = 3) -> tuple[np.ndarray, float, np.ndarray]:
    """Least-squares refit on the inliers (a few rounds); (normal, offset, inlier mask)."""
    mask = np.abs(points @ normal + offset) <= distance
    for _ in range(rounds):
        if mask.sum() < 3:
            break
        q = points[mask]
        c = q.mean(axis=0)
        _, vecs = np.linalg.eigh(np.cov(q, rowvar=False))  # the least spread: the normal
        n = vecs[:, 0] * (1.0 if vecs[:, 0] @ normal >= 0 else -1.0)
        normal, offset = n, float(-n @ c)
        mask = np.abs(points @ normal + offset) <= distance
    return normal, offset, mask


def fit_table_plane(points: np.ndarray, *, distance: float = 0.005, min_height: float = 0.01,
                    min_above: int = 20, max_planes: int = 4, min_fraction: float = 0.05,
                    farther_fraction: float = 0.5, iterations: int = 300,
                    sample_size: int = 4000, fit_size: int = 30_000, seed: int = 0) -> Plane:
    """The table plane of a single-view cloud (module docstring), in the cloud's frame.

    Args:
      points: (M, 3) finite points, seen from the frame's origin (the camera), metres.
      distance: inlier distance, metres (5 mm: a depth camera's noise at half a metre).
      min_height: a point counts as above the plane from this height, metres.
      min_above: a plane needs this many points above it to be a table.
      max_planes: how many planes to find before choosing.
      min_fraction: a plane holds at least this fraction of the points (and 50 points).
      farther_fraction: see the module docstring.
      iterations: RANSAC hypotheses per plane.
      sample_size: RANSAC scores hypotheses on at most this many points.
      fit_size: planes are found and refined on at most this many points (a seeded draw);
        their inliers and the points above them are then counted on the whole cloud.
      seed: the draws' seed (the same cloud gives the same plane).
    Raises:
      PlaneError: no plane holds enough points, or none has points above it.
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise PlaneError(f"a plane needs an (M >= 3, 3) cloud, got shape {p.shape}")
    rng = np.random.default_rng(seed)
    q = p if len(p) <= fit_size else p[np.sort(rng.choice(len(p), fit_size, replace=False))]
    need = max(50, int(min_fraction * len(q)))
    remaining = np.arange(len(q))
    planes: list[Plane] = []
    for _ in range(max_planes):
        if len(remaining) < need:
            break
        pick = remaining if len(remaining) <= sample_size else rng.choice(remaining, sample_size,
                                                                          replace=False)
        found = _ransac(q[pick], distance, iterations, rng)
        if found is None:
            break
        normal, offset, mask = _refine(q, *found, distance)
        mask_left = mask[remaining]
        if mask_left.sum() < need:
            break
        if offset < 0:  # the normal towards the camera's side
            normal, offset = -normal, -offset
        h = p @ normal + offset
        planes.append(Plane(normal, offset, int((np.abs(h) <= distance).sum()),
                            int((h > min_height).sum())))
        remaining = remaining[~mask_left]
    if not planes:
        raise PlaneError(f"no plane holds {100 * min_fraction:.0f} % or more of the {len(p)} points "
                         f"(within {distance * 1e3:.0f} mm)")
    tables = [t for t in planes if t.above >= min_above]
    if not tables:
        big = planes[0]
        raise PlaneError(f"no point lies above the table plane: the largest plane ({big.inliers} of "
                         f"{len(p)} points, {big.offset:.3f} m from the camera) has {big.above} points "
                         f"more than {min_height * 1e3:.0f} mm above it")
    best = max(tables, key=lambda t: t.inliers)
    farther = [t for t in tables if t.offset > best.offset + distance
               and t.inliers >= farther_fraction * best.inliers]
    return max(farther, key=lambda t: t.offset) if farther else best


__all__ = ["Plane", "PlaneError", "fit_table_plane", "plane_from_height"]
