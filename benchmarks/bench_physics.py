"""Benchmark: one physics grasp trial's wall time, and trials per second through the executor.

The trials are top-down grasps at the centre of ``--objects`` BBBCM objects (the first few of
``make_object_set("bbbcm", n, 1, stream=LOOP_STREAM)``), each repeated to make ``--trials``
tasks, with the full protocol (close 0.6 s, 8 s shake, 0.5 s rest: 9.4 s simulated) unless
``--shake-cycles`` says otherwise. Reported, in one run so the ratios compare on this shared
machine: a trial's median and worst wall time in this process (serial), then trials per second
through Ray with 1 and with 2 workers (a local Ray instance started for each) and through the
local process pool with 2 workers; each backend's results land in a scratch result store.

With ``--variant NAME=YAML`` (repeatable; ``systems.physics_trial.TrialConfig`` fields, e.g.
``"before={time_step: 0.002}"``) only the serial part runs, once per variant in turn for
``--repeats`` rounds, and the variants are printed side by side: a simulated trial's median
wall time, its ratio to the first variant's, and whether every trial's outcome is the first's.

Usage: python benchmarks/bench_physics.py [--trials 8] [--objects 4] [--shake-cycles 4]
           [--variant NAME=YAML ...] [--repeats 1] [--json out/bench_physics.json]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def trial_task(obj, X_OG, config):
    from systems.physics_trial import TrialConfig, run_trial

    r = run_trial(obj, np.asarray(X_OG), config=TrialConfig(**config))
    return {"outcome": r.outcome, "wall_s": r.wall_s, "sim_time": r.sim_time}


def make_tasks(trials: int, n_objects: int, config: dict) -> list:
    """``trials`` tasks (name, args of :func:`trial_task`): top-down grasps 1.5 cm below the top
    of the first ``n_objects`` BBBCM objects of the robot experiments' stream, in turn."""
    from stack.geometry.grasp import make_pose
    from stack.objects import make_object_set
    from stack.objects.sets import LOOP_STREAM

    objects = make_object_set("bbbcm", n_objects, 1, stream=LOOP_STREAM)
    tasks = []
    for k in range(trials):
        obj = objects[k % len(objects)]
        e = obj.mesh.extents
        axis = [1, 0, 0] if e[0] <= e[1] else [0, 1, 0]
        top = float(obj.mesh.bounds[1, 2])
        # G 1.5 cm below the top: the fingers straddle the top of the object
        tasks.append((f"t{k}", (obj, make_pose([0, 0, -1], axis, [0, 0, top - 0.015]), config)))
    return tasks


def cfg_duration(config) -> float:
    from systems.physics_trial import TrialConfig

    return TrialConfig(**config).duration


def compare_variants(args, config: dict) -> None:
    """The serial trials under each variant, in turn, side by side."""
    import yaml

    variants = []
    for v in args.variant:
        name, _, text = v.partition("=")
        variants.append((name, {**config, **(yaml.safe_load(text) or {})}))
    runs = {name: [] for name, _ in variants}
    trial_task(*make_tasks(1, args.objects, variants[0][1])[0][1])  # warm-up
    for rep in range(args.repeats):
        for name, cfg in variants:
            results = [trial_task(*a) for _, a in make_tasks(args.trials, args.objects, cfg)]
            runs[name].append(results)
            full = [r["wall_s"] for r in results if r["outcome"] != "starts_in_collision"]
            print(f"[{name}, run {rep + 1}] a simulated trial: median {np.median(full):.2f} s "
                  f"({len(full)} of {args.trials}); outcomes {[r['outcome'] for r in results]}", flush=True)
    ref = variants[0][0]

    def median(name):
        return float(np.median([r["wall_s"] for rs in runs[name] for r in rs
                                if r["outcome"] != "starts_in_collision"]))

    out = {"trials": args.trials, "shake_cycles": args.shake_cycles, "repeats": args.repeats, "variants": {}}
    print(f"\nside by side ({args.trials} trials x {args.repeats}; ratios to {ref}):")
    for name, cfg in variants:
        same = all([r["outcome"] for r in rs] == [r["outcome"] for r in runs[ref][0]] for rs in runs[name])
        out["variants"][name] = {"config": cfg, "simulated_trial_median_s": median(name),
                                 "speed_up": median(ref) / median(name), "same_outcomes": same,
                                 "outcomes": [r["outcome"] for r in runs[name][0]]}
        print(f"  {name:<12} median {median(name):.2f} s  speed-up {median(ref) / median(name):.2f}  "
              f"same outcomes as {ref}: {'yes' if same else 'no'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--objects", type=int, default=4)
    parser.add_argument("--shake-cycles", type=int, default=4)
    parser.add_argument("--variant", action="append", default=[],
                        help="NAME=YAML TrialConfig overrides (repeatable; the first is the reference)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", default="out/bench_physics.json")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.WARNING)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from stack.executor.tasks import ResultStore, run_tasks

    config = {"shake_cycles_z": args.shake_cycles, "shake_cycles_rot": args.shake_cycles}
    if args.variant:
        return compare_variants(args, config)
    tasks = make_tasks(args.trials, args.objects, config)
    out = {"trials": args.trials, "shake_cycles": args.shake_cycles, "cpus": os.cpu_count()}

    # serial, in this process (after one warm-up trial)
    trial_task(*tasks[0][1])
    walls, outcomes = [], []
    t0 = time.perf_counter()
    for _, a in tasks:
        r = trial_task(*a)
        walls.append(r["wall_s"])
        outcomes.append(r["outcome"])
    serial = time.perf_counter() - t0
    # trials that start in collision end at once: time the simulated ones apart
    full = [w for w, o in zip(walls, outcomes) if o != "starts_in_collision"] or [float("nan")]
    out["serial"] = {"trial_median_s": float(np.median(walls)), "trial_max_s": float(np.max(walls)),
                     "simulated_trial_median_s": float(np.median(full)), "simulated_trials": len(full),
                     "trials_per_s": args.trials / serial, "sim_s_per_trial": cfg_duration(config),
                     "outcomes": outcomes}
    print(f"one simulated trial ({cfg_duration(config):.1f} s simulated, {len(full)} of {args.trials}; "
          f"the rest start in collision): median {np.median(full):.2f} s, "
          f"worst {np.max(walls):.2f} s wall; serial "
          f"{args.trials / serial:.3f} trials/s; outcomes {outcomes}", flush=True)
    for backend, workers in (("ray", 1), ("ray", 2), ("process", 2)):
        with tempfile.TemporaryDirectory() as d:
            store = ResultStore(Path(d) / "r.jsonl")
            c = run_tasks(trial_task, tasks, store, workers=workers, backend=backend, progress=False)
            ok = sum(r["ok"] for r in store.records())
        rate = args.trials / c["wall_s"]
        out[f"{backend}_{workers}"] = {"wall_s": c["wall_s"], "trials_per_s": rate, "ok": ok}
        print(f"{backend} with {workers} worker(s): {rate:.3f} trials/s "
              f"({c['wall_s']:.1f} s for {args.trials}, start-up included; {ok} ok)", flush=True)
    s = out["serial"]["trials_per_s"]
    print("ratios to serial: " + ", ".join(f"{k} {v['trials_per_s'] / s:.2f}x" for k, v in out.items()
                                           if isinstance(v, dict) and k != "serial"))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
