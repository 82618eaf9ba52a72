"""How near a physics run's grasps come to the visible cloud at their fully open pads, and how
often they held.

For each labelled grasp of one or more ``physics_eval`` runs (their ``RESULTS.detections.npz`` and
``RESULTS.trials.jsonl``), renders its view again (``render_view`` of the object's mesh from the
stored camera ``X_OC``; the objects are remade from the run's config: set, count, seed, the
loop's instance stream) and measures, in the grasp frame G with the fingers fully open (as the
trials start):

- ``inner``: the least distance from a closing-region point to a pad's inner face (the visible
  extent leaves this much room to the open fingers);
- ``outer``: the least distance from a visible point outside the closing region (beyond a pad
  face) to a finger box

(:func:`stack.detection.descriptors.pad_clearances`, what ``QDParams.pad_weight`` uses, on the
full-resolution render rather than the detector's downsampled cloud),

and prints, per bin of each, the grasps held of those labelled.

Usage: ``./venv-run python tools/pad_clearance_study.py out/physics/val_s100.json [more.json ...]``
(the runs' results JSONs; the files beside them are read). A lead for the physics gap, not a
result: see the progress note of 2026-12-25.
"""
import argparse
import collections
from pathlib import Path

from stack.detection.descriptors import pad_clearances
from stack.evaluation.physics import read_run
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import PointGrid
from stack.groundtruth.render import render_view

EDGES = (0.0005, 0.001, 0.002, 0.003, 0.005)
#: how far the clearances are measured (m): beyond the last bin edge
REACH = 0.006


def bin_of(x: float) -> str:
    for e in EDGES:
        if x <= e:
            return f"<= {e * 1e3:.1f} mm"
    return f"> {EDGES[-1] * 1e3:.0f} mm"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="physics_eval results JSONs")
    args = parser.parse_args(argv)
    hand = default_hand()
    tables = {name: collections.defaultdict(lambda: [0, 0]) for name in ("inner", "outer")}
    for results in args.results:
        _, det, records, objects = read_run(results)
        labels = {key: bool(r["result"]["label"]) for key, r in records.items()}
        clouds = {}
        for i, key in enumerate(det["key"]):
            if key not in labels:
                continue
            o, v = int(det["object"][i]), int(det["view"][i])
            X_OC = det["X_OC"][i]
            if (o, v) not in clouds:
                pts_C = render_view(objects[o].mesh, X_OC).points_C
                clouds[(o, v)] = PointGrid.build(pts_C @ X_OC[:3, :3].T + X_OC[:3, 3])
            (inner,), (outer,) = pad_clearances(clouds[(o, v)], det["pose_OG"][i][None], hand, REACH)
            for name, x in (("inner", inner), ("outer", outer)):
                row = tables[name][bin_of(x)]
                row[0] += 1
                row[1] += labels[key]
    for name, table in tables.items():
        print(f"{name} clearance of the open pads: held / labelled")
        for b in sorted(table, key=lambda s: (s.startswith(">"), float(s.split()[1]))):
            n, held = table[b]
            print(f"  {b:>10s}  {held:4d} / {n:4d}  {held / n:.0%}")


if __name__ == "__main__":
    main()
