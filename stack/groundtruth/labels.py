"""Ground-truth grasp labels on object meshes: the public labelling function of the data pipeline.

The label (docs/DESIGN.md, "Ground truth"; the paper's Sec. "Ground Truth Grasps"): a grasp is
positive iff

  1. the hand, fingers fully open, is collision-free with the object: no surface sample lies
     inside either finger box, the palm box or a part of the hand's body (the 2F-85's chassis
     and wrist camera; :mod:`stack.geometry.hand`);
  2. the closing region holds at least ``min_points`` (2) samples;
  3. it is antipodal under soft contacts: closing, each finger stops at the outermost
     closing-region sample on its side (``y_min`` on the left, -y_G; ``y_max`` on the right);
     the samples within ``contact_distance`` of it along y_G are that finger's contact
     candidates, and each side needs one whose outward normal lies inside the friction cone
     about the direction the finger pushes (half-angle atan(mu)).

Defaults (the paper fixes a distance and a coefficient without giving them):
  - friction coefficient mu = 0.5, a cone of half-angle atan(0.5) = 26.57 deg;
  - contact distance 3 mm, twice the sample spacing, so each side always has candidates;
  - surface spacing 1.5 mm (one sample per 2.25 mm^2 of surface; a finger is 10 mm thick, so a
    box cannot slip between samples).

The surface is sampled once per mesh (:func:`stack.groundtruth.antipodal.sample_surface`, seeded) and the
samples, with their :class:`stack.geometry.hand_collision.PointGrid`, are cached per mesh object (keyed
by identity and checked against the mesh's data hash, so editing a mesh in place re-samples it).
Grasps are moved into the mesh frame O, not the samples into C, so nothing is re-bucketed per
call. The work is the numba kernel of :func:`stack.groundtruth.antipodal.antipodal_check`: about 120 k
labels per CPU-second on this machine's cores for realistic batches (hands pushed to contact on
household objects, 17 % positive, 37 % colliding; ``benchmarks/bench_labels.py``), so about
twice that on two free cores.

:func:`label_grasps_reference` is a deliberately plain re-implementation (numpy, one grasp at a
time, all samples) to check the fast path against. :func:`pushed_grasps_from_view` makes
realistic batches, hands pushed along their approach until they touch a cloud (the paper's
hypotheses, with the push of :mod:`stack.geometry.push`), for tests and benchmarks.

Frames: O the object's mesh frame, C the camera, G the grasp (+z_G approach, +y_G closing).
Poses are 4x4 (``X_CO``: O in C). Metres throughout.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import threading
import weakref

import numpy as np
import trimesh

from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import PointGrid, as_poses, lowest_height, points_in_hand
from stack.geometry.push import push_offsets
from stack.groundtruth.antipodal import (
    DEFAULT_CONTACT_DISTANCE,
    DEFAULT_FRICTION_COEFFICIENT,
    DEFAULT_MIN_POINTS,
    DEFAULT_SURFACE_SPACING,
    AntipodalResult,
    antipodal_check,
    sample_surface,
)

#: Meshes whose samples are kept (least recently used dropped first).
SAMPLE_CACHE_SIZE = 64


# --------------------------------------------------------------------------------------------
# Surface samples, cached per mesh.


@dataclasses.dataclass(frozen=True)
class SurfaceSamples:
    """Dense samples of a mesh surface in its frame O, bucketed for the labelling kernel.

    Attributes:
      points_O: (K, 3) samples (m), in :func:`stack.groundtruth.antipodal.sample_surface` order.
      normals_O: (K, 3) their outward unit face normals.
      grid: PointGrid of ``points_O``.
      spacing, seed: how they were drawn.
    """

    points_O: np.ndarray
    normals_O: np.ndarray
    grid: PointGrid
    spacing: float
    seed: int

    def __len__(self) -> int:
        return len(self.points_O)


_cache_lock = threading.Lock()
_cache: collections.OrderedDict[tuple, tuple] = collections.OrderedDict()


def _as_mesh(mesh) -> trimesh.Trimesh:
    mesh = getattr(mesh, "mesh", mesh)  # an ObjectModel gives its mesh
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"expected a trimesh.Trimesh (or an ObjectModel), got {type(mesh).__name__}")
    return mesh


def surface_samples(mesh, spacing: float = DEFAULT_SURFACE_SPACING, seed: int = 0
                    ) -> SurfaceSamples:
    """The cached surface samples of a mesh (drawn on first use).

    Args:
      mesh: trimesh in O (or an ObjectModel); watertight, outward face normals.
      spacing: mean spacing of the samples (m).
      seed: sampling seed.
    Raises:
      ValueError: the mesh has non-finite vertices or no surface to sample.
    """
    mesh = _as_mesh(mesh)
    key = (id(mesh), float(spacing), int(seed))
    data_hash = hash(mesh)
    with _cache_lock:
        entry = _cache.get(key)
        if entry is not None:
            ref, h, samples = entry
            if ref() is mesh and h == data_hash:
                _cache.move_to_end(key)
                return samples
            del _cache[key]
    if not np.isfinite(np.asarray(mesh.vertices)).all():
        raise ValueError("surface_samples: the mesh has non-finite vertices")
    if not spacing > 0:
        raise ValueError(f"surface_samples: spacing must be > 0, got {spacing}")
    points, normals = sample_surface(mesh, spacing, seed)
    if len(points) == 0:
        raise ValueError("surface_samples: the mesh has no surface to sample (no faces or zero area)")
    samples = SurfaceSamples(points, normals, PointGrid.build(points), float(spacing), int(seed))
    with _cache_lock:
        _cache[key] = (weakref.ref(mesh), data_hash, samples)
        while len(_cache) > SAMPLE_CACHE_SIZE:
            _cache.popitem(last=False)
    return samples


def clear_sample_cache() -> None:
    """Forgets every cached set of samples."""
    with _cache_lock:
        _cache.clear()


# --------------------------------------------------------------------------------------------
# Labels.


def _poses_OG(X_CO: np.ndarray, poses_CG: np.ndarray) -> np.ndarray:
    X_CO = np.asarray(X_CO, dtype=float).reshape(4, 4)
    R = X_CO[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
        raise ValueError("X_CO's rotation is not orthonormal")
    poses = as_poses(poses_CG)
    out = np.empty_like(poses)
    out[:, :3, :3] = np.einsum("ji,njk->nik", R, poses[:, :3, :3])
    out[:, :3, 3] = (poses[:, :3, 3] - X_CO[:3, 3]) @ R
    out[:, 3] = (0.0, 0.0, 0.0, 1.0)
    return out


def check_grasps(mesh, X_CO: np.ndarray, poses_CG: np.ndarray, hand: HandGeometry, *,
                 friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                 contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                 surface_spacing: float = DEFAULT_SURFACE_SPACING,
                 min_points: int = DEFAULT_MIN_POINTS, seed: int = 0) -> AntipodalResult:
    """:func:`label_grasps` with the reasons (collision, closing-region count, width, contacts).

    ``width`` and ``y_center`` are in G (m), as :class:`stack.groundtruth.antipodal.AntipodalResult` says.
    """
    samples = surface_samples(mesh, surface_spacing, seed)
    poses_OG = _poses_OG(X_CO, poses_CG)
    return antipodal_check(None, samples.normals_O, poses_OG, hand,
                           friction_coefficient=friction_coefficient,
                           contact_distance=contact_distance, min_points=min_points,
                           grid=samples.grid)


def label_grasps(mesh, X_CO: np.ndarray, poses_CG: np.ndarray, hand: HandGeometry, *,
                 friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                 contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                 surface_spacing: float = DEFAULT_SURFACE_SPACING,
                 min_points: int = DEFAULT_MIN_POINTS, seed: int = 0) -> np.ndarray:
    """(N,) bool ground-truth labels of grasps on a mesh (see the module docstring).

    Positive iff the hand (fingers fully open, palm, body) is collision-free with the object's
    surface samples, the closing region holds >= ``min_points`` samples, and both fingers have
    a soft-contact candidate (a sample within ``contact_distance`` of the finger's outermost
    closing-region sample, along y_G) whose outward normal is inside the friction cone of
    half-angle atan(``friction_coefficient``) (default mu = 0.5: 26.57 deg) about the
    finger's push direction.

    Args:
      mesh: the object, a trimesh in its frame O (or an ObjectModel), metres; watertight with
        outward face normals.
      X_CO: (4, 4) the object's pose in the frame C the grasps are given in (the camera's for
        rendered data; np.eye(4) for grasps in O).
      poses_CG: (N, 4, 4) or (4, 4) grasp poses X_CG.
      hand: the hand geometry.
      friction_coefficient: mu, dimensionless.
      contact_distance: soft-contact distance along the closing axis, m (default 3 mm).
      surface_spacing: mean spacing of the surface samples, m (default 1.5 mm); sampled once
        per mesh and cached.
      min_points: fewer closing-region samples than this is a negative.
      seed: surface sampling seed.
    Returns:
      (N,) bool.
    """
    return check_grasps(mesh, X_CO, poses_CG, hand, friction_coefficient=friction_coefficient,
                        contact_distance=contact_distance, surface_spacing=surface_spacing,
                        min_points=min_points, seed=seed).labels


@dataclasses.dataclass
class SceneLabels:
    """Per-grasp outcome of :func:`label_scene_grasps`; every array has length N.

    Attributes:
      labels: bool, the scene label.
      target: int, the object whose points the closing region holds when it holds one
        object's only (-1: none, or more than one).
      collision: bool, the hand (whole: fingers fully open, palm, body) meets an object or the
        table.
      objects_in_closing: int, how many objects have points in the closing region (among
        those the hand does not collide with: the collision test stops at the first point it
        finds in a finger, the palm or the body, before it counts an object's closing region).
    """

    labels: np.ndarray
    target: np.ndarray
    collision: np.ndarray
    objects_in_closing: np.ndarray


def label_scene_grasps(meshes, X_CO: np.ndarray, poses_CG: np.ndarray, hand: HandGeometry, *,
                       table_up_C: np.ndarray | None = None, table_offset_C: float = 0.0,
                       friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                       contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                       surface_spacing: float = DEFAULT_SURFACE_SPACING,
                       min_points: int = DEFAULT_MIN_POINTS, seed: int = 0) -> SceneLabels:
    """Labels of grasps on a table-top scene: positive iff the closing region holds the points
    of exactly one object, the grasp is antipodal on it (:func:`label_grasps`' test on that
    object's samples), and the open hand, its body included, is collision-free with every
    object and the table.

    Args:
      meshes: the K objects (trimeshes or ObjectModels, each in its frame O_k).
      X_CO: (K, 4, 4) their poses in the frame C the grasps are given in.
      poses_CG: (N, 4, 4) or (4, 4) grasp poses X_CG.
      hand: the hand geometry.
      table_up_C: the table plane's unit up normal in C (None: no table); the table is the
        half-space below ``up . p = table_offset_C``, and a hand whose lowest corner
        (:func:`stack.geometry.hand_collision.lowest_height`) lies below it collides.
      Others as :func:`label_grasps`.
    """
    poses = as_poses(poses_CG)
    n = len(poses)
    X_CO = np.asarray(X_CO, float).reshape(-1, 4, 4)
    if len(X_CO) != len(meshes):
        raise ValueError(f"label_scene_grasps: {len(meshes)} meshes but {len(X_CO)} poses")
    collision = np.zeros(n, bool)
    if table_up_C is not None and n:
        collision |= lowest_height(poses, hand, np.asarray(table_up_C, float)) < table_offset_C
    holding = np.zeros(n, np.int64)
    target = np.full(n, -1, np.int64)
    antipodal_on = np.zeros(n, bool)
    for k, (mesh, X) in enumerate(zip(meshes, X_CO)):
        samples = surface_samples(mesh, surface_spacing, seed)
        r = antipodal_check(None, samples.normals_O, _poses_OG(X, poses), hand,
                            friction_coefficient=friction_coefficient,
                            contact_distance=contact_distance, min_points=min_points,
                            grid=samples.grid)
        collision |= r.collision
        here = r.num_closing > 0
        holding += here
        target[here] = k
        antipodal_on[here] = r.labels[here]
    one = holding == 1
    target = np.where(one, target, -1)
    labels = one & antipodal_on & ~collision
    return SceneLabels(labels, target, collision, holding)


def label_grasps_reference(mesh, X_CO: np.ndarray, poses_CG: np.ndarray, hand: HandGeometry, *,
                           friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                           contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                           surface_spacing: float = DEFAULT_SURFACE_SPACING,
                           min_points: int = DEFAULT_MIN_POINTS, seed: int = 0) -> np.ndarray:
    """The label of :func:`label_grasps`, computed the slow, obvious way (for checking it).

    Plain numpy, one grasp at a time, every sample: the same surface samples (drawn afresh,
    not from the cache) are moved into C, then into each grasp's frame G; the boxes of
    :mod:`stack.geometry.hand` are masked; the extremes along y_G of the closing region give each
    finger's contact candidates, whose normals are checked against the friction cone.
    Arguments as :func:`label_grasps`.
    """
    mesh = _as_mesh(mesh)
    points_O, normals_O = sample_surface(mesh, surface_spacing, seed)
    X_CO = np.asarray(X_CO, dtype=float)
    points_C = points_O @ X_CO[:3, :3].T + X_CO[:3, 3]
    normals_C = normals_O @ X_CO[:3, :3].T
    normals_C = normals_C / np.linalg.norm(normals_C, axis=1, keepdims=True)
    cos_cone = math.cos(math.atan(friction_coefficient))
    half_x = 0.5 * hand.hand_height
    half_depth = 0.5 * hand.finger_depth
    pad = 0.5 * hand.max_aperture                 # |y| of the open fingers' pad faces
    outer = pad + hand.finger_width               # |y| of their outer faces
    palm_back = -half_depth - hand.palm_depth
    labels = np.zeros(len(as_poses(poses_CG)), dtype=bool)
    for i, X_CG in enumerate(as_poses(poses_CG)):
        R, t = X_CG[:3, :3], X_CG[:3, 3]
        p = (points_C - t) @ R                    # rows: R^T (p - t), the samples in G
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        in_slab = np.abs(x) <= half_x
        along_fingers = in_slab & (z >= -half_depth) & (z <= half_depth)
        in_fingers = along_fingers & (np.abs(y) >= pad) & (np.abs(y) <= outer)
        in_palm = in_slab & (np.abs(y) <= 0.5 * hand.outer_diameter) & (z <= -half_depth) \
            & (z >= palm_back)
        if in_fingers.any() or in_palm.any() or points_in_hand(p, hand).body.any():
            continue
        closing = along_fingers & (np.abs(y) <= pad)
        if closing.sum() < min_points:
            continue
        y_c = y[closing]
        n_y = normals_C[closing] @ R[:, 1]        # normals' component along the closing axis
        y_min, y_max = y_c.min(), y_c.max()
        if not y_max - y_min < hand.max_aperture:
            continue
        # The left finger (at y_min) pushes along +y_G: its contact's outward normal must point
        # along -y_G within the cone; the right finger's along +y_G.
        left = np.any((y_c <= y_min + contact_distance) & (-n_y >= cos_cone))
        right = np.any((y_c >= y_max - contact_distance) & (n_y >= cos_cone))
        labels[i] = bool(left and right)
    return labels


# --------------------------------------------------------------------------------------------
# Realistic batches: hands pushed to contact.


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3, 3) rotations uniform on SO(3) (from unit quaternions)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def pushed_grasps_from_view(points_C: np.ndarray, n_points: int, orientations_per_point: int,
                            hand: HandGeometry, rng, *, max_back: float = 0.05,
                            max_forward: float = 0.0225, step: float = 0.002) -> np.ndarray:
    """Realistic grasp hypotheses on a single-view cloud (camera frame C), as QD makes them.

    ``n_points`` cloud points are drawn uniformly; at each, ``orientations_per_point`` hand
    orientations whose approach z_G lies in the half dome that points away from the camera
    (``z_G . z_C > 0``, uniform on it) with a uniform rotation about the approach; the
    closing region is centred on the point and the hand pushed to contact with the cloud by
    the shared push (:func:`stack.geometry.push.push_offsets`, paired, on the lattice
    ``k * step``): forward from a free centred hand, at most ``max_forward``, and to the
    farthest offset when it touches nothing (``no_contact="farthest"``); backed off from a
    colliding one, at most ``max_back``. Hands that collide even backed off stay centred
    (their label is negative, like any hypothesis that collides).

    Returns:
      (n_points * orientations_per_point, 4, 4) poses X_CG.
    """
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    points_C = np.asarray(points_C, dtype=float).reshape(-1, 3)
    if len(points_C) == 0:
        raise ValueError("pushed_grasps_from_view: the cloud is empty")
    centres = points_C[gen.integers(len(points_C), size=n_points)]
    n = n_points * orientations_per_point
    R = random_rotations(n, gen)
    flip = R[:, 2, 2] < 0          # approach z_G = R[:, :, 2]; make z_G . z_C >= 0
    R[flip, :, 1:] *= -1.0         # rotate by pi about x_G: y_G, z_G flip, x_G stays
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = R
    poses[:, :3, 3] = np.repeat(centres, orientations_per_point, axis=0)
    offsets, _ = push_offsets(points_C, poses[:, :3, 3], R, hand, step=step, max_back=max_back,
                              max_forward=max_forward, paired=True, no_contact="farthest")
    poses[:, :3, 3] += offsets[:, None] * R[:, :, 2]
    return poses


__all__ = ["SceneLabels", "SurfaceSamples", "check_grasps", "clear_sample_cache", "label_grasps",
           "label_scene_grasps",
           "label_grasps_reference", "pushed_grasps_from_view",
           "random_rotations", "surface_samples"]
