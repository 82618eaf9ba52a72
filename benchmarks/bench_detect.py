"""Benchmark: ``python -m stack.detect`` per kind of input, wall time and its stages.

The detect tests' scene (a box, a cylinder and a bottle on a table, 0.56 m from the camera,
:mod:`stack.groundtruth.table_scene`) rendered at 640 x 480 (307,200 points) and written as a
``.ply``, a ``.pcd``, an ``.npy`` and a 16-bit depth ``.png`` with its intrinsics. For each:
the whole command as a process (``--processes`` runs: Python, torch and the weights loaded, the
files written; and the time to its answer, the grasp table it prints before writing them), and
in one process the median over ``--repeats`` calls after a warm-up of
:func:`stack.detection.on_data.detect_file` (a detector loaded once) by stage (reading, the
table fit, the detector) and of :func:`stack.io.detection_outputs.write_detection`.

Usage: python benchmarks/bench_detect.py [--repeats 5] [--processes 2] [--detector qd]
       [--json out/bench_detect.json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def write_inputs(folder: Path) -> dict[str, list[str]]:
    """The scene's inputs; kind -> the command's input arguments."""
    from stack.groundtruth.table_scene import make_table_scene
    from stack.io.cloud_files import write_view_files
    from stack.objects import make_object

    objects = [make_object(c, np.random.default_rng([5, i])) for i, c in
               enumerate(["box", "cylinder", "bottle"])]
    view = make_table_scene(objects, seed=1).render()
    write_view_files(folder, view.points_C, view.depth, view.intrinsics)
    return {"ply": [str(folder / "scene.ply")], "pcd": [str(folder / "scene.pcd")],
            "npy": [str(folder / "scene.npy")],
            "png": [str(folder / "depth.png"), "--intrinsics", str(folder / "camera.yaml")]}


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--detector", default="qd")
    parser.add_argument("--json", default="out/bench_detect.json")
    args = parser.parse_args()

    from stack.detection.on_data import detect_file, make_data_detector
    from stack.io.detection_outputs import write_detection

    results = {"detector": args.detector, "repeats": args.repeats, "kinds": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        inputs = write_inputs(tmp)
        detector = make_data_detector(args.detector)
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        for kind, argv in inputs.items():
            walls, answers = [], []
            for k in range(args.processes):
                t0 = time.perf_counter()
                command = [sys.executable, "-u", "-m", "stack.detect", *argv, "--detector", args.detector,
                           "--out", str(tmp / f"out_{kind}_{k}")]
                # stderr to a file: a pipe nobody reads while we wait for stdout could fill
                with tempfile.TemporaryFile("w+") as err_file, subprocess.Popen(
                        command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=err_file,
                        text=True) as proc:
                    # The answer: the grasp table, the command's first line on stdout (the
                    # files are written after it).
                    first = proc.stdout.readline()
                    answers.append(time.perf_counter() - t0)
                    proc.communicate()
                    err_file.seek(0)
                    err = err_file.read()
                walls.append(time.perf_counter() - t0)
                if proc.returncode != 0 or not first:
                    raise SystemExit(f"{kind}: exit {proc.returncode}\n{err}")
            kw = {"intrinsics": argv[2]} if kind == "png" else {}
            stages, writes = [], []
            for k in range(args.repeats + 1):  # the first is the warm-up
                r = detect_file(argv[0], detector=detector, **kw)
                t0 = time.perf_counter()
                write_detection(r, tmp / f"write_{kind}")
                if k:
                    stages.append(r.timing)
                    writes.append(time.perf_counter() - t0)
            med = {s: float(np.median([t[s] for t in stages])) for s in ("read", "table", "detect", "total")}
            row = {"process_wall_s": float(np.median(walls)), "process_answer_s": float(np.median(answers)),
                   **{f"{s}_s": v for s, v in med.items()},
                   "write_s": float(np.median(writes)), "points": r.source["points_used"],
                   "grasps": len(r.grasps)}
            results["kinds"][kind] = row
            print(f"{kind}: process {row['process_wall_s']:.2f} s (the grasp table printed after "
                  f"{row['process_answer_s']:.2f} s); in one process: read "
                  f"{row['read_s']:.3f} s, table {row['table_s']:.3f} s, detect {row['detect_s']:.3f} s, "
                  f"total {row['total_s']:.3f} s, writing the files {row['write_s']:.3f} s "
                  f"({row['points']} points, {row['grasps']} grasps)", flush=True)
    results["load_average"] = os.getloadavg()
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1))
    print(f"load average {results['load_average']}; wrote {args.json}")


if __name__ == "__main__":
    main()
