"""The isolated-object protocol (``python -m stack.run_isolated``) and the rounds that end on
an empty view."""
import json

import numpy as np
import pytest
import trimesh

from stack import run_isolated
from stack.evaluation import isolated
from stack.objects import make_object_set
from stack.objects.sets import DATA_STREAM, LOOP_STREAM
from stack.objects.sets import make_object_set as _mos
from systems import pick_loop


def test_box_has_lying_and_upright_configurations():
    box = trimesh.creation.box([0.04, 0.06, 0.10])
    configs = isolated.configurations(box, max_lying=3)
    labels = [label for label, _ in configs]
    assert labels[-1] == "upright" and 2 <= len(labels) <= 4
    ups = [R.T @ [0, 0, 1] for _, R in configs]           # which way is up, in the object frame
    for i in range(len(ups)):
        for j in range(i):
            assert ups[i] @ ups[j] < np.cos(np.radians(isolated.MIN_UP_ANGLE_DEG)) + 1e-9
    for _, R in configs:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert len(isolated.configurations(box, max_lying=1)) == 2


def test_sphere_has_only_its_upright_configuration():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    assert [label for label, _ in isolated.configurations(sphere)] == ["upright"]


def test_place_rests_on_the_table_near_its_centre():
    box = trimesh.creation.box([0.04, 0.06, 0.10])
    rng = np.random.default_rng(0)
    for _label, R in isolated.configurations(box):
        X = isolated.place(box, R, [0.5, 0.0], rng)
        v = box.vertices @ X[:3, :3].T + X[:3, 3]
        assert v[:, 2].min() == pytest.approx(0.001, abs=1e-9)
        assert np.all(np.abs(X[:2, 3] - [0.5, 0.0]) <= 0.03)


def test_the_loop_never_draws_the_training_instances():
    data = _mos("household", 5, 0, stream=DATA_STREAM)
    loop = _mos("household", 5, 0, stream=LOOP_STREAM)
    assert [o.category for o in data] == [o.category for o in loop]
    for a, b in zip(data, loop):
        assert not np.allclose(a.mesh.extents, b.mesh.extents)


@pytest.mark.slow
def test_isolated_run_writes_results(tmp_path):
    out = tmp_path / "iso.json"
    rc = run_isolated.main(["--objects", "1", "--max-lying", "1", "--rrd", "", "--results", str(out),
                            "--quiet"])
    assert rc == 0
    r = json.loads(out.read_text())
    assert r["protocol"] == "isolated" and r["configurations"] == len(r["rounds"]) >= 1
    assert {x["configuration"] for x in r["rounds"]} <= {"lying0", "upright"}
    assert sum(c["attempts"] for c in r["per_configuration"].values()) == r["attempts"]
    for x in r["rounds"]:
        assert x["objects"] == 1 and x["end_reason"]
        assert len(x["attempts"]) <= 2                     # the isolated scenario's limit


def _long_table_scene(tmp_path) -> str:
    """The shipped scene directives with a table top 1.4 m long in y instead of 0.7 m (its own
    copy of models/scene/table.sdf, the size changed), as a file:// URL."""
    from models import MODELS_DIR

    scene = MODELS_DIR / "scene"
    table = (scene / "table.sdf").read_text()
    assert table.count("<size>0.6 0.7 0.05</size>") == 2             # collision and visual
    (tmp_path / "long_table.sdf").write_text(table.replace("<size>0.6 0.7 0.05</size>",
                                                           "<size>0.6 1.4 0.05</size>"))
    directives = (scene / "table_scene.dmd.yaml").read_text()
    assert directives.count("package://qd_models/scene/table.sdf") == 1
    (tmp_path / "scene.dmd.yaml").write_text(directives.replace(
        "package://qd_models/scene/table.sdf", (tmp_path / "long_table.sdf").as_uri()))
    return (tmp_path / "scene.dmd.yaml").as_uri()


def _out_of_sight_round(tmp_path, search: bool):
    """A round on a 1.4 m long table with one object 0.6 m off the viewpoint's centre line,
    outside its image, with the search looks on or off."""
    from systems.scenario import load_scenario
    from systems.scene import table_top

    planner = f"{{max_empty_observations: 2, search_table: {str(search).lower()}}}"
    scenario = load_scenario(scenario_text=f"{{scene: {{directives: '{_long_table_scene(tmp_path)}'}}, "
                                           f"planner: {planner}}}")
    assert table_top(scenario).size_xy == (0.6, 1.4)
    obj = make_object_set("household", 1, 0)[0]
    _, R = isolated.configurations(obj.mesh)[0]
    X = isolated.place(obj.mesh, R, [0.5, 0.6], np.random.default_rng(0), max_offset=0.0)
    return obj, pick_loop.run_round(scenario, 0, 0, objects=[obj], X_WO=[X])


@pytest.mark.slow
def test_a_round_whose_objects_are_out_of_sight_ends_with_no_grasp(tmp_path):
    """Without the search looks the camera sees only the table (the object lies outside its
    view): each look finds no grasp and says why; after max_empty_observations looks the round
    ends, no attempt made."""
    obj, r = _out_of_sight_round(tmp_path, search=False)
    assert r["attempts"] == [] and r["end_reason"] == "no_grasp", r["end_reason"]
    assert len(r["empty_observations"]) == 2
    for e in r["empty_observations"]:
        assert e["reason"] == "no_grasp" and "above the table" in e["detail"], e
        assert e["view"] == "viewpoint"
    assert r["left_on_table"] == [obj.name]


@pytest.mark.slow
def test_a_search_look_finds_an_object_out_of_the_viewpoints_sight(tmp_path):
    """With the search looks (the default) the viewpoint's empty look is followed by looks over
    the strips of the table beyond its image; one of them sees the object, and it is picked."""
    obj, r = _out_of_sight_round(tmp_path, search=True)
    assert r["end_reason"] == "cleared", r["end_reason"]
    first = r["empty_observations"][0]
    assert first["view"] == "viewpoint" and "above the table" in first["detail"]
    assert r["attempts"][0]["searched"] and r["attempts"][0]["success"], r["attempts"][0]
    assert r["left_on_table"] == []
