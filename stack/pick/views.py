"""Where the wrist camera looks: what the viewpoint's image covers of the table top, and the
search looks that cover the rest.

The loop's camera looks straight down from its viewpoint (``planner.view_position``) with its
image x along W's x (:func:`stack.motion.ik.look_down_camera_pose`, yaw 0), so its footprint on
the table plane is an axis-aligned rectangle: the 58 x 45 deg camera 0.55 m above the table sees
0.61 x 0.46 m of it. The table top of the default scene is 0.6 x 0.7 m, so two 12 cm strips
along its 0.6 m sides lie outside the image, and objects that roll there are never seen from the
viewpoint. :func:`search_looks` gives camera positions above those strips; the pick cycle looks
from them when a look from the viewpoint finds nothing executable (``stack.pick.cycle``, "Search
looks"). The positions assume the viewpoint's height; where the arm cannot reach a position
there, ``systems.pick_ik`` takes the camera up to 0.2 m lower, which sees less (for the default
table a search view 0.2 m lower still covers its strip).
"""
from __future__ import annotations

import math

import numpy as np

from stack.geometry.cloud import Intrinsics

#: Strips of the table top narrower than this outside the viewpoint's footprint are not
#: searched (m): an object there is partly in view, where a closer look reaches it.
MIN_STRIP = 0.02


def footprint(view_position, K: Intrinsics, table_z: float = 0.0) -> np.ndarray:
    """(4,) ``[x_lo, x_hi, y_lo, y_hi]`` (W, m): the rectangle of the plane z = ``table_z`` that
    the image of a camera at ``view_position`` looking straight down (yaw 0) covers.

    Raises ValueError when the camera is not above the plane."""
    p = np.asarray(view_position, float)
    h = float(p[2] - table_z)
    if not h > 0.0:
        raise ValueError(f"the camera at {p.tolist()} is not above the table plane z = {table_z}")
    bx0, bx1, by0, by1 = K.view_bounds()
    # image x is W's x; image y is -W's y (look_down_camera_pose: y_C = z_C x x_C, z_C = -z_W)
    return np.array([p[0] + h * bx0, p[0] + h * bx1, p[1] - h * by1, p[1] - h * by0])


def _tile(lo: float, hi: float, size: float) -> np.ndarray:
    """Centres of the fewest footprints of width ``size`` that cover [lo, hi], spread evenly
    (one at the middle when it fits in one)."""
    n = max(1, math.ceil((hi - lo) / size - 1e-9))
    if n == 1:
        return np.array([0.5 * (lo + hi)])
    return np.linspace(lo + 0.5 * size, hi - 0.5 * size, n)


def search_looks(table_center_xy, table_size_xy, table_z: float, view_position, K: Intrinsics,
                 min_strip: float = MIN_STRIP) -> np.ndarray:
    """(k, 2) camera positions (W, x y; the camera at the viewpoint's height) whose footprints
    cover the parts of the table top that the viewpoint's image does not.

    The uncovered part is cut into strips along the footprint's sides: the strips beyond its
    +y and -y sides run the table's whole length in x (corners included), those beyond its +x
    and -x sides span what is left between them. Each strip wider than ``min_strip`` is tiled
    with the fewest footprints (at the viewpoint's height) that cover it, centred on it. The
    order is +y, -y, +x, -x. Empty when the viewpoint sees the whole table top."""
    c, s = np.asarray(table_center_xy, float), np.asarray(table_size_xy, float)
    tx0, tx1, ty0, ty1 = c[0] - 0.5 * s[0], c[0] + 0.5 * s[0], c[1] - 0.5 * s[1], c[1] + 0.5 * s[1]
    vx0, vx1, vy0, vy1 = footprint(view_position, K, table_z)
    fx, fy = vx1 - vx0, vy1 - vy0
    looks = []
    # strips beyond +y and -y (on the table), the table's whole x range
    for lo, hi in ((max(vy1, ty0), ty1), (ty0, min(vy0, ty1))):
        if hi - lo > min_strip:
            looks += [(x, y) for y in _tile(lo, hi, fy) for x in _tile(tx0, tx1, fx)]
    ys0, ys1 = max(ty0, vy0), min(ty1, vy1)
    for lo, hi in ((max(vx1, tx0), tx1), (tx0, min(vx0, tx1))):  # beyond +x and -x, between those
        if hi - lo > min_strip and ys1 > ys0:
            looks += [(x, y) for x in _tile(lo, hi, fx) for y in _tile(ys0, ys1, fy)]
    return np.array(looks, float).reshape(-1, 2)
