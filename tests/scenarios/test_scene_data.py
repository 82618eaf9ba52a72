"""Training data from table-top scenes (stack.data.scenes): placement, views, whole-scene labels,
and a small real run that resumes to the byte."""
import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from stack import generate_data as gd
from stack.data import generate as gen
from stack.data.dataset import Dataset
from stack.geometry.grasp import make_pose
from stack.geometry.hand import default_hand
from stack.groundtruth.labels import label_scene_grasps
from stack.groundtruth.table_scene import (
    DEFAULT_SCENE_HALF,
    LOOP_VIEW_HEIGHT,
    place_on_table,
    scene_view_poses,
)
from stack.objects import make_object_set

HAND = default_hand()
DOWN = np.array([0.0, 0.0, -1.0])


def chunk_hashes(out):
    m = json.loads((out / "manifest.json").read_text())
    return {k: e["sha256"] for k, e in m["chunks"].items()}


def test_objects_lie_on_the_table_apart():
    objects = make_object_set("household", 10, 3)
    idx, X_WO = place_on_table(objects, np.random.default_rng(5))
    assert len(idx) >= 8, "ten household objects should nearly all find room in 30 x 30 cm"
    posed = [objects[i].mesh.copy().apply_transform(X) for i, X in zip(idx, X_WO)]
    for m in posed:
        assert abs(m.bounds[0, 2]) < 1e-9, "an object does not rest on the table top"
        centre = 0.5 * (m.bounds[0, :2] + m.bounds[1, :2])
        assert np.all(np.abs(centre) <= DEFAULT_SCENE_HALF + 1e-9)
    # No object reaches into another's convex hull.
    for a, ma in enumerate(posed):
        pts, _ = trimesh.sample.sample_surface(ma, 3000, seed=a)
        for b, mb in enumerate(posed):
            if a != b:
                assert not (Delaunay(mb.convex_hull.vertices).find_simplex(pts) >= 0).any(), (a, b)
    # Resting poses vary: not every object stands upright (+z_O up).
    ups = [X[:3, :3].T[:, 2] for X in X_WO]
    assert min(u[2] for u in ups) < 0.9, "every object upright: the resting poses are not drawn"
    # The same generator state gives the same scene.
    idx2, X2 = place_on_table(objects, np.random.default_rng(5))
    assert idx2 == idx and np.array_equal(X2, X_WO)


def test_views_start_at_the_loop_look_and_stay_around_it():
    V = scene_view_poses(40, np.random.default_rng(0))
    np.testing.assert_allclose(V[0, :3, 3], [0, 0, LOOP_VIEW_HEIGHT], atol=1e-12)
    np.testing.assert_allclose(V[0, :3, 2], DOWN, atol=1e-12, err_msg="the loop looks straight down")
    for X in V[1:]:
        z = X[:3, 2]
        tilt = np.degrees(np.arccos(-z[2]))
        assert tilt <= 30.0 + 1e-9
        # the optical axis meets the table within the target spread
        s = -X[2, 3] / z[2]
        hit = X[:3, 3] + s * z
        assert np.all(np.abs(hit[:2]) <= 0.06 + 1e-9) and abs(hit[2]) < 1e-9
        assert 0.40 - 1e-9 <= X[2, 3] <= 0.70 + 1e-9
    assert np.ptp(np.degrees(np.arccos(-V[1:, 2, 2]))) > 15, "tilts should spread"


def test_scene_labels_one_object_antipodal_and_the_whole_hand_free():
    # Two 4 cm cubes on the table (W, z up), 3 cm apart along x; the camera frame C = W here.
    a = trimesh.creation.box((0.04, 0.04, 0.04))
    X_a, X_b = np.eye(4), np.eye(4)
    X_a[:3, 3] = [0.0, 0.0, 0.02]
    X_b[:3, 3] = [0.07, 0.0, 0.02]
    meshes, X = [a, a.copy()], np.stack([X_a, X_b])
    up, off = np.array([0.0, 0.0, 1.0]), 0.0
    poses = np.stack([
        # G 3 cm up: the fingertips (22.5 mm ahead of G) 7.5 mm above the table.
        make_pose(DOWN, [0, 1, 0], [0.0, 0.0, 0.03]),     # across cube a: positive
        make_pose(DOWN, [1, 0, 0], [0.035, 0.0, 0.03]),   # closing along x over the gap: the
                                                          # fingers land inside both cubes
        make_pose(DOWN, [0, 1, 0], [0.07, 0.0, 0.03]),    # across cube b: positive, target 1
        make_pose(DOWN, [0, 1, 0], [0.0, 0.0, 0.02]),     # the fingertips 2.5 mm into the table
    ])
    r = label_scene_grasps(meshes, X, poses, HAND, table_up_C=up, table_offset_C=off)
    np.testing.assert_array_equal(r.labels, [True, False, True, False])
    np.testing.assert_array_equal(r.target[[0, 2, 3]], [0, 1, 0])
    assert r.collision[1] and r.collision[3] and not r.collision[0]
    # Without the table the deep grasp is only as good as the cube's own test.
    r2 = label_scene_grasps(meshes, X, poses[3:], HAND)
    assert not r2.collision[0]
    # Two objects in the closing region: a 1 cm post inside the open hand beside cube a.
    post = trimesh.creation.box((0.01, 0.01, 0.04))
    X_p = np.eye(4)
    X_p[:3, 3] = [0.0, 0.033, 0.02]
    r3 = label_scene_grasps([a, post], np.stack([X_a, X_p]), poses[:1], HAND)
    assert r3.objects_in_closing[0] == 2 and r3.target[0] == -1 and not r3.labels[0]


def test_a_small_scene_run_resumes_to_the_byte(tmp_path, monkeypatch):
    monkeypatch.delenv(gen.BACKEND_ENV, raising=False)
    monkeypatch.setattr(gen, "_BACKEND", None)
    cfg = gen.DataConfig(object_set="household", views=2, samples=12, objects=12, seed=2, chunk_size=1,
                         split=(0.5, 0.5, 0.0), scenes=2, scene_objects=(2, 4), max_cloud_points=20000)
    m = gen.generate(cfg, tmp_path / "a", progress=False)
    assert m["complete"] and m["chunks_expected"] == 4
    assert m["config"]["scenes"] == 2 and m["config"]["scene_objects"] == [2, 4]
    split_of = {o["index"]: o["split"] for o in m["objects"]}
    for s in m["scenes"]:
        assert 2 <= len(s["objects"]) <= 4
        assert {split_of[j] for j in s["objects"]} == {s["split"]}, "a scene mixes splits"
    for cid, e in m["chunks"].items():
        assert cid.startswith("s") and e["category"] == "scene" and e["name"] == f"scene{e['object']:04d}"
        assert e["split"] == m["scenes"][e["object"]]["split"]
        assert set(e["scene_objects"]) <= set(m["scenes"][e["object"]]["objects"])
    t = m["totals"]
    assert t["views"] == 4 and t["rot_labels"] == 4 * 12 * 196
    assert 0 < t["rot_positives"] < t["rot_valid"] <= t["rot_labels"]
    ds = Dataset(tmp_path / "a", verify=True)
    for view in ds.rot_views():
        assert not (view["labels"] & ~view["valid"]).any()
        assert len(view["points_C"]) <= cfg.max_cloud_points
        # the samples lie 1 cm or more above the table top (z = 0 of O = W)
        X = view["X_OC"]
        p_W = view["points_C"][view["sample_indices"]] @ X[:3, :3].T + X[:3, 3]
        assert np.all(p_W[:, 2] >= 0.01 - 1e-6)
    assert len(ds.gc_samples("train")["labels"]) > 0
    # Killed after one chunk and resumed: the same bytes as in one go.
    gen.generate(cfg, tmp_path / "b", progress=False, max_chunks=1)
    gen.generate(cfg, tmp_path / "b", progress=False)
    assert chunk_hashes(tmp_path / "a") == chunk_hashes(tmp_path / "b")
    gen._BACKEND = None


def test_the_cameras_noise_model_reaches_the_data(tmp_path, monkeypatch):
    """``--depth-noise structured_light``: the same scenes and views with noisy clouds (fewer
    returns, depth off the exact surface), in scene and isolated data alike; the manifest says so."""
    monkeypatch.delenv(gen.BACKEND_ENV, raising=False)
    monkeypatch.setattr(gen, "_BACKEND", None)
    for scenes in (1, 0):
        kw = dict(object_set="household", views=1, samples=8, objects=2, seed=4, chunk_size=1,
                  split=(1.0, 0.0, 0.0), scenes=scenes, scene_objects=(2, 2), max_cloud_points=60000)
        exact = gen.generate(gen.DataConfig(**kw), tmp_path / f"exact{scenes}", progress=False)
        noisy = gen.generate(gen.DataConfig(**kw, depth_noise="structured_light"),
                             tmp_path / f"noisy{scenes}",
                             progress=False)
        assert "depth_noise" not in exact["config"] and noisy["config"]["depth_noise"] == "structured_light"
        a = next(Dataset(tmp_path / f"exact{scenes}").rot_views())
        b = next(Dataset(tmp_path / f"noisy{scenes}").rot_views())
        np.testing.assert_array_equal(a["X_OC"], b["X_OC"])
        assert len(b["points_C"]) != len(a["points_C"]) or not np.array_equal(a["points_C"], b["points_C"])
    gen._BACKEND = None


def test_an_isolated_dataset_keeps_its_old_config_keys():
    d = gen.DataConfig(object_set="household", views=2, samples=10, objects=2).to_dict()
    assert "scenes" not in d and "scene_objects" not in d and "label_friction" not in d


def test_the_label_friction_reaches_the_labels_and_the_manifest(tmp_path, monkeypatch):
    """``--label-friction``: the same scene and views, the same valid hands, labelled with a wider
    friction cone: every hand positive at mu 0.5 stays positive, and more become so. The manifest
    records the value, and a resume with another one is refused."""
    from stack.groundtruth.antipodal import DEFAULT_FRICTION_COEFFICIENT

    assert gen.DEFAULT_FRICTION_COEFFICIENT == DEFAULT_FRICTION_COEFFICIENT
    monkeypatch.delenv(gen.BACKEND_ENV, raising=False)
    monkeypatch.setattr(gen, "_BACKEND", None)
    for scenes in (1, 0):   # a scene, and isolated objects
        kw = dict(object_set="household", views=2, samples=40, objects=3, seed=5, chunk_size=2,
                  split=(1.0, 0.0, 0.0), scenes=scenes, scene_objects=(3, 3), max_cloud_points=60000)
        narrow = gen.generate(gen.DataConfig(**kw), tmp_path / f"mu05_{scenes}", progress=False)
        wide = gen.generate(gen.DataConfig(**kw, label_friction=0.8), tmp_path / f"mu08_{scenes}",
                            progress=False)
        assert "label_friction" not in narrow["config"] and wide["config"]["label_friction"] == 0.8
        n_pos = w_pos = 0
        for a, b in zip(Dataset(tmp_path / f"mu05_{scenes}").rot_views(),
                        Dataset(tmp_path / f"mu08_{scenes}").rot_views()):
            np.testing.assert_array_equal(a["valid"], b["valid"])
            assert not (a["labels"] & ~b["labels"]).any(), "a grasp antipodal at mu 0.5 is not at 0.8"
            n_pos, w_pos = n_pos + a["labels"].sum(), w_pos + b["labels"].sum()
        assert 0 < n_pos < w_pos, f"scenes={scenes}"
        with pytest.raises(gen.ConfigMismatch, match="label_friction"):
            gen.generate(gen.DataConfig(**kw, label_friction=0.6), tmp_path / f"mu08_{scenes}",
                         progress=False)
    gen._BACKEND = None


@pytest.mark.parametrize("extra, why", [
    (["--scenes", "-1"], "--scenes must be >= 0"),
    (["--scenes", "2", "--scene-objects", "0,3"], "--scene-objects needs"),
    (["--scenes", "2", "--scene-objects", "5,3"], "--scene-objects needs"),
    (["--label-friction", "0"], "--label-friction must be"),
    (["--label-friction", "nan"], "--label-friction must be")])
def test_bad_scene_arguments_exit_2(tmp_path, capsys, extra, why):
    out = tmp_path / "d"
    code = gd.main(["--object-set", "household", "--views", "1", "--out", str(out), *extra])
    assert code == 2
    assert why in capsys.readouterr().err
    assert not out.exists()


def test_the_scene_benchmark_labels_every_method_on_the_whole_scene(tmp_path):
    from stack.evaluation.benchmark import BenchmarkConfig, run_benchmark

    cfg = BenchmarkConfig("household", objects=8, scenes=2, views=1, samples=20, methods=("qd", "gpd"),
                          eval_data=str(tmp_path / "ev"), workers=1, threads=1, quiet=True)
    r = run_benchmark(cfg)
    assert r["config"]["scenes"] == 2 and r["views"] == 2
    m = json.loads((tmp_path / "ev" / "manifest.json").read_text())
    assert m["config"]["scenes"] == 2 and all(e["split"] == "test" for e in m["chunks"].values())
    # QD's hypotheses are the data's own pushes: every one it returns has its stored label
    assert r["label_mismatches"]["qd"] == 0
    for name in ("qd", "gpd"):
        assert r["methods"][name]["candidates"] > 0
        assert set(r["methods"][name]["per_category"]) <= {f"{k} objects" for k in range(1, 11)}
