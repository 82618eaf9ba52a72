"""A few objects standing on a table, seen by one camera above it: a scene with known truth.

The inputs of the detect tests and benchmarks are written from it (a cloud, a depth image, the
camera's intrinsics and pose), and its objects' meshes and poses label what a detector finds
(:func:`stack.groundtruth.labels.label_grasps` with :meth:`TableScene.X_CO`).

World W: origin on the table top, z up (docs/DESIGN.md). Each object stands in its resting pose
(procedural objects have +z_O up), turned by a random yaw, its lowest point on the table, at
``spots`` around W's origin. The table is a box of ``TABLE_SIZE`` with its top at z = 0. The
camera looks at W's origin from ``camera_position`` (default 0.25 m to the side and 0.5 m up:
a 27 deg tilt, 0.56 m away), image upright (:func:`stack.groundtruth.render.look_at`).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from stack.geometry.cloud import Intrinsics
from stack.groundtruth.render import View, default_intrinsics, invert_pose, look_at, render_view

TABLE_SIZE = (0.8, 0.8, 0.02)
DEFAULT_SPOTS = ((-0.09, 0.02), (0.06, -0.06), (0.07, 0.09))


@dataclasses.dataclass
class TableScene:
    """Objects on a table and a camera.

    Attributes:
      objects: the ObjectModels (meshes in their frames O).
      X_WO: (K, 4, 4) their poses in W.
      X_WC: the camera's pose in W.
      intrinsics: the camera's.
    """

    objects: list
    X_WO: np.ndarray
    X_WC: np.ndarray
    intrinsics: Intrinsics

    def X_CO(self, i: int) -> np.ndarray:
        """Object i's pose in the camera frame C."""
        return invert_pose(self.X_WC) @ self.X_WO[i]

    def mesh_W(self, *, table: bool = True) -> trimesh.Trimesh:
        """The objects' meshes (and the table's) in W, as one mesh."""
        parts = []
        if table:
            box = trimesh.creation.box(TABLE_SIZE)
            box.apply_translation([0.0, 0.0, -0.5 * TABLE_SIZE[2]])
            parts.append(box)
        for obj, X in zip(self.objects, self.X_WO):
            m = getattr(obj, "mesh", obj).copy()
            m.apply_transform(X)
            parts.append(m)
        return trimesh.util.concatenate(parts)

    def render(self, *, noise_std: float = 0.0, rng=None) -> View:
        """The camera's depth view of the table and the objects (points in C)."""
        return render_view(self.mesh_W(), self.X_WC, self.intrinsics, noise_std=noise_std, rng=rng)

    def nearest_object(self, p_C: np.ndarray) -> int:
        """The object whose centre (the origin of O) is nearest to the point p_C."""
        centres_C = np.array([self.X_CO(i)[:3, 3] for i in range(len(self.objects))])
        return int(np.argmin(np.linalg.norm(centres_C - np.asarray(p_C, float), axis=1)))


def make_table_scene(objects, *, seed: int = 0, spots=DEFAULT_SPOTS,
                     camera_position=(0.0, -0.25, 0.5), intrinsics: Intrinsics | None = None
                     ) -> TableScene:
    """Stands ``objects`` (ObjectModels or trimeshes, +z_O up) on the table at ``spots`` (one
    each, metres in W), each turned by a yaw drawn from ``seed``; the camera at
    ``camera_position`` looks at W's origin (module docstring)."""
    if len(objects) > len(spots):
        raise ValueError(f"make_table_scene: {len(objects)} objects, {len(spots)} spots")
    rng = np.random.default_rng(seed)
    poses = []
    for obj, (x, y) in zip(objects, spots):
        mesh = getattr(obj, "mesh", obj)
        yaw = rng.uniform(0.0, 2.0 * np.pi)
        X = np.eye(4)
        c, s = np.cos(yaw), np.sin(yaw)
        X[:2, :2] = [[c, -s], [s, c]]
        X[:3, 3] = [x, y, -float(mesh.bounds[0, 2])]
        poses.append(X)
    K = default_intrinsics() if intrinsics is None else intrinsics
    X_WC = look_at(np.asarray(camera_position, float), (0.0, 0.0, 0.0))
    return TableScene(list(objects), np.array(poses).reshape(-1, 4, 4), X_WC, K)


# --------------------------------------------------------------------------------------------
# Clutter on a table without a simulation: resting poses side by side, and the wrist camera's views.

#: Half size (m) of the square on the table that :func:`place_on_table` spreads objects over:
#: the clutter box's inner size, where the loop's dump leaves them (``scene/clutter_box.sdf``).
DEFAULT_SCENE_HALF = 0.15
#: The loop's look: the wrist camera 0.55 m above the table, straight down (the scenario's
#: ``planner.view_position``); :func:`scene_view_poses` spreads views around it.
LOOP_VIEW_HEIGHT = 0.55


def resting_rotation(mesh: trimesh.Trimesh, rng: np.random.Generator) -> np.ndarray:
    """R_WO of one of the mesh's stable resting poses on a plane (trimesh's quasi-static
    estimate, ``compute_stable_poses``), drawn with the poses' probabilities: boxes lie on a
    face, cylinders stand or lie, bowls sit on their base, as physics would leave them."""
    transforms, probs = mesh.compute_stable_poses(n_samples=1)
    probs = np.asarray(probs, float)
    if not len(probs) or not probs.sum() > 0:
        return np.eye(3)
    i = int(rng.choice(len(probs), p=probs / probs.sum()))
    return np.asarray(transforms[i], float)[:3, :3]


def _footprint(points_xy: np.ndarray) -> np.ndarray:
    """The convex hull of points in the plane, counter-clockwise (K, 2)."""
    return points_xy[ConvexHull(points_xy).vertices]


def _polygons_apart(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Whether two convex polygons (K, 2) are at least ``gap`` apart along some edge normal
    of either (the separating axis test; with gap > 0, a slightly conservative one)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.min(axis=0) - pb.max(axis=0) >= gap) | (pb.min(axis=0) - pa.max(axis=0) >= gap)):
            return True
    return False


def place_on_table(meshes, rng: np.random.Generator, *, half: float = DEFAULT_SCENE_HALF,
                   gap: float = 0.003, tries: int = 60) -> tuple[list[int], np.ndarray]:
    """Lays meshes on the table top (z = 0 of W) side by side, as a physics dump leaves them but
    without a simulation: each in a resting pose (:func:`resting_rotation`), turned by a random
    yaw, at a random place in the square ``|x|, |y| <= half`` (its centre's footprint inside),
    its lowest point on the table; a place whose footprint (the convex hull of the posed mesh's
    vertices, projected on the table) comes nearer than ``gap`` to one already taken is drawn
    again, up to ``tries`` times, then the object is left out. Footprints of convex hulls never
    overlap, so no two objects interpenetrate; nothing is stacked.

    Returns:
      (indices of the placed meshes, (K, 4, 4) their X_WO).
    """
    placed, poses, prints = [], [], []
    for i, obj in enumerate(meshes):
        mesh = getattr(obj, "mesh", obj)
        R0 = resting_rotation(mesh, rng)
        for _ in range(tries):
            yaw = rng.uniform(-np.pi, np.pi)
            c, s_ = np.cos(yaw), np.sin(yaw)
            R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ R0
            v = np.asarray(mesh.vertices) @ R.T
            centre = 0.5 * (v[:, :2].min(axis=0) + v[:, :2].max(axis=0))
            xy = rng.uniform(-half, half, 2) - centre
            fp = _footprint(v[:, :2] + xy)
            if all(_polygons_apart(fp, other, gap) for other in prints):
                X = np.eye(4)
                X[:3, :3] = R
                X[:3, 3] = [xy[0], xy[1], -v[:, 2].min()]
                placed.append(i)
                poses.append(X)
                prints.append(fp)
                break
    return placed, np.array(poses).reshape(-1, 4, 4)


def scene_view_poses(n_views: int, rng: np.random.Generator, *,
                     heights: tuple[float, float] = (0.40, 0.70), max_tilt_deg: float = 30.0,
                     target_spread: float = 0.06) -> np.ndarray:
    """(V, 4, 4) wrist-camera poses X_WC over a table scene centred at W's origin: around the
    loop's look (:data:`LOOP_VIEW_HEIGHT` straight down) and beyond it. Each camera looks at a
    point within ``target_spread`` of the origin on the table, from ``heights`` above the
    table (uniform), tilted from the vertical by up to ``max_tilt_deg`` (uniform in the tilt's
    cosine: uniform by solid angle) towards a random azimuth, rolled uniformly about its axis
    (the planner turns the wrist). The first view is the loop's own look, rolled at random.
    View i depends only on the generator's state, not on ``n_views``."""
    out = []
    cos_max = np.cos(np.radians(max_tilt_deg))
    for i in range(n_views):
        u = rng.random(6)
        target = np.array([*(target_spread * (2.0 * u[:2] - 1.0)), 0.0])
        if i == 0:
            position, target = np.array([0.0, 0.0, LOOP_VIEW_HEIGHT]), np.zeros(3)
        else:
            cos_t = 1.0 - (1.0 - cos_max) * u[2]
            sin_t = np.sqrt(max(0.0, 1.0 - cos_t ** 2))
            az = 2.0 * np.pi * u[3]
            h = heights[0] + (heights[1] - heights[0]) * u[4]
            position = target + h / cos_t * np.array([sin_t * np.cos(az), sin_t * np.sin(az), cos_t])
        out.append(look_at(position, target, roll=2.0 * np.pi * u[5]))
    return np.array(out).reshape(n_views, 4, 4)


__all__ = ["DEFAULT_SCENE_HALF", "DEFAULT_SPOTS", "LOOP_VIEW_HEIGHT", "TABLE_SIZE", "TableScene",
           "make_table_scene", "place_on_table", "resting_rotation", "scene_view_poses"]
