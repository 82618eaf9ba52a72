"""Single-view depth rendering (stack.groundtruth.render): geometry of known shapes, camera poses, errors.

Camera C: +z_C out of the lens, +x_C right, +y_C down (Drake/OpenCV). Default intrinsics
640 x 480, 58 deg horizontal field of view: fx = 320 / tan(29 deg) = 577.3 px.
"""
import math

import numpy as np
import pytest
import trimesh

from stack.geometry.cloud import Intrinsics, depth_to_points
from stack.groundtruth.render import (
    RenderError,
    default_intrinsics,
    look_at,
    random_scale,
    render_view,
    view_poses,
)

K = default_intrinsics()


def camera_above(distance=0.5):
    """Camera on +z_O at ``distance``, looking down at the origin."""
    return look_at([0.0, 0.0, distance])


def test_sphere_points_normals_depth_and_count():
    r = 0.03
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    X_OC = view_poses(1, rng=3)[0]
    view = render_view(sphere, X_OC)
    p_CO = view.X_CO[:3, 3]                     # the sphere's centre in C
    dist = np.linalg.norm(view.points_C - p_CO, axis=1)
    # Facets of a level-5 icosphere sag by about r * (edge / r)^2 / 8 ~ 5 um.
    np.testing.assert_allclose(dist, r, atol=2e-5, err_msg="rendered points off the sphere")
    radial = (view.points_C - p_CO) / dist[:, None]
    cos = np.einsum("ij,ij->i", radial, view.normals_C)
    assert cos.min() > 0.999, f"normals not radial: min cos {cos.min():.5f}"
    np.testing.assert_allclose(np.linalg.norm(view.normals_C, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", view.normals_C, -view.points_C) > 0), "normal facing away"
    # Image centre (between pixels 319/320 and 239/240): those rays are sqrt(2) * 0.5 px =
    # 1.2 mrad off axis, 0.58 mm from the sphere's top at 0.47 m, where the sphere has dropped
    # 0.58^2 / (2 r) = 5.6 um; faceting adds up to ~5 um.
    centre = view.depth[239:241, 319:321]
    np.testing.assert_allclose(centre, 0.5 - r, atol=2e-5, err_msg="depth at the image centre")
    # Silhouette: a disc of angular radius asin(r / 0.5), so about pi (fx tan asin(r/d))^2 px.
    radius_px = K.fx * math.tan(math.asin(r / 0.5))
    expected = math.pi * radius_px ** 2
    assert abs(len(view) - expected) < 0.02 * expected, f"{len(view)} returns, expected ~{expected:.0f}"
    assert np.isinf(view.depth).sum() == K.width * K.height - len(view), "no-return pixels are inf"
    assert view.depth.dtype == np.float32 and view.depth.shape == (480, 640)
    assert not view.touches_border


def test_cube_face_on():
    s = 0.05
    cube = trimesh.creation.box((s, s, s))
    view = render_view(cube, camera_above())
    np.testing.assert_allclose(view.points_C[:, 2], 0.5 - s / 2, atol=1e-6,
                               err_msg="a face seen face-on is at one depth")
    np.testing.assert_allclose(view.normals_C, np.tile([0.0, 0.0, -1.0], (len(view), 1)), atol=1e-6,
                               err_msg="the face's normal points back at the camera")
    side_px = K.fx * s / (0.5 - s / 2)           # 60.8 px
    assert abs(len(view) - side_px ** 2) < 2 * 2 * side_px, f"{len(view)} px, expected ~{side_px ** 2:.0f}"
    assert np.all(np.abs(view.points_C[:, :2]) <= s / 2 + 1e-9), "points outside the face"
    # The image is upright: +x_C is horizontal in O, +y_C "down" projects onto O's -y here.
    np.testing.assert_allclose(view.X_OC[:3, 2], [0, 0, -1], atol=1e-12)
    # The depth image back-projects to the same points (stack.geometry.cloud agrees on the conventions).
    np.testing.assert_allclose(depth_to_points(view.depth, K), view.points_C, atol=1e-6)
    # And the returns in O lie on the cube's top face.
    np.testing.assert_allclose(view.points_O()[:, 2], s / 2, atol=1e-6)


def test_view_poses_on_the_sphere_look_at_the_centre():
    poses = view_poses(500, rng=0)
    p = poses[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 0.5, atol=1e-12, err_msg="radius 0.5 m")
    z = poses[:, :3, 2]
    np.testing.assert_allclose(z, -p / 0.5, atol=1e-12, err_msg="z_C must point at the centre")
    R = poses[:, :3, :3]
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3), (500, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, 0] @ [0, 0, 1], 0.0, atol=1e-12, err_msg="x_C horizontal")
    assert np.all(poses[:, :3, 1] @ [0, 0, 1] <= 1e-12), "y_C must point down"
    # The whole sphere, uniform by area: z uniform in [-0.5, 0.5] m, so each tenth of that
    # range holds a tenth of the views (binomial: 50 +- 7 of 500).
    counts = np.histogram(p[:, 2], bins=10, range=(-0.5, 0.5))[0]
    assert counts.min() > 25 and counts.max() < 75, f"not uniform by area: {counts}"
    np.testing.assert_array_equal(view_poses(5, rng=0), poses[:5], err_msg="not reproducible")
    upper = view_poses(200, 0.5, np.random.default_rng(1), elevation_range_deg=(0, 90))
    assert np.all(upper[:, 2, 3] >= 0), "upper hemisphere only"
    rolled = view_poses(50, rng=2, roll=True)
    np.testing.assert_allclose(rolled[:, :3, 2], -rolled[:, :3, 3] / 0.5, atol=1e-12)
    assert view_poses(0, rng=0).shape == (0, 4, 4)
    with pytest.raises(ValueError):
        view_poses(3, rng=0, elevation_range_deg=(10, -10))
    # Poles: looking straight down or up still gives a proper, upright-ish frame.
    for X in (look_at([0, 0, 0.5]), look_at([0, 0, -0.5])):
        np.testing.assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=1e-12)
        assert np.linalg.det(X[:3, :3]) > 0


def test_every_view_of_an_object_renders():
    box = trimesh.creation.box((0.05, 0.03, 0.08))
    for X_OC in view_poses(20, rng=4):
        view = render_view(box, X_OC)
        assert len(view) > 1000
        assert np.all(np.einsum("ij,ij->i", view.normals_C, view.points_C) < 0)
        p_O = view.points_O()
        assert np.all(np.abs(p_O) <= np.array([0.025, 0.015, 0.04]) + 1e-6), "a return off the box"


def test_out_of_frame_and_bad_meshes_raise_render_error():
    sphere = trimesh.creation.icosphere(3, 0.03)
    looking_away = look_at([0.0, 0.0, 0.5], target_O=[0.0, 0.0, 1.0])
    with pytest.raises(RenderError, match="out of the frame"):
        render_view(sphere, looking_away)
    # Far to the side: the object is 0.4 m off axis at 0.5 m depth (the half field is 29 deg).
    off_axis = camera_above()
    off_axis[:3, 3] = [0.4, 0.0, 0.5]
    with pytest.raises(RenderError, match="out of the frame"):
        render_view(sphere, off_axis)
    # A few returns are not enough either.
    tiny = trimesh.creation.icosphere(2, 0.0005)
    with pytest.raises(RenderError, match="fewer than 10"):
        render_view(tiny, camera_above())
    nan_mesh = sphere.copy()
    nan_mesh.vertices[3] = np.nan
    with pytest.raises(RenderError, match="non-finite"):
        render_view(nan_mesh, camera_above())
    with pytest.raises(RenderError, match="nothing to render"):
        render_view(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), camera_above())
    flat = trimesh.Trimesh([[0, 0, 0], [1e-9, 0, 0], [2e-9, 0, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(RenderError, match="zero surface area"):
        render_view(flat, camera_above())
    with pytest.raises(ValueError, match="rotation"):
        bad = camera_above()
        bad[:3, :3] *= 2.0
        render_view(sphere, bad)


def test_noise_is_seeded_and_moves_points_along_their_rays():
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    X = camera_above()
    clean = render_view(box, X)
    a = render_view(box, X, noise_std=0.002, rng=7)
    b = render_view(box, X, noise_std=0.002, rng=np.random.default_rng(7))
    c = render_view(box, X, noise_std=0.002, rng=8)
    np.testing.assert_array_equal(a.depth, b.depth, err_msg="same seed, different noise")
    assert not np.array_equal(a.depth, c.depth), "different seeds, same noise"
    np.testing.assert_array_equal(a.pixels, clean.pixels)
    dz = a.points_C[:, 2] - clean.points_C[:, 2]
    assert abs(dz.std() - 0.002) < 0.0002 and abs(dz.mean()) < 0.0002, (dz.mean(), dz.std())
    # Along the ray: x/z and y/z are those of the pixel.
    np.testing.assert_allclose(a.points_C[:, :2] / a.points_C[:, 2:],
                               clean.points_C[:, :2] / clean.points_C[:, 2:], atol=1e-9)
    with pytest.raises(ValueError, match="rng"):
        render_view(box, X, noise_std=0.001)


def test_other_intrinsics():
    K_small = Intrinsics.from_fov(160, 120, 58.0)
    view = render_view(trimesh.creation.box((0.05, 0.05, 0.05)), camera_above(), K_small)
    assert view.depth.shape == (120, 160) and view.intrinsics is K_small
    assert abs(len(view) - (K_small.fx * 0.05 / 0.475) ** 2) < 4 * K_small.fx * 0.05 / 0.475


def test_random_scale_keeps_objects_graspable():
    from stack.objects import make_object_set
    objects = make_object_set("household", 15, 0)
    rng = np.random.default_rng(0)
    for obj in objects:
        scaled = random_scale(obj.mesh, rng)
        f = scaled.metadata["scale"]
        assert 0.0 < f <= 1.2 + 1e-12
        np.testing.assert_allclose(scaled.extents, obj.mesh.extents * f, rtol=1e-9)
        assert scaled.extents.min() <= 0.075 + 1e-9, f"{obj.name}: no side fits the 85 mm aperture"
        assert f >= 0.7 - 1e-12 or obj.mesh.extents.min() * 0.7 > 0.075, f"{obj.name}: scale {f}"
    a = random_scale(objects[0].mesh, 5)
    b = random_scale(objects[0].mesh, 5)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert objects[0].mesh.metadata.get("scale") is None, "the input mesh was modified"


def test_casting_only_the_object_box_pixels_loses_nothing():
    # Reference: every pixel's ray cast, the same way, through open3d directly.
    import open3d as o3d

    from stack.groundtruth.render import pixel_rays_C
    from stack.objects import make_object
    mesh = make_object("mug", np.random.default_rng(2)).mesh
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    rays_C = pixel_rays_C(K)
    for X_OC in view_poses(6, rng=9):
        rays = np.concatenate([np.broadcast_to(X_OC[:3, 3], rays_C.shape),
                               rays_C @ X_OC[:3, :3].T], axis=1).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(K.height, K.width)
        view = render_view(mesh, X_OC)
        np.testing.assert_array_equal(np.isfinite(view.depth), np.isfinite(t), err_msg="returns differ")
        # (rays rounded to float32 along another path: a grazing ray may differ by a micron)
        np.testing.assert_allclose(view.depth[np.isfinite(t)], t[np.isfinite(t)], atol=1e-5)
