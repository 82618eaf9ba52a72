"""The model files under models/ (in the spirit of MuJoCo Menagerie's model tests): every one
parses in Drake, the scene files load without a warning, and what the stack reads back from
them (the table top, the clutter box's inner size) is what their geometry is."""
import logging

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

import models
from models import MODELS_DIR
from systems.scenario import Scenario, ScenarioError, load_scenario
from systems.scene import (
    BOX_BODY,
    TABLE_MODEL,
    add_clutter_box,
    add_scene,
    box_inner_size,
    make_parser,
    read_table_top,
    table_top,
)

MODEL_FILES = sorted(p for pattern in ("**/*.sdf", "**/*.urdf", "**/*.dmd.yaml")
                     for p in MODELS_DIR.glob(pattern))
SCENE_FILES = sorted((MODELS_DIR / "scene").glob("*.sdf")) + sorted((MODELS_DIR / "scene").glob("*.dmd.yaml"))


def _strict_parser(plant) -> Parser:
    parser = Parser(plant)
    models.add_to_package_map(parser.package_map())
    parser.SetStrictParsing()  # a parser warning is an error
    return parser


def _drake_warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "drake" and r.levelno >= logging.WARNING]


def test_the_model_files_are_found():
    names = {p.relative_to(MODELS_DIR).as_posix() for p in MODEL_FILES}
    assert {"ur5/ur5.urdf", "robotiq_2f85/robotiq_2f85.sdf", "scene/table.sdf", "scene/pedestal.sdf",
            "scene/floor.sdf", "scene/clutter_box.sdf", "scene/table_scene.dmd.yaml"} <= names


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.relative_to(MODELS_DIR).as_posix())
def test_every_model_file_parses_in_drake(path):
    plant = MultibodyPlant(0.004)
    scene_graph = SceneGraph()  # kept alive: the plant only points at it
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    instances = _strict_parser(plant).AddModels(str(path))
    assert instances, f"{path} added no model"
    plant.Finalize()
    assert plant.num_bodies() > 1


def test_a_model_warning_would_be_seen(caplog):
    """The no-warning check below can fail: a model Drake warns about shows up in caplog."""
    urdf = ('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
            '<parent link="a"/><child link="b"/><axis xyz="1 0 0"/>'
            '<limit effort="1" velocity="1" lower="-1" upper="1"/><dynamics friction="2"/></joint></robot>')
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(urdf, "urdf")
    assert any("friction" in w for w in _drake_warnings(caplog))


@pytest.mark.parametrize("path", SCENE_FILES, ids=lambda p: p.name)
def test_scene_files_load_without_a_warning(path, caplog):
    """Each scene file in a plant like the station's (SAP, hydroelastic with fallback), through
    to a simulation context: no warning from the parser, the plant or SceneGraph."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.004, discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback"), builder)
    parser = Parser(plant)
    models.add_to_package_map(parser.package_map())
    parser.AddModels(str(path))
    plant.Finalize()
    builder.Build().CreateDefaultContext()
    assert _drake_warnings(caplog) == []


def _scene_diagram(scenario, with_box=False):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.004), builder)
    parser = make_parser(plant)
    add_scene(plant, scenario, parser)
    box = add_clutter_box(plant, scenario, parser) if with_box else None
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    return plant, scene_graph, box, query


def _distance_to(query, gid, p):
    (d,) = [r.distance for r in query.ComputeSignedDistanceToPoint(np.asarray(p, float), 1.0)
            if r.id_G == gid]
    return d


def test_table_top_agrees_with_the_table_models_geometry():
    """Signed distances from the loaded table geometry: the claimed corners lie on the top's
    edges, points 1 mm above the top or 1 mm beyond its sides are 1 mm away."""
    scenario = Scenario()
    plant, scene_graph, _, query = _scene_diagram(scenario)
    top = table_top(scenario)
    assert read_table_top(plant, scene_graph) == top
    instance = plant.GetModelInstanceByName(TABLE_MODEL)
    (gid,) = plant.GetCollisionGeometriesForBody(plant.get_body(plant.GetBodyIndices(instance)[0]))
    c, h, z = np.array(top.center_xy), 0.5 * np.array(top.size_xy), top.z
    for sx in (-1, 1):
        for sy in (-1, 1):
            corner = [c[0] + sx * h[0], c[1] + sy * h[1], z]
            assert abs(_distance_to(query, gid, corner)) < 1e-12
    assert _distance_to(query, gid, [c[0], c[1], z + 1e-3]) == pytest.approx(1e-3, abs=1e-12)
    assert _distance_to(query, gid, [c[0], c[1], z - 1e-3]) < 0  # inside the slab
    for axis in (0, 1):
        for side in (-1, 1):
            p = [c[0], c[1], z - 0.01]
            p[axis] += side * (h[axis] + 1e-3)
            assert _distance_to(query, gid, p) == pytest.approx(1e-3, abs=1e-12)


def test_box_inner_size_agrees_with_the_box_models_geometry():
    """With the rig at its zero (the box frame on the table top's centre, opening up), the
    inner faces are where box_inner_size says: on each wall's inner face, on the bottom's top,
    at the walls' top edge."""
    scenario = Scenario()
    plant, scene_graph, box, query = _scene_diagram(scenario, with_box=True)
    sx, sy, depth = box_inner_size(plant, scene_graph, box)
    inspector = scene_graph.model_inspector()
    ids = {inspector.GetName(g).split("::")[-1]: g
           for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(BOX_BODY, box))}
    top = table_top(scenario)
    o = np.array([top.center_xy[0], top.center_xy[1], top.z])  # the box centre at the slide's zero
    on = {"wall_xp": [0.5 * sx, 0, 0], "wall_xn": [-0.5 * sx, 0, 0], "wall_yp": [0, 0.5 * sy, 0],
          "wall_yn": [0, -0.5 * sy, 0], "bottom": [0, 0, -0.5 * depth]}
    for name, p in on.items():
        assert abs(_distance_to(query, ids[name], o + p)) < 1e-12, name
    rim = o + [0.5 * sx, 0, 0.5 * depth]
    assert abs(_distance_to(query, ids["wall_xp"], rim)) < 1e-12
    assert _distance_to(query, ids["wall_xp"], rim + [0, 0, 1e-3]) == pytest.approx(1e-3, abs=1e-12)


def _write_scene(tmp_path, size_xy, center_xy=None) -> str:
    """A copy of the shipped scene directives whose table has another top (and centre)."""
    scene = MODELS_DIR / "scene"
    sdf = (scene / "table.sdf").read_text()
    assert sdf.count("<size>0.6 0.7 0.05</size>") == 2
    table = tmp_path / "table.sdf"
    table.write_text(sdf.replace("<size>0.6 0.7 0.05</size>", f"<size>{size_xy[0]} {size_xy[1]} 0.05</size>"))
    dmd = (scene / "table_scene.dmd.yaml").read_text().replace("package://qd_models/scene/table.sdf",
                                                               table.as_uri())
    if center_xy is not None:
        dmd = dmd.replace("translation: [0.5, 0.0, 0.0]",
                          f"translation: [{center_xy[0]}, {center_xy[1]}, 0.0]")
    path = tmp_path / "scene.dmd.yaml"
    path.write_text(dmd)
    return path.as_uri()


def test_a_scenario_names_its_own_table(tmp_path):
    url = _write_scene(tmp_path, (0.8, 1.2), center_xy=(0.55, 0.1))
    scenario = load_scenario(scenario_text=f"{{scene: {{directives: '{url}'}}}}")
    assert table_top(scenario) == type(table_top(scenario))(center_xy=(0.55, 0.1), size_xy=(0.8, 1.2), z=0.0)
    plant, scene_graph, _, _ = _scene_diagram(scenario)
    assert read_table_top(plant, scene_graph) == table_top(scenario)


def test_a_table_top_off_the_plane_z0_is_refused(tmp_path):
    scene = MODELS_DIR / "scene"
    dmd = (scene / "table_scene.dmd.yaml").read_text()
    assert dmd.count("translation: [0.5, 0.0, 0.0]") == 1
    path = tmp_path / "raised.dmd.yaml"
    path.write_text(dmd.replace("translation: [0.5, 0.0, 0.0]", "translation: [0.5, 0.0, 0.1]"))
    with pytest.raises(ScenarioError, match="z = 0"):
        load_scenario(scenario_text=f"{{scene: {{directives: '{path.as_uri()}'}}}}")


def test_old_table_and_box_keys_name_the_model_file_to_edit():
    with pytest.raises(ScenarioError, match=r"table\.size_xy.*models/scene/table\.sdf"):
        load_scenario(scenario_text="{table: {size_xy: [0.6, 1.4]}}")
    with pytest.raises(ScenarioError, match=r"table\.height.*table_scene\.dmd\.yaml"):
        load_scenario(scenario_text="{table: {height: 0.8}}")
    with pytest.raises(ScenarioError, match=r"clutter\.box_inner_size.*models/scene/clutter_box\.sdf"):
        load_scenario(scenario_text="{clutter: {box_inner_size: [0.3, 0.3, 0.2]}}")
    with pytest.raises(ScenarioError, match="scene.directives"):
        load_scenario(scenario_text="{scene: {directives: 'package://qd_models/scene/no_such.dmd.yaml'}}")
    with pytest.raises(ScenarioError, match="direktives"):
        load_scenario(scenario_text="{scene: {direktives: x}}")


def test_old_keys_in_a_scenario_file_are_named(tmp_path):
    f = tmp_path / "old.yaml"
    f.write_text("default:\n  table:\n    center_xy: [0.5, 0.0]\n")
    with pytest.raises(ScenarioError,
                       match=r"old\.yaml \[default\].*table\.center_xy.*table_scene\.dmd\.yaml"):
        load_scenario(filename=f)


def test_the_scene_is_registered_after_the_robot_and_before_the_objects():
    """Contact ordering follows geometry ids: robot < table < pedestal < floor < objects."""
    from stack.objects import make_object_set
    from systems.station import MakeStation

    station = MakeStation(Scenario(), make_object_set("household", 1, 0))
    plant = station.plant

    def ids(instance):
        return [g.get_value() for b in plant.GetBodyIndices(instance)
                for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]

    robot = ids(station.ur5) + ids(station.gripper)
    table, pedestal, floor = (ids(plant.GetModelInstanceByName(n)) for n in ("table", "pedestal", "floor"))
    objects = [g.get_value() for g in plant.GetCollisionGeometriesForBody(station.object_bodies[0])]
    assert max(robot) < min(table) <= max(table) < min(pedestal) <= max(pedestal) < min(floor)
    assert max(floor) < min(objects)
