"""Benchmark: the QD push to contact (``stack.geometry.push.push_to_contact``) on one view.

One view's worth of hypotheses: 100 sampled points x 196 orientations = 19,600 hands against
a rendered cloud of 30k points. The scene is a table (40 x 40 cm) with 10 random boxes,
cylinders and spheres (trimesh), rendered by open3d's RaycastingScene from a camera 0.6 m
away looking down at 45 deg (640 x 480, 60 deg horizontal field of view), only the visible
surfaces, then 30k of the returns drawn at random; the sampled points are cloud points.

Times: median of ``--repeats`` runs after one warm-up (numba compiles then), with the
PointGrid built inside each call and, separately, reused (``grid=``) at a few cell sizes;
also the CPU time of one call summed over its threads (numba runs one per core).

Usage: python benchmarks/bench_hypotheses.py [--repeats 7] [--points 30000] [--json out/bench_hypotheses.json]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation
from timing import median_time  # benchmarks/timing.py (the script's folder is on sys.path)


def rendered_cloud_C(rng: np.random.Generator, n_points: int) -> np.ndarray:
    """(n_points, 3) visible-surface points in the camera frame C of a random tabletop scene."""
    import open3d as o3d

    meshes = [trimesh.creation.box([0.4, 0.4, 0.02]).apply_translation([0, 0, -0.01])]
    for i in range(10):
        kind = i % 3
        if kind == 0:
            m = trimesh.creation.box(rng.uniform(0.03, 0.09, 3))
        elif kind == 1:
            m = trimesh.creation.cylinder(radius=rng.uniform(0.015, 0.04), height=rng.uniform(0.04, 0.15))
        else:
            m = trimesh.creation.icosphere(radius=rng.uniform(0.02, 0.04))
        X = np.eye(4)
        X[:3, :3] = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)).as_matrix()
        X[:3, 3] = [*rng.uniform(-0.14, 0.14, 2), -m.bounds[0, 2]]
        meshes.append(m.apply_transform(X))
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    # Camera C: 0.6 m from the table centre, optical axis 45 deg below horizontal.
    R_WC = Rotation.from_euler("x", 180 - 45, degrees=True).as_matrix()
    p_WC = -0.6 * R_WC[:, 2]
    w, h, fov = 640, 480, np.deg2rad(60)
    f = 0.5 * w / np.tan(0.5 * fov)
    v, u = np.mgrid[0:h, 0:w]
    d_C = np.stack([(u - 0.5 * (w - 1)) / f, (v - 0.5 * (h - 1)) / f, np.ones_like(u, float)], -1)
    d_C = d_C.reshape(-1, 3) / np.linalg.norm(d_C.reshape(-1, 3), axis=1, keepdims=True)
    rays = np.hstack([np.broadcast_to(p_WC, d_C.shape), d_C @ R_WC.T]).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    hit = np.isfinite(t)
    p_C = d_C[hit] * t[hit, None]
    if len(p_C) < n_points:
        raise RuntimeError(f"only {len(p_C)} returns, wanted {n_points}")
    return p_C[rng.choice(len(p_C), n_points, replace=False)]


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--points", type=int, default=30000)
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--json", default="out/bench_hypotheses.json")
    args = parser.parse_args()

    from stack.detection.hypotheses import orientation_set
    from stack.geometry.hand import default_hand
    from stack.geometry.hand_collision import PointGrid
    from stack.geometry.push import STATUS_NAMES, push_offsets, push_to_contact

    hand = default_hand()
    rng = np.random.default_rng(0)
    cloud = rendered_cloud_C(rng, args.points)
    centres = cloud[rng.choice(len(cloud), args.samples, replace=False)]
    rotations = orientation_set()
    n_hands = len(centres) * len(rotations)
    results = {"points": len(cloud), "hands": n_hands}

    t = median_time(lambda: push_to_contact(cloud, centres, rotations, hand), args.repeats)
    results["push_to_contact_ms"] = 1e3 * t
    results["hands_per_s"] = n_hands / t
    # CPU seconds over all threads: less sensitive than wall time to other work on the machine.
    cpu = []
    for _ in range(args.repeats):
        t0 = time.process_time()
        push_to_contact(cloud, centres, rotations, hand)
        cpu.append(time.process_time() - t0)
    results["push_to_contact_cpu_ms"] = 1e3 * float(np.median(cpu))
    results["grid_build_ms"] = 1e3 * median_time(lambda: PointGrid.build(cloud), args.repeats)
    for cs in (0.005, 0.01, 0.02):
        grid = PointGrid.build(cloud, cs)
        results[f"push_reused_grid_{cs}_ms"] = 1e3 * median_time(
            lambda grid=grid: push_to_contact(None, centres, rotations, hand, grid=grid), args.repeats)
    _, status = push_offsets(cloud, centres, rotations, hand)
    results["outcomes"] = {STATUS_NAMES[s]: int((status == s).sum()) for s in STATUS_NAMES}

    print(f"push_to_contact: {len(centres)} points x {len(rotations)} orientations = {n_hands} hands, "
          f"{len(cloud)} cloud points")
    for k, v in results.items():
        print(f"  {k}: {v:.1f}" if isinstance(v, float) else f"  {k}: {v}")
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
