"""Which seeds' clutter dumps leave an object in the lifted box (the dump only, no round).

For each seed, makes the round's objects and dump exactly as ``run_round`` does (the loop's
instance stream, ``make_clutter`` with ``default_rng(seed)``) and prints the highest object
origin above the table top and the objects :func:`systems.clutter_scene.dump_outcome` calls
``"box"`` (left out of the round since a4ed4db) or ``"off"``.

Usage: ``./venv-run python tools/dump_box_check.py --scenario-name pile --seeds 0-19``
(docs/RESULTS.md, "Moving on from a failed spot, and the dump's box").
"""
import argparse
import logging

import numpy as np

from stack.objects import make_object_set
from stack.objects.sets import LOOP_STREAM
from systems.clutter_scene import dump_outcome, make_clutter
from systems.scenario import load_scenario
from systems.scene import table_top


def seed_list(text: str) -> list[int]:
    """"0-9", "4", "170-189,200" -> the seeds."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default=None, help="default: the file's default scenario")
    parser.add_argument("--seeds", default="0-9", type=seed_list)
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.WARNING)
    scenario = load_scenario(scenario_name=args.scenario_name)
    top = table_top(scenario)
    for seed in args.seeds:
        objects = make_object_set(scenario.objects.object_set, scenario.objects.count, seed,
                                  stream=LOOP_STREAM)
        X_WO = make_clutter(scenario, objects, np.random.default_rng(seed))
        where = dump_outcome(X_WO, top)
        high = max(X[2, 3] - top.z for X in X_WO)
        box = [o.name for o, w in zip(objects, where) if w == "box"]
        off = [o.name for o, w in zip(objects, where) if w == "off"]
        print(f"seed {seed}: highest {high:.3f} m above the table; in the box {box or '-'}; "
              f"fell off {off or '-'}", flush=True)


if __name__ == "__main__":
    main()
