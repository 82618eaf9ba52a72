"""stack.evaluate end to end on a few new objects, and its refusals."""
import json
import shutil

import pytest

from stack.detection import qd as qd_module
from stack.detection.networks import predict_reference
from stack.detection.qd import DEFAULT_WEIGHTS
from stack.evaluate import main as evaluate_main
from stack.evaluation.benchmark import BenchmarkConfig, run_benchmark


def test_small_evaluation_writes_results_and_plots(tmp_path, capsys):
    out = tmp_path / "r.json"
    args = ["--object-set", "household", "--objects", "2", "--views", "1", "--samples", "12",
            "--seed", "7", "--workers", "1", "--threads", "1", "--quiet",
            "--eval-data", str(tmp_path / "views"), "--results", str(out), "--plots", str(tmp_path / "plots")]
    assert evaluate_main(args) == 0
    r = json.loads(out.read_text())
    assert set(r["methods"]) == {"qd", "qd-rot", "qd-gc", "gpd"}
    for m, v in r["methods"].items():
        for key in ("average_precision", "dps", "dps_at_precision_0.9", "curve", "per_category"):
            assert key in v, (m, key)
        assert v["candidates"] > 0 and v["seconds"] > 0 and v["views"] == r["views"]
        assert v["dps"] == pytest.approx(v["candidates"] / v["seconds"])
        assert all(0 <= q["precision"] <= 1 and 0 <= q["recall"] <= 1 for q in v["curve"])
    # QD:GC classifies every placed hypothesis, QD at most n_classify = 300 per view
    assert r["methods"]["qd-gc"]["candidates"] == r["methods"]["qd-rot"]["candidates"]
    assert r["methods"]["qd"]["candidates"] <= 300 * r["views"]
    assert r["label_mismatches"] == {"qd": 0, "qd-rot": 0, "qd-gc": 0, "gpd": 0}
    assert r["new_instances"]["overlap"] == 0
    for name in ("pr.png", "pdps.png", "per_category.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 10_000
    assert "QD:GC" in capsys.readouterr().out


def test_training_instances_and_bad_sets_are_refused(tmp_path, capsys):
    from stack.data.generate import DataConfig, generate

    train = tmp_path / "train"
    generate(DataConfig(object_set="household", views=1, samples=10, objects=2, seed=9), train,
             progress=False)
    w = tmp_path / "w"
    shutil.copytree(DEFAULT_WEIGHTS, w, ignore=shutil.ignore_patterns("*.ckpt"))
    meta = json.loads((w / "gc.pt.json").read_text())
    meta["data"] = {**meta["data"], "folder": str(train), "object_set": "household"}
    (w / "gc.pt.json").write_text(json.dumps(meta))
    base = ["--objects", "2", "--views", "1", "--samples", "10", "--workers", "1", "--quiet",
            "--weights", str(w)]
    assert evaluate_main(base + ["--object-set", "household", "--seed", "9"]) == 2
    assert "training instances" in capsys.readouterr().err
    # the same instances reached through --eval-data are caught by their mesh checksums
    assert evaluate_main(base + ["--object-set", "household", "--seed", "9",
                                 "--eval-data", str(tmp_path / "again")]) == 2
    assert "training instances" in capsys.readouterr().err
    assert evaluate_main(base + ["--object-set", str(tmp_path / "no_such_dir")]) == 2
    assert "not one of the named sets" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate_main(["--object-set", "household", "--methods", "qd,foo"])


def test_the_reference_and_fast_paths_score_alike(tmp_path, monkeypatch):
    """BenchmarkConfig.fast / bf16 reach the detectors (what bench_qd_accuracy compares): the
    reference path and the fast one in fp32 score the same views identically, and the results
    say which path and precision ran. The networks run alike on both paths (predict_reference):
    the fast predict gives the same bits only with torch's AVX-512 kernels
    (tests/unit/test_fast_paths.py)."""
    monkeypatch.setattr(qd_module, "predict", predict_reference)
    runs = {}
    for fast in (False, True):
        cfg = BenchmarkConfig(object_set="household", objects=1, views=1, samples=12, methods=("qd",),
                              seed=7, eval_data=str(tmp_path / "views"), workers=1, threads=1, quiet=True,
                              fast=fast, bf16=False)
        runs[fast] = run_benchmark(cfg)
    assert [r["config"]["qd_path"] for r in runs.values()] == ["reference", "fast"]
    assert all(r["config"]["precision"] == {"qd": {"rot": "fp32", "gc": "fp32"}} for r in runs.values())
    ref, new = (runs[f]["methods"]["qd"] for f in (False, True))
    assert new["candidates"] == ref["candidates"] > 0
    assert new["average_precision"] == ref["average_precision"]
    assert new["positives"] == ref["positives"]
