"""Which grasps across a lying prism do the labels accept, by friction coefficient?

    ./venv-run python tools/prism_friction_study.py [--side 0.05] [--length 0.10]

A prism of the object library (``stack.objects.procedural``: an equilateral triangle of side
``--side``, extruded ``--length`` along x) lying on a rectangular face, as the loop meets it.
Hands closing across its triangle at its middle (approach tilted 0-30 deg from vertical about
x; fingertips 5-20 mm above the table) are labelled by ``stack.groundtruth.labels.label_grasps``
(the object alone: fingers, palm and body free of it, both contacts in the friction cone)
with mu 0.5 (the labels' default), 0.6, 0.7, 0.8 and 0.89. The simulator's 2F-85 pads (mu
1.0) on the objects (0.8) combine to 0.89 in Drake (2 mu1 mu2 / (mu1 + mu2)). A sloped face
stands 30 deg off a horizontal closing axis, so below mu = tan 30 deg = 0.577 no hand across
the triangle is antipodal.
"""
from __future__ import annotations

import argparse

import numpy as np
import trimesh

from stack.geometry.grasp import make_pose
from stack.geometry.hand import default_hand
from stack.groundtruth.labels import label_grasps

TILTS_DEG = (0, 10, 20, 30)
TIPS_M = (0.005, 0.01, 0.015, 0.02)
MUS = (0.5, 0.6, 0.7, 0.8, 0.89)


def prism(side: float, length: float) -> trimesh.Trimesh:
    tri = [(-side / 2, 0.0), (side / 2, 0.0), (0.0, side * np.sqrt(3) / 2)]
    return trimesh.convex.convex_hull(np.array([(x, y, z) for x in (0.0, length) for (y, z) in tri]))


def hands_across(length: float, hand) -> tuple[np.ndarray, list[tuple[int, float]]]:
    """(N, 4, 4) hands at the prism's middle closing across its triangle, and (tilt, tips) each."""
    poses, desc = [], []
    for tilt in TILTS_DEG:
        t = np.radians(tilt)
        approach = np.array([0.0, np.sin(t), -np.cos(t)])
        closing = np.array([0.0, np.cos(t), np.sin(t)])
        for tips in TIPS_M:
            centre = np.array([length / 2, 0.0, tips + 0.5 * hand.finger_depth * np.cos(t)])
            poses.append(make_pose(approach, closing, centre))
            desc.append((tilt, tips))
    return np.array(poses), desc


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=float, default=0.05)
    ap.add_argument("--length", type=float, default=0.10)
    args = ap.parse_args(argv)
    hand = default_hand()
    mesh = prism(args.side, args.length)
    poses, desc = hands_across(args.length, hand)
    print(f"prism: side {1000 * args.side:.0f} mm, height {1000 * args.side * np.sqrt(3) / 2:.1f} mm, "
          f"length {1000 * args.length:.0f} mm; positive labels of {len(TIPS_M)} hands per tilt "
          f"(fingertips {', '.join(f'{1000 * t:.0f}' for t in TIPS_M)} mm above the table)")
    print("mu     cone   " + "  ".join(f"tilt {t:2d}" for t in TILTS_DEG))
    for mu in MUS:
        labels = label_grasps(mesh, np.eye(4), poses, hand, friction_coefficient=mu)
        per_tilt = [int(sum(lab for (t, _), lab in zip(desc, labels) if t == tilt)) for tilt in TILTS_DEG]
        cells = "  ".join(f"{n:4d}/{len(TIPS_M)}" for n in per_tilt)
        print(f"{mu:.2f}  {np.degrees(np.arctan(mu)):4.1f}   {cells}")


if __name__ == "__main__":
    main()
