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


__all__ = ["DEFAULT_SPOTS", "TABLE_SIZE", "TableScene", "make_table_scene"]
