"""One table and one picture from several loop runs' results JSONs (run_clutter, run_isolated).

    python -m stack.loop_report out/clutter_qd.json out/clutter_gpd.json out/clutter_qd-rot.json \\
        [--plot docs/loop_clutter.png] [--markdown]

Prints, one row per run: protocol, detector, rounds, objects, attempts, successes, grasp success
rate, objects removed (of which knocked off), object removal rate, planning time per attempt
(median / worst), and the failure breakdown: failed attempts by reason (missed,
collision_on_approach, knocked_off, slipped, motion_error) and observations without an
executable grasp (no_grasp, unreachable). ``--plot`` draws the rates and the breakdown side by side.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ATTEMPT_FAILURES = ("missed", "collision_on_approach", "knocked_off", "slipped", "motion_error")
EMPTY_LOOKS = ("no_grasp", "unreachable")


def load(paths) -> list[dict]:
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


def rows(results: list[dict]) -> list[dict]:
    table = []
    for r in results:
        fails = r.get("failures", {})
        empty = r.get("empty_observations", {})
        plan = r.get("planning_s", {})
        table.append({
            "protocol": r["protocol"], "detector": r["detector"], "rounds": len(r["rounds"]),
            "objects": r["objects"], "attempts": r["attempts"], "successes": r["successes"],
            "gsr": r["grasp_success_rate"], "removed": r["removed"], "knocked_off_objects": r.get("knocked_off", 0),
            "removal": r["object_removal_rate"], "plan_median": plan.get("median"), "plan_max": plan.get("max"),
            **{f: fails.get(f, 0) for f in ATTEMPT_FAILURES}, **{e: empty.get(e, 0) for e in EMPTY_LOOKS},
            "other_failures": {k: v for k, v in fails.items() if k not in ATTEMPT_FAILURES},
        })
    return table


def _pct(x):
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _s(x):
    return "n/a" if x is None else f"{x:.2f}"


def format_rows(table: list[dict], markdown: bool = False) -> str:
    head = ["protocol", "detector", "rounds", "objects", "attempts", "successes", "grasp success",
            "removed (knocked off)", "removal", "planning s (median / worst)"] + list(ATTEMPT_FAILURES) + \
           ["other failures"] + [f"looks: {e}" for e in EMPTY_LOOKS]
    body = [[t["protocol"], t["detector"], str(t["rounds"]), str(t["objects"]), str(t["attempts"]),
             str(t["successes"]), _pct(t["gsr"]), f"{t['removed']} ({t['knocked_off_objects']})", _pct(t["removal"]),
             f"{_s(t['plan_median'])} / {_s(t['plan_max'])}"] + [str(t[f]) for f in ATTEMPT_FAILURES] +
            [", ".join(f"{k} {v}" for k, v in sorted(t["other_failures"].items())) or "0"] +
            [str(t[e]) for e in EMPTY_LOOKS] for t in table]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    return "\n".join([fmt(head)] + [fmt(b) for b in body])


def plot(table: list[dict], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="+", help="results JSONs of run_clutter / run_isolated")
    parser.add_argument("--plot", help="write a PNG of the rates and the failure breakdown")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = parser.parse_args(argv)
    try:
        table = rows(load(args.results))
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_rows(table, markdown=args.markdown))
    if args.plot:
        plot(table, args.plot)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
