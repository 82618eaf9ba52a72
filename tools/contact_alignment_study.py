"""Does the cloud show a grasp's contacts facing its fingers, and does that predict physics?

For every labelled grasp of a physics run (``stack.physics_eval``'s ``RESULTS.detections.npz``
and trial store), re-renders its view, estimates the cloud's normals and computes, at the pose
the detector scored (``scored_OG``), the share of the closing-region points whose normals lie
within ``--angle`` deg of the closing axis (:func:`stack.detection.descriptors.aligned_fraction`,
what ``QDParams.contact_weight`` uses). On the object's mesh it also measures, at the labelled
pose, how far the true contacts' normals lie from the closing axis: per finger, the median
angle over the mesh points within 2 mm of that side's extreme closing-region point, the larger
of the two fingers' (printed as quartiles, held against failed).
Prints how well that share and GC's score separate held from failed grasps (AUC), and, per view,
the precision of the ``--keep`` best grasps ranked by GC alone and by GC scaled as
``QDParams.contact_weight`` scales it (a run with more grasps per view than it keeps, such as the
15 per view of a fine-tuning run, shows what the re-ranking would pick)::

    python tools/contact_alignment_study.py docs/physics/ft_close16/train_s11 --keep 5

Exploration only: it reads the runs' own files and changes nothing.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import trimesh

from stack.detection.descriptors import aligned_fraction, cloud_normals
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import PointGrid
from stack.groundtruth.render import render_view
from stack.objects import make_object_set
from stack.objects.sets import DATA_STREAM, LOOP_STREAM


def auc(fail, held) -> float:
    """P(a failed grasp's value > a held one's), ties half."""
    fail, held = np.asarray(fail, float), np.asarray(held, float)
    if not len(fail) or not len(held):
        return float("nan")
    return float((fail[:, None] > held[None]).mean() + 0.5 * (fail[:, None] == held[None]).mean())


def grasp_rows(prefix: str, angle: float) -> list[dict]:
    """One row per labelled grasp of the run ``prefix`` (its files ``prefix.*``)."""
    config = json.loads(Path(prefix + ".config.json").read_text())
    det = np.load(prefix + ".detections.npz")
    store = {}
    for line in Path(prefix + ".trials.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r.get("ok"):
            store[r["key"]] = r["result"]
    stream = DATA_STREAM if config.get("instances") == "train" else LOOP_STREAM
    objects = make_object_set(config["object_set"], config["objects"], config["seed"], stream=stream)
    hand = default_hand()
    views, surfaces, rows = {}, {}, []
    for i, key in enumerate(det["key"]):
        result = store.get(str(key))
        if result is None:
            continue
        o, v, X_OC = int(det["object"][i]), int(det["view"][i]), det["X_OC"][i]
        if (o, v) not in views:
            p = render_view(objects[o].mesh, X_OC).points_C
            p = p[np.isfinite(p).all(1)]
            grid = PointGrid.build(p)
            views[(o, v)] = (grid, cloud_normals(p, grid=grid))
        grid, normals = views[(o, v)]
        X_CG = np.linalg.inv(X_OC) @ det["scored_OG"][i]
        frac, _ = aligned_fraction(grid, normals, X_CG[None], hand, angle)
        if o not in surfaces:
            points, faces = trimesh.sample.sample_surface_even(objects[o].mesh, 40000, seed=0)
            surfaces[o] = (points, objects[o].mesh.face_normals[faces])
        outcomes = result["outcomes"]
        rows.append(dict(view=(o, v), category=str(det["category"][i]), rank=int(det["rank"][i]),
                         score=float(det["score"][i]), held=bool(result["label"]), fraction=float(frac[0]),
                         mesh_angle=mesh_contact_angle(*surfaces[o], det["pose_OG"][i], hand),
                         in_collision=max(set(outcomes), key=outcomes.count) == "starts_in_collision"))
    return rows


def mesh_contact_angle(points_O, normals_O, X_OG, hand) -> float:
    """The larger of the two fingers' median angle (deg) between the mesh's outward normals at
    its contact points and the direction the finger pushes (NaN without closing-region points)."""
    R, t = X_OG[:3, :3], X_OG[:3, 3]
    q, n = (points_O - t) @ R, normals_O @ R
    inside = ((np.abs(q[:, 0]) <= 0.5 * hand.hand_height) & (np.abs(q[:, 1]) <= 0.5 * hand.max_aperture)
              & (np.abs(q[:, 2]) <= 0.5 * hand.finger_depth))
    if inside.sum() < 2:
        return float("nan")
    q, n = q[inside], n[inside]
    left, right = q[:, 1] < q[:, 1].min() + 0.002, q[:, 1] > q[:, 1].max() - 0.002
    # the left finger pushes along +y_G onto a surface whose outward normal faces -y_G
    a_left = np.degrees(np.arccos(np.clip(-n[left, 1], -1.0, 1.0)))
    a_right = np.degrees(np.arccos(np.clip(n[right, 1], -1.0, 1.0)))
    return float(max(np.median(a_left), np.median(a_right)))


def precision_at(rows, key, keep: int) -> float:
    by_view: dict = {}
    for r in rows:
        by_view.setdefault(r["view"], []).append(r)
    picked = [r for v in by_view.values() for r in sorted(v, key=key)[:keep]]
    return sum(r["held"] for r in picked) / max(len(picked), 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="physics runs: the path of RESULTS.json without .json")
    ap.add_argument("--angle", type=float, default=25.0, help="deg from the closing axis (default 25)")
    ap.add_argument("--keep", type=int, default=5, help="grasps kept per view (default 5)")
    args = ap.parse_args(argv)
    for run in args.runs:
        rows = grasp_rows(run, args.angle)
        dropped = [r for r in rows if not r["in_collision"]]   # what the contacts can explain
        for name, rs in (("all", dropped), ("bowls", [r for r in dropped if r["category"] == "bowl"]),
                         ("others", [r for r in dropped if r["category"] != "bowl"])):
            f = [r for r in rs if not r["held"]]
            h = [r for r in rs if r["held"]]
            by_fraction = auc([-r["fraction"] for r in f], [-r["fraction"] for r in h])
            by_score = auc([-r["score"] for r in f], [-r["score"] for r in h])
            print(f"{run} {name}: {len(rs)} grasps ({len(f)} failed, not in collision); AUC of "
                  f"low aligned fraction {by_fraction:.3f}, of low GC score {by_score:.3f}")
            for label, group in (("held", h), ("failed", f)):
                a = [r["mesh_angle"] for r in group if np.isfinite(r["mesh_angle"])]
                if a:
                    q = np.percentile(a, [25, 50, 75])
                    print(f"    {label}: contact normals on the mesh {q[0]:.1f} / {q[1]:.1f} / "
                          f"{q[2]:.1f} deg from the closing axis (quartiles)")
        gc_only = precision_at(rows, lambda r: -r["score"], args.keep)
        print(f"  precision of the {args.keep} best per view: GC {gc_only:.4f}")
        for weight in (0.1, 0.2, 0.3, 0.5):
            for fraction in (0.05, 0.1):
                def key(r, w=weight, f0=fraction):
                    return -r["score"] * (1.0 - w * (1.0 - min(1.0, r["fraction"] / f0)))
                print(f"    contact_weight {weight}, contact_fraction {fraction}: "
                      f"{precision_at(rows, key, args.keep):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
