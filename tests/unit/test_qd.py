"""The QD detector and its ablations (stack.detection.qd) with the shipped weights."""
import dataclasses

import numpy as np
import pytest

from stack.detection.factory import make_detector
from stack.detection.hypotheses import orientation_set
from stack.detection.interface import DETECTORS, DetectorError, Observation
from stack.detection.networks import WeightsError
from stack.detection.qd import QDDetector, QDParams, make_qd_detector
from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry, default_hand

HAND = default_hand()
R = orientation_set()


def box_cloud(seed=0, n=5000, size=(0.05, 0.04, 0.06), center=(0.0, 0.0, 0.5)):
    rng = np.random.default_rng(seed)
    s = np.asarray(size)
    p = rng.uniform(-0.5, 0.5, (n, 3)) * s
    face = rng.integers(0, 3, n)
    p[np.arange(n), face] = -0.5 * s[face]
    return p + center


@pytest.fixture(scope="module")
def detectors():
    params = QDParams(n_samples=40, n_keep=None)
    return {m: QDDetector.load(mode=m, params=params) for m in ("qd", "qd-rot", "qd-gc")}


def test_qd_output_is_well_formed(detectors):
    p = box_cloud()
    det = QDDetector.load()                   # the paper's numbers: 500 / 20 / 300 / 150
    g = det.detect_cloud(p)
    assert 0 < len(g) <= 150 and g.frame == "C" and det.last_reason == ""
    assert (np.diff(g.scores) <= 0).all() and ((g.scores >= 0) & (g.scores <= 1)).all()
    assert ((g.widths > 0) & (g.widths <= HAND.max_aperture + 1e-12)).all()
    np.testing.assert_allclose(g.poses[:, :3, :3], R[g.info["orientation_index"]])
    # each pose is its sampled point moved along its approach (the push), then along its
    # closing axis (the centring)
    d = g.poses[:, :3, 3] - p[g.info["sample_index"]]
    along = np.einsum("ij,ij->i", d, g.approaches)
    side = np.einsum("ij,ij->i", d, g.closing_axes)
    np.testing.assert_allclose(side, g.info["center_shift"], atol=1e-9)
    np.testing.assert_allclose(d, along[:, None] * g.approaches + side[:, None] * g.closing_axes, atol=1e-9)
    for k in ("height_maps", "crops", "rot", "push", "normals", "gc_images", "gc", "center", "total"):
        assert det.last_timing[k] >= 0
    again = det.detect_cloud(p)
    np.testing.assert_array_equal(again.poses, g.poses)


def test_ablations_agree_with_qd(detectors):
    p = box_cloud(1)
    sample = np.arange(0, len(p), 250)
    qd = detectors["qd"].detect_cloud(p, sample_indices=sample)
    gc = detectors["qd-gc"].detect_cloud(p, sample_indices=sample)
    rot = detectors["qd-rot"].detect_cloud(p, sample_indices=sample)
    assert len(qd) <= 300 and len(gc) > len(qd)

    def key(g):
        return {(s, o): sc for s, o, sc in zip(g.info["sample_index"], g.info["orientation_index"],
                                                 g.scores)}

    kg, kq, kr = key(gc), key(qd), key(rot)
    # QD's hypotheses are a subset of QD:GC's (every hypothesis the push places), same GC score
    assert set(kq) <= set(kg) and set(kr) == set(kg)
    assert max(abs(kq[k] - kg[k]) for k in kq) < 1e-5
    np.testing.assert_allclose(rot.scores, rot.info["rot_score"])
    # QD kept each point's top-20 ROT orientations only
    for s, _o, rs in zip(qd.info["sample_index"], qd.info["orientation_index"], qd.info["rot_score"]):
        mine = sorted((v for (ss, _), v in kr.items() if ss == s), reverse=True)
        assert rs >= mine[min(19, len(mine) - 1)] - 1e-6 or len(mine) < 20


def test_qd_rot_keeps_the_best_pushable():
    p = box_cloud(2)
    sample = np.arange(0, len(p), 125)
    # fp32 in both: in bf16 (chosen on a CPU with avx512_bf16) the scores depend on the batch
    full = QDDetector.load(mode="qd-rot", params=QDParams(n_samples=40, n_keep=None, bf16=False)
                           ).detect_cloud(p, sample_indices=sample)
    top = QDDetector.load(mode="qd-rot", params=QDParams(n_keep=25, bf16=False)
                          ).detect_cloud(p, sample_indices=sample)
    np.testing.assert_allclose(top.scores, full.scores[:25])


def test_bad_clouds_give_empty_results_with_reasons():
    det = QDDetector.load()
    cases = {
        "empty": (np.zeros((0, 3)), "empty"),
        "nan": (np.full((50, 3), np.nan), "no finite points"),
        "few": (box_cloud()[:7], "fewer than"),
        "far": (box_cloud() + [0, 0, 4.0], "farther than"),
    }
    for name, (cloud, words) in cases.items():
        g = det.detect_cloud(cloud)
        assert len(g) == 0 and words in det.last_reason, name
    with pytest.raises(DetectorError, match="shape"):
        det.detect_cloud(np.zeros((10, 2)))
    with pytest.raises(DetectorError, match="sample_indices"):
        det.detect_cloud(box_cloud(), sample_indices=[0, 10**6])
    # NaN rows among good ones are dropped; indices refer to the rows given
    p = box_cloud()
    p[::3] = np.nan
    g = det.detect_cloud(p)
    assert len(g) and np.isfinite(p[g.info["sample_index"]]).all()


def test_samples_only_above_the_table():
    det = QDDetector.load(params=QDParams(n_samples=100))
    p = box_cloud()
    # camera looking down (+z_C = -z_W) from 0.5 m: a point's height above a table at
    # z_W = -0.02 is 0.52 - z_C, so only the points with z_C <= 0.51 are 1 cm above it.
    X_WC = np.diag([1.0, -1.0, -1.0, 1.0])
    X_WC[2, 3] = 0.5
    g = det.detect(Observation(p, X_WC, table_z=-0.02))
    heights = 0.5 - p[g.info["sample_index"], 2] + 0.02
    assert len(g) and (heights >= 0.01 - 1e-9).all()
    g = det.detect(Observation(p, X_WC, table_z=0.5))
    assert len(g) == 0 and "above the table" in det.last_reason


def test_weights_for_another_hand_are_refused():
    other = HandGeometry(**{**HAND.to_dict(), "outer_diameter": 0.14})
    with pytest.raises(WeightsError, match="outer_diameter"):
        QDDetector.load(hand=other)
    with pytest.raises(ValueError, match="needs the GC network"):
        QDDetector(HAND, None, None, mode="qd-gc")


def test_every_name_behind_make_detector():
    from systems.scenario import DetectorConfig

    assert set(DETECTORS) == {"oracle", "qd", "qd-rot", "qd-gc", "gpd", "contact-graspnet", "gpg", "gpg-gc"}
    p = box_cloud()
    for name in ("qd", "gpd"):
        det = make_detector(DetectorConfig(name=name), HAND, seed=0)
        g = det.detect(Observation(p, np.eye(4), table_z=-10.0))
        assert len(g) and g.frame == "C" and (np.diff(g.scores) <= 0).all()
        assert not np.allclose(g.scores, 0.5)          # GC scored the GPD candidates
    with pytest.raises(DetectorError, match="no weights"):
        make_detector(DetectorConfig(name="qd", weights="/nonexistent"), HAND)
    with pytest.raises(DetectorError, match="unknown"):
        make_qd_detector("qd-xyz")
    # the scenario's precision reaches the networks
    for precision, want in (("fp32", {"rot": "fp32", "gc": "fp32"}), ("bf16", {"rot": "bf16", "gc": "bf16"})):
        assert make_detector(DetectorConfig(name="qd", precision=precision), HAND).precision == want
        # GPD runs GC alone; a detector without networks has none to report
        assert make_detector(DetectorConfig(name="gpd", precision=precision), HAND).precision == {
            "gc": want["gc"]}
    assert make_detector(DetectorConfig(name="oracle"), HAND).precision == {}
    assert make_detector(DetectorConfig(name="qd"), HAND).params.bf16 is None      # auto
    with pytest.raises(DetectorError, match="precision must be one of auto, fp32, bf16"):
        make_detector(DetectorConfig(name="qd", precision="int8"), HAND)


def test_dense_clouds_are_voxel_downsampled_keeping_first_points():
    from stack.detection.qd import _clean_cloud, _downsample

    rng = np.random.default_rng(5)
    p = rng.uniform(-0.05, 0.05, (6000, 3)) + [0, 0, 0.5]
    p[::50] = np.nan
    p[1::50] = [0, 0, 9.0]                       # beyond max_depth
    P = QDParams(max_points=1000, voxel=0.01)
    q, rows, reason = _clean_cloud(p, P)
    ok = np.isfinite(p).all(axis=1) & (np.linalg.norm(np.nan_to_num(p, nan=99), axis=1) <= P.max_depth)
    assert reason == "" and (rows == np.flatnonzero(ok)).all()
    qd, rd = _downsample(q, rows, P)
    ijk = np.floor((q - q.min(axis=0)) / P.voxel).astype(np.int64)
    _, first = np.unique(ijk, axis=0, return_index=True)
    np.testing.assert_array_equal(rd, rows[np.sort(first)])
    np.testing.assert_array_equal(qd, p[rd])


def test_standoff_moves_each_hand_back_along_its_approach_and_nothing_else():
    p = box_cloud(2)
    g0 = QDDetector.load(params=QDParams(n_samples=60, standoff=0.0)).detect_cloud(p)
    g3 = QDDetector.load(params=QDParams(n_samples=60, standoff=0.003)).detect_cloud(p)
    assert len(g0) > 0
    np.testing.assert_array_equal(g3.scores, g0.scores)
    np.testing.assert_array_equal(g3.poses[:, :3, :3], g0.poses[:, :3, :3])
    np.testing.assert_allclose(g3.poses[:, :3, 3], g0.poses[:, :3, 3] - 0.003 * g0.approaches, atol=1e-12)
    with pytest.raises(ValueError, match="standoff"):
        QDParams(standoff=-0.001).validate()


def test_score_gives_detect_s_own_scores_to_its_own_hands():
    """``score`` sees the cloud GC sees in ``detect`` (here cut 1 cm above a table under the box)
    and takes the standoff back, so detect's hands, not centred, get detect's scores; a moved
    hand gets another; qd-rot has no GC to score with."""
    p = box_cloud(4)
    obs = Observation(p, np.eye(4), table_z=0.47)                   # the box spans z 0.47-0.53
    P = QDParams(n_samples=60, center=False, standoff=0.002, network_min_height=0.01)
    det = QDDetector.load(params=P)
    g = det.detect(obs)
    assert len(g) > 5
    np.testing.assert_allclose(det.score(obs, g), g.scores, atol=1e-5)
    moved = Grasps(g.poses.copy(), g.widths, g.scores, "C")
    moved.poses[:, :3, 3] -= 0.02 * moved.poses[:, :3, 2]           # backed off its object
    assert np.abs(det.score(obs, moved) - g.scores).max() > 0.1
    assert det.score(obs, g.subset(np.zeros(0, int))).shape == (0,)
    assert QDDetector.load(mode="qd-rot", params=P).score(obs, g) is None
    assert QDDetector(HAND, det.rot_net, det.gc.net, mode="qd-rot", params=P).score(obs, g) is None
    # the reference path, downsampling: the same cloud as its detect
    small = QDParams(n_samples=60, center=False, standoff=0.002, network_min_height=0.01, max_points=1000)
    for fast in (True, False):
        d = QDDetector.load(params=dataclasses.replace(small, fast=fast))
        got = d.detect(obs)
        np.testing.assert_allclose(d.score(obs, got), got.scores, atol=1e-5)
    with pytest.raises(DetectorError, match="cannot score"):
        det.score(Observation(np.full((5, 3), np.nan), np.eye(4)), g)


def test_centring_puts_each_hand_midway_between_its_closing_region_points():
    from stack.detection.descriptors import closing_extents

    p = box_cloud(3)
    off = QDDetector.load(params=QDParams(n_samples=60, center=False, standoff=0.0)).detect_cloud(p)
    on = QDDetector.load(params=QDParams(n_samples=60, standoff=0.0)).detect_cloud(p)
    np.testing.assert_array_equal(on.scores, off.scores)
    shift = on.info["center_shift"]
    np.testing.assert_allclose(on.poses[:, :3, 3], off.poses[:, :3, 3] + shift[:, None] * off.closing_axes,
                               atol=1e-12)
    count, lo, hi, _ = closing_extents(p, off.poses, HAND)
    moved = shift != 0
    assert moved.mean() > 0.5            # QD's hands sit on their sampled points, off-centre
    np.testing.assert_allclose(shift[moved], 0.5 * (lo + hi)[moved], atol=1e-12)
    # the detector records its moves: back from them, the poses GC scored
    backed = QDDetector.load(params=QDParams(n_samples=60, standoff=0.002)).detect_cloud(p)
    np.testing.assert_array_equal(backed.scores, off.scores)
    assert not np.allclose(backed.poses, off.poses)
    np.testing.assert_allclose(backed.scored_poses(), off.poses, atol=1e-12)
    np.testing.assert_allclose(off.scored_poses(), off.poses, atol=0)
    # the hand opens to the points' span plus the margin a side
    np.testing.assert_allclose(on.widths[moved], np.clip(hi - lo + 0.01, HAND.min_aperture,
                                                         HAND.max_aperture)[moved], atol=1e-12)
    # centred, the points lie symmetrically between the pads
    c2, lo2, hi2, _ = closing_extents(p, on.poses[moved], HAND)
    assert np.median(np.abs(lo2 + hi2)) < 0.002


def test_centring_keeps_a_hand_where_the_move_would_collide():
    from stack.detection.qd import center_grasps

    # the object's points from y = 0 to 0.03 in G (a centre shift of 0.015 toward +y), and a
    # neighbour just beyond the +y finger: moved, that finger would enter it
    rng = np.random.default_rng(0)
    obj = np.c_[rng.uniform(-0.005, 0.005, 300), rng.uniform(0.0, 0.03, 300), rng.uniform(-0.02, 0.02, 300)]
    wall_y = HAND.max_aperture / 2 + 0.015 + HAND.finger_width / 2   # mid-finger, once moved
    wall = np.c_[rng.uniform(-0.005, 0.005, 300), np.full(300, wall_y), rng.uniform(-0.02, 0.02, 300)]
    poses = np.eye(4)[None].repeat(1, 0)
    for obstacles, want in ((obj, 0.015), (np.r_[obj, wall], 0.0)):
        moved, widths, shift = center_grasps(obj, obstacles, poses, np.array([0.085]), HAND, 0.005)
        assert shift[0] == pytest.approx(want, abs=2e-4)
        np.testing.assert_allclose(moved[0, :3, 3], [0.0, shift[0], 0.0])
        assert widths[0] == (pytest.approx(0.04, abs=3e-4) if want else 0.085)


def test_physics_eval_qd_params_are_checked():
    from stack.evaluation.physics import parse_qd_params

    assert parse_qd_params("{standoff: 0.004}").standoff == 0.004
    with pytest.raises(ValueError, match="standof"):
        parse_qd_params("{standof: 0.004}")
    with pytest.raises(ValueError, match="standoff"):
        parse_qd_params("{standoff: 0.5}")


def test_contact_weight_scales_gc_scores_by_the_aligned_share_and_ranks_again():
    """With ``contact_weight``, each hand's score is GC's times 1 - w (1 - min(1, f / f0)) of its
    aligned fraction f, measured at the pose GC scored (before the centring and the standoff),
    best first, every per-hand record following the new order; 0 leaves GC's order."""
    from stack.detection.descriptors import NORMAL_RADIUS, aligned_fraction, cloud_normals
    from stack.geometry.hand_collision import PointGrid

    p = box_cloud(5)
    obs = Observation(p, np.eye(4), table_z=0.47)
    base = QDParams(n_samples=60, contact_weight=0.0)    # centred, 1 mm standoff: the defaults
    g0 = QDDetector.load(params=base).detect(obs)
    assert "gc_score" not in g0.info and "aligned_fraction" not in g0.info
    P = dataclasses.replace(base, contact_weight=0.3, contact_fraction=0.05, contact_angle=25.0)
    det = QDDetector.load(params=P)
    g = det.detect(obs)
    f, gc = g.info["aligned_fraction"], g.info["gc_score"]
    np.testing.assert_allclose(g.scores, gc * (1 - 0.3 * (1 - np.minimum(1, f / 0.05))), atol=1e-12)
    assert (np.diff(g.scores) <= 0).all() and ((f >= 0) & (f <= 1)).all()
    assert (f < 0.05).any() and (f >= 0.05).any()      # a box: some hands close on faces, some on edges
    assert (np.diff(gc) > 0).any()                     # the order moved
    grid = PointGrid.build(p)
    want, _ = aligned_fraction(grid, cloud_normals(p, NORMAL_RADIUS, grid=grid), g.scored_poses(), HAND, 25.0)
    np.testing.assert_allclose(f, want, atol=1e-12)
    # the same hands as without the weight, each with its own pose, width and scores
    keys0 = zip(g0.info["sample_index"], g0.info["orientation_index"])
    row0 = {(s_, o): k for k, (s_, o) in enumerate(keys0)}
    assert len(row0) == len(g0) == len(g)
    k0 = np.array([row0[(s_, o)] for s_, o in zip(g.info["sample_index"], g.info["orientation_index"])])
    np.testing.assert_array_equal(g.poses, g0.poses[k0])
    np.testing.assert_array_equal(g.widths, g0.widths[k0])
    np.testing.assert_array_equal(g.info["rot_score"], g0.info["rot_score"][k0])
    np.testing.assert_array_equal(g.info["moved_G"], g0.info["moved_G"][k0])
    np.testing.assert_allclose(gc, g0.scores[k0], atol=1e-12)
    assert det.last_timing["contact"] >= 0
    # score(): detect's own scores for its own hands (not centred, backed off: score takes it back)
    flat = QDDetector.load(params=dataclasses.replace(P, center=False, standoff=0.002))
    h = flat.detect(obs)
    assert "aligned_fraction" in h.info
    np.testing.assert_allclose(flat.score(obs, h), h.scores, atol=1e-5)
    for bad in ({"contact_weight": 1.5}, {"contact_fraction": 0.0}, {"contact_angle": 90.0}):
        with pytest.raises(ValueError, match="contact"):
            dataclasses.replace(base, **bad).validate()


def test_pad_weight_demotes_hands_whose_open_fingers_nearly_touch_the_cloud():
    """With ``pad_weight``, a hand whose smaller pad clearance (at its returned pose, fingers
    fully open, table points left out) is at most ``pad_clearance`` has its score times
    1 - pad_weight; the hands are ranked again with every per-hand record; 0 leaves them."""
    from stack.detection.descriptors import pad_clearances
    from stack.geometry.hand_collision import PointGrid

    p = box_cloud(5)
    obs = Observation(p, np.eye(4), table_z=0.47)
    base = QDParams(n_samples=60)
    g0 = QDDetector.load(params=base).detect(obs)
    assert "pad_clearance" not in g0.info
    # 20 mm: a 5 x 4 x 6 cm box leaves some hands that little room, and others more
    P = dataclasses.replace(base, pad_weight=0.5, pad_clearance=0.02)
    det = QDDetector.load(params=P)
    g = det.detect(obs)
    c = g.info["pad_clearance"]
    tight = c <= 0.02
    assert tight.any() and (~tight).any()
    assert (np.diff(g.scores) <= 0).all() and det.last_timing["pad"] >= 0
    # the clearance, measured on the cloud without the points within min_sample_height of the table
    above = p[p[:, 2] - 0.47 >= base.min_sample_height]
    inner, outer = pad_clearances(PointGrid.build(above), g.poses, HAND, 0.04)
    np.testing.assert_allclose(c, np.minimum(np.minimum(inner, outer), 0.04), atol=1e-12)
    # the same hands as without the weight, each with its own pose, width and records
    keys0 = zip(g0.info["sample_index"], g0.info["orientation_index"])
    row0 = {(s_, o): k for k, (s_, o) in enumerate(keys0)}
    k0 = np.array([row0[(s_, o)] for s_, o in zip(g.info["sample_index"], g.info["orientation_index"])])
    assert len(set(k0)) == len(g0) == len(g)
    np.testing.assert_array_equal(g.poses, g0.poses[k0])
    np.testing.assert_array_equal(g.widths, g0.widths[k0])
    np.testing.assert_array_equal(g.info["gc_score"], g0.info["gc_score"][k0])
    np.testing.assert_allclose(g.scores, g0.scores[k0] * np.where(tight, 0.5, 1.0), atol=1e-12)
    assert (np.diff(k0) < 0).any()                         # the order moved
    # score(): detect's own scores for its own hands (not centred, so GC scores them where they
    # were scored), the factor measured where each stands
    flat = QDDetector.load(params=dataclasses.replace(P, center=False, standoff=0.002))
    h = flat.detect(obs)
    assert (h.info["pad_clearance"] <= 0.02).any()
    np.testing.assert_allclose(flat.score(obs, h), h.scores, atol=1e-5)
    for bad in ({"pad_weight": 1.5}, {"pad_clearance": -0.001}, {"pad_clearance": 0.5}):
        with pytest.raises(ValueError, match="pad_"):
            dataclasses.replace(base, **bad).validate()
