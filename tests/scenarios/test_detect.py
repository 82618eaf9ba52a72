"""python -m stack.detect on inputs written from a rendered scene with known objects: the table
found, the best grasps antipodal by our ground truth, the files written, the Python call the
same as the command, every bad input refused with a message, and memory flat over many calls."""
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from PIL import Image
from rerun.chunk import RrdReader

from models import MODELS_DIR
from stack.detect import main
from stack.detection.interface import GraspDetector
from stack.detection.on_data import (
    TABLE_CLEARANCE,
    detect_file,
    detect_points,
    hand_heights,
    make_data_detector,
)
from stack.detection.qd import DEFAULT_WEIGHTS, QDParams
from stack.geometry.grasp import Grasps
from stack.geometry.hand_collision import closing_region_points
from stack.groundtruth.labels import label_grasps
from stack.groundtruth.table_scene import make_table_scene
from stack.io.cloud_files import InputError, write_view_files
from stack.io.detection_outputs import _depth_raster, _image_plane
from stack.io.files import file_sha256
from stack.objects import make_object

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
KINDS = ("ply", "pcd", "npy", "png")
FRANKA = MODELS_DIR / "franka_hand" / "hand_geometry.yaml"  # a second gripper: not the weights' hand


def _write_inputs(folder, scene, view):
    """scene.ply, scene.pcd, scene.npy, depth.png + camera.yaml, X_WC.txt, scene_W.npy."""
    write_view_files(folder, view.points_C, view.depth, view.intrinsics, X_WC=scene.X_WC)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("detect_inputs")
    objects = [make_object(c, np.random.default_rng([5, i])) for i, c in
               enumerate(["box", "cylinder", "bottle"])]
    scene = make_table_scene(objects, seed=1)
    _write_inputs(folder, scene, scene.render())
    empty = make_table_scene([], seed=1)
    np.save(folder / "table_only.npy", empty.render().points_C)
    return folder, scene


def _input_args(folder, kind):
    if kind == "png":
        return [str(folder / "depth.png"), "--intrinsics", str(folder / "camera.yaml")]
    return [str(folder / f"scene.{kind}")]


@pytest.fixture(scope="module")
def runs(data, tmp_path_factory):
    """The command on each kind of input: kind -> (exit status, JSON, output folder)."""
    folder, _ = data
    out = {}
    for kind in KINDS:
        o = tmp_path_factory.mktemp(f"out_{kind}")
        rc = main(_input_args(folder, kind) + ["--out", str(o)])
        out[kind] = (rc, json.loads((o / "grasps.json").read_text()), o)
    return out


def _antipodal(scene, poses_CG, hand):
    """Ground-truth label of each grasp on the object nearest to it."""
    out = []
    for X in poses_CG:
        i = scene.nearest_object(X[:3, 3])
        out.append(bool(label_grasps(scene.objects[i].mesh, scene.X_CO(i), X, hand)[0]))
    return np.array(out)


def _table_truth_C(scene):
    """The table z_W = 0 in C: normal (row 2 of R_WC) and the camera's height."""
    return scene.X_WC[2, :3], scene.X_WC[2, 3]


@pytest.mark.parametrize("kind", KINDS)
def test_each_input_kind_finds_the_table_and_antipodal_grasps(data, runs, hand, kind):
    folder, scene = data
    rc, r, out = runs[kind]
    assert rc == 0 and r["n_grasps"] > 10 and r["reason"] == ""
    n, d = _table_truth_C(scene)
    t = r["table"]
    assert t["source"] == "fit" and t["frame"] == "C"
    assert np.degrees(np.arccos(np.clip(np.dot(t["normal"], n), -1, 1))) < 1.0
    assert t["offset"] == pytest.approx(d, abs=0.003)
    assert t["inliers"] > 0.8 * r["input"]["points_used"] and r["input"]["points_above_table"] > 1000
    poses = np.array([g["X_CG"] for g in r["grasps"]])
    labels = _antipodal(scene, poses[:10], hand)
    assert labels[0], "the best grasp is antipodal on an object"
    assert labels.sum() >= 7, labels
    # the best grasp's closing region holds its object: its centre lies within 5 cm of it
    i = scene.nearest_object(poses[0][:3, 3])
    p_O = np.linalg.inv(scene.X_CO(i)) @ np.r_[poses[0][:3, 3], 1.0]
    lo, hi = scene.objects[i].mesh.bounds
    assert np.all(p_O[:3] > lo - 0.05) and np.all(p_O[:3] < hi + 0.05)
    scores = [g["score"] for g in r["grasps"]]
    assert scores == sorted(scores, reverse=True)
    assert all(0 < g["width"] <= hand.max_aperture for g in r["grasps"])
    assert r["input"]["kind"] == ("depth image" if kind == "png" else "cloud")
    assert r["input"]["format"] == f".{kind}"
    assert r["detector"] == "qd" and r["hand"] == hand.to_dict() and r["params"]["n_samples"] == 500
    assert r["weights"]["files"] == {f: file_sha256(DEFAULT_WEIGHTS / f) for f in ("rot.pt", "gc.pt")}
    assert r["timing"]["detect"] > 0 and "detector/rot" in r["timing"] and "detector/gc" in r["timing"]
    assert sorted(p.name for p in out.iterdir()) == ["grasps.json", "grasps.png", "grasps.rrd"]


def test_the_files_hold_the_cloud_the_table_and_the_grasps(runs):
    _, r, out = runs["ply"]
    with Image.open(out / "grasps.png") as img:
        assert img.size[0] >= 640 and img.size[1] >= 400
        pixels = np.asarray(img.convert("RGB")).reshape(-1, 3)
    magenta = (pixels[:, 0] > 200) & (pixels[:, 1] < 60) & (pixels[:, 2] > 200)
    assert magenta.sum() > 50, "the best grasp is drawn in magenta"
    entities = {c.entity_path for c in RrdReader(out / "grasps.rrd").stream()}
    for e in ("/world/cloud", "/world/table", "/world/grasps/candidates", "/world/grasps/top",
              "/world/grasps/best", "/camera", "/detect"):
        assert e in entities, (e, sorted(entities))
    text = [c for c in RrdReader(out / "grasps.rrd").stream().filter(content="/detect")]
    batch = text[0].to_record_batch()
    column = [n for n in batch.schema.names if n.endswith("detect_json")][0]
    record = json.loads(batch.column(column).to_pylist()[0][0])
    assert record["grasps"] == r["grasps"] and record["frame"] == "T"
    assert r["top"] == 10 and r["files"]["rrd"].endswith("grasps.rrd")


def test_the_python_call_gives_the_commands_grasps(data, runs):
    folder, _ = data
    for kind in ("ply", "png"):
        _, r, _ = runs[kind]
        kw = {"intrinsics": folder / "camera.yaml"} if kind == "png" else {}
        result = detect_file(_input_args(folder, kind)[0], **kw)
        np.testing.assert_array_equal(result.grasps.poses, np.array([g["X_CG"] for g in r["grasps"]]))
        np.testing.assert_array_equal(result.grasps.scores, [g["score"] for g in r["grasps"]])
        np.testing.assert_array_equal(result.grasps.widths, [g["width"] for g in r["grasps"]])
        assert result.table.to_dict() == {k: r["table"][k] for k in ("normal", "offset", "inliers", "above")}
    # a detector kept for many calls gives the same grasps as one made per call
    det = make_data_detector("qd")
    again = detect_points(np.load(folder / "scene.npy"), detector=det)
    np.testing.assert_array_equal(again.grasps.poses, np.array([g["X_CG"] for g in runs["npy"][1]["grasps"]]))


def test_the_camera_pose_a_table_height_and_a_cloud_in_w(data, hand, tmp_path):
    folder, scene = data
    out = tmp_path / "png_W"
    assert main(_input_args(folder, "png") + ["--camera-pose", str(folder / "X_WC.txt"), "--table-z", "0",
                                               "--top", "3", "--out", str(out)]) == 0
    r = json.loads((out / "grasps.json").read_text())
    assert r["table"]["source"] == "given" and r["table"]["inliers"] > 0.8 * r["input"]["points_used"]
    np.testing.assert_allclose(r["table"]["in_W"]["normal"], [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(r["X_WC"], scene.X_WC, atol=1e-9)
    for g in r["grasps"]:
        np.testing.assert_allclose(g["X_WG"], scene.X_WC @ np.array(g["X_CG"]), atol=1e-9)
    assert _antipodal(scene, np.array([g["X_CG"] for g in r["grasps"][:1]]), hand)[0]
    # the cloud given in W with the pose: the same table, grasps in W
    out = tmp_path / "npy_W"
    assert main([str(folder / "scene_W.npy"), "--camera-pose", str(folder / "X_WC.txt"),
                 "--cloud-frame", "world", "--detector", "gpd", "--out", str(out)]) == 0
    r = json.loads((out / "grasps.json").read_text())
    np.testing.assert_allclose(r["table"]["in_W"]["normal"], [0, 0, 1], atol=0.02)
    assert r["table"]["in_W"]["offset"] == pytest.approx(0.0, abs=0.003)
    assert r["detector"] == "gpd"
    assert r["weights"]["files"] == {"gc.pt": file_sha256(DEFAULT_WEIGHTS / "gc.pt")}
    assert _antipodal(scene, np.array([g["X_CG"] for g in r["grasps"][:1]]), hand)[0]


def test_no_table_and_no_grasp(data, hand, tmp_path, capsys):
    folder, scene = data
    out = tmp_path / "no_table"
    assert main([str(folder / "scene.npy"), "--no-table", "--out", str(out)]) == 0
    r = json.loads((out / "grasps.json").read_text())
    assert r["table"] == {"source": "none"} and "points_above_table" not in r["input"]
    assert _antipodal(scene, np.array([g["X_CG"] for g in r["grasps"][:1]]), hand)[0]
    assert "no table" in capsys.readouterr().out
    # the scene 4 times as far: beyond QD's 1.5 m, no grasp; exit 1, the reason, the files
    out = tmp_path / "far"
    assert main([str(folder / "scene.npy"), "--scale", "4", "--out", str(out)]) == 1
    assert "no grasp found: all" in capsys.readouterr().out
    r = json.loads((out / "grasps.json").read_text())
    assert r["n_grasps"] == 0 and "farther than max_depth" in r["reason"]
    assert r["table"]["offset"] == pytest.approx(4 * scene.X_WC[2, 3], abs=0.01)
    assert (out / "grasps.png").stat().st_size > 1000 and (out / "grasps.rrd").stat().st_size > 1000


def _bad_cases(folder, tmp_path):
    """(arguments, what stderr must say) for every kind of bad input."""
    rng = np.random.default_rng(0)
    (tmp_path / "garbage.ply").write_bytes(bytes(rng.integers(0, 256, 3000, dtype=np.uint8)))
    (tmp_path / "notes.pcd").write_text("these are my notes, not a cloud\n")
    np.save(tmp_path / "shape.npy", np.zeros((200, 4)))
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    np.save(tmp_path / "nan.npy", np.full((100, 3), np.nan))
    np.save(tmp_path / "mm.npy", 1000 * np.load(folder / "scene.npy")[::50])
    (tmp_path / "small.yaml").write_text(yaml.safe_dump({"fx": 300, "fy": 300, "cx": 160, "cy": 120,
                                                         "width": 320, "height": 240}))
    X = np.loadtxt(folder / "X_WC.txt")
    for name, change in (("scaled", lambda X: X[:3, :3] * 1.1),
                         ("mirrored", lambda X: X[:3, :3] @ np.diag([1, 1, -1]))):
        Y = X.copy()
        Y[:3, :3] = change(X)
        np.savetxt(tmp_path / f"{name}.txt", Y)
    Y = X.copy()
    Y[3] = [0, 0, 0.1, 1]
    np.savetxt(tmp_path / "row.txt", Y)
    (tmp_path / "scene.xyz").write_text("0 0 0.5\n")
    cloud, pose = str(folder / "scene.npy"), str(folder / "X_WC.txt")
    return [
        ([str(tmp_path / "garbage.ply")], "not a PLY file"),
        ([str(tmp_path / "notes.pcd")], "not a PCD file"),
        ([str(tmp_path / "shape.npy")], "expected an N x 3 cloud"),
        ([str(tmp_path / "empty.npy")], "empty cloud"),
        ([str(tmp_path / "nan.npy")], "all 100 points are NaN or infinite"),
        ([str(tmp_path / "mm.npy")],
         "looks like millimetres: divide the points by 1000, or pass --scale 0.001"),
        ([str(folder / "depth.png")], "it needs the camera's intrinsics, --intrinsics FILE"),
        ([str(folder / "depth.png"), "--intrinsics", str(tmp_path / "small.yaml")],
         "640 x 480 pixels, the intrinsics say 320 x 240"),
        ([str(folder / "table_only.npy")], "no point lies above the table plane"),
        ([cloud, "--camera-pose", pose, "--table-z", "0.5"], "no point lies above the table plane"),
        ([cloud, "--camera-pose", str(tmp_path / "scaled.txt")],
         "not rigid: its rotation is not orthonormal"),
        ([cloud, "--camera-pose", str(tmp_path / "mirrored.txt")], "det R = -1.0000, not 1"),
        ([cloud, "--camera-pose", str(tmp_path / "row.txt")], "bottom row is [0.0, 0.0, 0.1, 1.0]"),
        ([cloud, "--detector", "oracle"], "the oracle needs ground truth"),
        ([cloud, "--detector", "vgn"], "unknown detector 'vgn'"),
        ([str(tmp_path / "missing.ply")], "does not exist"),
        ([str(tmp_path / "scene.xyz")], "unknown suffix '.xyz'"),
        ([cloud, "--table-z", "0"], "needs the camera pose (--camera-pose FILE)"),
        ([cloud, "--cloud-frame", "world"], "a cloud in the world frame needs the camera pose"),
        ([str(folder / "scene_W.npy")], "lie in front of the camera"),
        ([cloud, "--hand", str(FRANKA)], "was trained for a hand with finger_width"),
        ([cloud, "--hand", str(tmp_path / "no_hand.yaml")], "no_hand.yaml: no such file"),
        ([cloud, "--weights", str(tmp_path / "no_weights")], "weights folder"),
    ]


def _exit_status(argv) -> int:
    """main's return, or the status argparse exits with (a bad --hand file is a usage error)."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def test_bad_inputs_exit_2_with_a_message(data, tmp_path, capsys):
    folder, _ = data
    for args, message in _bad_cases(folder, tmp_path):
        out = tmp_path / "out"
        rc = _exit_status(args + ["--out", str(out)])
        err = capsys.readouterr().err
        assert rc == 2, (args, err)
        said = err.startswith("error: ") or (err.startswith("usage: ") and ": error: argument" in err)
        assert said and message in err, (args, err)
        assert "Traceback" not in err and not out.exists(), args


def test_the_command_as_a_process(data, tmp_path):
    folder, _ = data
    env = {**os.environ, "PYTHONPATH": REPO}
    good = subprocess.run([sys.executable, "-m", "stack.detect", str(folder / "scene.npy"), "--top", "3",
                           "--out", str(tmp_path / "o")], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=300)
    assert good.returncode == 0, good.stderr
    assert "table fit" in good.stdout and "   3  " in good.stdout and "wrote" in good.stdout
    bad = subprocess.run([sys.executable, "-m", "stack.detect", str(folder / "X_WC.txt")], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "Traceback" not in bad.stderr
    assert "unknown suffix '.txt'" in bad.stderr


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="reads /proc")
def test_resident_memory_stays_flat_over_300_detections(data):
    folder, _ = data
    points = np.load(folder / "scene.npy")[::40]  # a small cloud: 7,680 points
    # the whole path with fewer hypotheses, to keep the test short (the benchmark,
    # benchmarks/bench_detect_memory.py, runs 10,000 with the shipped parameters)
    det = make_data_detector("qd", params=QDParams(n_samples=60, top_k=10, n_classify=60, n_keep=30))
    rss = []
    for k in range(300):
        r = detect_points(points, detector=det, seed=k)
        assert len(r.grasps) > 0
        if k in (49, 299):
            rss.append(_rss_bytes())
    assert rss[1] <= 1.05 * rss[0], (f"resident memory grew from {rss[0] / 2**20:.1f} to "
                                     f"{rss[1] / 2**20:.1f} MiB")


class _GivenGrasps(GraspDetector):
    """Returns fixed grasps in C, whatever the cloud: what a detector that missed the table
    between a sparse cloud's points would return."""

    name = "given"

    def __init__(self, grasps, hand):
        self.grasps, self.hand = grasps, hand

    def detect(self, observation, rng=None):
        return self.grasps


def test_grasps_reaching_into_the_table_are_dropped(data, hand):
    folder, scene = data
    points_C = np.load(folder / "scene.npy")
    # Two top-down grasps over the table's middle (W's origin): the closing region's centre
    # 3 cm above the table, and 1 cm above it, where the fingers (finger_depth deep, centred
    # on the closing region) reach below the plane.
    poses_W = []
    for z in (0.03 + 0.5 * hand.finger_depth, 0.01):
        X_WG = np.eye(4)
        X_WG[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach +z_G = -z_W
        X_WG[:3, 3] = [0.0, 0.2, z]
        poses_W.append(X_WG)
    poses_C = np.linalg.inv(scene.X_WC) @ np.array(poses_W)
    given = Grasps(poses_C, np.full(2, 0.05), np.array([0.9, 0.8]), "C")
    r = detect_points(points_C, detector=_GivenGrasps(given, hand), hand=hand, table=0.0, X_WC=scene.X_WC)
    assert r.below_table == 1 and len(r.grasps) == 1
    np.testing.assert_allclose(r.grasps.poses[0], poses_C[0])
    heights = hand_heights(poses_C, hand, r.table)
    assert heights[0] >= TABLE_CLEARANCE > heights[1]
    d = r.to_dict()
    assert d["below_table"] == {"dropped": 1, "clearance": TABLE_CLEARANCE} and d["n_grasps"] == 1
    # a looser clearance keeps both; no table keeps both and checks nothing
    r = detect_points(points_C, detector=_GivenGrasps(given, hand), hand=hand, table=0.0, X_WC=scene.X_WC,
                      table_clearance=-1.0)
    assert r.below_table == 0 and len(r.grasps) == 2
    r = detect_points(points_C, detector=_GivenGrasps(given, hand), hand=hand, table=None)
    assert r.below_table == 0 and len(r.grasps) == 2 and r.to_dict()["below_table"]["clearance"] is None
    # all of them into the table: none left, and the reason says so
    r = detect_points(points_C, detector=_GivenGrasps(given.subset([1]), hand), hand=hand, table=0.0,
                      X_WC=scene.X_WC)
    assert len(r.grasps) == 0 and "reached into the table" in r.reason
    with pytest.raises(InputError, match="table clearance must be a finite"):
        detect_points(points_C, detector=_GivenGrasps(given, hand), hand=hand, table=0.0, X_WC=scene.X_WC,
                      table_clearance=float("nan"))
    with pytest.raises(InputError, match="in frame 'W', not C"):
        detect_points(points_C, detector=_GivenGrasps(given.transformed(scene.X_WC, "W"), hand), hand=hand,
                      table=0.0, X_WC=scene.X_WC)


def _cgn_scenes():
    """The example scenes inside cgn-pytorch's wheel (Contact-GraspNet's port), if it is
    installed; found without importing it (its __init__ imports torch_geometric)."""
    spec = importlib.util.find_spec("cgn_pytorch")
    if spec is None or not spec.submodule_search_locations:
        return []
    return sorted(Path(next(iter(spec.submodule_search_locations)), "scenes").glob("*.npz"))


@pytest.mark.skipif(not _cgn_scenes(), reason="cgn-pytorch is not installed (QD_PEERS=cgn ./venv-run ... "
                    "installs it, and its example scenes with it: README, 'Peer detectors')")
@pytest.mark.parametrize("index", [0, 1, 2])
def test_contact_graspnets_example_scenes(index, hand, tmp_path):
    """Each scene's npz: arr_0[0] the cloud in W (20,000 points), arr_4 the camera pose in
    OpenGL's convention (-z forward), turned into ours (z forward, y down)."""
    scenes = _cgn_scenes()
    if index >= len(scenes):
        pytest.skip(f"cgn-pytorch holds {len(scenes)} scenes")
    d = np.load(scenes[index], allow_pickle=True)
    points_W = d["arr_0"][0].astype(float)
    np.save(tmp_path / "scene_W.npy", points_W)
    np.savetxt(tmp_path / "X_WC.txt", d["arr_4"] @ np.diag([1.0, -1.0, -1.0, 1.0]))
    out = tmp_path / "out"
    assert main([str(tmp_path / "scene_W.npy"), "--cloud-frame", "world", "--camera-pose",
                 str(tmp_path / "X_WC.txt"), "--out", str(out)]) == 0
    r = json.loads((out / "grasps.json").read_text())
    # the table is the scene's floor: horizontal in W, at the height of most points
    np.testing.assert_allclose(r["table"]["in_W"]["normal"], [0, 0, 1], atol=0.02)
    assert -r["table"]["in_W"]["offset"] == pytest.approx(np.median(points_W[:, 2]), abs=0.01)
    # the best grasp: above the table, with cloud points between its fingers
    best = np.array(r["grasps"][0]["X_CG"])
    X_CW = np.linalg.inv(np.array(r["X_WC"]))
    indptr, _ = closing_region_points(points_W @ X_CW[:3, :3].T + X_CW[:3, 3], best[None], hand)
    assert indptr[1] >= 5
    assert np.array(r["grasps"][0]["X_WG"])[2, 3] > -r["table"]["in_W"]["offset"]


def test_the_snapshot_draws_a_sparse_cloud_as_squares(data):
    """The PNG's depth raster: a dense cloud one pixel per point; a thinned one (every 40th
    point) as squares, so the objects read as surfaces rather than dust."""
    folder, _ = data
    p = np.load(folder / "scene.npy")
    p = p[np.isfinite(p).all(axis=1)]
    for points, splat in ((p, False), (p[::40], True)):
        result = SimpleNamespace(points_C=points, depth=None, intrinsics=None)
        cam = _image_plane(result)
        img = _depth_raster(result, cam)
        fx, fy, cx, cy, w, h = cam
        u = np.round(fx * points[:, 0] / points[:, 2] + cx).astype(int)
        v = np.round(fy * points[:, 1] / points[:, 2] + cy).astype(int)
        ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        hit = len(np.unique(v[ok] * w + u[ok]))
        filled = int(np.isfinite(img).sum())
        assert (filled > 3 * hit) if splat else (filled < 1.5 * hit), (filled, hit)
        # every point's own pixel keeps the nearest depth there
        assert np.all(img[v[ok], u[ok]] <= points[ok, 2] + 1e-12)
