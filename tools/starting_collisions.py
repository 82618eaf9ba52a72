"""Where a physics_eval run's hands start inside the object, with each QD hand backed off further:
how a standoff would change the trials' starting collisions, without simulating them.

    ./venv-run python tools/starting_collisions.py docs/physics/val_center/qd_center.json \\
        --standoffs 0,0.001,0.002,0.003 [--method qd] [--gaps]

For every grasp of the run (``RESULTS.detections.npz``) and its perturbations (regenerated from
the run's seeds, as the trials drew them), each hand moved back ``s`` more along its approach,
the hand geometry deepest inside the object at the trial's start
(:func:`systems.physics_trial.initial_contacts`), counted by part: palm, left pad (+y_G), right
pad, body. At ``s = 0`` the counts are the run's own (its ``colliding_parts``). About 0.1 s a
pose.

``--gaps``: also each grasp's clearance, on the true mesh at the unperturbed pose, between each
pad and the object in the closing region and between the palm and the object under it; the
medians, split by whether y_G points towards the camera of the view.
"""
from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stack.evaluation.physics import label_seed, perturbations, run_files
from stack.objects import make_object_set
from stack.objects.sets import DATA_STREAM, LOOP_STREAM
from systems.physics_trial import TrialConfig, initial_contacts


def load_run(results: str | Path) -> tuple[dict, dict, list]:
    """A physics_eval run's configuration, grasps (``RESULTS.detections.npz``) and objects."""
    files = run_files(results)
    if not files["detections"].is_file():
        raise FileNotFoundError(f"{files['detections']} is missing: give the results JSON of a physics_eval "
                                "run made since 2026-12-24 (it writes its grasps beside the results)")
    cfg = json.loads(files["config"].read_text())
    det = dict(np.load(files["detections"], allow_pickle=False))
    stream = DATA_STREAM if cfg.get("instances") == "train" else LOOP_STREAM
    return cfg, det, make_object_set(cfg["object_set"], cfg["objects"], cfg["seed"], stream=stream)


def count_starting_collisions(results: str | Path, standoffs, method: str = "qd",
                              progress: bool = True) -> dict:
    """``{standoff: Counter(part -> trials starting with it deepest in the object)}`` for the
    grasps of ``method`` in the physics_eval run ``results``."""
    cfg, det, objects = load_run(results)
    trial = TrialConfig(**{**cfg.get("trial", {}), "shake_cycles_z": cfg["shake_cycles"],
                           "shake_cycles_rot": cfg["shake_cycles"]})
    rows = np.flatnonzero(det["method"] == method)
    out = {}
    for s in standoffs:
        parts = collections.Counter()
        for r in tqdm(rows, desc=f"standoff {s * 1e3:.1f} mm", unit="grasp", disable=not progress,
                      file=sys.stderr):
            X = np.array(det["pose_OG"][r], float)
            X[:3, 3] -= s * X[:3, 2]
            o, v, g = int(det["object"][r]), int(det["view"][r]), int(det["rank"][r])
            rng = np.random.default_rng(label_seed(cfg["seed"], o, v, g))
            for P in [X] + perturbations(X, rng, cfg["perturbations"]):
                c = initial_contacts(objects[o], P, config=trial)
                if c:
                    parts[c[0][0].removesuffix("_collision")] += 1
        out[s] = parts
    return out


def clearances(results: str | Path, method: str = "qd", samples: int = 300_000) -> dict[str, np.ndarray]:
    """Per grasp of ``method``: ``left`` / ``right`` (the +y_G / -y_G pad's inner face to the
    nearest of the mesh's surface samples between the pads, m; negative: inside), ``palm`` (the
    palm's face to the nearest sample under it) and ``y_to_camera`` (y_G's component towards the
    view's camera)."""
    from stack.geometry.hand import default_hand

    _, det, objects = load_run(results)
    h = default_hand()
    a, hh, fd = h.max_aperture / 2, h.hand_height / 2, h.finger_depth / 2
    surface, out = {}, {k: [] for k in ("left", "right", "palm", "y_to_camera")}
    for r in np.flatnonzero(det["method"] == method):
        o = int(det["object"][r])
        if o not in surface:
            surface[o] = np.asarray(objects[o].mesh.sample(samples))
        X_GO = np.linalg.inv(det["pose_OG"][r])
        p = surface[o] @ X_GO[:3, :3].T + X_GO[:3, 3]
        between = (np.abs(p[:, 0]) <= hh) & (np.abs(p[:, 2]) <= fd) & (np.abs(p[:, 1]) <= a)
        under = ((np.abs(p[:, 0]) <= hh) & (np.abs(p[:, 1]) <= h.outer_diameter / 2)
                 & (p[:, 2] > -fd - h.palm_depth))
        out["left"].append(a - p[between, 1].max() if between.any() else np.nan)
        out["right"].append(p[between, 1].min() + a if between.any() else np.nan)
        out["palm"].append(p[under, 2].min() + fd if under.any() else np.nan)
        cam_G = X_GO[:3, :3] @ det["X_OC"][r][:3, 3] + X_GO[:3, 3]
        out["y_to_camera"].append(cam_G[1] / np.linalg.norm(cam_G))
    return {k: np.asarray(v, float) for k, v in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", help="a physics_eval results JSON (its .detections.npz and .config.json "
                                    "beside it)")
    ap.add_argument("--standoffs", default="0,0.001,0.002,0.003",
                    help="further back-offs along the approach, metres, comma-separated")
    ap.add_argument("--method", default="qd")
    ap.add_argument("--gaps", action="store_true",
                    help="also the pads' and the palm's clearances at the poses")
    args = ap.parse_args(argv)
    try:
        standoffs = [float(x) for x in args.standoffs.split(",")]
    except ValueError:
        ap.error(f"--standoffs {args.standoffs!r}: give metres separated by commas, e.g. 0,0.001")
    try:
        counts = count_starting_collisions(args.results, standoffs, args.method)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for s, parts in counts.items():
        print(f"further back {s * 1e3:.1f} mm: {sum(parts.values())} trials start in collision "
              f"({', '.join(f'{k} {n}' for k, n in parts.most_common()) or 'none'})")
    if args.gaps:
        c = clearances(args.results, args.method)
        mm = 1e3
        towards = c["y_to_camera"] > 0
        for name, sel in (("y_G towards the camera", towards), ("y_G away from it", ~towards)):
            print(f"{name} ({int(sel.sum())} grasps): median gap +y_G pad "
                  f"{np.nanmedian(c['left'][sel]) * mm:.1f} mm, "
                  f"-y_G pad {np.nanmedian(c['right'][sel]) * mm:.1f} mm")
        palm = c["palm"]
        print(f"palm within 0 / 1 / 2 mm of the object: {int((palm <= 0).sum())} / "
              f"{int((palm <= 0.001).sum())} / {int((palm <= 0.002).sum())} of {len(palm)} grasps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
