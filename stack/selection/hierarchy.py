"""The paper's grasp selection for the robot: refine, cluster, check, then choose by groups.

The paper (Section "Robot experiments", docs/DESIGN.md, "Selection"), step by step:

1. **Centre** (:func:`center_on_points`): "translate each detected grasp pose in the hand
   closing direction such that the visible points are centered in the grasp". The pose moves
   along y_G by the midpoint of its closing-region points' extent; the width becomes that
   extent plus a margin a side.
2. **Push forward** (:func:`push_forward`): "for grasp poses where the hand is further than a
   threshold distance (half the finger length) from the closest point in the hand closing
   region, we translate the hand forward along its approach direction as far as possible
   without generating collisions". The distance is that of the nearest closing-region point
   from the palm (``z_G + finger_depth / 2``); the push is :func:`stack.geometry.push.push_offsets`
   from the current pose (forward only), stopping less than one step short of contact, and
   never taking the hand below the table plane (the table may be missing from the cloud).
   A pushed grasp is then centred again and its width taken where it now is (ours: deeper,
   the closing region may hold a wider part of the object, as on a cone pushed onto from its
   tip, and a hand opened to the width from before the push landed a finger on it).
   Ours, not the paper's (``lift_max`` 8 mm; 0: off; three orders without the new score failed
   their rules on validation rounds, the fourth form passed): **a grasp whose open hand reaches
   below the table clearance is backed off along its approach until it clears it**
   (:func:`lift_off_table`; at most ``lift_max``, while its closing region still holds points;
   then centred again), where step 4 would reject it. Its score was given deeper, so
   ``lift_order`` says where it goes: "group" (a group of its own, "lifted", after
   "score_above"; the clusters are made from the unlifted poses, so the groups before it are as
   without the lift, and those scored at most 0.5 go to the end of "score_below"), "last"
   (after the unmoved grasps of its group, a cluster centre with a lifted member too) or
   "score" (ranked with the rest); with ``lift_rescore`` (and a detector that can score given
   hands, GC) each lifted hand is scored again where it now is. On a flat object (a book or a prism
   lying down, 26-30 mm tall) every confident grasp QD placed came down to 0-5 mm above the
   table, the check rejected them all, and the selection fell to grasps GC scores near 0; but
   on low round objects (a banana, a torus) a lifted hand closes above the widest part and
   misses.
3. **Cluster** (:func:`cluster_grasps`): "find sets of geometrically aligned grasps ... and
   generate one additional grasp per cluster that corresponds to the geometric center of the
   cluster". Greedy, best score first: a grasp seeds a cluster of the unassigned grasps within
   ``cluster_distance`` of it whose approach and closing axes (the latter up to sign) are
   within ``cluster_angle_deg``; a cluster needs ``cluster_min_inliers`` members, all scoring
   above ``cluster_min_score`` (ours: clusters of grasps GC rejects, scores near 0, outranked
   confident grasps in a first clutter run and were missed). Its centre
   grasp has the members' mean position, their mean approach, their mean closing axis made
   orthogonal to it, the widest member's width and the mean score.
4. **Check** (:func:`collision_free`): every grasp and centre against the cloud (the whole hand:
   fingers opened to the grasp's width plus a margin, the palm and the body, the 2F-85's chassis
   and wrist camera) and the table plane (the whole hand's lowest corner at least
   ``table_clearance`` above it).
5. **Choose** (:func:`select_hierarchical`): groups in order "cluster centers, cluster
   inliers, grasps with a score above 0.5, and grasps with a score below 0.5" (with the lift
   and ``lift_order`` "group", the group "lifted" before the last); in each, IK for
   every grasp and the ranking heuristics of :func:`stack.selection.ranking.select_grasp` (height,
   verticality, width); the next group only when none of a group is reachable.

Ours, not the paper's, on by default (``view_check``): **grasps that reach out of the camera's
view are tried after every grasp inside it** (:func:`in_view`). The cloud says nothing of the
space beyond the image's borders, so there the check of step 4 is blind: an object cut by the
border looks narrower than it is, and its hidden part lies where a finger goes. A grasp whose
closing region, opened to its width plus the margin a side, leaves the view (seen from the
camera pose ``X_FC``; :func:`stack.geometry.cloud.view_bounds`) leaves its group for the group
"out_of_view", after "score_below" (the grasps only; a centre out of view is dropped, its
inliers stay where they are). In five validation runs of dense clutter before it, QD's grasps
in view held 92-97 % of the time and those reaching out of it 41-58 % (docs/RESULTS.md, "Grasps
beyond the camera's view"). The loop's default goes further: with the planner's closer look
(``planner.look_closer``, :mod:`stack.pick.cycle`) a look from the viewpoint keeps them in their
groups (``demote_unseen`` False in :func:`select_hierarchical`), and when the best one is out of
view the cycle looks again from above it, where this demotion applies.

Ours, not the paper's, and on by default (``retry_distance`` 4 cm, ``retry_angle_deg`` 180:
any orientation): **the robot moves on from a spot where a grasp failed** (:func:`near_failed`).
A grasp (or cluster centre) within ``retry_distance`` of a grasp that failed earlier in the
round, with its approach and closing axis within ``retry_angle_deg`` of that one's (180: any),
leaves its group for a last group, "retry" (the grasps only; a centre is dropped, its inliers
stay): the other objects go first, and the failed spot is tried again when nothing fresh is
left. After a miss the object has mostly not moved (a median of 5 mm over the 14 misses of
two validation runs, clutter seeds 100-109). Over the older loop runs on validation seeds
(``tools/retry_distance_study.py --validation-only``), the attempt after a failure held 53 % of
the time within 4 cm of the failed grasp on the same object (4 of 17 within 1 cm) and 88 % on
another object, and 40 of the 47 rounds that ended on failures in a row ended on one object.
The 2 cm / 30 deg form changed nothing measurable; the 4 cm form passed its rule on fresh
validation seeds (docs/loop_moveon/prereg.md: clutter seeds 170-189 93.9 % / 95.5 % against
93.8 % / 93.0 %, its one round of changed outcome cleared instead of ending on three misses on
an ellipsoid; the pile and the isolated seeds' totals unchanged).

Everything works in one frame F (the world, for the selector) with the cloud in F.
Units: metres, radians.
"""
# (no "from __future__ import annotations": the scenario loads HierarchyConfig with
# yaml_load_typed, which reads the field types at run time)
import dataclasses
from collections.abc import Callable

import numpy as np

from stack.detection.descriptors import centring, closing_extents
from stack.geometry.cloud import transform_points, view_bounds
from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import (
    PointGrid,
    as_grid,
    finger_inner_half_width,
    hand_collides,
    lowest_height,
)
from stack.geometry.push import VALID, push_offsets
from stack.selection.ranking import RankingWeights, select_grasp

GROUPS = ("cluster_centers", "cluster_inliers", "score_above", "lifted", "score_below", "out_of_view",
          "retry")
LIFT_ORDERS = ("group", "last", "score")


@dataclasses.dataclass
class HierarchyConfig:
    """Parameters of each stage (the scenario's ``selection`` block). Metres and degrees."""

    # 1. Centre each grasp along its closing axis on the visible points in its closing region.
    center: bool = True
    # 2. Push forward when the nearest closing-region point is farther than this from the palm
    # (null: half the finger depth, the paper's), in steps of push_step, at most push_max
    # (null: the finger depth).
    push_threshold: float | None = None
    push_step: float = 0.002
    push_max: float | None = None
    # 3. Cluster: grasps within cluster_distance whose approach and closing axes are within
    # cluster_angle_deg; a cluster needs cluster_min_inliers members, and only grasps scoring
    # above cluster_min_score are clustered (so a cluster of grasps the classifier rejects
    # never outranks a confident grasp).
    cluster_distance: float = 0.02
    cluster_angle_deg: float = 20.0
    cluster_min_inliers: int = 3
    cluster_min_score: float = 0.5
    # 5. Groups: "score_above" / "score_below" split at this score; within a group the
    # reachable grasps are ranked by these weights (score, height, verticality, width; also
    # used without the hierarchy).
    score_threshold: float = 0.5
    ranking: RankingWeights = dataclasses.field(default_factory=RankingWeights)
    # 1 and 4. The hand opens to the visible extent plus width_margin a side (and is checked
    # against the cloud with width_margin more); its lowest corner must stay table_clearance
    # above the table plane. 10 mm, chosen on validation rounds over 5 mm: a single view hides
    # an object's far side, and with 5 mm a pad grazed it on the approach (docs/RESULTS.md,
    # "One machine for every validation run, and the fingers' margin").
    width_margin: float = 0.01
    table_clearance: float = 0.005
    # 2b. A grasp whose open hand reaches below table_clearance is backed off along its approach
    # until it does not, at most lift_max (0: off) and only while its closing region still holds
    # points, instead of being rejected by the check of step 4. Measured on validation rounds
    # (docs/RESULTS.md, "Backing hands off the table"): half the finger depth (22.5 mm) cost
    # clutter 8 points, hands backed off that far closed on air; 8 mm raised clutter and pile and
    # lost two isolated configurations ("score" and "last"), and in a group of its own ("group")
    # lost 3.7 points of clutter. 8 mm in a group of its own and scored again by GC where it now
    # is (lift_rescore) passed its rule (pooled validation 95.9 % / 99.5 % against 96.4 / 99.5,
    # the isolated seeds' 148 configurations as the default's): the default since 2026-12-24.
    lift_max: float = 0.008
    # ... and where a lifted grasp goes (its score was given where it was, deeper; LIFT_ORDERS):
    # "group" (a group of its own, "lifted", after "score_above", scored at most the threshold:
    # the end of "score_below"; the clusters are made from the unlifted poses, so the groups
    # before it are those without the lift), "last" (after the grasps of its own group that
    # needed no lift, a cluster centre with a lifted member too; the clusters are made from the
    # lifted poses), "score" (ranked with the rest).
    lift_order: str = "group"
    # ... and scored again where it now is, by the detector's own scorer (GC, for QD and GPD;
    # ``refine``'s ``rescore``, which the loop's selector passes), since its score was given
    # deeper: a lifted hand on a low round object closes above the widest part. False, or a
    # detector that cannot score given hands (the oracle, QD:ROT, GPG without GC, Contact-GraspNet): the
    # score it was given.
    lift_rescore: bool = True
    # 6. Grasps within retry_distance of a grasp that failed in this round, approach and closing
    # axis within retry_angle_deg of its own (180: any orientation), are tried last (group
    # "retry"); retry_distance 0: off. 4 cm at any angle (the robot moves on from the failed
    # spot) passed its rule on validation rounds (docs/RESULTS.md, "Moving on from a failed
    # spot"); 2 cm within 30 deg had changed nothing measurable.
    retry_distance: float = 0.04
    retry_angle_deg: float = 180.0
    # 7. Grasps whose closing region (opened to the width plus width_margin a side) leaves the
    # camera's view are tried after all the others but "retry" (group "out_of_view"; needs the
    # camera pose, which the loop's selector passes). False: the paper's order.
    view_check: bool = True


def center_on_points(points_F, grasps: Grasps, hand: HandGeometry, *, margin: float = 0.005,
                     grid: PointGrid | None = None) -> Grasps:
    """Grasps moved along their closing axes onto the middle of their closing-region points,
    widths = the points' extent + ``margin`` a side (at most the aperture); grasps with an
    empty closing region are returned unchanged."""
    grid = as_grid(points_F) if grid is None else grid
    shift, span, has = centring(grid, grasps.poses, hand, margin)
    poses = grasps.poses.copy()
    poses[:, :3, 3] += shift[:, None] * poses[:, :3, 1]
    widths = np.where(has, span, grasps.widths)
    return Grasps(poses, widths, grasps.scores.copy(), grasps.frame, dict(grasps.info))


def push_forward(points_F, grasps: Grasps, hand: HandGeometry, *, threshold: float | None = None,
                 step: float = 0.002, max_forward: float | None = None,
                 grid: PointGrid | None = None, table_z: float | None = None, up_F=(0.0, 0.0, 1.0),
                 table_clearance: float = 0.005) -> tuple[Grasps, np.ndarray]:
    """Grasps whose nearest closing-region point is farther than ``threshold`` from the palm,
    pushed forward along the approach to the last collision-free offset (fully open fingers;
    with ``table_z``, also no lower than ``table_clearance`` above the table plane
    ``up_F . p = table_z``); returns the grasps and the (N,) offsets applied (metres, 0 where
    not pushed)."""
    grid = as_grid(points_F) if grid is None else grid
    threshold = 0.5 * hand.finger_depth if threshold is None else float(threshold)
    max_forward = hand.finger_depth if max_forward is None else float(max_forward)
    count, _, _, z_lo = closing_extents(grid, grasps.poses, hand)
    far = (count > 0) & (z_lo + 0.5 * hand.finger_depth > threshold)
    offsets = np.zeros(len(grasps))
    if far.any():
        idx = np.flatnonzero(far)
        off, status = push_offsets(None, grasps.poses[idx, :3, 3], grasps.poses[idx, :3, :3], hand,
                                   step=step, max_back=0.0, max_forward=max_forward, grid=grid,
                                   paired=True)
        offsets[idx] = np.where(status == VALID, np.maximum(off, 0.0), 0.0)
        if table_z is not None:
            room, descent = _table_room(grasps.poses[idx], hand, table_z, up_F, table_clearance)
            limit = np.where(descent > 1e-9, np.floor(np.maximum(room, 0.0) / np.maximum(descent, 1e-9)
                                                     / step + 1e-9) * step, np.inf)
            offsets[idx] = np.minimum(offsets[idx], limit)
    poses = grasps.poses.copy()
    poses[:, :3, 3] += offsets[:, None] * poses[:, :3, 2]
    return Grasps(poses, grasps.widths.copy(), grasps.scores.copy(), grasps.frame, dict(grasps.info)), offsets


def _table_room(poses, hand: HandGeometry, table_z: float, up_F, table_clearance: float):
    """(room, descent): each open hand's height to spare above ``table_clearance`` over the
    table plane (negative: that much too low) and how much it drops per metre moved forward
    along its approach (rises per metre backed off)."""
    up = np.asarray(up_F, float)
    return lowest_height(poses, hand, up) - (table_z + table_clearance), -(poses[:, :3, 2] @ up)


def lift_off_table(points_F, grasps: Grasps, hand: HandGeometry, *, table_z: float, up_F=(0.0, 0.0, 1.0),
                   table_clearance: float = 0.005, step: float = 0.002,
                   max_back: float | None = None, grid: PointGrid | None = None) -> tuple[Grasps, np.ndarray]:
    """Grasps whose open hand reaches lower than ``table_clearance`` above the table plane
    ``up_F . p = table_z``, backed off along the approach (in steps of ``step``, at most
    ``max_back``; None: half the finger depth) until it does not, where the backed-off closing
    region still holds cloud points; returns the grasps and the (N,) distances backed off
    (metres, 0 where not moved: not too low, an approach that does not descend, or too far to go)."""
    grid = as_grid(points_F) if grid is None else grid
    max_back = 0.5 * hand.finger_depth if max_back is None else float(max_back)
    P = grasps.poses
    room, descent = _table_room(P, hand, table_z, up_F, table_clearance)
    back = np.zeros(len(grasps))
    want = (room < 0) & (descent > 1e-3)
    back[want] = np.ceil(-room[want] / descent[want] / step - 1e-9) * step
    want &= back <= max_back + 1e-12
    back[~want] = 0.0
    poses = P.copy()
    poses[:, :3, 3] -= back[:, None] * poses[:, :3, 2]
    if want.any():
        count = closing_extents(grid, poses[want], hand)[0]
        keep = np.flatnonzero(want)[count == 0]          # backed off its object: leave it where it was
        poses[keep], back[keep] = P[keep], 0.0
    return Grasps(poses, grasps.widths.copy(), grasps.scores.copy(), grasps.frame, dict(grasps.info)), back


def cluster_grasps(grasps: Grasps, *, distance: float = 0.02, angle_deg: float = 20.0,
                   min_inliers: int = 3) -> tuple[np.ndarray, Grasps]:
    """Geometrically aligned grasps (see the module docstring).

    Returns:
      ``(labels, centers)``: (N,) cluster index of each grasp (-1: none) and one centre grasp
      per cluster (``info["cluster"]`` its index, ``info["inliers"]`` its size).
    """
    n = len(grasps)
    labels = np.full(n, -1, np.int64)
    if n == 0:
        return labels, _with_info(Grasps.empty(grasps.frame), cluster=np.zeros(0, np.int64),
                                  inliers=np.zeros(0, np.int64))
    p, a, c = grasps.positions, grasps.approaches, grasps.closing_axes
    cos = np.cos(np.deg2rad(angle_deg))
    near = np.linalg.norm(p[:, None] - p[None], axis=2) <= distance
    aligned = near & _aligned(a, c, a, c, cos)
    centers = []
    for i in np.argsort(-grasps.scores, kind="stable"):
        if labels[i] >= 0:
            continue
        members = np.flatnonzero(aligned[i] & (labels < 0))
        if len(members) < max(int(min_inliers), 1):
            continue
        k = len(centers)
        labels[members] = k
        approach = a[members].mean(axis=0)
        approach /= np.linalg.norm(approach)
        closing = (c[members] * np.sign(c[members] @ c[i])[:, None]).mean(axis=0)
        closing -= (closing @ approach) * approach
        closing /= np.linalg.norm(closing)
        X = np.eye(4)
        X[:3, 0] = np.cross(closing, approach)
        X[:3, 1] = closing
        X[:3, 2] = approach
        X[:3, 3] = p[members].mean(axis=0)
        centers.append((X, grasps.widths[members].max(), grasps.scores[members].mean(), k, len(members)))
    if not centers:
        return labels, _with_info(Grasps.empty(grasps.frame), cluster=np.zeros(0, np.int64),
                                  inliers=np.zeros(0, np.int64))
    X, w, s, k, m = zip(*centers)
    return labels, Grasps(np.array(X), np.array(w), np.array(s), grasps.frame,
                          {"cluster": np.array(k, np.int64), "inliers": np.array(m, np.int64)})


def _aligned(a1, c1, a2, c2, cos: float) -> np.ndarray:
    """(N, M) True where approach a1[i] is within acos(cos) of a2[j] and closing axis c1[i]
    within it of c2[j] up to sign (a parallel-jaw grasp equals its turn by pi)."""
    return (a1 @ a2.T >= cos) & (np.abs(c1 @ c2.T) >= cos)


def _center_again(grid, g: Grasps, idx: np.ndarray, hand: HandGeometry, margin: float) -> Grasps:
    """``g`` with grasps ``idx`` centred again where the push left them: deeper, the closing
    region may hold a wider part of the object (a cone pushed onto from its tip), and a hand
    opened to the width measured before the push lands a finger on it."""
    again = center_on_points(grid, g.subset(idx), hand, margin=margin)
    poses, widths = g.poses.copy(), g.widths.copy()
    poses[idx], widths[idx] = again.poses, again.widths
    return Grasps(poses, widths, g.scores.copy(), g.frame, dict(g.info))


def _scored_again(g: Grasps, idx: np.ndarray, rescore) -> Grasps:
    """``g`` with grasps ``idx`` scored again by ``rescore`` (``info["rescored"]`` marks them);
    ``g`` as it is when ``rescore`` cannot score them (returns None)."""
    scores = rescore(g.subset(idx))
    if scores is None:
        return g
    scores = np.asarray(scores, float).reshape(-1)
    if len(scores) != len(idx):
        raise ValueError(f"rescore returned {len(scores)} scores for {len(idx)} grasps")
    out = Grasps(g.poses.copy(), g.widths.copy(), g.scores.copy(), g.frame, dict(g.info))
    out.scores[idx] = scores
    rescored = np.zeros(len(g), bool)
    rescored[idx] = True
    out.info["rescored"] = rescored
    return out


def _with_info(g: Grasps, **info) -> Grasps:
    g.info.update(info)
    return g


def in_view(grasps: Grasps, hand: HandGeometry, X_FC: np.ndarray, bounds: np.ndarray, *,
            margin: float = 0.01) -> np.ndarray:
    """(N,) True where each grasp's closing region, opened to its width + ``margin`` a side
    (at most the aperture), lies in the view of the camera at ``X_FC`` (4x4, in F): all 8 of its
    corners in front of the camera with x/z and y/z inside ``bounds``
    (:func:`stack.geometry.cloud.view_bounds`). A box seen through a pinhole projects inside its
    corners' hull, so the corners decide. NaN bounds (a camera that saw nothing): all False."""
    n = len(grasps)
    if n == 0:
        return np.zeros(0, bool)
    a = finger_inner_half_width(hand, grasps.widths, margin)
    hh, fd = 0.5 * hand.hand_height, 0.5 * hand.finger_depth
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    corners_G = s[None] * np.stack([np.full(n, hh), a, np.full(n, fd)], axis=1)[:, None, :]   # (N, 8, 3)
    X_CF = np.linalg.inv(np.asarray(X_FC, float))
    P = np.einsum("ij,njk->nik", X_CF, grasps.poses)                                            # X_CG
    q = np.einsum("nij,nkj->nki", P[:, :3, :3], corners_G) + P[:, None, :3, 3]
    z = q[..., 2]
    front = z > 1e-9
    t = q[..., :2] / np.where(front, z, 1.0)[..., None]
    b = np.asarray(bounds, float)
    with np.errstate(invalid="ignore"):
        inside = (front & (t[..., 0] >= b[0]) & (t[..., 0] <= b[1]) & (t[..., 1] >= b[2])
                  & (t[..., 1] <= b[3]))
    return inside.all(axis=1)


def collision_free(points_F, grasps: Grasps, hand: HandGeometry, *, table_z: float | None = None,
                   up_F=(0.0, 0.0, 1.0), margin: float = 0.005, table_clearance: float = 0.005,
                   grid: PointGrid | None = None) -> np.ndarray:
    """(N,) True where the hand, opened to each grasp's width + ``margin`` a side, misses the
    cloud, and (with ``table_z``) all its corners lie ``table_clearance`` above the plane
    ``up_F . p = table_z``."""
    grid = as_grid(points_F) if grid is None else grid
    ok = ~hand_collides(grid, grasps.poses, hand, widths=grasps.widths, margin=margin)
    if table_z is not None and len(grasps):
        ok &= lowest_height(grasps.poses, hand, up_F) >= table_z + table_clearance
    return ok


def near_failed(grasps: Grasps, failed_F, *, distance: float = 0.04, angle_deg: float = 180.0) -> np.ndarray:
    """(N,) True where a grasp lies within ``distance`` of one of the poses ``failed_F``
    ((K, 4, 4), the same frame) with its approach, and its closing axis up to sign, within
    ``angle_deg`` of that pose's (the same grasp, as the clustering's alignment); ``angle_deg``
    180 (or more): whatever its orientation (the same spot)."""
    failed = np.asarray(failed_F, float).reshape(-1, 4, 4)
    if len(grasps) == 0 or len(failed) == 0 or distance <= 0:
        return np.zeros(len(grasps), bool)
    close = np.linalg.norm(grasps.positions[:, None] - failed[None, :, :3, 3], axis=2) <= distance
    if angle_deg >= 180.0:
        return close.any(axis=1)
    aligned = _aligned(grasps.approaches, grasps.closing_axes, failed[:, :3, 2], failed[:, :3, 1],
                       np.cos(np.deg2rad(angle_deg)))
    return (close & aligned).any(axis=1)


@dataclasses.dataclass
class Refined:
    """What the hierarchy made of a detection (all in the detection's frame).

    Attributes:
      grasps: the refined detections (centred, pushed, lifted), in the detector's order; a
        lifted one scored again (``lift_rescore``) has the new score (``info["rescored"]``).
      labels: (N,) cluster of each (-1: none).
      centers: the cluster centres.
      free: (N,) and free_centers: (C,) collision-free flags.
      pushed: (N,) forward offsets applied, metres.
      tried: (N,) and tried_centers: (C,): near a grasp that failed (:func:`near_failed`).
      seen: (N,) and seen_centers: (C,): inside the camera's view (:func:`in_view`; all True
        without a camera pose or with ``view_check`` off).
      lifted: (N,) and lifted_centers: (C,): backed off the table (:func:`lift_off_table`; a
        centre: one of its members), so tried after the rest of their group (all False without
        ``lift_max``, with ``lift_order`` "score", and for the centres but with "last").
      apart: (N,) backed off the table and out of their groups (``lift_order`` "group"): in the
        group "lifted" when scored above the threshold, else at the end of "score_below".
    """

    grasps: Grasps
    labels: np.ndarray
    centers: Grasps
    free: np.ndarray
    free_centers: np.ndarray
    pushed: np.ndarray
    tried: np.ndarray = None
    tried_centers: np.ndarray = None
    seen: np.ndarray = None
    seen_centers: np.ndarray = None
    lifted: np.ndarray = None
    lifted_centers: np.ndarray = None
    apart: np.ndarray = None

    def __post_init__(self):
        if self.tried is None:
            self.tried = np.zeros(len(self.grasps), bool)
        if self.tried_centers is None:
            self.tried_centers = np.zeros(len(self.centers), bool)
        if self.seen is None:
            self.seen = np.ones(len(self.grasps), bool)
        if self.seen_centers is None:
            self.seen_centers = np.ones(len(self.centers), bool)
        if self.lifted is None:
            self.lifted = np.zeros(len(self.grasps), bool)
        if self.lifted_centers is None:
            self.lifted_centers = np.zeros(len(self.centers), bool)
        if self.apart is None:
            self.apart = np.zeros(len(self.grasps), bool)

    def groups(self, score_threshold: float = 0.5, demote_unseen: bool = True) -> dict[str, np.ndarray]:
        """Indices per group (into ``centers`` for the first, ``grasps`` for the others),
        collision-free only; ``demote_unseen`` False: the grasps out of view stay in their groups
        ("out_of_view" is empty)."""
        g = self.grasps
        seen = self.seen if demote_unseen else np.ones(len(g), bool)
        seen_centers = self.seen_centers if demote_unseen else np.ones(len(self.centers), bool)
        fresh = self.free & ~self.tried & seen
        stay = ~self.apart
        confident = g.scores > score_threshold
        inl = (self.labels >= 0) & fresh & stay
        above = (self.labels < 0) & fresh & stay & confident
        lifted = self.apart & fresh & confident
        below = (((self.labels < 0) & stay) | self.apart) & fresh & ~confident
        centers = self.free_centers & ~self.tried_centers & seen_centers
        return {"cluster_centers": np.flatnonzero(centers),
                "cluster_inliers": np.flatnonzero(inl), "score_above": np.flatnonzero(above),
                "lifted": np.flatnonzero(lifted), "score_below": np.flatnonzero(below),
                "out_of_view": np.flatnonzero(self.free & ~self.tried & ~seen),
                "retry": np.flatnonzero(self.free & self.tried)}


def refine(points_F, grasps: Grasps, hand: HandGeometry, config: HierarchyConfig | None = None,
           *, table_z: float | None = None, up_F=(0.0, 0.0, 1.0), failed_F=None,
           X_FC: np.ndarray | None = None, view_bounds_C: np.ndarray | None = None,
           rescore: Callable[[Grasps], np.ndarray | None] | None = None) -> Refined:
    """Steps 1-4 of the module docstring on one detection (``config`` None: the default
    :class:`HierarchyConfig`); ``failed_F``: (K, 4, 4) poses of the round's failed grasps, in F
    (marks ``Refined.tried``); ``X_FC``: the pose of the camera that took the cloud (marks
    ``Refined.seen``, with ``config.view_check``; None: every grasp counts as seen);
    ``view_bounds_C``: that camera image's bounds (:meth:`stack.geometry.cloud.Intrinsics.view_bounds`;
    None: the cloud's extent seen from ``X_FC``, :func:`stack.geometry.cloud.view_bounds`);
    ``rescore(grasps_F) -> (N,) scores or None``: the detector's scores of given hands, for the
    lifted ones with ``config.lift_rescore`` (None, or a None result: they keep their scores;
    ``grasps.info["rescored"]`` marks those scored again)."""
    config = HierarchyConfig() if config is None else config
    if config.lift_order not in LIFT_ORDERS:
        raise ValueError(f"HierarchyConfig.lift_order must be one of {', '.join(LIFT_ORDERS)}, "
                         f"got {config.lift_order!r}")
    pts = np.asarray(points_F, float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    grid = PointGrid.build(pts)
    g = center_on_points(grid, grasps, hand, margin=config.width_margin) if config.center else grasps
    g, pushed = push_forward(grid, g, hand, threshold=config.push_threshold, step=config.push_step,
                             max_forward=config.push_max, table_z=table_z, up_F=up_F,
                             table_clearance=config.table_clearance)
    if config.center and (pushed > 0).any():
        g = _center_again(grid, g, np.flatnonzero(pushed > 0), hand, config.width_margin)
    lifted, unlifted = np.zeros(len(g)), g
    if config.lift_max > 0 and table_z is not None:
        g, lifted = lift_off_table(grid, g, hand, table_z=table_z, up_F=up_F,
                                   table_clearance=config.table_clearance, step=config.push_step,
                                   max_back=config.lift_max)
        if config.center and (lifted > 0).any():
            g = _center_again(grid, g, np.flatnonzero(lifted > 0), hand, config.width_margin)
        if config.lift_rescore and rescore is not None and (lifted > 0).any():
            g = _scored_again(g, np.flatnonzero(lifted > 0), rescore)
    # "group": the unlifted poses and the detector's scores (the lifted hands' new scores act
    # only on their group); same grasps, same order
    clustered = unlifted if config.lift_order == "group" else g
    confident = np.flatnonzero(clustered.scores > config.cluster_min_score)
    sub_labels, centers = cluster_grasps(clustered.subset(confident), distance=config.cluster_distance,
                                         angle_deg=config.cluster_angle_deg,
                                         min_inliers=config.cluster_min_inliers)
    labels = np.full(len(g), -1, np.int64)
    labels[confident] = sub_labels
    kw = {"table_z": table_z, "up_F": up_F, "margin": config.width_margin,
          "table_clearance": config.table_clearance, "grid": grid}
    near = {"distance": config.retry_distance, "angle_deg": config.retry_angle_deg}
    failed_F = np.zeros((0, 4, 4)) if failed_F is None else failed_F
    seen = seen_centers = None
    if config.view_check and X_FC is not None:
        bounds = (view_bounds(transform_points(np.linalg.inv(np.asarray(X_FC, float)), pts))
                  if view_bounds_C is None else np.asarray(view_bounds_C, float))
        seen = in_view(g, hand, X_FC, bounds, margin=config.width_margin)
        seen_centers = in_view(centers, hand, X_FC, bounds, margin=config.width_margin)
    moved = lifted > 0
    late = moved if config.lift_order in ("group", "last") else np.zeros(len(g), bool)
    late_centers = np.zeros(len(centers), bool)
    if config.lift_order == "last":
        late_centers = np.isin(np.asarray(centers.info.get("cluster", []), np.int64), labels[moved])
    apart = moved if config.lift_order == "group" else np.zeros(len(g), bool)
    return Refined(g, labels, centers, collision_free(grid, g, hand, **kw),
                   collision_free(grid, centers, hand, **kw), pushed,
                   near_failed(g, failed_F, **near), near_failed(centers, failed_F, **near),
                   seen, seen_centers, late, late_centers, apart)


def select_hierarchical(refined: Refined, *, hand: HandGeometry, q_seed: np.ndarray, table_z: float = 0.0,
                        score_threshold: float = 0.5, demote_unseen: bool = True, **select_kwargs):
    """Step 5: the plans of the first group with a reachable grasp, best first.

    ``select_kwargs`` go to :func:`stack.selection.ranking.select_grasp` (``X_WB``,
    ``pregrasp_distance``, ``config_ok``, ``weights``). Each plan's ``group`` names its group and
    its ``index`` points into ``refined.centers`` (cluster_centers) or ``refined.grasps``, and its
    ``seen`` says whether it lies in the camera's view. ``demote_unseen`` False keeps the grasps
    out of view in their groups (the pick cycle's closer look then takes another view instead).

    Returns:
      ``(plans, reason)``: reason "" when a plan was found, else "no_grasp" (nothing
      collision-free in any group) or "unreachable".
    """
    groups = refined.groups(score_threshold, demote_unseen)
    if not any(len(v) for v in groups.values()):
        return [], "no_grasp"
    for name in GROUPS:
        source = refined.centers if name == "cluster_centers" else refined.grasps
        group = groups[name]
        lifted = (refined.lifted_centers if name == "cluster_centers" else refined.lifted)[group]
        for idx in (group[~lifted], group[lifted]):       # the hands that needed no lift first
            if len(idx) == 0:
                continue
            plans, _ = select_grasp(source.subset(idx), hand=hand, q_seed=q_seed, table_z=table_z,
                                    **select_kwargs)
            if plans:
                seen = refined.seen_centers if name == "cluster_centers" else refined.seen
                for p in plans:
                    p.index = int(idx[p.index])
                    p.group = name
                    p.seen = bool(seen[p.index])
                return plans, ""
    return [], "unreachable"


__all__ = ["GROUPS", "LIFT_ORDERS", "HierarchyConfig", "Refined", "center_on_points", "cluster_grasps",
           "collision_free", "in_view", "lift_off_table", "near_failed", "push_forward", "refine",
           "select_hierarchical"]
