"""Trains ROT or GC on a dataset of ``python -m stack.generate_data``.

Usage::

    python -m stack.train rot --data data/household300 --out models/qd/rot.pt --epochs 8 --seed 0
    python -m stack.train gc  --data data/household300 --out models/qd/gc.pt  --epochs 8 --seed 0
    python -m stack.train gc  --data data/scenes300 --data data/household300 --out gc_mixed.pt

The hand is the dataset's (``stack.generate_data --hand``), recorded in the weights; ``--hand
FILE`` only checks that it is that one (a dataset made for another hand is refused).

The inputs, the recipe, the checkpoints it resumes from and what it writes:
:mod:`stack.learning.trainer`. Exit status: 0 done, 2 bad arguments or an unusable dataset, 130
interrupted (run the same command again to resume).
"""
from __future__ import annotations

import argparse
import shlex
import sys

from stack.geometry.hand import add_hand_arg
from stack.learning.trainer import TrainConfig, TrainError, train

D = TrainConfig   # the defaults of the flags


def parse_args(argv=None) -> TrainConfig:
    p = argparse.ArgumentParser(prog="python -m stack.train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=("rot", "gc"), help="which network")
    p.add_argument("--data", required=True, action="append",
                   help="a dataset folder written by stack.generate_data; give it again to train on "
                        "the union of several (one hand)")
    p.add_argument("--out", required=True,
                   help="weights file to write (.pt; its .pt.json and a .ckpt go beside it)")
    p.add_argument("--epochs", type=int, default=D.epochs)
    p.add_argument("--seed", type=int, default=D.seed)
    p.add_argument("--batch", type=int, default=D.batch)
    p.add_argument("--lr", type=float, default=D.lr)
    p.add_argument("--momentum", type=float, default=D.momentum)
    p.add_argument("--lr-decay", type=float, default=D.lr_decay, help="learning-rate factor per epoch")
    p.add_argument("--max-train", type=int, default=D.max_train,
                   help="train on at most this many samples (0: all)")
    p.add_argument("--gc-extra-per-view", type=int, default=D.gc_extra_per_view,
                   help="GC: hypotheses per view added to the stored balanced poses, drawn uniformly "
                        "from the valid ones (0: the stored poses only)")
    p.add_argument("--threads", type=int, default=D.threads, help="torch threads")
    p.add_argument("--cache", default=D.cache,
                   help="folder of cached inputs (default DATA/cache; '' for none)")
    add_hand_arg(p, help="hand geometry file the weights are for: must be the hand the dataset was made "
                         "with (default: the dataset's)")
    p.add_argument("--quiet", action="store_true")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = vars(p.parse_args(argv))
    args["data"] = args["data"][0] if len(args["data"]) == 1 else tuple(args["data"])
    cfg = TrainConfig(**args, command="python -m stack.train " + " ".join(shlex.quote(a) for a in argv))
    try:
        cfg.validate()
    except TrainError as e:
        p.error(str(e))
    return cfg


def main(argv=None) -> int:
    cfg = parse_args(argv)
    try:
        train(cfg)
    except TrainError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: run the same command again to resume after the last finished epoch",
              file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
