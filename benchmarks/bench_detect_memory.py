"""Benchmark: resident memory over many detections on a user's cloud in one process.

The Python call of ``python -m stack.detect`` (:func:`stack.detection.on_data.detect_points`,
the table fit included) runs ``--detections`` times (10,000) on one small cloud: the detect
tests' scene (a box, a cylinder and a bottle on a table, :mod:`stack.groundtruth.table_scene`)
rendered at 640 x 480 and thinned to every ``--stride``-th point (7,680 points), with one
detector loaded once (``--detector``, the shipped weights and QDParams unless ``--samples``
changes n_samples). Each call draws its plane-fit samples from another seed. Printed every
``--every`` detections: the resident set size (``/proc/self/statm``), its change since the
first report, and the mean seconds per detection since the last report; written as JSON.

Usage: python benchmarks/bench_detect_memory.py [--detections 10000] [--every 1000]
       [--detector qd] [--samples 500] [--threads 1] [--json out/bench_detect_memory.json]
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def rss_mib() -> float:
    """Resident set size of this process, MiB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--detections", type=int, default=10_000)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--detector", default="qd")
    parser.add_argument("--samples", type=int, default=500, help="QDParams.n_samples (shipped: 500)")
    parser.add_argument("--stride", type=int, default=40)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--json", default="out/bench_detect_memory.json")
    args = parser.parse_args()

    import torch

    from stack.detection.on_data import detect_points, make_data_detector
    from stack.detection.qd import QDParams
    from stack.groundtruth.table_scene import make_table_scene
    from stack.objects import make_object

    torch.set_num_threads(args.threads)
    objects = [make_object(c, np.random.default_rng([5, i])) for i, c in
               enumerate(["box", "cylinder", "bottle"])]
    points = make_table_scene(objects, seed=1).render().points_C[::args.stride]
    detector = make_data_detector(args.detector, params=QDParams(n_samples=args.samples))
    trace = []
    start = rss_mib()
    print(f"{len(points)} points, {args.detector}, n_samples {args.samples}; RSS before the first "
          f"detection {start:.1f} MiB")
    t_last, grasps = time.perf_counter(), 0
    for k in range(1, args.detections + 1):
        r = detect_points(points, detector=detector, seed=k)
        grasps += len(r.grasps)
        if k % args.every == 0 or k == 1:
            now = time.perf_counter()
            n = 1 if k == 1 else args.every
            row = {"detections": k, "rss_mib": rss_mib(), "s_per_detection": (now - t_last) / n}
            row["change_mib"] = row["rss_mib"] - (trace[0]["rss_mib"] if trace else row["rss_mib"])
            trace.append(row)
            print(f"{k:>6} detections: RSS {row['rss_mib']:8.1f} MiB ({row['change_mib']:+6.1f} since "
                  f"the first), {1e3 * row['s_per_detection']:6.1f} ms per detection", flush=True)
            t_last = now
    after_warmup = trace[1]["rss_mib"] if len(trace) > 1 else trace[0]["rss_mib"]
    results = {"points": int(len(points)), "detector": args.detector, "n_samples": args.samples,
               "threads": args.threads, "detections": args.detections,
               "mean_grasps": grasps / args.detections,
               "trace": trace, "growth_after_first_report_mib": trace[-1]["rss_mib"] - after_warmup,
               "load_average": os.getloadavg()}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1))
    print(f"growth from {trace[1]['detections'] if len(trace) > 1 else 1} to {args.detections} detections: "
          f"{results['growth_after_first_report_mib']:+.1f} MiB; wrote {args.json}")


if __name__ == "__main__":
    main()
