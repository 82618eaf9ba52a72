"""Single-view depth rendering of one object mesh, for training and evaluation data.

The data protocol (docs/DESIGN.md, "Data"; the paper's Sec. "Generating Data for Training"): an
object, scaled at random, sits at the origin of its frame O; cameras are placed on a sphere of
radius 0.5 m around it, each looking at the origin, and each view gives a single-view partial
cloud with surface normals.

Camera frame C is Drake's (and OpenCV's): +z_C along the optical axis, out of the lens towards
the object; +x_C right and +y_C down in the image. Poses are 4x4 homogeneous transforms named in
monogram notation (``X_OC``: the camera in the object frame). Metres throughout.

Choices:
  - **Which part of the sphere.** :func:`view_poses` samples the *whole* sphere by default
    (elevation -90..90 deg about the x_O-y_O plane), uniformly by area, as the paper does for
    its floating, isolated objects: every side of the object is seen, including the one it
    would rest on. Pass ``elevation_range_deg=(0, 90)`` (or e.g. ``(10, 90)``) for the upper
    hemisphere only, when the object rests on a table with +z_O up (procedural objects are
    built that way).
  - **Camera roll.** The image is kept upright: x_C is horizontal (perpendicular to z_O) and
    y_C points down as far as it can; at the poles (looking along +-z_O) x_C is taken along
    -y_O. ``roll=True`` adds a uniformly random roll about the optical axis instead.
  - **No-return pixels** have depth ``inf`` (as Drake's RenderEngineVtk reports "too far",
    and :func:`stack.geometry.cloud.depth_to_points` drops them).
  - **Scale.** :func:`random_scale` scales a mesh uniformly about the origin of O by a factor
    in ``DEFAULT_SCALE_RANGE`` = (0.7, 1.2), capped so that the smallest side of its box is at
    most 75 mm (graspable by the 85 mm aperture); see its docstring for why.

Rendering casts one ray per pixel with ``open3d.t.geometry.RaycastingScene`` (about 12 ms for
all 640 x 480 on this CPU), but only for the pixels inside the image of the mesh's bounding
box (an object at 0.5 m covers a few percent of the image); the normal of each return is that
of the triangle hit.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
import open3d as o3d
import trimesh

from stack.geometry.cloud import Intrinsics
from stack.geometry.depth_noise import DepthNoise

DEFAULT_RADIUS = 0.5                       # m, camera distance from the object's origin
DEFAULT_ELEVATION_RANGE_DEG = (-90.0, 90.0)  # the whole sphere (the paper's floating objects)
#: Random scale factors, and the cap on an object's smallest side (m): see :func:`random_scale`.
DEFAULT_SCALE_RANGE = (0.7, 1.2)
DEFAULT_MAX_MIN_EXTENT = 0.075
#: A view with fewer returns than this is an error (the object is out of the frame).
DEFAULT_MIN_POINTS = 10


def default_intrinsics() -> Intrinsics:
    """640 x 480, 58 deg horizontal field of view: the wrist camera's."""
    return Intrinsics.from_fov(640, 480, 58.0)


class RenderError(ValueError):
    """A view that cannot be rendered or holds (almost) nothing; the message says why."""


@dataclasses.dataclass
class View:
    """One rendered depth view of an object.

    Attributes:
      depth: (H, W) float32 depth along the optical axis z_C, metres; ``inf`` where the ray
        hits nothing.
      points_C: (M, 3) float64 points of the returns, in C (row-major pixel order).
      normals_C: (M, 3) float64 unit surface normals in C, oriented towards the camera
        (``n . (0 - p) > 0``, i.e. ``n . p_C < 0``).
      pixels: (M, 2) int64 pixel coordinates (u, v) = (column, row) of each return.
      X_OC: (4, 4) the camera pose in the object frame O.
      intrinsics: the camera's intrinsics.
    """

    depth: np.ndarray
    points_C: np.ndarray
    normals_C: np.ndarray
    pixels: np.ndarray
    X_OC: np.ndarray
    intrinsics: Intrinsics

    def __len__(self) -> int:
        return len(self.points_C)

    @property
    def X_CO(self) -> np.ndarray:
        """(4, 4) the object frame in the camera frame."""
        return invert_pose(self.X_OC)

    @property
    def touches_border(self) -> bool:
        """True if a return lies on the image border (the object may be cut off)."""
        u, v = self.pixels[:, 0], self.pixels[:, 1]
        K = self.intrinsics
        return bool(np.any((u == 0) | (v == 0) | (u == K.width - 1) | (v == K.height - 1)))

    def points_O(self) -> np.ndarray:
        """(M, 3) the returns in the object frame O."""
        return self.points_C @ self.X_OC[:3, :3].T + self.X_OC[:3, 3]


def invert_pose(X_AB: np.ndarray) -> np.ndarray:
    """X_BA from a rigid 4x4 X_AB."""
    X_AB = np.asarray(X_AB, dtype=float)
    X_BA = np.eye(4)
    X_BA[:3, :3] = X_AB[:3, :3].T
    X_BA[:3, 3] = -X_AB[:3, :3].T @ X_AB[:3, 3]
    return X_BA


def _as_rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)  # an int seeds it (0 included); None: fresh entropy


def look_at(p_OC: np.ndarray, target_O=(0.0, 0.0, 0.0), roll: float = 0.0) -> np.ndarray:
    """Camera pose X_OC at ``p_OC`` looking at ``target_O``, image upright w.r.t. +z_O.

    z_C points from the camera to the target; x_C = z_C x z_O (normalised, horizontal), so that
    y_C = z_C x x_C points "down"; when z_C is along +-z_O, x_C is -y_O. ``roll`` (radians)
    then turns the camera about z_C.
    """
    p = np.asarray(p_OC, dtype=float)
    z = np.asarray(target_O, dtype=float) - p
    dist = np.linalg.norm(z)
    if not dist > 1e-9:
        raise ValueError("look_at: the camera is at its target")
    z = z / dist
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, -1.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    if roll:
        c, s = np.cos(roll), np.sin(roll)
        x, y = c * x + s * y, -s * x + c * y
    X = np.eye(4)
    X[:3, 0], X[:3, 1], X[:3, 2], X[:3, 3] = x, y, z, p
    return X


def view_poses(n_views: int, radius: float = DEFAULT_RADIUS, rng=None, *,
               elevation_range_deg: tuple[float, float] = DEFAULT_ELEVATION_RANGE_DEG,
               roll: bool = False, center_O=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(V, 4, 4) camera poses X_OC on a sphere around ``center_O``, each looking at it.

    Camera positions are uniform by area on the band of the sphere between the two elevations
    (degrees above the x_O-y_O plane): the default (-90, 90) is the whole sphere, as in the
    paper; (0, 90) is the upper hemisphere, for objects resting on a table (+z_O up).

    Args:
      n_views: number of views V (>= 0).
      radius: sphere radius, metres (0.5 m in the paper).
      rng: a numpy Generator, or an int seed (0 is a seed); None draws fresh entropy (not
        reproducible). View i depends only on the generator's state, not on ``n_views``.
      elevation_range_deg: (lowest, highest) elevation, degrees, within [-90, 90].
      roll: False keeps images upright (see :func:`look_at`); True rolls each camera uniformly
        about its optical axis.
      center_O: the point looked at, in O (metres).
    """
    lo, hi = map(float, elevation_range_deg)
    if not -90.0 <= lo <= hi <= 90.0:
        raise ValueError(f"view_poses: need -90 <= low <= high <= 90 deg, got {elevation_range_deg}")
    if not radius > 0:
        raise ValueError(f"view_poses: radius must be > 0, got {radius}")
    if n_views < 0:
        raise ValueError(f"view_poses: n_views must be >= 0, got {n_views}")
    gen = _as_rng(rng)
    # Uniform by area on a spherical band: sin(elevation) is uniform. One row of draws per view,
    # so the first views do not depend on n_views.
    u = gen.random((n_views, 3))
    s_lo, s_hi = np.sin(np.deg2rad(lo)), np.sin(np.deg2rad(hi))
    s = s_lo + (s_hi - s_lo) * u[:, 0]
    azimuth = 2.0 * np.pi * u[:, 1]
    rolls = 2.0 * np.pi * u[:, 2] if roll else np.zeros(n_views)
    c = np.sqrt(np.clip(1.0 - s ** 2, 0.0, 1.0))
    centre = np.asarray(center_O, dtype=float)
    dirs = np.stack([c * np.cos(azimuth), c * np.sin(azimuth), s], axis=1)
    return np.array([look_at(centre + radius * d, centre, r) for d, r in zip(dirs, rolls)]
                    ).reshape(n_views, 4, 4)


def check_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Returns the mesh if it can be rendered; raises RenderError (saying why) otherwise."""
    mesh = getattr(mesh, "mesh", mesh)  # an ObjectModel gives its mesh
    if not isinstance(mesh, trimesh.Trimesh):
        raise RenderError(f"expected a trimesh.Trimesh (or an ObjectModel), got {type(mesh).__name__}")
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    if len(f) == 0 or len(v) < 3:
        raise RenderError(f"the mesh has {len(v)} vertices and {len(f)} faces: nothing to render")
    if not np.isfinite(v).all():
        raise RenderError(f"the mesh has {int(np.sum(~np.isfinite(v).all(axis=1)))} non-finite vertices")
    if f.min() < 0 or f.max() >= len(v):
        raise RenderError("the mesh has face indices outside its vertex array")
    if not float(np.sum(mesh.area_faces)) > 1e-12:
        raise RenderError("the mesh has zero surface area (degenerate triangles)")
    return mesh


@functools.lru_cache(maxsize=8)
def pixel_rays_C(K: Intrinsics) -> np.ndarray:
    """(H*W, 3) ray directions in C with unit z (row-major): ``p_C = depth * ray``.

    Cached per intrinsics; the array is read-only.
    """
    v, u = np.mgrid[0:K.height, 0:K.width]
    rays = np.empty((K.height * K.width, 3))
    rays[:, 0] = (u.ravel() - K.cx) / K.fx
    rays[:, 1] = (v.ravel() - K.cy) / K.fy
    rays[:, 2] = 1.0
    rays.flags.writeable = False
    return rays


@functools.lru_cache(maxsize=8)
def _ray_xy_f32(K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    rays = pixel_rays_C(K)
    return rays[:, 0].astype(np.float32), rays[:, 1].astype(np.float32)


def _candidate_pixels(bounds_O: np.ndarray, X_OC: np.ndarray, K: Intrinsics) -> np.ndarray:
    """Flat (row-major) indices of the pixels whose rays can meet the box ``bounds_O``.

    The box's 8 corners are projected; if all are in front of the camera, the mesh's image lies
    inside their pixel bounding rectangle (grown by a pixel); otherwise every pixel is returned.
    """
    corners_O = np.array([[bounds_O[i, 0], bounds_O[j, 1], bounds_O[k, 2]]
                          for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    corners_C = (corners_O - X_OC[:3, 3]) @ X_OC[:3, :3]
    if np.any(corners_C[:, 2] <= 1e-6):
        return np.arange(K.width * K.height)
    u = K.fx * corners_C[:, 0] / corners_C[:, 2] + K.cx
    v = K.fy * corners_C[:, 1] / corners_C[:, 2] + K.cy
    u0 = max(int(np.floor(u.min())) - 1, 0)
    u1 = min(int(np.ceil(u.max())) + 1, K.width - 1)
    v0 = max(int(np.floor(v.min())) - 1, 0)
    v1 = min(int(np.ceil(v.max())) + 1, K.height - 1)
    if u0 > u1 or v0 > v1:
        return np.zeros(0, np.int64)
    rows = np.arange(v0, v1 + 1)[:, None] * K.width
    return (rows + np.arange(u0, u1 + 1)[None, :]).ravel()


def render_view(mesh: trimesh.Trimesh, X_OC: np.ndarray, intrinsics: Intrinsics | None = None, *,
                noise_std: float = 0.0, rng=None, depth_noise: DepthNoise | None = None,
                min_points: int = DEFAULT_MIN_POINTS) -> View:
    """Renders the depth view of a mesh (in its frame O) from a camera at X_OC.

    Args:
      mesh: a trimesh (or an ObjectModel, whose ``.mesh`` is used), metres, in O.
      X_OC: (4, 4) rigid camera pose in O (Drake/OpenCV camera axes, see the module).
      intrinsics: pinhole intrinsics; None: 640 x 480, 58 deg (:func:`default_intrinsics`).
      noise_std: standard deviation (m) of zero-mean Gaussian noise added to each return's
        depth; the point moves along its pixel ray (so it stays on the pixel) and keeps its
        triangle's normal. 0: exact.
      rng: Generator or int seed for the noise (required when ``noise_std > 0`` or with a
        ``depth_noise`` that is not exact).
      depth_noise: a camera's noise model (:class:`stack.geometry.depth_noise.DepthNoise`),
        applied to the depth image after ``noise_std``; its lost returns are dropped, and the
        points stay on their pixels' rays with their triangles' normals.
      min_points: a view with fewer returns raises RenderError.
    Returns:
      A :class:`View` (depth ``inf`` where nothing is hit).
    Raises:
      RenderError: the mesh is empty, non-finite or degenerate, or the view holds fewer than
        ``min_points`` returns (the object is out of the frame or behind the camera).
      ValueError: X_OC is not a rigid transform, or noise without an rng.
    """
    mesh = check_mesh(mesh)
    K = default_intrinsics() if intrinsics is None else intrinsics
    X_OC = np.asarray(X_OC, dtype=float)
    if X_OC.shape != (4, 4) or not np.isfinite(X_OC).all():
        raise ValueError(f"render_view: X_OC must be a finite 4x4 pose, got shape {X_OC.shape}")
    R = X_OC[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("render_view: X_OC's rotation is not a proper rotation")
    noisy = depth_noise is not None and not depth_noise.is_exact
    if (noise_std > 0 or noisy) and rng is None:
        raise ValueError("render_view: depth noise needs an rng (a Generator or a seed)")

    rays_C = pixel_rays_C(K)
    x_ray, y_ray = _ray_xy_f32(K)
    # Only the pixels inside the image of the mesh's box can hit it: cast those rays alone
    # (typically a few percent of the image). A box reaching behind the camera casts them all.
    candidates = _candidate_pixels(np.asarray(mesh.bounds, dtype=float), X_OC, K)
    o3d_rays = np.empty((len(candidates), 6), np.float32)
    o3d_rays[:, :3] = X_OC[:3, 3]
    xc, yc = x_ray[candidates], y_ray[candidates]
    for i in range(3):  # directions in O (R @ ray_C), still with a unit z_C component
        o3d_rays[:, 3 + i] = xc * np.float32(R[i, 0]) + yc * np.float32(R[i, 1]) \
            + np.float32(R[i, 2])
    if len(candidates):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
        hits = scene.cast_rays(o3d.core.Tensor(o3d_rays))
        t_hit = hits["t_hit"].numpy()        # ray parameter = depth along z_C (unit-z rays)
        hit = np.isfinite(t_hit) & (t_hit > 0)
    else:
        hit = np.zeros(0, bool)
    n_hit = int(hit.sum())
    if n_hit < min_points:
        raise RenderError(
            f"the view holds {n_hit} returns (fewer than {min_points}): the object is out of the "
            f"frame. Camera at {np.round(X_OC[:3, 3], 4).tolist()} m in O, looking along "
            f"{np.round(R[:, 2], 3).tolist()}")
    hit_local = np.flatnonzero(hit)
    index = candidates[hit_local]                # flat pixel indices, row-major order
    depth_hit = t_hit[hit_local].astype(np.float64)
    rng = _as_rng(rng) if (noise_std > 0 or noisy) else None
    if noise_std > 0:
        depth_hit = depth_hit + rng.normal(0.0, noise_std, n_hit)
        depth_hit = np.maximum(depth_hit, 1e-6)
    if noisy:
        image = np.full(K.height * K.width, np.inf)
        image[index] = depth_hit
        depth_hit = depth_noise.apply(image.reshape(K.height, K.width), K.fx, rng).ravel()[index]
        kept = np.isfinite(depth_hit)
        if int(kept.sum()) < min_points:
            raise RenderError(f"the view holds {int(kept.sum())} returns after the depth noise's dropout "
                              f"(fewer than {min_points})")
        hit_local, index, depth_hit = hit_local[kept], index[kept], depth_hit[kept]
    points_C = rays_C[index] * depth_hit[:, None]
    normals_C = hits["primitive_normals"].numpy()[hit_local].astype(np.float64) @ R  # R^T n_O
    normals_C /= np.maximum(np.linalg.norm(normals_C, axis=1, keepdims=True), 1e-12)
    # A watertight, outward mesh seen from outside shows front faces; flip any back face
    # (inconsistent winding, or a camera inside the mesh) so that normals face the camera.
    back = np.einsum("ij,ij->i", normals_C, points_C) > 0.0
    normals_C[back] *= -1.0
    depth = np.full(K.height * K.width, np.inf, np.float32)
    depth[index] = depth_hit
    pixels = np.stack([index % K.width, index // K.width], axis=1).astype(np.int64)
    return View(depth.reshape(K.height, K.width), points_C, normals_C, pixels, X_OC.copy(), K)


def random_scale(mesh: trimesh.Trimesh, rng,
                 scale_range: tuple[float, float] = DEFAULT_SCALE_RANGE, *,
                 max_min_extent: float = DEFAULT_MAX_MIN_EXTENT) -> trimesh.Trimesh:
    """A copy of the mesh scaled uniformly about the origin of O by a random factor.

    The factor is uniform in ``scale_range`` (default 0.7-1.2: the procedural objects are
    modelled at real sizes, 3-20 cm), then capped so that the smallest side of the scaled
    mesh's axis-aligned box in O is at most ``max_min_extent`` (default 75 mm = the 2F-85's
    85 mm aperture less 5 mm per side): the object's width along that axis fits the open hand,
    so every scaled object stays graspable across at least one side. (The paper instead scales
    3DNet models to extents in [0.01, 0.07] m; our objects come at real sizes, so we vary them
    about those.) Objects wider than that along every axis (a bowl, 10-15 cm) are scaled
    down to the cap; their rims are graspable anyway, but the cap keeps the rule simple.

    Args:
      mesh: a trimesh (or an ObjectModel's ``.mesh``) in O.
      rng: Generator or int seed.
      scale_range: (low, high) factors, 0 < low <= high.
      max_min_extent: metres; None: no cap.
    Returns:
      The scaled copy; ``copy.metadata["scale"]`` holds the factor.
    """
    mesh = check_mesh(mesh)
    gen = _as_rng(rng)
    lo, hi = map(float, scale_range)
    if not 0 < lo <= hi:
        raise ValueError(f"random_scale: need 0 < low <= high, got {scale_range}")
    factor = float(gen.uniform(lo, hi))
    if max_min_extent is not None:
        factor = min(factor, float(max_min_extent) / float(np.min(mesh.extents)))
    scaled = mesh.copy()
    scaled.apply_scale(factor)
    scaled.metadata["scale"] = factor
    return scaled


__all__ = ["DEFAULT_MAX_MIN_EXTENT", "DEFAULT_RADIUS", "DEFAULT_SCALE_RANGE", "RenderError", "View",
           "default_intrinsics", "invert_pose", "look_at", "pixel_rays_C", "random_scale", "render_view",
           "view_poses"]
