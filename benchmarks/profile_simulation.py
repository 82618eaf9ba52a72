"""Profile: where the simulation's wall time goes, split by what the simulator is doing.

``round`` (default): one dense-clutter round (``--objects`` objects, ``--detector``, seed
``--seed``, no recording) runs in a child process, in three timed phases: the box dump
(``make_clutter``), building the round's diagram, and simulating the round (``run_round``'s
loop of ``Simulator.AdvanceTo``, which is where the planner, IK, the detector and the referee
run too, as systems of the diagram). ``trial``: ``--trials`` physics grasp trials of
``benchmarks/bench_physics.py`` (the full protocol), the simulation phase being the trials.

With ``--profiler perf`` (the default where Linux's ``perf`` can record this process) the child
runs under ``perf record -g`` and each sample of the round's simulation is put in one bucket by
its native call chain (C++ symbols of libdrake, Python's interpreter frames):

  renderer          VTK drawing the wrist camera's depth images
  our systems       Python code of our LeafSystems (and whatever they call: IK, detection, timing)
  hydroelastic      contact surfaces between a compliant and a rigid geometry
  point contact     the broad phase and point-pair penetrations (FCL)
  pose updates      SceneGraph moving the geometries to the new poses
  SAP solve         SAP's Newton iterations
  SAP set-up        the contact problem: Jacobians, constraints, the discrete update's other work
  multibody         MultibodyPlant's dynamics (mass matrix, bias terms, kinematics)
  framework         the rest of the simulator's work (diagram dispatch, caches, allocation)
  allocation        malloc and free whose callers the chain lost (glibc keeps no frame pointers)
  BLAS threads      OpenBLAS's worker threads (numpy's and scipy's; they spin while waiting)
  other             samples whose chain shows neither Drake nor Python (libc, the kernel)

With ``--profiler cprofile`` (no perf needed) the child runs under cProfile instead: the
simulation's time is split into the Python callbacks of our systems, by function, and the rest
(Drake's C++); cProfile slows Python code down, so its shares of Python are upper bounds.

Choices under test are yaml overrides (``--set``): of the scenario for a round (``--set
"{plant_config: {time_step: 0.005}}"``), of ``systems.physics_trial.TrialConfig`` for trials
(``--set "{time_step: 0.004}"``). Usage:
  python benchmarks/profile_simulation.py [round|trial] [--seed 0] [--objects 10] [--trials 8]
      [--detector oracle] [--profiler perf|cprofile] [--set YAML] [--json out/profile_round.json]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

BUCKETS = ("renderer", "our systems", "hydroelastic", "point contact", "pose updates", "SAP solve",
           "SAP set-up", "multibody", "framework", "allocation", "BLAS threads", "other")


def _is_python(sym: str, dso: str) -> bool:
    """Python's interpreter, an extension module (numpy, pydrake's bindings, ...) or JIT code
    (numba's, in a perf-PID.map)."""
    base = os.path.basename(dso)
    return (base.startswith(("python3", "libpython3", "perf-", "libllvm")) or sym.startswith("_PyEval_")
            or ".cpython-" in base or (base.endswith(".so") and "/pydrake/" in dso and base != "libdrake.so"))


def classify(frames: list[tuple[str, str]]) -> str:
    """The bucket of one sample of the simulation phase; ``frames`` leaf first, as (symbol,
    library), up to ``Simulator::AdvanceTo`` where the chain reaches it. Python's interpreter
    keeps no frame pointers, so a chain that starts in Python often stops there: a sample in
    Python without Drake below it counts as ours (our systems' callbacks, and the loop between
    AdvanceTo calls, which only reads the planner's status)."""
    top = next((i for i, (s, _) in enumerate(frames) if "Simulator<double>::AdvanceTo" in s), len(frames))
    inner = frames[:top]
    syms = [s for s, _ in inner]

    def any_of(*keys):
        return any(k in s for s in syms for k in keys)

    if any("vtk" in s.lower() or "vtk" in os.path.basename(d).lower() for s, d in inner) \
            or any_of("RenderEngine", "RgbdSensor"):
        return "renderer"
    if any(_is_python(s, d) for s, d in inner):
        return "our systems"
    if any_of("hydroelastic::", "SurfaceVolumeIntersector", "ComputeContactSurfaceFrom", "Bvh<",
              "VolumeMeshFieldLinear", "ContactSurface<double>::ContactSurface"):
        return "hydroelastic"
    if any_of("ComputeContactSurfacesWithFallback", "ComputePointPair", "fcl::", "penetration_as_point_pair",
              "ComputeSignedDistance"):
        return "point contact"
    if any_of("CalcPoseUpdate", "FinalizePoseUpdate", "GeometryState<double>::"):
        return "pose updates"
    if any_of("SapSolver", "SuperNodal", "SapModel", "SapConstraintBundle"):
        return "SAP solve"
    if any_of("SapDriver", "DiscreteUpdateManager", "CompliantContactManager", "Jacobian"):
        return "SAP set-up"
    if any_of("multibody::"):
        return "multibody"
    if any_of("drake::") or top < len(frames):
        return "framework"
    leaf = os.path.basename(inner[0][1]) if inner else ""
    if "openblas" in leaf or "blas" in leaf:
        return "BLAS threads"
    if leaf.startswith("libc.so") and any(k in inner[0][0] for k in ("malloc", "free", "calloc", "chunk")):
        return "allocation"
    return "other"


def parse_perf_script(text: str):
    """Yields (time_s, frames) per sample of ``perf script -F time,ip,sym,dso`` output."""
    t, frames = None, []
    for line in text.splitlines():
        if not line.strip():
            if t is not None:
                yield t, frames
            t, frames = None, []
        elif line[0] in " \t" and t is not None:
            parts = line.strip().split(None, 1)
            rest = parts[1] if len(parts) > 1 else ""
            dso = ""
            if rest.endswith(")") and " (" in rest:
                rest, dso = rest.rsplit(" (", 1)
                dso = dso[:-1]
            frames.append((rest, dso))
        else:
            try:
                t = float(line.strip().rstrip(":").split()[-1].rstrip(":"))
            except ValueError:
                t = None
            frames = []
    if t is not None:
        yield t, frames


def _now() -> float:
    return time.clock_gettime(time.CLOCK_MONOTONIC)  # perf's clock (perf record -k CLOCK_MONOTONIC)


def _start_cprofile(args):
    if args.profiler != "cprofile":
        return None
    import cProfile

    prof = cProfile.Profile()
    prof.enable()
    return prof


def child(args) -> None:
    """Runs the target in its phases and writes their CLOCK_MONOTONIC bounds and its figures
    to ``args.child``."""
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)
    return child_trials(args) if args.target == "trial" else child_round(args)


def child_trials(args) -> None:
    import yaml

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_physics import make_tasks, trial_task

    config = {"shake_cycles_z": 4, "shake_cycles_rot": 4, **(yaml.safe_load(args.set) or {})}
    tasks = make_tasks(args.trials, args.objects, config)
    trial_task(*tasks[0][1])  # warm-up, outside the measured phase
    t0 = _now()
    prof = _start_cprofile(args)
    results = [trial_task(*a) for _, a in tasks]
    t1 = _now()
    if prof is not None:
        prof.disable()
        prof.dump_stats(args.child + ".prof")
    walls = [r["wall_s"] for r in results if r["outcome"] != "starts_in_collision"]
    sim = sum(r["sim_time"] for r in results)
    out = {"phases": {"simulation": [t0, t1]},
           "summary": f"{len(results)} trials ({len(walls)} simulated, the rest start in collision), "
                      f"{sim:.1f} s simulated in {t1 - t0:.1f} s; a simulated trial's median "
                      f"{sorted(walls)[len(walls) // 2] if walls else float('nan'):.2f} s",
           "outcomes": [r["outcome"] for r in results], "config": config}
    Path(args.child).write_text(json.dumps(out))


def child_round(args) -> None:
    import numpy as np

    from stack.objects import make_object_set
    from stack.objects.sets import LOOP_STREAM
    from systems.clutter_scene import dump_outcome, make_clutter
    from systems.pick_loop import run_round
    from systems.scenario import load_scenario
    from systems.scene import table_top

    scenario = load_scenario(scenario_text=args.set)
    scenario.detector.name = args.detector
    scenario.objects.count = args.objects
    objects = make_object_set(scenario.objects.object_set, scenario.objects.count, args.seed,
                              stream=LOOP_STREAM)
    t0 = _now()
    X_WO = make_clutter(scenario, objects, np.random.default_rng(args.seed))
    top = table_top(scenario)   # as run_round's dump: an object left in the lifted box is not placed
    kept = [i for i, w in enumerate(dump_outcome(X_WO, top)) if w != "box"]
    objects, X_WO = [objects[i] for i in kept], [X_WO[i] for i in kept]
    t1 = _now()
    prof = _start_cprofile(args)  # the round only
    r = run_round(scenario, 0, args.seed, objects=objects, X_WO=X_WO)
    t2 = _now()
    if prof is not None:
        prof.disable()
        prof.dump_stats(args.child + ".prof")
    sim_wall = r["sim_wall_s"]
    out = {"phases": {"clutter dump": [t0, t1], "building the round": [t1, t2 - sim_wall],
                      "simulation": [t2 - sim_wall, t2]},
           "summary": f"{r['objects']} objects, {len(r['attempts'])} attempts, {r['successes']} successes, "
                      f"{r['removed']} removed ({r['end_reason']}); {r['sim_time_s']:.1f} s simulated in "
                      f"{sim_wall:.1f} s (real-time factor {r['real_time_factor']:.2f})",
           "outcomes": [(a["object"], a["success"], a.get("failure_reason")) for a in r["attempts"]]}
    Path(args.child).write_text(json.dumps(out))


def perf_split(perf_data: Path, phases: dict) -> dict:
    text = subprocess.run(["perf", "script", "-i", str(perf_data), "-F", "time,ip,sym,dso"],
                          capture_output=True, text=True, check=True).stdout
    lo, hi = phases["simulation"]
    counts = Counter()
    for t, frames in parse_perf_script(text):
        if lo <= t <= hi:
            counts[classify(frames)] += 1
    return dict(counts)


def cprofile_split(prof_path: str) -> dict:
    """Python callbacks under AdvanceTo, by function (cumulative time of the outermost ones)."""
    import pstats

    st = pstats.Stats(prof_path)
    advance = [k for k in st.stats if k[0] == "~" and "AdvanceTo" in k[2]]  # the builtin method
    total = sum(st.stats[k][3] for k in advance)
    callbacks = Counter()
    for key, (_, _, _, _, callers) in st.stats.items():
        if any(c in advance for c in callers):
            callbacks[f"{Path(key[0]).parent.name}/{Path(key[0]).name}:{key[2]}"] += sum(
                callers[c][3] for c in callers if c in advance)
    return {"advance_to_s": total, "python_callbacks_s": dict(callbacks.most_common(25))}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("target", nargs="?", choices=("round", "trial"), default="round")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", type=int, default=None,
                        help="objects of the round (default 10) or BBBCM objects of the trials (default 4)")
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--detector", default="oracle")
    parser.add_argument("--profiler", choices=("perf", "cprofile"), default=None,
                        help="default: perf where it can record, else cprofile")
    parser.add_argument("--set", default="{}", help="yaml overrides (module docstring)")
    parser.add_argument("--frequency", type=int, default=400, help="perf's samples per second")
    parser.add_argument("--json", default=None, help="default out/profile_TARGET.json")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.objects is None:
        args.objects = 10 if args.target == "round" else 4
    if args.child:
        return child(args)
    json_path = args.json or f"out/profile_{args.target}.json"

    with tempfile.TemporaryDirectory(prefix="profile_simulation_") as d:
        profiler = args.profiler
        perf_data = Path(d) / "perf.data"
        if profiler in (None, "perf"):
            probe = ["perf", "record", "-q", "-o", str(perf_data), "--", "true"]
            ok = bool(shutil.which("perf")) and subprocess.run(probe, capture_output=True).returncode == 0
            if not ok and profiler == "perf":
                sys.exit("profile_simulation: `perf record` does not work here (not installed, or "
                         "/proc/sys/kernel/perf_event_paranoid forbids it); use --profiler cprofile")
            profiler = "perf" if ok else "cprofile"
        figures = str(Path(d) / "child.json")
        cmd = [sys.executable, __file__, args.target, "--child", figures, "--seed", str(args.seed),
               "--objects", str(args.objects), "--trials", str(args.trials), "--detector", args.detector,
               "--set", args.set, "--profiler", profiler]
        if profiler == "perf":
            cmd = ["perf", "record", "-q", "-g", "-k", "CLOCK_MONOTONIC", "-F", str(args.frequency),
                   "-o", str(perf_data), "--"] + cmd
        what = (f"one round (seed {args.seed}, {args.objects} objects, {args.detector})"
                if args.target == "round" else f"{args.trials} physics trials ({args.objects} BBBCM objects)")
        print(f"profiling {what} with {profiler}, overrides {args.set} ...", flush=True)
        subprocess.run(cmd, check=True)
        res = json.loads(Path(figures).read_text())
        walls = {k: v[1] - v[0] for k, v in res["phases"].items()}
        out = {"target": args.target, "profiler": profiler, "seed": args.seed, "overrides": args.set, **res,
               "phase_wall_s": walls}
        print(res["summary"])
        for k, v in walls.items():
            print(f"  {k:<20} {v:7.1f} s")
        sim = walls["simulation"]
        if profiler == "perf":
            counts = perf_split(perf_data, res["phases"])
            n = sum(counts.values()) or 1
            out["simulation_split"] = {b: {"share": counts.get(b, 0) / n,
                                           "wall_s": sim * counts.get(b, 0) / n} for b in BUCKETS}
            out["samples"] = counts
            print(f"the simulation's {sim:.1f} s, by what it was doing ({n} samples):")
            for b in BUCKETS:
                s = out["simulation_split"][b]
                print(f"  {b:<15} {100 * s['share']:5.1f} %  {s['wall_s']:7.1f} s")
        else:
            split = cprofile_split(figures + ".prof")
            out["cprofile"] = split
            py = sum(split["python_callbacks_s"].values())
            print(f"the simulation under cProfile: AdvanceTo {split['advance_to_s']:.1f} s, of which our "
                  f"systems' Python callbacks {py:.1f} s and Drake's C++ {split['advance_to_s'] - py:.1f} s; "
                  f"the callbacks:")
            for k, v in split["python_callbacks_s"].items():
                print(f"  {v:7.2f} s  {k}")
    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    Path(json_path).write_text(json.dumps(out, indent=1))
    print(f"written: {json_path}")


if __name__ == "__main__":
    main()
