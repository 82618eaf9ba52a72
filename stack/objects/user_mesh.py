"""User meshes (.obj, .stl, .ply): load, check, repair, and make them objects to grasp.

A mesh is accepted when it is a closed solid the 2F-85 can hold. The checks, in order, each with
its reason for rejection (``MeshError``):

1. the file reads as triangles, at least one, with finite coordinates;
2. after merging duplicate vertices, dropping degenerate and duplicate faces, filling one- and
   two-triangle holes and fixing the winding, it is watertight (an open surface, e.g. a cup
   modelled as a single sheet, cannot be repaired: close it in a mesh editor);
3. it is not flat or a line, and its volume is positive;
4. it fits: its largest extent is 10 mm-1 m (a larger mesh is probably in millimetres or
   centimetres, and the reason says so) and the smallest side of the minimum-area rectangle
   around its projection onto the xy plane (its width when resting as the file has it, z up)
   is at most 85 mm, the 2F-85's aperture. ``target_max_extent`` rescales the mesh uniformly to
   that largest extent first, instead of rejecting it for its size.

The accepted mesh is re-expressed in O (origin at its centre of mass, axes as in the file), with
the default density's mass and inertia, and convex pieces: its hull when it is convex within 2 %
of its volume, else CoACD's decomposition (cached, see ``stack.objects.convex``).

Category: ``load_mesh_file`` takes ``category`` when given, else the file's stem lowercased with
trailing digits and separators removed (``Mug_03.stl`` -> ``mug``); ``load_mesh_dir`` gives the
files in a subfolder the subfolder's name (``meshes/mug/a.obj`` -> ``mug``) and the files at its
top level their stem as above.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import trimesh

from stack.objects.convex import coacd_pieces, is_nearly_convex, reduced_hull
from stack.objects.model import (
    DEFAULT_DENSITY,
    GRIPPER_MAX_APERTURE,
    ObjectModel,
    centered_at_com,
    horizontal_min_width,
    mass_properties,
    sanitize_name,
)

#: File types ``load_mesh_dir`` picks up (case-insensitive).
MESH_SUFFIXES = (".obj", ".stl", ".ply")
#: Accepted largest extent of a mesh, metres (without ``target_max_extent``).
EXTENT_RANGE = (0.01, 1.0)


class MeshError(ValueError):
    """A mesh file that cannot be used as an object; ``reason`` says why and what to do."""

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def category_from_stem(stem: str) -> str:
    """``Mug_03`` -> ``mug``: lowercased, trailing digits and separators removed."""
    cleaned = re.sub(r"[\s_\-.]*\d+$", "", stem).strip(" _-.").lower()
    return cleaned or stem.lower()


def load_mesh_file(
    path,
    *,
    target_max_extent: float | None = None,
    category: str | None = None,
    name: str | None = None,
    density: float = DEFAULT_DENSITY,
) -> ObjectModel:
    """Loads, checks and repairs one mesh file (see the module doc for the checks).

    Args:
      path: a .obj, .stl or .ply file, in metres (z up in its resting pose).
      target_max_extent: if given, metres: scale the mesh uniformly so that its largest
        axis-aligned extent is this, before the size checks (for files in other units).
      category: its category (default: from the file stem).
      name: its name (default: the file stem, sanitised).
      density: kg/m^3.

    Raises:
      FileNotFoundError: no such file.
      MeshError: the mesh was rejected; ``.reason`` says why and what to do.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file {path} does not exist")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(path, f"unsupported file type {path.suffix!r}: use one of {', '.join(MESH_SUFFIXES)}")
    if target_max_extent is not None and not target_max_extent > 0.0:
        raise ValueError(f"target_max_extent must be positive (metres), got {target_max_extent}")
    mesh = _read(path)
    mesh = _repaired(path, mesh)
    mesh = _sized(path, mesh, target_max_extent)
    centered, _ = centered_at_com(mesh)
    if is_nearly_convex(centered):
        pieces = [reduced_hull(centered.convex_hull.vertices)]
    else:
        try:
            pieces = coacd_pieces(centered)
        except RuntimeError as e:
            raise MeshError(path, f"convex decomposition failed ({e}): simplify or remesh it") from e
    mass, inertia = mass_properties(centered, density)
    return ObjectModel(
        name=sanitize_name(name if name is not None else path.stem),
        category=category if category is not None else category_from_stem(path.stem),
        mesh=centered,
        mass=mass,
        inertia=inertia,
        convex_pieces=pieces,
        source=str(path),
    )


def _read(path: Path) -> trimesh.Trimesh:
    try:
        # process=False keeps NaN vertices (to report them) and every face as written.
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for a malformed file
        raise MeshError(path, f"could not be read as a mesh ({type(e).__name__}: {e}); "
                              "check the file or re-export it") from e
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise MeshError(path, "empty: no triangles (a point cloud or an empty file?); export a triangle mesh")
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise MeshError(path, f"{bad} vertices have non-finite (NaN/inf) coordinates; "
                              "fix or re-export the mesh")
    # A fresh mesh without UVs/normals, so that vertices split at texture seams merge by position.
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _repaired(path: Path, mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise MeshError(path, "every triangle is degenerate (zero area); export a real surface")
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
    trimesh.repair.fix_normals(mesh)  # consistent winding, outward normals
    if not mesh.is_watertight:
        edges = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
        raise MeshError(
            path,
            f"not watertight after repair ({len(edges)} open edges): it is an open surface, not a solid; "
            "close its holes in a mesh editor (e.g. Blender's 3D-Print toolbox, MeshLab 'Close Holes') "
            "and re-export",
        )
    extents = mesh.extents
    if extents.max() <= 0.0 or extents.min() < 1e-6 * extents.max():
        raise MeshError(path, f"degenerate: flat or a line (extents {extents}); a solid object is needed")
    if not mesh.volume > 0.0:
        raise MeshError(path, f"non-positive volume ({mesh.volume:.3g}): self-intersecting or inside out; "
                              "repair it in a mesh editor")
    if mesh.volume < 1e-6 * float(np.prod(extents)):
        raise MeshError(path, "degenerate: its volume is almost zero for its size (a collapsed solid); "
                              "check the file")
    return mesh


def _sized(path: Path, mesh: trimesh.Trimesh, target_max_extent: float | None) -> trimesh.Trimesh:
    if target_max_extent is not None:
        mesh.apply_scale(target_max_extent / float(mesh.extents.max()))
    largest = float(mesh.extents.max())
    width = horizontal_min_width(mesh)
    hint = ""
    if largest > 10.0:
        hint = (f"; its largest extent is {largest:.4g} m, so the file is probably in millimetres: "
                "scale it by 0.001 or pass target_max_extent (metres)")
    elif largest > EXTENT_RANGE[1]:
        hint = (f"; its largest extent is {largest:.4g} m, so the file may be in centimetres: "
                "scale it by 0.01 or pass target_max_extent (metres)")
    if width > GRIPPER_MAX_APERTURE:
        raise MeshError(
            path,
            f"too big for the gripper: smallest width {width * 1000:.0f} mm > "
            f"{GRIPPER_MAX_APERTURE * 1000:.0f} mm{hint}"
            + ("" if hint else "; scale it down or pass target_max_extent (metres)"),
        )
    if largest > EXTENT_RANGE[1]:
        raise MeshError(path, f"too big: largest extent {largest:.4g} m > {EXTENT_RANGE[1]:g} m{hint}")
    if largest < EXTENT_RANGE[0]:
        raise MeshError(
            path,
            f"too small to grasp: largest extent {largest * 1000:.3g} mm < {EXTENT_RANGE[0] * 1000:.0f} mm; "
            "if the file is not in metres, scale it or pass target_max_extent (metres)",
        )
    return mesh


def load_mesh_dir(
    directory,
    *,
    target_max_extent: float | None = None,
    density: float = DEFAULT_DENSITY,
) -> tuple[list[ObjectModel], list[tuple[str, str]]]:
    """Loads every .obj/.stl/.ply under ``directory`` (recursively, in sorted path order).

    Returns:
      (accepted objects, [(path, reason)] for the rejected files). Names are the sanitised file
      stems, made unique with a ``_2``, ``_3``... suffix; categories as in the module doc.

    Raises:
      FileNotFoundError: ``directory`` does not exist.
      NotADirectoryError: it is a file.
      ValueError: it holds no mesh file, or none was accepted (the message lists the reasons).
    """
    directory = Path(directory)
    if not directory.exists():
        raise FileNotFoundError(f"mesh directory {directory} does not exist")
    if not directory.is_dir():
        raise NotADirectoryError(f"{directory} is not a directory (use load_mesh_file for one mesh)")
    files = sorted(p for p in directory.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise ValueError(f"no mesh files ({', '.join(MESH_SUFFIXES)}) in {directory}")
    accepted: list[ObjectModel] = []
    rejected: list[tuple[str, str]] = []
    used_names: set[str] = set()
    for path in files:
        category = path.parent.name.lower() if path.parent != directory else category_from_stem(path.stem)
        try:
            obj = load_mesh_file(path, target_max_extent=target_max_extent, category=category,
                                 density=density)
        except MeshError as e:
            rejected.append((str(path), e.reason))
            continue
        name, n = obj.name, 1
        while name in used_names:
            n += 1
            name = f"{obj.name}_{n}"
        used_names.add(name)
        accepted.append(obj if name == obj.name else obj.with_name(name))
    if not accepted:
        listing = "\n".join(f"  {p}: {r}" for p, r in rejected)
        raise ValueError(f"no usable mesh in {directory}: all {len(rejected)} were rejected:\n{listing}")
    return accepted, rejected
