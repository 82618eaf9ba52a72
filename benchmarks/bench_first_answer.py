"""Benchmark: how long the first QD detection of a new process takes, and whether numba compiled.

Run it in a fresh process (it is one): the figures are the import of ``stack.detection.qd``,
``QDDetector.load()`` (the shipped weights), the first ``detect_cloud`` on the ``bench_gpd``
scene ray cast at the wrist camera's 640 x 480 (about 300 000 points; QD's paper numbers), and
the second one (everything warm). The first detection is where numba's kernels are compiled,
or loaded from its on-disk cache when ``python -m stack.warm_up`` (which ``venv-run`` runs at
install time) or an earlier run left one: the script counts, over every ``cache=True`` kernel
of the modules the detection loaded, the signatures compiled in this process (cache misses)
and those loaded (cache hits).

Usage: python benchmarks/bench_first_answer.py [--json out/bench_first_answer.json]
"""
from __future__ import annotations

import time

T_START = time.perf_counter()

import argparse  # noqa: E402  (the clock starts before the imports)
import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))


def cached_kernels():
    """(name, dispatcher) of every ``cache=True`` numba kernel of the modules loaded so far."""
    from numba.core.registry import CPUDispatcher

    out = []
    for mod_name, mod in sorted(sys.modules.items()):
        if not mod_name.startswith("stack.") or mod is None:
            continue
        for name, obj in vars(mod).items():
            if (isinstance(obj, CPUDispatcher) and obj.__module__ == mod_name
                    and type(obj._cache).__name__ != "NullCache"):
                out.append((f"{mod_name}.{name}", obj))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", default="out/bench_first_answer.json")
    args = parser.parse_args()

    import bench_gpd

    cloud, X_WC = bench_gpd.scene_points_C(640, 480)
    t0 = time.perf_counter()
    from stack.detection.qd import QDDetector
    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    det = QDDetector.load()
    t_load = time.perf_counter() - t0
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        grasps = det.detect_cloud(cloud, X_WC=X_WC, table_z=0.0)
        times.append(time.perf_counter() - t0)

    hits = misses = 0
    compiled = []
    for name, kernel in cached_kernels():
        hits += sum(kernel.stats.cache_hits.values())
        m = sum(kernel.stats.cache_misses.values())
        misses += m
        if m:
            compiled.append(name)
    res = {"cloud_points": len(cloud), "grasps": len(grasps), "import_qd_s": t_import,
           "load_s": t_load, "first_detect_s": times[0], "second_detect_s": times[1],
           "process_to_first_answer_s": time.perf_counter() - T_START - times[1],
           "kernel_signatures_loaded_from_cache": hits, "kernel_signatures_compiled": misses,
           "kernels_compiled": compiled, "load_average_1min": os.getloadavg()[0]}
    for k, v in res.items():
        print(f"{k:36s} {v:.2f}" if isinstance(v, float) else f"{k:36s} {v}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
