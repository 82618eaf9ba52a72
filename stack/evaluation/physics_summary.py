"""Physics precision and label agreement over several ``physics_eval`` runs, summed (the library
of ``python -m stack.physics_report``).

Each input is a results JSON of :mod:`stack.evaluation.physics` (its own objects, views and
seed; runs on the same instances would count their grasps twice, so pass runs of different
seeds). :func:`combine` gives per method the grasps labelled, physics precision (positive robust
labels over grasps labelled, over all runs) with its Wilson interval, antipodal precision and
seconds per view (weighted by views), the pooled precision / DPS curve; the grasp-level
confusion matrix of antipodal label against robust physics label; the pose-by-pose one (each
trial's own pose against its antipodal label, where the run has it); the failed grasps per
category, by class and by their antipodal label (``failed_by_antipodal``: the ones the labeller,
with the whole mesh, saw coming, against the ones it did not); the trial outcomes and the hand
parts that started in collision. :func:`compare_stores` compares the labels two runs gave
the same grasps (the keys name the grasp and its pose).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from stack.detection.qd import QDParams
from stack.evaluation.metrics import precision_dps, score_thresholds
from stack.executor.tasks import read_records

CELLS = ("antipodal+_physics+", "antipodal+_physics-", "antipodal-_physics+", "antipodal-_physics-")


def _add(total: dict, part: dict | None) -> None:
    for k, v in (part or {}).items():
        total[k] = total.get(k, 0) + v


def _rate(c: dict) -> float | None:
    n = sum(c.get(k, 0) for k in CELLS)
    return (c.get(CELLS[0], 0) + c.get(CELLS[3], 0)) / n if n else None


def failures_text(failure_map: dict) -> str:
    """A method's ``failure_map`` (category -> class -> grasps), its failures only, as a line:
    "bowl dropped 13, starts_in_collision 8; box dropped 3"; "" when nothing failed."""
    failed = {c: {k: n for k, n in f.items() if k != "held"} for c, f in sorted(failure_map.items())}
    return "; ".join(f"{c} " + ", ".join(f"{k} {n}" for k, n in sorted(f.items()))
                     for c, f in failed.items() if f)


def method_name(method: str, results: dict) -> str:
    """``method``, with the run's non-default QDParams (``--qd-params``) and its weights folder
    (``--weights``) appended, e.g. ``qd (standoff=0.003, weights=qd_physics)``, so runs of one
    detector with other settings are not summed together."""
    given = (results.get("config") or {}).get("qd_params") or {}
    defaults = dataclasses.asdict(QDParams())
    # GPD (candidates scored by GC) uses only these of QDParams (stack.detection.qd.make_qd_detector)
    used = ("n_keep", "n_samples", "bf16", "network_min_height") if method == "gpd" else tuple(defaults)
    changed = {k: v for k, v in given.items() if k in used and k in defaults and v != defaults[k]}
    weights = (results.get("config") or {}).get("weights")
    if weights:
        changed["weights"] = Path(weights.get("folder", "?")).name
    return f"{method} ({', '.join(f'{k}={v}' for k, v in sorted(changed.items()))})" if changed else method


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """The Wilson score interval (95 % by default) of a proportion ``k / n``."""
    if n <= 0:
        return None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / d
    return (c - h, c + h)


def combine(runs: list[tuple[str, dict]]) -> dict:
    """The totals of several physics_eval results (``[(name, results)]``); a detector run with
    other ``--qd-params`` counts as its own method (:func:`method_name`)."""
    methods: dict[str, dict] = {}
    # per method: (score, physics label) of every grasp, where the runs list them
    graded: dict[str, list] = {}
    grasp_conf, pose_conf, outcomes, parts = {}, {}, {}, {}
    pose_runs = 0
    rows = []
    for name, r in runs:
        if "methods" not in r or "agreement" not in r:
            raise ValueError(f"{name}: not a physics_eval results JSON (no 'methods' / 'agreement')")
        for m0, v in r["methods"].items():
            m = method_name(m0, r)
            n = v["grasps_labelled"]
            t = methods.setdefault(m, {"grasps_labelled": 0, "physics_positive": 0, "antipodal_positive": 0,
                                       "views": 0, "seconds": 0.0, "runs": 0})
            t["grasps_labelled"] += n
            t["physics_positive"] += round((v["precision"] or 0.0) * n)
            t["antipodal_positive"] += round((v["antipodal_precision"] or 0.0) * n)
            t["views"] += v["views"]
            t["seconds"] += (v["seconds_per_view"] or 0.0) * v["views"]
            t["runs"] += 1
            for cat, f in v.get("failure_map", {}).items():   # runs before it have none
                _add(t.setdefault("failure_map", {}).setdefault(cat, {}), f)
                t["failure_map_grasps"] = t.get("failure_map_grasps", 0) + sum(f.values())
            for x in v.get("grasps", []):   # the failed grasps by their antipodal label
                if not x["physics"] and "antipodal" in x and "category" in x:
                    side = t.setdefault("failed_by_antipodal", {"antipodal-": {}, "antipodal+": {}})
                    _add(side["antipodal+" if x["antipodal"] else "antipodal-"], {x["category"]: 1})
            if "grasps" in v:
                g = graded.setdefault(m, {"pairs": [], "seconds": 0.0, "runs": 0})
                g["pairs"] += [(x["score"], x["physics"]) for x in v["grasps"]]
                g["seconds"] += v["seconds"]
                g["runs"] += 1
            if v.get("precision_drift_rule") is not None:
                t["drift_rule_positive"] = (t.get("drift_rule_positive", 0)
                                            + round(v["precision_drift_rule"] * n))
                t["drift_rule_grasps"] = t.get("drift_rule_grasps", 0) + n
            rows.append({"run": name, "method": m, "grasps": n, "precision": v["precision"],
                         "antipodal_precision": v["antipodal_precision"],
                         "seconds_per_view": v["seconds_per_view"]})
        _add(grasp_conf, {k: r["agreement"].get(k, 0) for k in CELLS})
        if r.get("pose_agreement"):
            _add(pose_conf, {k: r["pose_agreement"].get(k, 0) for k in CELLS})
            pose_runs += 1
        _add(outcomes, r.get("trial_outcomes"))
        _add(parts, r.get("starts_in_collision_by_part"))
    for t in methods.values():
        n = t["grasps_labelled"]
        t["precision"] = t["physics_positive"] / n if n else None
        t["precision_ci95"] = wilson_interval(t["physics_positive"], n)
        t["antipodal_precision"] = t["antipodal_positive"] / n if n else None
        t["seconds_per_view"] = t["seconds"] / t["views"] if t["views"] else None
        t["precision_drift_rule"] = (t["drift_rule_positive"] / t["drift_rule_grasps"]
                                     if t.get("drift_rule_grasps") else None)
    curves = {}
    for m, g in graded.items():
        sc = [p[0] for p in g["pairs"]]
        th, prec, dps = precision_dps(sc, [p[1] for p in g["pairs"]], g["seconds"],
                                      thresholds=score_thresholds(sc))
        curves[m] = {"runs": g["runs"], "grasps": len(sc), "threshold": th.tolist(),
                     "precision": prec.tolist(), "dps": dps.tolist()}
    return {"runs": [name for name, _ in runs], "rows": rows, "methods": methods, "curves": curves,
            "agreement": {**grasp_conf, "grasps": sum(grasp_conf.get(k, 0) for k in CELLS),
                          "agreement_rate": _rate(grasp_conf)},
            "pose_agreement": ({**pose_conf, "poses": sum(pose_conf.get(k, 0) for k in CELLS),
                                "agreement_rate": _rate(pose_conf), "runs_with_poses": pose_runs}
                               if pose_runs else None),
            "trial_outcomes": outcomes, "starts_in_collision_by_part": parts}


def compare_stores(path_a: str | Path, path_b: str | Path) -> dict:
    """Two runs' labels of the same grasps (the keys both trial stores hold, e.g. one run with
    ``--shake-cycles 2`` and one with 4): how many trial outcomes and robust labels are equal."""
    def read(path) -> dict:  # read only: a live run may be appending
        if not Path(path).is_file():
            raise ValueError(f"{path}: no such trial store")
        return read_records(path)[0]

    a, b = read(path_a), read(path_b)
    keys = sorted(k for k in a if k in b and a[k].get("ok") and b[k].get("ok"))
    same_trials = n_trials = same_labels = 0
    differ = []
    for k in keys:
        oa, ob = a[k]["result"]["outcomes"], b[k]["result"]["outcomes"]
        n_trials += min(len(oa), len(ob))
        same_trials += sum(x == y for x, y in zip(oa, ob))
        if a[k]["result"]["label"] == b[k]["result"]["label"]:
            same_labels += 1
        if oa != ob:
            differ.append({"key": k, "a": oa, "b": ob})
    return {"a": str(path_a), "b": str(path_b), "grasps": len(keys), "same_labels": same_labels,
            "trials": n_trials, "same_trial_outcomes": same_trials, "differing": differ}


def format_summary(c: dict) -> str:
    """The printed report of :func:`combine`'s totals: a row per run and method, the totals per
    method, the agreements, the trial outcomes and the hand parts that started in collision."""
    def f(x, spec=".3f"):
        return "n/a" if x is None else format(x, spec)

    lines = [f"{'run':>20} {'method':>36} {'grasps':>6} {'physics':>8} {'antipodal':>9} {'s/view':>7}"]
    for row in c["rows"]:
        lines.append(f"{row['run'][-20:]:>20} {row['method']:>36} {row['grasps']:>6} "
                     f"{f(row['precision']):>8} {f(row['antipodal_precision']):>9} "
                     f"{f(row['seconds_per_view']):>7}")
    for m, t in c["methods"].items():
        dr = ("" if t["precision_drift_rule"] is None else
              f"   (3 cm drift rule: {f(t['precision_drift_rule'])} over {t['drift_rule_grasps']})")
        ci = t.get("precision_ci95")
        ci = "" if not ci else f"   (95 % interval {ci[0]:.3f}-{ci[1]:.3f})"
        lines.append(f"{'all runs':>20} {m:>36} {t['grasps_labelled']:>6} {f(t['precision']):>8} "
                     f"{f(t['antipodal_precision']):>9} {f(t['seconds_per_view']):>7}{ci}{dr}")
        failed = failures_text(t.get("failure_map", {}))
        if failed:
            covered = t.get("failure_map_grasps", 0)
            of = "" if covered == t["grasps_labelled"] else f" (runs with a map: {covered} grasps)"
            lines.append(f"{'':>20} {'failed:':>36} {failed}{of}")
        by_label = t.get("failed_by_antipodal")
        if by_label:   # which failures the labeller, with the whole mesh, saw coming
            def cats_text(cats: dict) -> str:
                return ", ".join(f"{c} {n}" for c, n in sorted(cats.items(), key=lambda kv: -kv[1])) or "none"
            lines.append(f"{'':>20} {'failed, by antipodal label:':>36} "
                         + "; ".join(f"{side} {cats_text(cats)}" for side, cats in by_label.items()))
    ag = c["agreement"]
    lines.append(f"grasps: antipodal vs robust physics label over {ag['grasps']} grasps, agreement "
                 f"{f(ag['agreement_rate'])}: " + ", ".join(f"{k} {ag.get(k, 0)}" for k in CELLS))
    pa = c["pose_agreement"]
    if pa:
        lines.append(f"poses: antipodal vs the trial, pose by pose, over {pa['poses']} poses "
                     f"({pa['runs_with_poses']} runs), agreement {f(pa['agreement_rate'])}: "
                     + ", ".join(f"{k} {pa.get(k, 0)}" for k in CELLS))
    lines.append("trial outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(c["trial_outcomes"].items())))
    if c["starts_in_collision_by_part"]:
        lines.append("started in collision, deepest at: " +
                     ", ".join(f"{k} {v}" for k, v in sorted(c["starts_in_collision_by_part"].items(),
                                                            key=lambda kv: -kv[1])))
    return "\n".join(lines)


def plot_summary(c: dict, path: str | Path) -> str:
    """One PNG of :func:`combine`'s totals: the confusion matrices (grasps, and poses where the
    runs have them) and the pooled precision / DPS curves; returns its path."""
    import matplotlib  # here: only reports with --plot pay for loading it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the backend is chosen

    panels = [("grasps (robust label)", c["agreement"])] + (
        [("poses (single trial)", c["pose_agreement"])] if c["pose_agreement"] else [])
    n_ax = len(panels) + (1 if c.get("curves") else 0)
    fig, axes = plt.subplots(1, n_ax, figsize=(4.2 * n_ax, 3.8), squeeze=False)
    if c.get("curves"):
        ax = axes[0][-1]
        for m, cv in c["curves"].items():
            ax.plot(cv["dps"], cv["precision"],
                    label=f"{m} ({cv['grasps']} grasps, {cv['runs']} run{'s' if cv['runs'] > 1 else ''})")
        ax.set_xscale("log")
        ax.set_xlabel("grasps / s of detection, score >= threshold")
        ax.set_ylabel("physics precision")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title("precision / DPS")
    for ax, (title, ag) in zip(axes[0], panels):
        mat = np.array([[ag.get(CELLS[0], 0), ag.get(CELLS[1], 0)],
                        [ag.get(CELLS[2], 0), ag.get(CELLS[3], 0)]])
        ax.imshow(mat, cmap="Blues")
        for (r, col), n in np.ndenumerate(mat):
            ax.text(col, r, str(n), ha="center", va="center",
                    color="black" if n < mat.max() * 0.6 else "white")
        ax.set_xticks([0, 1], ["physics +", "physics -"])
        ax.set_yticks([0, 1], ["antipodal +", "antipodal -"])
        rate = ag["agreement_rate"]
        ax.set_title(f"{title}\nagreement {100 * rate:.1f} % of {int(mat.sum())}"
                     if rate is not None else title)
    prec = ", ".join(f"{m} {t['precision']:.3f}" for m, t in c["methods"].items()
                     if t["precision"] is not None)
    fig.suptitle(f"physics precision: {prec}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def read_runs(paths) -> list[tuple[str, dict]]:
    """``[(name, results)]`` of physics_eval results JSONs, each named by its file's stem."""
    return [(Path(p).stem, json.loads(Path(p).read_text())) for p in paths]
