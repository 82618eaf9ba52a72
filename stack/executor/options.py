"""The command-line options of every job that runs through the executor: where its tasks run."""
from __future__ import annotations

import argparse
import os


def available_cpus() -> int:
    """CPUs this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def add_executor_args(parser: argparse.ArgumentParser, what: str, *, default_workers: int = 1,
                      ray: bool = True) -> None:
    """``--workers N`` (a process pool of N; 1: one after another, in this process) and, with
    ``ray``, ``--ray-address`` (a running Ray cluster), for tasks called ``what``."""
    parser.add_argument("--workers", type=int, default=default_workers,
                        help=f"{what} in parallel on a process pool (default {default_workers}"
                             + ("" if default_workers != 1 else ": one after another, here") + ")")
    if ray:
        parser.add_argument("--ray-address", default=None,
                            help=f"run the {what} on this Ray cluster "
                                 "('auto' or HOST:PORT of a running head)")


def check_executor_args(args: argparse.Namespace) -> None:
    """Raises ValueError when ``--workers`` is below 1."""
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
