"""Benchmark: is QD's fast path exactly as accurate as the reference path? The README's antipodal
evaluation (``python -m stack.evaluate``: household objects, seed 1, 100 points per view) run
for QD alone by each path and precision, on the same test views:

- ``reference-fp32``: ``QDParams(fast=False, bf16=False)``, every stage by its reference
  implementation (the code before the fast kernels);
- ``fast-fp32``: the fast kernels in fp32 (the same grasps as the reference, bit for bit);
- ``fast-bf16``: the fast kernels, both networks in bfloat16;
- ``fast-auto``: the default, each network's precision chosen for this CPU.

Printed per variant: the average precision, the positives among the detections, the
precision chosen, the detector's seconds per view (as ``evaluate`` times them, both stages) and
the difference of AP from ``reference-fp32``; the seconds in all are the whole evaluation's
(the test views are made once, by the first variant). The README's figure is
``--objects 45 --views 10`` (450 views: on 2 cores, half a minute for the reference path and
a quarter of a minute for each fast one, once the first variant has made the test views).

Usage: python benchmarks/bench_qd_accuracy.py [--objects 45] [--views 10]
       [--variants reference-fp32,fast-fp32,fast-bf16,fast-auto] [--eval-data DIR] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

PRECISIONS = {"fp32": False, "bf16": True, "auto": None}


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", type=int, default=45)
    parser.add_argument("--views", type=int, default=10)
    parser.add_argument("--variants", default="reference-fp32,fast-fp32,fast-bf16,fast-auto")
    parser.add_argument("--eval-data", default=None,
                        help="where the test views go (default: evaluate's folder for these counts)")
    parser.add_argument("--json", default="out/bench_qd_accuracy.json")
    args = parser.parse_args()
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        path, _, prec = v.partition("-")
        if path not in ("reference", "fast") or prec not in PRECISIONS:
            parser.error(f"unknown variant {v!r}: write PATH-PRECISION, PATH reference or fast, "
                         f"PRECISION one of {', '.join(PRECISIONS)}")

    # Imported here so that --help and a wrong --variants answer at once.
    from stack.evaluation.benchmark import BenchmarkConfig, run_benchmark

    out = {"objects": args.objects, "views": args.views, "variants": {}}
    for v in variants:
        path, _, prec = v.partition("-")
        cfg = BenchmarkConfig(object_set="household", objects=args.objects, views=args.views,
                              samples=100, methods=("qd",), seed=1, eval_data=args.eval_data,
                              quiet=True, fast=path == "fast", bf16=PRECISIONS[prec])
        t0 = time.perf_counter()
        results = run_benchmark(cfg)
        m = results["methods"]["qd"]
        out["variants"][v] = {"average_precision": m["average_precision"], "positives": m.get("positives"),
                              "precision": results["config"]["precision"]["qd"],
                              "detection_s_per_view": m["seconds"] / m["views"],
                              "seconds": time.perf_counter() - t0}
        print(f"{v:15s} AP {m['average_precision']:.4f}  positives {m.get('positives')}  "
              f"precision {results['config']['precision']['qd']}  {1e3 * m['seconds'] / m['views']:.1f} ms "
              f"per view  ({out['variants'][v]['seconds']:.0f} s in all)", flush=True)
    base = out["variants"].get("reference-fp32")
    if base:
        for v, r in out["variants"].items():
            r["ap_minus_reference"] = r["average_precision"] - base["average_precision"]
            print(f"{v:15s} AP - reference-fp32 = {r['ap_minus_reference']:+.4f}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1))
    print(f"written: {args.json}")


if __name__ == "__main__":
    main()
