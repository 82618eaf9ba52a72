"""What a plant is made of: the robot, the fixed scene, the clutter box and the objects.

Everything but the objects is a model file under ``models/``, loaded by a ``package://qd_models``
URL: the UR5 and the 2F-85 (``UR5_URL``, ``GRIPPER_URL``), the fixed scene (the scenario's
``scene.directives``, Drake model directives that add and weld the table, the robot's
pedestal and the floor) and the clutter box rig (``clutter.box_model``); see
``models/scene/README.md``. The objects are SDF files written for the round.

The table top's extent is read back from the loaded table model, never restated: the one
collision Box of the model instance named ``table`` and its pose in W give
:class:`TableTop` (:func:`read_table_top` for a plant at hand, :func:`table_top` for a
scenario).

Registration order matters for contact ordering (geometry ids): callers add the robot first,
then the scene (table < pedestal < floor, the order of the directives), then the clutter box,
then the objects.
"""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydrake.geometry import Box, CollisionFilterDeclaration, GeometrySet, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

import models
from stack.objects import write_sdf

if TYPE_CHECKING:  # only for the annotations: systems.scenario checks a scenario's scene with this module
    from systems.scenario import Scenario

UR5_URL = "package://qd_models/ur5/ur5.urdf"
GRIPPER_URL = "package://qd_models/robotiq_2f85/robotiq_2f85.sdf"
GRIPPER_JOINT = "left_finger_joint"
# The model instance of the scene directives whose collision Box is the table top.
TABLE_MODEL = "table"
# The clutter box model's frame that is welded to the table top's centre, the box body, and
# the names of its bottom and walls (box_inner_size reads the inner size from them).
BOX_RIG_BASE = "rig_base"
BOX_BODY = "dump_box"
BOX_PIECES = ("bottom", "wall_xp", "wall_xn", "wall_yp", "wall_yn")


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves ``package://qd_models``."""
    parser = Parser(plant)
    models.add_to_package_map(parser.package_map())
    return parser


def resolve_url(url: str) -> Path:
    """The file a ``package://qd_models/...`` (or ``file://``) URL names; raises
    RuntimeError (Drake's message) when it cannot be resolved."""
    parser = make_parser(MultibodyPlant(0.0))
    return Path(parser.package_map().ResolveUrl(url))


def add_robot(plant: MultibodyPlant, parser: Parser | None = None):
    """The UR5 with its base_link welded at W's origin, the 2F-85 welded to its flange
    (tool0 = robotiq_base). Returns (ur5, gripper) model instances."""
    parser = parser or make_parser(plant)
    (ur5,) = parser.AddModels(url=UR5_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", ur5))
    (gripper,) = parser.AddModels(url=GRIPPER_URL)
    plant.WeldFrames(plant.GetFrameByName("tool0", ur5),
                     plant.GetFrameByName("robotiq_base", gripper))
    return ur5, gripper


def add_scene(plant: MultibodyPlant, scenario: Scenario, parser: Parser | None = None) -> list:
    """The fixed scene: the scenario's model directives (``scene.directives``; by default
    the table, the pedestal and the floor, each welded to the world). Returns the model
    instances they added, in order."""
    parser = parser or make_parser(plant)
    return list(parser.AddModels(url=scenario.scene.directives))


def add_clutter_box(plant: MultibodyPlant, scenario: Scenario, parser: Parser | None = None):
    """The clutter box rig (``clutter.box_model``), its ``rig_base`` welded to the table top's
    centre, so that the slide's zero puts the box centre on the table top above the table
    centre. Returns its model instance."""
    parser = parser or make_parser(plant)
    (box,) = parser.AddModels(url=scenario.clutter.box_model)
    top = table_top(scenario)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BOX_RIG_BASE, box),
                     RigidTransform([top.center_xy[0], top.center_xy[1], top.z]))
    return box


def add_objects(plant: MultibodyPlant, objects, scenario: Scenario, sdf_dir: Path) -> list:
    """Adds each ObjectModel as a free body; returns their bodies, in order."""
    bodies = []
    if not objects:
        return bodies
    parser = make_parser(plant)
    o = scenario.objects
    for obj in objects:
        sdf = write_sdf(obj, sdf_dir, friction=o.friction, hydroelastic=o.hydroelastic,
                        hydroelastic_modulus=o.hydroelastic_modulus, contact_vertices=o.contact_vertices)
        (instance,) = parser.AddModels(str(sdf))
        body_indices = plant.GetBodyIndices(instance)
        bodies.append(plant.get_body(body_indices[0]))
    return bodies


def filter_gripper_wrist_collisions(plant, scene_graph, ur5, gripper, context=None) -> None:
    """The gripper is bolted to the flange: its geometry may touch the wrist links by design,
    so collisions between the gripper and the three wrist links are filtered out."""
    wrist = GeometrySet()
    for name in ("wrist_1_link", "wrist_2_link", "wrist_3_link"):
        wrist.Add(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name, ur5)))
    hand = GeometrySet()
    for b in plant.GetBodyIndices(gripper):
        hand.Add(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    manager = (scene_graph.collision_filter_manager() if context is None
               else scene_graph.collision_filter_manager(context))
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(wrist, hand))


@dataclasses.dataclass(frozen=True)
class TableTop:
    """The table top as the loaded table model has it: an axis-aligned rectangle
    ``center_xy +- size_xy / 2`` in the plane z = ``z`` of W (0: W's origin is on the top)."""

    center_xy: tuple[float, float]
    size_xy: tuple[float, float]
    z: float


def _collision_geometries(plant, instance) -> list:
    return [gid for b in plant.GetBodyIndices(instance)
            for gid in plant.GetCollisionGeometriesForBody(plant.get_body(b))]


def read_table_top(plant: MultibodyPlant, scene_graph: SceneGraph, plant_context=None) -> TableTop:
    """The extent of the table top in a finalized plant: the one collision Box of the model
    instance ``table`` (its top face), from the box's size and its pose in W.

    Raises ValueError when the plant has no such model, the model has not exactly one
    collision geometry, it is not a Box, its body is not welded to the world, or the box is
    turned (the stack's on-table tests are axis-aligned)."""
    if not plant.HasModelInstanceNamed(TABLE_MODEL):
        raise ValueError(f"the scene has no model instance named {TABLE_MODEL!r} (the table); "
                         f"its directives must add one (see models/scene/README.md)")
    instance = plant.GetModelInstanceByName(TABLE_MODEL)
    inspector = scene_graph.model_inspector()
    geometries = _collision_geometries(plant, instance)
    if len(geometries) != 1 or not isinstance(inspector.GetShape(geometries[0]), Box):
        raise ValueError(f"model {TABLE_MODEL!r}: the table needs exactly one collision "
                         f"geometry, a Box (its top); it has "
                         f"{[type(inspector.GetShape(g)).__name__ for g in geometries]}")
    (gid,) = geometries
    box = inspector.GetShape(gid)
    body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
    if not plant.IsAnchored(body):
        raise ValueError(f"model {TABLE_MODEL!r}: the table's body {body.name()!r} must be welded "
                         f"to the world (add_weld in the scene directives)")
    context = plant_context if plant_context is not None else plant.CreateDefaultContext()
    X_WG = plant.EvalBodyPoseInWorld(context, body) @ inspector.GetPoseInFrame(gid)
    if not np.array_equal(X_WG.rotation().matrix(), np.eye(3)):
        raise ValueError(f"model {TABLE_MODEL!r}: the table top's box must be axis-aligned in W "
                         f"(not turned); R_WG =\n{X_WG.rotation().matrix()}")
    p = X_WG.translation()
    return TableTop(center_xy=(float(p[0]), float(p[1])),
                    size_xy=(float(box.width()), float(box.depth())),
                    z=float(p[2] + 0.5 * box.height()))


@functools.cache
def _table_top_of(directives: str) -> TableTop:
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    make_parser(plant).AddModels(url=directives)
    plant.Finalize()
    return read_table_top(plant, scene_graph)


def table_top(scenario: Scenario) -> TableTop:
    """The table top of the scenario's scene, read from its table model (loaded once per
    directives URL; the same numbers as a station's ``Station.table``)."""
    return _table_top_of(scenario.scene.directives)


def box_inner_size(plant: MultibodyPlant, scene_graph: SceneGraph, box_instance) -> tuple:
    """The inner size (x, y, depth) of the clutter box model: the gaps between the inner
    faces of wall_xn and wall_xp, and of wall_yn and wall_yp, and the height from the
    bottom's top face to the top of the walls, in the box body's frame."""
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName(BOX_BODY, box_instance)
    pieces = {}
    for gid in plant.GetCollisionGeometriesForBody(body):
        name = inspector.GetName(gid).split("::")[-1]
        if name in BOX_PIECES:
            shape = inspector.GetShape(gid)
            if not isinstance(shape, Box):
                raise ValueError(f"clutter box: {name} must be a Box, is {type(shape).__name__}")
            X_BG = inspector.GetPoseInFrame(gid)
            if not np.array_equal(X_BG.rotation().matrix(), np.eye(3)):
                raise ValueError(f"clutter box: {name} must not be turned in {BOX_BODY}'s frame")
            pieces[name] = (X_BG.translation(), np.array([shape.width(), shape.depth(), shape.height()]))
    missing = [n for n in BOX_PIECES if n not in pieces]
    if missing:
        raise ValueError(f"clutter box: body {BOX_BODY} has no collision geometry named {missing}")

    def face(name, axis, side):  # coordinate of a piece's face along axis, side +1 or -1
        p, size = pieces[name]
        return p[axis] + side * 0.5 * size[axis]

    sx = face("wall_xp", 0, -1) - face("wall_xn", 0, +1)
    sy = face("wall_yp", 1, -1) - face("wall_yn", 1, +1)
    depth = face("wall_xp", 2, +1) - face("bottom", 2, +1)
    return float(sx), float(sy), float(depth)
