"""Benchmark: GPD-style candidate generation (``stack.detection.gpd.GPDCandidateGenerator.generate``).

The scene: 3 boxes and 3 cylinders on a table, seen by one camera 0.55 m above it (tilted
20 deg), ray cast at 200 x 150 pixels: 30 000 points in C. ``generate`` runs with the
defaults (500 samples, 8 orientations, 10 placements), sampling from points at least 1 cm
above the table (as GPDDetector does). Reported: the median wall time of one ``generate``
over ``--repeats`` runs after one warm-up (numba compiles then), candidates per second, and
the median time of its two stages (local frames, grid build included; hand search).

The machine's load matters: with numba's OpenMP layer, worker threads spin after each parallel
region, and on a busy 2-core machine that made ``generate`` about 3x slower than with
``OMP_WAIT_POLICY=passive`` or ``NUMBA_NUM_THREADS=1``; the json records the load, the thread
count and the policy.

Usage: python benchmarks/bench_gpd.py [--repeats 7] [--json out/bench_gpd.json]
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation


def render_points_C(meshes_W, X_WC, width, height, fov_x_deg=60.0):
    """Single-view cloud in C (z forward, x right, y down) of trimesh meshes in W, by ray cast."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes_W:
        scene.add_triangles(o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    f = 0.5 * width / np.tan(0.5 * np.deg2rad(fov_x_deg))
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    d_C = np.stack([(u - 0.5 * (width - 1)) / f, (v - 0.5 * (height - 1)) / f,
                    np.ones(u.shape)], axis=-1).reshape(-1, 3)
    d_W = d_C @ X_WC[:3, :3].T
    rays = np.concatenate([np.broadcast_to(X_WC[:3, 3], d_W.shape), d_W], axis=1)
    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    hit = np.isfinite(t)
    return d_C[hit] * t[hit, None]


def scene_points_C(width: int = 200, height: int = 150):
    """(points_C, X_WC) of the benchmark scene, ray cast at ``width`` x ``height``."""
    rng = np.random.default_rng(0)
    meshes = [trimesh.creation.box([1.0, 1.0, 0.02]).apply_translation([0, 0, -0.01])]
    spots = [(-0.12, -0.06), (0.0, -0.08), (0.12, -0.05), (-0.1, 0.08), (0.03, 0.07), (0.14, 0.1)]
    for i, (x, y) in enumerate(spots):
        if i % 2 == 0:
            ext = rng.uniform([0.03, 0.03, 0.04], [0.07, 0.06, 0.12])
            m = trimesh.creation.box(ext)
            m.apply_transform(trimesh.transformations.rotation_matrix(rng.uniform(0, np.pi), [0, 0, 1]))
            m.apply_translation([x, y, ext[2] / 2])
        else:
            r, h = rng.uniform(0.02, 0.04), rng.uniform(0.05, 0.14)
            m = trimesh.creation.cylinder(radius=r, height=h, sections=48).apply_translation([x, y, h / 2])
        meshes.append(m)
    X_WC = np.eye(4)
    X_WC[:3, :3] = Rotation.from_euler("x", 20, degrees=True).as_matrix() @ np.diag([1, -1, -1])
    X_WC[:3, 3] = [0.0, -0.2, 0.55]
    return render_points_C(meshes, X_WC, width, height), X_WC


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", default="out/bench_gpd.json")
    args = parser.parse_args()

    import numba

    from stack.detection.gpd import GPDCandidateGenerator, estimate_local_frames
    from stack.geometry.hand import default_hand
    from stack.geometry.hand_collision import PointGrid

    hand = default_hand()
    points_C, X_WC = scene_points_C()
    mask = points_C @ X_WC[2, :3] + X_WC[2, 3] >= 0.01
    gen = GPDCandidateGenerator(hand, n_samples=500, seed=0)

    grasps = gen.generate(points_C, sample_mask=mask)  # warm-up (numba compiles or loads here)
    total, frames_t, search_t, counts = [], [], [], []
    chosen = np.sort(np.random.default_rng(0).choice(np.flatnonzero(mask), 500, replace=False))
    rows = np.arange(len(points_C))
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        grasps = gen.generate(points_C, sample_mask=mask)
        total.append(time.perf_counter() - t0)
        counts.append(len(grasps))
        t0 = time.perf_counter()
        grid = PointGrid.build(points_C)
        frames = estimate_local_frames(points_C, chosen, normal_radius=gen.normal_radius,
                                       frame_radius=gen.frame_radius, grid=grid)
        t1 = time.perf_counter()
        gen._search(grid, frames, rows)
        t2 = time.perf_counter()
        frames_t.append(t1 - t0)
        search_t.append(t2 - t1)

    t = float(np.median(total))
    results = {
        "cloud_points": int(len(points_C)),
        "sample_candidates": int(mask.sum()),
        "n_samples": gen.n_samples,
        "hypotheses": gen.n_samples * gen.n_orientations,
        "candidates": int(np.median(counts)),
        "generate_ms": 1e3 * t,
        "candidates_per_s": float(np.median(counts)) / t,
        "frames_ms": 1e3 * float(np.median(frames_t)),
        "hand_search_ms": 1e3 * float(np.median(search_t)),
        "numba_threads": int(numba.get_num_threads()),
        "numba_threading_layer": numba.threading_layer(),
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", ""),
        "load_average_1min": os.getloadavg()[0],
        "repeats": args.repeats,
    }
    for k, v in results.items():
        print(f"{k:>20}: {v:,.1f}" if isinstance(v, float) else f"{k:>20}: {v}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
