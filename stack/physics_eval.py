"""Physics precision of grasp detectors: detect on rendered views, label each grasp by physics.

    python -m stack.physics_eval --object-set bbbcm --detector qd,gpd [--objects 10] [--views 2]
        [--grasps 10] [--seed 1] [--workers 2 | --ray-address ADDRESS] [--qd-params YAML]
        [--results PATH] [--plots DIR]

Per object (``--objects`` new instances of the set, drawn with ``--seed`` from the robot
experiments' instance stream, never the training data's) and view (``--views`` cameras on a
0.5 m sphere, 640x480): each detector runs on the rendered cloud (timed), its ``--grasps`` best
grasps are labelled by the antipodal ground truth (:func:`stack.groundtruth.labels.label_grasps`) and by a
robust physics label (:func:`systems.physics_trial.robust_label`: the pose and
``--perturbations`` perturbed copies, each a trial in Drake, majority vote). The trials run as
tasks through :func:`stack.executor.tasks.run_tasks` (inline, a process pool with ``--workers``, or Ray
with ``--ray-address``); each finished label is appended to ``RESULTS.trials.jsonl`` (beside
``--results``, named after it) at once, so a killed run started again with the same arguments
resumes without repeating a trial. A grasp's key names the method, object, view, rank and a
hash of its pose, so a label never attaches to another grasp.

Reported per detector: physics precision (share of its grasps with a positive robust label),
the trials, seconds per detection, and the precision/DPS curve (grasps above a score threshold
per second of detection, against their precision, as the paper's Fig. 9); the agreement of the
antipodal and physics labels as a confusion matrix; per category precision. Results JSON with
``precision``, ``trials``, ``dps``, ``agreement``, ``methods``; PNG plots in ``--plots``.
Also the pose-by-pose agreement (each trial's own pose against its antipodal label), the hand
parts that started in collision, and every labelled grasp (for :mod:`stack.physics_report`,
which sums runs). ``--qd-params`` sets :class:`stack.detection.qd.QDParams` fields of the detectors
(e.g. ``'{standoff: 0.003}'``); it is part of the run's configuration. ``--instances train``
draws the objects from the training data's instance stream instead of the held-out one, for
physics labels to train on; every labelled grasp and its view are written to
``RESULTS.detections.npz``, which :mod:`stack.finetune_gc` reads. The library:
:mod:`stack.evaluation.physics`. Exit status: 0 done, 2 bad arguments or a trial store of
another configuration.
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from stack.evaluation.physics import (
    PhysicsEvalConfig,
    PhysicsEvalError,
    check_detectors,
    format_results,
    parse_detectors,
    parse_qd_params,
    plot_run,
    run_physics_eval,
)
from stack.executor.options import add_executor_args
from stack.objects.sets import check_object_set
from systems.physics_trial import parse_trial_config, robust_label_task


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--object-set", default="bbbcm",
                        help="a named set (default bbbcm) or a folder of meshes")
    parser.add_argument("--detector", default="qd,gpd",
                        help="comma-separated: qd, qd-rot, qd-gc, gpd (default qd,gpd)")
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--instances", choices=("test", "train"), default="test",
                        help="test: the robot experiments' held-out instances (default); train: the training "
                             "data's instance stream (for physics labels to train on, stack.finetune_gc)")
    parser.add_argument("--views", type=int, default=2)
    parser.add_argument("--grasps", type=int, default=10, help="best grasps labelled per view and detector")
    parser.add_argument("--perturbations", type=int, default=4)
    parser.add_argument("--shake-cycles", type=int, default=4,
                        help="cycles of each shake (4 + 4 at 1 Hz: 8 s)")
    parser.add_argument("--seed", type=int, default=1)
    add_executor_args(parser, "trials")
    parser.add_argument("--results", default="out/physics_eval/results.json")
    parser.add_argument("--plots", default=None, help="folder for the PNG plots")
    parser.add_argument("--qd-params", default="{}",
                        help="yaml of QDParams fields for the detectors, e.g. '{standoff: 0.003}'")
    parser.add_argument("--weights", default=None,
                        help="folder with rot.pt and gc.pt for the detectors "
                             "(default: the shipped models/qd)")
    parser.add_argument("--trial", default="{}",
                        help="yaml of the trials' settings (systems.physics_trial.TrialConfig fields, "
                             "e.g. '{time_step: 0.002}'); the run records the time step and the "
                             "close time always")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.WARNING)
    try:
        methods = parse_detectors(args.detector)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if min(args.objects, args.views, args.grasps) < 1 or args.perturbations < 0 or args.shake_cycles < 0:
        print("error: --objects, --views and --grasps must be >= 1; --perturbations, --shake-cycles >= 0",
              file=sys.stderr)
        return 2
    try:
        check_object_set(args.object_set)
        qd_params = parse_qd_params(args.qd_params)
        check_detectors(methods, qd_params, args.weights)
        trial = parse_trial_config(args.trial)
    except (ValueError, TypeError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg = PhysicsEvalConfig(object_set=args.object_set, methods=tuple(methods), objects=args.objects,
                            instances=args.instances, views=args.views, grasps=args.grasps,
                            perturbations=args.perturbations, shake_cycles=args.shake_cycles, seed=args.seed,
                            qd_params=qd_params, weights=args.weights, results=args.results, trial=trial)
    try:
        results = run_physics_eval(cfg, robust_label_task, workers=args.workers, ray_address=args.ray_address,
                                   progress=not args.quiet)
    except PhysicsEvalError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_results(results))
    if args.plots:
        for p in plot_run(results, args.plots):
            print(f"plot: {p}")
    print(f"results: {Path(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
