"""One table and one picture from several loop runs' results JSONs (run_clutter, run_isolated).

    python -m stack.loop_report out/clutter_qd.json out/clutter_gpd.json out/clutter_qd-rot.json \\
        [--plot docs/loop.png] [--markdown] [--rounds] [--compare] [--by-view [--scenario-name pile]]

Prints, one row per run: protocol, detector, rounds, objects, attempts, successes, grasp success
rate, objects removed (of which knocked off), object removal rate, planning time per attempt
(median / worst), and the failure breakdown: failed attempts by reason (missed,
collision_on_approach, knocked_off, slipped, stuck_in_hand, motion_error) and observations without an
executable grasp (no_grasp, unreachable). ``--plot`` draws the rates and the breakdown side by side;
``--rounds`` adds a table of each seed's round in every run, marking those that took the first
run's course (the same grasps in the same order), to see which rounds a change touched.
``--compare`` adds, for each run after the first, its grasp success and removal against the
first run's on the rounds both played (matched by seed), the difference in points and a 95 %
interval from a paired bootstrap over rounds (:func:`stack.evaluation.loop.paired_difference`):
two runs of 10 or 20 rounds that differ by a point or two usually have an interval across 0.
``--by-view`` adds, per run, the grasp success of the attempts whose closing region (opened to
the grasp's width plus the selection's margin a side) lay inside the wrist camera's view and of
those that reached out of it, and of the attempts made after a closer look. Attempts record
which (``in_view``, since the closer look); for older runs it is worked out against the camera at
the viewpoint (the scenario's camera, viewpoint and ``selection.width_margin``:
``--scenario-name`` / ``--scenario-text``, as run_clutter's).
A warning goes to stderr when the runs were not all made from one committed tree on one kind of
CPU (their ``code``: commit, uncommitted changes, CPU and bfloat16 flags).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from stack.evaluation.loop import (
    compare_rows,
    format_compare,
    format_report,
    format_rounds,
    format_view,
    load_runs,
    plot_report,
    report_rows,
    tree_warning,
    view_rows,
)
from stack.geometry.cloud import Intrinsics
from stack.geometry.grasp import Grasps
from stack.geometry.hand import default_hand
from stack.motion.ik import look_down_camera_pose
from stack.selection.hierarchy import in_view


def scenario_view(scenario):
    """``in_view_fn`` for :func:`stack.evaluation.loop.view_rows`: the closing region inside the
    view of the scenario's wrist camera at its viewpoint."""
    cam = scenario.camera
    bounds = Intrinsics.from_fov(cam.width, cam.height, cam.fov_x_deg).view_bounds()
    X_WC = look_down_camera_pose(np.asarray(scenario.planner.view_position, float))
    hand, margin = default_hand(), scenario.selection.width_margin
    return lambda X_WG, widths: in_view(Grasps(X_WG, widths, np.zeros(len(widths)), "W"), hand, X_WC, bounds,
                                        margin=margin)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="+", help="results JSONs of run_clutter / run_isolated")
    parser.add_argument("--plot", help="write a PNG of the rates and the failure breakdown")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    parser.add_argument("--rounds", action="store_true",
                        help="also print each seed's round in every run (successes/attempts, "
                             "removed/objects, end), '=' where it took the first run's course")
    parser.add_argument("--compare", action="store_true",
                        help="also print each run's rates against the first run's on the rounds both "
                             "played, with a 95 %% paired bootstrap interval of the difference")
    parser.add_argument("--by-view", action="store_true",
                        help="also print each run's grasp success inside and out of the camera's view")
    parser.add_argument("--scenario-name", help="the scenario whose camera --by-view uses (default: default)")
    parser.add_argument("--scenario-text", default="{}", help="yaml overrides of that scenario")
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
    if args.compare:
        if len(runs) < 2:
            print("error: --compare needs two runs or more (each is compared with the first)",
                  file=sys.stderr)
            return 2
        print()
        print(format_compare(compare_rows(runs), markdown=args.markdown))
    if args.by_view:
        from systems.scenario import ScenarioError, load_scenario  # pydrake: only --by-view pays for it
        try:
            scenario = load_scenario(scenario_name=args.scenario_name, scenario_text=args.scenario_text)
        except ScenarioError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print()
        print(format_view(view_rows(runs, scenario_view(scenario)), markdown=args.markdown))
    if args.plot:
        plot_report(table, args.plot)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
