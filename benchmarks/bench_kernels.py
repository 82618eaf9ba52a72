"""Benchmark: the geometric kernels of the motion stack, side by side in one run.

  - UR5 analytic IK, 300 poses (``stack.motion.ur5.ik_batch``);
  - hand collision, 300 grasps x 100k cloud points (``stack.geometry.hand_collision.hand_collides``,
    grid build included) and the closing-region points of the same grasps;
  - antipodal labels, 20k random grasps on a sampled box (``stack.groundtruth.antipodal``);
  - the oracle on 10 separate objects (``stack.detection.oracle.OracleGraspPlanner.plan``);
  - toppra timing of a 6-waypoint joint path (``stack.motion.timing.time_path``).

Each figure is the median of ``--repeats`` runs after one warm-up (numba compiles then).

Usage: python benchmarks/bench_kernels.py [--repeats 7] [--json out/bench_kernels.json]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation
from timing import median_time  # benchmarks/timing.py (the script's folder is on sys.path)


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", default="out/bench_kernels.json")
    args = parser.parse_args()

    from stack.detection.oracle import OracleGraspPlanner
    from stack.geometry.hand import default_hand
    from stack.geometry.hand_collision import closing_region_points, hand_collides
    from stack.groundtruth.antipodal import antipodal_labels, sample_surface
    from stack.motion import timing as trajectory
    from stack.motion import ur5 as kin

    hand = default_hand()
    rng = np.random.default_rng(0)
    results = {}

    Q = rng.uniform(-np.pi, np.pi, (300, 6))
    X = kin.fk_batch(Q)
    results["ik_batch_300_ms"] = 1e3 * median_time(lambda: kin.ik_batch(X), args.repeats)

    cloud = np.concatenate([trimesh.sample.sample_surface(
        trimesh.creation.box([0.05, 0.06, 0.08]).apply_translation([x, y, 0.04]), 10000, seed=i)[0]
        for i, (x, y) in enumerate(rng.uniform(-0.12, 0.12, (10, 2)))])
    poses = np.tile(np.eye(4), (300, 1, 1))
    poses[:, :3, :3] = Rotation.random(300, random_state=1).as_matrix()
    poses[:, :3, 3] = rng.uniform([-0.12, -0.12, 0.03], [0.12, 0.12, 0.15], (300, 3))
    results["hand_collides_300x100k_ms"] = 1e3 * median_time(
        lambda: hand_collides(cloud, poses, hand), args.repeats)
    results["closing_region_points_300x100k_ms"] = 1e3 * median_time(
        lambda: closing_region_points(cloud, poses, hand), args.repeats)

    box = trimesh.creation.box((0.05, 0.04, 0.07))
    p, n = sample_surface(box)
    many = np.tile(np.eye(4), (20000, 1, 1))
    many[:, :3, :3] = Rotation.random(20000, random_state=3).as_matrix()
    many[:, :3, 3] = rng.normal(0, 0.02, (20000, 3))
    dt = median_time(lambda: antipodal_labels(p, n, many, hand), args.repeats)
    results["antipodal_labels_per_s"] = 20000 / dt

    objects = []
    for i in range(10):
        mesh = trimesh.creation.box(rng.uniform(0.03, 0.07, 3))
        X_WO = np.eye(4)
        X_WO[:3, 3] = [0.4 + (i % 5) * 0.11, (i // 5) * 0.12 - 0.06, -mesh.bounds[0, 2]]
        objects.append((mesh, X_WO, f"box{i}"))
    planner = OracleGraspPlanner(hand)
    results["oracle_10_objects_ms"] = 1e3 * median_time(lambda: planner.plan(objects, 0.0),
                                                        max(3, args.repeats // 2))

    waypoints = rng.uniform(-2, 2, (6, 6))
    results["toppra_6_waypoints_ms"] = 1e3 * median_time(
        lambda: trajectory.time_path(waypoints, kin.V_MAX, kin.A_MAX), args.repeats)

    for k, v in results.items():
        print(f"{k:>36}: {v:,.1f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
