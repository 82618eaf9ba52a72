"""Results of the loop's protocols: one run's results JSON and table, and several runs side by side.

A run is rounds of the pick cycle (``systems.pick_loop``); each round's record holds its
attempts (merged planner and referee records, ``stack.pick.judge.ATTEMPT_FIELDS``), the looks
without an executable grasp and why it ended. :func:`summarize` makes the run's results JSON
(rates, failures by reason, per-category rows, planning time), :func:`format_table` the
paper-style table; :func:`resumed_rounds` finds what a killed run already did. For several
runs: :func:`load_runs`, :func:`report_rows`, :func:`format_report` and :func:`plot_report`
(``python -m stack.loop_report``), and :func:`paired_difference` (how far two runs on the same
seeds lie apart, with a paired bootstrap interval over rounds).
"""
from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from stack.executor.options import add_executor_args

ATTEMPT_FAILURES = ("missed", "collision_on_approach", "knocked_off", "slipped", "stuck_in_hand",
                    "motion_error")
EMPTY_LOOKS = ("no_grasp", "unreachable")


def end_reason_class(reason: str) -> str:
    """The class of a round's end reason: "cleared", "no_grasp", "unreachable",
    "N_failures_in_a_row", "max_attempts", "motion_error", "detector_error",
    "simulation_failed", "time_limit" or "clutter_failed" (the text after ":" is the detail)."""
    for prefix, name in (("simulation failed", "simulation_failed"),
                         ("stopped at the round's time limit", "time_limit"),
                         ("clutter failed", "clutter_failed")):
        if reason.startswith(prefix):
            return name
    return reason.split(":")[0]


def summarize(rounds: list[dict], wall_s: float, *, fingerprint: str, detector: str, object_set: str,
              protocol: str = "dense_clutter", code: dict | None = None) -> dict:
    """The results JSON of a run of rounds (``fingerprint``: the scenario's sha256; ``code``: the
    tree and machine it ran on, :func:`stack.io.files.git_state` and
    :func:`stack.detection.networks.machine_state`, kept as ``code`` when given)."""
    attempts = sum(len(r["attempts"]) for r in rounds)
    successes = sum(r["successes"] for r in rounds)
    objects = sum(r["objects"] for r in rounds)
    removed = sum(r["removed"] for r in rounds)
    failures: dict[str, int] = {}
    per_category: dict[str, dict] = {}
    for r in rounds:
        for a in r["attempts"]:
            c = per_category.setdefault(a["category"], {"attempts": 0, "successes": 0})
            c["attempts"] += 1
            c["successes"] += int(a["success"])
            if not a["success"]:
                failures[a["failure_reason"]] = failures.get(a["failure_reason"], 0) + 1
    for c in per_category.values():
        c["grasp_success_rate"] = c["successes"] / c["attempts"] if c["attempts"] else None
    empty: dict[str, int] = {}
    search_empty = skipped = closer_empty = 0
    ends: dict[str, int] = {}
    for r in rounds:
        for e in r.get("empty_observations", []):
            if e["reason"] == "view_out_of_reach":   # a search view skipped: not a look
                skipped += 1
                continue
            empty[e["reason"]] = empty.get(e["reason"], 0) + 1
            search_empty += e.get("view") == "search"
            closer_empty += e.get("view") == "closer"
        end = end_reason_class(r["end_reason"])
        ends[end] = ends.get(end, 0) + 1
    plan_s = [a["plan_s"] for r in rounds for a in r["attempts"] if "plan_s" in a]
    searched = [a for r in rounds for a in r["attempts"] if a.get("searched")]
    again = [a for r in rounds for a in r["attempts"] if a.get("after_empty_closer")]
    arithmetic: dict[str, int] = {}
    for r in rounds:
        if r.get("precision"):
            key = " ".join(f"{k} {v}" for k, v in sorted(r["precision"].items()))
            arithmetic[key] = arithmetic.get(key, 0) + 1
    return {
        "protocol": protocol,
        "scenario_sha256": fingerprint,
        "detector": detector,
        "object_set": object_set,
        "attempts": attempts,
        "successes": successes,
        "grasp_success_rate": successes / attempts if attempts else None,
        "objects": objects,
        "removed": removed,
        "removed_by_grasp": sum(r["removed_by_grasp"] for r in rounds),
        "object_removal_rate": removed / objects if objects else None,
        "failures": failures,
        "empty_observations": empty,
        # the search looks (stack.pick.cycle): those that found nothing, the search views out of
        # the arm's reach (skipped), and the attempts made from one
        "search_looks": {"empty": int(search_empty), "out_of_reach": skipped,
                         "attempts": len(searched), "successes": sum(bool(a["success"]) for a in searched)},
        # the closer looks that found nothing, and the attempts from the viewpoint's look after
        # one (planner.closer_fallback)
        "closer_looks_empty": {"empty": int(closer_empty), "attempts_after": len(again),
                               "successes_after": sum(bool(a["success"]) for a in again)},
        "round_end_reasons": ends,
        # rounds per networks' arithmetic ("rot bf16 gc bf16": rounds), chosen from the CPU's
        # flags (stack.detection.networks.choose_precision)
        "precision": arithmetic,
        "knocked_off": sum(len(r["knocked_off"]) for r in rounds),
        "planning_s": {"median": float(np.median(plan_s)) if plan_s else None,
                       "max": float(np.max(plan_s)) if plan_s else None},
        "per_category": per_category,
        "rounds": rounds,
        "wall_s": wall_s,
        **({"code": code} if code is not None else {}),
    }


def format_table(results: dict) -> str:
    """The paper-style results table, with per-round and per-category rows."""
    def pct(x):
        return "  n/a" if x is None else f"{100 * x:5.1f}"

    title = {"dense_clutter": "Dense clutter", "pile": "Pile (VGN/GIGA protocol)",
             "isolated": "Isolated objects"}.get(
        results["protocol"], results["protocol"])
    lines = [f"{title}, detector {results['detector']}, object set {results['object_set']}",
             f"{'round':>5} {'seed':>4} {'objects':>7} {'attempts':>8} {'successes':>9} "
             f"{'removed':>7}  end"]
    for r in results["rounds"]:
        lines.append(f"{r['round']:>5} {r['seed']:>4} {r['objects']:>7} {len(r['attempts']):>8} "
                     f"{r['successes']:>9} {r['removed']:>7}  {r['end_reason']}"
                     + (f"  ({r['object']}, {r['configuration']})" if "configuration" in r else ""))
    lines.append("")
    lines.append(f"attempts {results['attempts']}, successes {results['successes']}, "
                 f"grasp success rate {pct(results['grasp_success_rate'])} %, "
                 f"object removal rate {pct(results['object_removal_rate'])} % "
                 f"({results['removed']}/{results['objects']}; {results['removed_by_grasp']} by grasps)")
    if results["failures"]:
        lines.append("failed attempts: " + ", ".join(
            f"{k} {v}" for k, v in sorted(results["failures"].items())))
    if results.get("empty_observations"):
        lines.append("looks without an executable grasp: " + ", ".join(
            f"{k} {v}" for k, v in sorted(results["empty_observations"].items())))
    search = results.get("search_looks")
    if search and (search["empty"] or search["attempts"] or search.get("out_of_reach")):
        lines.append(f"search looks beyond the viewpoint's image: {search['empty']} found nothing"
                     + (f", {search['out_of_reach']} out of reach" if search.get("out_of_reach") else "")
                     + f"; {search['attempts']} attempts from one, {search['successes']} successes")
    closer = results.get("closer_looks_empty")
    if closer and (closer["empty"] or closer["attempts_after"]):
        lines.append(f"closer looks that found nothing: {closer['empty']}; {closer['attempts_after']} "
                     f"attempts from the viewpoint's look after one, {closer['successes_after']} successes")
    lines.append("rounds ended: "
                 + ", ".join(f"{k} {v}" for k, v in sorted(results["round_end_reasons"].items()))
                 + f"; objects knocked off the table {results['knocked_off']}")
    if results.get("precision"):
        lines.append("networks' arithmetic: " + ", ".join(
            f"{k} ({v} rounds)" for k, v in sorted(results["precision"].items())))
    if results["planning_s"]["median"] is not None:
        lines.append(f"planning per attempt (detect + select + IK + timing): median "
                     f"{results['planning_s']['median']:.2f} s, worst {results['planning_s']['max']:.2f} s")
    if results["per_category"]:
        lines.append(f"{'category':>10} {'attempts':>8} {'successes':>9} {'GSR %':>6}")
        for name, c in sorted(results["per_category"].items()):
            lines.append(f"{name:>10} {c['attempts']:>8} {c['successes']:>9} "
                         f"{pct(c['grasp_success_rate']):>6}")
    lines.append(f"wall time {results['wall_s']:.0f} s")
    return "\n".join(lines)


def resumed_rounds(results_path, seeds: list[int], rrd: str | None, *, protocol: str, detector: str,
                   object_set: str, fingerprint: str):
    """The rounds a killed run already finished (from its results JSON), and the recording path
    for the rest (the finished rounds' recording is kept: the rest go to ``NAME.from-K.rrd``).

    Raises ValueError when the JSON is of another run (detector, object set, protocol or seeds)."""
    path = Path(results_path) if results_path else None
    if path is None or not path.is_file():
        return [], rrd
    old = json.loads(path.read_text())
    for key, want in (("detector", detector), ("object_set", object_set), ("protocol", protocol)):
        if old.get(key) != want:
            raise ValueError(f"--resume: {path} is a run with {key} {old.get(key)!r}, not {want!r}; "
                             "pass another --results or drop --resume")
    if old.get("scenario_sha256") not in (None, fingerprint):
        raise ValueError(f"--resume: {path} was run with another scenario (other settings or overrides); "
                         "pass another --results or drop --resume")
    done = old.get("rounds", [])
    # rounds run in parallel finish out of order: each kept round must be this run's round
    if any(not 0 <= r["round"] < len(seeds) or r["seed"] != seeds[r["round"]] for r in done):
        raise ValueError(f"--resume: {path} holds rounds {[(r['round'], r['seed']) for r in done]} "
                         f"(round, seed), not rounds of this run's seeds {seeds}")
    if done and rrd:
        p = Path(rrd)
        rrd = str(p.with_name(f"{p.stem}.from-{len(done)}{p.suffix}"))
    return done, rrd


def add_run_args(parser, name: str, what: str) -> None:
    """``--rrd``, ``--rrd-full``, ``--results``, ``--resume``, the executor's ``--workers`` /
    ``--ray-address`` and ``--quiet`` of a command that runs rounds (``name``: the files' stem
    under ``out/``, ``what``: what its rounds are called)."""
    parser.add_argument("--rrd", default=f"out/{name}.rrd", help="rerun recording to write ('' for none)")
    parser.add_argument("--rrd-full", action="store_true",
                        help="record everything (every cloud point up to 20 000, full-resolution float32 "
                             "depth, every pose every log period) instead of the compact recording: clouds "
                             "in 5 mm voxels, half-resolution depth in mm, a body's pose when it moved")
    parser.add_argument("--results", default=f"out/{name}_results.json",
                        help="results JSON to write ('' for none)")
    parser.add_argument("--resume", action="store_true",
                        help=f"keep the {what} already in --results (a killed run) and run the rest")
    add_executor_args(parser, what)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def round_recording(rrd: str, round_index: int) -> str:
    """The recording of one round run in a worker: ``NAME.round-007.rrd`` beside ``rrd``."""
    p = Path(rrd)
    return str(p.with_name(f"{p.stem}.round-{round_index:03d}{p.suffix}"))


def report_failed_rounds(results: dict) -> int:
    """Exit status 0, or 1 with the failed rounds named (a rerun with --resume runs them)."""
    if not results.get("failed_rounds"):
        return 0
    for f in results["failed_rounds"]:
        print(f"error: round {f['round']} failed: {f['reason']}", file=sys.stderr)
    print(f"{len(results['failed_rounds'])} round(s) failed; the others are kept. Run the same command "
          f"with --resume to run them again.", file=sys.stderr)
    return 1


def print_outputs(rrd: str, results: str, run_results: dict | None = None) -> None:
    """The lines that say where a run's recording(s) and results JSON went."""
    if rrd:
        if run_results and run_results.get("executor", {}).get("backend") not in (None, "serial"):
            rrd = round_recording(rrd, 0).replace(".round-000", ".round-NNN")  # one file per round
        print(f"recording: {rrd}  (view: rerun {rrd}; table: python -m stack.replay {rrd})")
    if results:
        print(f"results:   {results}")


def load_runs(paths) -> list[dict]:
    """The results of each path; a missing or unreadable file is a clear error."""
    out = []
    for p in paths:
        p = Path(p)
        if not p.is_file():
            raise FileNotFoundError(f"results file not found: {p}")
        try:
            r = json.loads(p.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{p} is not a results JSON: {e}") from None
        for key in ("protocol", "detector", "attempts", "successes", "rounds"):
            if key not in r:
                raise ValueError(f"{p} has no {key!r}: not a run_clutter / run_isolated results file")
        r["_path"] = str(p)
        out.append(r)
    return out


def tree_warning(results: list[dict]) -> str:
    """A warning when the runs were not all made from one clean tree on one kind of CPU (their
    ``code``: another commit, uncommitted changes, another CPU or bfloat16 support, or not
    recorded), else "". Seeds alone do not make two runs comparable: a change of code, or a CPU
    on which QD's networks run in another precision, can send the same round another way."""
    def tree(r):
        c = r.get("code")
        if c is None:
            return "not recorded"
        m = c.get("machine") or {}
        where = f", {m.get('cpu', 'CPU not recorded')}, bf16 {'/'.join(m.get('bf16_flags', [])) or 'none'}"
        return (c.get("git_commit", "unknown")[:10] + (" (uncommitted changes)" if c.get("dirty") else "")
                + (where if m else ""))

    def clean(r):
        c = r.get("code") or {}
        return c.get("git_commit", "unknown") != "unknown" and c.get("dirty") is False

    trees = [tree(r) for r in results]
    if len(set(trees)) <= 1 and all(clean(r) for r in results):
        return ""
    return "warning: these runs were not all made from one committed tree on one kind of CPU:\n" + "\n".join(
        f"  {r.get('_path', r['detector'])}: {t}" for r, t in zip(results, trees))


def report_rows(results: list[dict]) -> list[dict]:
    table = []
    for r in results:
        fails = r.get("failures", {})
        empty = r.get("empty_observations", {})
        plan = r.get("planning_s", {})
        table.append({
            "protocol": r["protocol"], "detector": r["detector"], "rounds": len(r["rounds"]),
            "objects": r["objects"], "attempts": r["attempts"], "successes": r["successes"],
            "gsr": r["grasp_success_rate"], "removed": r["removed"],
            "knocked_off_objects": r.get("knocked_off", 0), "removal": r["object_removal_rate"],
            "plan_median": plan.get("median"), "plan_max": plan.get("max"),
            **{f: fails.get(f, 0) for f in ATTEMPT_FAILURES}, **{e: empty.get(e, 0) for e in EMPTY_LOOKS},
            "other_failures": {k: v for k, v in fails.items() if k not in ATTEMPT_FAILURES},
        })
    return table


def round_rows(results: list[dict]) -> list[dict]:
    """Round by round (seed and round index: the isolated protocol's 50 configurations share one
    seed), each run's round (successes / attempts, removed / objects, how it ended) and whether it
    took the first run's course (the same grasp poses, in order). Rounds one run lacks are left
    blank in it."""
    by_key = [{(r.get("seed"), r.get("round")): r for r in run["rounds"]} for run in results]
    one_seed_each = all(len({k[0] for k in keys}) == len(keys) for keys in by_key)
    rows = []
    for key in sorted(set().union(*by_key), key=lambda k: (k[0] or 0, k[1] or 0)):
        first = by_key[0].get(key)
        cells, same = [], []
        for rounds in by_key:
            r = rounds.get(key)
            cells.append(None if r is None else f"{r['successes']}/{len(r['attempts'])}, "
                                                f"{r['removed']}/{r['objects']}, {r['end_reason']}")
            same.append(r is not None and first is not None
                        and [a["X_WG"] for a in r["attempts"]] == [a["X_WG"] for a in first["attempts"]])
        label = str(key[0]) if one_seed_each else f"{key[1]} (seed {key[0]})"
        rows.append({"seed": key[0], "round": key[1], "label": label, "cells": cells, "same_course": same})
    return rows


def paired_difference(base: list[dict], other: list[dict], *, resamples: int = 10_000,
                      seed: int = 0) -> dict:
    """How far ``other``'s rates lie from ``base``'s on the rounds both played, with a 95 %
    interval that honours what the rounds share.

    Rounds are matched by seed and round index (runs on the same seeds play the same tables).
    On the ``n`` rounds both have, the grasp success (successes over attempts) and the removal
    (removed over objects) of each side are ratios of sums over those rounds, and the difference
    is ``other - base``. The interval is a paired bootstrap over rounds: ``resamples`` draws of
    ``n`` matched rounds with replacement (seeded, so the same runs give the same interval), the
    2.5th and 97.5th percentiles of the difference. The round, not the attempt, is the unit:
    attempts in one round share its table, and a change that sends a round another way changes
    all of its later attempts. Where one side failed no attempt on the matched rounds, its draws
    cannot vary, and the interval is too narrow.

    Args:
      base, other: the rounds of each run (``results["rounds"]``).
    Returns:
      ``{"rounds": n, "grasp_success": {...}, "removal": {...}}``, each with ``base``,
      ``other``, ``difference`` and ``ci95`` ([lo, hi]); rates None where a side has no attempts.
    """
    b = {(r.get("seed"), r.get("round")): r for r in base}
    o = {(r.get("seed"), r.get("round")): r for r in other}
    keys = sorted(set(b) & set(o), key=lambda k: (k[0] or 0, k[1] or 0))
    out = {"rounds": len(keys)}
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, max(len(keys), 1), (resamples, len(keys))) if keys else None
    for name, num, den in (("grasp_success", "successes", None), ("removal", "removed", "objects")):
        def counts(rounds, num=num, den=den):
            top = np.array([r[num] for r in rounds], float)
            bottom = np.array([len(r["attempts"]) if den is None else r[den] for r in rounds], float)
            return top, bottom
        bt, bb = counts([b[k] for k in keys])
        ot, ob = counts([o[k] for k in keys])
        if not keys or bb.sum() == 0 or ob.sum() == 0:
            out[name] = {"base": None, "other": None, "difference": None, "ci95": None}
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            diff = ot[draws].sum(1) / ob[draws].sum(1) - bt[draws].sum(1) / bb[draws].sum(1)
        diff = diff[np.isfinite(diff)]
        base_rate, other_rate = bt.sum() / bb.sum(), ot.sum() / ob.sum()
        out[name] = {"base": float(base_rate), "other": float(other_rate),
                     "difference": float(other_rate - base_rate),
                     "ci95": [float(np.percentile(diff, 2.5)), float(np.percentile(diff, 97.5))]}
    return out


def compare_rows(results: list[dict], **kwargs) -> list[dict]:
    """Each run after the first against the first (:func:`paired_difference`)."""
    first = results[0]
    return [{"run": Path(r.get("_path", r["detector"])).stem, "detector": r["detector"],
             "base": Path(first.get("_path", first["detector"])).stem,
             **paired_difference(first["rounds"], r["rounds"], **kwargs)} for r in results[1:]]


def format_compare(rows: list[dict], markdown: bool = False) -> str:
    """:func:`compare_rows` as a table: each rate against the first run's, the difference in
    points and its 95 % interval."""
    def cell(v):
        if v["difference"] is None:
            return "n/a"
        lo, hi = v["ci95"]
        return (f"{_pct(v['base'])} -> {_pct(v['other'])}: {100 * v['difference']:+.1f} "
                f"[{100 * lo:+.1f}, {100 * hi:+.1f}]")

    head = ["run", "against", "rounds shared", "grasp success: points [95 % interval]",
            "removal: points [95 % interval]"]
    body = [[r["run"], r["base"], str(r["rounds"]), cell(r["grasp_success"]), cell(r["removal"])]
            for r in rows]
    return _table(head, body, markdown, right=False)


def view_rows(results: list[dict], in_view_fn) -> list[dict]:
    """Per run, the grasp success of the attempts whose grasp lay inside the camera's view and of
    those that reached out of it, and of the attempts made after a closer look. An attempt's own
    ``in_view`` (the view of the camera that chose it, recorded since the closer look) decides
    where it has one; for the others, ``in_view_fn(X_WG (N, 4, 4), widths (N,))`` (the command
    builds it from the scenario's camera at its viewpoint and the selection's margin:
    :func:`stack.selection.hierarchy.in_view`)."""
    rows = []
    for r in results:
        attempts = [a for rd in r["rounds"] for a in rd["attempts"] if a.get("X_WG") is not None]
        if attempts:
            seen = np.asarray(in_view_fn(np.array([a["X_WG"] for a in attempts], float),
                                         np.array([a["width"] for a in attempts], float)), bool)
            seen = np.array([bool(a["in_view"]) if "in_view" in a else s for a, s in zip(attempts, seen)],
                            bool)
        else:
            seen = np.zeros(0, bool)
        ok = np.array([bool(a["success"]) for a in attempts], bool)
        closer = np.array([bool(a.get("looked_closer", False)) for a in attempts], bool)
        row = {"run": Path(r.get("_path", r["detector"])).stem, "detector": r["detector"],
               "looked_closer": {"attempts": int(closer.sum()), "successes": int(ok[closer].sum()),
                                 "rate": float(ok[closer].mean()) if closer.any() else None}}
        for name, m in (("in_view", seen), ("out_of_view", ~seen)):
            n = int(m.sum())
            row[name] = {"attempts": n, "successes": int(ok[m].sum()),
                         "rate": float(ok[m].mean()) if n else None,
                         "failures": dict(Counter(a["failure_reason"] for a, s in zip(attempts, m)
                                                  if s and not a["success"]))}
        rows.append(row)
    return rows


def format_view(rows: list[dict], markdown: bool = False) -> str:
    """:func:`view_rows` as a table."""
    def cell(v):
        return f"{v['successes']}/{v['attempts']} ({_pct(v['rate'])})"

    def fails(v):
        return ", ".join(f"{k} {n}" for k, n in sorted(v["failures"].items())) or "-"

    head = ["run", "detector", "in view: held", "out of view: held", "out of view: failures",
            "after a closer look: held"]
    body = [[r["run"], r["detector"], cell(r["in_view"]), cell(r["out_of_view"]), fails(r["out_of_view"]),
             cell(r["looked_closer"])] for r in rows]
    return _table(head, body, markdown, right=False)


def format_rounds(results: list[dict], markdown: bool = False) -> str:
    """:func:`round_rows` as a table: one column per run, "=" where a run took the first's course."""
    head = ["seed"] + [Path(r.get("_path", r["detector"])).stem for r in results]
    body = [[row["label"]] + ["-" if c is None else c + (" =" if k and same else "")
                                  for k, (c, same) in enumerate(zip(row["cells"], row["same_course"]))]
            for row in round_rows(results)]
    return _table(head, body, markdown, right=False)


def _pct(x):
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _s(x):
    return "n/a" if x is None else f"{x:.2f}"


def format_report(table: list[dict], markdown: bool = False) -> str:
    head = ["protocol", "detector", "rounds", "objects", "attempts", "successes", "grasp success",
            "removed (knocked off)", "removal", "planning s (median / worst)"] + list(ATTEMPT_FAILURES) + \
           ["other failures"] + [f"looks: {e}" for e in EMPTY_LOOKS]
    body = [[t["protocol"], t["detector"], str(t["rounds"]), str(t["objects"]), str(t["attempts"]),
             str(t["successes"]), _pct(t["gsr"]), f"{t['removed']} ({t['knocked_off_objects']})",
             _pct(t["removal"]),
             f"{_s(t['plan_median'])} / {_s(t['plan_max'])}"] + [str(t[f]) for f in ATTEMPT_FAILURES] +
            [", ".join(f"{k} {v}" for k, v in sorted(t["other_failures"].items())) or "0"] +
            [str(t[e]) for e in EMPTY_LOOKS] for t in table]
    return _table(head, body, markdown, right=True)


def _table(head: list[str], body: list[list[str]], markdown: bool, right: bool) -> str:
    """A markdown table, or columns padded to their widest cell (right- or left-aligned)."""
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                         + ["| " + " | ".join(b) + " |" for b in body])
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    pad = str.rjust if right else str.ljust
    return "\n".join("  ".join(pad(c, w) for c, w in zip(cells, widths)).rstrip() for cells in [head] + body)


def plot_report(table: list[dict], path: str | Path) -> None:
    import matplotlib  # slow to import: only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the backend is chosen

    labels = [f"{t['protocol']}\n{t['detector']}" for t in table]
    x = np.arange(len(table))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(4 + 2.2 * len(table), 4.2))
    gsr = [100 * (t["gsr"] or 0) for t in table]
    rem = [100 * (t["removal"] or 0) for t in table]
    a1.bar(x - 0.2, gsr, 0.4, label="grasp success")
    a1.bar(x + 0.2, rem, 0.4, label="object removal")
    for xi, g, r in zip(x, gsr, rem):
        a1.text(xi - 0.2, g + 1, f"{g:.0f}", ha="center", fontsize=8)
        a1.text(xi + 0.2, r + 1, f"{r:.0f}", ha="center", fontsize=8)
    a1.set_xticks(x, labels, fontsize=8)
    a1.set_ylim(0, 110)
    a1.set_ylabel("%")
    a1.set_title("rates")
    a1.legend(loc="lower right", fontsize=8)
    bottom = np.zeros(len(table))
    for key in ATTEMPT_FAILURES + EMPTY_LOOKS:
        v = np.array([t[key] for t in table], float)
        if v.any():
            a2.bar(x, v, 0.6, bottom=bottom, label=key if key in ATTEMPT_FAILURES else f"look: {key}",
                   hatch="//" if key in EMPTY_LOOKS else None)
            bottom += v
    a2.set_xticks(x, labels, fontsize=8)
    a2.set_ylabel("count")
    a2.set_title("failed attempts and looks without a grasp")
    a2.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
