"""Benchmark: resident memory over many clutter rounds in one process.

Runs ``--rounds`` (30) dense-clutter rounds of the default scenario (or the one that
``--scenario``, ``--scenario-text``, ``--detector`` and ``--object-set`` name) one after
another in this process, through the loop's own round task
(:func:`systems.pick_loop.round_task`), with no recording unless ``--rrd`` is given. After
each round it prints the round's outcome and the process's resident set size
(``/proc/self/statm``), and at the end the growth between the round ``--reference`` (3) and
the last one, against the issue's bound (within 10 %). Writes a JSON of the per-round figures
and a PNG of resident memory against the round.

Usage: python benchmarks/bench_memory_rounds.py [--rounds 30] [--seed 200] [--reference 3]
       [--json out/bench_memory_rounds.json] [--png out/bench_memory_rounds.png]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

from stack.evaluation.sweep import SharedRecording
from stack.io.recording import Recorder
from systems.pick_loop import round_task
from systems.scenario import add_scenario_args, scenario_from_args


def rss_mib() -> float:
    """Resident set size of this process, MiB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def plot(rows: list[dict], reference: int, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    x = [r["round"] + 1 for r in rows]
    ax.plot(x, [r["rss_mib"] for r in rows], "o-", ms=3)
    if len(rows) >= reference:
        ref = rows[reference - 1]["rss_mib"]
        ax.axhspan(ref, ref * 1.1, color="tab:green", alpha=0.15, label=f"within 10 % of round {reference}")
        ax.legend(loc="lower right")
    ax.set_xlabel("round (one process)")
    ax.set_ylabel("resident memory after the round, MiB")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=30)
    parser.add_argument("--seed", type=int, default=200, help="seed of the first round")
    parser.add_argument("--reference", type=int, default=3,
                        help="the round (1-based) growth is measured from")
    parser.add_argument("--rrd", help="record the rounds to this file (one shared recording)")
    parser.add_argument("--json", default="out/bench_memory_rounds.json")
    parser.add_argument("--png", default="out/bench_memory_rounds.png")
    add_scenario_args(parser)
    args = parser.parse_args()
    logging.getLogger("drake").setLevel(logging.WARNING)
    scenario = scenario_from_args(args)
    recording = None if args.rrd is None else SharedRecording(Recorder(args.rrd))
    rows = []
    start = rss_mib()
    print(f"RSS before round 1: {start:.1f} MiB; detector {scenario.detector.name}, "
          f"{scenario.objects.count} objects, seeds {args.seed}..{args.seed + args.rounds - 1}")
    t0 = time.perf_counter()
    for k in range(args.rounds):
        t = time.perf_counter()
        r = round_task(scenario, k, args.seed + k, recording)
        rows.append({"round": k, "seed": args.seed + k, "rss_mib": rss_mib(),
                     "wall_s": time.perf_counter() - t,
                     "attempts": len(r["attempts"]), "successes": r["successes"], "objects": r["objects"],
                     "removed": r["removed"], "end_reason": r["end_reason"]})
        row = rows[-1]
        print(f"round {k + 1:>3} (seed {row['seed']}): {row['successes']}/{row['attempts']} grasps, "
              f"{row['removed']}/{row['objects']} removed, {row['wall_s']:5.1f} s; "
              f"RSS {row['rss_mib']:8.1f} MiB ({row['rss_mib'] - start:+7.1f} since the start)", flush=True)
    if recording is not None:
        recording.recorder.close()
    out = {"rounds": rows, "rss_start_mib": start, "reference_round": args.reference,
           "wall_s": time.perf_counter() - t0, "detector": scenario.detector.name,
           "cpu": os.uname().machine, "pid": os.getpid()}
    if len(rows) >= args.reference:
        ref, last = rows[args.reference - 1]["rss_mib"], rows[-1]["rss_mib"]
        out.update(rss_reference_mib=ref, rss_last_mib=last, growth=(last - ref) / ref)
        print(f"RSS after round {args.reference}: {ref:.1f} MiB; after round {len(rows)}: {last:.1f} MiB; "
              f"growth {100 * (last - ref) / ref:+.1f} % ({'within' if last <= 1.1 * ref else 'OUTSIDE'} "
              f"the 10 % bound)")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1))
    plot(rows, args.reference, Path(args.png))
    print(f"wrote {args.json} and {args.png}")


if __name__ == "__main__":
    main()
