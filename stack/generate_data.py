"""Training data for ROT and GC: rendered single views of randomly scaled objects, labelled grasps.

Usage::

    python -m stack.generate_data --object-set household --views 20 --samples 100 --out data/qd300 \\
        [--objects 300] [--workers 2] [--seed 0] [--chunk-size 20] [--split 0.7,0.15,0.15] \\
        [--gc-per-view 100] [--max-cloud-points 8192] [--noise-std 0.0] \\
        [--depth-noise none|structured_light] [--ray-address ADDRESS] \\
        [--hand models/franka_hand/hand_geometry.yaml] [--scenes N [--scene-objects 1,10]] \\
        [--label-friction 0.5]

The pipeline is :mod:`stack.data.generate`, the files it writes :mod:`stack.data.format` (both
below the options); :class:`stack.data.dataset.Dataset` reads them.

Exit status: 0 done; 2 bad input (unknown object set, empty folder, bad argument, arguments that
differ from DIR's); 1 a write failed (disk full...) or a chunk raised; 130 interrupted. After 1
or 130, rerunning the same command resumes.
"""
from __future__ import annotations

import argparse
import logging
import sys

from stack.data import format as data_format
from stack.data import generate as data_generate
from stack.data.generate import BadInput, ChunkFailed, DataConfig, generate, make_config
from stack.executor.options import add_executor_args, available_cpus, check_executor_args
from stack.geometry.depth_noise import NAMED as NAMED_NOISE
from stack.geometry.hand import add_hand_arg


def _split_arg(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated fractions, got {text!r}") from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated fractions, got {text!r}")
    return parts


def _pair_arg(text: str) -> tuple[int, int]:
    try:
        lo, hi = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two comma-separated counts FEWEST,MOST, "
                                         f"got {text!r}") from None
    return lo, hi


def _details() -> str:
    """The help's closing text: the pipeline and the files, from the library's docstrings (their
    opening paragraphs, which say where they belong, left out)."""
    return data_generate.__doc__.split("\n\n", 2)[2] + "\n" + data_format.__doc__.split("\n\n", 1)[1]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m stack.generate_data", description=__doc__,
                                epilog=_details(),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object-set", required=True, help="named set (household, bbbcm) or a folder of meshes")
    p.add_argument("--views", type=int, required=True, help="views per object (paper: 20)")
    p.add_argument("--samples", type=int, default=100, help="points sampled per view (paper: 100)")
    p.add_argument("--out", required=True, help="dataset folder (created; an existing one is resumed)")
    p.add_argument("--objects", type=int, default=None,
                   help="object instances (default: 300 for a named set, one per usable mesh of a folder)")
    add_executor_args(p, "chunks", default_workers=available_cpus())
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk-size", type=int, default=20, help="views per chunk file (default 20)")
    p.add_argument("--split", type=_split_arg, default=(0.7, 0.15, 0.15), help="train,val,test fractions")
    p.add_argument("--gc-per-view", type=int, default=100,
                   help="most balanced GC poses per view (default 100)")
    p.add_argument("--max-cloud-points", type=int, default=8192, help="cap on each view's stored cloud")
    p.add_argument("--noise-std", type=float, default=0.0, help="Gaussian depth noise, metres (default 0)")
    p.add_argument("--depth-noise", default="none", choices=sorted(NAMED_NOISE),
                   help="the camera's noise model (stack.geometry.depth_noise): axial noise growing "
                        "with depth, disparity steps, dropout at depth edges (default none)")
    p.add_argument("--scenes", type=int, default=0,
                   help="make N table-top scenes of the objects instead of isolated objects (the "
                        "wrist camera's views, labels on the whole scene; --views per scene; "
                        "stack.data.scenes)")
    p.add_argument("--label-friction", type=float, default=data_generate.DEFAULT_FRICTION_COEFFICIENT,
                   metavar="MU",
                   help="friction coefficient of the labels' antipodal test: the friction cone's "
                        "half-angle is atan(MU) (default 0.5, the paper's); recorded in the manifest")
    p.add_argument("--scene-objects", type=_pair_arg, default=(1, 10), metavar="FEWEST,MOST",
                   help="objects per scene (default 1,10)")
    add_hand_arg(p, help="hand geometry file the hypotheses are pushed and labelled with (default: "
                         "the Robotiq 2F-85's, models/robotiq_2f85/hand_geometry.yaml); recorded in "
                         "the manifest, and a resume with another hand is refused")
    p.add_argument("--max-chunks", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def config_from_args(args: argparse.Namespace) -> DataConfig:
    """The DataConfig of parsed arguments (:func:`stack.data.generate.make_config`)."""
    return make_config(args.object_set, views=args.views, samples=args.samples, objects=args.objects,
                       seed=args.seed, chunk_size=args.chunk_size, split=args.split,
                       gc_per_view=args.gc_per_view, max_cloud_points=args.max_cloud_points,
                       noise_std=args.noise_std, scenes=args.scenes, scene_objects=args.scene_objects,
                       depth_noise=args.depth_noise, label_friction=args.label_friction)


def main(argv=None) -> int:
    """CLI entry point; returns the exit status (see the module doc)."""
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        try:
            check_executor_args(args)
        except ValueError as e:
            raise BadInput(str(e)) from None
        m = generate(config_from_args(args), args.out, hand=args.hand, workers=args.workers,
                     progress=not args.no_progress, max_chunks=args.max_chunks, ray_address=args.ray_address)
    except BadInput as e:
        print(f"generate_data: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"generate_data: error: {e}\nFree space (or fix the folder) and rerun the same command "
              "to resume.", file=sys.stderr)
        return 1
    except ChunkFailed as e:
        print(f"generate_data: error: {e}\nThe chunks made so far are kept; rerun to resume.",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"generate_data: interrupted; the finished chunks are kept in {args.out}. "
              "Rerun the same command to resume.", file=sys.stderr)
        return 130
    t = m["totals"]
    print(f"generate_data: {args.out}: {m['chunks_done']}/{m['chunks_expected']} chunks "
          f"({'complete' if m['complete'] else 'INCOMPLETE'}), {t['views']} views "
          f"({t['views_skipped']} skipped), {t['rot_labels']} ROT labels ({t['rot_positives']} positive), "
          f"{t['gc_poses']} GC poses ({t['gc_positives']} positive), {m['elapsed_s_this_run']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
