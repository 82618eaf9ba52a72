"""Ground truth: antipodal labels (stack.groundtruth.antipodal) on hand-known cases, and the oracle planner.

Every expected answer is worked out from the geometry in the test's comments. Hand (2F-85,
models/robotiq_2f85/hand_geometry.yaml): aperture 85 mm, fingers 10 x 22 x 45 mm, a palm box
(palm_depth, about 3 cm) behind them; the closing region is |x| <= 11 mm, |y| <= 42.5 mm,
|z| <= 22.5 mm in G.
Default friction mu = 0.5: cone half-angle atan(0.5) = 26.57 deg.
"""
import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stack.detection.oracle import OracleGraspPlanner
from stack.geometry.grasp import make_pose
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import hand_collides, hand_corners_G
from stack.groundtruth.antipodal import (
    antipodal_check,
    antipodal_labels,
    antipodal_labels_from_mesh,
    sample_surface,
    transform_points,
)

HAND = default_hand()
DOWN = np.array([0.0, 0.0, -1.0])
MU_CONE_DEG = math.degrees(math.atan(0.5))


def pose(x=0.0, y=0.0, z=0.0, yaw=0.0):
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    X[:3, 3] = [x, y, z]
    return X


def check_mesh(mesh, X_WO, X_WG, **kwargs):
    p, n = transform_points(X_WO, *sample_surface(mesh, seed=0))
    return antipodal_check(p, n, np.asarray(X_WG).reshape(-1, 4, 4), HAND, **kwargs)


# --------------------------------------------------------------------------------------------
# Antipodal labels, hand-known.


def test_cube_across_parallel_faces_is_antipodal():
    # 4 cm cube at the origin, approach straight down through its centre, closing along y:
    # the pads meet the faces y = +-2 cm, normals exactly along -+y_G (0 deg < 26.57 deg); the
    # cube (|z| <= 2 cm) stays clear of the palm (z < -2.25 cm) and of the fingers (|y| > 4.25).
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    r = check_mesh(cube, np.eye(4), make_pose(DOWN, [0, 1, 0], [0, 0, 0]))
    assert r.labels[0] and not r.collision[0]
    np.testing.assert_allclose(r.width, [0.04], atol=1e-9, err_msg="needed width of a 4 cm cube")
    assert antipodal_labels_from_mesh(cube, np.eye(4), make_pose(DOWN, [0, 1, 0], [0, 0, 0]), HAND)[0]


def test_cube_across_its_edges_is_not_antipodal():
    # The same cube turned 45 deg about z, closing along world y: a face diagonal. The outermost
    # points are the vertical edges at y = +-2 sqrt(2) cm; every contact candidate lies on a face
    # whose normal is 45 deg from y_G, outside the 26.57 deg cone -> False (not a collision).
    # With mu = 1.05 (cone 46.4 deg > 45 deg) the same grasp becomes antipodal.
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    X_WG = make_pose(DOWN, [0, 1, 0], [0, 0, 0])
    r = check_mesh(cube, pose(yaw=np.pi / 4), X_WG)
    assert not r.labels[0] and not r.collision[0]
    assert not r.left_ok[0] and not r.right_ok[0]
    np.testing.assert_allclose(r.width, [0.04 * math.sqrt(2)], atol=1e-3)
    assert check_mesh(cube, pose(yaw=np.pi / 4), X_WG, friction_coefficient=1.05).labels[0]


def test_box_wider_than_the_aperture_is_not_antipodal():
    # 12 x 4 x 4 cm box, closing along its 12 cm side: it reaches |y| = 6 cm > 4.25 cm, into both
    # fingers (which span 4.25..5.25 cm) -> collision, negative.
    box = trimesh.creation.box((0.04, 0.12, 0.04))
    r = check_mesh(box, np.eye(4), make_pose(DOWN, [0, 1, 0], [0, 0, 0]))
    assert not r.labels[0] and r.collision[0]
    # Across its 4 cm side it is a good grasp.
    assert check_mesh(box, np.eye(4), make_pose(DOWN, [1, 0, 0], [0, 0, 0])).labels[0]


def test_palm_inside_the_box_is_a_collision():
    # Grasp origin 4 cm below the cube's centre, approach down: the palm spans z_G in
    # [-2.25 - palm_depth, -2.25] cm, i.e. world z from -1.75 cm up to 4 - 2.25 - palm_depth
    # (about +1 cm): inside the cube (|z| <= 2 cm).
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    X_WG = make_pose(DOWN, [0, 1, 0], [0, 0, -0.04])
    r = check_mesh(cube, np.eye(4), X_WG)
    assert r.collision[0] and not r.labels[0]
    p, _ = sample_surface(cube)
    assert hand_collides(p, X_WG, HAND)[0]


def _sphere_offset_expectation(radius, offset, mu):
    """By hand: a sphere whose centre is ``offset`` along x_G from the grasp's closing plane.

    The closing region keeps the slab |x_G| <= 11 mm, i.e. the sphere's x in
    [offset - 11 mm, offset + 11 mm]. The outermost points along y in that slab lie on the
    circle at the slab face nearest the centre, x_s = offset - 11 mm (> 0), at y = +-sqrt(r^2 -
    x_s^2), z = 0, with normal (x_s, +-y, 0) / r: angle asin(x_s / r) from the closing axis. Every
    other candidate within 3 mm is farther out in x or z, so worse. Antipodal iff that angle is
    inside the cone atan(mu).
    """
    x_s = max(offset - HAND.hand_height / 2, 0.0)
    angle = math.degrees(math.asin(x_s / radius))
    return angle < math.degrees(math.atan(mu)), angle, 2 * math.sqrt(radius ** 2 - x_s ** 2)


@pytest.mark.parametrize("offset, mu", [(0.0, 0.5), (0.02, 0.5), (0.02, 0.3), (0.02, 0.45)])
def test_sphere_through_and_off_centre(offset, mu):
    # 5 cm sphere. Its centre sits 5 mm beyond the grasp origin along the approach so that its
    # top (z_G = -2 cm) clears the palm (z_G < -2.25 cm); the fingers reach z_G = +2.25 cm.
    # Off-centre by 2 cm along x_G: x_s = 9 mm, angle asin(9 / 25) = 21.1 deg: inside the cone
    # for mu = 0.5 (26.57 deg) and 0.45 (24.2 deg), outside for mu = 0.3 (16.7 deg).
    radius = 0.025
    expected, angle, width = _sphere_offset_expectation(radius, offset, mu)
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    X_WG = make_pose(DOWN, [0, 1, 0], [offset, 0, 0.005])
    r = check_mesh(sphere, np.eye(4), X_WG, friction_coefficient=mu)
    assert not r.collision[0]
    assert r.labels[0] == expected, (f"offset {offset} mu {mu}: contact normals {angle:.1f} deg "
                                     f"from the closing axis, cone {math.degrees(math.atan(mu)):.1f}")
    np.testing.assert_allclose(r.width, [width], atol=1.5e-3, err_msg="needed width (faceted sphere)")
    if offset:
        assert expected == (mu >= 0.45)


def test_cylinder_across_its_diameter_and_along_its_axis():
    # Cylinder r = 2 cm, 15 cm long, lying along world x. From above, closing along y: across the
    # diameter, contacts where the surface normal is +-y -> True. Closing along x (its axis): the
    # 15 cm length reaches |y_G| = 7.5 cm, into the fingers -> False.
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.15, sections=64)
    X_WO = np.eye(4)
    X_WO[:3, :3] = Rotation.from_euler("y", np.pi / 2).as_matrix()
    across = check_mesh(cyl, X_WO, make_pose(DOWN, [0, 1, 0], [0, 0, 0]))
    along = check_mesh(cyl, X_WO, make_pose(DOWN, [1, 0, 0], [0, 0, 0]))
    assert across.labels[0] and not across.collision[0]
    assert not along.labels[0] and along.collision[0]


def test_inward_normals_fail_unless_unoriented():
    cube = trimesh.creation.box((0.04, 0.04, 0.04))
    p, n = sample_surface(cube)
    X_WG = make_pose(DOWN, [0, 1, 0], [0, 0, 0])
    assert antipodal_labels(p, n, X_WG, HAND)[0]
    assert not antipodal_labels(p, -n, X_WG, HAND)[0]
    assert antipodal_labels(p, -n, X_WG, HAND, unoriented_normals=True)[0]


def reference_antipodal(points, normals, X_WG, mu, contact_distance=0.003, min_points=2):
    """Plain numpy version of the label, one grasp at a time (module docstring of antipodal)."""
    p = (points - X_WG[:3, 3]) @ X_WG[:3, :3]
    n_y = normals @ X_WG[:3, 1] / np.linalg.norm(normals, axis=1)
    h, a, d, f = HAND.hand_height / 2, HAND.max_aperture / 2, HAND.finger_depth / 2, HAND.finger_width
    in_x = np.abs(p[:, 0]) <= h
    finger = in_x & (np.abs(p[:, 2]) <= d) & (np.abs(p[:, 1]) >= a) & (np.abs(p[:, 1]) <= a + f)
    palm = (in_x & (np.abs(p[:, 1]) <= HAND.outer_diameter / 2) & (p[:, 2] <= -d)
            & (p[:, 2] >= -d - HAND.palm_depth))
    body = np.zeros(len(p), bool)   # the chassis, camera bracket and camera
    for part in HAND.body:
        q = p - np.asarray(part.center)
        half = np.asarray(part.size) / 2
        if part.shape == "box":
            body |= np.all(np.abs(q) <= half, axis=1)
        else:
            body |= (np.abs(q[:, 2]) <= half[2]) & (q[:, 0] ** 2 + q[:, 1] ** 2 <= half[0] ** 2)
    if np.any(finger | palm | body):
        return False
    closing = in_x & (np.abs(p[:, 2]) <= d) & (np.abs(p[:, 1]) <= a)
    if closing.sum() < min_points:
        return False
    y, ny = p[closing, 1], n_y[closing]
    c = math.cos(math.atan(mu))
    left = np.any((y <= y.min() + contact_distance) & (-ny >= c))
    right = np.any((y >= y.max() - contact_distance) & (ny >= c))
    return bool(left and right and y.max() - y.min() < HAND.max_aperture)


def test_antipodal_agrees_with_reference_on_random_grasps():
    rng = np.random.default_rng(0)
    meshes = [trimesh.creation.box((0.05, 0.03, 0.07)), trimesh.creation.cylinder(0.025, 0.1),
              trimesh.creation.icosphere(3, 0.03)]
    total_pos = total_neg = 0
    for mesh in meshes:
        p, n = sample_surface(mesh, seed=1)
        # Grasps near the object: centres within 2 cm of a surface point, random orientation.
        centres = p[rng.integers(len(p), size=300)] + rng.normal(0, 0.01, (300, 3))
        poses = np.tile(np.eye(4), (300, 1, 1))
        poses[:, :3, :3] = Rotation.random(300, random_state=int(rng.integers(1 << 30))).as_matrix()
        # Half of them aligned with the object's axes, so that positives exist.
        poses[:150, :3, :3] = Rotation.from_euler("z", rng.choice([0, np.pi / 2], (150, 1))).as_matrix() @ \
            Rotation.from_euler("x", np.pi).as_matrix()
        poses[:150, :3, 3] = rng.normal(0, 0.005, (150, 3))
        poses[150:, :3, 3] = centres[150:]
        got = antipodal_labels(p, n, poses, HAND, friction_coefficient=0.5)
        want = np.array([reference_antipodal(p, n, X, 0.5) for X in poses])
        np.testing.assert_array_equal(got, want, err_msg=f"{np.sum(got != want)} labels disagree")
        total_pos += want.sum()
        total_neg += (~want).sum()
    assert total_pos > 20 and total_neg > 20, f"need both outcomes, got {total_pos} / {total_neg}"


# --------------------------------------------------------------------------------------------
# Oracle.


def obb_overlap(c1, R1, h1, c2, R2, h2):
    """Exact test of two oriented boxes (centre, rotation columns = axes, half extents): SAT."""
    axes = [R1[:, i] for i in range(3)] + [R2[:, i] for i in range(3)]
    axes += [np.cross(R1[:, i], R2[:, j]) for i in range(3) for j in range(3)]
    d = c2 - c1
    for L in axes:
        if np.linalg.norm(L) < 1e-9:
            continue
        r1 = np.sum(h1 * np.abs(R1.T @ L))
        r2 = np.sum(h2 * np.abs(R2.T @ L))
        if abs(d @ L) > r1 + r2:
            return False
    return True


def hand_boxes_W(X_WG):
    """(centre, R, half extents) in W of the open fingers and the palm of a grasp."""
    h, a, f, d = HAND.hand_height / 2, HAND.max_aperture / 2, HAND.finger_width, HAND.finger_depth / 2
    boxes_G = [((0, -a - f / 2, 0), (h, f / 2, d)), ((0, a + f / 2, 0), (h, f / 2, d)),
               ((0, 0, -d - HAND.palm_depth / 2), (h, HAND.outer_diameter / 2, HAND.palm_depth / 2))]
    R = X_WG[:3, :3]
    return [(R @ np.array(c) + X_WG[:3, 3], R, np.array(e)) for c, e in boxes_G]


def closing_box_W(X_WG):
    return (X_WG[:3, 3], X_WG[:3, :3],
            np.array([HAND.hand_height, HAND.max_aperture, HAND.finger_depth]) / 2)


def box_object(extents, X_WO, name):
    return trimesh.creation.box(extents), X_WO, name


def test_oracle_box_on_table_next_to_a_neighbour():
    table_z = 0.1
    target = box_object((0.05, 0.04, 0.08), pose(0.0, 0.0, table_z + 0.04), "target")
    # Neighbour 3 cm away along x: the target spans x <= 2.5 cm, the neighbour x >= 5.5 cm.
    neighbour = box_object((0.06, 0.06, 0.06), pose(0.085, 0.0, table_z + 0.03), "neighbour")
    planner = OracleGraspPlanner(HAND, seed=0)
    grasps = planner.plan([target, neighbour], table_z)
    on_target = grasps.info["object_index"] == 0
    assert on_target.sum() > 0, "the target box should get grasps"
    assert len(grasps) <= 2 * planner.max_grasps_per_object
    assert grasps.frame == "W"
    assert set(grasps.info["object_name"][on_target]) == {"target"}
    assert np.all(grasps.widths <= HAND.max_aperture + 1e-12), "opening wider than the aperture"
    assert np.all((grasps.scores >= 0) & (grasps.scores <= 1))
    # Target: its sides are 4 and 5 cm, so the opening is one of those plus 2 x 5 mm margin.
    w = grasps.widths[on_target]
    assert np.all(np.isclose(w, 0.05, atol=1e-3) | np.isclose(w, 0.06, atol=1e-3)), w
    cos_cone = math.cos(math.radians(planner.approach_cone_deg))
    assert np.all(grasps.approaches @ DOWN >= cos_cone - 1e-9), "approach outside the cone"
    corners_W = np.einsum("nij,cj->nci", grasps.poses[:, :3, :3], hand_corners_G(HAND)) \
        + grasps.positions[:, None, :]
    assert corners_W[..., 2].min() >= table_z + planner.table_clearance - 1e-9, "hand below the table"
    # Exact box-box tests: no finger or palm overlaps either box; the target's closing region
    # does not hold the neighbour.
    objects = [(np.array(o[1][:3, 3]), o[1][:3, :3], np.array(o[0].extents) / 2) for o in (target, neighbour)]
    for X in grasps.poses:
        for box in hand_boxes_W(X):
            for obj in objects:
                assert not obb_overlap(*box, *obj), "hand box overlaps an object"
    for X in grasps.poses[on_target]:
        assert not obb_overlap(*closing_box_W(X), *objects[1]), "closing region holds the neighbour"
    # Consistency with the labeller on an independent, finer sampling of the target.
    labels = antipodal_labels_from_mesh(target[0], target[1], grasps.poses[on_target], HAND,
                                        spacing=0.001, seed=7)
    assert labels.all(), f"{np.sum(~labels)} oracle grasps fail the antipodal label"


def test_oracle_is_deterministic():
    objects = [box_object((0.05, 0.04, 0.08), pose(0.0, 0.0, 0.04), "a"),
               (trimesh.creation.cylinder(0.03, 0.1), pose(0.1, 0.02, 0.05), "b")]
    a = OracleGraspPlanner(HAND, seed=3).plan(objects, 0.0)
    b = OracleGraspPlanner(HAND, seed=3).plan(objects, 0.0)
    c = OracleGraspPlanner(HAND, seed=3).plan(objects, 0.0, rng=np.random.default_rng(3))
    assert len(a) > 0
    for other in (b, c):
        np.testing.assert_array_equal(a.poses, other.poses)
        np.testing.assert_array_equal(a.widths, other.widths)
        np.testing.assert_array_equal(a.scores, other.scores)
        np.testing.assert_array_equal(a.info["object_index"], other.info["object_index"])


def test_oracle_object_partly_under_another_and_infeasible_object():
    # A 4 x 20 x 4 cm bar along y; a 4 cm cube rests on its +y end. The bar's free end (y < 0)
    # can still be grasped across its 4 cm width; the 12 cm cube cannot be grasped at all.
    bar = box_object((0.04, 0.2, 0.04), pose(0.0, 0.0, 0.02), "bar")
    cube = box_object((0.04, 0.04, 0.04), pose(0.0, 0.08, 0.06), "cube")
    big = box_object((0.12, 0.12, 0.12), pose(0.3, 0.0, 0.06), "big")
    grasps = OracleGraspPlanner(HAND).plan([bar, cube, big], 0.0)
    idx = grasps.info["object_index"]
    assert np.sum(idx == 0) > 0, "the bar should still be graspable"
    assert np.sum(idx == 2) == 0, "a 12 cm cube is wider than the aperture"
    objects = [(o[1][:3, 3], o[1][:3, :3], np.array(o[0].extents) / 2) for o in (bar, cube, big)]
    for X in grasps.poses:
        for box in hand_boxes_W(X):
            assert not any(obb_overlap(*box, *obj) for obj in objects), "hand box overlaps an object"
    assert np.all(grasps.positions[idx == 0, 1] < 0.08), "bar grasps must avoid the cube"


def test_oracle_no_objects():
    grasps = OracleGraspPlanner(HAND).plan([], 0.0)
    assert len(grasps) == 0 and "object_index" in grasps.info


def test_oracle_finds_grasps_on_ten_separate_objects():
    rng = np.random.default_rng(5)
    objects = []
    for i in range(10):
        x, y = (i % 5) * 0.11 - 0.22, (i // 5) * 0.12 - 0.06
        kind = i % 3
        if kind == 0:
            mesh = trimesh.creation.box(rng.uniform(0.03, 0.07, 3))
        elif kind == 1:
            mesh = trimesh.creation.cylinder(radius=rng.uniform(0.015, 0.035), height=rng.uniform(0.05, 0.15))
        else:
            mesh = trimesh.creation.icosphere(3, rng.uniform(0.015, 0.035))
        objects.append((mesh, pose(x, y, -mesh.bounds[0, 2], rng.uniform(0, np.pi)), f"object_{i}"))
    planner = OracleGraspPlanner(HAND)
    grasps = planner.plan(objects, 0.0)
    per_object = np.bincount(grasps.info["object_index"], minlength=10)
    assert np.all(per_object > 0), f"every object here is graspable, got {per_object}"
