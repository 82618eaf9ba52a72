"""Antipodal-detection evaluation of QD, QD:ROT, QD:GC and GPD on held-out objects.

Usage::

    python -m stack.evaluate --object-set household --objects 45 --views 10 --seed 1 \\
        --results out/eval.json --plots out/eval_plots \\
        [--hand models/franka_hand/hand_geometry.yaml --weights DIR] [--scenes 45]

The protocol (test data, methods, labels, metrics, plots): :mod:`stack.evaluation.benchmark`.
Exit status: 0 done, 2 bad arguments, unusable weights or an object set that overlaps training.
"""
from __future__ import annotations

import argparse
import json
import sys

from stack.evaluation.benchmark import (
    METHODS,
    BenchmarkConfig,
    BenchmarkError,
    format_benchmark,
    parse_methods,
    plot_benchmark,
    run_benchmark,
)
from stack.executor.options import add_executor_args
from stack.geometry.hand import add_hand_arg
from stack.io.files import atomic_write, to_json

D = BenchmarkConfig   # the defaults of the flags


def _methods_arg(text: str) -> list[str]:
    try:
        return parse_methods(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def parse_args(argv=None) -> tuple[BenchmarkConfig, argparse.Namespace]:
    p = argparse.ArgumentParser(prog="python -m stack.evaluate", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object-set", required=True, help="named set (household, bbbcm) or a folder of meshes")
    p.add_argument("--objects", type=int, default=D.objects, help=f"object instances (default {D.objects})")
    p.add_argument("--views", type=int, default=D.views, help="views per object (paper: 20)")
    p.add_argument("--samples", type=int, default=D.samples, help="points sampled per view (paper: 100)")
    p.add_argument("--methods", type=_methods_arg, default=list(METHODS),
                   help=f"comma-separated, from {','.join(METHODS)}")
    p.add_argument("--seed", type=int, default=D.seed, help="seed of the instances, views and samples "
                   f"(not the training data's: default {D.seed})")
    p.add_argument("--weights", default=None, help="folder with rot.pt and gc.pt (default models/qd)")
    p.add_argument("--eval-data", default=None, help="where the test views go (default data/eval/...)")
    add_hand_arg(p, help="hand geometry file to evaluate with: the test views are labelled with it and "
                         "the weights must be made for it (default: the Robotiq 2F-85's)")
    add_executor_args(p, "chunks of test views", default_workers=D.workers, ray=False)
    p.add_argument("--threads", type=int, default=D.threads, help="torch threads")
    p.add_argument("--results", default=None, help="results JSON to write")
    p.add_argument("--plots", default=None, help="folder for pr.png, pdps.png, per_category.png")
    p.add_argument("--scenes", type=int, default=D.scenes,
                   help="evaluate on N table-top scenes of the instances instead of isolated objects "
                        "(--views per scene; labels on the whole scene; default 0)")
    p.add_argument("--quiet", action="store_true")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = p.parse_args(argv)
    cfg = BenchmarkConfig(object_set=args.object_set, objects=args.objects, views=args.views,
                          samples=args.samples, methods=tuple(args.methods), seed=args.seed,
                          weights=args.weights, eval_data=args.eval_data, hand=args.hand,
                          workers=args.workers, threads=args.threads, quiet=args.quiet, scenes=args.scenes,
                          command="python -m stack.evaluate " + " ".join(argv))
    try:
        cfg.validate()
    except BenchmarkError as e:
        p.error(str(e))
    return cfg, args


def main(argv=None) -> int:
    cfg, args = parse_args(argv)
    try:
        results = run_benchmark(cfg)
    except BenchmarkError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_benchmark(results))
    c = results["comparisons"]
    if c:
        print(json.dumps(c, indent=1))
    if args.results:
        atomic_write(args.results, to_json(results, indent=1) + "\n")
        print(f"wrote {args.results}")
    if args.plots:
        for path in plot_benchmark(results, args.plots):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
