"""Ground-truth labels on meshes (stack.groundtruth.labels): hand-known answers, and fast vs reference.

Hand (2F-85, models/robotiq_2f85/hand_geometry.yaml): aperture 85 mm, fingers 10 x 22 x 45 mm
(|y_G| in [42.5, 52.5] mm, |x_G| <= 11 mm, |z_G| <= 22.5 mm), palm box behind them
(z_G in [-22.5 - 27.5, -22.5] mm). Default friction mu = 0.5: cone half-angle 26.57 deg;
contact distance 3 mm; surface samples every 1.5 mm.

Every case is posed in a camera-like frame C (the object at some X_CO), so that the frame
change inside ``label_grasps`` is exercised too.
"""
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stack.geometry.grasp import make_pose
from stack.geometry.hand import default_hand
from stack.geometry.push import push_to_contact
from stack.groundtruth.labels import (
    check_grasps,
    label_grasps,
    label_grasps_reference,
    pushed_grasps_from_view,
    surface_samples,
)
from stack.groundtruth.render import render_view, view_poses

HAND = default_hand()
DOWN = np.array([0.0, 0.0, -1.0])
X_CO = np.eye(4)
X_CO[:3, :3] = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_matrix()
X_CO[:3, 3] = [0.05, -0.02, 0.48]


def in_C(X_OG):
    """Grasp poses given in O, expressed in C."""
    return np.einsum("ij,njk->nik", X_CO, np.asarray(X_OG).reshape(-1, 4, 4))


def both(mesh, X_OG, **kwargs):
    """(fast, reference) labels of grasps given in O."""
    poses_CG = in_C(X_OG)
    fast = label_grasps(mesh, X_CO, poses_CG, HAND, **kwargs)
    ref = label_grasps_reference(mesh, X_CO, poses_CG, HAND, **kwargs)
    np.testing.assert_array_equal(fast, ref, err_msg="fast and reference labels disagree")
    return fast


def rot_z(angle):
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("z", angle).as_matrix()
    return X


# --------------------------------------------------------------------------------------------
# Hand-known answers.


def test_box_across_parallel_faces_is_positive():
    # 4 cm cube, approach straight down through its centre, closing along y: pads on the faces
    # y = +-2 cm whose normals are along -+y_G (0 deg < 26.57 deg); the cube (|z| <= 2 cm)
    # clears the palm (z_G < -2.25 cm) and the fingers (|y_G| >= 4.25 cm).
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    assert both(cube, make_pose(DOWN, [0, 1, 0], [0, 0, 0]))[0]
    r = check_grasps(cube, X_CO, in_C(make_pose(DOWN, [0, 1, 0], [0, 0, 0])), HAND)
    np.testing.assert_allclose(r.width, [0.04], atol=1e-9, err_msg="needed width of a 4 cm cube")


def test_box_wider_than_the_gripper_is_negative():
    # 4 x 12 x 4 cm box, closing along its 12 cm side: it reaches |y_G| = 6 cm > 4.25 cm, into
    # both fingers -> collision. Across its 4 cm side: positive.
    box = trimesh.creation.box((0.04, 0.12, 0.04))
    X_along = make_pose(DOWN, [0, 1, 0], [0, 0, 0])
    assert not both(box, X_along)[0]
    assert check_grasps(box, X_CO, in_C(X_along), HAND).collision[0]
    assert both(box, make_pose(DOWN, [1, 0, 0], [0, 0, 0]))[0]


def test_box_edge_at_45_degrees_is_negative():
    # The cube turned 45 deg about z, closing along y: across a face diagonal; the outermost
    # points are the vertical edges, every contact candidate on a face whose normal is 45 deg
    # from y_G, outside the 26.57 deg cone -> negative (not a collision). With mu = 1.05 (cone
    # 46.4 deg > 45 deg) the same grasp is positive.
    cube = trimesh.creation.box((0.04, 0.04, 0.04)).apply_transform(rot_z(np.pi / 4))
    X = make_pose(DOWN, [0, 1, 0], [0, 0, 0])
    assert not both(cube, X)[0]
    r = check_grasps(cube, X_CO, in_C(X), HAND)
    assert not r.collision[0] and not r.left_ok[0] and not r.right_ok[0]
    assert both(cube, X, friction_coefficient=1.05)[0]


def test_palm_inside_the_box_is_negative():
    # Grasp origin 4 cm below the cube's centre, approach down: the palm spans world z from
    # -4 + 2.25 = -1.75 cm up to about +1 cm, inside the cube (|z| <= 2 cm).
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    X = make_pose(DOWN, [0, 1, 0], [0, 0, -0.04])
    assert not both(cube, X)[0]
    assert check_grasps(cube, X_CO, in_C(X), HAND).collision[0]


def test_the_wrist_camera_meeting_the_object_is_negative():
    # The cube of the first test, with a 20 cm post joined to it (one object): at x 0.07-0.10,
    # |y| <= 0.02, z -0.02 to 0.18 (world up = -z_G). Approaching down with x_G = +x (the
    # camera on the +x side, at x_G 0.071-0.099, 105-134 mm above G, the bracket at x_G
    # 0.030-0.071, 120-134 mm above G), the camera and the bracket are inside the post: a
    # collision, though the fingers and palm are free. Turned by pi about the approach (the
    # camera over -x), the grasp is positive.
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    post = trimesh.creation.box((0.03, 0.04, 0.20))
    post.apply_translation([0.085, 0.0, 0.08])
    obj = trimesh.util.concatenate([cube, post])
    X = make_pose(DOWN, [0, -1, 0], [0, 0, 0])
    assert np.allclose(X[:3, 0], [1, 0, 0]), "x_G = y_G x z_G should be +x here"
    turned = make_pose(DOWN, [0, 1, 0], [0, 0, 0])
    np.testing.assert_array_equal(both(obj, np.stack([X, turned])), [False, True])
    r = check_grasps(obj, X_CO, in_C(X), HAND)
    assert r.collision[0]
    r = check_grasps(obj, X_CO, in_C(X), HAND.without_body())
    assert not r.collision[0] and r.labels[0], "the fingers and palm alone are free"


@pytest.mark.parametrize("offset, mu, expected", [
    # 5 cm sphere whose centre sits 5 mm beyond the grasp origin (its top at z_G = -2 cm clears
    # the palm). Off-centre by d along x_G, the closing-region slab |x_G| <= 11 mm keeps the
    # circle at x_s = d - 11 mm, where the contact normal is asin(x_s / 25 mm) from y_G.
    (0.0, 0.5, True),      # through the centre: normals along y_G
    (0.02, 0.5, True),     # x_s = 9 mm: 21.1 deg < 26.57
    (0.02, 0.3, False),    # cone 16.7 deg < 21.1
    (0.02, 0.45, True),    # cone 24.2 deg > 21.1
])
def test_sphere_through_and_off_centre(offset, mu, expected):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.025)
    assert both(sphere, make_pose(DOWN, [0, 1, 0], [offset, 0, 0.005]),
                friction_coefficient=mu)[0] == expected


def test_sphere_too_far_off_centre_or_too_deep():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.025)
    # 3 cm off: x_s = 19 mm, 49 deg from y_G -> negative even with mu = 1 (45 deg).
    assert not both(sphere, make_pose(DOWN, [0, 1, 0], [0.03, 0, 0.005]), friction_coefficient=1.0)[0]
    # Centre at the grasp origin: the top (z_G = -2.5 cm) is inside the palm -> negative.
    assert not both(sphere, make_pose(DOWN, [0, 1, 0], [0, 0, 0]))[0]


def test_cylinder_across_and_along():
    # Cylinder r = 2 cm, 15 cm long along x. Closing along y across the diameter: positive.
    # Closing along x (its axis): it reaches |y_G| = 7.5 cm, into the fingers -> negative.
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.15, sections=64)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    assert both(cyl, make_pose(DOWN, [0, 1, 0], [0, 0, 0]))[0]
    assert not both(cyl, make_pose(DOWN, [1, 0, 0], [0, 0, 0]))[0]
    # Standing cylinder, side grasp at half height across the diameter: positive.
    standing = trimesh.creation.cylinder(radius=0.02, height=0.15, sections=64)
    assert both(standing, make_pose([1, 0, 0], [0, 1, 0], [-0.005, 0, 0]))[0]


@pytest.mark.parametrize("mu, expected", [(0.5, False), (0.6, True)])
def test_a_hand_across_a_lying_prism_needs_mu_above_tan_30_degrees(mu, expected):
    """An equilateral prism lying on a face: a vertical hand closing across its triangle meets
    faces 30 deg off its closing axis, antipodal only for mu > tan 30 deg = 0.577
    (tools/prism_friction_study.py)."""
    side, length = 0.05, 0.1
    tri = [(-side / 2, 0.0), (side / 2, 0.0), (0.0, side * np.sqrt(3) / 2)]
    prism = trimesh.convex.convex_hull(np.array([(x, y, z) for x in (0.0, length) for (y, z) in tri]))
    pose = make_pose([0, 0, -1.0], [0, 1.0, 0], [length / 2, 0.0, 0.01 + 0.5 * HAND.finger_depth])
    assert label_grasps(prism, np.eye(4), pose[None], HAND, friction_coefficient=mu)[0] == expected


def test_nothing_in_the_hand_is_negative():
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    r = check_grasps(cube, X_CO, in_C(make_pose(DOWN, [0, 1, 0], [0.2, 0, 0])), HAND)
    assert not r.labels[0] and r.num_closing[0] == 0 and not r.collision[0]


# --------------------------------------------------------------------------------------------
# API.


def test_api_shapes_cache_and_object_models():
    from stack.objects import make_object
    obj = make_object("box", np.random.default_rng(0))
    a = surface_samples(obj.mesh)
    assert surface_samples(obj) is a, "samples must be cached per mesh"
    assert surface_samples(obj.mesh, spacing=0.003) is not a
    assert label_grasps(obj, np.eye(4), np.zeros((0, 4, 4)), HAND).shape == (0,)
    single = label_grasps(obj, np.eye(4), make_pose(DOWN, [0, 1, 0], [0, 0, 0]), HAND)
    assert single.shape == (1,) and single.dtype == bool
    # Editing a mesh in place re-samples it.
    mesh = trimesh.creation.box((0.04, 0.04, 0.04))
    before = surface_samples(mesh)
    mesh.apply_scale(2.0)
    after = surface_samples(mesh)
    assert after is not before and len(after) > 3 * len(before)
    with pytest.raises(ValueError, match="non-finite"):
        bad = trimesh.creation.box((0.04, 0.04, 0.04))
        bad.vertices[0] = np.nan
        label_grasps(bad, np.eye(4), np.eye(4), HAND)


def test_hands_pushed_to_contact_on_a_cube_and_a_bar():
    # The shared push (stack.geometry.push) on a mesh's surface samples, then the label. A
    # hand centred on the top face of a 4 cm cube, pointing down, closing along y (or along
    # the face's diagonal): the fingers (|y_G| >= 4.25 cm) straddle the cube (half-diagonal
    # 2.83 cm), the centred hand is free and is pushed down until the palm's front (z_G =
    # -2.25 cm) meets the top face at s = 2.25 cm: the last free lattice offset is 2.2 cm, G
    # at z = 0.02 - 0.022, the cube between the open fingers: closing along y, a positive
    # grasp (along the diagonal the fingers would close on edges, not antipodal).
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    top = [0.0, 0.0, 0.02]
    R = np.stack([make_pose(DOWN, closing, top)[:3, :3] for closing in ([0, 1, 0], [1, 1, 0])])
    poses, valid = push_to_contact(surface_samples(cube).points_O, [top], R, HAND, step=0.002)
    assert valid.all()
    np.testing.assert_allclose(poses[0, :, 2, 3], 0.02 - 0.022, atol=1e-12)
    np.testing.assert_allclose(poses[0, :, :3, :3], R, atol=0, err_msg="pushing turned the hand")
    assert label_grasps(cube, np.eye(4), poses[0, 0], HAND)[0], "the pushed hand holds the cube"
    # A 12 cm bar along y: the centred fingertips (z_G = +2.25 cm) are inside it, so the hand
    # backs off until they clear its top, to the lattice offset -2.4 cm; its closing region
    # (z in [0.0215, 0.0665]) is then empty: not valid, and a negative label.
    bar = trimesh.creation.box((0.04, 0.12, 0.04))
    poses, valid = push_to_contact(surface_samples(bar).points_O, [top], R[:1], HAND, step=0.002)
    assert not valid.any()
    np.testing.assert_allclose(poses[0, 0, 2, 3], 0.02 + 0.024, atol=1e-12)
    assert not label_grasps(bar, np.eye(4), poses[0], HAND).any()


# --------------------------------------------------------------------------------------------
# Fast vs reference on realistic batches.


def test_fast_agrees_with_reference_on_pushed_grasps(capsys):
    from stack.objects import make_object
    rng = np.random.default_rng(0)
    meshes = [trimesh.creation.box((0.05, 0.03, 0.07)), trimesh.creation.cylinder(0.025, 0.1),
              trimesh.creation.icosphere(3, 0.03)]
    meshes += [make_object(c, np.random.default_rng(i)).mesh
               for i, c in enumerate(["mug", "bowl", "banana", "torus", "bottle", "cone"])]
    total = agree = positives = collisions = 0
    for mesh in meshes:
        X_OC = view_poses(1, rng=rng)[0]
        view = render_view(mesh, X_OC)
        poses_CG = pushed_grasps_from_view(view.points_C, 30, 20, HAND, rng)
        fast = check_grasps(mesh, view.X_CO, poses_CG, HAND)
        ref = label_grasps_reference(mesh, view.X_CO, poses_CG, HAND)
        total += len(ref)
        agree += int(np.sum(fast.labels == ref))
        positives += int(ref.sum())
        collisions += int(fast.collision.sum())
    rate = agree / total
    with capsys.disabled():
        print(f"\nlabel_grasps vs label_grasps_reference: {agree}/{total} agree ({100 * rate:.3f} %); "
              f"{positives} positive, {collisions} collide, over {len(meshes)} shapes")
    assert total >= 5000
    assert positives > 0.05 * total and collisions < 0.6 * total, "not a realistic mix"
    assert rate >= 0.995, f"fast and reference agree on only {100 * rate:.2f} %"
