"""Physics precision of grasp detectors: detect on rendered views, label each grasp by physics.

    python -m stack.physics_eval --object-set bbbcm --detector qd,gpd [--objects 10] [--views 2]
        [--grasps 10] [--seed 1] [--workers 2 | --ray-address ADDRESS] [--qd-params YAML]
        [--results PATH] [--plots DIR]

Per object (``--objects`` new instances of the set, drawn with ``--seed`` from the robot
experiments' instance stream, never the training data's) and view (``--views`` cameras on a
0.5 m sphere, 640x480): each detector runs on the rendered cloud (timed), its ``--grasps`` best
grasps are labelled by the antipodal ground truth (:func:`stack.groundtruth.labels.label_grasps`) and by a
robust physics label (:func:`systems.physics_trial.robust_label`: the pose and
``--perturbations`` perturbed copies, each a trial in Drake, majority vote). The trials run as
tasks through :func:`stack.executor.tasks.run_tasks` (inline, a process pool with ``--workers``, or Ray
with ``--ray-address``); each finished label is appended to ``RESULTS.trials.jsonl`` (beside
``--results``, named after it) at once, so a killed run started again with the same arguments
resumes without repeating a trial. A grasp's key names the method, object, view, rank and a
hash of its pose, so a label never attaches to another grasp.

Reported per detector: physics precision (share of its grasps with a positive robust label),
the trials, seconds per detection, and the precision/DPS curve (grasps above a score threshold
per second of detection, against their precision, as the paper's Fig. 9); the agreement of the
antipodal and physics labels as a confusion matrix; per category precision. Results JSON with
``precision``, ``trials``, ``dps``, ``agreement``, ``methods``; PNG plots in ``--plots``.
Also the pose-by-pose agreement (each trial's own pose against its antipodal label), the hand
parts that started in collision, and every labelled grasp (for :mod:`stack.physics_report`,
which sums runs). ``--qd-params`` sets :class:`stack.detection.qd.QDParams` fields of the detectors
(e.g. ``'{standoff: 0.003}'``); it is part of the run's configuration. ``--instances train``
draws the objects from the training data's instance stream instead of the held-out one, for
physics labels to train on; every labelled grasp and its view are written to
``RESULTS.detections.npz`` (:func:`save_detections`), which :mod:`stack.finetune_gc` reads.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
from stack.io.files import atomic_write


# The first rule of "held" (until 2026-12-14): the object's centre within 3 cm of where it was
# in G when the fingers closed; an object that turns about the pads fails it. Reported beside
# the rule in use (systems.physics_trial.TrialConfig.held_distance) for comparison.
DRIFT_RULE_DISTANCE = 0.03


def physics_label_task(obj, X_OG, seed: int, config: dict, perturbations: int) -> dict:
    """One grasp's robust physics label (a task for the executor; JSON-able result)."""
    from systems.physics_trial import TrialConfig, robust_label

    lab = robust_label(obj, np.asarray(X_OG, float), np.random.default_rng(seed), count=perturbations,
                       config=TrialConfig(**config))
    return {"label": bool(lab.label), "successes": lab.successes,
            "outcomes": [t.outcome for t in lab.trials],
            "trial_wall_s": [t.wall_s for t in lab.trials], "messages": [t.message for t in lab.trials if t.message],
            "colliding_parts": [t.colliding_part for t in lab.trials],
            # the end state, so other rules of "held" can be applied to the same trials
            "drifts": [t.drift for t in lab.trials], "distance_gains": [t.distance_gain for t in lab.trials],
            "held_rule": "distance_gain <= held_distance"}


@dataclasses.dataclass
class Detection:
    method: str
    obj_index: int
    view: int
    category: str
    seconds: float
    scores: np.ndarray
    poses_OG: np.ndarray
    antipodal: np.ndarray
    # the camera of the view (the cloud is render_view(mesh, X_OC)), and each grasp's pose as
    # its score was given (QD's pushed pose, before QDParams.standoff moved it back): what
    # stack.finetune_gc rebuilds GC's images from
    X_OC: np.ndarray | None = None
    scored_OG: np.ndarray | None = None


def parse_qd_params(text: str):
    """``--qd-params``: a yaml mapping of :class:`stack.detection.qd.QDParams` fields, e.g.
    ``{standoff: 0.003}``; an unknown field or a bad value is a ValueError naming it."""
    import dataclasses as dc

    import yaml

    from stack.detection.qd import QDParams

    data = yaml.safe_load(text or "{}") or {}
    if not isinstance(data, dict):
        raise ValueError(f"--qd-params must be a yaml mapping, got {text!r}")
    names = {f.name for f in dc.fields(QDParams)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"--qd-params: unknown field(s) {unknown}; QDParams has {sorted(names)}")
    params = QDParams(**data)
    params.validate()
    return params


def detect_all(objects, methods, views: int, grasps: int, seed: int, hand, progress=True,
               params=None, weights_dir=None) -> list[Detection]:
    """Renders each object's views and runs every method on each (interleaved, timed);
    ``params``: the detectors' :class:`stack.detection.qd.QDParams` (default: the defaults);
    ``weights_dir``: a folder with ``rot.pt`` and ``gc.pt`` (default: the shipped weights)."""
    from tqdm import tqdm

    from stack.detection.interface import Observation
    from stack.groundtruth.labels import label_grasps
    from stack.detection.qd import make_qd_detector
    from stack.groundtruth.render import RenderError, render_view, view_poses

    detectors = {m: make_qd_detector(m, hand=hand, seed=seed, params=params, weights_dir=weights_dir)
                 for m in methods}
    out = []
    for i, obj in enumerate(tqdm(objects, desc="detect", unit="object", disable=not progress, file=sys.stderr)):
        for v, X_OC in enumerate(view_poses(views, rng=np.random.default_rng([seed, 21, i]))):
            try:
                view = render_view(obj.mesh, X_OC)
            except RenderError:
                continue
            for m, det in detectors.items():
                t0 = time.perf_counter()
                g = det.detect(Observation(points_C=view.points_C, X_WC=None))
                seconds = time.perf_counter() - t0
                g = g.subset(np.arange(min(grasps, len(g))))
                labels = (label_grasps(obj.mesh, view.X_CO, g.poses, hand) if len(g) else np.zeros(0, bool))
                poses_OG = np.einsum("ij,njk->nik", X_OC, g.poses)
                scored_OG = poses_OG.copy()
                if m != "gpd" and det.params.standoff > 0:   # QD moved its hands back after scoring
                    scored_OG[:, :3, 3] += det.params.standoff * scored_OG[:, :3, 2]
                out.append(Detection(m, i, v, obj.category, seconds, np.asarray(g.scores, float),
                                     poses_OG, np.asarray(labels, bool), np.asarray(X_OC, float), scored_OG))
    return out


def precision_dps(scores, labels, seconds_total: float, thresholds=None):
    """(thresholds, precision, DPS): grasps scoring at least each threshold, their precision and
    their count per second of detection."""
    scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
    thresholds = np.unique(np.r_[scores, 0.0])[::-1] if thresholds is None else np.asarray(thresholds)
    prec, dps = [], []
    for t in thresholds:
        m = scores >= t
        prec.append(float(labels[m].mean()) if m.any() else float("nan"))
        dps.append(float(m.sum() / seconds_total) if seconds_total > 0 else float("nan"))
    return thresholds, np.array(prec), np.array(dps)


def label_seed(seed: int, obj_index: int, view: int, g: int) -> int:
    """The seed of the robust label (its perturbations) of the grasp at rank ``g`` of a view."""
    return int(np.random.SeedSequence([seed, obj_index, view, g]).generate_state(1)[0])


def task_seed(seed: int, d: Detection, g: int) -> int:
    """The seed of grasp ``g`` of detection ``d``'s robust label (:func:`label_seed`)."""
    return label_seed(seed, d.obj_index, d.view, g)


def run_files(results) -> dict[str, Path]:
    """The files of a run beside its results JSON ``RESULTS.json``: ``config``
    (``RESULTS.config.json``), ``trials`` (``RESULTS.trials.jsonl``), ``detections``
    (``RESULTS.detections.npz``)."""
    results = Path(results)
    return {k: results.with_name(results.stem + suffix)
            for k, suffix in (("config", ".config.json"), ("trials", ".trials.jsonl"),
                              ("detections", ".detections.npz"))}


def pose_agreement(detections, store, objects, seed: int, perturbations: int, hand) -> dict:
    """Antipodal label against the single trial, pose by pose: each grasp's own pose and its
    ``perturbations`` perturbed copies (regenerated from the label's seed, as the trials had
    them) are each labelled by :func:`stack.groundtruth.labels.label_grasps` and compared with that pose's
    trial outcome. Also split by method, and the trial outcomes of antipodal positives."""
    from stack.groundtruth.labels import label_grasps
    from systems.physics_trial import perturbations as perturb

    conf = {"antipodal+_physics+": 0, "antipodal+_physics-": 0, "antipodal-_physics+": 0, "antipodal-_physics-": 0}
    by_method: dict[str, dict] = {}
    outcomes_of_positive: dict[str, int] = {}
    for d in detections:
        mesh = objects[d.obj_index].mesh
        for g in range(len(d.scores)):
            rec = store.get(_key(d, g))
            if rec is None or not rec.get("ok"):
                continue
            outcomes = rec["result"]["outcomes"]
            poses = [d.poses_OG[g]] + perturb(d.poses_OG[g], np.random.default_rng(task_seed(seed, d, g)),
                                              perturbations)
            if len(poses) != len(outcomes):
                continue  # a record of another --perturbations (refused by main; kept safe here)
            anti = label_grasps(mesh, np.eye(4), np.stack(poses), hand)
            m = by_method.setdefault(d.method, dict.fromkeys(conf, 0))
            for a, o in zip(anti, outcomes):
                k = f"antipodal{'+' if a else '-'}_physics{'+' if o == 'held' else '-'}"
                conf[k] += 1
                m[k] += 1
                if a:
                    outcomes_of_positive[o] = outcomes_of_positive.get(o, 0) + 1

    def rate(c):
        n = sum(c.values())
        return {**c, "poses": n,
                "agreement_rate": (c["antipodal+_physics+"] + c["antipodal-_physics-"]) / n if n else None}

    return {**rate(conf), "per_method": {m: rate(c) for m, c in by_method.items()},
            "trial_outcomes_of_antipodal_positives": outcomes_of_positive}


def summarize(detections, store, methods, *, objects=None, seed=None, perturbations=None, hand=None) -> dict:
    """The results of this run's grasps (records of other runs in the same store are ignored).
    With ``objects``, ``seed``, ``perturbations`` and ``hand``, also the pose-by-pose agreement
    (:func:`pose_agreement`)."""
    methods_out, all_a, all_p = {}, [], []
    for m in methods:
        ds = [d for d in detections if d.method == m]
        scores, labels, anti, cats = [], [], [], []
        drift_rule = []   # the robust label had "held" been "the centre moved <= 3 cm in G" (stricter)
        n_missing = 0
        for d in ds:
            for g in range(len(d.scores)):
                rec = store.get(_key(d, g))
                if rec is None or not rec.get("ok"):
                    n_missing += 1
                    continue
                scores.append(d.scores[g])
                labels.append(rec["result"]["label"])
                if "drifts" in rec["result"]:
                    held = [o == "held" and dr <= DRIFT_RULE_DISTANCE
                            for o, dr in zip(rec["result"]["outcomes"], rec["result"]["drifts"])]
                    drift_rule.append(2 * sum(held) > len(held))
                anti.append(bool(d.antipodal[g]))
                cats.append(d.category)
        seconds = float(sum(d.seconds for d in ds))
        labels_a = np.array(labels, bool)
        th, prec, dps = precision_dps(scores, labels_a, seconds)
        per_cat = {c: float(np.mean([lab for lab, cc in zip(labels, cats) if cc == c]))
                   for c in sorted(set(cats))}
        methods_out[m] = {
            "precision": float(labels_a.mean()) if len(labels_a) else None,
            "antipodal_precision": float(np.mean(anti)) if anti else None,
            "grasps_labelled": int(len(labels_a)), "not_labelled": n_missing, "views": len(ds),
            "seconds_per_view": seconds / len(ds) if ds else None,
            "dps": float(len(labels_a) / seconds) if seconds > 0 else None,
            "curve": {"threshold": th.tolist(), "precision": prec.tolist(), "dps": dps.tolist()},
            "per_category_precision": per_cat,
            "precision_drift_rule": (float(np.mean(drift_rule)) if drift_rule and len(drift_rule) == len(labels)
                                     else None),
            "seconds": seconds,
            # every labelled grasp (for curves over several runs: stack.physics_report)
            "grasps": [{"score": float(sc), "physics": bool(lab), "antipodal": bool(an), "category": c}
                       for sc, lab, an, c in zip(scores, labels, anti, cats)],
        }
        all_a += anti
        all_p += labels
    a, p = np.array(all_a, bool), np.array(all_p, bool)
    agreement = {"antipodal+_physics+": int((a & p).sum()), "antipodal+_physics-": int((a & ~p).sum()),
                 "antipodal-_physics+": int((~a & p).sum()), "antipodal-_physics-": int((~a & ~p).sum()),
                 "agreement_rate": float((a == p).mean()) if len(a) else None, "grasps": int(len(a))}
    mine = {_key(d, g) for d in detections for g in range(len(d.scores))}
    records = [r for r in store.records() if r["key"] in mine]
    trials = [r for r in records if r.get("ok")]
    outcomes: dict[str, int] = {}
    walls = []
    parts: dict[str, int] = {}
    for r in trials:
        for o in r["result"]["outcomes"]:
            outcomes[o] = outcomes.get(o, 0) + 1
        walls += r["result"]["trial_wall_s"]
        for part in r["result"].get("colliding_parts", []):
            if part:
                parts[part] = parts.get(part, 0) + 1
    return {"precision": {m: v["precision"] for m, v in methods_out.items()},
            "dps": {m: v["dps"] for m, v in methods_out.items()},
            "trials": int(sum(len(r["result"]["outcomes"]) for r in trials)),
            "labels": len(trials), "failed_tasks": [r for r in records if not r.get("ok")],
            "trial_outcomes": outcomes,
            "trial_wall_s": {"median": float(np.median(walls)) if walls else None,
                             "max": float(np.max(walls)) if walls else None},
            "starts_in_collision_by_part": parts,
            "agreement": agreement,
            "pose_agreement": (pose_agreement(detections, store, objects, seed, perturbations, hand)
                               if objects is not None else None),
            "methods": methods_out}


def save_detections(detections, path) -> None:
    """Every labelled grasp of a run, with its view, in one ``.npz`` (one row per grasp):
    ``key`` (its key in the trial store), ``method``, ``object``, ``view``, ``rank``,
    ``category``, ``score``, ``antipodal``, ``pose_OG`` (the labelled pose), ``scored_OG`` (the
    pose the detector scored), ``X_OC`` (the view's camera)."""
    rows = [(d, g) for d in detections for g in range(len(d.scores))]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: np.savez(f, key=np.array([_key(d, g) for d, g in rows], dtype=str),
             method=np.array([d.method for d, _ in rows], dtype=str),
             object=np.array([d.obj_index for d, _ in rows], np.int32),
             view=np.array([d.view for d, _ in rows], np.int32),
             rank=np.array([g for _, g in rows], np.int32),
             category=np.array([d.category for d, _ in rows], dtype=str),
             score=np.array([d.scores[g] for d, g in rows], float),
             antipodal=np.array([d.antipodal[g] for d, g in rows], bool),
             pose_OG=np.array([d.poses_OG[g] for d, g in rows], float).reshape(-1, 4, 4),
             scored_OG=np.array([d.scored_OG[g] for d, g in rows], float).reshape(-1, 4, 4),
             X_OC=np.array([d.X_OC for d, _ in rows], float).reshape(-1, 4, 4)))


def run_command(config: dict, detectors, results: str) -> str:
    """The ``python -m stack.physics_eval`` command of a run's recorded configuration (its
    ``RESULTS.config.json``) and detectors (for provenance: what made a set of physics labels)."""
    import dataclasses as dc

    from stack.detection.qd import QDParams

    flags = [("objects", "--objects"), ("views", "--views"), ("grasps", "--grasps"),
             ("perturbations", "--perturbations"), ("shake_cycles", "--shake-cycles"), ("seed", "--seed")]
    parts = [f"--object-set {config['object_set']}", f"--detector {','.join(detectors)}"]
    if config.get("instances", "test") != "test":
        parts.append(f"--instances {config['instances']}")
    parts += [f"{flag} {config[k]}" for k, flag in flags if k in config]
    defaults = dc.asdict(QDParams())
    changed = {k: v for k, v in (config.get("qd_params") or {}).items() if defaults.get(k) != v}
    if changed:
        # JSON values are YAML (null, true, numbers), so parse_qd_params reads them back
        parts.append("--qd-params '{" + ", ".join(f"{k}: {json.dumps(v)}" for k, v in sorted(changed.items())) + "}'")
    if config.get("weights"):
        parts.append(f"--weights {config['weights']['folder']}")
    return "python -m stack.physics_eval " + " ".join(parts) + f" --results {results}"


def _key(d: Detection, g: int) -> str:
    import hashlib

    pose = hashlib.sha1(np.round(d.poses_OG[g], 5).tobytes()).hexdigest()[:10]
    return f"{d.method}/o{d.obj_index}/v{d.view}/g{g}/{pose}"


def plot(results: dict, plots_dir: str | Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plots_dir = Path(plots_dir)
    plots_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for m, v in results["methods"].items():
        c = v["curve"]
        ax.plot(c["dps"], c["precision"], label=f"{m} (precision {v['precision']:.2f})" if v["precision"] is not None else m)
    ax.set_xscale("log")
    ax.set_xlabel("grasps detected per second (score above threshold)")
    ax.set_ylabel("physics precision")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("physics precision / DPS")
    fig.tight_layout()
    p1 = plots_dir / "physics_pdps.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)
    ag = results["agreement"]
    fig, ax = plt.subplots(figsize=(4, 3.6))
    mat = np.array([[ag["antipodal+_physics+"], ag["antipodal+_physics-"]],
                    [ag["antipodal-_physics+"], ag["antipodal-_physics-"]]])
    ax.imshow(mat, cmap="Blues")
    for (r, c), n in np.ndenumerate(mat):
        ax.text(c, r, str(n), ha="center", va="center")
    ax.set_xticks([0, 1], ["physics +", "physics -"])
    ax.set_yticks([0, 1], ["antipodal +", "antipodal -"])
    rate = ag["agreement_rate"]
    ax.set_title(f"label agreement {100 * rate:.0f} %" if rate is not None else "label agreement")
    fig.tight_layout()
    p2 = plots_dir / "physics_agreement.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [str(p1), str(p2)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--object-set", default="bbbcm", help="a named set (default bbbcm) or a folder of meshes")
    parser.add_argument("--detector", default="qd,gpd", help="comma-separated: qd, qd-rot, qd-gc, gpd (default qd,gpd)")
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--instances", choices=("test", "train"), default="test",
                        help="test: the robot experiments' held-out instances (default); train: the training "
                             "data's instance stream (for physics labels to train on, stack.finetune_gc)")
    parser.add_argument("--views", type=int, default=2)
    parser.add_argument("--grasps", type=int, default=10, help="best grasps labelled per view and detector")
    parser.add_argument("--perturbations", type=int, default=4)
    parser.add_argument("--shake-cycles", type=int, default=4, help="cycles of each shake (4 + 4 at 1 Hz: 8 s)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--ray-address", default=None, help="run the trials on this Ray cluster ('auto' or HOST:PORT)")
    parser.add_argument("--results", default="out/physics_eval/results.json")
    parser.add_argument("--plots", default=None, help="folder for the PNG plots")
    parser.add_argument("--qd-params", default="{}",
                        help="yaml of QDParams fields for the detectors, e.g. '{standoff: 0.003}'")
    parser.add_argument("--weights", default=None,
                        help="folder with rot.pt and gc.pt for the detectors (default: the shipped models/qd)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)
    from stack.executor.tasks import ResultStore, run_tasks
    from stack.geometry.hand import default_hand
    from stack.objects import make_object_set
    from stack.objects.sets import DATA_STREAM, LOOP_STREAM
    from stack.detection.qd import MODES, QDParams, make_qd_detector
    from stack.io.files import write_json
    from stack.objects.sets import check_object_set

    methods = [m.strip() for m in args.detector.split(",") if m.strip()]
    bad = [m for m in methods if m not in MODES + ("gpd",)]
    if bad or not methods:
        print(f"error: unknown detector(s) {bad or args.detector!r}; choose from {', '.join(MODES + ('gpd',))}",
              file=sys.stderr)
        return 2
    if min(args.objects, args.views, args.grasps) < 1 or args.perturbations < 0 or args.shake_cycles < 0:
        print("error: --objects, --views and --grasps must be >= 1; --perturbations, --shake-cycles >= 0",
              file=sys.stderr)
        return 2
    hand = default_hand()
    try:
        check_object_set(args.object_set)
        qd_params = parse_qd_params(args.qd_params)
        for m in methods:   # weights made for another hand or input fail here, before any work
            make_qd_detector(m, hand=hand, params=qd_params, weights_dir=args.weights)
    except (ValueError, TypeError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    objects = make_object_set(args.object_set, args.objects, args.seed,
                              stream=LOOP_STREAM if args.instances == "test" else DATA_STREAM)
    detections = detect_all(objects, methods, args.views, args.grasps, args.seed, hand, progress=not args.quiet,
                            params=qd_params, weights_dir=args.weights)
    results_path = Path(args.results)
    files = run_files(results_path)
    store = ResultStore(files["trials"])
    config = {"shake_cycles_z": args.shake_cycles, "shake_cycles_rot": args.shake_cycles}
    tasks = [(_key(d, g), (objects[d.obj_index], d.poses_OG[g], task_seed(args.seed, d, g), config, args.perturbations))
             for d in detections for g in range(len(d.scores))]
    # the key names the grasp; the config is part of the run: refuse to mix two configs in one store
    meta_path = files["config"]
    meta = {"object_set": args.object_set, "objects": args.objects, "views": args.views, "grasps": args.grasps,
            "perturbations": args.perturbations, "shake_cycles": args.shake_cycles, "seed": args.seed,
            "held_rule": "distance_gain"}
    if qd_params != QDParams():  # recorded when any field differs from the defaults
        meta["qd_params"] = dataclasses.asdict(qd_params)
    if args.instances != "test":
        meta["instances"] = args.instances
    if args.weights is not None:   # the networks are part of the run (their checksums)
        import hashlib

        meta["weights"] = {"folder": str(args.weights),
                           **{n: hashlib.sha256((Path(args.weights) / n).read_bytes()).hexdigest()
                              for n in ("rot.pt", "gc.pt") if (Path(args.weights) / n).is_file()}}
    if meta_path.exists() and len(store) and json.loads(meta_path.read_text()) != meta:
        print(f"error: {store.path} holds trials of another configuration ({meta_path}); pass another --results",
              file=sys.stderr)
        return 2
    meta_path.parent.mkdir(parents=True, exist_ok=True)
    meta_path.write_text(json.dumps(meta, indent=1))
    save_detections(detections, files["detections"])
    counts = run_tasks(physics_label_task, tasks, store, workers=args.workers, ray_address=args.ray_address,
                       progress=not args.quiet, desc="physics labels", unit="label", task_timeout=600)
    results = summarize(detections, store, methods, objects=objects, seed=args.seed,
                        perturbations=args.perturbations, hand=hand)
    results.update(config=meta, detectors=methods, executor=counts)
    write_json(results, str(results_path))
    print(f"physics precision on {args.objects} {args.object_set} objects x {args.views} views, "
          f"{args.grasps} best grasps each ({results['trials']} trials; {counts['skipped']} labels from before)")
    for m, v in results["methods"].items():
        p = "n/a" if v["precision"] is None else f"{v['precision']:.3f}"
        a = "n/a" if v["antipodal_precision"] is None else f"{v['antipodal_precision']:.3f}"
        spv = "n/a" if v["seconds_per_view"] is None else f"{v['seconds_per_view']:.3f}"
        dr = "" if v["precision_drift_rule"] is None else f"; {v['precision_drift_rule']:.3f} by the 3 cm drift rule"
        print(f"  {m:>6}: precision {p} (antipodal {a}) over {v['grasps_labelled']} grasps, {spv} s per view{dr}")
    ag = results["agreement"]
    print(f"  agreement antipodal/physics: {ag['agreement_rate']}, confusion {ag}")
    pa = results["pose_agreement"]
    print(f"  pose by pose ({pa['poses']} poses: each grasp and its perturbations): {pa['agreement_rate']}, "
          f"antipodal+ trials ended {pa['trial_outcomes_of_antipodal_positives']}")
    print(f"  trial wall time median {results['trial_wall_s']['median']} s; outcomes {results['trial_outcomes']}")
    if args.plots:
        for p in plot(results, args.plots):
            print(f"plot: {p}")
    print(f"results: {results_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
