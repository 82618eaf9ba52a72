"""Training data from table-top scenes: the clouds the robot sees, labelled on the whole scene.

``python -m stack.generate_data --scenes N`` (:func:`stack.data.generate.generate` with
``DataConfig.scenes > 0``) makes its chunks here; the files are those of :mod:`stack.data.format`,
one chunk per scene and group of views, so :class:`stack.data.dataset.Dataset` and ``stack.train``
read them as they read isolated-object data (a chunk's ``object`` is then the scene's index and
O the scene's frame W: the table top at z = 0).

Per scene i:

- **Objects.** The object set's instances are split by instance as for isolated data; scene i
  gets a split (the same quota rule, over scenes) and ``scene_objects`` = (lo, hi) draws its
  object count uniformly in [lo, hi] and the objects from that split's instances without
  replacement (``default_rng([seed, 20, i])``), each scaled as in isolated data (instance j by
  ``default_rng([seed, 10, j])``: the same instance has the same size everywhere).
- **Placement.** :func:`stack.groundtruth.table_scene.place_on_table` (``default_rng([seed, 21,
  i])``): each object in a stable resting pose, at a random yaw and place in the 30 x 30 cm
  square of the loop's clutter box, footprints at least 3 mm apart (no interpenetration, no
  stacking); an object that finds no room in 60 draws is left out (recorded).
- **Views.** :func:`stack.groundtruth.table_scene.scene_view_poses` (``default_rng([seed, 22,
  i])``): the loop's look (the wrist camera 0.55 m above the table, straight down) and views
  around it, 0.40-0.70 m up, tilted up to 30 deg, rolled at random; the loop camera's 640 x 480
  intrinsics (:func:`stack.groundtruth.render.default_intrinsics`), depth noise ``noise_std``
  and the camera's noise model ``depth_noise`` (:mod:`stack.geometry.depth_noise`).
- **The cloud** of view v (every draw from ``SeedSequence([seed, 23, i, v])``): the table and
  every object rendered, non-finite returns dropped, cropped to 10 cm around the square, one point
  per 2 mm voxel (the detector's own downsampling, ``QDParams.voxel``), at most
  ``max_cloud_points`` kept (a seeded uniform subset, in order).
- **Samples** are drawn among the points 1 cm or more above the table (where the detector
  samples), ``samples`` of them; a view with fewer is skipped (``too_few_points``).
- **Labels** on the whole scene (:func:`stack.groundtruth.labels.label_scene_grasps`): a pushed
  hand (the push of isolated data, against the scene's cloud, the whole hand) is positive iff its
  closing region holds the points of one object only, it is antipodal on that object, and the
  open hand with its body is free of every object and of the table. GC's balanced subset as for
  isolated data.
"""
from __future__ import annotations

import numpy as np
import trimesh

from stack.data.format import chunk_arrays, chunk_counts, label_kwargs, npz_bytes, view_record
from stack.detection.hypotheses import orientation_set
from stack.geometry.depth_noise import depth_noise
from stack.geometry.hand import HandGeometry
from stack.geometry.push import push_to_contact
from stack.groundtruth.labels import label_scene_grasps
from stack.groundtruth.render import RenderError, default_intrinsics, random_scale, render_view
from stack.groundtruth.table_scene import DEFAULT_SCENE_HALF, TableScene, place_on_table, scene_view_poses

#: Points of the cloud farther than this outside the objects' square are dropped, metres.
CROP_MARGIN = 0.10
#: The detector's voxel (``stack.detection.qd.QDParams.voxel``), metres.
VOXEL = 0.002
#: Samples are drawn among points at least this high above the table (the detector's rule).
MIN_SAMPLE_HEIGHT = 0.01


def scene_members(seed: int, scene_index: int, pool: list[int], count_range: tuple[int, int]) -> list[int]:
    """The object indices of scene ``scene_index``, drawn from ``pool`` (its split's instances)."""
    rng = np.random.default_rng([seed, 20, scene_index])
    lo, hi = int(count_range[0]), int(count_range[1])
    k = min(int(rng.integers(lo, hi + 1)), len(pool))
    return [int(pool[j]) for j in np.sort(rng.choice(len(pool), k, replace=False))]


def scene_view_rngs(seed: int, scene_index: int, view_index: int) -> list[np.random.Generator]:
    """The four generators of one scene view: render noise, cloud cap, point sample, GC subset."""
    return [np.random.default_rng(s)
            for s in np.random.SeedSequence([seed, 23, scene_index, view_index]).spawn(4)]


def first_per_voxel(points: np.ndarray, voxel: float = VOXEL) -> np.ndarray:
    """Indices (sorted) of the first point, in the cloud's order, of every ``voxel`` cube."""
    if len(points) == 0:
        return np.zeros(0, np.int64)
    keys = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def make_scene_chunk(spec: dict) -> tuple[str, bytes, dict]:
    """Renders and labels the views of one scene chunk (module docstring).

    Args:
      spec: ``chunk_id``, ``scene_index``, ``object_indices``, ``meshes`` (one ``(vertices,
        faces)`` per object, unscaled), ``views`` (view indices), ``config``
        (``DataConfig.to_dict()``), ``hand`` (dict).
    Returns:
      (chunk_id, the chunk's npz bytes, stats for the manifest entry).
    """
    cfg = spec["config"]   # stack.data.generate.DataConfig.to_dict()
    seed, views, samples = int(cfg["seed"]), int(cfg["views"]), int(cfg["samples"])
    hand = HandGeometry.from_dict(spec["hand"])
    i = int(spec["scene_index"])
    meshes, scales, bad = [], [], []
    for j, (v, f) in zip(spec["object_indices"], spec["meshes"]):
        try:
            m = random_scale(trimesh.Trimesh(v, f, process=False), np.random.default_rng([seed, 10, j]))
        except RenderError as e:   # a degenerate mesh: the scene goes on without it
            bad.append({"object": int(j), "reason": str(e)})
            continue
        meshes.append((int(j), m))
        scales.append(float(m.metadata.get("scale", float("nan"))))
    placed, X_WO = place_on_table([m for _, m in meshes], np.random.default_rng([seed, 21, i]))
    members = [meshes[k] for k in placed]
    left_out = [meshes[k][0] for k in range(len(meshes)) if k not in placed]
    scene = TableScene([m for _, m in members], X_WO, np.eye(4), default_intrinsics())
    scene_mesh = scene.mesh_W()
    X_WC_all = scene_view_poses(views, np.random.default_rng([seed, 22, i]))
    rotations = np.asarray(orientation_set())
    R = len(rotations)
    K = samples
    lim = DEFAULT_SCENE_HALF + CROP_MARGIN
    friction = label_kwargs(cfg)

    kept, skipped, nan_dropped = [], [], 0
    for v in spec["views"]:
        rng_noise, rng_cap, rng_sample, rng_gc = scene_view_rngs(seed, i, v)
        X_WC = X_WC_all[v]
        if not members:
            skipped.append({"view": int(v), "kind": "bad_mesh", "reason": "no object of the scene is usable"})
            continue
        try:
            view = render_view(scene_mesh, X_WC, default_intrinsics(), noise_std=float(cfg["noise_std"]),
                               rng=rng_noise, depth_noise=depth_noise(cfg.get("depth_noise", "none")))
        except RenderError as e:
            skipped.append({"view": int(v), "kind": "out_of_frame", "reason": str(e)})
            continue
        points = np.asarray(view.points_C, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(view.normals_C, dtype=np.float64).reshape(-1, 3)
        finite = np.isfinite(points).all(axis=1) & np.isfinite(normals).all(axis=1)
        nan_dropped += int((~finite).sum())
        points, normals = points[finite], normals[finite]
        p_W = points @ X_WC[:3, :3].T + X_WC[:3, 3]
        near = (np.abs(p_W[:, 0]) <= lim) & (np.abs(p_W[:, 1]) <= lim)
        points, normals, p_W = points[near], normals[near], p_W[near]
        keep = first_per_voxel(points)
        points, normals, p_W = points[keep], normals[keep], p_W[keep]
        if len(points) > cfg["max_cloud_points"]:
            keep = np.sort(rng_cap.choice(len(points), int(cfg["max_cloud_points"]), replace=False))
            points, normals, p_W = points[keep], normals[keep], p_W[keep]
        above = np.flatnonzero(p_W[:, 2] >= MIN_SAMPLE_HEIGHT)
        if len(above) < K:
            skipped.append({"view": int(v), "kind": "too_few_points",
                            "reason": f"{len(above)} points 1 cm or more above the table, fewer than "
                                      f"--samples {K}"})
            continue
        points = points.astype(np.float32)
        normals = normals.astype(np.float32)
        sample = np.sort(rng_sample.choice(above, K, replace=False)).astype(np.int32)
        centers = points[sample].astype(np.float64)
        poses, valid = push_to_contact(points.astype(np.float64), centers, rotations, hand)
        poses = np.asarray(poses)
        valid = np.asarray(valid, dtype=bool).reshape(K, R)
        labels = np.zeros((K, R), dtype=bool)
        if valid.any():
            X_CW = np.linalg.inv(X_WC)
            X_CO = np.einsum("ij,njk->nik", X_CW, X_WO)
            res = label_scene_grasps([m for _, m in members], X_CO, poses[valid], hand,
                                     table_up_C=X_WC[2, :3], table_offset_C=-X_WC[2, 3],
                                     **friction)
            labels[valid] = res.labels
        kept.append(view_record(v, X_WC, points, normals, sample, labels, valid, poses, rng_gc,
                                int(cfg["gc_per_view"])))

    objects_mesh = scene.mesh_W(table=False) if members else trimesh.Trimesh()
    arrays = chunk_arrays(i, objects_mesh.vertices, objects_mesh.faces, kept, K, R)
    stats = {
        "scene_objects": [j for j, _ in members],
        "scene_objects_left_out": left_out,
        "scene_objects_bad": bad,
        "X_WO": np.asarray(X_WO).round(9).tolist(),
        "scale": float(np.mean(scales)) if scales else float("nan"),
        **chunk_counts(arrays, skipped, nan_dropped),
    }
    return spec["chunk_id"], npz_bytes(list(arrays.items())), stats


__all__ = ["CROP_MARGIN", "MIN_SAMPLE_HEIGHT", "VOXEL", "first_per_voxel", "make_scene_chunk",
           "scene_members", "scene_view_rngs"]
