"""Success of the attempt after a failed one, by object and by distance from the failed grasp.

Reads every loop JSON under ``docs/`` whose name does not say ``test`` (the detector given,
default QD), but those of ``docs/loop_moveon/`` (the rule's own validation, made after the
study, half of it with the rule on), and prints, for each attempt that follows a failure in its
round, whether it was on the same object and how far its grasp centre lies from the failed one
(1 cm bins; the last bin holds 8 cm and more). The grasp centres come from the attempts'
``q_grasp`` by the UR5's forward kinematics and the hand's ``X_tool0_G`` (the arm base's pose
cancels in the distance). It also counts the rounds that ended on failures in a row and how many
of those ended on one object.

``--validation-only`` leaves out every round on the test seeds as well (clutter 0-9, pile 0-19,
isolated seed 0): the older JSONs include runs on those seeds, whose names do not say so.

Usage: ``./venv-run python tools/retry_distance_study.py [--detector qd] [--validation-only]``
(docs/loop_moveon/prereg.md quotes its output).
"""
import argparse
import collections
import json
from pathlib import Path

import numpy as np

from stack.geometry.hand import default_hand
from stack.motion.ur5 import fk

ROOT = Path(__file__).resolve().parents[1]
#: The test seeds of each protocol (docs/RESULTS.md): never used to choose anything.
TEST_SEEDS = {"dense_clutter": range(0, 10), "pile": range(0, 20), "isolated": range(0, 1)}


def loop_rounds(detectors, validation_only=False):
    """(file, detector, round) of every loop JSON under docs/ that is not a test round
    (``validation_only``: nor a round on a test seed)."""
    for path in sorted((ROOT / "docs").rglob("*.json")):
        if "test" in path.name or "loop_moveon" in path.parts:
            continue
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if not isinstance(data, dict) or data.get("detector") not in detectors:
            continue
        test = TEST_SEEDS.get(data.get("protocol"), ())
        for r in data.get("rounds") or []:
            if not (isinstance(r, dict) and isinstance(r.get("attempts"), list)):
                continue
            if validation_only and r.get("seed") in test:
                continue
            yield path, data["detector"], r


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", default="qd")
    parser.add_argument("--validation-only", action="store_true",
                        help="leave out the rounds on the test seeds too")
    args = parser.parse_args(argv)
    X_tool0_G = default_hand().X_tool0_G()

    def centre(q):
        return (fk(np.asarray(q, float)) @ X_tool0_G)[:3, 3]

    bins = collections.defaultdict(lambda: [0, 0])
    after = collections.defaultdict(lambda: [0, 0])
    streak_ends, one_object = 0, 0
    for _, _, r in loop_rounds({args.detector}, args.validation_only):
        attempts = r["attempts"]
        if str(r.get("end_reason", "")).endswith("_failures_in_a_row"):
            n = int(str(r["end_reason"]).split("_")[0])
            streak_ends += 1
            one_object += len({a["object"] for a in attempts[-n:]}) == 1
        for i in range(1, len(attempts)):
            prev, a = attempts[i - 1], attempts[i]
            if prev["success"]:
                continue
            same = a["object"] == prev["object"]
            after["same object" if same else "another object"][0] += 1
            after["same object" if same else "another object"][1] += bool(a["success"])
            if (i >= 2 and same and not attempts[i - 2]["success"]
                    and attempts[i - 2]["object"] == a["object"]):
                after["third try, one object"][0] += 1
                after["third try, one object"][1] += bool(a["success"])
            if "q_grasp" in a and "q_grasp" in prev:
                d = float(np.linalg.norm(centre(a["q_grasp"]) - centre(prev["q_grasp"])))
                key = ("same" if same else "other", min(int(d / 0.01), 8))
                bins[key][0] += 1
                bins[key][1] += bool(a["success"])
    which = "validation seeds only" if args.validation_only else "all but the test rounds' files"
    print(f"detector {args.detector} ({which}): the attempt after a failure")
    for k, (n, s) in after.items():
        print(f"  {k:24s} {s:4d} of {n:4d}  {s / n:.1%}")
    print("  by distance from the failed grasp (cm bin, 8: >= 8 cm):")
    for (obj, b), (n, s) in sorted(bins.items()):
        print(f"    {obj:5s} {b}-{b + 1 if b < 8 else ''} cm  {s:4d} of {n:4d}  {s / n:.0%}")
    print(f"rounds ended on failures in a row: {streak_ends}, on one object: {one_object}")


if __name__ == "__main__":
    main()
