"""Benchmark: the simulation's real-time factor and the wall time of one clutter round, for
one or more scenario variants side by side.

Measured in one run (this machine is shared and noisy, so compare the ratios), for each variant
(``--variant NAME=YAML``: yaml overrides of the scenario; default one variant, the scenario as
it is), alternating variant by variant ``--repeats`` times:
  1. the station alone (arm holding still, no objects) for ``--hold`` simulated seconds;
  2. one dense-clutter round (``--objects`` objects, oracle grasps, no recording), with its
     breakdown: making the clutter, simulating the round, and per attempt the planning time
     (detection + selection + IK + timing).
With several variants it prints each one's wall time and real-time factor as a ratio to the
first, and whether its attempts (object, success, failure reason) match the first's.

Usage:
  python benchmarks/bench_clutter.py [--seed 0] [--objects 10] [--repeats 1]
      [--variant "today={plant_config: {time_step: 0.004}}" --variant "coarse={...}"]
      [--json out/bench_clutter.json]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def bench_station_hold(scenario, seconds: float) -> dict:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from systems.station import MakeStation

    q = np.asarray(scenario.arm.q_home, float)
    station = MakeStation(scenario, q_ur5=q)
    builder = DiagramBuilder()
    s = builder.AddSystem(station.diagram)
    src = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(6)])))
    builder.Connect(src.get_output_port(), s.GetInputPort("ur5.desired_state"))
    w = builder.AddSystem(ConstantVectorSource([0.085]))
    builder.Connect(w.get_output_port(), s.GetInputPort("gripper.command"))
    sim = Simulator(builder.Build())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(seconds)
    wall = time.perf_counter() - t0
    return {"sim_s": seconds, "wall_s": wall, "real_time_factor": seconds / wall}


def bench_round(scenario, seed: int) -> dict:
    from systems.pick_loop import run_round

    t0 = time.perf_counter()
    r = run_round(scenario, 0, seed)
    round_wall = time.perf_counter() - t0
    plan_s = [a["plan_s"] for a in r["attempts"]]
    detect_s = [a["detect_s"] for a in r["attempts"]]
    return {
        "objects": r["objects"], "attempts": len(r["attempts"]), "successes": r["successes"],
        "removed": r["removed"], "end_reason": r["end_reason"],
        "sim_time_s": r["sim_time_s"], "wall_s": round_wall,
        "clutter_wall_s": r["clutter_wall_s"], "sim_wall_s": r["sim_wall_s"],
        "real_time_factor": r["real_time_factor"],
        "planning_s_median": float(np.median(plan_s)) if plan_s else None,
        "planning_s_max": float(np.max(plan_s)) if plan_s else None,
        "detect_s_median": float(np.median(detect_s)) if detect_s else None,
        "outcomes": [[a.get("object"), bool(a.get("success")), a.get("failure_reason") or ""]
                     for a in r["attempts"]],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--hold", type=float, default=5.0, help="simulated seconds of the hold run")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--variant", action="append", default=[],
                        help="NAME=YAML scenario overrides (repeatable; the first is the reference)")
    parser.add_argument("--detector", default="oracle",
                        help="the round's detector (default oracle: the motion stack alone, as documented)")
    parser.add_argument("--json", default="out/bench_clutter.json")
    args = parser.parse_args(argv)
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)
    from systems.scenario import load_scenario

    variants = []
    for v in args.variant or ["scenario={}"]:
        name, _, text = v.partition("=")
        if not text:
            parser.error(f"--variant {v!r}: give NAME=YAML, e.g. fast={{plant_config: {{time_step: 0.008}}}}")
        scenario = load_scenario(scenario_text=text)
        scenario.detector.name = args.detector
        scenario.objects.count = args.objects
        variants.append((name, text, scenario))

    runs = {name: [] for name, _, _ in variants}
    for rep in range(args.repeats):
        for name, _, scenario in variants:
            hold = bench_station_hold(scenario, args.hold)
            rr = bench_round(scenario, args.seed)
            rr["station_hold"] = hold
            if rr["real_time_factor"] is None:  # the clutter could not be made: nothing was simulated
                parser.exit(1, f"[{name}] the round was not simulated: {rr['end_reason']}\n")
            rr["rtf_ratio_round_to_hold"] = rr["real_time_factor"] / hold["real_time_factor"]
            runs[name].append(rr)
            print(f"[{name}, run {rep + 1}] station alone: real-time factor {hold['real_time_factor']:.2f}; "
                  f"round, {rr['objects']} objects, seed {args.seed}: {rr['attempts']} attempts, "
                  f"{rr['successes']} successes, {rr['removed']} removed ({rr['end_reason']})", flush=True)
            print(f"  wall {rr['wall_s']:.1f} s = clutter {rr['clutter_wall_s']:.1f} s + simulation "
                  f"{rr['sim_wall_s']:.1f} s for {rr['sim_time_s']:.1f} s simulated "
                  f"(real-time factor {rr['real_time_factor']:.2f}, "
                  f"{rr['rtf_ratio_round_to_hold']:.2f} x the station alone)", flush=True)
            if rr["planning_s_median"] is not None:
                print(f"  planning per attempt (detect + select + IK + timing): median "
                      f"{1e3 * rr['planning_s_median']:.0f} ms, worst {1e3 * rr['planning_s_max']:.0f} ms",
                      flush=True)

    out = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "seed": args.seed, "objects": args.objects, "repeats": args.repeats,
           "variants": {name: {"overrides": text, "runs": runs[name]} for name, text, _ in variants}}
    if len(variants) > 1:
        ref_name = variants[0][0]
        ref = runs[ref_name]
        med = lambda rs, k: float(np.median([r[k] for r in rs]))  # noqa: E731
        print(f"\nside by side (medians of {args.repeats} run(s); ratios to {ref_name}):")
        print(f"  {'variant':<16} {'round wall s':>12} {'sim wall s':>10} {'sim s':>7} {'RTF':>6} "
              f"{'speed-up':>8}  attempts  same outcomes as {ref_name}")
        for name, _, _ in variants:
            rs = runs[name]
            speed = med(ref, "wall_s") / med(rs, "wall_s")
            same = all(r["outcomes"] == ref[0]["outcomes"] for r in rs)
            out["variants"][name]["speed_up_round_wall"] = speed
            out["variants"][name]["same_outcomes"] = same
            print(f"  {name:<16} {med(rs, 'wall_s'):12.1f} {med(rs, 'sim_wall_s'):10.1f} "
                  f"{med(rs, 'sim_time_s'):7.1f} {med(rs, 'real_time_factor'):6.2f} {speed:8.2f}  "
                  f"{rs[0]['attempts']:>8}  {'yes' if same else 'no'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
