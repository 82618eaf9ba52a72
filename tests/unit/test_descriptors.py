"""ROT crops and GC images (stack.detection.descriptors) against hand-worked values and brute force."""
import numpy as np
import pytest

from stack.detection.descriptors import (
    VIEW_AXES,
    GCInput,
    RotInput,
    closing_region_mask,
    cloud_normals,
    gc_images,
    grasp_widths,
    rot_crops,
    rot_height_maps,
    rot_inputs,
)
from stack.detection.hypotheses import orientation_set
from stack.geometry.grasp import make_pose
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import closing_region_points
from stack.geometry.push import push_pairs, push_to_contact

HAND = default_hand()


def plane_cloud(z=0.5, half=0.04, step=0.001):
    u = np.arange(-half, half + 1e-9, step)
    x, y = np.meshgrid(u, u, indexing="ij")
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]


def box_cloud(rng, n=4000, size=(0.04, 0.03, 0.05), center=(0.01, -0.02, 0.5)):
    """Points on the camera-facing faces of a box (a rough single view)."""
    s = np.asarray(size)
    p = rng.uniform(-0.5, 0.5, (n, 3)) * s
    face = rng.integers(0, 3, n)
    p[np.arange(n), face] = -0.5 * s[face]       # the -x, -y, -z faces face the camera side
    return p + center


def test_plane_crops_are_flat_and_centred():
    cfg = RotInput()
    p = plane_cloud()
    crops = rot_inputs(p, p[[0, len(p) // 2]], cfg)
    assert crops.shape == (2, 3, cfg.size, cfg.size) and crops.dtype == np.float32
    c = crops[1]
    # z view: the plane at the sampled point's own depth: 0.5 everywhere it is seen; the whole
    # window lies on the 8 cm plane (11.2 cm window: the rim beyond it is empty).
    S = cfg.size
    mid = c[0, S // 2 - 5:S // 2 + 5, S // 2 - 5:S // 2 + 5]
    np.testing.assert_allclose(mid, 0.5, atol=1e-6)
    assert (c[0] == 0).any()                       # beyond the plane's edge: empty
    # x and y views see the plane edge-on: one row of cells at the point's own height.
    for ch in (1, 2):
        occupied = np.argwhere(c[ch] > 0)
        assert len(np.unique(occupied[:, 1])) == 1 and occupied[0, 1] == S // 2


def test_crops_are_translation_invariant_and_see_depth():
    rng = np.random.default_rng(0)
    p = box_cloud(rng)
    q = p + np.array([0.0351, -0.0123, 0.1])       # not a multiple of the cell
    cfg = RotInput()
    a = rot_inputs(p, p[:50], cfg)
    b = rot_inputs(q, q[:50], cfg, center_C=p.mean(axis=0) + np.array([0.0351, -0.0123, 0.1]))
    np.testing.assert_allclose(a, b, atol=2e-5)
    # A point 1 cm nearer the camera than the sample reads 0.5 + 0.01 / window.
    plane = plane_cloud(z=0.5)
    bump = np.array([[0.0, 0.0, 0.49]])
    cloud = np.r_[plane, bump]
    hm = rot_height_maps(cloud, cfg)
    crop = rot_crops(hm, np.array([[0.0105, 0.0, 0.5]]), cfg)[0, 0]
    assert crop.max() == pytest.approx(0.5 + 0.01 / cfg.window, abs=1e-5)


def test_height_maps_match_brute_force():
    rng = np.random.default_rng(1)
    p = box_cloud(rng, n=800)
    cfg = RotInput(size=16, cell=0.005)
    hm = rot_height_maps(p, cfg)
    for (ax, ar, ac), m in zip(VIEW_AXES, hm.maps):
        ref = np.full_like(m, -np.inf)
        i = np.floor((p[:, ar] - hm.origin[ar]) / cfg.cell).astype(int)
        j = np.floor((p[:, ac] - hm.origin[ac]) / cfg.cell).astype(int)
        for a, b, h in zip(i, j, -p[:, ax]):
            ref[a, b] = max(ref[a, b], h)
        np.testing.assert_allclose(m, ref.astype(np.float32))
    # every sampled point's crop has room: its cell is at least half a crop from the border
    crops = rot_crops(hm, p, cfg)
    assert (crops[:, :, cfg.size // 2, cfg.size // 2] > 0).all()


def reference_gc_image(points, normals, X_CG, hand, S):
    """Point-by-point reference of the GC image rule (module docstring)."""
    a, hh, fd = 0.5 * hand.max_aperture, 0.5 * hand.hand_height, 0.5 * hand.finger_depth
    R, t = X_CG[:3, :3], X_CG[:3, 3]
    g = (points - t) @ R
    n = normals @ R
    img = np.zeros((4, S, S))
    cnt = np.zeros((S, S))
    inside = (np.abs(g[:, 0]) <= hh) & (np.abs(g[:, 1]) <= a) & (np.abs(g[:, 2]) <= fd)
    for (x, y, z), nn in zip(g[inside], n[inside]):
        r = min(int((z + fd) / (2 * fd) * S), S - 1)
        c = min(int((y + a) / (2 * a) * S), S - 1)
        img[0, r, c] = max(img[0, r, c], max(0.5 + 0.5 * x / hh, 1 / 255))
        img[1:, r, c] += nn
        cnt[r, c] += 1
    img[1:] /= np.maximum(cnt, 1)
    return img, inside.sum(), (g[inside, 1].min(), g[inside, 1].max()) if inside.any() else (0, 0)


def test_gc_images_match_reference_and_widths():
    rng = np.random.default_rng(2)
    p = box_cloud(rng)
    normals = cloud_normals(p)
    # hands straight on along +z_C, closing along x or y, at a few points of the front face
    poses = []
    for k in range(6):
        c = p[rng.integers(len(p))].copy()
        closing = [1.0, 0.0, 0.0] if k % 2 else [0.0, 1.0, 0.0]
        poses.append(make_pose(np.array([0.0, 0.0, 1.0]), np.array(closing), c))
    poses = np.array(poses)
    cfg = GCInput(size=24)
    out = gc_images(p, normals, poses, HAND, cfg)
    for k in range(len(poses)):
        ref, n_in, (ylo, yhi) = reference_gc_image(p, normals, poses[k], HAND, cfg.size)
        np.testing.assert_allclose(out.images[k], ref, atol=1e-5)
        assert out.count[k] == n_in
        assert out.y_min[k] == pytest.approx(ylo) and out.y_max[k] == pytest.approx(yhi)
    w = grasp_widths(p, poses, HAND)
    np.testing.assert_allclose(w, out.widths(HAND))
    assert (w > 0).all() and (w <= HAND.max_aperture).all()
    # the fingers open symmetrically about G: the opening clears the farther side + 5 mm
    for k in range(len(poses)):
        _, _, (ylo, yhi) = reference_gc_image(p, normals, poses[k], HAND, cfg.size)
        want = min(2 * max(abs(ylo), abs(yhi)) + 0.01, HAND.max_aperture)
        assert w[k] == pytest.approx(want)
    # an empty closing region needs the full opening
    far = poses[:1].copy()
    far[0, :3, 3] += [0.0, 0.0, 1.0]
    assert grasp_widths(p, far, HAND)[0] == HAND.max_aperture
    with pytest.raises(ValueError, match="normals"):
        gc_images(p, normals[:-1], poses, HAND, cfg)


def test_normals_face_the_camera_and_mask_matches_closing_regions():
    rng = np.random.default_rng(3)
    p = box_cloud(rng)
    n = cloud_normals(p)
    # the front face's points farther than the normal radius (1 cm) from its edges
    c = p.mean(axis=0)
    front = (np.isclose(p[:, 2], p[:, 2].min()) & (np.abs(p[:, 0] - 0.01) < 0.0095)
             & (np.abs(p[:, 1] + 0.02) < 0.0045))
    assert front.sum() > 20 and c is not None
    assert (n[front] @ np.array([0, 0, -1.0]) > 0.99).all()
    from stack.geometry.hand_collision import PointGrid

    grid = PointGrid.build(p)
    poses = np.array([make_pose(np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), p[i])
                      for i in range(0, 400, 40)])
    mask = closing_region_mask(grid, poses, HAND)
    _, idx = closing_region_points(p, poses, HAND)
    ref = np.zeros(len(p), bool)
    ref[idx] = True
    np.testing.assert_array_equal(mask, ref)


def test_push_pairs_equals_all_combinations():
    rng = np.random.default_rng(4)
    p = box_cloud(rng)
    R = orientation_set()
    centers = p[rng.choice(len(p), 12, replace=False)]
    poses, valid = push_to_contact(p, centers, R, HAND)
    i, j = rng.integers(0, 12, 200), rng.integers(0, len(R), 200)
    pp, vv = push_pairs(p, centers[i], R[j], HAND)
    np.testing.assert_allclose(pp, poses[i, j])
    np.testing.assert_array_equal(vv, valid[i, j])
    with pytest.raises(ValueError, match="paired"):
        from stack.geometry.push import push_offsets

        push_offsets(p, centers[:3], R[:4], HAND, paired=True)


def test_aligned_fraction_counts_the_closing_region_normals_that_face_the_fingers():
    from stack.detection.descriptors import aligned_fraction
    from stack.geometry.hand import default_hand
    from stack.geometry.hand_collision import PointGrid
    hand = default_hand()
    rng = np.random.default_rng(0)
    # two walls facing the fingers at y = +-2 cm (normals +-y), a strip between them whose
    # normals point along x (what the turned hand's fingers face),
    # 300 points each, all inside the closing region of the identity grasp
    wall = rng.uniform(-0.01, 0.01, (600, 3)) * [1, 0, 2]
    wall[:300, 1], wall[300:, 1] = 0.02, -0.02
    floor = rng.uniform(-0.01, 0.01, (300, 3))
    floor[:, 2] = 0.02
    p = np.vstack([wall, floor])
    n = np.zeros_like(p)
    n[:300, 1], n[300:600, 1], n[600:, 0] = 1.0, -1.0, 1.0
    n[::50] = 0.0                                        # points without a normal are left out
    grid = PointGrid.build(p)
    turned = np.eye(4)
    turned[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # closing axis along x: the strip alone, all aligned
    moved = np.eye(4)
    moved[2, 3] = 1.0                                    # nothing in its closing region
    frac, count = aligned_fraction(grid, n, np.stack([np.eye(4), turned, moved]), hand, 25.0)
    has = (np.abs(n).sum(1) > 0)
    assert count[0] == has.sum() and count[1] == has[600:].sum() and count[2] == 0
    np.testing.assert_allclose(frac, [has[:600].sum() / has.sum(), 1.0, 0.0])
    with pytest.raises(ValueError, match="normals"):
        aligned_fraction(grid, n[:-1], np.eye(4)[None], hand, 25.0)
    # tilted normals: 20 deg counts at 25, not at 15
    tilt = np.radians(20)
    n2 = np.tile([0.0, np.cos(tilt), np.sin(tilt)], (len(p), 1))
    assert aligned_fraction(grid, n2, np.eye(4)[None], hand, 25.0)[0][0] == 1.0
    assert aligned_fraction(grid, n2, np.eye(4)[None], hand, 15.0)[0][0] == 0.0


def _pad_clearances_brute(p, X, hand, reach):
    """The two clearances of one open hand at X from points p by their definition, in numpy."""
    a, od = 0.5 * hand.max_aperture, 0.5 * hand.outer_diameter
    hh, fd = 0.5 * hand.hand_height, 0.5 * hand.finger_depth
    q = np.abs((p - X[:3, 3]) @ X[:3, :3])
    region = (q[:, 0] <= hh) & (q[:, 2] <= fd) & (q[:, 1] < a)
    inner = min(reach, float((a - q[region, 1]).min())) if region.any() else reach
    beyond = q[q[:, 1] >= a]
    d = np.linalg.norm(np.maximum(beyond - [hh, od, fd], 0.0), axis=1)
    outer = min(reach, float(d.min())) if len(d) else reach
    return inner, outer


def test_pad_clearances_measure_the_room_left_to_the_open_fingers():
    from stack.detection.descriptors import pad_clearances
    from stack.geometry.hand_collision import PointGrid
    a, od = 0.5 * HAND.max_aperture, 0.5 * HAND.outer_diameter
    fd = 0.5 * HAND.finger_depth
    # hand-worked: a point 2 mm inside a pad face, one 1 mm beyond a finger's outer face, one
    # inside the other finger, one in front of the fingertips (in neither count), one far off
    pts = {"inner2": [0, a - 0.002, 0], "outer1": [0, -(od + 0.001), 0], "in_finger": [0, a + 0.001, 0],
           "front": [0, 0, fd + 0.001], "far": [0.3, 0.3, 0.3]}
    cases = [(["inner2"], 0.002, 0.01), (["outer1"], 0.01, 0.001), (["in_finger"], 0.01, 0.0),
             (["front", "far"], 0.01, 0.01), (["inner2", "outer1"], 0.002, 0.001)]
    for names, inner, outer in cases:
        grid = PointGrid.build(np.array([pts[k] for k in names], float))
        got = pad_clearances(grid, np.eye(4)[None], HAND, 0.01)
        np.testing.assert_allclose([got[0][0], got[1][0]], [inner, outer], atol=1e-12, err_msg=str(names))
    # random hands about a random cloud against the definition
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.06, 0.06, (3000, 3)) * [1.0, 1.0, 0.5]
    poses = np.stack([_random_pose(rng) for _ in range(40)])
    inner, outer = pad_clearances(PointGrid.build(p), poses, HAND, 0.006)
    want = np.array([_pad_clearances_brute(p, X, HAND, 0.006) for X in poses])
    np.testing.assert_allclose(inner, want[:, 0], atol=1e-12)
    np.testing.assert_allclose(outer, want[:, 1], atol=1e-12)
    assert (inner < 0.006).any() and (outer < 0.006).any() and (outer == 0).any()


def _random_pose(rng):
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    X = np.eye(4)
    X[:3, :3] = Q * np.sign(np.linalg.det(Q))
    X[:3, 3] = rng.normal(size=3) * 0.03
    return X
