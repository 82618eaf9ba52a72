"""Benchmark: planning time per grasp attempt in the clutter loop, detector by detector.

For each seed, a dense-clutter scene is made (``make_clutter``, the run's own objects) and the
round's diagram built (``systems.pick_loop.build_round``); the arm is put at the viewpoint and,
``--repeats`` times on a fresh context, the wrist camera's cloud is rendered (timed apart: it
is sensing, not planning), then the grasp selector's output is evaluated (the detector, then
the selection hierarchy with IK for every grasp of a group) and the chosen plan's three
trajectories made (joint move to the pre-grasp, straight-line approach and lift, toppra-timed),
exactly as the task planner does. Planning = detection + selection + trajectories.

Reported per detector, over all seeds and repeats: median and worst planning time, and the
median of each part; all detectors run in the same process on the same scenes, so their ratios
are comparable on this shared machine.

Usage: python benchmarks/bench_planning.py [--seeds 5] [--repeats 3] [--detectors qd gpd]
           [--json out/bench_planning.json]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np


def bench(detectors, seeds, repeats):
    from stack.detection.factory import make_detector
    from stack.geometry.hand import default_hand
    from stack.objects import make_object_set
    from stack.objects.sets import LOOP_STREAM
    from systems.clutter_scene import dump_outcome, make_clutter
    from systems.pick_loop import build_round
    from systems.scenario import load_scenario
    from systems.scene import table_top

    logging.getLogger("drake").setLevel(logging.WARNING)
    rows = {d: [] for d in detectors}
    for seed in seeds:
        scenario = load_scenario()
        objects = make_object_set(scenario.objects.object_set, scenario.objects.count, seed,
                                  stream=LOOP_STREAM)
        X_WO = make_clutter(scenario, objects, np.random.default_rng(seed))
        top = table_top(scenario)      # on the table: not fallen off, not left in the dump's box
        where = dump_outcome(X_WO, top)
        keep = [i for i, w in enumerate(where) if w == "table"]
        objects, X_WO = [objects[i] for i in keep], [X_WO[i] for i in keep]
        for name in detectors:
            scenario.detector.name = name
            detector = make_detector(scenario.detector, default_hand(), seed=seed)
            diagram, station, loop = build_round(scenario, objects, X_WO, detector)
            st = diagram.GetSubsystemByName("station")
            for rep in range(repeats + 1):  # the first is a warm-up (numba, torch), not counted
                context = diagram.CreateDefaultContext()
                plant_context = station.plant.GetMyContextFromRoot(context)
                station.plant.SetPositions(plant_context, station.ur5, loop.ik.q_view)
                st_context = st.GetMyContextFromRoot(context)
                t0 = time.perf_counter()
                st.GetOutputPort("camera.point_cloud_W").Eval(st_context)
                render_s = time.perf_counter() - t0
                t0 = time.perf_counter()
                selection = loop.selector.GetOutputPort("selection").Eval(
                    loop.selector.GetMyContextFromRoot(context))
                t1 = time.perf_counter()
                # IK and timing of the first executable plan (the selection is cached: not run again)
                pick = loop.timer.GetOutputPort("pick_trajectories").Eval(
                    loop.timer.GetMyContextFromRoot(context))
                reason = pick.choice.reason
                traj_s = time.perf_counter() - t1
                if rep == 0:
                    continue
                d = selection.detection
                rows[name].append({
                    "seed": seed, "render_s": render_s, "detect_s": d.detect_s,
                    "select_s": selection.select_s, "trajectories_s": traj_s,
                    "planning_s": (t1 - t0) + traj_s, "candidates": len(d.grasps_W),
                    "group": selection.plans[0].group if selection.plans and not reason else None,
                    "reason": reason})
            print(f"seed {seed} {name}: " + ", ".join(
                f"{r['planning_s']:.2f} s" for r in rows[name][-repeats:]), file=sys.stderr)
    return rows


def summary(rows):
    out = {}
    for name, rs in rows.items():
        p = np.array([r["planning_s"] for r in rs])
        out[name] = {
            "samples": len(rs), "planning_median_s": float(np.median(p)), "planning_max_s": float(p.max()),
            **{f"{k}_median_s": float(np.median([r[k] for r in rs]))
               for k in ("render_s", "detect_s", "select_s", "trajectories_s")},
            "no_plan": sum(bool(r["reason"]) for r in rs)}
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--detectors", nargs="+", default=["qd", "gpd"])
    parser.add_argument("--json", default="out/bench_planning.json")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rows = bench(args.detectors, list(range(args.seeds)), args.repeats)
    s = summary(rows)
    print(f"planning per attempt (detection + selection + IK + trajectories), {args.seeds} clutter scenes "
          f"x {args.repeats} repeats, threads: torch {__import__('torch').get_num_threads()}")
    print(f"{'detector':>8} {'median s':>9} {'worst s':>8} {'detect':>7} {'select':>7} {'traj':>6} "
          f"{'render':>7} {'no plan':>7}")
    for name, v in s.items():
        print(f"{name:>8} {v['planning_median_s']:>9.3f} {v['planning_max_s']:>8.3f} "
              f"{v['detect_s_median_s']:>7.3f} {v['select_s_median_s']:>7.3f} "
              f"{v['trajectories_s_median_s']:>6.3f} {v['render_s_median_s']:>7.3f} "
              f"{v['no_plan']:>7}")
    if len(s) > 1:
        names = list(s)
        base = s[names[0]]["planning_median_s"]
        print("median ratio to " + names[0] + ": " + ", ".join(
            f"{n} {s[n]['planning_median_s'] / base:.2f}x" for n in names[1:]))
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB, "
          f"wall {time.perf_counter() - t0:.0f} s")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"summary": s, "rows": rows, "cpus": os.cpu_count()}, indent=1))


if __name__ == "__main__":
    main()
