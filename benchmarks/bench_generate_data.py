"""Benchmark: wall time of the dataset command, labels per second, and the paper-scale extrapolation.

Runs ``python -m stack.generate_data`` (the committed command, as a subprocess, process pool
start-up and numba loading included) on a fresh temporary folder, then extrapolates linearly in
views to the paper-scale run: 300 objects x 20 views x 100 points x 196 orientations
(117.6 M ROT labels). Also times the stages of one view in this process (render, push to
contact, label) on the first few views, to say where the time goes.

Usage: python benchmarks/bench_generate_data.py [--objects 10] [--views 4] [--samples 100]
           [--workers 2] [--object-set household] [--seed 0] [--json out/bench_generate_data.json]
           [--keep DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PAPER = {"objects": 300, "views": 20, "samples": 100, "orientations": 196}


def stage_times(object_set: str, seed: int, n_views: int, samples: int) -> dict:
    """Median seconds per view of render / push / label on ``n_views`` views of object 0..."""
    from stack.detection import hypotheses
    from stack.geometry import push
    from stack.geometry.hand import default_hand
    from stack.groundtruth import labels, render
    from stack.objects import make_object_set

    hand = default_hand()
    R = hypotheses.orientation_set()
    objects = make_object_set(object_set, n_views, seed)
    t = {"render_s": [], "push_s": [], "label_s": [], "cloud_points": []}
    for i, obj in enumerate(objects):
        rng = np.random.default_rng([seed, i])
        mesh = render.random_scale(obj.mesh, rng)
        X_OC = render.view_poses(1, rng=rng)[0]
        t0 = time.perf_counter()
        view = render.render_view(mesh, X_OC)
        t1 = time.perf_counter()
        pts = view.points_C
        if len(pts) > 8192:
            pts = pts[np.sort(rng.choice(len(pts), 8192, replace=False))]
        centers = pts[rng.choice(len(pts), samples, replace=False)]
        poses, valid = push.push_to_contact(pts, centers, R, hand)
        t2 = time.perf_counter()
        labels.label_grasps(mesh, np.linalg.inv(X_OC), poses[valid], hand)
        t3 = time.perf_counter()
        if i == 0:
            continue  # warm-up (numba)
        t["render_s"].append(t1 - t0)
        t["push_s"].append(t2 - t1)
        t["label_s"].append(t3 - t2)
        t["cloud_points"].append(len(view.points_C))
    return {k: float(np.median(v)) for k, v in t.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--object-set", default="household")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stage-views", type=int, default=6,
                        help="views timed stage by stage (first is warm-up)")
    parser.add_argument("--json", default="out/bench_generate_data.json")
    parser.add_argument("--keep", default=None, help="write the dataset here instead of a temporary folder")
    args = parser.parse_args()

    out = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_generate_data_")) / "data"
    cmd = [sys.executable, "-m", "stack.generate_data", "--object-set", args.object_set,
           "--views", str(args.views), "--samples", str(args.samples), "--objects", str(args.objects),
           "--workers", str(args.workers), "--seed", str(args.seed), "--out", str(out), "--no-progress"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"generate_data failed ({r.returncode}):\n{r.stderr}")
    manifest = json.loads((out / "manifest.json").read_text())
    totals = manifest["totals"]
    data_bytes = sum(e["bytes"] for e in manifest["chunks"].values())
    views = totals["views"] + totals["views_skipped"]
    paper_views = PAPER["objects"] * PAPER["views"]
    paper_labels = paper_views * PAPER["samples"] * PAPER["orientations"]
    scale = paper_views / views * (PAPER["samples"] / args.samples)
    results = {
        "run": {"objects": args.objects, "views": args.views, "samples": args.samples,
                "workers": args.workers, "object_set": args.object_set, "seed": args.seed,
                "cpus": os.cpu_count(),
                "load_average_1min_at_end": os.getloadavg()[0]},
        "wall_s": round(wall, 2),
        "views_done": totals["views"], "views_skipped": totals["views_skipped"],
        "rot_labels": totals["rot_labels"],
        "rot_positive_fraction": totals["rot_positives"] / max(1, totals["rot_labels"]),
        "rot_valid_fraction": totals["rot_valid"] / max(1, totals["rot_labels"]),
        "gc_poses": totals["gc_poses"],
        "labels_per_s": round(totals["rot_labels"] / wall),
        "views_per_s": round(views / wall, 3),
        "data_bytes": data_bytes,
        "paper_scale": {
            **PAPER, "rot_labels": paper_labels,
            "extrapolated_wall_h": round(wall * scale / 3600, 2),
            "extrapolated_gc_poses_max": paper_views * 100,
            "extrapolated_data_gb": round(data_bytes / views * paper_views / 1e9, 2),
            "note": "linear in views (and in samples per view); start-up counted once per run, so "
                    "this slightly overestimates",
        },
    }
    results["stages_per_view_s"] = stage_times(args.object_set, args.seed, args.stage_views, args.samples)
    if not args.keep:
        shutil.rmtree(out.parent, ignore_errors=True)
    ps = results["paper_scale"]
    st = results["stages_per_view_s"]
    print(f"generate_data {args.objects} objects x {args.views} views x {args.samples} samples, "
          f"{args.workers} workers: {wall:.1f} s, {results['labels_per_s']} labels/s, "
          f"{results['views_per_s']} views/s, {data_bytes / 1e6:.1f} MB")
    print(f"  per view, one process: render {st['render_s'] * 1e3:.0f} ms, push {st['push_s'] * 1e3:.0f} ms, "
          f"label {st['label_s'] * 1e3:.0f} ms ({st['cloud_points']:.0f} cloud points)")
    print(f"  paper scale ({ps['rot_labels'] / 1e6:.1f} M ROT labels): {ps['extrapolated_wall_h']:.2f} h, "
          f"{ps['extrapolated_data_gb']:.1f} GB")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    print(f"  written to {args.json}")


if __name__ == "__main__":
    main()
