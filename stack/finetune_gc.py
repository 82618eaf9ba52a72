"""Fine-tunes GC on physics trial outcomes (and keeps it on its antipodal data).

Usage::

    # physics labels to train on: grasps of both detectors on training-stream instances
    python -m stack.physics_eval --object-set bbbcm --instances train --objects 40 --views 2 \\
        --grasps 15 --perturbations 0 --shake-cycles 2 --detector qd,gpd \\
        --qd-params '{standoff: 0.003}' --seed 11 --workers 2 --results out/physics/ft/train_s11.json
    python -m stack.finetune_gc --physics out/physics/ft/train_s11.json --out models/qd-physics/gc.pt

The samples, the mix, the metrics and what it writes: :mod:`stack.learning.finetune`. The same
arguments give the same weights. Exit status: 0 done, 2 bad arguments or unusable inputs.
"""
from __future__ import annotations

import argparse
import shlex
import sys

from stack.learning.finetune import FinetuneConfig, FinetuneError, finetune

D = FinetuneConfig   # the defaults of the flags


def parse_args(argv=None) -> FinetuneConfig:
    p = argparse.ArgumentParser(prog="python -m stack.finetune_gc", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--physics", nargs="+", required=True, help="--results paths of physics_eval runs")
    p.add_argument("--out", required=True, help="weights file to write (gc.pt; ROT is copied beside it)")
    p.add_argument("--base", default=D.base, help="GC weights to start from")
    p.add_argument("--mix-data", default=D.mix_data, help="the base's dataset (its GC input cache)")
    p.add_argument("--mix", type=float, default=D.mix, help="antipodal samples per physics sample and epoch")
    p.add_argument("--antipodal-val", type=int, default=D.antipodal_val,
                   help="antipodal validation samples (fixed draw)")
    p.add_argument("--epochs", type=int, default=D.epochs)
    p.add_argument("--lr", type=float, default=D.lr)
    p.add_argument("--momentum", type=float, default=D.momentum)
    p.add_argument("--batch", type=int, default=D.batch)
    p.add_argument("--val-every", type=int, default=D.val_every,
                   help="every Nth object of each category is physics validation")
    p.add_argument("--top", type=int, default=D.top, help="re-ranking precision of the best N per view")
    p.add_argument("--seed", type=int, default=D.seed)
    p.add_argument("--threads", type=int, default=D.threads)
    p.add_argument("--quiet", action="store_true")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = vars(p.parse_args(argv))
    cfg = FinetuneConfig(**{**args, "physics": tuple(args["physics"])},
                         command="python -m stack.finetune_gc " + " ".join(shlex.quote(a) for a in argv))
    try:
        cfg.validate()
    except FinetuneError as e:
        p.error(str(e))
    return cfg


def main(argv=None) -> int:
    cfg = parse_args(argv)
    try:
        finetune(cfg)
    except FinetuneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
