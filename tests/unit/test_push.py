"""The push to contact (stack.geometry.push), on QD's orientation set and on random rotations.

Hand-known answers use the 2F-85's geometry from models/robotiq_2f85/hand_geometry.yaml
(finger depth d = 0.045, palm depth 0.0275, aperture 0.085, outer diameter 0.105, hand
height 0.022); each expected number is derived in the comment beside it. The brute-force
reference walks the lattice one step at a time with stack.geometry.hand_collision.points_in_hand, as
the module docstring states the rule, independently of the numba kernel: the fingers and the
palm pushed, then the hand's body (the 2F-85's chassis and camera) tested at the pushed pose of
a VALID hand.
"""

import dataclasses

import numpy as np
import pytest
import trimesh
from numba import njit
from scipy.spatial.transform import Rotation

from stack.detection.hypotheses import orientation_set
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import (
    PointGrid,
    closing_region_any,
    hand_collides,
    points_in_hand,
)
from stack.geometry.push import (
    BODY_COLLISION,
    EMPTY_CLOSING_REGION,
    NO_CONTACT,
    NO_FREE_OFFSET,
    VALID,
    add_closing_offsets,
    add_collision_offsets,
    closing_region_empty,
    point_in_swept_box,
    push_boxes,
    push_offsets,
    push_to_contact,
    resolve_offset,
    swept_box,
)

HAND = default_hand()
STEP = 0.002
FD = HAND.finger_depth / 2          # 0.0225: closing region's half depth


def plane(z, half=0.2, spacing=0.002):
    """A square grid of points on the plane z_C = z, facing the camera head-on."""
    g = np.arange(-half, half + 1e-12, spacing)
    x, y = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])


def cube_surface(centre, edge=0.04, spacing=0.002):
    """Grid samples on the six faces of an axis-aligned cube."""
    g = np.arange(-edge / 2, edge / 2 + 1e-12, spacing)
    u, v = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    h = np.full(u.size, edge / 2)
    faces = [np.column_stack(c) for c in ((u, v, h), (u, v, -h), (u, h, v), (u, -h, v),
                                          (h, u, v), (-h, u, v))]
    return np.unique(np.round(np.concatenate(faces), 12), axis=0) + centre


# --------------------------------------------------------------------------------------------
# Push to contact: hand-known geometry.


def test_plane_head_on_fingertips_stop_at_plane():
    cloud = plane(0.5)
    rotations_CG = orientation_set()
    centres = np.array([[0.0, 0.0, 0.5], [0.031, -0.017, 0.5]])
    offsets, status = push_offsets(cloud, centres, rotations_CG[:4], HAND, step=STEP)
    # The centred hand's fingers reach d/2 = 0.0225 past the plane: back off to the first free
    # lattice offset, -0.024 (-0.022 still has the fingertips 0.5 mm inside). The fingertips
    # then stop 1.5 mm short of the plane, the closing-region centre d/2 + 1.5 mm = 0.024 in
    # front of it, and the closing region is empty: a face seen head-on is no grasp.
    np.testing.assert_allclose(offsets, -0.024, atol=1e-12, err_msg="back-off from a head-on plane")
    np.testing.assert_array_equal(status, EMPTY_CLOSING_REGION)
    poses, valid = push_to_contact(cloud, centres, rotations_CG[:4], HAND, step=STEP)
    assert not valid.any()
    tips_z = poses[..., 2, 3] + FD
    assert np.all((tips_z < 0.5) & (tips_z >= 0.5 - STEP)), f"fingertips at {tips_z}, plane at 0.5"
    np.testing.assert_allclose(poses[..., 2, 3], 0.476, atol=1e-12)
    np.testing.assert_allclose(poses[..., :2, 3], np.broadcast_to(centres[:, None, :2], (2, 4, 2)),
                               atol=1e-12, err_msg="a head-on push moved the hand sideways")

    # A centre 5 cm in front of the plane: free, pushed forward until the fingertips meet the
    # plane at s = 0.5 - 0.45 - 0.0225 = 0.0275; the last free lattice offset is 0.026.
    offsets, status = push_offsets(cloud, [[0.0, 0.0, 0.45]], rotations_CG[:4], HAND, step=STEP,
                                   max_forward=0.03)
    np.testing.assert_allclose(offsets, 0.026, atol=1e-12, err_msg="forward push onto a plane")
    np.testing.assert_array_equal(status, EMPTY_CLOSING_REGION)
    # By default the push reaches only d/2 + step = 0.0245: no contact from 5 cm in front.
    _, status = push_offsets(cloud, [[0.0, 0.0, 0.45]], rotations_CG[:4], HAND, step=STEP)
    np.testing.assert_array_equal(status, NO_CONTACT)
    # No back-off allowed: the centred hand on the plane cannot be freed.
    _, status = push_offsets(cloud, centres, rotations_CG[:4], HAND, step=STEP, max_back=0.0)
    np.testing.assert_array_equal(status, NO_FREE_OFFSET)


@pytest.mark.parametrize("rotation", [0, 1, 2, 3])
def test_cube_top_face(rotation):
    # A 4 cm cube standing on the plane z_C = 0.5, its top face at z_C = 0.46; the closing
    # region centred on the top face's centre. The cube (|y| <= 0.02) fits between the open
    # pads (|y| = 0.0425) at every rotation about the straight-on approach, and the centred
    # hand is free (fingers span z_C 0.4375..0.4825, palm 0.41..0.4375).
    rotations_CG = orientation_set()[[rotation]]
    cube = cube_surface([0.0, 0.0, 0.48])
    table = plane(0.5)
    table = table[np.any(np.abs(table[:, :2]) > 0.02 + 1e-9, axis=1)]
    centre = [[0.0, 0.0, 0.46]]
    # With the table: the fingertips (0.4825 + s) meet it first, at s = 0.0175, before the
    # palm (0.4375 + s) meets the top face at s = 0.0225. Last free lattice offset 0.016.
    offsets, status = push_offsets(np.concatenate([cube, table]), centre, rotations_CG, HAND, step=STEP)
    np.testing.assert_allclose(offsets, 0.016, atol=1e-12, err_msg="fingertip contact on the table")
    np.testing.assert_array_equal(status, VALID)
    # The cube alone: the palm meets the top face at s = 0.0225; last free offset 0.022.
    offsets, status = push_offsets(cube, centre, rotations_CG, HAND, step=STEP)
    np.testing.assert_allclose(offsets, 0.022, atol=1e-12, err_msg="palm contact on the top face")
    np.testing.assert_array_equal(status, VALID)
    poses, valid = push_to_contact(cube, centre, rotations_CG, HAND, step=STEP)
    assert valid.all()
    np.testing.assert_allclose(poses[0, 0, :3, 3], [0.0, 0.0, 0.482], atol=1e-12)
    np.testing.assert_allclose(poses[0, 0, :3, :3], rotations_CG[0], atol=1e-12)


def test_point_in_empty_space_is_invalid():
    cloud = np.concatenate([plane(0.5), cube_surface([0.0, 0.0, 0.48])])
    centres = np.array([[0.5, 0.5, 0.3], [0.0, 0.0, 0.2]])  # far from everything, and 0.3 in front
    poses, valid = push_to_contact(cloud, centres, orientation_set(), HAND, step=STEP)
    assert not valid.any()
    _, status = push_offsets(cloud, centres, orientation_set(), HAND, step=STEP)
    np.testing.assert_array_equal(status, NO_CONTACT)
    np.testing.assert_allclose(poses[..., :3, 3], np.broadcast_to(centres[:, None], (2, 196, 3)),
                               atol=1e-12, err_msg="an invalid push that found nothing moved the hand")
    # An empty cloud: nothing to touch.
    _, status = push_offsets(np.zeros((0, 3)), centres, orientation_set(), HAND, step=STEP)
    np.testing.assert_array_equal(status, NO_CONTACT)


def test_farthest_instead_of_no_contact():
    cloud = plane(0.5)
    rotations_CG = orientation_set()[:4]
    # 5 cm in front of the plane nothing is touched within the default reach d/2 + step =
    # 0.0245: with no_contact="farthest" the hand ends at the last lattice offset, 0.024
    # (12 steps), its closing region empty; the hand on the plane still backs off as before.
    offsets, status = push_offsets(cloud, [[0.0, 0.0, 0.45], [0.0, 0.0, 0.5]], rotations_CG, HAND, step=STEP,
                                   no_contact="farthest")
    np.testing.assert_allclose(offsets, [[0.024] * 4, [-0.024] * 4], atol=1e-12)
    np.testing.assert_array_equal(status, EMPTY_CLOSING_REGION)
    # A hand that does touch is unaffected: 0.026 as in the forward push above.
    offsets, status = push_offsets(cloud, [[0.0, 0.0, 0.45]], rotations_CG, HAND, step=STEP, max_forward=0.03,
                                   no_contact="farthest")
    np.testing.assert_allclose(offsets, 0.026, atol=1e-12)
    # Its closing region holding a point at the farthest offset: VALID. A point 2.9 cm ahead
    # of the centre is in the closing region (|z_G| <= d/2) at s = 0.024 and touches nothing.
    offsets, status = push_offsets(np.array([[0.0, 0.0, 0.479]]), [[0.0, 0.0, 0.45]], rotations_CG, HAND,
                                   step=STEP, no_contact="farthest")
    np.testing.assert_allclose(offsets, 0.024, atol=1e-12)
    np.testing.assert_array_equal(status, VALID)
    # An empty cloud: every hand goes all the way, holding nothing.
    offsets, status = push_offsets(np.zeros((0, 3)), [[0.0, 0.0, 0.45]], rotations_CG, HAND, step=STEP,
                                   no_contact="farthest")
    np.testing.assert_allclose(offsets, 0.024, atol=1e-12)
    np.testing.assert_array_equal(status, EMPTY_CLOSING_REGION)
    with pytest.raises(ValueError, match="no_contact"):
        push_offsets(cloud, [[0.0, 0.0, 0.45]], rotations_CG, HAND, no_contact="stop")


def test_inflate_and_a_longer_palm():
    rotations_CG = orientation_set()[:1]
    # A hand centred at z = 0.45, the plane at 0.45 + d/2 + 0.026 + 5e-10: at s = 0.026 (13
    # steps) the fingertips (z_G = d/2) stop 0.5 nm short of it, free; boxes grown by 1 nm touch
    # it there, and the push ends one step earlier.
    z = 0.45 + FD + 0.026 + 5e-10
    offsets, _ = push_offsets(plane(z), [[0.0, 0.0, 0.45]], rotations_CG, HAND, step=STEP, max_forward=0.03)
    np.testing.assert_allclose(offsets, 0.026, atol=1e-12)
    offsets, _ = push_offsets(plane(z), [[0.0, 0.0, 0.45]], rotations_CG, HAND, step=STEP, max_forward=0.03,
                              inflate=1e-9)
    np.testing.assert_allclose(offsets, 0.024, atol=1e-12, err_msg="an inflated fingertip touches first")
    # The palm: backing off from a head-on plane ends at s = -0.024 (above); a point on the
    # axis 1 cm behind that hand's palm (z_G = -d/2 - p - 0.01) does not change that.
    cloud = np.concatenate([plane(0.5), [[0.0, 0.0, 0.5 - FD - 0.024 - HAND.palm_depth - 0.01]]])
    offsets, status = push_offsets(cloud, [[0.0, 0.0, 0.5]], rotations_CG, HAND, step=STEP, max_back=0.05)
    np.testing.assert_allclose(offsets, -0.024, atol=1e-12)   # as the head-on plane above
    long_palm = dataclasses.replace(HAND, palm_depth=HAND.palm_depth + 0.02)
    _, status = push_offsets(cloud, [[0.0, 0.0, 0.5]], rotations_CG, long_palm, step=STEP, max_back=0.05)
    # A palm 2 cm longer holds the point at s = -0.024, and every offset back to -0.05 has the
    # point in the palm or the fingers in the plane (the palm's front passes the point only at
    # s = -0.0615): no free offset.
    np.testing.assert_array_equal(status, NO_FREE_OFFSET)
    with pytest.raises(ValueError, match="inflate"):
        push_offsets(plane(0.5), [[0.0, 0.0, 0.45]], rotations_CG, HAND, inflate=-1e-9)


def test_bad_arguments():
    rotations_CG = orientation_set()[:2]
    with pytest.raises(ValueError, match="palm depth"):
        push_to_contact(plane(0.5), [[0, 0, 0.5]], rotations_CG, HAND, step=0.05)
    with pytest.raises(ValueError, match="proper rotation"):
        push_to_contact(plane(0.5), [[0, 0, 0.5]], rotations_CG * 1.1, HAND)
    with pytest.raises(ValueError, match="proper rotation"):
        push_to_contact(plane(0.5), [[0, 0, 0.5]], rotations_CG @ np.diag([1.0, 1, -1]), HAND)


def box_surface(lo, hi, spacing=0.002):
    """Grid samples on the six faces of the axis-aligned box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [np.arange(lo[i], hi[i] + 1e-12, spacing) for i in range(3)]
    out = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        u, v = (a.ravel() for a in np.meshgrid(axes[j], axes[k], indexing="ij"))
        for side in (lo[i], hi[i]):
            face = np.empty((u.size, 3))
            face[:, i], face[:, j], face[:, k] = side, u, v
            out.append(face)
    return np.concatenate(out)


def test_the_body_stops_a_hand_whose_camera_meets_a_neighbour():
    # The cube of test_cube_top_face, approached head-on (R_CG = I: x_G = x_C); a 15 cm tall
    # neighbour stands beside it at x_C 0.07..0.10. The pushed hand (the palm on the top face,
    # G at z_C 0.482) has the camera housing at x_C 0.071..0.099, z_C 0.348..0.377 and its
    # bracket at x_C 0.030..0.071: both inside the neighbour, which the fingers (|x| <= 0.011)
    # and the chassis (r 0.0375) never reach. Turned by pi about the approach, the camera is on
    # the other side, over nothing.
    cube = cube_surface([0.0, 0.0, 0.48])
    neighbour = box_surface([0.07, -0.02, 0.35], [0.10, 0.02, 0.5])
    cloud = np.concatenate([cube, neighbour])
    turned = np.diag([-1.0, -1.0, 1.0])
    offsets, status = push_offsets(cloud, [[0.0, 0.0, 0.46]], np.stack([np.eye(3), turned]), HAND, step=STEP)
    np.testing.assert_allclose(offsets, 0.022, atol=1e-12, err_msg="the fingers and palm push as before")
    np.testing.assert_array_equal(status, [[BODY_COLLISION, VALID]])
    _, status = push_offsets(cloud, [[0.0, 0.0, 0.46]], np.stack([np.eye(3), turned]), HAND, step=STEP,
                             body=False)
    np.testing.assert_array_equal(status, [[VALID, VALID]], err_msg="body=False: fingers and palm only")
    _, valid = push_to_contact(cloud, [[0.0, 0.0, 0.46]], np.eye(3)[None], HAND.without_body(), step=STEP)
    assert valid.all(), "a hand without body parts is its fingers and palm"


# --------------------------------------------------------------------------------------------
# Push to contact: agreement with a brute-force step search.


def reference_push(cloud, centre, R, hand, step, max_back, max_forward):
    """The documented rule, one lattice offset at a time: (offset, status)."""
    # Only points within reach of the swept hand can touch it (its farthest corner is
    # sqrt(0.011^2 + 0.0525^2 + (0.0225 + 0.0275 + max_back)^2) from the centre).
    reach = np.linalg.norm([hand.hand_height / 2, hand.outer_diameter / 2,
                            hand.finger_depth / 2 + hand.palm_depth + max(max_back, max_forward)])
    near = cloud[np.linalg.norm(cloud - centre, axis=1) <= reach + 1e-6]
    p_G = (near - centre) @ R
    # Moving along z_G leaves x_G, y_G alone: a point outside the hand's x-y extent never
    # touches it, at any offset.
    p_G = p_G[(np.abs(p_G[:, 0]) <= hand.hand_height / 2 + 1e-9)
              & (np.abs(p_G[:, 1]) <= hand.outer_diameter / 2 + 1e-9)]
    k_back, k_fwd = int(np.floor(max_back / step + 1e-9)), int(np.floor(max_forward / step + 1e-9))
    ks = np.arange(-k_back, k_fwd + 1)
    shifted = (p_G[None] - np.outer(ks * step, [0, 0, 1])[:, None]).reshape(-1, 3)
    masks = points_in_hand(shifted, hand)
    fingers_palm = masks.left_finger | masks.right_finger | masks.palm
    collides = dict(zip(ks, fingers_palm.reshape(len(ks), -1).any(axis=1)))
    closing = dict(zip(ks, masks.closing.reshape(len(ks), -1).any(axis=1)))
    if not collides[0]:
        k = 1
        while k <= k_fwd and not collides[k]:
            k += 1
        if k > k_fwd:
            return 0.0, NO_CONTACT
        k -= 1
    else:
        k = -1
        while k >= -k_back and collides[k]:
            k -= 1
        if k < -k_back:
            return 0.0, NO_FREE_OFFSET
    if not closing[k]:
        return k * step, EMPTY_CLOSING_REGION
    # The body, at the pushed pose, against every cloud point (not only those the fingers reach).
    body = points_in_hand((cloud - centre - k * step * R[:, 2]) @ R, hand).body
    return k * step, (BODY_COLLISION if body.any() else VALID)


def random_scene_C(rng, spacing=0.004):
    """A few random boxes and cylinders on a table plane 0.6 m in front of a tilted camera."""
    parts = []
    for i in range(5):
        mesh = (trimesh.creation.box(rng.uniform(0.02, 0.08, 3)) if i % 2 else
                trimesh.creation.cylinder(radius=rng.uniform(0.01, 0.04), height=rng.uniform(0.03, 0.12)))
        X = np.eye(4)
        X[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        X[:3, 3] = [*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.0, 0.05)]
        pts, _ = trimesh.sample.sample_surface(mesh, int(mesh.area / spacing ** 2),
                                               seed=int(rng.integers(1 << 30)))
        parts.append(pts @ X[:3, :3].T + X[:3, 3])
    parts.append(np.column_stack([rng.uniform(-0.15, 0.15, (4000, 2)), np.zeros(4000)]))
    pts_W = np.concatenate(parts)
    # World z up, table at z_W = 0; the camera 0.6 m away looking down at 50 deg from vertical.
    R_WC = Rotation.from_euler("x", 180 - 50, degrees=True).as_matrix()
    p_WC = R_WC @ [0, 0, -0.6]
    return (pts_W - p_WC) @ R_WC


@pytest.mark.parametrize("seed, step, max_back, max_forward",
                         [(0, 0.002, 0.045, 0.03), (1, 0.002, None, None), (2, 0.001, 0.03, 0.04)])
def test_agrees_with_step_search(seed, step, max_back, max_forward):
    rng = np.random.default_rng(seed)
    cloud = random_scene_C(rng)
    centres = np.concatenate([cloud[rng.choice(len(cloud), 6, replace=False)],
                              cloud[rng.choice(len(cloud), 2)] + rng.normal(0, 0.02, (2, 3)),
                              [cloud.mean(axis=0) - [0.0, 0.0, 0.3]]])  # in front of everything
    rotations = np.concatenate([orientation_set(),
                                Rotation.random(16, random_state=seed).as_matrix()])
    offsets, status = push_offsets(cloud, centres, rotations, HAND, step=step, max_back=max_back,
                                   max_forward=max_forward)
    reach = FD + step  # the documented default of both
    ref = np.array([[reference_push(cloud, c, R, HAND, step, max_back or reach, max_forward or reach)
                     for R in rotations] for c in centres])
    np.testing.assert_array_equal(status, ref[..., 1].astype(int),
                                  err_msg="status differs from the step search")
    np.testing.assert_allclose(offsets, ref[..., 0], atol=1e-12,
                               err_msg="offset differs from the step search")
    if max_forward is None:  # by default a centre on the cloud always meets it (the palm, at d/2)
        assert not np.any(status[:6] == NO_CONTACT), "a cloud-point centre found no contact"
    counts = {s: int((status == s).sum())
              for s in (VALID, EMPTY_CLOSING_REGION, NO_CONTACT, NO_FREE_OFFSET, BODY_COLLISION)}
    assert min(counts.values()) >= 1 and counts[VALID] >= 50, \
        f"the scene does not exercise every outcome: {counts}"

    # The other kernels agree: each pushed hand is free, one step further it collides, and the
    # valid ones hold points; the same with a reused grid of another cell size.
    poses, valid = push_to_contact(cloud, centres, rotations, HAND, step=step, max_back=max_back,
                                   max_forward=max_forward)
    pushed = poses[(status <= EMPTY_CLOSING_REGION) | (status == BODY_COLLISION)]
    assert not hand_collides(cloud, pushed, HAND, body=False).any(), "a pushed hand's fingers or palm collide"
    further = pushed.copy()
    further[:, :3, 3] += step * pushed[:, :3, 2]
    assert hand_collides(cloud, further, HAND, body=False).all(), "a pushed hand is free one step further"
    assert not hand_collides(cloud, poses[valid], HAND).any(), "a valid hand's body collides"
    assert hand_collides(cloud, poses[status == BODY_COLLISION], HAND).all()
    assert closing_region_any(cloud, poses[valid], HAND).all()
    assert not closing_region_any(cloud, poses[status == EMPTY_CLOSING_REGION], HAND).any()
    poses2, valid2 = push_to_contact(None, centres, rotations, HAND, step=step, max_back=max_back,
                                     max_forward=max_forward, grid=PointGrid.build(cloud, 0.023))
    np.testing.assert_array_equal(valid2, valid)
    np.testing.assert_allclose(poses2, poses, atol=1e-12)


def reference_push_poses(cloud, centres, rotations, hand, step, max_back, max_forward, *,
                         inflate=0.0, no_contact="invalid"):
    """The documented rule with the options, one lattice offset at a time, every offset of
    every hand tested by stack.geometry.hand_collision.hand_collides (its own ``inflate``;
    fingers and palm, then the body at a VALID hand's pushed pose) and closing_region_any:
    (offsets, status), both (K, R)."""
    k_back, k_fwd = int(np.floor(max_back / step + 1e-9)), int(np.floor(max_forward / step + 1e-9))
    ks = np.arange(-k_back, k_fwd + 1)
    K, R = len(centres), len(rotations)
    poses = np.tile(np.eye(4), (K, R, len(ks), 1, 1))
    poses[..., :3, :3] = rotations[None, :, None]
    poses[..., :3, 3] = (centres[:, None, None, :]
                         + (ks * step)[None, None, :, None] * rotations[None, :, None, :, 2])
    flat = poses.reshape(-1, 4, 4)
    collides = hand_collides(cloud, flat, hand, inflate=inflate, body=False).reshape(K, R, len(ks))
    body = hand_collides(cloud, flat, hand, inflate=inflate).reshape(K, R, len(ks)) & ~collides
    closing = closing_region_any(cloud, flat, hand).reshape(K, R, len(ks))
    offsets, status = np.zeros((K, R)), np.zeros((K, R), int)
    j0 = k_back
    for i in range(K):
        for r in range(R):
            c = collides[i, r]
            if not c[j0]:
                hit = np.flatnonzero(c[j0 + 1:])
                if len(hit):
                    j = j0 + hit[0]
                elif no_contact == "farthest":
                    j = len(ks) - 1
                else:
                    status[i, r] = NO_CONTACT
                    continue
            else:
                free = np.flatnonzero(~c[:j0][::-1])
                if not len(free):
                    status[i, r] = NO_FREE_OFFSET
                    continue
                j = j0 - 1 - free[0]
            offsets[i, r] = ks[j] * step
            status[i, r] = (EMPTY_CLOSING_REGION if not closing[i, r, j] else
                            BODY_COLLISION if body[i, r, j] else VALID)
    return offsets, status


@pytest.mark.parametrize("seed, inflate, palm_extra, no_contact",
                         [(3, 0.0, 0.0, "farthest"), (4, 0.003, 0.0, "invalid"),
                          (5, 0.002, 0.02, "farthest")])
def test_options_agree_with_step_search(seed, inflate, palm_extra, no_contact):
    # Inflated boxes (a few mm, so that the results differ from the plain push), a longer palm
    # and the farthest offset for hands that touch nothing, against hand_collides step by step.
    rng = np.random.default_rng(seed)
    cloud = random_scene_C(rng)
    hand = dataclasses.replace(HAND, palm_depth=HAND.palm_depth + palm_extra)
    centres = np.concatenate([cloud[rng.choice(len(cloud), 5, replace=False)],
                              cloud[rng.choice(len(cloud), 3)] + rng.normal(0, 0.02, (3, 3)),
                              [cloud.mean(axis=0) - [0.0, 0.0, 0.3]]])  # in front of everything
    rotations = np.concatenate([orientation_set()[::3], Rotation.random(12, random_state=seed).as_matrix()])
    step, max_back, max_forward = 0.002, 0.03, 0.04
    kw = dict(step=step, max_back=max_back, max_forward=max_forward)
    offsets, status = push_offsets(cloud, centres, rotations, hand, inflate=inflate,
                                   no_contact=no_contact, **kw)
    ref_off, ref_status = reference_push_poses(cloud, centres, rotations, hand, inflate=inflate,
                                               no_contact=no_contact, **kw)
    np.testing.assert_array_equal(status, ref_status, err_msg="status differs from the step search")
    np.testing.assert_allclose(offsets, ref_off, atol=1e-12, err_msg="offset differs from the step search")
    counts = np.bincount(status.ravel(), minlength=4)
    assert counts[VALID] >= 30 and counts[NO_FREE_OFFSET] >= 1, f"outcomes {counts}"
    if no_contact == "farthest":
        assert counts[NO_CONTACT] == 0
        assert np.sum(np.isclose(offsets, max_forward)) >= 1, "no hand went all the way"
    else:
        assert counts[NO_CONTACT] >= 1
    plain_off, _ = push_offsets(cloud, centres, rotations, hand, no_contact=no_contact, **kw)
    if inflate:
        assert np.any(plain_off != offsets), "inflating the boxes changed nothing"


# --------------------------------------------------------------------------------------------
# The building blocks: the rule over any set of points that covers the swept box.


@njit(cache=False)
def _blocks_over_every_point(points, centres, rotations, boxes, step, k_back, k_fwd, farthest):
    """push_offsets (paired) from the building blocks alone, over every cloud point in its
    order (no grid, no culling): how a kernel other than push_offsets' (GPD's) pushes."""
    a_in, a_out, hh, tip, base, front, pd, od2, a_cr, hh_cr, fd_cr = boxes
    y_max, z_lo, z_hi = swept_box(a_out, tip, front, pd, od2, step, k_back, k_fwd)
    inv_step = 1.0 / step
    n = centres.shape[0]
    out_k = np.zeros(n, np.int64)
    out_status = np.zeros(n, np.int8)
    for i in range(n):
        R = rotations[i]
        t = centres[i]
        coll = np.zeros(k_back + k_fwd + 2, np.int32)
        occ = np.zeros(k_back + k_fwd + 2, np.int32)
        for q in range(points.shape[0]):
            dx = points[q, 0] - t[0]
            dy = points[q, 1] - t[1]
            dz = points[q, 2] - t[2]
            x = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
            y = abs(R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz)
            z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
            if point_in_swept_box(x, y, z, hh, y_max, z_lo, z_hi):
                add_collision_offsets(coll, y, z, a_in, a_out, tip, base, front, pd, od2,
                                      inv_step, k_back, k_fwd)
                add_closing_offsets(occ, x, y, z, a_cr, hh_cr, fd_cr, inv_step, k_back, k_fwd)
        kstar, status = resolve_offset(coll, k_back, k_fwd, farthest)
        if status == VALID and closing_region_empty(occ, kstar):
            status = EMPTY_CLOSING_REGION
        out_k[i] = kstar - k_back
        out_status[i] = status
    return out_k, out_status


@pytest.mark.parametrize("seed, inflate, palm_extra, no_contact, max_back, max_forward",
                         [(6, 0.0, 0.0, "invalid", None, None), (7, 1e-9, 0.02, "farthest", 0.0, 0.035),
                          (8, 0.003, 0.0, "farthest", 0.03, 0.04)])
def test_building_blocks_over_every_point_give_push_offsets(seed, inflate, palm_extra, no_contact,
                                                            max_back, max_forward):
    # The rule is written once, in the building blocks; push_offsets runs them over the grid
    # cells each hand sweeps. Run over every point instead (as GPD's kernel runs them over the
    # points it gathered), they give the same offsets and status, bit for bit.
    rng = np.random.default_rng(seed)
    cloud = random_scene_C(rng)
    hand = dataclasses.replace(HAND, palm_depth=HAND.palm_depth + palm_extra)
    n = 400
    centres = np.concatenate([cloud[rng.choice(len(cloud), n // 2)],
                              cloud[rng.choice(len(cloud), n // 2)] + rng.normal(0, 0.02, (n // 2, 3))])
    rotations = Rotation.random(n, random_state=seed).as_matrix()
    offsets, status = push_offsets(cloud, centres, rotations, hand, max_back=max_back,
                                   max_forward=max_forward, paired=True, no_contact=no_contact,
                                   inflate=inflate, body=False)
    reach = FD + STEP
    k_back = int(np.floor((reach if max_back is None else max_back) / STEP + 1e-9))
    k_fwd = int(np.floor((reach if max_forward is None else max_forward) / STEP + 1e-9))
    k, s = _blocks_over_every_point(cloud, centres, rotations, push_boxes(hand, inflate), STEP,
                                    k_back, k_fwd, no_contact == "farthest")
    np.testing.assert_array_equal(s, status)
    np.testing.assert_array_equal(k * STEP, offsets)
    counts = np.bincount(status, minlength=4)
    assert counts[VALID] >= 10 and counts[NO_FREE_OFFSET] >= 10, f"outcomes {counts}"
