"""Recorder writes a valid .rrd with every kind of entry; replay reads attempts and metrics back."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from stack.geometry.grasp import Grasps, make_pose
from stack.geometry.hand import HandGeometry
from stack.io.readback import (
    RecordingError,
    attempts_table,
    read_attempts,
    read_clouds,
    read_depth_images,
    read_metrics,
    read_observations,
    read_plans,
    read_poses,
    recording_sizes,
)
from stack.io.recording import (
    COMPACT_CLOUD_VOXEL,
    COMPACT_DEPTH_STRIDE,
    COMPACT_POSE_TOLERANCE,
    Recorder,
    hand_outline_G,
    hand_outlines_W,
    score_colors,
    voxel_rows,
)

REPO = Path(__file__).resolve().parents[2]
RERUN_CLI = Path(sys.executable).parent / "rerun"

HAND = HandGeometry(finger_width=0.010, outer_diameter=0.105, finger_depth=0.045,
                    hand_height=0.022, palm_depth=0.030, min_aperture=0.0, z_tool0_to_G=0.150)


def _attempts():
    X = make_pose([0, 0, -1], [0, 1, 0], [0.5, -0.1, 0.05])
    return [
        {"round": 0, "attempt": 0, "object": "bottle_3", "category": "bottle", "success": True,
         "failure_reason": None, "X_WG": X.tolist(), "width": 0.0612,
         "timings": {"detect": 0.1234567890123, "ik": 0.02}},
        {"round": 0, "attempt": 1, "object": "mug/1", "category": "mug", "success": False,
         "failure_reason": "slipped during lift", "X_WG": np.eye(4).tolist(),
         "timings": {"detect": 0.5, "ik": 1e-7}, "note": "ünïcode ok", "nested": [[1, 2], []]},
        {"round": 1, "attempt": 2, "object": "box_0", "category": "box", "success": True,
         "failure_reason": "", "X_WG": X.tolist(), "timings": {}},
    ]


def _random_grasps(rng, n):
    poses = np.stack([make_pose(rng.normal(size=3), rng.normal(size=3), rng.uniform(-0.2, 0.2, 3))
                      for _ in range(n)])
    return Grasps(poses, rng.uniform(0.0, 0.085, n), rng.uniform(0, 1, n))


def _write_recording(path: Path) -> dict:
    """Writes a recording that uses every Recorder call; returns what it logged."""
    rng = np.random.default_rng(0)
    attempts = _attempts()
    box_v = np.array([[x, y, z] for x in (0, 0.05) for y in (0, 0.05) for z in (0, 0.05)])
    box_f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    metrics = {}
    plans, observations = [], []
    with Recorder(path, recording_id="test-recording") as rec:
        rec.log_meshes_static({"table": (box_v * [20, 20, 0.1], box_f, (0.6, 0.5, 0.4)),
                               "bottle_3": (box_v, box_f, (30, 200, 30)),
                               "empty": (np.zeros((0, 3)), np.zeros((0, 3), int), None)})
        rec.log_robot_link_meshes({"ur5/wrist_3": (box_v * 0.5, box_f, None)})
        for i, a in enumerate(attempts):
            t = 0.25 * i
            rec.set_time(t)
            rec.set_attempt(i)
            X_WB = np.eye(4)
            X_WB[:3, 3] = [0.5, 0.0, 0.1 * i]
            rec.log_body_poses({"bottle_3": X_WB})
            rec.log_robot_links({"ur5/base_link": np.eye(4), "ur5/wrist_3": X_WB})
            rec.log_cloud(rng.normal(size=(100, 3)), colors=rng.uniform(0, 1, (100, 3)))
            rec.log_cloud(np.zeros((0, 3)), path="world/cloud_empty")
            cloud_nan = rng.normal(size=(10, 3))
            cloud_nan[3] = np.nan
            rec.log_cloud(cloud_nan, colors=np.full((10, 3), 200, np.uint8), path="world/cloud_nan")
            depth = rng.uniform(0.3, 1.0, (48, 64))
            depth[0, 0], depth[0, 1] = np.inf, 0.0
            rec.log_depth_image(depth, X_WC=make_pose([0, 0, -1], [0, -1, 0], [0.5, 0, 0.8]),
                                intrinsics=(50.0, 50.0, 32.0, 24.0, 64, 48))
            rec.log_depth_image(depth, path="camera2/depth")  # no pose, no intrinsics
            rec.log_grasps(_random_grasps(rng, 20), HAND)
            rec.log_grasps(Grasps.empty(), HAND, path="world/grasps/empty")
            rec.log_grasps(Grasps.empty(frame="C"), HAND, path="world/grasps/empty_C")
            rec.log_grasps(_random_grasps(rng, 5), HAND, path="world/grasps/plain",
                           color_by_score=False, at_width=True)
            rec.log_chosen_grasp(np.asarray(a["X_WG"]), 0.05, HAND)
            refined = _refined(rng) if i != 1 else None
            rec.log_selection(refined, HAND)
            plan = {"round": 0, "group": "cluster_centers", "score": 0.9, "q_grasp": np.arange(6.0) * i,
                    "durations_s": [1.0, 0.5, 0.5]}
            rec.log_plan(plan, [rng.normal(size=(25, 3)) for _ in range(3)])
            plans.append(json.loads(json.dumps(plan, default=lambda x: x.tolist())))
            obs = {"round": 0, "t": t, "candidates": 20, "executed": i != 1,
                   "reason": "" if i != 1 else "no_grasp: nothing above the table"}
            rec.log_observation(obs)
            observations.append(obs)
            rec.log_attempt(a)
            m = {"grasp_success_rate": (i + 1) / 3.0, "timing/detect": 0.1 * i}
            rec.log_metrics(m)
            for k, v in m.items():
                metrics.setdefault(k, []).append((t, v))
            rec.log_metrics({})
            rec.log_text(f"step {i}", level="debug")
        rec.log_chosen_grasp(None, None, HAND)
        rec.log_plan(None)
    return {"attempts": attempts, "metrics": metrics, "plans": plans, "observations": observations}


def _refined(rng):
    from stack.selection.hierarchy import Refined

    g = _random_grasps(rng, 6)
    return Refined(g, np.array([0, 0, 0, -1, -1, 1]), _random_grasps(rng, 2),
                   np.array([True, True, False, True, False, True]), np.array([True, False]), np.zeros(6))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "sub" / "run.rrd"
    logged = _write_recording(path)
    return path, logged


def _run(args, **kw):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    return subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
                          **kw)


def test_recording_file_verifies(recording):
    path, _ = recording
    assert path.is_file() and path.stat().st_size > 0, "recording file was not written"
    res = _run([str(RERUN_CLI), "rrd", "verify", str(path)])
    assert res.returncode == 0, f"rerun rrd verify failed:\n{res.stdout}\n{res.stderr}"


def test_attempts_read_back_exactly(recording):
    path, logged = recording
    assert read_attempts(path) == logged["attempts"]


def test_plans_and_observations_read_back(recording):
    path, logged = recording
    assert read_plans(path) == logged["plans"]          # the final clear (None) is left out
    assert read_observations(path) == logged["observations"]
    table = attempts_table(read_attempts(path), read_observations(path))
    assert "1 without an executable grasp" in table and "nothing above the table" in table


def test_metrics_read_back(recording):
    path, logged = recording
    metrics = read_metrics(path)
    assert sorted(metrics) == sorted(logged["metrics"]), f"metric keys: {sorted(metrics)}"
    for key, series in logged["metrics"].items():
        got = metrics[key]
        assert [t for t, _ in got] == pytest.approx([t for t, _ in series], abs=1e-9), key
        np.testing.assert_allclose([v for _, v in got], [v for _, v in series], rtol=0,
                                   atol=0, err_msg=f"metric {key}")
    by_attempt = read_metrics(path, timeline="attempt")
    assert [t for t, _ in by_attempt["grasp_success_rate"]] == [0, 1, 2]


def test_replay_cli_prints_table(recording):
    path, logged = recording
    res = _run([sys.executable, "-m", "stack.replay", str(path)])
    assert res.returncode == 0, res.stderr
    out = res.stdout
    for a in logged["attempts"]:
        assert a["object"] in out and a["category"] in out, out
    assert "slipped during lift" in out
    assert "attempts: 3" in out and "successes: 2" in out and "66.67 %" in out, out


def test_replay_open_without_display_fails_clearly(recording):
    path, _ = recording
    res = _run([sys.executable, "-m", "stack.replay", str(path), "--open"])
    assert res.returncode != 0
    assert "no display" in res.stderr and "Traceback" not in res.stderr, res.stderr


@pytest.mark.parametrize("content", [None, b"not a recording at all", b""])
def test_missing_or_corrupt_file_is_a_clear_error(tmp_path, content):
    path = tmp_path / "bad.rrd"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RecordingError):
        read_attempts(path)
    res = _run([sys.executable, "-m", "stack.replay", str(path)])
    assert res.returncode != 0
    assert res.stderr.startswith("error:") and "Traceback" not in res.stderr, res.stderr
    assert str(path) in res.stderr


def test_truncated_file_is_a_clear_error(recording, tmp_path):
    path, _ = recording
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    try:
        read_attempts(cut)  # may read a prefix, or fail: either way no raw rerun exception
    except RecordingError:
        pass


def test_disabled_recorder_and_closed_recorder(tmp_path):
    rec = Recorder(None)
    rec.set_time(1.0)
    rec.log_cloud(np.zeros((5, 3)))
    rec.log_attempt({"success": True})
    rec.close()
    with pytest.raises(RuntimeError):
        rec.log_text("after close")
    with Recorder(tmp_path / "empty.rrd") as empty:
        pass
    assert read_attempts(empty.path) == []
    assert read_metrics(empty.path) == {}
    assert "attempts: 0" in attempts_table([])


def test_hand_outline_geometry():
    p = hand_outline_G(HAND)
    assert p.shape == (11, 3) and np.all(p[:, 0] == 0)
    np.testing.assert_allclose(np.abs(p[:, 1]).max(), HAND.outer_diameter / 2)
    np.testing.assert_allclose(p[:, 2].max(), HAND.finger_depth / 2)
    np.testing.assert_allclose(p[:, 2].min(), -HAND.finger_depth / 2 - HAND.palm_depth - 0.04)
    X = make_pose([1, 0, 0], [0, 0, 1], [0.1, 0.2, 0.3])
    W = hand_outlines_W(X[None], HAND, widths=np.array([0.04]))
    assert W.shape == (1, 11, 3)
    inner = hand_outline_G(HAND, width=0.04)
    np.testing.assert_allclose(W[0], inner @ X[:3, :3].T + X[:3, 3], atol=1e-12)
    np.testing.assert_allclose(hand_outlines_W(X[None], HAND)[0], p @ X[:3, :3].T + X[:3, 3],
                               atol=1e-12)
    assert hand_outlines_W(np.zeros((0, 4, 4)), HAND).shape == (0, 11, 3)


def test_score_colors():
    c = score_colors(np.array([0.0, 1.0, 0.5]))
    assert c.shape == (3, 4) and c.dtype == np.uint8
    assert c[0, 0] > c[0, 1] and c[1, 1] > c[1, 0], "low should be red, high green"
    assert score_colors(np.zeros(0)).shape == (0, 4)
    np.testing.assert_array_equal(score_colors(np.array([-3.0, 7.0])), c[:2])


# ---------------------------------------------------------------- compact and full recordings

def _dense_cloud(rng, n=20000):
    """A cloud far denser than the compact voxel, as a camera sees a surface: a 10 cm square
    sheet of points 1 cm thick, a few not finite."""
    p = rng.uniform(0.0, 1.0, (n, 3)) * [0.1, 0.1, 0.01] + [0.3, -0.05, 0.02]
    p[::997] = np.nan
    return p


def _voxels(points, voxel):
    return {tuple(k) for k in np.floor(np.asarray(points, float) / voxel).astype(np.int64)}


def _bulky_recording(path, detail, rng):
    """What the loop logs in bulk (a cloud, a depth image with its pinhole, body poses moving
    by small steps, the robot's meshes logged twice); returns what was logged."""
    cloud = _dense_cloud(rng)
    depth = rng.uniform(0.3, 1.2, (48, 64)).astype(np.float32)
    depth[5, 6], depth[10, 10] = np.inf, 0.0
    box_v = np.array([[x, y, z] for x in (0, 0.05) for y in (0, 0.05) for z in (0, 0.05)], float)
    box_f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    poses = []
    with Recorder(path, detail=detail) as rec:
        for _ in range(2):  # two rounds of a run: the robot's meshes each time
            rec.log_robot_link_meshes({"ur5/base_link": (box_v, box_f, None)})
        rec.set_time(0.0)
        rec.log_cloud(cloud)
        rec.log_depth_image(depth, X_WC=np.eye(4), intrinsics=(50.0, 50.0, 31.5, 23.5, 64, 48))
        for k in range(60):  # 0.2 mm and 0.05 deg per step: the compact tolerance every 5 to 10 steps
            X = np.eye(4)
            c, s_ = np.cos(np.deg2rad(0.05 * k)), np.sin(np.deg2rad(0.05 * k))
            X[:2, :2] = [[c, -s_], [s_, c]]
            X[:3, 3] = [0.5 + 0.0002 * k, 0.0, 0.1]
            rec.set_time(0.1 * k)
            rec.log_body_poses({"moving": X, "resting": np.eye(4)})
            poses.append(X)
    return {"cloud": cloud, "depth": depth, "poses": poses}


@pytest.fixture(scope="module")
def bulky(tmp_path_factory):
    out = {}
    for detail in ("compact", "full"):
        path = tmp_path_factory.mktemp(detail) / f"{detail}.rrd"
        out[detail] = (path, _bulky_recording(path, detail, np.random.default_rng(3)))
    return out


def test_compact_is_the_default_and_details_are_checked(tmp_path):
    assert Recorder(None).detail == "compact"
    with pytest.raises(ValueError, match="detail"):
        Recorder(tmp_path / "x.rrd", detail="everything")


def test_compact_cloud_keeps_one_point_per_voxel(bulky):
    path, logged = bulky["compact"]
    (got,) = read_clouds(path)
    finite = logged["cloud"][np.isfinite(logged["cloud"]).all(axis=1)]
    keys = np.floor(got.astype(float) / COMPACT_CLOUD_VOXEL).astype(np.int64)
    assert len(np.unique(keys, axis=0)) == len(got), "two points in one voxel"
    assert _voxels(got, COMPACT_CLOUD_VOXEL) == _voxels(finite.astype(np.float32), COMPACT_CLOUD_VOXEL), \
        "every occupied voxel keeps a point"
    assert len(got) < len(finite) / 5
    # each kept point is one of the cloud's (the first of its voxel), not a made-up centroid
    first = finite.astype(np.float32)[voxel_rows(finite.astype(np.float32), COMPACT_CLOUD_VOXEL)]
    np.testing.assert_array_equal(got, first)


def test_full_cloud_keeps_every_finite_point(bulky):
    path, logged = bulky["full"]
    (got,) = read_clouds(path)
    finite = logged["cloud"][np.isfinite(logged["cloud"]).all(axis=1)]
    np.testing.assert_array_equal(got, finite.astype(np.float32))


def test_cloud_cap_applies_after_the_voxels(tmp_path):
    cloud = _dense_cloud(np.random.default_rng(4))
    for detail in ("compact", "full"):
        with Recorder(tmp_path / f"{detail}.rrd", detail=detail) as rec:
            rec.log_cloud(cloud, max_points=500, colors=np.tile([0.1, 0.5, 0.9], (len(cloud), 1)))
        (got,) = read_clouds(tmp_path / f"{detail}.rrd")
        assert len(got) == 500
        assert np.isfinite(got).all()


def test_compact_depth_is_half_resolution_in_millimetres(bulky):
    path, logged = bulky["compact"]
    ((got, dtype),) = read_depth_images(path)
    k = COMPACT_DEPTH_STRIDE
    want = logged["depth"][::k, ::k]
    assert dtype == "uint16" and got.shape == want.shape
    valid = np.isfinite(want) & (want > 0)
    assert np.all(got[~valid] == 0)
    np.testing.assert_allclose(got[valid], want[valid], atol=0.0005 + 1e-6, rtol=0)


def test_full_depth_is_every_pixel_in_metres(bulky):
    path, logged = bulky["full"]
    ((got, dtype),) = read_depth_images(path)
    d = logged["depth"]
    assert dtype == "float32" and got.shape == d.shape
    valid = np.isfinite(d) & (d > 0)
    np.testing.assert_array_equal(got[valid], d[valid])
    assert np.all(got[~valid] == 0)


def _pinhole(path):
    for chunk in RrdReader(path).stream().filter(content="/camera/depth"):
        batch = chunk.to_record_batch()
        if "Pinhole:resolution" in batch.schema.names:
            return (batch.column("Pinhole:resolution").to_pylist()[0][0],
                    np.asarray(batch.column("Pinhole:image_from_camera").to_pylist()[0][0]).reshape(3, 3).T)
    raise AssertionError("no pinhole")


def test_compact_pinhole_matches_the_kept_pixels(bulky):
    (res_c, K_c), (res_f, K_f) = _pinhole(bulky["compact"][0]), _pinhole(bulky["full"][0])
    assert list(res_f) == [64, 48] and list(res_c) == [32, 24]
    # a point seen at full-resolution pixel centre (k i + 0.5) is at compact pixel centre (i + 0.5)
    p = np.array([0.03, -0.02, 0.7])
    u_f, u_c = (K_f @ p)[:2] / p[2], (K_c @ p)[:2] / p[2]
    k = COMPACT_DEPTH_STRIDE
    np.testing.assert_allclose(u_c, (u_f - 0.5) / k + 0.5, atol=1e-4)


def _deviation(a, b):
    """(distance, angle) between two poses."""
    R = a[:3, :3].T @ b[:3, :3]
    u, _, vt = np.linalg.svd(R)  # the nearest rotation: the recording holds float32
    return np.linalg.norm(a[:3, 3] - b[:3, 3]), Rotation.from_matrix(u @ vt).magnitude()


def test_compact_poses_follow_the_truth_within_the_tolerance(bulky):
    path, logged = bulky["compact"]
    moving = read_poses(path, "world/objects/moving")
    assert 3 < len(moving) < len(logged["poses"]) / 3, len(moving)
    assert len(read_poses(path, "world/objects/resting")) == 1
    times = np.array([t for t, _ in moving])
    for k, truth in enumerate(logged["poses"]):  # what the viewer shows at each step: the latest
        shown = moving[int(np.searchsorted(times, 0.1 * k + 1e-9)) - 1][1]
        dist, angle = _deviation(shown, truth)
        assert dist <= COMPACT_POSE_TOLERANCE[0] + 1e-6 and angle <= COMPACT_POSE_TOLERANCE[1] + 1e-6


def test_full_poses_are_every_pose(bulky):
    path, logged = bulky["full"]
    moving = read_poses(path, "world/objects/moving")
    assert len(moving) == len(logged["poses"]) and len(read_poses(path, "world/objects/resting")) == 60
    for k, ((t, X), truth) in enumerate(zip(moving, logged["poses"])):
        assert t == pytest.approx(0.1 * k) and max(_deviation(X, truth)) < 1e-6


def test_a_mesh_logged_again_unchanged_is_written_once(bulky, tmp_path):
    path, _ = bulky["compact"]
    static = [r for r in recording_sizes(path) if r["kind"] == "world/robot/*" and r["static"]]
    assert static and static[0]["rows"] == 1, static
    box_v = np.eye(3)
    with Recorder(tmp_path / "changed.rrd") as rec:  # a different mesh at the same entity is logged
        rec.log_robot_link_meshes({"link": (box_v, np.array([[0, 1, 2]]), None)})
        rec.log_robot_link_meshes({"link": (2 * box_v, np.array([[0, 1, 2]]), None)})
    static = [r for r in recording_sizes(tmp_path / "changed.rrd") if r["kind"] == "world/robot/*"]
    assert sum(r["rows"] for r in static) == 2


def test_sizes_add_up_to_the_file(bulky):
    for path, _ in bulky.values():
        sizes = recording_sizes(path)
        kinds = {r["kind"] for r in sizes}
        assert {"world/cloud", "camera/depth", "world/objects/*", "world/robot/*"} <= kinds, kinds
        total = sum(r["bytes"] for r in sizes)
        assert abs(total - path.stat().st_size) < 4096 * len(sizes), (total, path.stat().st_size)
    compact, full = ({r["kind"]: r["bytes"] for r in recording_sizes(bulky[d][0])}
                     for d in ("compact", "full"))
    for kind in ("world/cloud", "camera/depth", "world/objects/*"):
        assert compact[kind] < full[kind], kind


@pytest.mark.parametrize("detail", ["compact", "full"])
def test_a_pose_that_is_not_finite_is_left_out(tmp_path, detail):
    """A diverged simulation hands the logger NaN poses at the round's end: they are skipped
    (the round's other records still written), not a failed round."""
    path = tmp_path / f"nan_{detail}.rrd"
    X = np.eye(4)
    with Recorder(path, detail=detail) as rec:
        rec.set_time(0.0)
        rec.log_body_poses({"a": X, "b": X})
        rec.set_time(1.0)
        X_nan = X.copy()
        X_nan[:3, :3] = np.nan
        X_moved = X.copy()
        X_moved[0, 3] = 0.1
        rec.log_body_poses({"a": X_nan, "b": X_moved})
    assert [t for t, _ in read_poses(path, "world/objects/a")] == [0.0]
    b = read_poses(path, "world/objects/b")
    assert [t for t, _ in b] == [0.0, 1.0] and b[1][1][0, 3] == pytest.approx(0.1)
