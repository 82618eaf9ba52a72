"""Physics precision and label agreement over several ``physics_eval`` runs, summed.

    python -m stack.physics_report docs/physics/bbbcm_*.json [--plot out/physics/physics_all.png]
        [--json out/physics/physics_all.json]

Each input is a results JSON of :mod:`stack.physics_eval` (its own objects, views and seed; runs
on the same instances would count their grasps twice, so pass runs of different ``--seed``).
Prints one row per run and method, then the totals: per method the grasps labelled, physics
precision (positive robust labels over grasps labelled, over all runs), antipodal precision
and seconds per view (weighted by views); the grasp-level confusion matrix of antipodal label
against robust physics label; the pose-by-pose one (each trial's own pose against its
antipodal label, where the run has it); the trial outcomes and the hand parts that started in
collision. ``--plot`` draws both confusion matrices; ``--json`` writes the totals.

    python -m stack.physics_report --compare A.trials.jsonl B.trials.jsonl

compares the labels two runs gave the same grasps (the keys name the grasp and its pose), e.g.
a 2 + 2 cycle shake against the 4 + 4 one. The library: :mod:`stack.evaluation.physics_summary`.
"""
from __future__ import annotations

import argparse
import sys

from stack.evaluation.physics_summary import combine, compare_stores, format_summary, plot_summary, read_runs
from stack.io.files import atomic_write, to_json


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="*", help="physics_eval results JSONs")
    parser.add_argument("--plot", help="PNG of the confusion matrices")
    parser.add_argument("--json", help="write the totals here")
    parser.add_argument("--compare", nargs=2, metavar=("A.trials.jsonl", "B.trials.jsonl"),
                        help="instead: the labels two runs gave the same grasps (e.g. two shake lengths)")
    args = parser.parse_args(argv)
    if args.compare:
        try:
            c = compare_stores(*args.compare)
        except (OSError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"{c['grasps']} grasps in both: {c['same_labels']} equal robust labels, "
              f"{c['same_trial_outcomes']} of {c['trials']} trial outcomes equal")
        for d in c["differing"]:
            print(f"  {d['key']}: {d['a']} vs {d['b']}")
        if args.json:
            atomic_write(args.json, to_json(c, indent=1))
        return 0
    if not args.results:
        parser.error("give results JSONs (or --compare A B)")
    try:
        c = combine(read_runs(args.results))
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_summary(c))
    if args.plot:
        print(f"plot: {plot_summary(c, args.plot)}")
    if args.json:
        atomic_write(args.json, to_json(c, indent=1))
        print(f"totals: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
