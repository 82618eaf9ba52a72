"""Check: several sets of QD weights on one dataset split, side by side (ROT and GC metrics).

For choosing weights on validation data of their own: each folder's ``rot.pt`` and ``gc.pt``
(``stack.train``'s files; the shipped ones are ``models/qd``) is run on the inputs of a
dataset's split, built as ``stack.train`` builds them (and cached in DATA/cache the same way),
and scored by the trainer's own validation metrics (``stack.learning.trainer.evaluate_split``):
ROT average precision over the valid hypotheses, the precision of each point's 20 best
orientations and the loss; GC average precision, accuracy at 0.5 and the loss. Use the ``val``
split to choose; ``test`` is for the final table.

Usage: python benchmarks/compare_weights_on_data.py --data DIR [--split val] WEIGHTS_DIR ...
       [--json out/compare_weights.json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("weights", nargs="+", help="folders holding rot.pt and gc.pt")
    p.add_argument("--data", required=True, help="a dataset folder of stack.generate_data")
    p.add_argument("--split", default="val", choices=("train", "val", "test"))
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)

    import torch

    from stack.data.dataset import Dataset
    from stack.detection.descriptors import GCInput, RotInput
    from stack.detection.networks import WeightsError, load_network
    from stack.learning.trainer import cached_arrays, evaluate_split

    torch.set_num_threads(2)
    ds = Dataset(args.data)
    out = {"data": str(args.data), "split": args.split, "weights": {}}
    arrays = {}
    for folder in args.weights:
        res = {}
        for kind, input_cfg in (("rot", RotInput()), ("gc", GCInput())):
            try:
                net, _ = load_network(Path(folder) / f"{kind}.pt", kind, hand=ds.hand, input_config=input_cfg)
            except WeightsError as e:
                sys.exit(f"compare_weights_on_data: {e}")
            if kind not in arrays:
                arrays[kind] = cached_arrays(ds, kind, args.split, input_cfg, progress=True)
            res[kind] = evaluate_split(net, kind, arrays[kind])
        out["weights"][folder] = res
    print(f"\n{args.data}, split {args.split}: {out['weights'][args.weights[0]]['rot']['samples']} ROT "
          f"samples, {out['weights'][args.weights[0]]['gc']['samples']} GC samples")
    print(f"{'weights':40s} {'ROT AP':>8s} {'ROT top20':>10s} {'ROT loss':>9s} {'GC AP':>7s} {'GC acc':>7s} "
          f"{'GC loss':>8s}")
    for folder, r in out["weights"].items():
        print(f"{folder:40s} {r['rot']['average_precision']:8.4f} {r['rot']['top20_precision']:10.4f} "
              f"{r['rot']['loss']:9.4f} {r['gc']['average_precision']:7.4f} {r['gc']['accuracy']:7.4f} "
              f"{r['gc']['loss']:8.4f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"written: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
