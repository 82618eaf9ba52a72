"""Why did a physics trial fail? What the hand held when gravity came on, grasp by grasp.

    ./venv-run python tools/probe_trial.py docs/physics/val_center/qd_center_standoff1.json \\
        [--category bowl] [--key qd/o0/v0/g3/e92586fa5c] [--method qd] [--close-time 0.6] [--trials]

For each labelled grasp of a ``physics_eval`` run (its ``RESULTS.detections.npz`` and trial store,
beside the results JSON; ``--category``, ``--key`` and ``--method`` choose which) it rebuilds the
run's object and simulates the unperturbed pose's close only (``systems.physics_trial.closed_grip``,
with the run's trial settings, ``--close-time`` to try another): the fingers' opening when the
object's weight comes on, and each contact between the hand and the object (hand geometry, the
object's convex piece, area in mm^2, force in N). Beside it, the stored label and outcomes, and the
antipodal label. ``--trials`` runs the pose's full trial again with those settings (its outcome).
A run whose configuration does not record the close time is taken to have closed for 0.6 s (the
protocol before 2026-12-24); one without a time step, to have TrialConfig's.
A hand that touches nothing when gravity comes on drops whatever it was meant to hold.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stack.objects.sets import DATA_STREAM, LOOP_STREAM, make_object_set
from systems.physics_trial import TrialConfig, closed_grip, run_trial


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", help="a physics_eval results JSON (its .detections.npz, .trials.jsonl "
                                        "and .config.json lie beside it)")
    parser.add_argument("--category", default=None)
    parser.add_argument("--key", default=None, help="one grasp's key (as in the trial store)")
    parser.add_argument("--method", default=None, help="qd, gpd, ...")
    parser.add_argument("--close-time", type=float, default=None,
                        help="seconds of closing before gravity comes on (default: the run's)")
    parser.add_argument("--trials", action="store_true", help="run the unperturbed pose's trial again")
    args = parser.parse_args(argv)

    base = Path(args.results)
    stem = base.with_suffix("")
    files = {k: Path(f"{stem}.{k}") for k in ("detections.npz", "trials.jsonl", "config.json")}
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        print(f"probe_trial: {', '.join(missing)} not found; give the results JSON of a physics_eval run",
              file=sys.stderr)
        return 2
    config = json.loads(files["config.json"].read_text())
    det = np.load(files["detections.npz"])
    store = {}
    for line in files["trials.jsonl"].read_text().splitlines():
        r = json.loads(line)
        if r.get("ok"):
            store[r["key"]] = r["result"]
    trial = {**config.get("trial", {}), "shake_cycles_z": config["shake_cycles"],
             "shake_cycles_rot": config["shake_cycles"]}
    if "close_time" not in config.get("trial", {}):
        # the command records it since 2026-12-24; a run without it closed for 0.6 s (or, made
        # through the library with an empty trial block since then, for TrialConfig's 1.6 s)
        trial["close_time"] = 0.6
    if args.close_time is not None:
        trial["close_time"] = args.close_time
    cfg = TrialConfig(**trial)
    stream = DATA_STREAM if config.get("instances", "test") == "train" else LOOP_STREAM
    objects = make_object_set(config["object_set"], config["objects"], config["seed"], stream=stream)

    chosen = [i for i in range(len(det["key"]))
              if (args.category is None or det["category"][i] == args.category)
              and (args.key is None or det["key"][i] == args.key)
              and (args.method is None or det["method"][i] == args.method)]
    if not chosen:
        print("probe_trial: no labelled grasp matches", file=sys.stderr)
        return 2
    print(f"{len(chosen)} grasps; close {cfg.close_time:g} s, then gravity")
    for i in chosen:
        key = str(det["key"][i])
        obj = objects[int(det["object"][i])]
        stored = store.get(key, {})
        grip = closed_grip(obj, det["pose_OG"][i], config=cfg)
        line = (f"{key}  {det['category'][i]}  score {det['score'][i]:.2f}  antipodal "
                f"{bool(det['antipodal'][i])}  stored: {stored.get('label')} "
                f"({stored.get('successes')}/{len(stored.get('outcomes', []))})  opening "
                f"{grip.opening * 1e3:.1f} mm")
        if grip.in_collision:
            line += f"  starts inside the object ({grip.in_collision})"
        if grip.message:
            line += f"  the close's simulation failed: {grip.message}"
        if args.trials:
            line += f"  trial again: {run_trial(obj, det['pose_OG'][i], config=cfg).outcome}"
        print(line)
        for hand_part, piece, area, force in grip.contacts:
            print(f"    {hand_part:>24} / {piece:<16} {area * 1e6:7.0f} mm^2 {force:7.1f} N")
        if not any(c[3] > 1.0 for c in grip.contacts) and not grip.in_collision and not grip.message:
            print("    holds nothing when gravity comes on (no contact above 1 N)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
