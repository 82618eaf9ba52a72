"""stack.pick.views: the viewpoint's footprint on the table and the search looks beyond it."""
from __future__ import annotations

import numpy as np
import pytest

from stack.geometry.cloud import Intrinsics, depth_to_points
from stack.motion.ik import look_down_camera_pose
from stack.pick.views import footprint, search_looks

K = Intrinsics.from_fov(640, 480, 58.0)


def _seen_xy(view_position, table_z=0.0, K=K):
    """x y (W) of the points a camera at view_position sees on the plane z = table_z."""
    h = view_position[2] - table_z
    points_C = depth_to_points(np.full((K.height, K.width), h), K, depth_max=10.0)
    X = look_down_camera_pose(np.asarray(view_position, float))
    return (points_C @ X[:3, :3].T + X[:3, 3])[:, :2]


def test_the_footprint_is_what_the_camera_sees_of_the_plane():
    # an off-centre principal point tells the image's y from W's -y
    off_centre = Intrinsics(640, 480, 577.3, 577.3, 250.0, 150.0)
    cases = (([0.5, 0.0, 0.55], 0.0, K), ([0.3, -0.2, 0.4], 0.05, K), ([0.5, 0.1, 0.5], 0.0, off_centre))
    for p, z, k in cases:
        xy = _seen_xy(p, z, k)
        np.testing.assert_allclose(footprint(p, k, z), [xy[:, 0].min(), xy[:, 0].max(),
                                                        xy[:, 1].min(), xy[:, 1].max()], atol=1e-9)
    x0, x1, y0, y1 = footprint([0.5, 0.1, 0.5], off_centre)
    # more of the image lies right of cx (W's +x) and below cy (image +y: W's -y)
    assert x1 - 0.5 > 0.5 - x0 and 0.1 - y0 > y1 - 0.1
    with pytest.raises(ValueError, match="not above the table"):
        footprint([0.5, 0.0, 0.0], K, 0.0)


def _covered(looks, view, z, table_lo, table_hi, step=0.005):
    """Whether every point of a grid over the table lies in the viewpoint's or a search look's
    footprint (the searches at the viewpoint's height)."""
    gx, gy = np.meshgrid(np.arange(table_lo[0], table_hi[0] + 1e-9, step),
                         np.arange(table_lo[1], table_hi[1] + 1e-9, step))
    g = np.stack([gx.ravel(), gy.ravel()], 1)
    inside = np.zeros(len(g), bool)
    for p in [view[:2], *looks]:
        x0, x1, y0, y1 = footprint([p[0], p[1], view[2]], K, z)
        e = 1e-9
        inside |= (g[:, 0] >= x0 - e) & (g[:, 0] <= x1 + e) & (g[:, 1] >= y0 - e) & (g[:, 1] <= y1 + e)
    return inside.all()


def test_the_default_table_gets_one_search_look_above_each_strip_beyond_the_image():
    view = [0.5, 0.0, 0.55]
    looks = search_looks([0.5, 0.0], [0.6, 0.7], 0.0, view, K)
    # the image covers x 0.196-0.804 and y -0.228-0.228 of the 0.6 x 0.7 m top at x 0.5
    assert looks.shape == (2, 2)
    np.testing.assert_allclose(looks[:, 0], 0.5)
    np.testing.assert_allclose(looks[:, 1], [(0.228176 + 0.35) / 2, -(0.228176 + 0.35) / 2], atol=1e-5)
    assert _covered(looks, view, 0.0, (0.2, -0.35), (0.8, 0.35))
    assert not _covered([], view, 0.0, (0.2, -0.35), (0.8, 0.35))


@pytest.mark.parametrize("center, size, view", [
    ([0.5, 0.0], [1.2, 1.4], [0.5, 0.0, 0.55]),        # a table larger than the image each way
    ([0.6, 0.1], [0.9, 0.5], [0.5, 0.0, 0.55]),        # off-centre, longer in x
    ([0.5, 0.0], [0.6, 0.7], [0.5, 0.0, 0.35]),        # a lower camera sees less
    ([1.5, 0.0], [0.4, 0.4], [0.5, 0.0, 0.55]),        # a table wholly outside the image
])
def test_the_search_looks_cover_every_table_top(center, size, view):
    lo, hi = np.subtract(center, np.divide(size, 2)), np.add(center, np.divide(size, 2))
    looks = search_looks(center, size, 0.0, view, K, min_strip=0.0)
    assert len(looks) >= 1 and _covered(looks, view, 0.0, lo, hi)


def test_a_table_inside_the_image_needs_no_search_and_thin_strips_are_left():
    assert search_looks([0.5, 0.0], [0.4, 0.4], 0.0, [0.5, 0.0, 0.55], K).shape == (0, 2)
    # 1 cm beyond the image on each side: within the closer look's reach, not searched
    x0, x1, y0, y1 = footprint([0.5, 0.0, 0.55], K)
    thin = search_looks([0.5, 0.0], [x1 - x0 + 0.02, y1 - y0 + 0.02], 0.0, [0.5, 0.0, 0.55], K)
    assert thin.shape == (0, 2)
