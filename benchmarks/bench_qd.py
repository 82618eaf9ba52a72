"""Benchmark: one full QD detection (500 points in, 150 grasps out) on this machine's CPU.

The scene is ``bench_gpd``'s (3 boxes and 3 cylinders on a table, one camera 0.55 m above it,
tilted 20 deg), ray cast at the wrist camera's 640 x 480: about 300 000 points in C, voxel-
downsampled by the detector to at most 40 000 (2 mm). ``QDDetector.load()`` runs with the
paper's numbers (500 samples above the table, top 20 orientations each, 300 pushed and
classified, 150 kept) on the shipped weights. Reported, over ``--repeats`` runs after a warm-up:

- the median wall time of ``detect`` and the median of each stage (prepare: NaN filter and
  downsampling and the sample draw and the point grid; height maps; crops; ROT; push;
  normals; GC images; GC), fp32 and with bf16 autocast (AMX) for both networks;
- each network's achieved GFLOP/s in its stage (2 x multiply-adds x images / seconds) against
  the CPU's fp32 peak (about 330 GFLOP/s on these 2 cores, docs/DESIGN.md);
- the network stage alone for other sizes (GPD's 20/50/500 widths; the paper's 60 x 60
  input), so the choice of sizes can be checked;
- QD:ROT and QD:GC on the same cloud, and the process's peak memory.

Usage: python benchmarks/bench_qd.py [--repeats 9] [--json out/bench_qd.json]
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


def stage_medians(det, cloud, X_WC, repeats):
    det.detect_cloud(cloud, X_WC=X_WC, table_z=0.0)
    totals, stages, counts = [], {}, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        g = det.detect_cloud(cloud, X_WC=X_WC, table_z=0.0)
        totals.append(time.perf_counter() - t0)
        counts.append(len(g))
        for k, v in det.last_timing.items():
            stages.setdefault(k, []).append(v)
    return (float(np.median(totals)), {k: float(np.median(v)) for k, v in stages.items()},
            int(np.median(counts)))


def network_only(arch_kwargs, n, repeats, bf16=False):
    """(seconds, GFLOP/s) of the network alone on n random images."""
    from timing import median_time

    from stack.detection.networks import Architecture, QDNet, predict

    net = QDNet(Architecture(**arch_kwargs))
    S = arch_kwargs["image_size"]
    x = np.random.default_rng(0).random((n, arch_kwargs["in_channels"], S, S)).astype(np.float32)
    t = median_time(lambda: predict(net, x, bf16=bf16), repeats)
    return t, 2.0 * net.arch.multiply_adds() * n / t / 1e9


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--json", default="out/bench_qd.json")
    args = parser.parse_args()

    import bench_gpd
    import torch

    from stack.detection.qd import QDDetector, QDParams

    torch.set_num_threads(2)
    # The bench_gpd scene at the wrist camera's resolution.
    cloud, X_WC = bench_gpd.scene_points_C(640, 480)
    res = {"cloud_points": len(cloud), "torch_threads": torch.get_num_threads(),
           "load_average_1min": os.getloadavg()[0], "repeats": args.repeats}
    for label, bf16 in (("fp32", False), ("bf16", True)):
        det = QDDetector.load(params=QDParams(bf16=bf16))
        total, stages, n_out = stage_medians(det, cloud, X_WC, args.repeats)
        rot_flops = 2.0 * det.rot_net.arch.multiply_adds() * det.params.n_samples
        gc_imgs = det.params.n_classify
        gc_flops = 2.0 * det.gc.net.arch.multiply_adds() * gc_imgs
        res[label] = {"detect_ms": 1e3 * total, "grasps_out": n_out,
                      "stages_ms": {k: 1e3 * v for k, v in stages.items()},
                      "rot_gflops": rot_flops / stages["rot"] / 1e9,
                      "gc_gflops_upper": gc_flops / stages["gc"] / 1e9}
    for mode in ("qd-rot", "qd-gc"):
        det = QDDetector.load(mode=mode)
        total, stages, n_out = stage_medians(det, cloud, X_WC, max(3, args.repeats // 3))
        res[mode] = {"detect_ms": 1e3 * total, "grasps_out": n_out,
                     "stages_ms": {k: 1e3 * v for k, v in stages.items()}}
    alt = {}
    for name, kw in {
        "ours 3x32x32 16/32/256": dict(in_channels=3, image_size=32, outputs=196),
        "GPD widths 3x32x32 20/50/500": dict(in_channels=3, image_size=32, outputs=196, conv1=20, conv2=50,
                                             hidden=500),
        "paper input 3x60x60 16/32/256": dict(in_channels=3, image_size=60, outputs=196),
        "paper input + GPD widths 3x60x60 20/50/500": dict(in_channels=3, image_size=60, outputs=196,
                                                          conv1=20, conv2=50, hidden=500),
    }.items():
        t, gf = network_only(kw, 500, args.repeats)
        tb, gfb = network_only(kw, 500, args.repeats, bf16=True)
        alt[name] = {"rot_500_ms_fp32": 1e3 * t, "gflops_fp32": gf, "rot_500_ms_bf16": 1e3 * tb,
                     "gflops_bf16": gfb}
    res["network_sizes"] = alt
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
