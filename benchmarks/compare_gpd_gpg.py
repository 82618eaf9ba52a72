"""How our GPD-style candidates (``stack.detection.gpd``) differ from GPG's, the original C++
generator of GPD, on the same clouds and at the same sample points.

Clouds: ``--scenes`` table scenes of 3 procedural objects each (``make_table_scene``; seeds from
``--seed``, instances drawn for this comparison alone), seen by the default camera (640 x 480,
58 deg, 0.56 m away, 27 deg tilt). In each, ``--samples`` points at least 1 cm above the table are
drawn once, and both generators search at exactly those points with the 2F-85's hand:

- ours: :class:`stack.detection.gpd.GPDCandidateGenerator` (8 orientations about the curvature
  axis, GPD's middle free placement, the 5 mm deepening), every candidate;
- GPG: :class:`stack.detection.gpg.GPGDetector` (``detect_at``), every candidate, unscored.

Each candidate is labelled by our ground truth on the object nearest to it
(:func:`stack.groundtruth.labels.label_grasps`: fingers and palm free of the object, antipodal
under soft contacts, mu 0.5), and is a negative when the open hand also meets the table's points.
Reported per generator: candidates, candidates per sample that has any, the share positive,
approach angles (from straight down in W, and from the camera's view ray), opening widths, the
share whose open hand meets the cloud (GPG's voxelised cloud is not ours), and for GPG how its
own antipodal labels (full / half) agree with ours. ``--plot`` draws the angle histograms.

Usage: python benchmarks/compare_gpd_gpg.py [--scenes 10] [--samples 100] [--seed 300]
       [--json out/compare_gpd_gpg.json] [--plot out/compare_gpd_gpg.png]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def angles_deg(poses_CG, X_WC):
    """(from straight down in W, from the camera's view ray) of each approach, degrees."""
    z_C = poses_CG[:, :3, 2]
    z_W = z_C @ X_WC[:3, :3].T
    down = np.degrees(np.arccos(np.clip(-z_W[:, 2], -1, 1)))
    ray = poses_CG[:, :3, 3] / np.linalg.norm(poses_CG[:, :3, 3], axis=1, keepdims=True)
    view = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", z_C, ray), -1, 1)))
    return down, view


def _deciles(a) -> list[float] | None:
    """The 10th, 50th and 90th percentiles, or None for nothing."""
    return [float(x) for x in np.percentile(a, [10, 50, 90])] if len(a) else None


def summary(rec: dict) -> dict:
    n = len(rec["labels"])
    lab = np.asarray(rec["labels"], bool)
    down, view, w = (np.asarray(rec[k]) for k in ("down", "view", "widths"))
    q = _deciles
    per_sample = float(np.mean(rec["per_sample"])) if rec["per_sample"] else 0.0
    return {"candidates": n, "per_sample_with_any": per_sample,
            "positive_share": float(lab.mean()) if n else None,
            "approach_from_down_deg_p10_50_90": q(down), "approach_from_view_ray_deg_p10_50_90": q(view),
            "share_within_30deg_of_down": float((down <= 30).mean()) if n else None,
            "width_m_p10_50_90": q(w),
            "hand_meets_cloud_share": float(np.mean(rec["collides"])) if n else None,
            "seconds": rec["seconds"]}


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--seed", type=int, default=300)
    parser.add_argument("--json", default="out/compare_gpd_gpg.json")
    parser.add_argument("--plot", default="out/compare_gpd_gpg.png")
    args = parser.parse_args()

    from stack.detection.gpd import GPDCandidateGenerator
    from stack.detection.gpg import GPGDetector, PeerUnavailable
    from stack.geometry.hand import default_hand
    from stack.geometry.hand_collision import hand_collides
    from stack.groundtruth.labels import label_grasps
    from stack.groundtruth.table_scene import make_table_scene
    from stack.objects import CATEGORIES, make_object

    hand = default_hand()
    try:
        gpg = GPGDetector(hand, max_grasps=None)
    except PeerUnavailable as e:
        sys.exit(f"compare_gpd_gpg: {e}")
    ours = GPDCandidateGenerator(hand, n_samples=10**6)
    recs = {k: {"labels": [], "down": [], "view": [], "widths": [], "collides": [], "per_sample": [],
                "seconds": 0.0} for k in ("ours", "gpg")}
    agree = {"full": [], "half": [], "none": []}
    cats = list(CATEGORIES)
    for s in range(args.seed, args.seed + args.scenes):
        rng = np.random.default_rng(s)
        objs = [make_object(cats[k], np.random.default_rng([s, i]))
                for i, k in enumerate(rng.choice(len(cats), 3, replace=False))]
        scene = make_table_scene(objs, seed=s)
        p = scene.render().points_C
        p = p[np.isfinite(p).all(axis=1)]
        height = p @ scene.X_WC[2, :3] + scene.X_WC[2, 3]
        table = p[height < 0.002]
        rows = np.sort(rng.choice(np.flatnonzero(height >= 0.01), args.samples, replace=False))
        mask = np.zeros(len(p), bool)
        mask[rows] = True
        t = time.perf_counter()
        g_ours = ours.generate(p, sample_mask=mask)
        recs["ours"]["seconds"] += time.perf_counter() - t
        t = time.perf_counter()
        g_gpg = gpg.detect_at(p, rows)
        recs["gpg"]["seconds"] += time.perf_counter() - t
        for key, g, sample_of in (("ours", g_ours, g_ours.info.get("sample_index")),
                                  ("gpg", g_gpg, None)):
            r = recs[key]
            if len(g) == 0:
                continue
            labels = np.zeros(len(g), bool)
            nearest = np.array([scene.nearest_object(X[:3, 3]) for X in g.poses])
            for i in np.unique(nearest):
                k = nearest == i
                labels[k] = label_grasps(scene.objects[i].mesh, scene.X_CO(i), g.poses[k], hand)
            labels &= ~hand_collides(table, g.poses, hand)
            down, view = angles_deg(g.poses, scene.X_WC)
            r["labels"] += labels.tolist()
            r["down"] += down.tolist()
            r["view"] += view.tolist()
            r["widths"] += g.widths.tolist()
            r["collides"] += hand_collides(p, g.poses, hand).tolist()
            if sample_of is None:      # GPG: which sample each came from, by its sample point
                _, sample_of = np.unique(np.round(g.info["sample_C"], 6), axis=0, return_inverse=True)
                full, half = g.info["gpg_full_antipodal"], g.info["gpg_half_antipodal"]
                agree["full"] += labels[full].tolist()
                agree["half"] += labels[half & ~full].tolist()
                agree["none"] += labels[~half].tolist()
            r["per_sample"].append(len(g) / len(np.unique(sample_of)))
    res = {"scenes": args.scenes, "samples_per_scene": args.samples, "seed": args.seed,
           "ours": summary(recs["ours"]), "gpg": summary(recs["gpg"]),
           "gpg_labels_vs_ours": {k: {"candidates": len(v),
                                      "positive_share": float(np.mean(v)) if v else None}
                                  for k, v in agree.items()}}
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"written: {args.json}")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        bins = np.linspace(0, 180, 37)
        for ax, key, title in ((axes[0], "down", "approach from straight down in W (deg)"),
                               (axes[1], "view", "approach from the camera's view ray (deg)")):
            for name, colour in (("ours", "tab:red"), ("gpg", "tab:brown")):
                lab = np.asarray(recs[name]["labels"], bool)
                a = np.asarray(recs[name][key])
                ax.hist(a, bins, histtype="step", color=colour, label=f"{name}: all ({len(a)})")
                ax.hist(a[lab], bins, color=colour, alpha=0.3, label=f"{name}: antipodal ({lab.sum()})")
            ax.set_xlabel(title)
            ax.set_ylabel("candidates")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"GPD-style candidates (ours) and GPG's, {args.scenes} table scenes x "
                     f"{args.samples} samples")
        fig.tight_layout()
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=110)
        print(f"written: {args.plot}")


if __name__ == "__main__":
    main()
