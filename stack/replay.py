"""Reads a run's ``.rrd`` recording back: the per-attempt table with totals, the looks that
found no executable grasp, and the viewer.

    python -m stack.replay runs/clutter.rrd          # per-attempt table and totals
    python -m stack.replay runs/clutter.rrd --open   # and open the rerun viewer on it
    python -m stack.replay runs/clutter.rrd --sizes  # and what takes the space, per entity kind

The reading: :mod:`stack.io.readback`. Exit status: 0 done, 1 a missing or unreadable recording
(or no display for ``--open``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stack.io.readback import (
    RecordingError,
    attempts_table,
    open_viewer,
    read_attempts,
    read_observations,
    recording_sizes,
    sizes_table,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stack.replay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", type=Path, help="a .rrd recording written by stack.io.recording")
    parser.add_argument("--open", action="store_true", help="also open the rerun viewer on it")
    parser.add_argument("--sizes", action="store_true",
                        help="also print what takes the space: bytes per entity kind")
    args = parser.parse_args(argv)
    try:
        attempts = read_attempts(args.file)
        observations = read_observations(args.file)
        print(f"{args.file}: {len(attempts)} attempt(s)")
        print(attempts_table(attempts, observations))
        if args.sizes:
            print()
            print(sizes_table(recording_sizes(args.file), args.file.stat().st_size))
        if args.open:
            proc = open_viewer(args.file)
            print(f"rerun viewer started (pid {proc.pid})")
    except RecordingError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
