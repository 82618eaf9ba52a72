"""Benchmark: ground-truth labels per second on realistic batches, and depth views per second.

Realistic batches are what the data pipeline labels: for each of 15 household objects
(``make_object_set("household", 15, 0)``, randomly scaled by ``stack.groundtruth.render.random_scale``),
one 640 x 480 view from the 0.5 m sphere, and on its cloud ``--points`` (100) sampled points x
``--orientations`` (196) hand orientations, approach in the half dome away from the camera,
each hand pushed along its approach to contact with the cloud by the shared push
(``stack.groundtruth.labels.pushed_grasps_from_view``, ``stack.geometry.push``: forward from a
free centred hand, backed off at most 5 cm from a colliding one). They are labelled against
the scaled mesh with ``stack.groundtruth.labels.label_grasps`` (surface samples cached per mesh;
the one-off sampling cost is reported apart). The mix of outcomes is reported (positives,
collisions, empty closing regions, non-antipodal), and so is the agreement with
``label_grasps_reference`` on a random subset.

The machine is shared: besides wall-clock rates, rates per CPU-second (``time.process_time``,
all threads) are given; with N free cores the wall rate approaches N times that.

Usage: python benchmarks/bench_labels.py [--repeats 3] [--agreement 5000] [--json out/bench_labels.json]
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import time
from pathlib import Path

import numpy as np


def timed(fn, repeats: int):
    """(median wall s, median CPU s, last result) over ``repeats`` runs after one warm-up."""
    out = fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return float(np.median(walls)), float(np.median(cpus)), out


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--orientations", type=int, default=196)
    parser.add_argument("--agreement", type=int, default=5000,
                        help="grasps checked against label_grasps_reference (0: skip)")
    parser.add_argument("--json", default="out/bench_labels.json")
    args = parser.parse_args()

    import numba

    from stack.geometry.hand import default_hand
    from stack.groundtruth.labels import (
        check_grasps,
        clear_sample_cache,
        label_grasps,
        label_grasps_reference,
        pushed_grasps_from_view,
        surface_samples,
    )
    from stack.groundtruth.render import random_scale, render_view, view_poses
    from stack.objects import make_object_set

    hand = default_hand()
    objects = make_object_set("household", 15, 0)
    rng = np.random.default_rng(0)
    meshes = [random_scale(o.mesh, rng) for o in objects]
    X_OC = [view_poses(1, rng=rng)[0] for _ in meshes]
    results = {"threads": numba.get_num_threads(), "cpu_count": os.cpu_count(),
               "load_average_1min_start": os.getloadavg()[0]}

    # Views per second.
    all_views = [(m, X) for m in meshes for X in view_poses(4, rng=rng)]
    wall, cpu, _ = timed(lambda: [render_view(m, X) for m, X in all_views], args.repeats)
    results["views_per_s"] = len(all_views) / wall
    results["views_per_cpu_s"] = len(all_views) / cpu
    views = [render_view(m, X) for m, X in zip(meshes, X_OC)]
    results["points_per_view_mean"] = float(np.mean([len(v) for v in views]))

    # Realistic batches.
    batches = [pushed_grasps_from_view(v.points_C, args.points, args.orientations, hand, rng)
               for v in views]
    n_labels = sum(len(b) for b in batches)
    clear_sample_cache()
    w = time.perf_counter()
    samples = [surface_samples(m) for m in meshes]
    results["sampling_ms_per_mesh"] = 1e3 * (time.perf_counter() - w) / len(meshes)
    results["samples_per_mesh_mean"] = float(np.mean([len(s) for s in samples]))

    def label_all():
        return [label_grasps(m, v.X_CO, b, hand) for m, v, b in zip(meshes, views, batches)]

    wall, cpu, _ = timed(label_all, args.repeats)
    results["labels"] = n_labels
    results["labels_per_s"] = n_labels / wall
    results["labels_per_cpu_s"] = n_labels / cpu
    checks = [check_grasps(m, v.X_CO, b, hand) for m, v, b in zip(meshes, views, batches)]
    labels = np.concatenate([c.labels for c in checks])
    collision = np.concatenate([c.collision for c in checks])
    empty = np.concatenate([c.num_closing for c in checks]) < 2
    results["mix"] = {
        "positive": float(labels.mean()),
        "collision": float(collision.mean()),
        "free_but_empty_closing_region": float((~collision & empty).mean()),
        "free_not_antipodal": float((~collision & ~empty & ~labels).mean()),
    }
    results["per_category"] = {
        o.category: {"positive": float(c.labels.mean()), "collision": float(c.collision.mean()),
                     "labels_per_s_single": None}
        for o, c in zip(objects, checks)}
    for o, m, v, b in zip(objects, meshes, views, batches):
        wall_1, _, _ = timed(functools.partial(label_grasps, m, v.X_CO, b, hand), 1)
        results["per_category"][o.category]["labels_per_s_single"] = len(b) / wall_1

    # The reference, and agreement on a random subset.
    if args.agreement > 0:
        per = max(1, args.agreement // len(meshes))
        agree = total = 0
        ref_time = 0.0
        for m, v, b in zip(meshes, views, batches):
            idx = rng.choice(len(b), min(per, len(b)), replace=False)
            w = time.perf_counter()
            ref = label_grasps_reference(m, v.X_CO, b[idx], hand)
            ref_time += time.perf_counter() - w
            fast = label_grasps(m, v.X_CO, b[idx], hand)
            agree += int(np.sum(ref == fast))
            total += len(idx)
        results["agreement"] = {"grasps": total, "agree": agree, "rate": agree / total}
        results["reference_labels_per_s"] = total / ref_time
    results["load_average_1min_end"] = os.getloadavg()[0]

    print(f"views (640x480): {results['views_per_s']:.1f}/s wall, "
          f"{results['views_per_cpu_s']:.1f} per CPU-s; "
          f"{results['points_per_view_mean']:.0f} points per view")
    print(f"surface samples: {results['samples_per_mesh_mean']:.0f} per mesh, "
          f"{results['sampling_ms_per_mesh']:.1f} ms per mesh (once, cached)")
    print(f"labels: {n_labels} realistic grasps ({len(meshes)} objects x {args.points} points x "
          f"{args.orientations} orientations): {results['labels_per_s']:.0f}/s wall, "
          f"{results['labels_per_cpu_s']:.0f} per CPU-s ({results['threads']} threads)")
    print("mix: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in results["mix"].items()))
    for cat, r in results["per_category"].items():
        print(f"  {cat:10s} positive {100 * r['positive']:5.1f} %  collision {100 * r['collision']:5.1f} %  "
              f"{r['labels_per_s_single']:8.0f}/s")
    if "agreement" in results:
        a = results["agreement"]
        print(f"fast vs reference: {a['agree']}/{a['grasps']} agree ({100 * a['rate']:.3f} %); "
              f"reference {results['reference_labels_per_s']:.0f} labels/s")
    print(f"load average (1 min): {results['load_average_1min_start']:.2f} at start, "
          f"{results['load_average_1min_end']:.2f} at end")
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=2))
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
