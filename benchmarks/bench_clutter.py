"""Benchmark: the simulation's real-time factor and the wall time of one clutter round.

Measured side by side in one run (this machine is shared and noisy, so compare the ratios):
  1. the station alone (arm holding still, no objects) for ``--hold`` simulated seconds;
  2. one dense-clutter round (``--objects`` objects, oracle grasps, no recording), with its
     breakdown: making the clutter, simulating the round, and per attempt the planning time
     (detection + selection + IK + timing).

Usage:
  python benchmarks/bench_clutter.py [--seed 0] [--objects 10] [--json out/bench_clutter.json]
"""
from __future__ import annotations

import argparse
import json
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


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--hold", type=float, default=5.0, help="simulated seconds of the hold run")
    parser.add_argument("--detector", default="oracle",
                        help="the round's detector (default oracle: the motion stack alone, as documented)")
    parser.add_argument("--json", default="out/bench_clutter.json")
    args = parser.parse_args()

    from systems.pick_loop import run_round
    from systems.scenario import load_scenario

    scenario = load_scenario()
    scenario.detector.name = args.detector
    scenario.objects.count = args.objects
    hold = bench_station_hold(scenario, args.hold)
    t0 = time.perf_counter()
    r = run_round(scenario, 0, args.seed)
    round_wall = time.perf_counter() - t0
    plan_s = [a["plan_s"] for a in r["attempts"]]
    detect_s = [a["detect_s"] for a in r["attempts"]]
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores",
        "station_hold": hold,
        "round": {
            "objects": r["objects"], "attempts": len(r["attempts"]), "successes": r["successes"],
            "removed": r["removed"], "end_reason": r["end_reason"],
            "sim_time_s": r["sim_time_s"], "wall_s": round_wall,
            "clutter_wall_s": r["clutter_wall_s"], "sim_wall_s": r["sim_wall_s"],
            "real_time_factor": r["real_time_factor"],
            "planning_s_median": float(np.median(plan_s)) if plan_s else None,
            "planning_s_max": float(np.max(plan_s)) if plan_s else None,
            "detect_s_median": float(np.median(detect_s)) if detect_s else None,
        },
    }
    out["round"]["rtf_ratio_round_to_hold"] = out["round"]["real_time_factor"] / hold["real_time_factor"]
    print(f"station alone (arm holding, no objects): real-time factor {hold['real_time_factor']:.2f}")
    rr = out["round"]
    print(f"clutter round, {rr['objects']} objects, seed {args.seed}: {rr['attempts']} attempts, "
          f"{rr['successes']} successes, {rr['removed']} removed ({rr['end_reason']})")
    print(f"  wall {rr['wall_s']:.1f} s = clutter {rr['clutter_wall_s']:.1f} s + simulation "
          f"{rr['sim_wall_s']:.1f} s for {rr['sim_time_s']:.1f} s simulated "
          f"(real-time factor {rr['real_time_factor']:.2f}, "
          f"{rr['rtf_ratio_round_to_hold']:.2f} x the station alone)")
    if plan_s:
        print(f"  planning per attempt (detect + select + IK + timing): median "
              f"{1e3 * rr['planning_s_median']:.0f} ms, worst {1e3 * rr['planning_s_max']:.0f} ms")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
