"""Grasps on your own data: a point cloud or a depth image in, the best grasps out.

Usage::

    python -m stack.detect scene.ply                       # .ply .pcd .npy .npz: N x 3, metres, in C
    python -m stack.detect depth.png --intrinsics cam.yaml # 16-bit PNG in mm (.npy/.exr: metres)
    python -m stack.detect scene.pcd --camera-pose X_WC.txt --table-z 0.0 --detector gpd --top 5

Prints the best grasps, writes grasps.json, grasps.rrd and grasps.png into --out (default
out/detect/<input stem>/). The work: :func:`stack.detection.on_data.detect_file`; the files:
:func:`stack.io.detection_outputs.write_detection`.
Exit status: 0 grasps found, 1 none found (the files still written), 2 bad input.
"""
from __future__ import annotations

import argparse
import sys

from stack.detection.interface import DETECTORS
from stack.detection.on_data import TABLE_CLEARANCE, detect_file
from stack.geometry.hand import add_hand_arg
from stack.io.cloud_files import InputError
from stack.io.detection_outputs import default_out_dir, format_grasp_table, write_detection


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m stack.detect", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", help="a cloud (.ply, .pcd, .npy, .npz; N x 3 metres) or a depth image "
                   "(.png in millimetres, .npy/.npz/.exr in metres)")
    p.add_argument("--intrinsics", default=None, help="yaml with fx, fy, cx, cy, width, height and "
                   "optionally depth_scale (metres per unit): needed for a depth image")
    p.add_argument("--camera-pose", default=None, help="X_WC, a 4x4 in a .npy, .txt or .yaml "
                   "(default: none, results in the camera frame C)")
    p.add_argument("--cloud-frame", choices=("camera", "world"), default="camera",
                   help="the frame the cloud's points are in (world needs --camera-pose)")
    p.add_argument("--scale", type=float, default=1.0, help="multiplies the input's numbers "
                   "(0.001 for a cloud in millimetres)")
    table = p.add_mutually_exclusive_group()
    table.add_argument("--table-z", type=float, default=None, help="the table's height in W "
                       "(needs --camera-pose); default: found by a plane fit")
    table.add_argument("--no-table", action="store_true", help="no table: grasp any point")
    p.add_argument("--table-clearance", type=float, default=TABLE_CLEARANCE, help="with a table, "
                   "grasps whose open hand reaches lower than this above it are dropped, metres "
                   f"(default {TABLE_CLEARANCE:g}, the loop's)")
    p.add_argument("--detector", default="qd", help=f"one of {', '.join(d for d in DETECTORS)} "
                   "(the oracle needs ground truth and is refused)")
    p.add_argument("--weights", default=None, help="folder with rot.pt and gc.pt (default models/qd)")
    add_hand_arg(p)
    p.add_argument("--top", type=int, default=10, help="grasps shown and drawn (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the detector's draws and the plane fit")
    p.add_argument("--out", default=None, help="output folder (default out/detect/<input stem>/)")
    args = p.parse_args(sys.argv[1:] if argv is None else list(argv))
    if args.top < 1:
        p.error(f"--top must be >= 1, got {args.top}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    table = None if args.no_table else ("fit" if args.table_z is None else args.table_z)
    try:
        result = detect_file(args.input, intrinsics=args.intrinsics, camera_pose=args.camera_pose,
                             cloud_frame=args.cloud_frame, scale=args.scale, table=table,
                             detector=args.detector, hand=args.hand, weights=args.weights,
                             seed=args.seed, table_clearance=args.table_clearance)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_grasp_table(result, args.top))
    paths = write_detection(result, args.out or default_out_dir(args.input), top=args.top)
    t = result.timing
    print(f"timing: read {t['read']:.3f} s, table {t['table']:.3f} s, detect {t['detect']:.3f} s, "
          f"total {t['total']:.3f} s")
    for path in paths.values():
        print(f"wrote {path}")
    return 0 if len(result.grasps) else 1


if __name__ == "__main__":
    sys.exit(main())
