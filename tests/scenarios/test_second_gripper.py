"""Another gripper end to end, at a small scale: data, networks, detection and evaluation made for
the Franka Hand (models/franka_hand/hand_geometry.yaml) with ``--hand``, and the refusals that keep
its weights and the 2F-85's apart (README, "Your own gripper")."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from models import MODELS_DIR
from stack.data.dataset import Dataset
from stack.detect import main as detect_main
from stack.detection.descriptors import grasp_widths
from stack.detection.hypotheses import orientation_set
from stack.detection.networks import WeightsError, load_network
from stack.detection.qd import DEFAULT_WEIGHTS, QDDetector, QDParams
from stack.evaluate import main as evaluate_main
from stack.evaluation.benchmark import BenchmarkConfig, eval_data_folder
from stack.generate_data import main as generate_main
from stack.geometry.hand import DEFAULT_HAND_FILE, HandGeometry, default_hand
from stack.geometry.hand_collision import hand_collides
from stack.geometry.push import push_to_contact
from stack.groundtruth.labels import label_grasps
from stack.groundtruth.render import random_scale, render_view, view_poses
from stack.objects import make_object_set
from stack.train import main as train_main

FRANKA_FILE = MODELS_DIR / "franka_hand" / "hand_geometry.yaml"
FRANKA = HandGeometry.load(FRANKA_FILE)
#: the tiny dataset: 4 objects x 2 views x 20 points x 196 orientations (seconds)
GENERATE = ["--object-set", "household", "--objects", "4", "--views", "2", "--samples", "20",
            "--seed", "5", "--split", "0.75,0.25,0", "--workers", "1", "--no-progress"]


@pytest.fixture(scope="module")
def franka_run(tmp_path_factory):
    """A Franka dataset and ROT + GC weights trained on it for one epoch."""
    root = tmp_path_factory.mktemp("franka")
    data, weights = root / "data", root / "weights"
    assert generate_main(GENERATE + ["--hand", str(FRANKA_FILE), "--out", str(data)]) == 0
    for kind in ("rot", "gc"):
        assert train_main([kind, "--data", str(data), "--out", str(weights / f"{kind}.pt"), "--epochs", "1",
                           "--threads", "2", "--gc-extra-per-view", "20", "--hand", str(FRANKA_FILE),
                           "--quiet"]) == 0
    return {"data": data, "weights": weights}


def test_the_dataset_is_made_with_the_given_hand(franka_run):
    ds = Dataset(franka_run["data"])
    assert ds.config["hand"] == FRANKA.to_dict() and ds.hand == FRANKA
    assert ds.totals["rot_positives"] > 0 and ds.totals["gc_positives"] > 0
    # every stored view's push and labels are the Franka's: pushed and labelled again with it,
    # they come out the same; with the 2F-85 they do not
    rotations = orientation_set()
    entry = ds.chunks("train")[0]
    c = ds.load_chunk(entry)
    mesh = trimesh.Trimesh(c["mesh_vertices_O"], c["mesh_faces"], process=False)
    off = c["cloud_offsets"]
    differs_2f85 = False
    for j in range(len(c["view_index"])):
        points = c["points_C"][off[j]:off[j + 1]].astype(np.float64)
        centers = points[c["sample_indices"][j]]
        X_CO = np.linalg.inv(c["X_OC"][j])
        for hand in (FRANKA, default_hand()):
            poses, valid = push_to_contact(points, centers, rotations, hand)
            valid = np.asarray(valid, bool).reshape(c["rot_valid"][j].shape)
            labels = np.zeros_like(valid)
            labels[valid] = label_grasps(mesh, X_CO, np.asarray(poses)[valid], hand)
            same = np.array_equal(valid, c["rot_valid"][j]) and np.array_equal(labels, c["rot_labels"][j])
            if hand is FRANKA:
                assert same, f"view {j}: the stored push or labels are not the Franka's"
            else:
                differs_2f85 |= not same
        # the GC set is drawn from those labels: each stored GC pose is a labelled hypothesis
        sel = c["gc_view"] == c["view_index"][j]
        k, o = c["gc_sample"][sel], c["gc_orientation"][sel]
        assert np.array_equal(c["gc_labels"][sel], c["rot_labels"][j][k, o])
    assert differs_2f85, "the 2F-85 pushes and labels these views alike: the check shows nothing"


def test_a_resume_with_another_hand_is_refused(franka_run, capsys):
    assert generate_main(GENERATE + ["--out", str(franka_run["data"])]) == 2
    err = capsys.readouterr().err
    assert "made for 'franka_hand', this run's is 'robotiq_2f85'" in err
    assert "hand.finger_depth: 0.0185 in the existing dataset, 0.045 now" in err


def test_the_weights_record_the_data_hand_and_train_refuses_another(franka_run, capsys):
    for kind in ("rot", "gc"):
        meta = json.loads((franka_run["weights"] / f"{kind}.pt.json").read_text())
        assert meta["hand"] == FRANKA.to_dict()
    out = franka_run["weights"] / "other.pt"
    assert train_main(["gc", "--data", str(franka_run["data"]), "--out", str(out), "--epochs", "1",
                       "--hand", str(DEFAULT_HAND_FILE), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--hand 'robotiq_2f85' is not the hand" in err and "finger_width = 0.01 vs 0.0152" in err
    assert not out.exists()


def test_each_hand_refuses_the_other_hands_weights(franka_run):
    w = franka_run["weights"]
    with pytest.raises(WeightsError, match=r"trained for a hand with finger_width = 0.0152, this hand has "
                                           r"finger_width = 0.01"):
        QDDetector.load(w, hand=default_hand())
    with pytest.raises(WeightsError, match=r"gc.pt was trained for a hand with finger_width = 0.01, "
                                           r"this hand has finger_width = 0.0152"):
        QDDetector.load(DEFAULT_WEIGHTS, hand=FRANKA, mode="qd-gc")
    with pytest.raises(WeightsError, match="finger_width"):
        load_network(w / "rot.pt", "rot", hand=default_hand())
    load_network(w / "rot.pt", "rot", hand=FRANKA)   # its own hand loads


def test_detection_with_the_franka_weights(franka_run):
    # the hands where the push left them (not centred, no standoff), so the widths follow GPD's rule
    detector = QDDetector.load(franka_run["weights"], hand=FRANKA,
                               params=QDParams(n_samples=100, n_classify=100, n_keep=50, center=False,
                                               standoff=0.0))
    obj = make_object_set("household", 1, 77)[0]          # an instance the data never had
    mesh = random_scale(obj.mesh, np.random.default_rng(0))
    view = render_view(mesh, view_poses(1, rng=np.random.default_rng(1))[0])
    g = detector.detect_cloud(view.points_C)
    assert len(g) > 0, detector.last_reason
    assert np.all((g.widths >= FRANKA.min_aperture) & (g.widths <= FRANKA.max_aperture + 1e-12))
    # the widths are the Franka's closing region's (pads 18.5 mm long), not the 2F-85's
    assert np.array_equal(g.widths, grasp_widths(view.points_C, g.poses, FRANKA, 0.005))
    # every grasp was pushed with the Franka: its open hand is clear of the cloud
    assert not hand_collides(view.points_C, g.poses, FRANKA).any()
    # and centred with the Franka's closing region (the default), it stays clear
    centred = QDDetector.load(franka_run["weights"], hand=FRANKA,
                              params=QDParams(n_samples=100, n_classify=100, n_keep=50))
    centred = centred.detect_cloud(view.points_C)
    assert (centred.info["center_shift"] != 0).any()
    assert not hand_collides(view.points_C, centred.poses, FRANKA).any()


def test_stack_detect_with_the_franka_hand_file(franka_run, tmp_path):
    """The command a user runs on their cloud: --hand FILE with the weights trained for it; the
    shipped weights with that hand are refused (exit 2)."""
    obj = make_object_set("household", 1, 78)[0]
    mesh = random_scale(obj.mesh, np.random.default_rng(0))
    view = render_view(mesh, view_poses(1, rng=np.random.default_rng(2))[0])
    np.save(tmp_path / "cloud.npy", view.points_C)
    args = [str(tmp_path / "cloud.npy"), "--no-table", "--hand", str(FRANKA_FILE),
            "--out", str(tmp_path / "o")]
    assert detect_main(args + ["--weights", str(franka_run["weights"])]) == 0
    r = json.loads((tmp_path / "o" / "grasps.json").read_text())
    assert HandGeometry.from_dict(r["hand"]) == FRANKA and r["n_grasps"] > 0
    assert all(FRANKA.min_aperture <= g["width"] <= FRANKA.max_aperture + 1e-12 for g in r["grasps"])
    assert detect_main(args) == 2


def test_evaluate_with_the_franka_hand(franka_run, tmp_path, capsys):
    base = ["--object-set", "household", "--objects", "1", "--views", "1", "--samples", "12", "--seed", "7",
            "--workers", "1", "--threads", "2", "--quiet", "--hand", str(FRANKA_FILE)]
    out = tmp_path / "r.json"
    assert evaluate_main(base + ["--weights", str(franka_run["weights"]), "--eval-data", str(tmp_path / "v"),
                                 "--results", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["config"]["hand"] == FRANKA.to_dict() and Dataset(tmp_path / "v").hand == FRANKA
    assert set(r["methods"]) == {"qd", "qd-rot", "qd-gc", "gpd"}
    assert all(m["candidates"] > 0 for m in r["methods"].values())
    # the detectors' hypotheses are the labelled views' own: pushed with the same hand
    assert r["label_mismatches"] == {"qd": 0, "qd-rot": 0, "qd-gc": 0, "gpd": 0}
    capsys.readouterr()
    assert evaluate_main(base + ["--eval-data", str(tmp_path / "v2")]) == 2   # the shipped 2F-85 weights
    assert "was trained for a hand with finger_width = 0.01" in capsys.readouterr().err
    # without --eval-data the views of another hand go to a folder of their own
    folders = {eval_data_folder(BenchmarkConfig(object_set="household", hand=h))
               for h in (None, default_hand(), FRANKA)}
    assert {f.name for f in folders} == {"household-o45-v20-s100-seed1",
                                         "household-o45-v20-s100-seed1-franka_hand"}
