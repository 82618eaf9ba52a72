"""Dense clutter clearing: the paper's robot experiment, in simulation.

Each round: ``objects.count`` objects from the object set are dropped into a box, the box is
turned over on the table and lifted away, and the UR5 clears the table, one observation from
the wrist camera per attempt (see systems/task_planner.py for the cycle, how outcomes are judged and
the stopping rule: the table is clear, no grasp is found or none is reachable, 3 failed
attempts in a row, or 2 x objects attempts).

Prints the results table (attempts, successes, grasp success rate, object removal rate) and
writes a results JSON and an ``.rrd`` recording (open it with ``rerun FILE`` or read it back
with ``python -m stack.replay FILE``).

Example:
  python -m stack.run_clutter --rounds 5 --seed 0 --rrd out/clutter.rrd --results out/clutter.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def build_round(scenario, objects, X_WO, detector, *, recorder=None, round_index=0,
                time_offset: float = 0.0):
    """The round's diagram: station + detector + selector + planner (+ rerun logger).

    Returns (diagram, station, planner).
    """
    from pydrake.systems.framework import DiagramBuilder

    from systems.grasp_detector import GraspDetectorSystem
    from systems.grasp_selector import GraspSelector
    from systems.task_planner import TaskPlanner
    from systems.arm_collision import ArmCollisionChecker
    from systems.rerun_logger import RerunLogger
    from systems.station import MakeStation

    station = MakeStation(scenario, objects, X_WO)
    checker = ArmCollisionChecker(scenario)
    builder = DiagramBuilder()
    st = builder.AddNamedSystem("station", station.diagram)
    det = builder.AddNamedSystem("detector", GraspDetectorSystem(
        detector, object_meshes=[o.mesh for o in objects],
        object_body_indices=[int(b.index()) for b in station.object_bodies],
        object_names=[o.name for o in objects], table_center_xy=station.table.center_xy,
        table_size_xy=station.table.size_xy))
    hierarchy = (scenario.selection if scenario.planner.grasp_hierarchy and scenario.detector.name != "oracle"
                 else None)
    sel = builder.AddNamedSystem("grasp_selector", GraspSelector(
        station.hand, pregrasp_distance=scenario.planner.pregrasp_distance,
        config_ok=checker.config_ok, hierarchy=hierarchy, weights=scenario.selection.ranking))
    planner = builder.AddNamedSystem("planner", TaskPlanner(station, scenario, checker=checker,
                                                             round_index=round_index))
    builder.Connect(st.GetOutputPort("camera.point_cloud_W"), det.GetInputPort("point_cloud_W"))
    builder.Connect(st.GetOutputPort("camera.X_WC"), det.GetInputPort("X_WC"))
    builder.Connect(st.GetOutputPort("camera.depth_image"), det.GetInputPort("depth_image"))
    builder.Connect(st.GetOutputPort("body_poses"), det.GetInputPort("body_poses"))
    builder.Connect(det.GetOutputPort("detection"), sel.GetInputPort("detection"))
    builder.Connect(st.GetOutputPort("ur5.state"), sel.GetInputPort("ur5.state"))
    builder.Connect(st.GetOutputPort("ur5.state"), planner.GetInputPort("ur5.state"))
    builder.Connect(st.GetOutputPort("gripper.width"), planner.GetInputPort("gripper.width"))
    builder.Connect(st.GetOutputPort("body_poses"), planner.GetInputPort("body_poses"))
    builder.Connect(sel.GetOutputPort("selection"), planner.GetInputPort("selection"))
    builder.Connect(planner.GetOutputPort("ur5.desired_state"), st.GetInputPort("ur5.desired_state"))
    builder.Connect(planner.GetOutputPort("gripper.command"), st.GetInputPort("gripper.command"))
    if recorder is not None:
        logger = builder.AddNamedSystem("rerun_logger", RerunLogger(
            recorder, station, planner, period=scenario.log_period or 1e9, time_offset=time_offset,
            round_index=round_index))
        builder.Connect(st.GetOutputPort("body_poses"), logger.GetInputPort("body_poses"))
    diagram = builder.Build()
    return diagram, station, planner


def run_round(scenario, round_index: int, seed: int, *, recorder=None, progress=None,
              time_offset: float = 0.0, objects=None, X_WO=None) -> dict:
    """One clutter round with the scenario's detector; returns its results record.

    ``time_offset`` places the round on the recording's timeline (after earlier rounds).
    ``objects`` and ``X_WO`` (their poses, 4x4 each) replace the box dump with a scene of the
    caller's (the isolated-object protocol places one object)."""
    from pydrake.systems.analysis import Simulator

    from stack.detection.interface import make_detector
    from stack.geometry.hand import default_hand
    from stack.objects import make_object_set
    from stack.objects.sets import LOOP_STREAM
    from systems.clutter_scene import make_clutter
    from systems.grasp_detector import object_on_table
    from systems.scene import table_top
    from systems.task_planner import Mode

    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    # The loop's own instance stream: never the training data's instances (same seed or not).
    if objects is None:
        objects = make_object_set(scenario.objects.object_set, scenario.objects.count, seed, stream=LOOP_STREAM)
        try:
            X_WO = make_clutter(scenario, objects, rng)
        except Exception as e:  # a failed dump is a round with nothing placed, and says why
            return _empty_round(round_index, seed, objects, f"clutter failed: {type(e).__name__}: {e}",
                                time.perf_counter() - t_wall)
    elif X_WO is None or len(X_WO) != len(objects):
        raise ValueError("run_round: pass one pose X_WO per object with objects")
    placed = [object_on_table(X, table_top(scenario).center_xy, table_top(scenario).size_xy) for X in X_WO]
    objects_on_table = [o for o, p in zip(objects, placed) if p]
    X_on_table = [X for X, p in zip(X_WO, placed) if p]
    clutter_s = time.perf_counter() - t_wall

    detector = make_detector(scenario.detector, default_hand(), seed=seed)
    if recorder is not None:
        recorder.set_time(time_offset)
        recorder.log_text(f"round {round_index} (seed {seed}): {len(objects_on_table)} objects on the "
                          f"table, {len(objects) - len(objects_on_table)} fell off while dumping")
    diagram, station, planner = build_round(scenario, objects_on_table, X_on_table, detector,
                                            recorder=recorder, round_index=round_index,
                                            time_offset=time_offset)
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = simulator.get_context()
    planner_context = planner.GetMyContextFromRoot(context)
    t_sim0 = time.perf_counter()
    error = ""
    n_seen = 0
    while True:
        t = context.get_time()
        memory = planner.memory(planner_context)
        if memory.mode == Mode.DONE:
            break
        if t >= scenario.max_sim_time:
            error = f"stopped at the round's time limit of {scenario.max_sim_time} s simulated"
            break
        try:
            simulator.AdvanceTo(t + 0.5)
        except Exception as e:  # a diverging simulation ends the round, counted and reported
            error = f"simulation failed at t = {t:.2f} s: {type(e).__name__}: {e}"
            break
        if progress is not None and len(memory.attempts) != n_seen:
            n_seen = len(memory.attempts)
            progress.set_postfix_str(f"round {round_index}: {n_seen} attempts")
    sim_wall = time.perf_counter() - t_sim0
    memory = planner.memory(planner_context)
    if recorder is not None:
        diagram.ForcedPublish(context)
    attempts = memory.attempts
    plant_context = station.plant.GetMyContextFromRoot(context)
    still_on = [o.name for o, b in zip(station.objects, station.object_bodies)
                if object_on_table(station.plant.EvalBodyPoseInWorld(plant_context, b).GetAsMatrix4(),
                                   station.table.center_xy, station.table.size_xy)]
    removed_by_grasp = sorted({n for a in attempts if a["success"] for n in a.get("removed", [])})
    removed = [o.name for o in station.objects if o.name not in still_on]
    return {
        "round": round_index, "seed": seed,
        "objects": len(objects_on_table),
        "objects_made": len(objects),
        "objects_fell_off_while_dumping": [o.name for o, p in zip(objects, placed) if not p],
        "categories": {o.name: o.category for o in objects_on_table},
        "attempts": attempts,
        "successes": sum(int(a["success"]) for a in attempts),
        "removed": len(removed),
        "removed_by_grasp": len(removed_by_grasp),
        "knocked_off": sorted(set(removed) - set(removed_by_grasp)),
        "left_on_table": still_on,
        "empty_observations": memory.empty_observations,
        "end_reason": error or memory.done_reason,
        "sim_time_s": context.get_time(),
        "wall_s": time.perf_counter() - t_wall,
        "clutter_wall_s": clutter_s,
        "sim_wall_s": sim_wall,
        "real_time_factor": context.get_time() / sim_wall if sim_wall > 0 else None,
    }


def _empty_round(round_index, seed, objects, reason, wall_s) -> dict:
    return {"round": round_index, "seed": seed, "objects": 0, "objects_made": len(objects),
            "objects_fell_off_while_dumping": [], "categories": {}, "attempts": [],
            "successes": 0, "removed": 0, "removed_by_grasp": 0, "knocked_off": [],
            "left_on_table": [], "empty_observations": [], "end_reason": reason, "sim_time_s": 0.0, "wall_s": wall_s,
            "clutter_wall_s": wall_s, "sim_wall_s": 0.0, "real_time_factor": None}


def scenario_sha256(scenario) -> str:
    """A fingerprint of every scenario setting (its typed yaml dump)."""
    import hashlib

    from pydrake.common.yaml import yaml_dump_typed

    return hashlib.sha256(yaml_dump_typed(scenario).encode()).hexdigest()


def end_reason_class(reason: str) -> str:
    """The class of a round's end reason: "cleared", "no_grasp", "unreachable",
    "N_failures_in_a_row", "max_attempts", "motion_error", "detector_error",
    "simulation_failed", "time_limit" or "clutter_failed" (the text after ":" is the detail)."""
    for prefix, name in (("simulation failed", "simulation_failed"), ("stopped at the round's time limit", "time_limit"),
                         ("clutter failed", "clutter_failed")):
        if reason.startswith(prefix):
            return name
    return reason.split(":")[0]


def summarize(rounds: list[dict], wall_s: float, scenario, detector_name: str,
              protocol: str = "dense_clutter") -> dict:
    """The results JSON of a run."""
    attempts = sum(len(r["attempts"]) for r in rounds)
    successes = sum(r["successes"] for r in rounds)
    objects = sum(r["objects"] for r in rounds)
    removed = sum(r["removed"] for r in rounds)
    failures: dict[str, int] = {}
    per_category: dict[str, dict] = {}
    for r in rounds:
        for a in r["attempts"]:
            c = per_category.setdefault(a["category"], {"attempts": 0, "successes": 0})
            c["attempts"] += 1
            c["successes"] += int(a["success"])
            if not a["success"]:
                failures[a["failure_reason"]] = failures.get(a["failure_reason"], 0) + 1
    for c in per_category.values():
        c["grasp_success_rate"] = c["successes"] / c["attempts"] if c["attempts"] else None
    empty: dict[str, int] = {}
    ends: dict[str, int] = {}
    for r in rounds:
        for e in r.get("empty_observations", []):
            empty[e["reason"]] = empty.get(e["reason"], 0) + 1
        end = end_reason_class(r["end_reason"])
        ends[end] = ends.get(end, 0) + 1
    plan_s = [a["plan_s"] for r in rounds for a in r["attempts"] if "plan_s" in a]
    return {
        "protocol": protocol,
        "scenario_sha256": scenario_sha256(scenario),
        "detector": detector_name,
        "object_set": scenario.objects.object_set,
        "attempts": attempts,
        "successes": successes,
        "grasp_success_rate": successes / attempts if attempts else None,
        "objects": objects,
        "removed": removed,
        "removed_by_grasp": sum(r["removed_by_grasp"] for r in rounds),
        "object_removal_rate": removed / objects if objects else None,
        "failures": failures,
        "empty_observations": empty,
        "round_end_reasons": ends,
        "knocked_off": sum(len(r["knocked_off"]) for r in rounds),
        "planning_s": {"median": float(np.median(plan_s)) if plan_s else None,
                       "max": float(np.max(plan_s)) if plan_s else None},
        "per_category": per_category,
        "rounds": rounds,
        "wall_s": wall_s,
    }


def format_table(results: dict) -> str:
    """The paper-style results table, with per-round and per-category rows."""
    def pct(x):
        return "  n/a" if x is None else f"{100 * x:5.1f}"

    title = {"dense_clutter": "Dense clutter", "pile": "Pile (VGN/GIGA protocol)",
             "isolated": "Isolated objects"}.get(
        results["protocol"], results["protocol"])
    lines = [f"{title}, detector {results['detector']}, object set {results['object_set']}",
             f"{'round':>5} {'seed':>4} {'objects':>7} {'attempts':>8} {'successes':>9} "
             f"{'removed':>7}  end"]
    for r in results["rounds"]:
        lines.append(f"{r['round']:>5} {r['seed']:>4} {r['objects']:>7} {len(r['attempts']):>8} "
                     f"{r['successes']:>9} {r['removed']:>7}  {r['end_reason']}"
                     + (f"  ({r['object']}, {r['configuration']})" if "configuration" in r else ""))
    lines.append("")
    lines.append(f"attempts {results['attempts']}, successes {results['successes']}, "
                 f"grasp success rate {pct(results['grasp_success_rate'])} %, "
                 f"object removal rate {pct(results['object_removal_rate'])} % "
                 f"({results['removed']}/{results['objects']}; {results['removed_by_grasp']} by grasps)")
    if results["failures"]:
        lines.append("failed attempts: " + ", ".join(f"{k} {v}" for k, v in sorted(results["failures"].items())))
    if results.get("empty_observations"):
        lines.append("observations without an executable grasp: " + ", ".join(
            f"{k} {v}" for k, v in sorted(results["empty_observations"].items())))
    lines.append("rounds ended: " + ", ".join(f"{k} {v}" for k, v in sorted(results["round_end_reasons"].items()))
                 + f"; objects knocked off the table {results['knocked_off']}")
    if results["planning_s"]["median"] is not None:
        lines.append(f"planning per attempt (detect + select + IK + timing): median "
                     f"{results['planning_s']['median']:.2f} s, worst {results['planning_s']['max']:.2f} s")
    if results["per_category"]:
        lines.append(f"{'category':>10} {'attempts':>8} {'successes':>9} {'GSR %':>6}")
        for name, c in sorted(results["per_category"].items()):
            lines.append(f"{name:>10} {c['attempts']:>8} {c['successes']:>9} {pct(c['grasp_success_rate']):>6}")
    lines.append(f"wall time {results['wall_s']:.0f} s")
    return "\n".join(lines)


def resumed_rounds(results_path, scenario, seeds: list[int], rrd: str | None, protocol: str):
    """The rounds a killed run already finished (from its results JSON), and the recording path
    for the rest (the finished rounds' recording is kept: the rest go to ``NAME.from-K.rrd``).

    Raises ValueError when the JSON is of another run (detector, object set, protocol or seeds)."""
    path = Path(results_path) if results_path else None
    if path is None or not path.is_file():
        return [], rrd
    old = json.loads(path.read_text())
    for key, want in (("detector", scenario.detector.name), ("object_set", scenario.objects.object_set),
                      ("protocol", protocol)):
        if old.get(key) != want:
            raise ValueError(f"--resume: {path} is a run with {key} {old.get(key)!r}, not {want!r}; "
                             "pass another --results or drop --resume")
    if old.get("scenario_sha256") not in (None, scenario_sha256(scenario)):
        raise ValueError(f"--resume: {path} was run with another scenario (other settings or overrides); "
                         "pass another --results or drop --resume")
    done = old.get("rounds", [])
    # rounds run in parallel finish out of order: each kept round must be this run's round
    if any(not 0 <= r["round"] < len(seeds) or r["seed"] != seeds[r["round"]] for r in done):
        raise ValueError(f"--resume: {path} holds rounds {[(r['round'], r['seed']) for r in done]} "
                         f"(round, seed), not rounds of this run's seeds {seeds}")
    if done and rrd:
        p = Path(rrd)
        rrd = str(p.with_name(f"{p.stem}.from-{len(done)}{p.suffix}"))
    return done, rrd


class SharedRecording:
    """One recording that in-process rounds share, each placed after the last on its timeline."""

    def __init__(self, recorder, offset: float = 0.0):
        self.recorder, self.offset = recorder, offset


def round_task(scenario, round_index: int, seed: int, recording=None, placement=None, extra=None) -> dict:
    """One round as a task of :func:`stack.executor.tasks.run_tasks`: :func:`run_round`, with
    ``extra`` merged into its record. ``scenario``: a Scenario, or its typed yaml text (what a
    worker gets). ``recording``: None, a :class:`SharedRecording` (in this process, rounds one
    after another), or the path of this round's own ``.rrd`` (in a worker). ``placement``:
    ``(objects, X_WO)`` for a scene of the caller's, else the box dump."""
    from stack.io.recording import Recorder

    if isinstance(scenario, str):  # a worker gets the scenario as its typed yaml (pydrake configs do not pickle)
        from pydrake.common.yaml import yaml_load_typed

        from systems.scenario import Scenario

        scenario = yaml_load_typed(schema=Scenario, data=scenario)
    objects, X_WO = placement if placement is not None else (None, None)
    if isinstance(recording, SharedRecording):
        try:
            r = run_round(scenario, round_index, seed, recorder=recording.recorder, time_offset=recording.offset,
                          objects=objects, X_WO=X_WO)
        except BaseException:  # the next round must not be drawn over this one's partial recording
            recording.offset += scenario.max_sim_time + 1.0
            raise
        recording.offset += r["sim_time_s"] + 1.0
    elif recording:
        recorder = Recorder(recording)
        try:
            r = run_round(scenario, round_index, seed, recorder=recorder, objects=objects, X_WO=X_WO)
        finally:
            recorder.close()
    else:
        r = run_round(scenario, round_index, seed, objects=objects, X_WO=X_WO)
    r.update(extra or {})
    return r


def round_recording(rrd: str, round_index: int) -> str:
    """The recording of one round run in a worker: ``NAME.round-007.rrd`` beside ``rrd``."""
    p = Path(rrd)
    return str(p.with_name(f"{p.stem}.round-{round_index:03d}{p.suffix}"))


def run_sweep(scenario, jobs, *, kept: list[dict], rrd: str | None, results_path: str | None,
              summarize_fn, workers: int = 1, ray_address: str | None = None, quiet: bool = False,
              desc: str = "rounds") -> dict:
    """Runs rounds as tasks through :func:`stack.executor.tasks.run_tasks` and returns the results.

    ``jobs``: ``(round_index, seed, placement, extra)`` per round (see :func:`round_task`);
    ``kept``: records of rounds already done (a resumed run), not run again. In this process
    (``workers == 1``, no Ray) the rounds share the recording ``rrd``, one after another; on a
    pool or Ray each round writes its own (:func:`round_recording`). The results JSON is
    rewritten after every round (``summarize_fn(rounds in order, wall_s)``), so a killed run
    keeps what it did; a round whose task fails (raises, or its worker dies) is listed in
    ``failed_rounds`` (round index and reason) and is not kept: ``--resume`` runs it again.
    """
    from stack.executor.tasks import choose_backend, run_tasks
    from stack.io.recording import Recorder

    t0 = time.perf_counter()
    backend = choose_backend(workers, ray_address, None)
    in_process = backend == "serial"
    rounds = {f"round {r['round']}": r for r in kept}
    failed: dict[str, str] = {}

    def results() -> dict:
        out = summarize_fn([rounds[k] for k in sorted(rounds, key=lambda k: rounds[k]["round"])],
                           time.perf_counter() - t0)
        out["failed_rounds"] = [{"round": int(k.split()[1]), "reason": v}
                                for k, v in sorted(failed.items(), key=lambda kv: int(kv[0].split()[1]))]
        out["executor"] = {"backend": backend, "workers": workers,
                           "ray_address": ray_address}
        return out

    class Sink:
        def __contains__(self, key):
            return key in rounds

        def add(self, rec):
            if rec["ok"]:
                rounds[rec["key"]] = rec["result"]
                failed.pop(rec["key"], None)
            else:
                failed[rec["key"]] = rec["reason"]
            if results_path:
                write_json(results(), results_path)

    shared = SharedRecording(Recorder(rrd), sum(r["sim_time_s"] + 1.0 for r in kept)) if rrd and in_process else None
    if in_process:
        sent, recording = scenario, (lambda k: shared)
    else:
        from pydrake.common.yaml import yaml_dump_typed

        sent, recording = yaml_dump_typed(scenario), (lambda k: round_recording(rrd, k) if rrd else None)
    try:
        tasks = [(f"round {k}", (sent, k, seed, recording(k), placement, extra)) for k, seed, placement, extra in jobs]
        run_tasks(round_task, tasks, Sink(), workers=workers, ray_address=ray_address, progress=not quiet,
                  desc=desc, unit="round")
    finally:
        if shared is not None:
            shared.recorder.close()
    out = results()
    if results_path:
        write_json(out, results_path)
    return out


def run(scenario, *, rounds: int = 1, seed: int | None = None, rrd: str | None = None,
        results_path: str | None = None, quiet: bool = False, resume: bool = False, workers: int = 1,
        ray_address: str | None = None) -> dict:
    """Runs ``rounds`` rounds with seeds ``seed, seed + 1, ...`` (default: the scenario's), in
    this process or, with ``workers > 1`` or ``ray_address``, in parallel (:func:`run_sweep`).

    The results JSON is rewritten after every round; with ``resume`` the rounds it already
    holds are kept and not run again (see :func:`resumed_rounds`)."""
    seed0 = scenario.random_seed if seed is None else seed
    kept = []
    if resume:
        kept, rrd = resumed_rounds(results_path, scenario, [seed0 + r for r in range(rounds)],
                                   rrd, scenario.protocol)
        if kept and not quiet:
            print(f"resuming after {len(kept)} finished round(s); recording the rest to {rrd}", file=sys.stderr)
    jobs = [(r, seed0 + r, None, None) for r in range(rounds)]
    return run_sweep(scenario, jobs, kept=kept, rrd=rrd, results_path=results_path, workers=workers,
                     ray_address=ray_address, quiet=quiet, desc="clutter rounds",
                     summarize_fn=lambda rs, wall: summarize(rs, wall, scenario, scenario.detector.name,
                                                             scenario.protocol))


def write_json(results: dict, path: str) -> None:
    """Writes atomically (a temporary file renamed), so a reader never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(results, indent=1, default=_json_default))
    tmp.replace(path)


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def check_object_set(name_or_dir: str) -> None:
    """Raises a clear error before any simulation when the object set cannot be used."""
    from stack.objects import load_mesh_dir, object_set_names

    if name_or_dir in object_set_names():
        return
    path = Path(name_or_dir)
    if not path.exists():
        raise FileNotFoundError(f"object set {name_or_dir!r} is neither a named set "
                                f"({', '.join(object_set_names())}) nor an existing directory")
    accepted, rejected = load_mesh_dir(path)
    for p, reason in rejected:
        print(f"warning: skipping mesh {p}: {reason}", file=sys.stderr)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", help="scenario yaml file (default: scenarios/clutter.yaml)")
    parser.add_argument("--scenario-name", help="which scenario of the file (default: 'default')")
    parser.add_argument("--scenario-text", default="{}", help="yaml overrides, e.g. '{planner: {lift_height: 0.25}}'")
    parser.add_argument("--detector", help="grasp detector: qd (the scenario default, shipped weights), qd-rot, qd-gc, gpd or oracle")
    parser.add_argument("--rounds", type=int, default=1, help="number of rounds (seeds seed, seed+1, ...)")
    parser.add_argument("--objects", type=int, help="objects per round (default: the scenario's, 10)")
    parser.add_argument("--object-set", help="a named object set or a directory of meshes")
    parser.add_argument("--seed", type=int, help="seed of the first round (default: the scenario's random_seed)")
    parser.add_argument("--rrd", default="out/clutter.rrd", help="rerun recording to write ('' for none)")
    parser.add_argument("--results", default="out/clutter_results.json", help="results JSON to write ('' for none)")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rounds already in --results (a killed run) and run the rest")
    add_executor_args(parser, "rounds")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)  # Drake's INFO lines are set-up noise

    from systems.scenario import ScenarioError, load_scenario, validate_scenario

    try:
        scenario = load_scenario(filename=args.scenario, scenario_name=args.scenario_name,
                                 scenario_text=args.scenario_text)
        if args.detector:
            scenario.detector.name = args.detector
        if args.objects is not None:
            scenario.objects.count = args.objects
        if args.object_set:
            scenario.objects.object_set = args.object_set
        validate_scenario(scenario)
        if args.rounds < 1 or args.workers < 1:
            raise ScenarioError(f"--rounds and --workers must be >= 1, got {args.rounds} and {args.workers}")
        check_object_set(scenario.objects.object_set)
    except (ScenarioError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        results = run(scenario, rounds=args.rounds, seed=args.seed, rrd=args.rrd or None,
                      results_path=args.results or None, quiet=args.quiet, resume=args.resume,
                      workers=args.workers, ray_address=args.ray_address)
    except ValueError as e:  # a --resume that does not fit
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_table(results))
    print_outputs(args.rrd, args.results, results)
    return report_failed_rounds(results)


def add_executor_args(parser, what: str) -> None:
    """``--workers`` and ``--ray-address``: where the rounds run (:func:`run_sweep`)."""
    parser.add_argument("--workers", type=int, default=1,
                        help=f"{what} in parallel on a process pool (default 1: one after another, here)")
    parser.add_argument("--ray-address", default=None,
                        help=f"run the {what} on this Ray cluster ('auto' or HOST:PORT of a running head)")


def report_failed_rounds(results: dict) -> int:
    """Exit status 0, or 1 with the failed rounds named (a rerun with --resume runs them)."""
    if not results.get("failed_rounds"):
        return 0
    for f in results["failed_rounds"]:
        print(f"error: round {f['round']} failed: {f['reason']}", file=sys.stderr)
    print(f"{len(results['failed_rounds'])} round(s) failed; the others are kept. Run the same command "
          f"with --resume to run them again.", file=sys.stderr)
    return 1


def print_outputs(rrd: str, results: str, run_results: dict | None = None) -> None:
    """The lines that say where a run's recording(s) and results JSON went."""
    if rrd:
        if run_results and run_results.get("executor", {}).get("backend") not in (None, "serial"):
            rrd = round_recording(rrd, 0).replace(".round-000", ".round-NNN")  # one file per round
        print(f"recording: {rrd}  (view: rerun {rrd}; table: python -m stack.replay {rrd})")
    if results:
        print(f"results:   {results}")


if __name__ == "__main__":
    sys.exit(main())
