"""stack.physics_report (library: stack.evaluation.physics_summary): several physics_eval runs summed."""
import json

import pytest

from stack import physics_report
from stack.evaluation import physics_summary


def _run(qd_n, qd_p, conf, pose=None, parts=None):
    return {"methods": {"qd": {"grasps_labelled": qd_n, "precision": qd_p, "antipodal_precision": 1.0,
                               "views": 2, "seconds_per_view": 0.5}},
            "agreement": dict(zip(physics_summary.CELLS, conf)),
            "pose_agreement": dict(zip(physics_summary.CELLS, pose)) if pose else None,
            "trial_outcomes": {"held": 3}, "starts_in_collision_by_part": parts or {}}


def test_runs_are_summed_not_averaged(tmp_path):
    a = _run(10, 0.5, (5, 5, 0, 0), pose=(20, 10, 5, 15), parts={"palm_collision": 2})
    b = _run(30, 0.9, (27, 1, 0, 2))       # an older run without pose-by-pose agreement
    c = physics_summary.combine([("a", a), ("b", b)])
    assert c["methods"]["qd"]["grasps_labelled"] == 40
    assert c["methods"]["qd"]["precision"] == pytest.approx((5 + 27) / 40)
    assert c["agreement"]["grasps"] == 40 and c["agreement"]["agreement_rate"] == pytest.approx(34 / 40)
    assert c["pose_agreement"]["poses"] == 50 and c["pose_agreement"]["runs_with_poses"] == 1
    assert c["pose_agreement"]["agreement_rate"] == pytest.approx(35 / 50)
    assert c["trial_outcomes"] == {"held": 6} and c["starts_in_collision_by_part"] == {"palm_collision": 2}
    for name, r in (("a", a), ("b", b)):
        (tmp_path / f"{name}.json").write_text(json.dumps(r))
    out = tmp_path / "all.json"
    assert physics_report.main([str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--json", str(out),
                                "--plot", str(tmp_path / "all.png")]) == 0
    assert (json.loads(out.read_text())["agreement"]["grasps"] == 40
            and (tmp_path / "all.png").stat().st_size > 0)


def test_curves_pool_the_grasps_of_runs_that_list_them():
    a = _run(2, 0.5, (1, 1, 0, 0))
    a["methods"]["qd"].update(seconds=1.0, grasps=[{"score": 0.9, "physics": True},
                                                   {"score": 0.5, "physics": False}])
    b = _run(1, 1.0, (1, 0, 0, 0))
    b["methods"]["qd"].update(seconds=1.0, grasps=[{"score": 0.7, "physics": True}])
    cv = physics_summary.combine([("a", a), ("b", b)])["curves"]["qd"]
    assert cv["grasps"] == 3 and cv["runs"] == 2
    assert cv["precision"][:3] == [1.0, 1.0, pytest.approx(2 / 3)]   # thresholds 0.9, 0.7, 0.5
    assert cv["dps"][:3] == [0.5, 1.0, 1.5]                             # grasps per second over 2 s


def test_a_file_that_is_not_a_physics_result_is_refused(tmp_path, capsys):
    (tmp_path / "loop.json").write_text(json.dumps({"attempts": 3}))
    assert physics_report.main([str(tmp_path / "loop.json")]) == 2
    assert "not a physics_eval results JSON" in capsys.readouterr().err


def test_a_run_with_other_qd_params_is_its_own_method():
    a, b = _run(10, 0.5, (5, 5, 0, 0)), _run(10, 0.7, (7, 3, 0, 0))
    b["config"] = {"qd_params": {"standoff": 0.003, "n_samples": 500}}
    c = physics_summary.combine([("a", a), ("b", b)])
    assert set(c["methods"]) == {"qd", "qd (standoff=0.003)"}
    assert c["methods"]["qd (standoff=0.003)"]["precision"] == pytest.approx(0.7)


def test_compare_counts_equal_outcomes_of_the_grasps_both_runs_labelled(tmp_path, capsys):
    from stack.executor.tasks import ResultStore

    a, b = ResultStore(tmp_path / "a.jsonl"), ResultStore(tmp_path / "b.jsonl")
    for store, second in ((a, "held"), (b, "dropped")):
        store.add({"key": "g0", "ok": True, "result": {"label": True, "outcomes": ["held", second, "held"]}})
        store.add({"key": "g1", "ok": True, "result": {"label": False, "outcomes": ["dropped"] * 3}})
    a.add({"key": "only_a", "ok": True, "result": {"label": True, "outcomes": ["held"] * 3}})
    c = physics_summary.compare_stores(a.path, b.path)
    assert (c["grasps"], c["same_labels"], c["trials"], c["same_trial_outcomes"]) == (2, 2, 6, 5)
    assert [d["key"] for d in c["differing"]] == ["g0"]
    assert physics_report.main(["--compare", str(a.path), str(b.path)]) == 0
    assert "5 of 6 trial outcomes equal" in capsys.readouterr().out


def test_a_run_with_other_weights_is_its_own_method():
    a, b = _run(10, 0.5, (5, 5, 0, 0)), _run(10, 1.0, (10, 0, 0, 0))
    b["config"] = {"weights": {"folder": "models/qd_physics", "gc.pt": "abc"}}
    c = physics_summary.combine([("a", a), ("b", b)])
    assert set(c["methods"]) == {"qd", "qd (weights=qd_physics)"}


def test_precision_has_its_wilson_interval():
    lo, hi = physics_summary.wilson_interval(80, 100)
    assert lo == pytest.approx(0.7112, abs=1e-4) and hi == pytest.approx(0.8666, abs=1e-4)
    assert physics_summary.wilson_interval(0, 0) is None
    c = physics_summary.combine([("a", _run(10, 0.5, (5, 5, 0, 0)))])
    lo, hi = c["methods"]["qd"]["precision_ci95"]
    assert lo < 0.5 < hi


def test_failure_maps_are_summed_per_category_and_printed():
    a = _run(10, 0.5, (5, 5, 0, 0))
    a["methods"]["qd"]["failure_map"] = {"bowl": {"held": 3, "dropped": 2}, "box": {"held": 2, "dropped": 3}}
    b = _run(4, 0.5, (2, 2, 0, 0))
    b["methods"]["qd"]["failure_map"] = {"bowl": {"held": 2, "starts_in_collision": 2}}
    c = _run(2, 1.0, (2, 0, 0, 0))        # an older run without a failure map
    all3 = physics_summary.combine([("a", a), ("b", b), ("c", c)])
    t = all3["methods"]["qd"]
    assert t["failure_map"] == {"bowl": {"held": 5, "dropped": 2, "starts_in_collision": 2},
                                "box": {"held": 2, "dropped": 3}}
    assert t["failure_map_grasps"] == 14 and t["grasps_labelled"] == 16
    assert "(runs with a map: 14 grasps)" in physics_summary.format_summary(all3)
    text = physics_summary.format_summary(physics_summary.combine([("a", a), ("b", b)]))
    assert "failed: bowl dropped 2, starts_in_collision 2; box dropped 3\n" in text + "\n"


def test_failed_grasps_are_split_by_their_antipodal_label():
    a = _run(4, 0.25, (1, 1, 0, 2))
    a["methods"]["qd"].update(seconds=1.0, grasps=[
        {"score": 0.9, "physics": True, "antipodal": True, "category": "box"},
        {"score": 0.8, "physics": False, "antipodal": True, "category": "bowl"},
        {"score": 0.7, "physics": False, "antipodal": False, "category": "mug"},
        {"score": 0.6, "physics": False, "antipodal": False, "category": "mug"}])
    b = _run(1, 0.0, (0, 0, 0, 1))
    b["methods"]["qd"].update(seconds=1.0, grasps=[
        {"score": 0.5, "physics": False, "antipodal": False, "category": "bowl"}])
    c = physics_summary.combine([("a", a), ("b", b)])
    assert c["methods"]["qd"]["failed_by_antipodal"] == {"antipodal-": {"mug": 2, "bowl": 1},
                                                         "antipodal+": {"bowl": 1}}
    assert ("failed, by antipodal label: antipodal- mug 2, bowl 1; antipodal+ bowl 1"
            in physics_summary.format_summary(c))
