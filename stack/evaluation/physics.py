"""Physics precision of grasp detectors: detect on rendered views, label each grasp by physics
(the library of ``python -m stack.physics_eval``).

Per object (``objects`` new instances of the set, drawn with ``seed`` from the robot
experiments' instance stream, never the training data's) and view (``views`` cameras on a
0.5 m sphere, 640x480): each detector runs on the rendered cloud (timed, :func:`detect_all`), its
``grasps`` best grasps are labelled by the antipodal ground truth
(:func:`stack.groundtruth.labels.label_grasps`) and by a robust physics label: the pose and
``perturbations`` perturbed copies (:func:`perturbations`), each a trial in Drake, majority vote.
The trial is the label task :func:`run_physics_eval` is given (the command passes
:func:`systems.physics_trial.robust_label_task`; this module never imports a simulator). The
trials run as tasks through :func:`stack.executor.tasks.run_tasks`; each finished label is
appended to ``RESULTS.trials.jsonl`` (:func:`run_files`) at once, so a killed run started again
with the same arguments resumes without repeating a trial. A grasp's key (:func:`grasp_key`)
names the method, object, view, rank and a hash of its pose, so a label never attaches to
another grasp.

:func:`summarize_physics` gives per detector the physics precision (share of its grasps with a positive
robust label), the trials, seconds per detection and the precision/DPS curve (grasps above a
score threshold per second of detection, against their precision, as the paper's Fig. 9); the
agreement of the antipodal and physics labels as a confusion matrix, and pose by pose
(:func:`pose_agreement`); per category precision; the hand parts that started in collision;
and every labelled grasp (for :mod:`stack.evaluation.physics_summary`, which sums runs).
:func:`save_detections` writes every labelled grasp and its view to ``RESULTS.detections.npz``,
which :mod:`stack.learning.finetune` reads.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from stack.detection.interface import Observation
from stack.detection.qd import MODES, QDParams, make_qd_detector
from stack.evaluation.metrics import precision_dps, score_thresholds
from stack.evaluation.physics_summary import failures_text
from stack.executor.tasks import ResultStore, read_records, run_tasks
from stack.geometry.hand import default_hand
from stack.groundtruth.labels import label_grasps
from stack.groundtruth.render import RenderError, render_view, view_poses
from stack.io.files import atomic_write, file_sha256, write_json
from stack.objects import make_object_set
from stack.objects.sets import DATA_STREAM, LOOP_STREAM

#: The detectors a run can compare.
DETECTORS = MODES + ("gpd",)

# The first rule of "held" (until 2026-12-14): the object's centre within 3 cm of where it was
# in G when the fingers closed; an object that turns about the pads fails it. Reported beside
# the rule in use (systems.physics_trial.TrialConfig.held_distance) for comparison.
DRIFT_RULE_DISTANCE = 0.03


class PhysicsEvalError(ValueError):
    """A run that cannot go on; the message says why and what to do."""


def perturbations(X_OG: np.ndarray, rng: np.random.Generator, count: int = 4, *,
                  max_rotation_deg: float = 5.0, max_translation: float = 0.003) -> list[np.ndarray]:
    """``count`` copies of the grasp, each turned by up to ``max_rotation_deg`` about a random
    axis through G's origin and moved by up to ``max_translation`` in a random direction."""
    out = []
    for _ in range(count):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.radians(rng.uniform(0.0, max_rotation_deg))
        d = rng.normal(size=3)
        d *= rng.uniform(0.0, max_translation) / np.linalg.norm(d)
        X = np.array(X_OG, float)
        X[:3, 3] = X[:3, 3] + X[:3, :3] @ d
        X[:3, :3] = X[:3, :3] @ Rotation.from_rotvec(angle * axis).as_matrix()
        out.append(X)
    return out


@dataclasses.dataclass
class ViewGrasps:
    """The best grasps of one detector on one rendered view, with their antipodal labels."""

    method: str
    obj_index: int
    view: int
    category: str
    seconds: float
    scores: np.ndarray
    poses_OG: np.ndarray
    antipodal: np.ndarray
    # the camera of the view (the cloud is render_view(mesh, X_OC)), and each grasp's pose as
    # its score was given (QD's pushed pose, before QDParams.center and standoff moved it): what
    # stack.learning.finetune rebuilds GC's images from
    X_OC: np.ndarray | None = None
    scored_OG: np.ndarray | None = None


def parse_detectors(text: str) -> list[str]:
    """``--detector``: comma-separated names of :data:`DETECTORS`; ValueError naming unknown ones."""
    methods = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in methods if m not in DETECTORS]
    if bad or not methods:
        raise ValueError(f"unknown detector(s) {bad or text!r}; choose from {', '.join(DETECTORS)}")
    return methods


def parse_qd_params(text: str):
    """``--qd-params``: a yaml mapping of :class:`stack.detection.qd.QDParams` fields, e.g.
    ``{standoff: 0.003}``; an unknown field or a bad value is a ValueError naming it."""
    data = yaml.safe_load(text or "{}") or {}
    if not isinstance(data, dict):
        raise ValueError(f"--qd-params must be a yaml mapping, got {text!r}")
    names = {f.name for f in dataclasses.fields(QDParams)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"--qd-params: unknown field(s) {unknown}; QDParams has {sorted(names)}")
    params = QDParams(**data)
    params.validate()
    return params


def check_detectors(methods, params: QDParams, weights_dir=None) -> None:
    """Loads each detector once, so that weights made for another hand or input fail before any
    work (:class:`stack.detection.networks.WeightsError`, a ValueError)."""
    hand = default_hand()
    for m in methods:
        make_qd_detector(m, hand=hand, params=params, weights_dir=weights_dir)


def detect_all(objects, methods, views: int, grasps: int, seed: int, hand, progress=True,
               params=None, weights_dir=None) -> list[ViewGrasps]:
    """Renders each object's views and runs every method on each (interleaved, timed);
    ``params``: the detectors' :class:`stack.detection.qd.QDParams` (default: the defaults);
    ``weights_dir``: a folder with ``rot.pt`` and ``gc.pt`` (default: the shipped weights)."""
    detectors = {m: make_qd_detector(m, hand=hand, seed=seed, params=params, weights_dir=weights_dir)
                 for m in methods}
    out = []
    for i, obj in enumerate(tqdm(objects, desc="detect", unit="object", disable=not progress,
                                 file=sys.stderr)):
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
                scored_OG = np.einsum("ij,njk->nik", X_OC, g.scored_poses())
                out.append(ViewGrasps(m, i, v, obj.category, seconds, np.asarray(g.scores, float),
                                      poses_OG, np.asarray(labels, bool), np.asarray(X_OC, float), scored_OG))
    return out


def label_seed(seed: int, obj_index: int, view: int, g: int) -> int:
    """The seed of the robust label (its perturbations) of the grasp at rank ``g`` of a view."""
    return int(np.random.SeedSequence([seed, obj_index, view, g]).generate_state(1)[0])


def task_seed(seed: int, d: ViewGrasps, g: int) -> int:
    """The seed of the robust label of grasp ``g`` of ``d`` (:func:`label_seed`)."""
    return label_seed(seed, d.obj_index, d.view, g)


def run_files(results) -> dict[str, Path]:
    """The files of a run beside its results JSON ``RESULTS.json``: ``config``
    (``RESULTS.config.json``), ``trials`` (``RESULTS.trials.jsonl``), ``detections``
    (``RESULTS.detections.npz``)."""
    results = Path(results)
    return {k: results.with_name(results.stem + suffix)
            for k, suffix in (("config", ".config.json"), ("trials", ".trials.jsonl"),
                              ("detections", ".detections.npz"))}


def run_objects(object_set: str, objects: int, seed: int, instances: str = "test") -> list:
    """The objects of a run: ``objects`` instances of ``object_set`` drawn with ``seed`` from the
    loop's held-out stream (``instances`` "test") or the training data's ("train")."""
    stream = LOOP_STREAM if instances == "test" else DATA_STREAM
    return make_object_set(object_set, objects, seed, stream=stream)


def read_run(results) -> tuple[dict, dict, dict, list]:
    """A run's files beside its results JSON (:func:`run_files`), read only: ``(config,
    detections (arrays by field), finished trial records by key, objects)``; a line cut by a
    kill and a task that failed are left out of the records, and the objects are remade from
    the config (:func:`run_objects`)."""
    files = run_files(results)
    cfg = json.loads(files["config"].read_text())
    with np.load(files["detections"], allow_pickle=False) as d:
        det = {k: d[k] for k in d.files}
    records = {k: r for k, r in read_records(files["trials"])[0].items() if r.get("ok")}
    objects = run_objects(cfg["object_set"], cfg["objects"], cfg["seed"], cfg.get("instances", "test"))
    return cfg, det, records, objects


def grasp_key(d: ViewGrasps, g: int) -> str:
    """The key of grasp ``g`` of ``d`` in the trial store: method, object, view, rank, pose hash."""
    pose = hashlib.sha1(np.round(d.poses_OG[g], 5).tobytes()).hexdigest()[:10]
    return f"{d.method}/o{d.obj_index}/v{d.view}/g{g}/{pose}"


def pose_agreement(detections, store, objects, seed: int, count: int, hand) -> dict:
    """Antipodal label against the single trial, pose by pose: each grasp's own pose and its
    ``count`` perturbed copies (regenerated from the label's seed, as the trials had
    them) are each labelled by :func:`stack.groundtruth.labels.label_grasps` and compared with that pose's
    trial outcome. Also split by method, and the trial outcomes of antipodal positives."""
    conf = {"antipodal+_physics+": 0, "antipodal+_physics-": 0, "antipodal-_physics+": 0,
            "antipodal-_physics-": 0}
    by_method: dict[str, dict] = {}
    outcomes_of_positive: dict[str, int] = {}
    for d in detections:
        mesh = objects[d.obj_index].mesh
        for g in range(len(d.scores)):
            rec = store.get(grasp_key(d, g))
            if rec is None or not rec.get("ok"):
                continue
            outcomes = rec["result"]["outcomes"]
            poses = [d.poses_OG[g]] + perturbations(d.poses_OG[g],
                                                    np.random.default_rng(task_seed(seed, d, g)), count)
            if len(poses) != len(outcomes):
                continue  # a record of another --perturbations (refused by run_physics_eval; kept safe here)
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


#: the classes of a failed grasp in the failure map, in the order that breaks a tie
FAILURE_CLASSES = ("dropped", "starts_in_collision", "diverged")


def failure_class(result: dict) -> str:
    """A labelled grasp's class in the failure map: "held" (its robust label is positive), else
    the outcome most of its trials that did not hold ended in (one of :data:`FAILURE_CLASSES`; a
    tie goes to the first of them, so "dropped" when none did)."""
    if result["label"]:
        return "held"
    out = [o for o in result["outcomes"] if o != "held"]
    return max(FAILURE_CLASSES, key=lambda c: (out.count(c), -FAILURE_CLASSES.index(c)))


def summarize_physics(detections, store, methods, *, objects=None, seed=None, perturbations=None,
                      hand=None) -> dict:
    """The results of this run's grasps (records of other runs in the same store are ignored).
    With ``objects``, ``seed``, ``perturbations`` and ``hand``, also the pose-by-pose agreement
    (:func:`pose_agreement`)."""
    methods_out, all_a, all_p = {}, [], []
    for m in methods:
        ds = [d for d in detections if d.method == m]
        scores, labels, anti, cats = [], [], [], []
        fmap: dict[str, dict[str, int]] = {}   # category -> failure class -> grasps
        drift_rule = []   # the robust label had "held" been "the centre moved <= 3 cm in G" (stricter)
        n_missing = 0
        for d in ds:
            for g in range(len(d.scores)):
                rec = store.get(grasp_key(d, g))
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
                per = fmap.setdefault(d.category, {})
                cls = failure_class(rec["result"])
                per[cls] = per.get(cls, 0) + 1
        seconds = float(sum(d.seconds for d in ds))
        labels_a = np.array(labels, bool)
        th, prec, dps = precision_dps(scores, labels_a, seconds, thresholds=score_thresholds(scores))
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
            # per category, the grasps that held or failed, by how (failure_class)
            "failure_map": {c: fmap[c] for c in sorted(fmap)},
            "precision_drift_rule": (float(np.mean(drift_rule))
                                     if drift_rule and len(drift_rule) == len(labels) else None),
            "seconds": seconds,
            # every labelled grasp (for curves over several runs: stack.evaluation.physics_summary)
            "grasps": [{"score": float(sc), "physics": bool(lab), "antipodal": bool(an), "category": c}
                       for sc, lab, an, c in zip(scores, labels, anti, cats)],
        }
        all_a += anti
        all_p += labels
    a, p = np.array(all_a, bool), np.array(all_p, bool)
    agreement = {"antipodal+_physics+": int((a & p).sum()), "antipodal+_physics-": int((a & ~p).sum()),
                 "antipodal-_physics+": int((~a & p).sum()), "antipodal-_physics-": int((~a & ~p).sum()),
                 "agreement_rate": float((a == p).mean()) if len(a) else None, "grasps": int(len(a))}
    mine = {grasp_key(d, g) for d in detections for g in range(len(d.scores))}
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
    atomic_write(path, lambda f: np.savez(
        f, key=np.array([grasp_key(d, g) for d, g in rows], dtype=str),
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
    flags = [("objects", "--objects"), ("views", "--views"), ("grasps", "--grasps"),
             ("perturbations", "--perturbations"), ("shake_cycles", "--shake-cycles"), ("seed", "--seed")]
    parts = [f"--object-set {config['object_set']}", f"--detector {','.join(detectors)}"]
    if config.get("instances", "test") != "test":
        parts.append(f"--instances {config['instances']}")
    parts += [f"{flag} {config[k]}" for k, flag in flags if k in config]
    defaults = dataclasses.asdict(QDParams())
    changed = {k: v for k, v in (config.get("qd_params") or {}).items() if defaults.get(k) != v}
    if changed:
        # JSON values are YAML (null, true, numbers), so parse_qd_params reads them back
        parts.append("--qd-params '{"
                     + ", ".join(f"{k}: {json.dumps(v)}" for k, v in sorted(changed.items())) + "}'")
    if config.get("weights"):
        parts.append(f"--weights {config['weights']['folder']}")
    if config.get("trial"):
        items = sorted(config["trial"].items())
        parts.append("--trial '{" + ", ".join(f"{k}: {json.dumps(v)}" for k, v in items) + "}'")
    return "python -m stack.physics_eval " + " ".join(parts) + f" --results {results}"


@dataclasses.dataclass(frozen=True)
class PhysicsEvalConfig:
    """One run (the flags of ``python -m stack.physics_eval``)."""

    object_set: str = "bbbcm"
    methods: tuple[str, ...] = ("qd", "gpd")
    objects: int = 10
    instances: str = "test"        # test: the loop's held-out stream; train: the training data's
    views: int = 2
    grasps: int = 10               # best grasps labelled per view and detector
    perturbations: int = 4
    shake_cycles: int = 4
    seed: int = 1
    qd_params: QDParams = dataclasses.field(default_factory=QDParams)
    weights: str | None = None     # a folder with rot.pt and gc.pt (None: the shipped ones)
    results: str = "out/physics_eval/results.json"
    # fields of systems.physics_trial.TrialConfig for every trial, beyond the shake's cycles
    # (the command puts the time step and the close time here always, so that a run records them)
    trial: dict = dataclasses.field(default_factory=dict)


def run_config(cfg: PhysicsEvalConfig) -> dict:
    """The configuration a run records in ``RESULTS.config.json``; a trial store holds the
    trials of one configuration only."""
    meta = {"object_set": cfg.object_set, "objects": cfg.objects, "views": cfg.views, "grasps": cfg.grasps,
            "perturbations": cfg.perturbations, "shake_cycles": cfg.shake_cycles, "seed": cfg.seed,
            "held_rule": "distance_gain"}
    if cfg.trial:
        meta["trial"] = dict(sorted(cfg.trial.items()))
    # every field, always (since 2026-12-24: the defaults moved, to a 1 mm standoff and centred
    # hands; a run made before without "qd_params" had the defaults of its day)
    meta["qd_params"] = dataclasses.asdict(cfg.qd_params)
    if cfg.instances != "test":
        meta["instances"] = cfg.instances
    if cfg.weights is not None:   # the networks are part of the run (their checksums)
        meta["weights"] = {"folder": str(cfg.weights),
                           **{n: file_sha256(Path(cfg.weights) / n)
                              for n in ("rot.pt", "gc.pt") if (Path(cfg.weights) / n).is_file()}}
    return meta


def run_physics_eval(cfg: PhysicsEvalConfig, label_task, *, workers: int = 1, ray_address: str | None = None,
                     progress: bool = True) -> dict:
    """Detects, labels (``label_task(obj, X_OG, seed, trial_config, perturbations)``, a JSON-able
    dict with ``label``, ``outcomes``, ``trial_wall_s``... as
    :func:`systems.physics_trial.robust_label_task` returns) and summarizes one run; writes
    ``RESULTS.config.json``, ``RESULTS.detections.npz``, the trial store and the results JSON
    (:func:`run_files`) and returns the results.

    Raises:
      PhysicsEvalError: the trial store holds trials of another configuration.
    """
    hand = default_hand()
    objects = run_objects(cfg.object_set, cfg.objects, cfg.seed, cfg.instances)
    detections = detect_all(objects, cfg.methods, cfg.views, cfg.grasps, cfg.seed, hand, progress=progress,
                            params=cfg.qd_params, weights_dir=cfg.weights)
    files = run_files(cfg.results)
    store = ResultStore(files["trials"])
    trial_config = {**cfg.trial, "shake_cycles_z": cfg.shake_cycles, "shake_cycles_rot": cfg.shake_cycles}
    tasks = [(grasp_key(d, g), (objects[d.obj_index], d.poses_OG[g], task_seed(cfg.seed, d, g), trial_config,
                                cfg.perturbations))
             for d in detections for g in range(len(d.scores))]
    # the key names the grasp; the config is part of the run: refuse to mix two configs in one store
    meta_path = files["config"]
    meta = run_config(cfg)
    if meta_path.exists() and len(store) and json.loads(meta_path.read_text()) != meta:
        raise PhysicsEvalError(f"{store.path} holds trials of another configuration ({meta_path}); "
                               "pass another --results")
    write_json(meta, meta_path)
    save_detections(detections, files["detections"])
    counts = run_tasks(label_task, tasks, store, workers=workers, ray_address=ray_address,
                       progress=progress, desc="physics labels", unit="label", task_timeout=600)
    results = summarize_physics(detections, store, list(cfg.methods), objects=objects, seed=cfg.seed,
                                perturbations=cfg.perturbations, hand=hand)
    results.update(config=meta, detectors=list(cfg.methods), executor=counts)
    write_json(results, cfg.results)
    return results


def format_results(results: dict) -> str:
    """The lines a run prints: precision per detector, the agreements, the trials."""
    c = results["config"]
    lines = [f"physics precision on {c['objects']} {c['object_set']} objects x {c['views']} views, "
             f"{c['grasps']} best grasps each ({results['trials']} trials; "
             f"{results['executor']['skipped']} labels from before)"]
    for m, v in results["methods"].items():
        p = "n/a" if v["precision"] is None else f"{v['precision']:.3f}"
        a = "n/a" if v["antipodal_precision"] is None else f"{v['antipodal_precision']:.3f}"
        spv = "n/a" if v["seconds_per_view"] is None else f"{v['seconds_per_view']:.3f}"
        dr = ("" if v["precision_drift_rule"] is None
              else f"; {v['precision_drift_rule']:.3f} by the 3 cm drift rule")
        lines.append(f"  {m:>6}: precision {p} (antipodal {a}) over {v['grasps_labelled']} grasps, "
                     f"{spv} s per view{dr}")
        failed = failures_text(v.get("failure_map", {}))
        if failed:
            lines.append(f"          failed: {failed}")
    ag = results["agreement"]
    lines.append(f"  agreement antipodal/physics: {ag['agreement_rate']}, confusion {ag}")
    pa = results["pose_agreement"]
    lines.append(f"  pose by pose ({pa['poses']} poses: each grasp and its perturbations): "
                 f"{pa['agreement_rate']}, "
                 f"antipodal+ trials ended {pa['trial_outcomes_of_antipodal_positives']}")
    lines.append(f"  trial wall time median {results['trial_wall_s']['median']} s; "
                 f"outcomes {results['trial_outcomes']}")
    return "\n".join(lines)


def plot_run(results: dict, plots_dir: str | Path) -> list[str]:
    """``physics_pdps.png`` (precision / DPS per detector) and ``physics_agreement.png`` (the
    antipodal / physics confusion matrix) in ``plots_dir``; returns their paths."""
    import matplotlib  # here: only runs with --plots pay for loading it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the backend is chosen

    plots_dir = Path(plots_dir)
    plots_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for m, v in results["methods"].items():
        c = v["curve"]
        ax.plot(c["dps"], c["precision"],
                label=f"{m} (precision {v['precision']:.2f})" if v["precision"] is not None else m)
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
