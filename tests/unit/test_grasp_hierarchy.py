"""The grasp selection hierarchy's stages (stack.selection.hierarchy) on hand-made scenes."""
import dataclasses
import logging

import numpy as np
import pytest

from stack.geometry.cloud import transform_points, view_bounds
from stack.geometry.grasp import Grasps, make_pose
from stack.geometry.hand import default_hand
from stack.geometry.hand_collision import hand_collides, lowest_height
from stack.selection.hierarchy import (
    HierarchyConfig,
    center_on_points,
    cluster_grasps,
    collision_free,
    in_view,
    lift_off_table,
    near_failed,
    push_forward,
    refine,
    select_hierarchical,
)

HAND = default_hand()
Q_VIEW = np.array([3.11, -1.47, 1.06, -1.16, -1.66, -0.03])
DOWN, Y = np.array([0, 0, -1.0]), np.array([0, 1.0, 0])


def block(center=(0.5, 0.0, 0.03), size=(0.03, 0.04, 0.06), step=0.002):
    """Points on the top and the four sides of a block standing on the table (world frame)."""
    c, s = np.asarray(center), np.asarray(size) / 2
    u = np.arange(-1, 1 + 1e-9, step / s.min())
    pts = []
    for ax in range(3):
        for sign in (-1, 1):
            if ax == 2 and sign < 0:
                continue          # the bottom face is on the table
            o = [i for i in range(3) if i != ax]
            a, b = np.meshgrid(u, u, indexing="ij")
            q = np.zeros((a.size, 3))
            q[:, ax] = sign
            q[:, o[0]], q[:, o[1]] = a.ravel(), b.ravel()
            pts.append(q * s + c)
    return np.unique(np.concatenate(pts).round(6), axis=0)


def grasps(positions, approaches=None, closings=None, scores=None, width=0.085):
    n = len(positions)
    approaches = [DOWN] * n if approaches is None else approaches
    closings = [Y] * n if closings is None else closings
    poses = np.array([make_pose(np.asarray(a, float), np.asarray(c, float), np.asarray(p, float))
                      for p, a, c in zip(positions, approaches, closings)])
    return Grasps(poses, np.full(n, width), np.full(n, 0.7) if scores is None else np.asarray(scores, float))


def test_center_moves_onto_the_points_and_narrows_the_width():
    pts = block()
    g = grasps([[0.5, 0.015, 0.05]])        # closing along y, 15 mm off the block's middle
    c = center_on_points(pts, g, HAND, margin=0.005)
    assert c.positions[0, 1] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(c.positions[0, [0, 2]], [0.5, 0.05])
    assert c.widths[0] == pytest.approx(0.04 + 0.01, abs=1e-6)
    far = grasps([[0.9, 0.0, 0.05]])        # nothing in its closing region: unchanged
    np.testing.assert_array_equal(center_on_points(pts, far, HAND).poses, far.poses)


def test_push_forward_only_when_the_points_are_far_from_the_palm():
    pts = block()                           # top face at z = 0.06
    # G at z = 0.08: the top face is 2 cm in, the fingertips 2.25 cm below G: the nearest
    # point is 3.25 cm from the palm (> half the finger depth): pushed down to contact.
    shallow = grasps([[0.5, 0.0, 0.08]], closings=[[1.0, 0, 0]])
    g, off = push_forward(pts, shallow, HAND, step=0.001)
    assert off[0] > 0.005
    assert not hand_collides(pts, g.poses, HAND)[0]
    one_more = g.poses.copy()
    one_more[:, :3, 3] += 0.0015 * one_more[:, :3, 2]
    assert hand_collides(pts, one_more, HAND)[0]
    # palm 2 mm above the top face (G at 0.062 - 0.0225), fingers astride the 3 cm block:
    # the nearest point is 2 mm from the palm: left alone
    deep = grasps([[0.5, 0.0, 0.0395]], closings=[[1.0, 0, 0]])
    assert not hand_collides(pts, deep.poses, HAND)[0]
    _, off = push_forward(pts, deep, HAND)
    assert off[0] == 0.0


def upright_cone(radius=0.03, height=0.08, n=20000):
    """Points on the side of a cone standing on its base at the origin, tip up (all of the side
    is seen from above)."""
    rng = np.random.default_rng(0)
    h = height * (1 - np.sqrt(rng.random(n)))          # uniform over the side's area
    r, th = radius * (1 - h / height), rng.random(n) * 2 * np.pi
    return np.c_[r * np.cos(th), r * np.sin(th), h]


def test_a_pushed_grasp_opens_to_the_width_where_the_push_left_it():
    """A top-down grasp 3 cm above a cone's tip sees only the tip in its closing region; the push
    takes the fingers 3 cm deeper, where the cone is wider than that: the width must be the
    one there (pile seed 15: a finger landed on the cone, 37 mm open over a wider cone)."""
    R, H = 0.03, 0.08
    pts = upright_cone(R, H)
    palm_above_tip = 0.03
    g = grasps([[0.0, 0.0, H + palm_above_tip - HAND.finger_depth / 2]], closings=[[1.0, 0, 0]])
    before = center_on_points(pts, g, HAND, margin=0.01)
    ref = refine(pts, g, HAND, HierarchyConfig(width_margin=0.01), table_z=0.0)
    assert ref.pushed[0] > 0.02
    tips_z = ref.grasps.poses[0, 2, 3] - HAND.finger_depth / 2
    cone_there = 2 * R * (1 - tips_z / H)               # the cone's diameter at the fingertips
    assert before.widths[0] < cone_there                # the width from before the push: too narrow
    assert ref.grasps.widths[0] >= cone_there + 2 * 0.01 - 0.002
    assert ref.free[0]
    # a grasp that is not pushed keeps the width of its first centring
    level = grasps([[0.0, 0.0, H - HAND.finger_depth / 2]], closings=[[1.0, 0, 0]])
    ref2 = refine(pts, level, HAND, HierarchyConfig(width_margin=0.01), table_z=0.0)
    assert ref2.pushed[0] == 0.0
    assert ref2.grasps.widths[0] == pytest.approx(center_on_points(pts, level, HAND, margin=0.01).widths[0])


def test_clusters_of_aligned_grasps_and_their_centres():
    rng = np.random.default_rng(0)
    base = np.array([0.5, 0.0, 0.05])
    pos = base + rng.uniform(-0.005, 0.005, (5, 3))
    closings = [Y if i % 2 else -Y for i in range(5)]          # the closing sign does not matter
    tilted = make_pose(np.array([0, np.sin(0.7), -np.cos(0.7)]), np.array([1.0, 0, 0]), base)
    g = grasps(list(pos) + [base + [0.1, 0, 0], base], closings=closings + [Y, [1.0, 0, 0]],
               scores=[0.9, 0.8, 0.7, 0.6, 0.5, 0.95, 0.4])
    g.poses[6] = tilted                                           # near but not aligned
    labels, centers = cluster_grasps(g, distance=0.02, angle_deg=20, min_inliers=3)
    np.testing.assert_array_equal(labels, [0, 0, 0, 0, 0, -1, -1])
    assert len(centers) == 1 and centers.info["inliers"][0] == 5
    np.testing.assert_allclose(centers.positions[0], pos.mean(axis=0))
    np.testing.assert_allclose(centers.approaches[0], DOWN, atol=1e-9)
    assert abs(centers.closing_axes[0] @ Y) == pytest.approx(1.0)
    assert centers.scores[0] == pytest.approx(0.7)
    np.testing.assert_allclose(np.linalg.det(centers.poses[0, :3, :3]), 1.0)
    none, c0 = cluster_grasps(g, min_inliers=6)
    assert (none == -1).all() and len(c0) == 0


def test_collision_and_table_checks():
    pts = block()
    through = grasps([[0.5, 0.0, 0.03]], width=0.02)              # fingers inside the block
    ok_pose = grasps([[0.5, 0.0, 0.05]], width=0.05)
    low = grasps([[0.7, 0.0, 0.01]], width=0.05)                  # fingertips below the table
    g = Grasps(np.concatenate([through.poses, ok_pose.poses, low.poses]), [0.02, 0.05, 0.05], [0.5] * 3)
    np.testing.assert_array_equal(collision_free(pts, g, HAND, table_z=0.0), [False, True, False])
    np.testing.assert_array_equal(collision_free(pts, g, HAND), [False, True, True])


def test_a_hand_too_near_the_table_is_backed_off_until_it_clears_it():
    """A book lying flat (26 mm): a tilted grasp across it whose open finger comes down to 2 mm
    above the table is backed off along its approach to the clearance and kept, instead of
    rejected; one that would leave the book, or that cannot rise by backing off, is not moved."""
    pts = block(center=(0.5, 0.0, 0.013), size=(0.1, 0.064, 0.026))
    tilt = np.array([np.sin(np.radians(25)), 0.0, -np.cos(np.radians(25))])
    flat = np.array([1.0, 0.0, 0.0])
    g = grasps([[0.5, 0.0, 0.02], [0.44, 0.0, 0.012]], approaches=[tilt, flat], width=0.084)
    # put the first hand's lowest corner 2 mm above the table
    g.poses[0, 2, 3] += 0.002 - lowest_height(g.poses[:1], HAND)[0]
    assert lowest_height(g.poses, HAND)[1] < 0.005
    lifted, back = lift_off_table(pts, g, HAND, table_z=0.0, table_clearance=0.005)
    low = lowest_height(lifted.poses, HAND)
    assert 0.005 <= low[0] < 0.005 + 0.002 * np.cos(np.radians(25)) + 1e-9
    assert back[0] == pytest.approx(0.004) and back[1] == 0.0         # 3 mm up at cos 25 deg: two steps
    np.testing.assert_allclose(lifted.poses[0, :3, 3], g.poses[0, :3, 3] - back[0] * tilt, atol=1e-12)
    np.testing.assert_array_equal(lifted.poses[1], g.poses[1])       # horizontal: backing off cannot raise it
    # refine keeps the tilted grasp with the lift on (the default), and rejects it without or
    # with too short a lift
    assert refine(pts, g.subset([0]), HAND, HierarchyConfig(lift_max=0.008), table_z=0.0).free[0]
    assert refine(pts, g.subset([0]), HAND, table_z=0.0).free[0]
    assert not refine(pts, g.subset([0]), HAND, HierarchyConfig(lift_max=0.0), table_z=0.0).free[0]
    assert not refine(pts, g.subset([0]), HAND, HierarchyConfig(lift_max=0.002), table_z=0.0).free[0]
    # farther to go than half the finger depth: not moved
    over = grasps([[0.5, 0.0, 0.02]], approaches=[tilt], width=0.084)
    over.poses[0, :3, 3] += 0.05 * tilt
    kept, b = lift_off_table(pts, over, HAND, table_z=0.0)
    assert b[0] == 0.0 and np.array_equal(kept.poses, over.poses)
    # a closing region that would lose its points (a sliver 1 mm inside the fingertips' end): not moved
    P = g.poses[0]
    tip_G = np.array([[0.0, y, 0.5 * HAND.finger_depth - 0.001] for y in (-0.01, 0.0, 0.01)])
    sliver = tip_G @ P[:3, :3].T
    kept, b = lift_off_table(sliver + P[:3, 3], g.subset([0]), HAND, table_z=0.0)
    assert b[0] == 0.0 and np.array_equal(kept.poses, g.poses[:1])


def test_where_a_lifted_grasp_goes_by_lift_order():
    pts = block(center=(0.5, 0.0, 0.013), size=(0.1, 0.064, 0.026))
    tilt = np.array([np.sin(np.radians(25)), 0.0, -np.cos(np.radians(25))])
    g = grasps([[0.5, 0.0, 0.02], [0.5, 0.02, 0.02]], approaches=[tilt, DOWN], scores=[0.95, 0.6],
               width=0.084)
    g.poses[0, 2, 3] += 0.002 - lowest_height(g.poses[:1], HAND)[0]         # needs a lift
    g.poses[1, 2, 3] += 0.012 - lowest_height(g.poses[1:], HAND)[0]         # clears the table
    cfg = HierarchyConfig(lift_max=0.008, cluster_min_inliers=10)
    assert cfg.lift_order == "group"                                        # the default
    # "group": the lifted grasp leaves "score_above" for "lifted", tried after it
    ref = refine(pts, g, HAND, cfg, table_z=0.0)
    assert ref.free.all() and list(ref.apart) == [True, False]
    groups = ref.groups()
    assert list(groups["lifted"]) == [0] and list(groups["score_above"]) == [1]
    plans, _ = select_hierarchical(ref, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert plans and {p.index for p in plans} == {1} and plans[0].group == "score_above"
    # "last": in its own group, after the unmoved one
    ref_last = refine(pts, g, HAND, dataclasses.replace(cfg, lift_order="last"), table_z=0.0)
    assert list(ref_last.lifted) == [True, False] and not ref_last.apart.any()
    assert list(ref_last.groups()["score_above"]) == [0, 1] and not len(ref_last.groups()["lifted"])
    plans, _ = select_hierarchical(ref_last, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert {p.index for p in plans} == {1}
    # "score": both are ranked together
    ref2 = refine(pts, g, HAND, dataclasses.replace(cfg, lift_order="score"), table_z=0.0)
    assert not ref2.lifted.any() and not ref2.apart.any()
    plans2, _ = select_hierarchical(ref2, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert {p.index for p in plans2} == {0, 1}
    # when the unmoved one is gone, the lifted one is taken, from "lifted" (from "score_above": "last")
    for order, group in (("group", "lifted"), ("last", "score_above")):
        ref3 = refine(pts, g.subset([0]), HAND, dataclasses.replace(cfg, lift_order=order), table_z=0.0)
        plans3, _ = select_hierarchical(ref3, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
        assert [p.index for p in plans3] == [0] and plans3[0].group == group
    # scored below the threshold, a lifted grasp goes after the unmoved ones of "score_below"
    low = Grasps(g.poses, g.widths, np.array([0.3, 0.2]), g.frame)
    ref4 = refine(pts, low, HAND, cfg, table_z=0.0)
    assert list(ref4.groups()["score_below"]) == [0, 1] and not len(ref4.groups()["lifted"])
    plans4, _ = select_hierarchical(ref4, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert {p.index for p in plans4} == {1} and plans4[0].group == "score_below"
    with pytest.raises(ValueError, match="lift_order"):
        refine(pts, g, HAND, dataclasses.replace(cfg, lift_order="first"), table_z=0.0)


def three_aligned_over_a_book():
    """A book lying flat (26 mm) and three aligned grasps across it tilted 25 deg (scores 0.9,
    0.8, 0.7), their open hands' lowest corners 12, 2 and 1 mm above the table: the last two
    need a lift."""
    pts = block(center=(0.5, 0.0, 0.013), size=(0.1, 0.064, 0.026))
    tilt = np.array([np.sin(np.radians(25)), 0.0, -np.cos(np.radians(25))])
    g = grasps([[0.5, 0.0, 0.02], [0.502, 0.0, 0.02], [0.498, 0.0, 0.02]], approaches=[tilt] * 3,
               scores=[0.9, 0.8, 0.7], width=0.084)
    for i, height in enumerate((0.012, 0.002, 0.001)):
        g.poses[i, 2, 3] += height - lowest_height(g.poses[i:i + 1], HAND)[0]
    return pts, g


def test_lifted_grasps_in_a_group_of_their_own_leave_the_clusters_as_without_the_lift():
    """Three aligned tilted grasps over a flat block, two of which reach below the table
    clearance: with ``lift_order`` "group" the clusters and centres are those without the lift
    (the lifted grasps neither join nor move one), and the two lifted grasps leave the inliers
    for "lifted"; with "last" the lifted poses are clustered and the centre moves."""
    pts, g = three_aligned_over_a_book()
    off = refine(pts, g, HAND, HierarchyConfig(lift_max=0.0), table_z=0.0)
    on = refine(pts, g, HAND, HierarchyConfig(lift_max=0.008), table_z=0.0)
    assert list(off.labels) == [0, 0, 0] and list(off.free) == [True, False, False]
    np.testing.assert_array_equal(on.labels, off.labels)
    np.testing.assert_allclose(on.centers.poses, off.centers.poses)
    np.testing.assert_array_equal(on.free_centers, off.free_centers)
    assert list(on.apart) == [False, True, True] and on.free.all() and not on.lifted_centers.any()
    groups = on.groups()
    assert list(groups["cluster_inliers"]) == [0] and list(groups["lifted"]) == [1, 2]
    last = refine(pts, g, HAND, HierarchyConfig(lift_max=0.008, lift_order="last"), table_z=0.0)
    assert not np.allclose(last.centers.poses, off.centers.poses) and last.lifted_centers.all()


def test_lifted_grasps_are_scored_again_where_they_now_are():
    """With ``rescore`` the lifted hands get its scores (and only they: it sees them where the
    lift left them), so one it now rejects goes from "lifted" to "score_below"; the clusters
    stay those of the unlifted poses; without ``lift_rescore``, or a scorer that cannot score
    (None), the scores are the detector's."""
    pts = block(center=(0.5, 0.0, 0.013), size=(0.1, 0.064, 0.026))
    tilt = np.array([np.sin(np.radians(25)), 0.0, -np.cos(np.radians(25))])
    g = grasps([[0.5, 0.0, 0.02], [0.5, 0.02, 0.02], [0.5, -0.02, 0.02]], approaches=[tilt, DOWN, tilt],
               scores=[0.95, 0.6, 0.9], width=0.084)
    for i, height in enumerate((0.002, 0.012, 0.003)):
        g.poses[i, 2, 3] += height - lowest_height(g.poses[i:i + 1], HAND)[0]
    seen = []

    def rescore(lifted):
        seen.append(lifted)
        return np.array([0.2, 0.8])[:len(lifted)]                      # rejects the first lifted

    cfg = HierarchyConfig(lift_max=0.008, cluster_min_inliers=10)
    plain = refine(pts, g, HAND, cfg, table_z=0.0)
    ref = refine(pts, g, HAND, cfg, table_z=0.0, rescore=rescore)
    assert len(seen) == 1 and len(seen[0]) == 2                          # the two lifted only
    np.testing.assert_allclose(seen[0].poses, plain.grasps.poses[[0, 2]])
    np.testing.assert_allclose(ref.grasps.scores, [0.2, 0.6, 0.8])
    assert list(ref.grasps.info["rescored"]) == [True, False, True]
    groups = ref.groups()
    assert list(groups["score_above"]) == [1] and list(groups["lifted"]) == [2]
    assert list(groups["score_below"]) == [0]
    np.testing.assert_array_equal(ref.labels, plain.labels)
    assert list(plain.groups()["lifted"]) == [0, 2]
    off = refine(pts, g, HAND, dataclasses.replace(cfg, lift_rescore=False), table_z=0.0, rescore=rescore)
    np.testing.assert_allclose(off.grasps.scores, g.scores)
    assert len(seen) == 1
    cannot = refine(pts, g, HAND, cfg, table_z=0.0, rescore=lambda _: None)
    np.testing.assert_allclose(cannot.grasps.scores, g.scores)
    assert "rescored" not in cannot.grasps.info
    with pytest.raises(ValueError, match="rescore returned 1 scores for 2"):
        refine(pts, g, HAND, cfg, table_z=0.0, rescore=lambda _: np.zeros(1))
    # without the lift nothing is scored again
    refine(pts, g, HAND, HierarchyConfig(lift_max=0.0, cluster_min_inliers=10), table_z=0.0, rescore=rescore)
    assert len(seen) == 1


def test_new_scores_of_lifted_hands_leave_the_clusters_as_without_the_lift():
    """Three aligned tilted grasps over a flat block, two lifted and scored again below the
    clusters' minimum: with "group" the clusters and centres are those without the lift (made
    from the unlifted poses and the detector's scores); with "score" the new scores decide and
    the two leave the cluster, which then has too few members."""
    pts, g = three_aligned_over_a_book()
    low = lambda lifted: np.full(len(lifted), 0.1)                    # noqa: E731
    off = refine(pts, g, HAND, HierarchyConfig(lift_max=0.0), table_z=0.0)
    on = refine(pts, g, HAND, HierarchyConfig(lift_max=0.008), table_z=0.0, rescore=low)
    assert list(off.labels) == [0, 0, 0] and len(off.centers) == 1
    np.testing.assert_allclose(on.grasps.scores, [0.9, 0.1, 0.1])
    np.testing.assert_array_equal(on.labels, off.labels)
    np.testing.assert_allclose(on.centers.poses, off.centers.poses)
    np.testing.assert_allclose(on.centers.scores, off.centers.scores)
    assert list(on.groups()["score_below"]) == [1, 2] and not len(on.groups()["lifted"])
    by_score = refine(pts, g, HAND, HierarchyConfig(lift_max=0.008, lift_order="score"), table_z=0.0,
                      rescore=low)
    assert list(by_score.labels) == [-1, -1, -1] and len(by_score.centers) == 0


def four_aligned_and_a_lone_grasp(lone_score: float) -> Grasps:
    """Four top-down grasps over the block's top closing along y, within 3 mm of each other
    (score 0.6: a cluster), and one at the same place closing along x."""
    rng = np.random.default_rng(1)
    top = [[0.5, 0.0, 0.06 + 0.0225 - 0.01]] * 4
    pos = np.asarray(top) + rng.uniform(-0.003, 0.003, (4, 3)) * [1, 1, 0]
    lone = [[0.5, 0.0, 0.0825 - 0.01]]
    return grasps(list(pos) + lone, closings=[Y] * 4 + [[1.0, 0, 0]], scores=[0.6, 0.6, 0.6, 0.6, lone_score])


def test_hierarchy_prefers_cluster_centres_then_falls_through():
    pts = block()
    g = four_aligned_and_a_lone_grasp(lone_score=0.99)
    ref = refine(pts, g, HAND, HierarchyConfig(cluster_min_inliers=3), table_z=0.0)
    assert len(ref.centers) == 1 and ref.free_centers.all()
    plans, reason = select_hierarchical(ref, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert reason == "" and plans[0].group == "cluster_centers"
    # without clusters the best-scored free grasp's group answers
    ref2 = refine(pts, g, HAND, HierarchyConfig(cluster_min_inliers=10), table_z=0.0)
    plans, reason = select_hierarchical(ref2, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert reason == "" and plans[0].group == "score_above"
    # grasps the classifier rejects form no cluster: the confident lone grasp wins
    low = Grasps(g.poses, g.widths, [0.1, 0.1, 0.1, 0.1, 0.99])
    ref5 = refine(pts, low, HAND, HierarchyConfig(cluster_min_inliers=3), table_z=0.0)
    assert len(ref5.centers) == 0 and (ref5.labels == -1).all()
    plans, _ = select_hierarchical(ref5, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert plans[0].group == "score_above" and plans[0].index == 4
    # everything out of reach: "unreachable"; nothing free at all: "no_grasp"
    far = grasps([[1.6, 0.0, 0.3]])
    ref3 = refine(pts, far, HAND, table_z=0.0)
    assert select_hierarchical(ref3, hand=HAND, q_seed=Q_VIEW) == ([], "unreachable")
    inside = grasps([[0.5, 0.0, 0.03]], width=0.02)
    ref4 = refine(pts, inside, HAND, HierarchyConfig(center=False), table_z=0.0)
    assert select_hierarchical(ref4, hand=HAND, q_seed=Q_VIEW) == ([], "no_grasp")


def test_near_failed_matches_position_and_approach():
    X = [1.0, 0, 0]
    g = grasps([[0.5, 0.0, 0.05], [0.515, 0.0, 0.05], [0.5, 0.0, 0.05], [0.56, 0.0, 0.05], [0.5, 0.0, 0.05],
                [0.5, 0.0, 0.05]],
               approaches=[DOWN, DOWN, X, DOWN, DOWN, DOWN], closings=[Y, Y, Y, Y, X, -np.asarray(Y)])
    failed = g.poses[:1]
    # 15 mm away: the same grasp; approach or closing axis turned 90 deg, or 6 cm away: new;
    # the closing axis reversed: the same grasp
    np.testing.assert_array_equal(near_failed(g, failed, distance=0.02, angle_deg=30),
                                  [True, True, False, False, False, True])
    assert not near_failed(g, failed, distance=0.0).any()              # off
    assert not near_failed(g, np.zeros((0, 4, 4))).any()
    # 180 deg (the default): the same spot whatever the orientation; 6 cm away is still new
    np.testing.assert_array_equal(near_failed(g, failed, distance=0.04, angle_deg=180),
                                  [True, True, True, False, True, True])
    # an approach exactly opposite counts too, even where its dot product rounds below -1
    tilted = np.array([0.1888, -0.1984, 0.9618])
    closing = np.cross(tilted / np.linalg.norm(tilted), [1.0, 0.0, 0.0])
    closing /= np.linalg.norm(closing)
    one = grasps([[0.5, 0.0, 0.05]], approaches=[tilted], closings=[closing])
    back = grasps([[0.51, 0.0, 0.05]], approaches=[-tilted], closings=[closing])
    assert (back.approaches @ one.approaches.T)[0, 0] < -1.0       # the round-off this guards
    assert near_failed(back, one.poses, distance=0.04, angle_deg=180).all()
    assert not near_failed(back, one.poses, distance=0.04, angle_deg=179).any()


def test_a_grasp_that_failed_is_tried_after_the_others():
    pts = block()
    g = four_aligned_and_a_lone_grasp(lone_score=0.3)
    cfg = HierarchyConfig(cluster_min_inliers=3, retry_distance=0.02, retry_angle_deg=30.0)
    first = refine(pts, g, HAND, cfg, table_z=0.0)
    plans, _ = select_hierarchical(first, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert plans[0].group == "cluster_centers"
    failed = first.centers.poses[:1]                   # that grasp missed: the next look avoids it
    again = refine(pts, g, HAND, cfg, table_z=0.0, failed_F=failed)
    assert again.tried_centers.all() and again.tried[:4].all() and not again.tried[4]
    plans, _ = select_hierarchical(again, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert plans[0].group == "score_below" and plans[0].index == 4      # the other axis, though scored lower
    # when only grasps near the failure are left, they are tried again, last
    only = refine(pts, g.subset(np.arange(4)), HAND, cfg, table_z=0.0, failed_F=failed)
    plans, reason = select_hierarchical(only, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert reason == "" and plans[0].group == "retry"
    # off: the hierarchy as before
    off = refine(pts, g, HAND, HierarchyConfig(cluster_min_inliers=3, retry_distance=0.0), table_z=0.0,
                 failed_F=failed)
    assert select_hierarchical(off, hand=HAND, q_seed=Q_VIEW, table_z=0.0)[0][0].group == "cluster_centers"


def test_by_default_the_robot_moves_on_from_a_failed_spot():
    """The default (4 cm, any orientation): after a failure every grasp near that spot waits,
    however it is turned, while a grasp elsewhere goes first."""
    assert HierarchyConfig().retry_distance == 0.04 and HierarchyConfig().retry_angle_deg == 180.0
    pts = block()
    g = four_aligned_and_a_lone_grasp(lone_score=0.3)
    cfg = HierarchyConfig(cluster_min_inliers=3)
    failed = refine(pts, g, HAND, cfg, table_z=0.0).centers.poses[:1]
    again = refine(pts, g, HAND, cfg, table_z=0.0, failed_F=failed)
    near = np.linalg.norm(again.grasps.positions - failed[0, :3, 3], axis=1) <= 0.04
    assert near.any()
    np.testing.assert_array_equal(again.tried, near)      # the lone grasp's other axis too, if near
    far = np.eye(4)
    far[:3, 3] = failed[0, :3, 3] + [0.2, 0.0, 0.0]
    untouched = refine(pts, g, HAND, cfg, table_z=0.0, failed_F=far[None])
    assert not untouched.tried.any() and not untouched.tried_centers.any()


# A camera 0.55 m above the block looking straight down (x_C = x_W, y_C = -y_W), whose image
# ends at y_W = -1 cm on the table: the block (y from -2 to +2 cm) is cut by the border.
X_WC_DOWN = np.array([[1.0, 0, 0, 0.5], [0, -1, 0, 0.0], [0, 0, -1, 0.55], [0, 0, 0, 1]])


def cut_view(points_W):
    """The points the camera X_WC_DOWN sees: those whose y_C / z_C is at most 0.01 / 0.55."""
    y_C, z_C = -points_W[:, 1], 0.55 - points_W[:, 2]
    return points_W[y_C / z_C <= 0.01 / 0.55 + 1e-12]


def table(step=0.005):
    x, y = np.meshgrid(np.arange(0.3, 0.7, step), np.arange(-0.1, 0.1, step), indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


def test_in_view_asks_for_the_whole_opened_closing_region_inside_the_image():
    g = grasps([[0.5, 0.03, 0.05], [0.5, 0.0, 0.05], [0.5, 0.03, 0.05]], closings=[Y, Y, [1.0, 0, 0]],
               width=0.02)
    bounds = np.array([-0.5, 0.5, -0.5, 0.01 / 0.55])     # the image of X_WC_DOWN, cut at y_W = -1 cm
    # pads 2 cm from the centre: from y = +1 cm on in view; from y = -2 cm, out; turned so that
    # the closing region is 22 mm across y: in view
    np.testing.assert_array_equal(in_view(g, HAND, X_WC_DOWN, bounds, margin=0.01), [True, False, True])
    # opened wider, the first leaves the view too
    wide = Grasps(g.poses, np.full(3, 0.06), g.scores)
    np.testing.assert_array_equal(in_view(wide, HAND, X_WC_DOWN, bounds, margin=0.01), [False, False, True])
    # a camera that saw nothing sees no grasp
    assert not in_view(g, HAND, X_WC_DOWN, np.full(4, np.nan)).any()
    assert in_view(g.subset(np.zeros(0, int)), HAND, X_WC_DOWN, bounds).shape == (0,)


def test_grasps_reaching_out_of_the_view_are_tried_after_those_inside_it():
    pts = cut_view(np.concatenate([block(), table()]))
    g = four_aligned_and_a_lone_grasp(lone_score=0.3)     # the lone one closes along x_W
    g.poses[4, 1, 3] = 0.008                              # ... on the block's visible half
    cfg = HierarchyConfig(cluster_min_inliers=3)
    ref = refine(pts, g, HAND, cfg, table_z=0.0, X_FC=X_WC_DOWN)
    # centred on the visible 27 mm of the 40 mm block, the four grasps open to 47 mm: their pads
    # close from y = -1.7 cm, beyond the border (-0.9 cm at the block's top), where the block
    # goes on to -2 cm: out of the view
    assert not ref.seen[:4].any() and ref.seen[4] and not ref.seen_centers.any()
    assert ref.free.all()                                 # the cloud alone does not see the danger
    plans, _ = select_hierarchical(ref, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert plans[0].group == "score_below" and plans[0].index == 4 and plans[0].seen
    # kept in their groups (for a closer look), the centre comes first, marked as unseen
    plans, _ = select_hierarchical(ref, hand=HAND, q_seed=Q_VIEW, table_z=0.0, demote_unseen=False)
    assert plans[0].group == "cluster_centers" and not plans[0].seen
    # demoted, not dropped: alone, they are tried last
    only = refine(pts, g.subset(np.arange(4)), HAND, cfg, table_z=0.0, X_FC=X_WC_DOWN)
    plans, reason = select_hierarchical(only, hand=HAND, q_seed=Q_VIEW, table_z=0.0)
    assert reason == "" and plans[0].group == "out_of_view"
    # without the camera's pose, or with view_check off: the paper's order
    for r in (refine(pts, g, HAND, cfg, table_z=0.0),
              refine(pts, g, HAND, HierarchyConfig(cluster_min_inliers=3, view_check=False), table_z=0.0,
                     X_FC=X_WC_DOWN)):
        assert r.seen.all() and select_hierarchical(r, hand=HAND, q_seed=Q_VIEW, table_z=0.0)[0][0].group \
            == "cluster_centers"


def test_the_camera_image_bounds_judge_a_cropped_cloud_by_the_image_not_the_crop():
    # the same scene, the cloud cropped to a workspace (y_W >= -5 mm) inside a wide image: by the
    # cloud's extent the crop edge is the view's border and the four grasps reach beyond it; by
    # the camera's image (given with the detection), they lie well inside it
    pts = np.concatenate([block(), table()])
    pts = pts[pts[:, 1] >= -0.005]
    g = four_aligned_and_a_lone_grasp(lone_score=0.3)
    g.poses[4, 1, 3] = 0.008
    cfg = HierarchyConfig(cluster_min_inliers=3)
    by_cloud = refine(pts, g, HAND, cfg, table_z=0.0, X_FC=X_WC_DOWN)
    assert not by_cloud.seen[:4].any()
    image = np.array([-0.5, 0.5, -0.4, 0.4])
    by_image = refine(pts, g, HAND, cfg, table_z=0.0, X_FC=X_WC_DOWN, view_bounds_C=image)
    assert by_image.seen.all() and by_image.seen_centers.all()
    # an image cut where the cloud is cut says the same as the cloud
    cut = refine(pts, g, HAND, cfg, table_z=0.0, X_FC=X_WC_DOWN,
                 view_bounds_C=view_bounds(transform_points(np.linalg.inv(X_WC_DOWN), pts)))
    np.testing.assert_array_equal(cut.seen, by_cloud.seen)


def test_the_selector_asks_the_detector_for_scores_in_its_camera_frame(caplog):
    """``select``'s rescorer hands the detector the cloud and the grasps in C, with the camera
    pose and the table height, and returns its scores as they are (None included)."""
    from stack.detection.interface import Detection, GraspDetector
    from stack.selection.selector import _rescorer

    X_WC = make_pose(DOWN, Y, [0.4, 0.1, 0.6])
    pts_W = block()
    asked = []

    class Depth(GraspDetector):
        def detect(self, observation, rng=None):
            raise AssertionError("not called")

        def score(self, observation, grasps):
            asked.append((observation, grasps))
            return grasps.positions[:, 2]                    # how far in front of the camera

    g_W = grasps([[0.5, 0.0, 0.1], [0.5, 0.0, 0.2]])
    det = Detection(g_W, pts_W, X_WC, [], 0.0)
    scores = _rescorer(Depth(), det, 0.02)(g_W)
    np.testing.assert_allclose(scores, [0.5, 0.4], atol=1e-12)
    obs, g_C = asked[0]
    assert g_C.frame == "C" and obs.table_z == 0.02
    np.testing.assert_allclose(obs.X_WC, X_WC)
    np.testing.assert_allclose(transform_points(X_WC, obs.points_C), pts_W, atol=1e-12)

    class NoScore(Depth):
        def score(self, observation, grasps):
            return None
    assert _rescorer(NoScore(), det, 0.0)(g_W) is None

    class Broken(Depth):
        def score(self, observation, grasps):
            raise RuntimeError("out of memory")
    with caplog.at_level(logging.WARNING, logger="stack.selection.selector"):
        assert _rescorer(Broken(), det, 0.0)(g_W) is None           # the selection goes on
    assert "could not score 2 lifted hands again (RuntimeError: out of memory)" in caplog.text
    # nothing to score again: no rescorer at all
    assert _rescorer(None, det, 0.0) is None
    assert _rescorer(Depth(), det, 0.0, HierarchyConfig(lift_max=0.0)) is None
    assert _rescorer(Depth(), det, 0.0, HierarchyConfig(lift_rescore=False)) is None
    assert _rescorer(Depth(), det, 0.0, HierarchyConfig()) is not None
