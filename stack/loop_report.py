"""One table and one picture from several loop runs' results JSONs (run_clutter, run_isolated).

    python -m stack.loop_report out/clutter_qd.json out/clutter_gpd.json out/clutter_qd-rot.json \\
        [--plot docs/loop.png] [--markdown] [--rounds]

Prints, one row per run: protocol, detector, rounds, objects, attempts, successes, grasp success
rate, objects removed (of which knocked off), object removal rate, planning time per attempt
(median / worst), and the failure breakdown: failed attempts by reason (missed,
collision_on_approach, knocked_off, slipped, stuck_in_hand, motion_error) and observations without an
executable grasp (no_grasp, unreachable). ``--plot`` draws the rates and the breakdown side by side;
``--rounds`` adds a table of each seed's round in every run, marking those that took the first
run's course (the same grasps in the same order), to see which rounds a change touched.
A warning goes to stderr when the runs were not all made from one committed tree on one kind of
CPU (their ``code``: commit, uncommitted changes, CPU and bfloat16 flags).
"""
from __future__ import annotations

import argparse
import sys

from stack.evaluation.loop import (
    format_report,
    format_rounds,
    load_runs,
    plot_report,
    report_rows,
    tree_warning,
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="+", help="results JSONs of run_clutter / run_isolated")
    parser.add_argument("--plot", help="write a PNG of the rates and the failure breakdown")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    parser.add_argument("--rounds", action="store_true",
                        help="also print each seed's round in every run (successes/attempts, "
                             "removed/objects, end), '=' where it took the first run's course")
    args = parser.parse_args(argv)
    try:
        runs = load_runs(args.results)
        table = report_rows(runs)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if warning := tree_warning(runs):
        print(warning, file=sys.stderr)
    print(format_report(table, markdown=args.markdown))
    if args.rounds:
        print()
        print(format_rounds(runs, markdown=args.markdown))
    if args.plot:
        plot_report(table, args.plot)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
