"""Benchmark: one full QD detection (500 points in, 150 grasps out) on this machine's CPU, the
reference path and the fast path side by side.

The scene is ``bench_gpd``'s (3 boxes and 3 cylinders on a table, one camera 0.55 m above it,
tilted 20 deg), ray cast at the wrist camera's 640 x 480: about 300 000 points in C, voxel-
downsampled by the detector to at most 40 000 (2 mm). ``QDDetector.load()`` runs with the
paper's numbers (500 samples above the table, top 20 orientations each, 300 pushed and
classified, 150 kept) on the shipped weights, by these paths:

- ``old``: ``QDParams(fast=False, bf16=False)``, every stage by its reference implementation
  (the code before the fast kernels: numpy sorts and gathers, the networks' NCHW forward);
- ``new``: ``QDParams()``, the default: the fast kernels, each network's precision chosen for
  this CPU (:func:`stack.detection.networks.choose_precision`);
- ``new fp32`` (``fast=True, bf16=False``) and ``new bf16`` (``fast=True, bf16=True``), so
  that what the kernels buy and what the precision buys can be told apart;
- ``new, no body``: the default path with the hand's fingers and palm only
  (``HandGeometry.without_body()``), so that what testing the 2F-85's chassis and camera in the
  push costs can be read off beside ``new``;
- ``new, as pushed``: the default path with the hands left where the push put them
  (``center=False, standoff=0``), what the centring (stage ``center``) costs beside ``new``;
- ``new, no contact``: the default path with ``contact_weight=0`` (the default is 0.3), what
  scaling the scores by the aligned fraction (stage ``contact``) costs in ``new``.

The paths alternate call by call (``--repeats`` rounds after a warm-up each), so a machine
shared with other work slows them alike; reported are the medians of the wall time of
``detect_cloud`` and of each stage (prepare: NaN filter, depth cut and downsampling, the
sample draw and the point grid; height maps; crops; ROT; push; normals; GC images; GC), the
ratio new / old, and whether the paths return the same grasps. Also:

- the CPU's flags (AVX2, AVX-512, AMX) and the precision chosen with its calibration;
- the CPU's peak arithmetic rate, measured in this run: the best of a large matmul in fp32
  and in bf16, and each network's achieved rate (2 x multiply-adds x images / seconds of its
  stage) against the peak of the precision it ran in;
- the network stage alone for other sizes (GPD's 20/50/500 widths; the paper's 60 x 60
  input), so the choice of sizes can be checked;
- QD:ROT and QD:GC on the same cloud (new path), and the process's peak memory.

To see roughly what a CPU with AVX2 only would do, on one with more: cap torch's and oneDNN's
kernels and numba's target (its cache elsewhere, as it compiles anew for that CPU)::

    ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2 NUMBA_CPU_NAME=haswell \
        NUMBA_CACHE_DIR=/tmp/numba_haswell python benchmarks/bench_qd.py

(``choose_precision`` then takes fp32: the cap leaves oneDNN no bf16 instructions.)

Usage: python benchmarks/bench_qd.py [--repeats 15] [--json out/bench_qd.json] [--quick]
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

STAGES = ("prepare", "height_maps", "crops", "rot", "push", "normals", "gc_images", "gc", "center", "contact")
CPU_FLAGS = ("avx2", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile", "amx_bf16", "amx_int8")


def peak_gflops(torch, dtype, n: int = 2048, repeats: int = 7) -> float:
    """Best rate of an n x n x n matmul in ``dtype`` (GFLOP/s): the CPU's peak as torch reaches it."""
    a = torch.randn(n, n).to(dtype)
    b = torch.randn(n, n).to(dtype)
    a @ b
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n ** 3 / best / 1e9


def side_by_side(dets: dict, cloud, X_WC, repeats: int) -> dict:
    """Each detector's median wall time and stages, the detectors called in turn."""
    first = {}
    for k, d in dets.items():   # warm-up: numba's compiled kernels, oneDNN's, the calibration
        first[k] = d.detect_cloud(cloud, X_WC=X_WC, table_z=0.0)
    totals = {k: [] for k in dets}
    stages = {k: {} for k in dets}
    counts = {k: [] for k in dets}
    for _ in range(repeats):
        for k, d in dets.items():
            t0 = time.perf_counter()
            g = d.detect_cloud(cloud, X_WC=X_WC, table_z=0.0)
            totals[k].append(time.perf_counter() - t0)
            counts[k].append(len(g))
            for s, v in d.last_timing.items():
                stages[k].setdefault(s, []).append(v)
    ref = next(iter(first.values()))
    out = {}
    for k in dets:
        same = all(np.array_equal(getattr(first[k], a), getattr(ref, a))
                   for a in ("poses", "widths", "scores"))
        out[k] = {"detect_ms": 1e3 * float(np.median(totals[k])),
                  "stages_ms": {s: 1e3 * float(np.median(v)) for s, v in stages[k].items()},
                  "grasps_out": int(np.median(counts[k])), "same_grasps_as_first": bool(same),
                  "precision": dets[k].precision}
    return out


def network_only(arch_kwargs, n, repeats, bf16=False):
    """(seconds, GFLOP/s) of the network alone on n random images (the fast predict)."""
    from timing import median_time

    from stack.detection.networks import Architecture, QDNet, predict

    net = QDNet(Architecture(**arch_kwargs))
    S = arch_kwargs["image_size"]
    x = np.random.default_rng(0).random((n, arch_kwargs["in_channels"], S, S)).astype(np.float32)
    t = median_time(lambda: predict(net, x, bf16=bf16), repeats)
    return t, 2.0 * net.arch.multiply_adds() * n / t / 1e9


def print_table(res: dict) -> None:
    runs = res["detection"]
    names = list(runs)
    w = max(len(n) for n in names) + 2
    print(f"\nCPU flags: {' '.join(res['cpu_flags']) or '-'}; torch threads {res['torch_threads']}; "
          f"load average {res['load_average_1min']:.2f} -> {res['load_average_1min_after']:.2f}")
    peak = res["peak_gflops"]
    emulated = " (emulated: no bf16 hardware in use)" if not res["bf16_hardware"] else ""
    print(f"peak: fp32 {peak['fp32']:.0f} GFLOP/s, bf16 {peak['bf16']:.1f} GFLOP/s{emulated} "
          f"(matmul {peak['n']}^3)")
    for k, v in res["precision_choice"].items():
        print(f"precision chosen for {k}: {v['choice']} ({v['reason']})")
    print("\n" + "stage".ljust(12) + "".join(n.rjust(w) for n in names) + "  new/old".rjust(10))
    for s in (*STAGES, "total"):
        vals = [runs[n]["stages_ms"].get(s, float("nan")) for n in names]
        ratio = runs["new"]["stages_ms"].get(s, np.nan) / runs["old"]["stages_ms"].get(s, np.nan)
        print(s.ljust(12) + "".join(f"{v:{w}.2f}" for v in vals) + f"{ratio:10.2f}")
    print("detect_cloud".ljust(12) + "".join(f"{runs[n]['detect_ms']:{w}.2f}" for n in names)
          + f"{runs['new']['detect_ms'] / runs['old']['detect_ms']:10.2f}")
    print("same grasps as old: " + ", ".join(f"{n} {runs[n]['same_grasps_as_first']}" for n in names))
    print("\nnetworks, achieved GFLOP/s in their stage (% of the peak of the precision they ran in, or "
          "of fp32's where bf16 is emulated):")
    for n in names:
        e = res["network_rate"][n]
        print(f"  {n}: " + "; ".join(f"{k} {v['gflops']:.0f} in {v['precision']} ({100 * v['of_peak']:.1f} % "
                                      f"of {v['peak_of']})" for k, v in e.items()))


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", default="out/bench_qd.json")
    parser.add_argument("--quick", action="store_true", help="only the side-by-side detection and the peaks")
    args = parser.parse_args()

    import bench_gpd
    import torch

    from stack.detection.networks import choose_precision, cpu_flags, usable_bf16_flags
    from stack.detection.qd import QDDetector, QDParams
    from stack.geometry.hand import default_hand

    torch.set_num_threads(2)
    flags = cpu_flags()
    # The bench_gpd scene at the wrist camera's resolution.
    cloud, X_WC = bench_gpd.scene_points_C(640, 480)
    res = {"cloud_points": len(cloud), "torch_threads": torch.get_num_threads(),
           "load_average_1min": os.getloadavg()[0], "repeats": args.repeats,
           "cpu_flags": [f for f in CPU_FLAGS if f in flags]}
    dets = {"old": QDDetector.load(params=QDParams(fast=False, bf16=False)),
            "new": QDDetector.load(params=QDParams()),
            "new fp32": QDDetector.load(params=QDParams(fast=True, bf16=False)),
            "new bf16": QDDetector.load(params=QDParams(fast=True, bf16=True)),
            "new, no body": QDDetector.load(params=QDParams(), hand=default_hand().without_body()),
            "new, as pushed": QDDetector.load(params=QDParams(center=False, standoff=0.0)),
            "new, no contact": QDDetector.load(params=QDParams(contact_weight=0.0))}
    res["detection"] = side_by_side(dets, cloud, X_WC, args.repeats)
    det = dets["new"]
    res["precision_choice"] = {
        "rot": choose_precision(det.rot_net.arch, batch=det.params.n_samples),
        "gc": choose_precision(det.gc.net.arch, batch=256)}
    res["bf16_hardware"] = usable_bf16_flags()
    res["peak_gflops"] = {"n": 2048, "fp32": peak_gflops(torch, torch.float32),
                          "bf16": peak_gflops(torch, torch.bfloat16)}
    res["network_rate"] = {}
    n_gc = det.last_counts["placed"]
    for name, d in dets.items():
        st = res["detection"][name]["stages_ms"]
        rates = {}
        for key, net, n_img in (("rot", d.rot_net, d.params.n_samples), ("gc", d.gc.net, n_gc)):
            prec = d.precision[key]
            gf = 2.0 * net.arch.multiply_adds() * n_img / (st[key] / 1e3) / 1e9
            # Emulated bf16 has no peak of its own: the CPU's is fp32's.
            of = prec if res["bf16_hardware"] else "fp32"
            rates[key] = {"images": n_img, "gflops": gf, "precision": prec, "peak_of": of,
                          "of_peak": gf / res["peak_gflops"][of]}
        res["network_rate"][name] = rates
    if not args.quick:
        for mode in ("qd-rot", "qd-gc"):
            d = QDDetector.load(mode=mode)
            r = side_by_side({mode: d}, cloud, X_WC, max(3, args.repeats // 5))[mode]
            res[mode] = {k: r[k] for k in ("detect_ms", "grasps_out", "stages_ms")}
        alt = {}
        for name, kw in {
            "ours 3x32x32 16/32/256": dict(in_channels=3, image_size=32, outputs=196),
            "GPD widths 3x32x32 20/50/500": dict(in_channels=3, image_size=32, outputs=196, conv1=20,
                                                 conv2=50, hidden=500),
            "paper input 3x60x60 16/32/256": dict(in_channels=3, image_size=60, outputs=196),
            "paper input + GPD widths 3x60x60 20/50/500": dict(in_channels=3, image_size=60, outputs=196,
                                                              conv1=20, conv2=50, hidden=500),
        }.items():
            t, gf = network_only(kw, 500, args.repeats)
            tb, gfb = network_only(kw, 500, args.repeats, bf16=True)
            alt[name] = {"rot_500_ms_fp32": 1e3 * t, "gflops_fp32": gf, "rot_500_ms_bf16": 1e3 * tb,
                         "gflops_bf16": gfb}
        res["network_sizes"] = alt
    res["load_average_1min_after"] = os.getloadavg()[0]
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(res, indent=1))
    print_table(res)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
