"""Isolated objects: the paper's second robot experiment, in simulation.

Each object of the set is put alone on the table, in up to four configurations: one to three
lying (its most probable stable poses other than upright, at least 45 deg apart in which way is
up) and one upright (as modelled, z of the object up, when that is a probable stable pose). Each
configuration is a round of the clutter cycle with one object: observe from the wrist camera,
grasp, lift, drop off the table; the round ends when the object is gone, or after
``planner.max_attempts_factor`` attempts (the ``isolated`` scenario: 2), or when no grasp is found
(``planner.max_empty_observations`` looks in a row).

Prints the results table (attempts, successes, grasp success rate) with per-category and
per-configuration rows, and writes the results JSON (the clutter run's keys, protocol
"isolated", each round with its ``configuration``) and an ``.rrd`` recording.

Example:
  python -m stack.run_isolated --objects 15 --results out/isolated.json --rrd out/isolated.rrd
"""
from __future__ import annotations

import argparse
import logging
import sys

from stack.detection.interface import DetectorError
from stack.detection.qd import require_peer
from stack.evaluation.isolated import format_isolated
from stack.evaluation.loop import add_run_args, print_outputs, report_failed_rounds
from stack.objects.sets import check_object_set
from systems.pick_loop import isolated_rounds
from systems.scenario import ScenarioError, add_scenario_args, scenario_from_args


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_args(parser, default_name="isolated")
    parser.add_argument("--objects", type=int, default=15, help="how many objects of the set (default 15)")
    parser.add_argument("--max-lying", type=int, default=3,
                        help="lying configurations per object, at most (default 3)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the object draw and placements (default 0)")
    add_run_args(parser, "isolated", "configurations")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.WARNING)  # Drake's INFO lines are set-up noise
    try:
        scenario = scenario_from_args(args, **{"objects.count": 1})
        if args.objects < 1 or args.max_lying < 0 or args.workers < 1:
            raise ScenarioError("--objects and --workers must be >= 1 and --max-lying >= 0")
        check_object_set(scenario.objects.object_set)
        require_peer(scenario.detector.name)       # a peer that is not installed: say so before round 1
    except (ScenarioError, ValueError, FileNotFoundError, DetectorError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        results = isolated_rounds(scenario, objects=args.objects, seed=args.seed, max_lying=args.max_lying,
                                  rrd=args.rrd or None, results_path=args.results or None,
                                  quiet=args.quiet, resume=args.resume, workers=args.workers,
                                  ray_address=args.ray_address, rrd_full=args.rrd_full)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_isolated(results))
    print_outputs(args.rrd, args.results, results)
    return report_failed_rounds(results)


if __name__ == "__main__":
    sys.exit(main())
