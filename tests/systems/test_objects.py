"""Procedural objects, user meshes and their Drake models (stack.objects)."""
from __future__ import annotations

import time

import numpy as np
import pytest
import trimesh

from stack.objects import (
    BBBCM_CATEGORIES,
    CATEGORIES,
    CONCAVE_CATEGORIES,
    DEFAULT_DENSITY,
    MASS_RANGE,
    MAX_CONVEX_PIECES,
    MAX_PIECE_VERTICES,
    MeshError,
    cache_dir,
    horizontal_min_width,
    load_mesh_dir,
    load_mesh_file,
    make_object,
    make_object_set,
    mesh_digest,
    object_sdf_string,
    object_set_names,
    write_sdf,
)

SEEDS = (0, 1, 2, 3)


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Every test writes CoACD results into its own cache, never the user's."""
    monkeypatch.setenv("QD_CACHE_DIR", str(tmp_path_factory.mktemp("qd_cache")))


def _distance_outside_pieces(pieces, points):
    """For each point, how far it lies outside the nearest convex piece (0 inside), metres."""
    outside = []
    for piece in pieces:
        offsets = np.einsum("ij,ij->i", piece.face_normals, piece.triangles[:, 0])
        outside.append(np.maximum((points @ piece.face_normals.T - offsets).max(axis=1), 0.0))
    return np.min(outside, axis=0)


# --------------------------------------------------------------------------------------------
# Procedural objects


@pytest.mark.parametrize("category", CATEGORIES)
def test_every_category_is_a_watertight_graspable_solid(category):
    for seed in SEEDS:
        obj = make_object(category, np.random.default_rng(seed))
        mesh = obj.mesh
        what = f"{category} seed {seed} ({obj.dimensions})"
        assert obj.category == category and obj.name == category and obj.source == f"procedural:{category}"
        assert mesh.is_watertight and mesh.is_winding_consistent, f"{what}: mesh not watertight"
        assert mesh.volume > 0.0, f"{what}: volume {mesh.volume}"
        np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-9, err_msg=f"{what}: origin is not the COM")
        assert len(mesh.faces) <= 3000, f"{what}: {len(mesh.faces)} faces"
        height = mesh.extents[2]
        assert 0.02 <= height <= 0.20, f"{what}: height {height:.3f} m outside 2-20 cm"
        obb_extents = mesh.bounding_box_oriented.primitive.extents
        assert obb_extents.min() >= 0.015, f"{what}: thinnest extent {obb_extents.min():.3f} m < 15 mm"
        width = horizontal_min_width(mesh)
        if category == "bowl":  # grasped by the rim
            assert obj.dimensions["wall_thickness"] < 0.085 and width <= 0.15 + 1e-6, what
        else:
            assert width <= 0.075 + 1e-6, f"{what}: narrowest horizontal width {width * 1000:.1f} mm > 75 mm"
        if category == "torus":
            assert obj.dimensions["hole_diameter"] >= 0.02 - 1e-9, what


def test_same_seed_same_bytes_other_seed_other_mesh():
    for category in CATEGORIES:
        a = make_object(category, np.random.default_rng(5))
        b = make_object(category, np.random.default_rng(5))
        c = make_object(category, np.random.default_rng(6))
        assert mesh_digest(a.mesh) == mesh_digest(b.mesh), f"{category}: same seed, different mesh"
        assert ([mesh_digest(p) for p in a.convex_pieces]
                == [mesh_digest(p) for p in b.convex_pieces]), category
        assert a.mass == b.mass and np.array_equal(a.inertia, b.inertia), category
        assert mesh_digest(a.mesh) != mesh_digest(c.mesh), f"{category}: seeds 5 and 6 gave the same mesh"
    assert (mesh_digest(make_object("mug", 5).mesh)
            == mesh_digest(make_object("mug", np.random.default_rng(5)).mesh))


@pytest.mark.parametrize("category", CATEGORIES)
def test_mass_and_inertia_are_those_of_the_uniform_solid(category):
    obj = make_object(category, np.random.default_rng(11))
    volume = obj.mesh.volume
    expected_mass = np.clip(volume * DEFAULT_DENSITY, *MASS_RANGE)
    np.testing.assert_allclose(obj.mass, expected_mass, rtol=1e-12)
    np.testing.assert_allclose(obj.inertia, obj.inertia.T, atol=1e-15)
    np.testing.assert_allclose(obj.inertia, obj.mesh.moment_inertia * obj.mass / volume,
                               rtol=1e-9, atol=1e-15)
    principal = np.linalg.eigvalsh(obj.inertia)
    assert principal.min() > 0.0, f"{category}: inertia not positive definite: {principal}"
    a, b, c = principal
    assert a + b >= c * (1 - 1e-9), (f"{category}: principal moments {principal} "
                                     "violate the triangle inequality")
    heavier = obj.with_mass(0.5)
    np.testing.assert_allclose(heavier.inertia, obj.inertia * 0.5 / obj.mass, rtol=1e-12)


@pytest.mark.parametrize("category", CATEGORIES)
def test_convex_pieces_are_small_convex_and_cover_the_object(category):
    for seed in (0, 1):
        obj = make_object(category, np.random.default_rng(seed))
        pieces = obj.convex_pieces
        what = f"{category} seed {seed}"
        expected_count = (2, MAX_CONVEX_PIECES) if category in CONCAVE_CATEGORIES else (1, 1)
        assert expected_count[0] <= len(pieces) <= expected_count[1], f"{what}: {len(pieces)} pieces"
        for piece in pieces:
            assert piece.is_convex and piece.is_watertight and piece.volume > 0.0, what
            assert len(piece.vertices) <= MAX_PIECE_VERTICES, (
                f"{what}: piece with {len(piece.vertices)} vertices")
        ratio = sum(p.volume for p in pieces) / obj.mesh.volume
        assert 0.9 <= ratio <= 1.5, f"{what}: pieces hold {ratio:.2f} x the object's volume"
        surface, _ = trimesh.sample.sample_surface_even(obj.mesh, 1500, seed=0)
        gap = _distance_outside_pieces(pieces, surface).max()
        assert gap < 0.0015, f"{what}: surface up to {gap * 1000:.2f} mm outside every piece"


def test_coacd_decomposition_is_cached():
    obj_cold = make_object("torus", np.random.default_rng(0), decomposition="coacd")
    assert 2 <= len(obj_cold.convex_pieces) <= MAX_CONVEX_PIECES
    assert all(p.is_convex and len(p.vertices) <= MAX_PIECE_VERTICES for p in obj_cold.convex_pieces)
    assert len(list(cache_dir().glob("*.npz"))) == 1, "no cache entry written"
    start = time.perf_counter()
    obj_warm = make_object("torus", np.random.default_rng(0), decomposition="coacd")
    assert time.perf_counter() - start < 0.5, "the cached decomposition was recomputed"
    for a, b in zip(obj_cold.convex_pieces, obj_warm.convex_pieces, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)


def test_unknown_category_and_decomposition_are_errors():
    with pytest.raises(ValueError, match="known: box"):
        make_object("teapot", np.random.default_rng(0))
    with pytest.raises(ValueError, match="decomposition"):
        make_object("box", np.random.default_rng(0), decomposition="vhacd")


# --------------------------------------------------------------------------------------------
# Object sets


def test_named_sets_are_seeded_unique_and_independent_of_count():
    assert object_set_names() == ["household", "bbbcm", "wide"]
    household = make_object_set("household", len(CATEGORIES), seed=0)
    assert sorted(o.category for o in household) == sorted(CATEGORIES), (
        "a full household set repeats a category")
    names = [o.name for o in household]
    assert len(set(names)) == len(names) and names[3] == f"obj03_{household[3].category}"
    first = make_object_set("household", 3, seed=0)
    assert [mesh_digest(o.mesh) for o in first] == [mesh_digest(o.mesh) for o in household[:3]]
    assert [o.category for o in make_object_set("household", 3, seed=1)] != [o.category for o in first]
    bbbcm = make_object_set("bbbcm", 7, seed=4)
    assert {o.category for o in bbbcm} <= set(BBBCM_CATEGORIES) and len({o.category for o in bbbcm}) == 5
    assert make_object_set("bbbcm", 0, seed=0) == []


def test_unknown_set_name_lists_the_named_sets(tmp_path):
    with pytest.raises(ValueError, match="household, bbbcm"):
        make_object_set(str(tmp_path / "no_such_set"), 3, seed=0)
    with pytest.raises(ValueError, match="count"):
        make_object_set("household", -1, seed=0)


def test_a_directory_is_a_set(tmp_path):
    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(tmp_path / "brick.stl")
    trimesh.creation.cylinder(radius=0.03, height=0.1).export(tmp_path / "tin_2.obj")
    objects = make_object_set(tmp_path, 5, seed=0)
    assert len(objects) == 5 and {o.category for o in objects} == {"brick", "tin"}
    assert len({o.name for o in objects}) == 5 and objects[0].name.startswith("obj00_")


# --------------------------------------------------------------------------------------------
# Drake models


@pytest.mark.parametrize("hydroelastic", ["rigid", "compliant", "none"])
def test_write_sdf_loads_in_drake_with_the_right_mass(tmp_path, hydroelastic):
    from pydrake.geometry import Role
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.001)
    objects = make_object_set("household", 15, seed=2)[:4] + [make_object("mug", 1, name="obj99_mug")]
    for obj in objects:
        sdf_path = write_sdf(obj, tmp_path, friction=0.6, hydroelastic=hydroelastic, hydroelastic_modulus=2e6)
        assert sdf_path == tmp_path / f"{obj.name}.sdf"
        (instance,) = Parser(plant).AddModels(str(sdf_path))
        assert plant.GetModelInstanceName(instance) == obj.name
        body = plant.GetBodyByName(obj.name, instance)
        spatial = body.default_spatial_inertia()
        np.testing.assert_allclose(body.default_mass(), obj.mass, rtol=1e-12, err_msg=obj.name)
        np.testing.assert_allclose(spatial.get_com(), 0.0, atol=1e-15)
        np.testing.assert_allclose(spatial.CalcRotationalInertia().CopyToFullMatrix3(), obj.inertia,
                                   rtol=1e-9, atol=1e-15)
        inspector = scene_graph.model_inspector()
        frame = plant.GetBodyFrameIdOrThrow(body.index())
        collisions = inspector.GetGeometries(frame, Role.kProximity)
        assert len(collisions) == len(obj.convex_pieces), obj.name
        assert len(inspector.GetGeometries(frame, Role.kPerception)) == 1
        props = inspector.GetProximityProperties(collisions[0])
        assert props.GetProperty("material", "coulomb_friction").dynamic_friction() == 0.6
        if hydroelastic == "compliant":
            assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == 2e6
        if hydroelastic == "none":
            assert not props.HasGroup("hydroelastic")
    plant.Finalize()
    assert plant.num_model_instances() == 2 + len(objects)


def test_sdf_options_are_checked():
    obj = make_object("box", 0)
    with pytest.raises(ValueError, match="hydroelastic"):
        object_sdf_string(obj, visual_uri="a.obj", collision_uris=["b.obj"], hydroelastic="soft")
    with pytest.raises(ValueError, match="collision URIs"):
        object_sdf_string(obj, visual_uri="a.obj", collision_uris=[])
    text = object_sdf_string(obj, visual_uri="/abs/a.obj", collision_uris=["b.obj"], hydroelastic="rigid")
    assert ("<drake:declare_convex/>" in text and "<drake:rigid_hydroelastic/>" in text
            and "/abs/a.obj" in text)


def test_contact_vertices_thins_the_collision_pieces_only(tmp_path):
    obj = make_object("can", 0)  # a 64-vertex hull
    assert max(len(p.vertices) for p in obj.convex_pieces) > 24
    kept = write_sdf(obj, tmp_path / "kept")
    thin = write_sdf(obj, tmp_path / "thin", contact_vertices=24)
    piece = trimesh.load(thin.parent / f"{obj.name}_convex_00.obj", process=False)
    assert len(np.unique(piece.vertices, axis=0)) <= 24
    full = trimesh.load(kept.parent / f"{obj.name}_convex_00.obj", process=False)
    assert len(np.unique(full.vertices, axis=0)) == len(obj.convex_pieces[0].vertices)
    # the thinned hull's corners are corners of the full one (it lies inside), and the visual
    # mesh is the object's
    gaps = np.linalg.norm(piece.vertices[:, None, :] - full.vertices[None, :, :], axis=2).min(axis=1)
    assert gaps.max() < 1e-8
    assert ((thin.parent / f"{obj.name}_visual.obj").read_bytes()
            == (kept.parent / f"{obj.name}_visual.obj").read_bytes())
    with pytest.raises(ValueError, match="contact_vertices"):
        write_sdf(obj, tmp_path / "bad", contact_vertices=3)


# --------------------------------------------------------------------------------------------
# User meshes


def _open_cup(path):
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24)
    keep = cylinder.face_normals[:, 2] < 0.5  # no top: an open surface with a 24-edge hole
    trimesh.Trimesh(cylinder.vertices, cylinder.faces[keep]).export(path)


def _nan_box(path):
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    vertices = box.vertices.copy()
    vertices[0, 0] = np.nan
    lines = ([f"v {x} {y} {z}" for x, y, z in vertices]
             + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces])
    path.write_text("\n".join(lines) + "\n")


def test_a_good_box_is_accepted(tmp_path):
    path = tmp_path / "Crate_02.stl"
    trimesh.creation.box(extents=(0.05, 0.06, 0.10)).export(path)
    obj = load_mesh_file(path)
    assert obj.category == "crate" and obj.name == "Crate_02" and obj.source == str(path)
    assert obj.mesh.is_watertight and len(obj.convex_pieces) == 1
    np.testing.assert_allclose(obj.mesh.center_mass, 0.0, atol=1e-9)
    np.testing.assert_allclose(obj.mass, np.clip(0.05 * 0.06 * 0.10 * DEFAULT_DENSITY, *MASS_RANGE),
                               rtol=1e-6)
    np.testing.assert_allclose(sorted(obj.mesh.extents), [0.05, 0.06, 0.10], rtol=1e-6)


def test_small_holes_are_repaired(tmp_path):
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    trimesh.Trimesh(box.vertices, box.faces[1:]).export(tmp_path / "chipped.stl")  # one triangle missing
    obj = load_mesh_file(tmp_path / "chipped.stl")
    assert obj.mesh.is_watertight
    np.testing.assert_allclose(obj.volume, 0.05**3, rtol=1e-6)


@pytest.mark.parametrize(
    "make, reason",
    [
        (_open_cup, "not watertight after repair"),
        (lambda p: trimesh.creation.box(extents=(0.2, 0.2, 0.05)).export(p),
         "too big for the gripper: smallest width 200 mm > 85 mm"),
        (lambda p: trimesh.creation.box(extents=(50, 60, 100)).export(p), "probably in millimetres"),
        (lambda p: trimesh.creation.box(extents=(0.002, 0.003, 0.004)).export(p), "too small"),
        (_nan_box, "NaN"),
        (lambda p: p.write_bytes(b""), "empty"),
    ],
    ids=["open", "too_big", "millimetres", "too_small", "nan", "empty"],
)
def test_bad_meshes_are_rejected_with_a_reason(tmp_path, make, reason):
    path = tmp_path / ("bad.obj" if make is _nan_box else "bad.stl")
    make(path)
    with pytest.raises(MeshError, match=reason) as info:
        load_mesh_file(path)
    assert info.value.path == str(path) and isinstance(info.value, ValueError)


def test_target_max_extent_rescales_instead_of_rejecting(tmp_path):
    trimesh.creation.box(extents=(50, 60, 100)).export(tmp_path / "box_mm.ply")
    obj = load_mesh_file(tmp_path / "box_mm.ply", target_max_extent=0.1)
    np.testing.assert_allclose(sorted(obj.mesh.extents), [0.05, 0.06, 0.10], rtol=1e-6)


def test_a_concave_user_mesh_gets_cached_coacd_pieces(tmp_path):
    ell = trimesh.boolean.union(
        [trimesh.creation.box(extents=(0.08, 0.03, 0.03),
                              transform=trimesh.transformations.translation_matrix((0.04, 0.015, 0.015))),
         trimesh.creation.box(extents=(0.03, 0.08, 0.03),
                              transform=trimesh.transformations.translation_matrix((0.015, 0.04, 0.015)))],
        engine="manifold",
    )
    ell.export(tmp_path / "ell.stl")
    start = time.perf_counter()
    cold = load_mesh_file(tmp_path / "ell.stl")
    cold_s = time.perf_counter() - start
    assert 2 <= len(cold.convex_pieces) <= MAX_CONVEX_PIECES
    ratio = sum(p.volume for p in cold.convex_pieces) / cold.volume
    assert 0.9 <= ratio <= 1.3, f"CoACD pieces hold {ratio:.2f} x an L-shape's volume"
    start = time.perf_counter()
    warm = load_mesh_file(tmp_path / "ell.stl")
    assert time.perf_counter() - start < max(0.5, cold_s / 2), "the cached decomposition was recomputed"
    assert len(warm.convex_pieces) == len(cold.convex_pieces)


def test_load_mesh_dir_sorts_accepted_from_rejected(tmp_path):
    (tmp_path / "mugs").mkdir()
    trimesh.creation.box(extents=(0.05, 0.06, 0.1)).export(tmp_path / "good_box.stl")
    trimesh.creation.icosphere(subdivisions=2, radius=0.03).export(tmp_path / "mugs" / "round.stl")
    _open_cup(tmp_path / "open_cup.stl")
    trimesh.creation.box(extents=(0.2, 0.2, 0.05)).export(tmp_path / "tray.obj")
    _nan_box(tmp_path / "nan.obj")
    (tmp_path / "notes.txt").write_text("not a mesh")
    accepted, rejected = load_mesh_dir(tmp_path)
    assert [(o.name, o.category) for o in accepted] == [("good_box", "good_box"), ("round", "mugs")]
    reasons = {p.split("/")[-1]: r for p, r in rejected}
    assert set(reasons) == {"open_cup.stl", "tray.obj", "nan.obj"}
    assert "not watertight" in reasons["open_cup.stl"] and "too big for the gripper" in reasons["tray.obj"]


def test_load_mesh_dir_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_mesh_dir(tmp_path / "missing")
    with pytest.raises(ValueError, match="no mesh files"):
        load_mesh_dir(tmp_path)
    _open_cup(tmp_path / "open_cup.stl")
    with pytest.raises(ValueError, match="open_cup.stl: not watertight"):
        load_mesh_dir(tmp_path)
