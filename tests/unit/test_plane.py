"""The table plane fit (stack.geometry.plane): the table found under objects, and its refusals."""
import numpy as np
import pytest

from stack.geometry.plane import Plane, PlaneError, fit_table_plane, plane_from_height
from stack.groundtruth.render import look_at


def _camera(p_W=(0.05, -0.3, 0.55)):
    return look_at(np.array(p_W, float), (0.0, 0.0, 0.0))


def _grid(lo, hi, z, step):
    x, y = np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step))
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)


def _box_faces(centre, size, step=0.004):
    """Points on the top and the four sides of a box standing on z = 0."""
    cx, cy = centre
    sx, sy, sz = size
    pts = [_grid((cx - sx / 2, cy - sy / 2), (cx + sx / 2, cy + sy / 2), sz, step)]
    zs = np.arange(step, sz, step)
    for x in (cx - sx / 2, cx + sx / 2):
        ys = np.arange(cy - sy / 2, cy + sy / 2, step)
        Y, Z = np.meshgrid(ys, zs)
        pts.append(np.stack([np.full(Y.size, x), Y.ravel(), Z.ravel()], axis=1))
    for y in (cy - sy / 2, cy + sy / 2):
        xs = np.arange(cx - sx / 2, cx + sx / 2, step)
        X, Z = np.meshgrid(xs, zs)
        pts.append(np.stack([X.ravel(), np.full(X.size, y), Z.ravel()], axis=1))
    return np.concatenate(pts)


def _to_C(points_W, X_WC):
    X_CW = np.linalg.inv(X_WC)
    return points_W @ X_CW[:3, :3].T + X_CW[:3, 3]


def _truth_C(X_WC, z=0.0):
    """The plane z_W = z in C: normal row 2 of R_WC, offset the camera's height above it."""
    return X_WC[2, :3], X_WC[2, 3] - z


def test_the_table_under_boxes_is_found_with_its_normal_towards_the_camera():
    rng = np.random.default_rng(0)
    X_WC = _camera()
    table = _grid((-0.3, -0.25), (0.3, 0.25), 0.0, 0.004)
    objects = np.concatenate([_box_faces((-0.08, 0.02), (0.05, 0.06, 0.12)),
                              _box_faces((0.07, -0.04), (0.06, 0.04, 0.08))])
    p_W = np.concatenate([table, objects]) + rng.normal(0, 0.001, (len(table) + len(objects), 3))
    plane = fit_table_plane(_to_C(p_W, X_WC), seed=3)
    n, d = _truth_C(X_WC)
    assert np.degrees(np.arccos(np.clip(plane.normal @ n, -1, 1))) < 0.5
    assert plane.offset == pytest.approx(d, abs=0.002) and plane.offset > 0
    assert plane.inliers >= 0.95 * len(table) and plane.above >= 0.5 * len(objects)
    # the same cloud, the same seed: the same plane
    again = fit_table_plane(_to_C(p_W, X_WC), seed=3)
    np.testing.assert_array_equal(again.normal, plane.normal)


def test_a_large_box_top_nearer_the_camera_is_not_taken_for_the_table():
    X_WC = _camera((0.0, -0.1, 0.6))
    # a 25 x 25 cm box top 10 cm up holds more points than the table patch around it, which
    # still holds more than half as many
    top = _box_faces((0.0, 0.0), (0.25, 0.25, 0.10))
    ring = _grid((-0.16, -0.16), (0.16, 0.16), 0.0, 0.004)
    ring = ring[(np.abs(ring[:, 0]) > 0.125) | (np.abs(ring[:, 1]) > 0.125)]
    small = _box_faces((0.05, 0.03), (0.04, 0.04, 0.05))
    small[:, 2] += 0.10  # a small box standing on the big one
    p_W = np.concatenate([top, ring, small])
    assert (np.abs(p_W[:, 2] - 0.10) < 1e-9).sum() > len(ring)  # the box top is the larger plane
    plane = fit_table_plane(_to_C(p_W, X_WC))
    n, d = _truth_C(X_WC)
    assert plane.offset == pytest.approx(d, abs=0.002), "the farther plane, the table, wins"
    assert plane.normal @ n > 0.9999


def test_a_plane_with_nothing_above_it_is_no_table():
    X_WC = _camera()
    flat = _to_C(_grid((-0.3, -0.25), (0.3, 0.25), 0.0, 0.005), X_WC)
    with pytest.raises(PlaneError, match="no point lies above the table plane"):
        fit_table_plane(flat)
    rng = np.random.default_rng(1)
    with pytest.raises(PlaneError, match="no plane holds"):
        fit_table_plane(rng.uniform(-0.3, 0.3, (3000, 3)) + [0, 0, 0.6])
    with pytest.raises(PlaneError, match="an \\(M >= 3, 3\\) cloud"):
        fit_table_plane(np.zeros((2, 3)))


def test_the_table_frame_and_a_given_height():
    X_WC = _camera()
    n, d = _truth_C(X_WC)
    plane = Plane(n, d)
    X_CT = plane.frame()
    R = X_CT[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    rng = np.random.default_rng(2)
    p_C = rng.uniform(-0.2, 0.2, (50, 3)) + [0, 0, 0.5]
    p_T = (p_C - X_CT[:3, 3]) @ R
    np.testing.assert_allclose(p_T[:, 2], plane.heights(p_C), atol=1e-12)
    # z_W = 0.03 expressed in C: heights are z_W - 0.03
    given = plane_from_height(X_WC, 0.03)
    p_W = p_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    np.testing.assert_allclose(given.heights(p_C), p_W[:, 2] - 0.03, atol=1e-12)
    back = given.transformed(X_WC)
    np.testing.assert_allclose(back.normal, [0, 0, 1], atol=1e-12)
    assert back.offset == pytest.approx(-0.03)
