"""Hand-box tests against point sets (stack.geometry.hand_collision): known points, brute-force agreement.

The reference below re-derives every box from the hand's dimensions (docs/DESIGN.md / stack.geometry.hand)
and its body parts (the 2F-85's chassis, camera bracket and camera) and tests each point against
each grasp with plain numpy, independently of the grid kernels.
"""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stack.geometry.grasp import make_pose
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import (
    CYLINDER_SIDES,
    PointGrid,
    body_collides,
    closing_region_any,
    closing_region_points,
    hand_collides,
    hand_corners_G,
    lowest_height,
    points_in_hand,
)

HAND = default_hand()
DOWN = np.array([0.0, 0.0, -1.0])


def reference_boxes(hand, a, inflate=0.0):
    """(lo, hi) corners in G of the finger and palm boxes, pad faces at |y| = a."""
    h, f, d, p, D = (hand.hand_height / 2, hand.finger_width, hand.finger_depth / 2,
                     hand.palm_depth, hand.outer_diameter / 2)
    e = inflate
    return [
        (np.array([-h - e, -a - f - e, -d - e]), np.array([h + e, -a + e, d + e])),   # left
        (np.array([-h - e, a - e, -d - e]), np.array([h + e, a + f + e, d + e])),     # right
        (np.array([-h - e, -D - e, -d - p - e]), np.array([h + e, D + e, -d + e])),  # palm
    ]


def reference_in_body(p_G, hand, inflate=0.0):
    """(M,) whether points in G lie in one of the hand's body parts, each grown by ``inflate``."""
    inside = np.zeros(len(p_G), bool)
    for part in hand.body:
        d = p_G - np.asarray(part.center)
        h = np.asarray(part.size) / 2 + inflate
        if part.shape == "box":
            inside |= np.all(np.abs(d) <= h, axis=1)
        else:
            inside |= (np.abs(d[:, 2]) <= h[2]) & (np.hypot(d[:, 0], d[:, 1]) <= h[0])
    return inside


def reference_collides(points_F, poses, hand, widths=None, margin=0.0, inflate=0.0, body=True):
    out = np.zeros(len(poses), bool)
    for n, X in enumerate(poses):
        p_G = (points_F - X[:3, 3]) @ X[:3, :3]
        if body and reference_in_body(p_G, hand, inflate).any():
            out[n] = True
        if widths is None:
            a = hand.max_aperture / 2
        else:
            a = np.clip(widths[n] / 2 + margin, hand.min_aperture / 2, hand.max_aperture / 2)
        for lo, hi in reference_boxes(hand, a, inflate):
            if np.any(np.all((p_G >= lo) & (p_G <= hi), axis=1)):
                out[n] = True
    return out


def reference_closing(points_F, poses, hand):
    half = np.array([hand.hand_height, hand.max_aperture, hand.finger_depth]) / 2
    rows = []
    for X in poses:
        p_G = (points_F - X[:3, 3]) @ X[:3, :3]
        rows.append(np.flatnonzero(np.all(np.abs(p_G) <= half, axis=1)))
    return rows


def clutter_cloud(rng, n_objects=8, spacing=0.002):
    """Surface samples of random boxes and cylinders on a 30 x 30 cm patch, plus the table."""
    parts = []
    for i in range(n_objects):
        if i % 2:
            mesh = trimesh.creation.box(rng.uniform(0.02, 0.09, 3))
        else:
            mesh = trimesh.creation.cylinder(radius=rng.uniform(0.01, 0.04), height=rng.uniform(0.03, 0.15))
        X = np.eye(4)
        X[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        X[:3, 3] = [*rng.uniform(-0.15, 0.15, 2), rng.uniform(0.0, 0.08)]
        pts, _ = trimesh.sample.sample_surface(mesh, int(mesh.area / spacing ** 2),
                                               seed=int(rng.integers(1 << 30)))
        parts.append(pts @ X[:3, :3].T + X[:3, 3])
    table = np.column_stack([rng.uniform(-0.2, 0.2, (20000, 2)), np.zeros(20000)])
    return np.concatenate(parts + [table])


def random_poses(rng, n, centre_lo=(-0.15, -0.15, 0.0), centre_hi=(0.15, 0.15, 0.15)):
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_matrix()
    poses[:, :3, 3] = rng.uniform(centre_lo, centre_hi, (n, 3))
    return poses


def test_points_in_hand_known_points():
    fd, a = HAND.finger_depth / 2, HAND.max_aperture / 2
    pts = np.array([
        [0.0, 0.0, 0.0],                      # 0 closing-region centre
        [0.0, -a - 0.005, 0.0],              # 1 left finger (the -y side)
        [0.0, a + 0.005, 0.0],               # 2 right finger
        [0.0, 0.0, -fd - 0.01],              # 3 palm, behind the closing region
        [0.0, 0.05, -fd - 0.01],             # 4 palm, behind the right finger
        [HAND.hand_height / 2 + 0.001, 0, 0],  # 5 just beside the hand along x
        [0.0, HAND.outer_diameter / 2 + 0.001, 0.0],  # 6 just outside the right finger
        [0.0, 0.0, fd + 0.001],              # 7 just beyond the fingertips
        [0.0, 0.0, -fd - HAND.palm_depth - 0.001],    # 8 just behind the palm
    ])
    m = points_in_hand(pts, HAND)
    np.testing.assert_array_equal(m.closing, [1, 0, 0, 0, 0, 0, 0, 0, 0], err_msg="closing region")
    np.testing.assert_array_equal(m.left_finger, [0, 1, 0, 0, 0, 0, 0, 0, 0], err_msg="left finger")
    np.testing.assert_array_equal(m.right_finger, [0, 0, 1, 0, 0, 0, 0, 0, 0], err_msg="right finger")
    np.testing.assert_array_equal(m.palm, [0, 0, 0, 1, 1, 0, 0, 0, 0], err_msg="palm")
    # Partly closed to 4 cm with 3 mm margin: the pads at |y| = 0.023; a point at y = 0.025 is
    # now inside the right finger, one at y = 0.045 is outside it (finger 10 mm thick).
    m = points_in_hand(np.array([[0, 0.025, 0], [0, 0.045, 0], [0, 0.022, 0]]), HAND, width=0.04,
                       margin=0.003)
    np.testing.assert_array_equal(m.right_finger, [1, 0, 0], err_msg="right finger at width 0.04")
    np.testing.assert_array_equal(m.closing, [0, 0, 1], err_msg="closing region at width 0.04")


def test_hand_corners():
    c = hand_corners_G(HAND, body=False)
    assert c.shape == (16, 3)
    np.testing.assert_allclose(c.max(axis=0), [0.011, 0.0525, 0.0225], atol=1e-12)
    np.testing.assert_allclose(c.min(axis=0), [-0.011, -0.0525, -0.0225 - HAND.palm_depth], atol=1e-12)
    # With the body: the camera reaches x 0.085 + 0.014 = 0.099 and |y| 0.0595; the chassis
    # goes back to the flange, z_G = -0.150, and its 16-sided prism reaches 0.0375 / cos(pi/16)
    # = 38.2 mm from the axis (x_G -0.0382).
    c = hand_corners_G(HAND)
    assert c.shape == (16 + 8 + 8 + 2 * CYLINDER_SIDES, 3)
    np.testing.assert_allclose(c.max(axis=0), [0.099, 0.0595, 0.0225], atol=1e-12)
    np.testing.assert_allclose(c.min(axis=0), [-0.0375 / np.cos(np.pi / 16), -0.0595, -0.150], atol=1e-12)
    # The prism circumscribes the chassis: every rim point of the cylinder is inside it.
    angle = np.linspace(0, 2 * np.pi, 1000)
    ring = c[16:16 + CYLINDER_SIDES, :2]
    for a in angle:
        u = np.array([np.cos(a), np.sin(a)])
        assert (ring @ u).max() >= 0.0375 - 1e-12


def test_lowest_height_sees_the_camera():
    # A grasp from the side (approach +x_W, closing axis y_W, so x_G = -z_W: the camera, at
    # +0.085 along x_G, hangs below G): the lowest point of the whole hand is the camera's
    # far face, 0.099 below G; the fingers and palm alone reach 0.011 below it.
    X = make_pose([1.0, 0.0, 0.0], [0, 1, 0], [0, 0, 0.2])
    assert np.isclose(X[:3, 0] @ [0, 0, 1], -1.0), "x_G should point down"
    np.testing.assert_allclose(lowest_height(X, HAND), 0.2 - 0.099, atol=1e-12)
    np.testing.assert_allclose(lowest_height(X, HAND, body=False), 0.2 - 0.011, atol=1e-12)
    np.testing.assert_allclose(lowest_height(X, HAND.without_body()), 0.2 - 0.011, atol=1e-12)


def test_body_known_points():
    # Points in G, one grasp at the identity: the chassis' axis and rim, the camera's middle,
    # a point between the chassis and the camera above the bracket, and one beside the camera.
    pts = np.array([[0.0, 0.0, -0.10],            # chassis axis
                    [0.0374, 0.0, -0.10],         # just inside the chassis rim
                    [0.0270, 0.0270, -0.10],      # 38.2 mm from the axis: outside the round chassis
                    [0.085, 0.0, -0.12],          # camera
                    [0.050, 0.0, -0.110],         # above the bracket (its top at z_G -0.120)
                    [0.085, 0.061, -0.12]])       # beside the camera (|y| <= 0.0595)
    want = [True, True, False, True, False, False]
    for i, w in enumerate(want):
        assert body_collides(pts[i:i + 1], np.eye(4), HAND)[0] == w, f"point {i}"
        assert hand_collides(pts[i:i + 1], np.eye(4), HAND)[0] == w, f"point {i}"
        assert not hand_collides(pts[i:i + 1], np.eye(4), HAND, body=False)[0], f"point {i}"
    np.testing.assert_array_equal(points_in_hand(pts, HAND).body, want)
    assert not points_in_hand(pts, HAND.without_body()).body.any()
    assert not body_collides(pts, np.eye(4), HAND.without_body()).any()
    # Inflated by 1 mm, the point 0.8 mm outside the rim is in.
    assert body_collides(pts[2:3], np.eye(4), HAND, inflate=0.001)[0]
    # todo leaves the other grasps False.
    np.testing.assert_array_equal(body_collides(pts[:1], np.stack([np.eye(4)] * 2), HAND,
                                                todo=[False, True]), [False, True])


def test_cube_known_collisions():
    # A 4 cm cube at the origin, sampled densely; grasps from above.
    pts, _ = trimesh.sample.sample_surface(trimesh.creation.box((0.04, 0.04, 0.04)), 20000, seed=0)
    poses = np.array([
        make_pose(DOWN, [0, 1, 0], [0, 0, 0]),        # across two faces: free
        make_pose(DOWN, [0, 1, 0], [0, 0, -0.04]),    # palm inside the cube
        make_pose(DOWN, [0, 1, 0], [0, 0.04, 0]),     # left finger inside the cube
        make_pose(DOWN, [0, 1, 0], [0, 0, 0.07]),     # far above: free
    ])
    np.testing.assert_array_equal(hand_collides(pts, poses, HAND), [False, True, True, False])
    # Closed to 3 cm around a 4 cm cube: the fingers are inside it.
    np.testing.assert_array_equal(hand_collides(pts, poses[:1], HAND, widths=[0.03]), [True])
    np.testing.assert_array_equal(hand_collides(pts, poses[:1], HAND, widths=[0.04], margin=0.002),
                                  [False])


@pytest.mark.parametrize("with_widths", [False, True])
def test_hand_collides_agrees_with_brute_force(with_widths):
    rng = np.random.default_rng(0)
    cloud = clutter_cloud(rng)
    poses = random_poses(rng, 400)
    widths = rng.uniform(0.0, 0.1, len(poses)) if with_widths else None
    got = hand_collides(cloud, poses, HAND, widths, margin=0.004 if with_widths else 0.0)
    want = reference_collides(cloud, poses, HAND, widths, margin=0.004 if with_widths else 0.0)
    assert 0.1 < want.mean() < 0.9, f"test grasps should mix outcomes, got {want.mean():.2f} colliding"
    np.testing.assert_array_equal(got, want, err_msg=f"{np.sum(got != want)} grasps disagree")
    margin = 0.004 if with_widths else 0.0
    bare = reference_collides(cloud, poses, HAND, widths, margin=margin, body=False)
    assert (want & ~bare).sum() >= 10, "the body should add collisions here"
    np.testing.assert_array_equal(hand_collides(cloud, poses, HAND, widths, margin=margin, body=False), bare)


def test_hand_collides_inflate_agrees_with_brute_force():
    rng = np.random.default_rng(1)
    cloud = clutter_cloud(rng)
    poses = random_poses(rng, 200)
    got = hand_collides(PointGrid.build(cloud, cell_size=0.013), poses, HAND, inflate=0.002)
    np.testing.assert_array_equal(got, reference_collides(cloud, poses, HAND, inflate=0.002))
    # Inflation can only add collisions.
    assert np.all(got >= hand_collides(cloud, poses, HAND))


def test_closing_region_points_agree_with_brute_force():
    rng = np.random.default_rng(2)
    cloud = clutter_cloud(rng)
    poses = random_poses(rng, 200)
    indptr, indices = closing_region_points(cloud, poses, HAND)
    want = reference_closing(cloud, poses, HAND)
    assert indptr.shape == (len(poses) + 1,) and indptr[-1] == len(indices)
    assert sum(len(w) > 0 for w in want) > 50, "test grasps should hold points"
    for n, w in enumerate(want):
        np.testing.assert_array_equal(indices[indptr[n]:indptr[n + 1]], w, err_msg=f"grasp {n}")


def test_empty_inputs_and_far_grasps():
    pts = np.zeros((0, 3))
    poses = random_poses(np.random.default_rng(3), 5)
    np.testing.assert_array_equal(hand_collides(pts, poses, HAND), np.zeros(5, bool))
    indptr, indices = closing_region_points(pts, poses, HAND)
    np.testing.assert_array_equal(indptr, np.zeros(6))
    assert len(hand_collides(np.ones((3, 3)), np.zeros((0, 4, 4)), HAND)) == 0
    # Grasps far outside the cloud's grid find nothing (the cell ranges are clipped).
    cloud = np.random.default_rng(4).uniform(-0.1, 0.1, (1000, 3))
    far = random_poses(np.random.default_rng(5), 20, (5, 5, 5), (6, 6, 6))
    far[10:, :3, 3] *= -1
    assert not hand_collides(cloud, far, HAND).any()
    assert closing_region_points(cloud, far, HAND)[0][-1] == 0
    # A single (4, 4) pose is a batch of one.
    assert hand_collides(cloud, np.eye(4), HAND).shape == (1,)


def test_closing_region_any_agrees_with_brute_force():
    rng = np.random.default_rng(7)
    cloud = clutter_cloud(rng)
    poses = random_poses(rng, 200)
    mask = rng.random(len(cloud)) < 0.3
    want = np.array([np.any(mask[row]) for row in reference_closing(cloud, poses, HAND)])
    assert 0 < want.sum() < len(want)
    np.testing.assert_array_equal(closing_region_any(cloud, poses, HAND, mask), want)
    want_all = np.array([len(row) > 0 for row in reference_closing(cloud, poses, HAND)])
    np.testing.assert_array_equal(closing_region_any(cloud, poses, HAND), want_all)


def test_grasps_far_outside_the_grid_read_nothing():
    """Regression: hands whose bounding box misses the point grid on one axis (above, below,
    beside it) used to index the grid's cell table out of bounds, which crashed a clutter run
    with a bus error now and then (an out-of-bounds read need not crash, so this test runs
    many such poses rather than proving the old bug deterministically)."""
    from stack.geometry.hand_collision import closing_region_points

    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.05, 0.05, (2000, 3))
    offsets = np.array([[0, 0, 2.0], [0, 0, -2.0], [2.0, 0, 0], [-2.0, 0, 0], [0, 2.0, 0], [0, -2.0, 0]])
    offsets = np.repeat(offsets, 500, axis=0) * rng.uniform(0.5, 50.0, (3000, 1))
    offsets += rng.uniform(-0.05, 0.05, offsets.shape) * (offsets == 0)
    poses = np.tile(np.eye(4), (len(offsets), 1, 1))
    poses[:, :3, 3] = offsets
    assert not hand_collides(pts, poses, HAND).any()
    indptr, idx = closing_region_points(pts, poses, HAND)
    assert len(idx) == 0 and np.all(indptr == 0)
