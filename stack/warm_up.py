"""Compiles numba's kernels once, so that the first detection of a new process need not.

Runs every detector, the selection hierarchy, the ground-truth labels and the geometry behind
them on a small scene, so that numba writes its on-disk cache of every kernel (or loads it,
when it holds them already); ``venv-run`` runs it after installing, once per version of the
code that uses numba and per CPU. Where the cache lives and why it is made here rather than
shipped: :mod:`stack.io.numba_cache`.

    python -m stack.warm_up            # compile what the cache lacks
    python -m stack.warm_up --fresh    # delete the package's numba cache first, compile everything
    python -m stack.warm_up --list     # print the cache files (after warming up), one a line

Exit status: 0 done, 1 a kernel whose cache could not be written (a read-only tree without
``NUMBA_CACHE_DIR``: the message says so).
"""
from __future__ import annotations

import argparse
import sys
import time

from stack.io.numba_cache import warm_up


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stack.warm_up", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fresh", action="store_true", help="delete the package's numba cache first")
    parser.add_argument("--list", action="store_true",
                        help="print the cache files on stdout (the messages go to stderr)")
    parser.add_argument("--quiet", action="store_true", help="no message per workload")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    say = (lambda _m: None) if args.quiet else (lambda m: print(f"[warm_up] {m}", file=sys.stderr))
    report = warm_up(fresh=args.fresh, progress=say)
    kernels = report["kernels"]
    compiled = sum(k["compiled"] for k in kernels.values())
    loaded = sum(k["loaded"] for k in kernels.values())
    missing = sorted(n for n, k in kernels.items() if not k["inlined"] and k["on_disk"] == 0)
    say(f"{len(kernels)} cached kernels: {compiled} signature(s) compiled, {loaded} loaded from the cache, "
        f"in {time.perf_counter() - t0:.0f} s" + (f"; deleted {report['deleted_files']} old cache files"
                                                  if args.fresh else ""))
    if args.list:
        print("\n".join(report["cache_files"]))
    if missing:
        print(f"[warm_up] error: no cache entry on disk for {', '.join(missing)}: numba could not write "
              f"its cache (a read-only install? set NUMBA_CACHE_DIR to a writable folder)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
