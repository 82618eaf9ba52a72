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
import logging
import sys

from stack.detection.interface import DetectorError
from stack.detection.qd import require_peer
from stack.evaluation.loop import add_run_args, format_table, print_outputs, report_failed_rounds
from stack.objects.sets import check_object_set
from systems.pick_loop import clutter_rounds
from systems.scenario import ScenarioError, add_scenario_args, scenario_from_args


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_args(parser)
    parser.add_argument("--rounds", type=int, default=1, help="number of rounds (seeds seed, seed+1, ...)")
    parser.add_argument("--objects", type=int, help="objects per round (default: the scenario's, 10)")
    parser.add_argument("--seed", type=int,
                        help="seed of the first round (default: the scenario's random_seed)")
    add_run_args(parser, "clutter", "rounds")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.WARNING)  # Drake's INFO lines are set-up noise
    try:
        scenario = scenario_from_args(args, **{"objects.count": args.objects})
        if args.rounds < 1 or args.workers < 1:
            raise ScenarioError(f"--rounds and --workers must be >= 1, got {args.rounds} and {args.workers}")
        check_object_set(scenario.objects.object_set)
        require_peer(scenario.detector.name)       # a peer that is not installed: say so before round 1
    except (ScenarioError, ValueError, FileNotFoundError, DetectorError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        results = clutter_rounds(scenario, rounds=args.rounds, seed=args.seed, rrd=args.rrd or None,
                                 results_path=args.results or None, quiet=args.quiet, resume=args.resume,
                                 workers=args.workers, ray_address=args.ray_address, rrd_full=args.rrd_full)
    except ValueError as e:  # a --resume that does not fit
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_table(results))
    print_outputs(args.rrd, args.results, results)
    return report_failed_rounds(results)


if __name__ == "__main__":
    sys.exit(main())
