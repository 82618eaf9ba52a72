"""Check: do two physics_eval runs of the same grasps give the same trial outcomes?

For a change to the physics trial (its time step, say): run ``python -m stack.physics_eval`` twice
with the same flags but ``--trial`` (each run its own ``--results``), then compare them here,
grasp by grasp. The grasps must be the same (same key, same pose): the script checks this on the
runs' ``RESULTS.detections.npz`` and compares only those. Printed: the share of single trials
(the pose and its perturbations) with the same outcome, the share of robust labels unchanged,
the outcome transition counts, each detector's physics precision in both runs, and the median
trial wall time of each run (from its trial records; both runs should have shared a machine).

Usage: python benchmarks/compare_physics_runs.py A.json B.json [--json out/compare_physics.json]
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np


def _load(results: str):
    from stack.evaluation.physics import run_files
    from stack.executor.tasks import ResultStore

    files = run_files(results)
    for k in ("config", "trials", "detections"):
        if not files[k].is_file():
            sys.exit(f"compare_physics_runs: {files[k]} is missing; is {results} a physics_eval run?")
    with np.load(files["detections"]) as d:
        poses = {str(k): p for k, p in zip(d["key"], d["pose_OG"])}
        methods = {str(k): str(m) for k, m in zip(d["key"], d["method"])}
    store = ResultStore(files["trials"])
    config = json.loads(files["config"].read_text())
    return config, poses, methods, store


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--json", default="out/compare_physics.json")
    args = parser.parse_args(argv)
    ca, pa, ma, sa = _load(args.a)
    cb, pb, _, sb = _load(args.b)
    keys = sorted(k for k in pa if k in pb and np.array_equal(pa[k], pb[k]))
    if not keys:
        sys.exit("compare_physics_runs: the two runs share no grasp (same key and pose)")
    trials, labels, transitions = Counter(), Counter(), Counter()
    held = {r: Counter() for r in ("a", "b")}
    walls = {"a": [], "b": []}
    missing = 0
    for k in keys:
        ra, rb = sa.get(k), sb.get(k)
        if not (ra and rb and ra.get("ok") and rb.get("ok")):
            missing += 1
            continue
        a, b = ra["result"], rb["result"]
        for oa, ob in zip(a["outcomes"], b["outcomes"]):
            trials["same" if oa == ob else "changed"] += 1
            transitions[f"{oa} -> {ob}"] += 1
        labels["same" if a["label"] == b["label"] else "changed"] += 1
        held["a"][ma[k], a["label"]] += 1
        held["b"][ma[k], b["label"]] += 1
        walls["a"] += [w for w, o in zip(a["trial_wall_s"], a["outcomes"]) if o != "starts_in_collision"]
        walls["b"] += [w for w, o in zip(b["trial_wall_s"], b["outcomes"]) if o != "starts_in_collision"]
    n_t, n_l = sum(trials.values()), sum(labels.values())
    methods = sorted({m for m, _ in held["a"]})
    out = {"a": args.a, "b": args.b, "config_a": ca, "config_b": cb, "grasps": n_l, "trials": n_t,
           "grasps_without_both_labels": missing,
           "trial_outcomes_unchanged": trials["same"] / n_t if n_t else None,
           "labels_unchanged": labels["same"] / n_l if n_l else None,
           "transitions": dict(transitions.most_common()),
           "precision": {r: {m: held[r][m, True] / max(1, held[r][m, True] + held[r][m, False])
                             for m in methods} for r in ("a", "b")},
           "simulated_trial_median_s": {r: float(np.median(w)) if w else None for r, w in walls.items()}}
    print(f"{n_l} grasps in both runs ({missing} without a label in one of them), {n_t} trials")
    print(f"  trial outcomes unchanged: {trials['same']} of {n_t} "
          f"({100 * out['trial_outcomes_unchanged']:.1f} %)")
    print(f"  robust labels unchanged:  {labels['same']} of {n_l} ({100 * out['labels_unchanged']:.1f} %)")
    for t, c in transitions.most_common():
        print(f"    {c:5d}  {t}")
    for m in methods:
        p = out["precision"]
        print(f"  {m}: physics precision {p['a'][m]:.3f} (a) -> {p['b'][m]:.3f} (b)")
    s = out["simulated_trial_median_s"]
    if s["a"] and s["b"]:
        print(f"  a simulated trial's median wall time: {s['a']:.2f} s (a), {s['b']:.2f} s (b): "
              f"{s['a'] / s['b']:.2f}x")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
