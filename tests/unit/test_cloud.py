"""Depth images to clouds."""
import numpy as np
import pytest

from stack.geometry.cloud import (
    CloudError,
    Intrinsics,
    check_cloud,
    depth_to_points,
    transform_points,
    view_bounds,
    voxel_downsample,
)


def test_plane_back_projects_to_its_depth_and_field_of_view():
    K = Intrinsics.from_fov(64, 48, 58.0)
    depth = np.full((48, 64), 0.5)
    p = depth_to_points(depth, K)
    assert p.shape == (64 * 48, 3)
    np.testing.assert_allclose(p[:, 2], 0.5)
    half_width = 0.5 * np.tan(np.deg2rad(29.0))
    assert abs(p[:, 0].max() - half_width * (63 - K.cx) / (0.5 * 64)) < 1e-9
    # the principal point projects on the optical axis
    np.testing.assert_allclose(np.median(p[:, :2], axis=0), [0, 0], atol=1e-3)


def test_view_bounds_are_the_image_borders_whatever_the_depth():
    K = Intrinsics.from_fov(64, 48, 58.0)
    depth = np.random.default_rng(0).uniform(0.3, 1.5, (48, 64))
    b = view_bounds(depth_to_points(depth, K))
    np.testing.assert_allclose(b, [-K.cx / K.fx, (63 - K.cx) / K.fx, -K.cy / K.fy, (47 - K.cy) / K.fy])
    np.testing.assert_allclose(K.view_bounds(), b)
    # points behind the camera or not finite do not count; nothing in front: NaN
    p = np.array([[0.1, 0.0, 1.0], [5.0, 5.0, -1.0], [np.nan, 0.0, 1.0], [-0.2, 0.1, 0.5]])
    np.testing.assert_allclose(view_bounds(p), [-0.4, 0.1, 0.0, 0.2])
    assert np.isnan(view_bounds(p[1:3])).all()


def test_invalid_pixels_are_dropped_and_noise_is_seeded():
    K = Intrinsics.from_fov(8, 6, 58.0)
    depth = np.full((6, 8), 1.0)
    depth[0, 0], depth[1, 1], depth[2, 2] = np.nan, np.inf, 5.0
    assert len(depth_to_points(depth, K, depth_max=2.0)) == 45
    a = depth_to_points(depth, K, depth_max=2.0, noise_std=0.01, rng=np.random.default_rng(1))
    b = depth_to_points(depth, K, depth_max=2.0, noise_std=0.01, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    with pytest.raises(CloudError, match="intrinsics"):
        depth_to_points(np.ones((5, 8)), K)


def test_check_cloud_transform_and_downsample():
    with pytest.raises(CloudError, match="0 finite points"):
        check_cloud(np.full((3, 3), np.nan))
    with pytest.raises(CloudError, match=r"\(M, 3\)"):
        check_cloud(np.zeros((3, 2)))
    X = np.eye(4)
    X[:3, 3] = [1, 2, 3]
    np.testing.assert_allclose(transform_points(X, np.zeros((2, 3))), [[1, 2, 3]] * 2)
    pts = np.array([[0, 0, 0], [0.001, 0, 0], [0.02, 0, 0]], float)
    assert len(voxel_downsample(pts, 0.01)) == 2
