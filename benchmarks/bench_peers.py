"""Benchmark: one detection by each detector on the same 640 x 480 table cloud, side by side.

The cloud is ``bench_qd``'s (``bench_gpd``'s scene, 3 boxes and 3 cylinders on a table, ray cast
at the wrist camera's resolution: about 300 000 points in C). Each detector is built as the loop
builds it (``stack.detection.qd.make_qd_detector``: the scenario's numbers, 150 grasps kept) and
called on the whole cloud with its pose, the way the loop calls it; the calls alternate detector
by detector (``--repeats`` rounds after one warm-up call each), so load on a shared machine hits
them alike. Reported: the median wall time of a call, the grasps out, each detector's own stage
timings (``last_timing``), the threads each may use, and the process's peak memory.

Detectors: ``qd`` and ``gpd`` always; the peers (``gpg``, ``gpg-gc``, ``contact-graspnet``)
where installed (``QD_PEERS=1 ./venv-run ...``); a missing one is listed with the reason.

Usage: python benchmarks/bench_peers.py [--repeats 7] [--detectors qd,gpd,gpg,gpg-gc,contact-graspnet]
       [--json out/bench_peers.json]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

DEFAULT = "qd,gpd,gpg,gpg-gc,contact-graspnet"


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--detectors", default=DEFAULT)
    parser.add_argument("--json", default="out/bench_peers.json")
    args = parser.parse_args()

    import bench_gpd
    import torch

    from stack.detection.interface import DetectorError, Observation
    from stack.detection.qd import make_qd_detector
    from stack.geometry.hand import default_hand

    torch.set_num_threads(2)
    cloud, X_WC = bench_gpd.scene_points_C(640, 480)
    obs = Observation(points_C=cloud, X_WC=X_WC, table_z=0.0)
    hand = default_hand()
    dets, missing = {}, {}
    for name in [n.strip() for n in args.detectors.split(",") if n.strip()]:
        try:
            dets[name] = make_qd_detector(name, hand=hand)
        except DetectorError as e:
            missing[name] = str(e)
    times = {n: [] for n in dets}
    out = {n: 0 for n in dets}
    stages = {n: {} for n in dets}
    for d in dets.values():           # warm-up: compilation, first allocations
        d.detect(obs)
    for _ in range(args.repeats):
        for n, d in dets.items():
            t = time.perf_counter()
            g = d.detect(obs)
            times[n].append(time.perf_counter() - t)
            out[n] = len(g)
            for k, v in (getattr(d, "last_timing", None) or {}).items():
                stages[n].setdefault(k, []).append(1e3 * v)
    res = {"cloud_points": len(cloud), "repeats": args.repeats, "torch_threads": torch.get_num_threads(),
           "cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
           "detectors": {n: {"median_ms": 1e3 * float(np.median(times[n])),
                             "min_ms": 1e3 * float(np.min(times[n])), "grasps_out": out[n],
                             "stages_median_ms": {k: float(np.median(v)) for k, v in stages[n].items()}}
                         for n in dets},
           "missing": missing,
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "load_average_1min_after": os.getloadavg()[0]}
    base = res["detectors"].get("qd", {}).get("median_ms")
    print(f"{res['cloud_points']} points, {args.repeats} calls each, alternating; "
          f"load {res['load_average_1min']:.2f} -> {res['load_average_1min_after']:.2f}")
    print(f"{'detector':18s} {'median ms':>10s} {'min ms':>8s} {'x QD':>6s} {'grasps':>7s}  "
          "stages (median ms)")
    for n, r in res["detectors"].items():
        ratio = r["median_ms"] / base if base else float("nan")
        st = ", ".join(f"{k} {v:.0f}" for k, v in r["stages_median_ms"].items())
        print(f"{n:18s} {r['median_ms']:10.1f} {r['min_ms']:8.1f} {ratio:6.2f} {r['grasps_out']:7d}  {st}")
    for n, why in missing.items():
        print(f"{n:18s} not run: {why}")
    print(f"peak memory {res['peak_rss_mb']:.0f} MB")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
