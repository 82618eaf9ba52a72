"""Does QD's score of a grasp, averaged over small perturbations of its pose, predict the physics
label better than the score at the pose itself?

A physics label is a majority over the grasp and 4 perturbed copies (up to 5 deg, 3 mm:
:func:`stack.evaluation.physics.perturbations`). A grasp that the detector likes at one pose
but not a few millimetres away may be one that fails. For each labelled grasp of one or more
``physics_eval`` runs (``RESULTS.detections.npz``, ``RESULTS.trials.jsonl``), this renders the
view again (``render_view`` of the object's mesh from the stored camera ``X_OC``; the objects
are remade from the run's config), scores the grasp and ``--jitters`` perturbed copies of it with
the default QD detector's :meth:`~stack.detection.qd.QDDetector.score` (the same distribution as
the trials, from a seed of its own, not the trials' poses), and prints the AUC of each score
against the physics label: the score at the pose, the mean and the minimum over the pose and
its copies. Also the AUC within the grasps the labeller called antipodal-negative and positive.

Usage: ``./venv-run python tools/gc_jitter_study.py docs/loop_pad/val_physics_default_s106.json
[more.json ...] [--jitters 8]``. A lead, not a result: it only reorders grasps the runs labelled.
"""
import argparse
from pathlib import Path

import numpy as np

from stack.detection.interface import Observation
from stack.detection.qd import make_qd_detector
from stack.evaluation.physics import perturbations, read_run
from stack.evaluation.physics_summary import method_name
from stack.geometry.grasp import Grasps
from stack.geometry.hand import default_hand
from stack.groundtruth.render import render_view


def auc(scores, labels) -> float:
    """The probability that a random positive outscores a random negative (ties count half)."""
    s, y = np.asarray(scores, float), np.asarray(labels, bool)
    pos, neg = s[y], s[~y]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    return float((pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="physics_eval results JSONs")
    parser.add_argument("--jitters", type=int, default=8, help="perturbed copies per grasp")
    parser.add_argument("--seed", type=int, default=12345, help="the copies' seed (not the trials')")
    args = parser.parse_args(argv)
    hand = default_hand()
    det = make_qd_detector("qd", hand=hand)
    rows = []   # (stored score, score here, mean, min, physics label, antipodal label)
    for results in args.results:
        cfg, d, records, objects = read_run(results)
        if method_name("qd", {"config": cfg}) != "qd":
            raise SystemExit(f"{results}: a run with other --qd-params or --weights; this study "
                             "scores with the default detector, so pass the default's runs")
        labels = {key: bool(r["result"]["label"]) for key, r in records.items()}
        clouds = {}
        for i, key in enumerate(d["key"]):
            if key not in labels or str(d["method"][i]) != "qd":
                continue
            o, v = int(d["object"][i]), int(d["view"][i])
            X_OC = np.asarray(d["X_OC"][i], float)
            if (o, v) not in clouds:
                clouds[(o, v)] = Observation(points_C=render_view(objects[o].mesh, X_OC).points_C, X_WC=None)
            X_CO = np.linalg.inv(X_OC)
            pose_CG = X_CO @ d["pose_OG"][i]
            rng = np.random.default_rng([args.seed, int(cfg["seed"]), o, v, int(d["rank"][i])])
            poses = np.stack([pose_CG] + perturbations(pose_CG, rng, args.jitters))
            s = det.score(clouds[(o, v)], Grasps(poses, np.zeros(len(poses)), np.zeros(len(poses)), "C"))
            rows.append((float(d["score"][i]), s[0], s.mean(), s.min(), labels[key], bool(d["antipodal"][i])))
    if not rows:
        raise SystemExit("no labelled QD grasp in these runs: pass physics_eval results whose "
                         ".trials.jsonl and .detections.npz lie beside them")
    r = np.array(rows, float)
    phys, anti = r[:, 4].astype(bool), r[:, 5].astype(bool)
    print(f"{len(r)} grasps, {int(phys.sum())} held; score here against the run's: "
          f"median |difference| {np.median(np.abs(r[:, 0] - r[:, 1])):.4f}")
    print(f"{'AUC against the physics label':>40} {'all':>6} {'antipodal-':>11} {'antipodal+':>11}")
    for name, col in (("score at the pose (the run's)", 0), ("score at the pose (here)", 1),
                      (f"mean over the pose and {args.jitters} copies", 2),
                      (f"min over the pose and {args.jitters} copies", 3)):
        print(f"{name:>40} {auc(r[:, col], phys):6.3f} {auc(r[~anti, col], phys[~anti]):11.3f} "
              f"{auc(r[anti, col], phys[anti]):11.3f}")
    print(f"{'antipodal label itself':>40} {auc(anti, phys):6.3f}")


if __name__ == "__main__":
    main()
