"""Depth images to point clouds, and the clean-up every detector wants.

Camera frame C follows Drake's (and OpenCV's) convention: +z along the optical axis (out of
the lens), +x right and +y down in the image.
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth camera, pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, fov_x_deg: float) -> Intrinsics:
        """Square pixels, principal point at the image centre, horizontal field of view."""
        fx = 0.5 * width / np.tan(0.5 * np.deg2rad(fov_x_deg))
        return cls(width, height, fx, fx, 0.5 * (width - 1), 0.5 * (height - 1))

    def view_bounds(self) -> np.ndarray:
        """(4,) ``[x_lo, x_hi, y_lo, y_hi]``: x/z and y/z of the image's outermost pixel centres,
        what :func:`view_bounds` finds in the cloud of a depth image with a return at every pixel."""
        return np.array([-self.cx / self.fx, (self.width - 1 - self.cx) / self.fx,
                         -self.cy / self.fy, (self.height - 1 - self.cy) / self.fy])


class CloudError(ValueError):
    """A cloud that a detector cannot use; the message says why."""


def depth_to_points(depth: np.ndarray, K: Intrinsics, *, depth_min: float = 0.1,
                    depth_max: float = 2.0, noise_std: float = 0.0,
                    rng: np.random.Generator | None = None, stride: int = 1) -> np.ndarray:
    """Back-projects a depth image (metres along the optical axis) to points in C.

    Pixels with no return (0, inf, NaN) or outside [depth_min, depth_max] are dropped.

    Args:
      depth: (H, W) or (H, W, 1) float depth, metres.
      K: the camera's intrinsics; H and W must match.
      noise_std: standard deviation of additive Gaussian depth noise, metres (needs ``rng``).
      stride: keep every stride-th pixel in each direction (a cheap downsample).

    Returns:
      (M, 3) float64 points p_C.
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim == 3:
        d = d[..., 0]
    if d.shape != (K.height, K.width):
        raise CloudError(f"depth image is {d.shape}, the intrinsics say {(K.height, K.width)}")
    v, u = np.mgrid[0:K.height:stride, 0:K.width:stride]
    d = d[::stride, ::stride]
    if noise_std > 0:
        if rng is None:
            raise ValueError("depth_to_points: noise_std > 0 needs an rng")
        d = d + rng.normal(0.0, noise_std, size=d.shape)
    ok = np.isfinite(d) & (d >= depth_min) & (d <= depth_max)
    z = d[ok]
    x = (u[ok] - K.cx) * z / K.fx
    y = (v[ok] - K.cy) * z / K.fy
    return np.stack([x, y, z], axis=1)


def transform_points(X_AB: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """Points p_B (M, 3) expressed in A, given the 4x4 pose X_AB."""
    X_AB = np.asarray(X_AB, float)
    return p_B @ X_AB[:3, :3].T + X_AB[:3, 3]


def view_bounds(points_C: np.ndarray) -> np.ndarray:
    """(4,) ``[x_lo, x_hi, y_lo, y_hi]``: the extent of a cloud as its camera saw it, the least
    and greatest x/z and y/z over its finite points in front of the camera (C's frame).

    For the cloud of one depth image that the scene fills (the loop's: the table and the floor
    beyond it), these are the image's borders, so nothing is known of the space outside them.
    All NaN when no point lies in front of the camera."""
    p = np.asarray(points_C, dtype=np.float64).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1) & (p[:, 2] > 1e-9)]
    if len(p) == 0:
        return np.full(4, np.nan)
    t = p[:, :2] / p[:, 2:3]
    return np.array([t[:, 0].min(), t[:, 0].max(), t[:, 1].min(), t[:, 1].max()])


def check_cloud(points: np.ndarray, *, min_points: int = 1) -> np.ndarray:
    """Returns the finite rows of an (M, 3) cloud; raises CloudError when too few remain."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise CloudError(f"a cloud must be an (M, 3) array, got shape {p.shape}")
    finite = np.isfinite(p).all(axis=1)
    p = p[finite]
    if len(p) < min_points:
        raise CloudError(f"the cloud has {len(p)} finite points (of {len(finite)}); at least "
                         f"{min_points} are needed. Is the camera looking at the scene?")
    return p


def crop_box(points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Boolean mask of the points inside the axis-aligned box [lower, upper]."""
    return np.all((points >= lower) & (points <= upper), axis=1)


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the first) per voxel of edge ``voxel`` metres; order kept."""
    if len(points) == 0 or voxel <= 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]
