"""The peer detectors' adapters: their frame conversions (always), and each peer on a hand-made
scene, a box standing on a table, whose graspable faces our ground truth knows (when the peer is
installed: ``QD_PEERS=1 ./venv-run python -m pytest``; otherwise those tests skip and say so)."""
import importlib.util
import sys

import numpy as np
import pytest
import trimesh

from stack.detection.contact_graspnet import GRIPPER_DEPTH, X_CGN_G
from stack.detection.gpg import INSTALL_HINT, PeerUnavailable, gpg_poses
from stack.detection.interface import DETECTORS, Observation
from stack.detection.qd import make_qd_detector
from stack.geometry.hand_collision import hand_collides
from stack.groundtruth.labels import label_grasps
from stack.groundtruth.table_scene import make_table_scene

HAVE_GPG = importlib.util.find_spec("grasp_pose_generator") is not None
HAVE_CGN = all(importlib.util.find_spec(m) is not None
               for m in ("cgn_pytorch", "torch_cluster", "torch_geometric"))
SKIP_GPG = f"GPG is not installed here; {INSTALL_HINT}"
SKIP_CGN = f"cgn-pytorch (with torch-cluster, torch-geometric) is not installed here; {INSTALL_HINT}"
BOX = (0.06, 0.04, 0.10)   # m: 6 cm and 4 cm across, 10 cm tall


def _rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return trimesh.transformations.rotation_matrix(angle, a)[:3, :3]


def test_the_peers_are_detectors_by_name():
    assert {"contact-graspnet", "gpg", "gpg-gc"} <= set(DETECTORS)


def test_gpg_frames_become_ours():
    """GPG's hand frame [approach, binormal, axis] with its base at ``bottom``: G has z = approach,
    y = binormal, x = -axis, and lies half a finger depth in front of the base."""
    from stack.geometry.hand import default_hand
    hand = default_hand()
    rng = np.random.default_rng(0)
    for _ in range(5):
        R = _rot(rng.normal(size=3), rng.uniform(0, np.pi))   # columns: approach, binormal, axis
        bottom = rng.normal(size=3)
        X = gpg_poses(bottom[None], R[:, 0][None], R[:, 1][None], hand)[0]
        np.testing.assert_allclose(X[:3, 2], R[:, 0], atol=1e-12)
        np.testing.assert_allclose(X[:3, 1], R[:, 1], atol=1e-12)
        np.testing.assert_allclose(X[:3, 0], -R[:, 2], atol=1e-12)
        np.testing.assert_allclose(X[:3, 3], bottom + 0.5 * hand.finger_depth * R[:, 0], atol=1e-12)
        assert np.linalg.det(X[:3, :3]) == pytest.approx(1.0)


def test_contact_graspnet_frames_become_ours():
    """The port's grasp (``build_6d_grasps``: x = baseline b, z = approach a, y = z x x, origin
    c + w/2 b - d a) maps to G at the middle of the fingers' baseline, closing along b."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        b = np.cross(a, rng.normal(size=3))
        b /= np.linalg.norm(b)
        c, w = rng.normal(size=3), rng.uniform(0.0, 0.04)
        X_cgn = np.eye(4)
        X_cgn[:3, 0], X_cgn[:3, 2] = b, a
        X_cgn[:3, 1] = np.cross(a, b)
        X_cgn[:3, 3] = c + 0.5 * w * b - GRIPPER_DEPTH * a
        X = X_cgn @ X_CGN_G
        np.testing.assert_allclose(X[:3, 3], c + 0.5 * w * b, atol=1e-12)
        np.testing.assert_allclose(X[:3, 1], b, atol=1e-12)
        np.testing.assert_allclose(X[:3, 2], a, atol=1e-12)
        np.testing.assert_allclose(X[:3, 0], np.cross(b, a), atol=1e-12)


@pytest.mark.parametrize("name", ["gpg", "gpg-gc", "contact-graspnet"])
def test_a_missing_peer_says_how_to_install_it(monkeypatch, hand, name):
    # (torch_cluster is left alone: torch_geometric reads it once, at its own first import)
    for module in ("grasp_pose_generator", "cgn_pytorch"):
        monkeypatch.setitem(sys.modules, module, None)     # import of it raises ImportError
    with pytest.raises(PeerUnavailable, match="QD_PEERS=(gpg|cgn)"):
        make_qd_detector(name, hand=hand)


def test_a_missing_peer_stops_run_clutter_before_its_first_round(monkeypatch, capsys):
    from stack.run_clutter import main
    monkeypatch.setitem(sys.modules, "grasp_pose_generator", None)
    assert main(["--detector", "gpg", "--rounds", "1", "--rrd", "", "--results", ""]) == 2
    assert "QD_PEERS=gpg" in capsys.readouterr().err


@pytest.fixture(scope="module")
def box_scene():
    box = trimesh.creation.box(BOX)
    box.apply_translation([0.0, 0.0, 0.5 * BOX[2]])
    scene = make_table_scene([box], seed=0, spots=((0.0, 0.0),))
    view = scene.render()
    return box, scene, Observation(points_C=view.points_C, X_WC=scene.X_WC, table_z=0.0)


def _check_on_the_box(grasps, box, scene, hand, *, top, min_antipodal):
    """The best ``top`` grasps: centred on the box, approaching it, wide enough; at least
    ``min_antipodal`` of them antipodal on it by our ground truth."""
    assert len(grasps) >= top
    g = grasps.subset(np.arange(top))
    X_OG = np.linalg.inv(scene.X_CO(0)) @ g.poses
    lo, hi = box.bounds
    assert np.all(X_OG[:, :3, 3] > lo - 0.01) and np.all(X_OG[:, :3, 3] < hi + 0.01), X_OG[:, :3, 3]
    assert np.all(g.widths > 0) and np.all(g.widths <= hand.max_aperture)
    # the approach points into the box: from the hand's side towards its centre
    to_centre = 0.5 * (lo + hi) - X_OG[:, :3, 3]
    assert np.all(np.einsum("ij,ij->i", X_OG[:, :3, 2], to_centre) > -0.01)
    labels = label_grasps(box, scene.X_CO(0), g.poses, hand)
    assert labels.sum() >= min_antipodal, labels
    return labels


@pytest.mark.skipif(not HAVE_GPG, reason=SKIP_GPG)
def test_gpg_candidates_are_free_hands_on_the_box(box_scene, hand):
    box, scene, obs = box_scene
    det = make_qd_detector("gpg", hand=hand)
    g = det.detect(obs)
    assert det.last_counts["candidates"] >= len(g) > 50
    # GPG keeps hands whose fingers and palm are free of its voxelised cloud: ours agrees, with
    # the fully open hand, to within its voxels' snapping (3 mm voxels, points moved to a corner)
    p = obs.points_C[np.isfinite(obs.points_C).all(axis=1)]
    assert hand_collides(p, g.poses, hand, widths=None, body=False).mean() < 0.1
    assert hand_collides(p, g.poses, hand, widths=None, inflate=-0.002, body=False).mean() < 0.01
    assert set(np.unique(g.scores)) <= {0.0, 0.5, 1.0}
    assert np.all(np.diff(g.scores) <= 0)
    # centred on the box, and the same grasps for the same cloud (the samples are ours, seeded)
    X_OG = np.linalg.inv(scene.X_CO(0)) @ g.poses
    assert np.all(np.abs(X_OG[:, :2, 3]) < 0.1) and np.all(X_OG[:, 2, 3] > -0.01)
    again = det.detect(obs)
    np.testing.assert_allclose(again.poses, g.poses)


@pytest.mark.skipif(not HAVE_GPG, reason=SKIP_GPG)
def test_gpg_scored_by_gc_grasps_the_box(box_scene, hand):
    box, scene, obs = box_scene
    det = make_qd_detector("gpg-gc", hand=hand)
    g = det.detect(obs)
    _check_on_the_box(g, box, scene, hand, top=10, min_antipodal=8)
    # score: GC on the points detect gives it, so detect's own hands get detect's scores
    np.testing.assert_allclose(det.score(obs, g), g.scores, atol=1e-5)
    assert make_qd_detector("gpg", hand=hand).score(obs, g) is None


@pytest.mark.skipif(not HAVE_CGN, reason=SKIP_CGN)
def test_contact_graspnet_grasps_the_box(box_scene, hand):
    box, scene, obs = box_scene
    det = make_qd_detector("contact-graspnet", hand=hand)
    g = det.detect(obs)
    assert det.last_counts["fps"] == 2048 and det.last_counts["too_wide"] == 0
    assert np.all(np.diff(g.scores) <= 0) and np.all(g.scores > det.threshold)
    _check_on_the_box(g, box, scene, hand, top=10, min_antipodal=5)
    again = det.detect(obs)
    np.testing.assert_allclose(again.poses, g.poses, atol=1e-6)
