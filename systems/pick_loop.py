"""The loop's diagram and its rounds: station -> cloud -> detector -> selection -> IK -> timing ->
task planner -> station, judged by a referee and recorded by a logger.

:func:`add_pick_loop` adds the loop's systems to a caller's ``DiagramBuilder`` beside a station
and wires them by port name (``run_clutter`` and users share it; the referee and the logger are
optional). :func:`run_round` builds and simulates one round and returns its record;
:func:`round_task` is a round as an executor task; :func:`clutter_rounds` and
:func:`isolated_rounds` run the dense-clutter (or pile) and the isolated-object protocols.
"""
from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from tqdm import tqdm

from stack.detection.factory import make_detector
from stack.detection.networks import machine_state
from stack.evaluation.isolated import configurations, place, summarize_isolated
from stack.evaluation.loop import resumed_rounds, summarize
from stack.evaluation.sweep import RecordingFile, SharedRecording, run_sweep
from stack.geometry.hand import default_hand
from stack.io.files import git_state
from stack.io.recording import Recorder
from stack.objects import make_object_set
from stack.objects.sets import LOOP_STREAM
from stack.pick.cycle import CycleConfig, Mode
from stack.pick.judge import merge_attempt, object_on_table
from stack.pick.views import search_looks
from systems.arm_collision import ArmCollisionChecker
from systems.clutter_scene import dump_outcome, make_clutter
from systems.freeze import FREEZE_CHECK_PERIOD, ObjectFreezer
from systems.grasp_detector import GraspDetectorSystem
from systems.grasp_selector import GraspSelector
from systems.lifetime import release_diagram, return_memory
from systems.pick_ik import PickIK
from systems.referee import Referee
from systems.rerun_logger import RerunLogger
from systems.scenario import Scenario, scenario_from_text, scenario_sha256, scenario_to_text
from systems.scene import table_top
from systems.station import MakeStation
from systems.task_planner import TaskPlanner
from systems.trajectory_timer import TrajectoryTimer


@dataclasses.dataclass
class PickLoop:
    """The loop's systems, as added to a diagram (``referee`` and ``logger`` may be None)."""

    detector: GraspDetectorSystem
    selector: GraspSelector
    ik: PickIK
    timer: TrajectoryTimer
    planner: TaskPlanner
    referee: Referee | None = None
    logger: RerunLogger | None = None


def cycle_config(scenario: Scenario, hand, n_objects: int, round_index: int = 0, *,
                 table=None, intrinsics=None, search: bool = True) -> CycleConfig:
    """The pick cycle's numbers from the scenario (``max_attempts``: the factor x the objects).
    With ``planner.search_table``, ``search`` and the station's ``table``
    (``systems.scene.TableTop``) and camera ``intrinsics``, the search looks over the table top
    beyond the viewpoint's image (:func:`stack.pick.views.search_looks`); none without them.
    ``search`` False: a detector that is given every object on the table whatever the camera
    sees (``reads_ground_truth``, the oracle), for which a search look can find nothing new."""
    p = scenario.planner
    looks = ()
    if p.search_table and search and table is not None and intrinsics is not None:
        looks = tuple(tuple(float(v) for v in xy) for xy in search_looks(
            table.center_xy, table.size_xy, table.z, p.view_position, intrinsics))
    return CycleConfig(settle_time=p.settle_time, close_time=p.close_time, open_time=p.open_time,
                       max_consecutive_failures=p.max_consecutive_failures,
                       max_empty_observations=p.max_empty_observations,
                       max_attempts=p.max_attempts_factor * n_objects, max_aperture=hand.max_aperture,
                       holding_width=p.holding_width, round_index=round_index, look_closer=p.look_closer,
                       closer_fallback=p.closer_fallback,
                       search_looks=looks)


def add_pick_loop(builder: DiagramBuilder, station_system, station, scenario: Scenario, detector, *,
                  checker: ArmCollisionChecker | None = None, referee: bool = True,
                  recorder: Recorder | None = None, round_index: int = 0,
                  time_offset: float = 0.0) -> PickLoop:
    """Adds the loop's systems to ``builder`` and connects them to the station.

    Args:
      builder: the caller's builder, which already holds ``station_system`` (the station's
        diagram, ``builder.AddSystem(station.diagram)``).
      station: the :class:`systems.station.Station` handles.
      scenario: the scenario (planner, arm, selection, table, logging).
      detector: a ``stack.detection.interface.GraspDetector``.
      checker: collision checks of arm motions (default: one built from the scenario).
      referee: add the simulation's :class:`systems.referee.Referee` (true body poses) and feed
        its verdict to the planner; without it the planner judges by the gripper's opening.
      recorder: add a :class:`systems.rerun_logger.RerunLogger` writing to it.
      round_index, time_offset: the round's place in a run (attempt records, recording).
    """
    hand = station.hand
    P = scenario.planner
    checker = checker if checker is not None else ArmCollisionChecker(scenario)
    hierarchy = scenario.selection if P.grasp_hierarchy and not detector.reads_ground_truth else None
    det = builder.AddNamedSystem("detector", GraspDetectorSystem(
        detector, object_meshes=[o.mesh for o in station.objects],
        object_body_indices=[int(b.index()) for b in station.object_bodies],
        object_names=[o.name for o in station.objects], table=station.table, period=P.period,
        intrinsics=station.intrinsics))
    sel = builder.AddNamedSystem("grasp_selector", GraspSelector(
        hand, table_z=station.table.z, pregrasp_distance=P.pregrasp_distance, config_ok=checker.config_ok,
        hierarchy=hierarchy, retry=scenario.selection,
        weights=scenario.selection.ranking, look_closer=P.look_closer, scorer=detector))
    ik = builder.AddNamedSystem("pick_ik", PickIK(
        hand, X_tool0_C=station.X_tool0_C, view_position=P.view_position, drop_position=P.drop_position,
        q_home=scenario.arm.q_home, lift_height=P.lift_height, checker=checker))
    timer = builder.AddNamedSystem("trajectory_timer", TrajectoryTimer(
        speed_fraction=scenario.arm.speed_fraction, slow_speed_fraction=scenario.arm.approach_speed_fraction))
    planner = builder.AddNamedSystem("planner", TaskPlanner(
        cycle_config(scenario, hand, len(station.objects), round_index, table=station.table,
                     intrinsics=station.intrinsics, search=not detector.reads_ground_truth),
        q_home=scenario.arm.q_home,
        period=P.period))
    st = station_system
    for src, out, dst, into in (
            (st, "camera.point_cloud_W", det, "point_cloud_W"), (st, "camera.X_WC", det, "X_WC"),
            (st, "camera.depth_image", det, "depth_image"), (st, "body_poses", det, "body_poses"),
            (det, "detection", sel, "detection"), (st, "ur5.state", sel, "ur5.state"),
            (sel, "selection", ik, "selection"), (st, "ur5.state", ik, "ur5.state"),
            (ik, "view_path", timer, "view_path"), (ik, "pick_paths", timer, "pick_paths"),
            (timer, "view_trajectory", planner, "view_trajectory"),
            (timer, "pick_trajectories", planner, "pick_trajectories"),
            (st, "ur5.state", planner, "ur5.state"), (st, "gripper.width", planner, "gripper.width"),
            (planner, "ur5.desired_state", st, "ur5.desired_state"),
            (planner, "gripper.command", st, "gripper.command"),
            (planner, "cycle_events", det, "cycle_events"),
            (planner, "cycle_status", sel, "cycle_status"), (planner, "cycle_status", ik, "cycle_status")):
        builder.Connect(src.GetOutputPort(out), dst.GetInputPort(into))
    loop = PickLoop(det, sel, ik, timer, planner)
    if referee:
        loop.referee = builder.AddNamedSystem("referee", Referee(
            station, table=station.table, lift_height=P.lift_height,
            held_distance=P.held_distance, period=P.period))
        builder.Connect(st.GetOutputPort("body_poses"), loop.referee.GetInputPort("body_poses"))
        builder.Connect(planner.GetOutputPort("cycle_events"), loop.referee.GetInputPort("cycle_events"))
        builder.Connect(loop.referee.GetOutputPort("verdict"), planner.GetInputPort("verdict"))
    if recorder is not None:
        loop.logger = builder.AddNamedSystem("rerun_logger", RerunLogger(
            recorder, station, period=scenario.log_period, cycle_period=P.period, time_offset=time_offset,
            round_index=round_index))
        builder.Connect(st.GetOutputPort("body_poses"), loop.logger.GetInputPort("body_poses"))
        builder.Connect(planner.GetOutputPort("cycle_status"), loop.logger.GetInputPort("cycle_status"))
        if loop.referee is not None:
            builder.Connect(loop.referee.GetOutputPort("judgements"), loop.logger.GetInputPort("judgements"))
    return loop


def build_round(scenario: Scenario, objects, X_WO, detector, *, recorder=None, round_index: int = 0,
                time_offset: float = 0.0):
    """The round's diagram: station + the pick loop with its referee (+ rerun logger).

    Returns (diagram, station, loop)."""
    station = MakeStation(scenario, objects, X_WO)
    builder = DiagramBuilder()
    st = builder.AddNamedSystem("station", station.diagram)
    loop = add_pick_loop(builder, st, station, scenario, detector, recorder=recorder, round_index=round_index,
                         time_offset=time_offset)
    return builder.Build(), station, loop


def run_round(scenario: Scenario, round_index: int, seed: int, *, recorder=None, progress=None,
              time_offset: float = 0.0, objects=None, X_WO=None, watch=None) -> dict:
    """One round with the scenario's detector; returns its record.

    ``time_offset`` places the round on the recording's timeline (after earlier rounds).
    ``objects`` and ``X_WO`` (their poses, 4x4 each) replace the box dump with a scene of the
    caller's (the isolated-object protocol places one object). ``watch``, a callable with a
    ``period`` (s), is called as ``watch(station, context, mode)`` every ``period`` of
    simulated time (``tools/probe_attempt.py`` follows an object in the hand with it).
    ``progress(attempt, t)`` is called with each attempt the cycle ends (its record so far,
    what the robot sensed) and the simulated time (:class:`AttemptLog`)."""
    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    top = table_top(scenario)
    table = (top.center_xy, top.size_xy)
    # The loop's own instance stream: never the training data's instances (same seed or not).
    if objects is None:
        objects = make_object_set(scenario.objects.object_set, scenario.objects.count, seed,
                                  stream=LOOP_STREAM)
        try:
            X_WO = make_clutter(scenario, objects, rng)
        except Exception as e:  # a failed dump is a round with nothing placed, and says why
            return _empty_round(round_index, seed, objects, f"clutter failed: {type(e).__name__}: {e}",
                                time.perf_counter() - t_wall)
        outcome = dump_outcome(X_WO, top)   # on the table, fallen off, or still in the box
    elif X_WO is None or len(X_WO) != len(objects):
        raise ValueError("run_round: pass one pose X_WO per object with objects")
    else:
        outcome = ["table" if object_on_table(X, *table) else "off" for X in X_WO]
    placed = [w == "table" for w in outcome]
    objects_on_table = [o for o, p in zip(objects, placed) if p]
    X_on_table = [X for X, p in zip(X_WO, placed) if p]
    clutter_s = time.perf_counter() - t_wall

    detector = make_detector(scenario.detector, default_hand(), seed=seed)
    if recorder is not None:
        recorder.set_time(time_offset)
        recorder.log_text(f"round {round_index} (seed {seed}): {len(objects_on_table)} objects on the "
                          f"table, {outcome.count('off')} fell off while dumping"
                          + (f", {outcome.count('box')} stayed in the dump box" if "box" in outcome else ""))
    diagram, station, loop = build_round(scenario, objects_on_table, X_on_table, detector, recorder=recorder,
                                         round_index=round_index, time_offset=time_offset)
    try:
        record = _simulate_round(scenario, round_index, seed, diagram, station, loop, objects=objects,
                                 outcome=outcome, objects_on_table=objects_on_table, table=table,
                                 clutter_s=clutter_s, t_wall=t_wall, recorder=recorder, progress=progress,
                                 watch=watch)
        # the networks' arithmetic, chosen per process on some CPUs (detector.precision)
        record["precision"] = dict(detector.precision)
        return record
    finally:
        release_diagram(diagram)    # pydrake would keep the round's diagram for ever (systems.lifetime)
        del diagram, station, loop
        return_memory()


def _simulate_round(scenario: Scenario, round_index: int, seed: int, diagram, station, loop, *, objects,
                    outcome, objects_on_table, table, clutter_s: float, t_wall: float, recorder, progress,
                    watch) -> dict:
    """:func:`run_round` from its built diagram to the round's record."""
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = simulator.get_context()
    status_port = loop.planner.GetOutputPort("cycle_status")
    freezer = (None if scenario.objects.freeze == "none"
               else ObjectFreezer(station, resting=scenario.objects.freeze == "resting"))
    chunk = FREEZE_CHECK_PERIOD if freezer is not None else 0.5
    t_sim0 = time.perf_counter()
    error = ""
    n_seen = 0
    while True:
        t = context.get_time()
        memory = status_port.Eval(loop.planner.GetMyContextFromRoot(context))
        if memory.mode == Mode.DONE:
            break
        if t >= scenario.max_sim_time:
            error = f"stopped at the round's time limit of {scenario.max_sim_time} s simulated"
            break
        try:
            if watch is None:
                simulator.AdvanceTo(t + chunk)
            else:
                steps = max(1, int(round(chunk / watch.period)))
                for k in range(1, steps + 1):
                    simulator.AdvanceTo(t + chunk * k / steps)
                    watch(station, context, status_port.Eval(loop.planner.GetMyContextFromRoot(context)).mode)
        except Exception as e:  # a diverging simulation ends the round, counted and reported
            error = f"simulation failed at t = {t:.2f} s: {type(e).__name__}: {e}"
            break
        if freezer is not None:
            freezer.update(simulator.get_mutable_context(),
                           status_port.Eval(loop.planner.GetMyContextFromRoot(context)).mode)
        n_seen = _report(progress, memory.attempts, n_seen, context.get_time())
    sim_wall = time.perf_counter() - t_sim0
    memory = status_port.Eval(loop.planner.GetMyContextFromRoot(context))
    _report(progress, memory.attempts, n_seen, context.get_time())
    judgements = loop.referee.GetOutputPort("judgements").Eval(loop.referee.GetMyContextFromRoot(context))
    judged = judgements.judged
    if recorder is not None:
        diagram.ForcedPublish(context)
    attempts = [merge_attempt(a, judged[k] if k < len(judged) else None)
                for k, a in enumerate(memory.attempts)]
    plant_context = station.plant.GetMyContextFromRoot(context)
    still_on = [o.name for o, b in zip(station.objects, station.object_bodies)
                if object_on_table(station.plant.EvalBodyPoseInWorld(plant_context, b).GetAsMatrix4(),
                                   *table)]
    removed_by_grasp = sorted({n for a in attempts if a["success"] for n in a.get("removed", [])})
    # an object still in the opened hand at the end has not been cleared (stack.pick.judge)
    removed = [o.name for o in station.objects
               if o.name not in still_on and o.name not in judgements.in_hand_at_end]
    return {
        "round": round_index, "seed": seed,
        "objects": len(objects_on_table),
        "objects_made": len(objects),
        "objects_fell_off_while_dumping": [o.name for o, w in zip(objects, outcome) if w == "off"],
        "objects_left_in_dump_box": [o.name for o, w in zip(objects, outcome) if w == "box"],
        "categories": {o.name: o.category for o in objects_on_table},
        "attempts": attempts,
        "successes": sum(int(a["success"]) for a in attempts),
        "removed": len(removed),
        "removed_by_grasp": len(removed_by_grasp),
        "knocked_off": sorted(set(removed) - set(removed_by_grasp)),
        "left_on_table": still_on,
        "in_hand_at_end": list(judgements.in_hand_at_end),
        "empty_observations": memory.empty_observations,
        "end_reason": error or memory.done_reason,
        "sim_time_s": context.get_time(),
        "wall_s": time.perf_counter() - t_wall,
        "clutter_wall_s": clutter_s,
        "sim_wall_s": sim_wall,
        "real_time_factor": context.get_time() / sim_wall if sim_wall > 0 else None,
        # what the freezer did (systems.freeze): objects frozen for good, frozen at rest, early wakes
        "freeze": None if freezer is None else {
            "mode": scenario.objects.freeze, "fallen": freezer.fallen, "freezes_at_rest": freezer.freezes,
            "early_wakes": freezer.wakes},
    }


def _empty_round(round_index, seed, objects, reason, wall_s) -> dict:
    return {"round": round_index, "seed": seed, "objects": 0, "objects_made": len(objects),
            "objects_fell_off_while_dumping": [], "objects_left_in_dump_box": [], "categories": {},
            "attempts": [],
            "successes": 0, "removed": 0, "removed_by_grasp": 0, "knocked_off": [],
            "left_on_table": [], "in_hand_at_end": [], "empty_observations": [], "end_reason": reason,
            "sim_time_s": 0.0,
            "wall_s": wall_s, "clutter_wall_s": wall_s, "sim_wall_s": 0.0, "real_time_factor": None,
            "freeze": None}


def _report(progress, attempts: list, n_seen: int, t: float) -> int:
    """Calls ``progress`` (if any) with the attempts after the first ``n_seen``; their count."""
    for a in attempts[n_seen:] if progress is not None else ():
        progress(a, t)
    return len(attempts)


class AttemptLog:
    """The ``progress`` of :func:`run_round` that a command shows: one line on stderr per
    attempt as the cycle ends it (what the gripper sensed; the referee's verdict is in the
    results), through ``tqdm.write`` so that the rounds' bar stays below the lines."""

    def __init__(self, round_index: int, seed: int):
        self.prefix = f"round {round_index} (seed {seed})"

    def __call__(self, attempt: dict, t: float) -> None:
        sensed = "held to the drop" if attempt.get("success") else attempt.get("failure_reason") or "failed"
        tqdm.write(f"{self.prefix}: attempt {attempt['attempt']}, {sensed}, {t:.0f} s simulated",
                   file=sys.stderr)


def round_task(scenario, round_index: int, seed: int, recording=None, placement=None, extra=None,
               report: bool = False) -> dict:
    """One round as a task of :func:`stack.executor.tasks.run_tasks`: :func:`run_round`, with
    ``extra`` merged into its record; ``report``: a line on stderr per attempt
    (:class:`AttemptLog`). ``scenario``: a Scenario, or its typed yaml text (what a worker gets).
    ``recording``: None, a :class:`stack.evaluation.sweep.SharedRecording` (in this process,
    rounds one after another), or this round's own ``.rrd`` (in a worker): a
    :class:`stack.evaluation.sweep.RecordingFile`, or its path (a compact recording).
    ``placement``: ``(objects, X_WO)`` for a scene of the caller's, else the box dump."""
    if isinstance(scenario, str):  # a worker gets the scenario as its typed yaml
        scenario = scenario_from_text(scenario)
    objects, X_WO = placement if placement is not None else (None, None)
    log = AttemptLog(round_index, seed) if report else None
    if isinstance(recording, SharedRecording):
        try:
            r = run_round(scenario, round_index, seed, recorder=recording.recorder,
                          time_offset=recording.offset, objects=objects, X_WO=X_WO, progress=log)
        except BaseException:  # the next round must not be drawn over this one's partial recording
            recording.offset += scenario.max_sim_time + 1.0
            raise
        recording.offset += r["sim_time_s"] + 1.0
    elif recording:
        recorder = (Recorder(recording.path, detail=recording.detail) if isinstance(recording, RecordingFile)
                    else Recorder(recording))
        try:
            r = run_round(scenario, round_index, seed, recorder=recorder, objects=objects, X_WO=X_WO,
                          progress=log)
        finally:
            recorder.close()
    else:
        r = run_round(scenario, round_index, seed, objects=objects, X_WO=X_WO, progress=log)
    r.update(extra or {})
    return r


def _run_description(scenario: Scenario) -> dict:
    return {"fingerprint": scenario_sha256(scenario), "detector": scenario.detector.name,
            "object_set": scenario.objects.object_set}


def clutter_rounds(scenario: Scenario, *, rounds: int = 1, seed: int | None = None, rrd: str | None = None,
                   results_path: str | None = None, quiet: bool = False, resume: bool = False,
                   workers: int = 1, ray_address: str | None = None, rrd_full: bool = False) -> dict:
    """Runs ``rounds`` rounds with seeds ``seed, seed + 1, ...`` (default: the scenario's), in
    this process or, with ``workers > 1`` or ``ray_address``, in parallel
    (:func:`stack.evaluation.sweep.run_sweep`); returns the results JSON.

    The results JSON is rewritten after every round; with ``resume`` the rounds it already
    holds are kept and not run again (:func:`stack.evaluation.loop.resumed_rounds`). The recording
    ``rrd`` is compact, or with ``rrd_full`` full (:class:`stack.io.recording.Recorder`)."""
    seed0 = scenario.random_seed if seed is None else seed
    run = _run_description(scenario)
    code = {**git_state(), "machine": machine_state()}
    kept = []
    if resume:
        kept, rrd = resumed_rounds(results_path, [seed0 + r for r in range(rounds)], rrd,
                                   protocol=scenario.protocol, **run)
        if kept and not quiet:
            print(f"resuming after {len(kept)} finished round(s); recording the rest to {rrd}",
                  file=sys.stderr)
    jobs = [(r, seed0 + r, None, None) for r in range(rounds)]
    return run_sweep(round_task, scenario, jobs, kept=kept, rrd=rrd, results_path=results_path,
                     workers=workers, ray_address=ray_address, quiet=quiet, desc="clutter rounds",
                     rrd_detail="full" if rrd_full else "compact",
                     to_worker=scenario_to_text,
                     summarize_fn=lambda rs, wall: summarize(rs, wall, protocol=scenario.protocol, code=code,
                                                             **run))


def isolated_rounds(scenario: Scenario, *, objects: int = 15, seed: int = 0, max_lying: int = 3,
                    rrd: str | None = None, results_path: str | None = None, quiet: bool = False,
                    resume: bool = False, workers: int = 1, ray_address: str | None = None,
                    rrd_full: bool = False) -> dict:
    """Every configuration (:func:`stack.evaluation.isolated.configurations`) of ``objects``
    objects of the scenario's set (drawn with ``seed`` from the robot experiments' instance
    stream), one round each, as :func:`clutter_rounds` runs rounds. With ``resume``, the
    configurations already in ``results_path`` are kept and not run again."""
    models = make_object_set(scenario.objects.object_set, objects, seed, stream=LOOP_STREAM)
    configs = [(o, label, R) for o in models for label, R in configurations(o.mesh, max_lying=max_lying)]
    run = _run_description(scenario)
    code = {**git_state(), "machine": machine_state()}
    kept: list[dict] = []
    if resume:
        kept, rrd = resumed_rounds(results_path, [seed] * len(configs), rrd, protocol="isolated", **run)
        if any((r["object"], r["configuration"]) != (configs[r["round"]][0].name, configs[r["round"]][1])
               for r in kept):
            raise ValueError(f"--resume: {results_path} holds other configurations than this run's")
    jobs = []
    for k, (obj, label, R) in enumerate(configs):
        X_WO = place(obj.mesh, R, table_top(scenario).center_xy, np.random.default_rng([seed, 7, k]))
        jobs.append((k, seed, ([obj], [X_WO]), {"configuration": label, "object": obj.name}))
    return run_sweep(round_task, scenario, jobs, kept=kept, rrd=rrd, results_path=results_path,
                     workers=workers, ray_address=ray_address, quiet=quiet, desc="isolated configurations",
                     rrd_detail="full" if rrd_full else "compact",
                     to_worker=scenario_to_text,
                     summarize_fn=lambda rounds, wall: summarize_isolated(rounds, wall, code=code, **run))
