"""stack.finetune_gc (library: stack.learning.finetune): GC fine-tuned on physics trial outcomes of a
physics_eval run (library: stack.evaluation.physics)."""
import json

import numpy as np
import pytest

from stack import finetune_gc, physics_eval
from stack.evaluation import physics
from stack.learning import finetune


@pytest.fixture(scope="module")
def physics_run(tmp_path_factory):
    """A small physics_eval run on training-stream instances (one trial and one perturbation per
    grasp, no shake), with QD's centring and standoff so its scored poses differ from the labelled ones."""
    d = tmp_path_factory.mktemp("physics")
    results = d / "train.json"
    rc = physics_eval.main(["--object-set", "bbbcm", "--instances", "train", "--objects", "2",
                            "--views", "1", "--grasps", "3", "--perturbations", "1", "--shake-cycles", "0",
                            "--detector", "qd,gpd", "--qd-params", "{standoff: 0.003}", "--seed", "4",
                            "--results", str(results), "--quiet"])
    assert rc == 0
    return results


def test_physics_eval_writes_its_grasps_and_views(physics_run):
    cfg = json.loads(physics_run.with_name("train.config.json").read_text())
    assert cfg["instances"] == "train" and cfg["qd_params"]["standoff"] == 0.003
    det = np.load(physics_run.with_name("train.detections.npz"))
    results = json.loads(physics_run.read_text())
    assert len(det["key"]) == results["labels"] == 12
    qd = det["method"] == "qd"
    # QD's labelled pose is its scored pose moved along the closing axis (the centring) and back
    # 3 mm along the approach; GPD's is the same
    d_G = np.einsum("nji,nj->ni", det["pose_OG"][:, :3, :3],
                    det["scored_OG"][:, :3, 3] - det["pose_OG"][:, :3, 3])
    assert np.allclose(d_G[qd, 2], 0.003) and np.allclose(d_G[qd, 0], 0.0) and np.abs(d_G[qd, 1]).max() > 0
    assert np.allclose(d_G[~qd], 0.0)
    # the failure map: every labelled grasp once, held as often as its method's precision says
    for v in results["methods"].values():
        fm = v["failure_map"]
        assert set(fm) == set(v["per_category_precision"])
        assert sum(n for f in fm.values() for n in f.values()) == v["grasps_labelled"]
        assert sum(f.get("held", 0) for f in fm.values()) == round(v["precision"] * v["grasps_labelled"])
        assert set().union(*fm.values()) <= {"held", *physics.FAILURE_CLASSES}


def test_failure_class_is_the_outcome_most_failed_trials_ended_in():
    assert physics.failure_class({"label": True, "outcomes": ["held", "dropped"]}) == "held"
    assert physics.failure_class({"label": False, "outcomes": ["held", "dropped", "dropped"]}) == "dropped"
    assert physics.failure_class({"label": False, "outcomes": [
        "starts_in_collision", "starts_in_collision", "dropped", "held"]}) == "starts_in_collision"
    tie = {"label": False, "outcomes": ["starts_in_collision", "dropped"]}
    assert physics.failure_class(tie) == "dropped"
    assert physics.failure_class({"label": False, "outcomes": ["diverged", "diverged", "held"]}) == "diverged"
    assert physics.failure_class({"label": False, "outcomes": ["diverged", "starts_in_collision"]}) \
        == "starts_in_collision"


def test_rebuilt_images_give_the_detectors_scores(physics_run):
    """The re-rendered views and scored poses are what GC saw: the shipped GC scores the
    rebuilt images of the unperturbed poses exactly as the detectors did."""
    from stack.detection.descriptors import GCInput
    from stack.detection.networks import load_network, predict
    from stack.detection.qd import DEFAULT_WEIGHTS
    from stack.geometry.hand import default_hand

    s = finetune.physics_samples(physics_run, default_hand())
    det = np.load(physics_run.with_name("train.detections.npz"))
    assert len(s["y"]) == 2 * len(det["key"])          # the pose and its one perturbation
    net, _ = load_network(DEFAULT_WEIGHTS / "gc.pt", "gc", input_config=GCInput())
    base = ~s["perturbed"]
    scores = predict(net, s["x"][base].astype(np.float32))[:, 0]
    want = {(m, int(o), int(r)): sc
            for m, o, r, sc in zip(det["method"], det["object"], det["rank"], det["score"])}
    got = [want[(m, int(o), int(r))]
           for m, o, r in zip(s["method"][base], s["object"][base], s["rank"][base])]
    # float16 storage of the images: a small tolerance
    assert np.allclose(scores, got, atol=2e-3)
    records = [json.loads(x) for x in physics_run.with_name("train.trials.jsonl").read_text().splitlines()]
    outcomes = [o == "held" for r in records for o in r["result"]["outcomes"]]
    assert sorted(s["y"].tolist()) == sorted(outcomes)


def test_finetune_writes_loadable_weights_with_provenance(physics_run, tmp_path):
    from stack.detection.qd import QDDetector

    out = tmp_path / "w" / "gc.pt"
    rc = finetune_gc.main(["--physics", str(physics_run), "--out", str(out), "--epochs", "1", "--mix", "0",
                           "--antipodal-val", "0", "--val-every", "2", "--quiet"])
    assert rc == 0
    meta = json.loads((tmp_path / "w" / "gc.pt.json").read_text())
    assert meta["kind"] == "gc" and meta["data"]["physics"][0]["results"] == str(physics_run)
    assert meta["data"]["physics_train_samples"] + meta["data"]["physics_val_samples"] == 24
    assert "finetune_gc" in (tmp_path / "w" / "gc.pt.md").read_text()
    det = QDDetector.load(tmp_path / "w")               # a complete weights folder (ROT copied)
    assert det.gc is not None and det.rot_net is not None


def test_finetune_refuses_a_run_without_detections(tmp_path, capsys):
    assert finetune_gc.main(["--physics", str(tmp_path / "nothing.json"), "--out", str(tmp_path / "gc.pt"),
                             "--mix", "0", "--antipodal-val", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "nothing.config.json is missing" in err and "physics_eval" in err


def test_npz_memmap_reads_a_member_without_loading(tmp_path):
    a = np.arange(24, dtype=np.float16).reshape(2, 3, 4)
    np.savez(tmp_path / "c.npz", x=a, y=np.array([True, False]))
    m = finetune.npz_memmap(tmp_path / "c.npz", "x")
    assert isinstance(m, np.memmap) and np.array_equal(m, a)
    assert np.array_equal(finetune.npz_memmap(tmp_path / "c.npz", "y"), [True, False])


def test_physics_eval_refuses_a_weights_folder_without_weights(tmp_path, capsys):
    rc = physics_eval.main(["--detector", "qd", "--weights", str(tmp_path),
                            "--results", str(tmp_path / "r.json"), "--quiet"])
    assert rc == 2
    assert f"no weights at {tmp_path / 'rot.pt'}" in capsys.readouterr().err


def test_validation_objects_cover_every_category():
    # 40 objects dealt round-robin over 5 categories, as the named sets do
    cats = np.array(["bottle", "bowl", "box", "cylinder", "mug"])
    obj = np.repeat(np.arange(40), 3)
    s = {"object": obj, "category": cats[obj % 5], "source": np.zeros(len(obj), int)}
    val = finetune.validation_objects(s, 5)
    held = np.unique(obj[val])
    per_cat = np.unique(cats[held % 5], return_counts=True)
    assert list(per_cat[0]) == list(cats) and set(per_cat[1]) <= {1, 2}   # every category, 1 or 2 of its 8
    assert len(held) == 8                                                 # a fifth of the objects
    assert (val == np.isin(obj, held)).all()                           # whole objects, never part of one


def test_the_recorded_command_remakes_the_run(physics_run, capsys):
    """The command in the fine-tuned weights' provenance is the run's: run again on the same
    results, it is accepted as the same configuration and every label comes from the store."""
    import shlex

    src = finetune.physics_source(physics_run)
    assert "--instances train" in src["command"] and "--qd-params '{standoff: 0.003}'" in src["command"]
    argv = shlex.split(src["command"])[3:]
    capsys.readouterr()
    assert physics_eval.main(argv + ["--quiet"]) == 0
    assert "(24 trials; 12 labels from before)" in capsys.readouterr().out


def test_run_command_qd_params_parse_back():
    import shlex

    cfg = {"object_set": "bbbcm", "objects": 2, "seed": 1,
           "qd_params": {"standoff": 0.003, "min_sample_height": None, "bf16": True, "n_keep": 150}}
    argv = shlex.split(physics.run_command(cfg, ["qd"], "r.json"))
    text = argv[argv.index("--qd-params") + 1]
    p = physics.parse_qd_params(text)
    assert p.standoff == 0.003 and p.min_sample_height is None and p.bf16 is True


def _starting_collisions_tool():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "tools" / "starting_collisions.py"
    spec = importlib.util.spec_from_file_location("starting_collisions", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_starting_collisions_at_no_further_standoff_are_the_runs_own(physics_run, tmp_path, capsys):
    """tools/starting_collisions.py rebuilds the trials' poses from the run's seeds: at 0 its
    counts are the trials' colliding parts; backed off far, fewer hands start inside."""
    import collections

    tool = _starting_collisions_tool()
    records = [json.loads(x) for x in physics_run.with_name("train.trials.jsonl").read_text().splitlines()]
    seen = 0
    for method in ("qd", "gpd"):
        want = collections.Counter(p.removesuffix("_collision") for r in records
                                   if r["key"].startswith(method + "/")
                                   for p in r["result"]["colliding_parts"] if p)
        counts = tool.count_starting_collisions(physics_run, [0.0, 0.01], method=method, progress=False)
        assert counts[0.0] == want
        assert sum(counts[0.01].values()) <= sum(want.values())
        seen += sum(want.values())
    assert seen > 0          # the run has hands starting inside the object to count
    gaps = tool.clearances(physics_run, samples=20_000)
    assert len(gaps["palm"]) == 6 and np.isfinite(gaps["y_to_camera"]).all()
    # a run without its grasps is a clear error
    other = tmp_path / "gone.json"
    assert tool.main([str(other), "--standoffs", "0"]) == 2
    assert "detections.npz is missing" in capsys.readouterr().err
