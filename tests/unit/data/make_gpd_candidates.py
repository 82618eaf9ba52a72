"""Writes gpd_candidates.npz: GPD candidates on fixed clouds, the reference for test_gpd.py.

Run against the code whose candidates are the reference, commit 952c60d (before the layout
moved into subpackages and the push was unified; the script takes either layout's module
names, the old ones first):

    git worktree add ../gpd-reference 952c60d
    cd ../gpd-reference && PYTHONPATH=. python ../qd-stack/tests/unit/data/make_gpd_candidates.py OUT.npz

The clouds are stored too (rounded to float32, so they are small and exact), so the test does
not depend on ray casting giving the same bits elsewhere: two sizes of bench_gpd's table
scene and one rendered view of a procedural mug, subsampled. Each case is one
``GPDCandidateGenerator(default_hand(), **kwargs).generate(points)``; the keys are
``CASE/cloud``, ``CASE/kwargs`` (JSON) and ``CASE/poses``, ``CASE/widths``, ``CASE/scores``,
``CASE/info/NAME``.
"""
import importlib
import json
import sys
from pathlib import Path

import numpy as np


def imp(*names):
    for n in names:
        try:
            return importlib.import_module(n)
        except ImportError:
            pass
    raise ImportError(names)


def main(out):
    stack = importlib.import_module("stack")
    sys.path.insert(0, str(Path(stack.__file__).resolve().parents[1] / "benchmarks"))
    from bench_gpd import scene_points_C

    gpd = imp("stack.gpd", "stack.detection.gpd")
    hand = imp("stack.hand", "stack.geometry.hand").default_hand()
    render = imp("stack.render", "stack.groundtruth.render")
    from stack.objects import make_object

    clouds = {}
    for w, h in [(48, 36), (100, 75)]:
        clouds[f"scene_{w}x{h}"] = scene_points_C(w, h)[0]
    rng = np.random.default_rng(7)
    mesh = make_object("mug", np.random.default_rng(3)).mesh
    view = render.render_view(mesh, render.view_poses(1, rng=rng)[0])
    p = view.points_C[np.isfinite(view.points_C).all(axis=1)]
    clouds["mug_view"] = p[np.sort(rng.choice(len(p), min(1500, len(p)), replace=False))]
    clouds = {k: v.astype(np.float32).astype(np.float64) for k, v in clouds.items()}

    cases = {f"{k}/default": (k, {}) for k in clouds if k != "mug_view"}
    cases["mug_view/default"] = ("mug_view", {"n_samples": 100})   # a dense object: fewer samples
    # The options that change the search: a longer palm, every free placement, a shallow
    # max_bite (hands that touch nothing end at the deepest step), another step.
    cases["scene_100x75/palm_clearance"] = ("scene_100x75", {"palm_clearance": 0.02, "n_samples": 100})
    cases["scene_48x36/all_placements"] = ("scene_48x36", {"keep_all_placements": True, "n_samples": 30})
    cases["mug_view/max_bite"] = ("mug_view", {"max_bite": 0.03, "n_samples": 40})
    cases["mug_view/step"] = ("mug_view", {"deepen_step": 0.002, "init_bite": 0.005, "n_samples": 40})
    arrays = {}
    for name, cloud in clouds.items():
        arrays[f"{name}/cloud"] = cloud.astype(np.float32)
    for case, (cloud_name, kwargs) in cases.items():
        g = gpd.GPDCandidateGenerator(hand, **kwargs).generate(clouds[cloud_name])
        arrays[f"{case}/kwargs"] = np.array(json.dumps({"cloud": cloud_name, **kwargs}))
        arrays[f"{case}/poses"] = g.poses
        arrays[f"{case}/widths"] = g.widths
        arrays[f"{case}/scores"] = g.scores
        for k, v in g.info.items():
            arrays[f"{case}/info/{k}"] = np.asarray(v)
        print(case, len(clouds[cloud_name]), "points,", len(g), "candidates")
    np.savez_compressed(out, **arrays)
    print("written", out, Path(out).stat().st_size, "bytes")


if __name__ == "__main__":
    main(sys.argv[1])
