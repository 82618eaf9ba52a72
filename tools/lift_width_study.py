"""Does a lift off the table keep the closing region's width? A book against a lying cylinder.

    ./venv-run python tools/lift_width_study.py

Synthetic clouds on the table plane z = 0: a book lying flat (0.12 x 0.064 x 0.026 m, its top
and four sides) and a cylinder lying along x (radius 16 mm, the half a camera above sees). Over
each one's middle, hands closing across it, tilted 0-35 deg about x, centred on their points
(``stack.selection.hierarchy.center_on_points``) and set 0, 2 or 4 mm above the table, are backed
off by ``lift_off_table`` (at most 8 mm). Prints how far each was backed off and the closing
region's extent along its closing axis before and after (``closing_extents``): a rule that kept a
lift only where that extent stays as wide would tell the book (whose vertical sides a lifted hand
still holds) from the cylinder (above whose equator it slips) only if the two differed here.
"""
from __future__ import annotations

import numpy as np

from stack.detection.descriptors import closing_extents
from stack.geometry.grasp import Grasps, make_pose
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import lowest_height
from stack.selection.hierarchy import center_on_points, lift_off_table


def book_points(center=(0.5, 0.0, 0.013), size=(0.12, 0.064, 0.026), step=0.002) -> np.ndarray:
    """Points on the top and the four sides of a box lying on the table."""
    c, s = np.asarray(center), np.asarray(size) / 2
    pts = []
    for ax in range(3):
        for sign in ((1,) if ax == 2 else (-1, 1)):
            o = [i for i in range(3) if i != ax]
            a, b = np.meshgrid(*(np.arange(-s[i], s[i] + 1e-9, step) for i in o), indexing="ij")
            q = np.zeros((a.size, 3))
            q[:, ax] = sign * s[ax]
            q[:, o[0]], q[:, o[1]] = a.ravel(), b.ravel()
            pts.append(q + c)
    return np.concatenate(pts)


def cylinder_points(center=(0.5, 0.0), radius=0.016, length=0.12, step=0.002) -> np.ndarray:
    """The upper half (and a little more) of a cylinder lying along x on the table."""
    theta = np.linspace(-0.1, np.pi + 0.1, int(np.pi * radius / step))
    x, t = np.meshgrid(np.arange(-length / 2, length / 2, step), theta)
    return np.stack([x.ravel() + center[0], radius * np.cos(t.ravel()) + center[1],
                     radius + radius * np.sin(t.ravel())], axis=1)


def hand_at(position, approach, closing) -> Grasps:
    return Grasps(make_pose(approach, closing, np.asarray(position, float))[None], np.array([0.085]),
                  np.array([0.9]))


def main() -> int:
    hand = default_hand()
    for name, pts, height in (("book", book_points(), 0.026), ("cylinder", cylinder_points(), 0.032)):
        for deg in (0, 15, 25, 35):
            approach = np.array([0.0, np.sin(np.radians(deg)), -np.cos(np.radians(deg))])
            closing = np.cross(approach, [1.0, 0.0, 0.0])
            closing /= np.linalg.norm(closing)
            start = hand_at([0.5, 0.0, height / 2], approach, closing)
            centred = center_on_points(pts, start, hand, margin=0.01)
            for above in (0.0, 0.002, 0.004):
                g = hand_at(centred.positions[0], approach, closing)
                g.poses[0, 2, 3] += above - lowest_height(g.poses, hand)[0]
                before = closing_extents(pts, g.poses, hand)
                lifted, back = lift_off_table(pts, g, hand, table_z=0.0, max_back=0.008)
                after = closing_extents(pts, lifted.poses, hand)
                print(f"{name:>8} tilt {deg:2d} deg, {above * 1e3:.0f} mm above the table: backed off "
                      f"{back[0] * 1e3:.0f} mm, width {1e3 * (before[2][0] - before[1][0]):5.1f} -> "
                      f"{1e3 * (after[2][0] - after[1][0]):5.1f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
