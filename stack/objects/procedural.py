"""Procedural household objects: seeded random dimensions, watertight meshes, convex pieces.

Each category has a builder ``rng -> _Shape`` that draws the dimensions (always in the same order,
so a seed fixes the object) and builds the mesh from trimesh primitives / revolved profiles /
swept tubes, with manifold3d booleans where parts overlap (mug handle, book). Every builder also
returns the point sets of its convex pieces, derived from the same construction (a revolved
profile splits into convex bands, a shell into angular sectors, a tube into segments), so concave
objects get exact, fast, deterministic pieces without CoACD; ``decomposition="coacd"`` asks for
CoACD's instead. The ranges are listed in ``stack/objects/__init__.py``.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

import manifold3d
import numpy as np
import trimesh

from stack.objects.convex import (
    MAX_CONVEX_PIECES,
    MAX_PIECE_VERTICES,
    coacd_pieces,
    farthest_point_indices,
    reduced_hull,
    scaled_to_volume,
)
from stack.objects.model import (
    DEFAULT_DENSITY,
    ObjectModel,
    centered_at_com,
    mass_properties,
    sanitize_name,
)


@dataclasses.dataclass
class _Shape:
    """What a builder returns, all in its own build frame (z up, resting pose)."""

    mesh: trimesh.Trimesh
    piece_points: list[np.ndarray]  # one point set per convex piece; its hull is the piece
    dimensions: dict[str, float]
    round_pieces: bool = False  # one piece, inscribed in a round mesh: scale it to the mesh's volume


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _finish(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Merges duplicate vertices and orients faces outwards; raises if not watertight."""
    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64), faces=mesh.faces,
                           process=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    if mesh.volume < 0.0:
        mesh.invert()
    if not mesh.is_watertight:
        raise RuntimeError("procedural mesh is not watertight (a builder bug)")
    return mesh


def _revolve(profile: list[tuple[float, float]], sections: int) -> trimesh.Trimesh:
    """Solid of revolution about z of a (radius, z) profile that starts and ends on the axis."""
    return _finish(trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=sections))


def _rings(profile: list[tuple[float, float]], sections: int, first: int = 0,
           last: int | None = None) -> np.ndarray:
    """Points of the profile revolved to the angles 2 pi j / sections, j = first..last.

    The angles are those of ``trimesh.creation.revolve``, so the points are vertices of the
    revolved mesh and a hull of them lies inside it.
    """
    last = sections if last is None else last
    theta = 2.0 * np.pi * np.arange(first, last + 1) / sections
    profile = np.asarray(profile, dtype=np.float64)
    r, z = profile[:, 0][:, None], profile[:, 1][:, None]
    x, y = r * np.cos(theta), r * np.sin(theta)
    return np.stack([x, y, np.broadcast_to(z, x.shape)], axis=-1).reshape(-1, 3)


def _tube(centers, normals, binormals, radii, n_around: int, start_tip=None,
          end_tip=None) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A closed tube of circular rings around a centre line.

    Ring i is ``centers[i] + radii[i] * (cos(phi) normals[i] + sin(phi) binormals[i])``. An end
    is closed by a fan to ``start_tip`` / ``end_tip`` (a point), or to the ring's centre when
    None. Returns (mesh, rings as an (n_rings, n_around, 3) array).
    """
    centers = np.asarray(centers, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    binormals = np.asarray(binormals, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    phi = 2.0 * np.pi * np.arange(n_around) / n_around
    rings = (
        centers[:, None, :]
        + radii[:, None, None] * (np.cos(phi)[None, :, None] * normals[:, None, :]
                                  + np.sin(phi)[None, :, None] * binormals[:, None, :])
    )
    n_rings = len(centers)
    vertices = [rings.reshape(-1, 3)]
    faces = []
    for i in range(n_rings - 1):
        for k in range(n_around):
            a, b = i * n_around + k, i * n_around + (k + 1) % n_around
            c, d = a + n_around, b + n_around
            faces += [(a, c, b), (b, c, d)]
    next_index = n_rings * n_around
    for ring, tip, flip in ((0, start_tip, True), (n_rings - 1, end_tip, False)):
        point = centers[ring] if tip is None else np.asarray(tip, dtype=np.float64)
        vertices.append(point[None, :])
        for k in range(n_around):
            a, b = ring * n_around + k, ring * n_around + (k + 1) % n_around
            faces.append((next_index, b, a) if flip else (next_index, a, b))
        next_index += 1
    mesh = _finish(trimesh.Trimesh(vertices=np.vstack(vertices), faces=np.asarray(faces), process=False))
    return mesh, rings


def _to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    return manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )


def _from_manifold(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    out = solid.to_mesh()
    return _finish(trimesh.Trimesh(vertices=np.asarray(out.vert_properties[:, :3], dtype=np.float64),
                                   faces=np.asarray(out.tri_verts), process=False))


def _union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    solid = _to_manifold(meshes[0])
    for mesh in meshes[1:]:
        solid = solid + _to_manifold(mesh)
    return _from_manifold(solid)


def _box_between(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return trimesh.creation.box(extents=hi - lo,
                                transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def _convex(mesh: trimesh.Trimesh, dimensions: dict[str, float], round_pieces: bool = False) -> _Shape:
    return _Shape(mesh=mesh, piece_points=[np.asarray(mesh.vertices)], dimensions=dimensions,
                  round_pieces=round_pieces)


def _piece_sections(n_rings: int, sections: int) -> int:
    """Fewest halvings of ``sections`` that keep a band's rings within MAX_PIECE_VERTICES.

    The coarser rings are a subset of the mesh's vertices (a 16-gon inside a 32-gon: at most
    0.7 mm inside a 37 mm radius).
    """
    while n_rings * sections > MAX_PIECE_VERTICES and sections % 2 == 0 and sections > 8:
        sections //= 2
    return sections


def _stacked_revolve(sections_profiles: list[list[tuple[float, float]]], sections: int, dimensions) -> _Shape:
    """A solid of revolution made of convex bands stacked along z (bottle, jar, can).

    Each band is a (radius, z) list, bottom to top, whose radius is a concave function of z, so
    that the band revolved is convex; consecutive bands meet at a z (a step in radius there is
    allowed). The bands' hulls are the convex pieces.
    """
    z0 = sections_profiles[0][0][1]
    z1 = sections_profiles[-1][-1][1]
    profile = [(0.0, z0)]
    for band in sections_profiles:
        for point in band:
            if not profile or not np.allclose(profile[-1], point):
                profile.append(point)
    profile.append((0.0, z1))
    mesh = _revolve(profile, sections)
    pieces = [_rings(band, _piece_sections(len(band), sections)) for band in sections_profiles]
    return _Shape(mesh=mesh, piece_points=pieces, dimensions=dimensions)


# ---------------------------------------------------------------------------------------------
# The builders. Draw order is part of the seed's meaning: append new draws, never reorder.


def _box(rng):
    sides = [_u(rng, 0.025, 0.07), _u(rng, 0.025, 0.075), _u(rng, 0.03, 0.16)]
    x, y, z = (sides[i] for i in rng.permutation(3))
    return _convex(trimesh.creation.box(extents=(x, y, z)), dict(size_x=x, size_y=y, size_z=z))


def _cylinder(rng):
    d, h = _u(rng, 0.03, 0.075), _u(rng, 0.03, 0.18)
    return _convex(_finish(trimesh.creation.cylinder(radius=d / 2, height=h, sections=32)),
                   dict(diameter=d, height=h))


def _can(rng):
    d, h = _u(rng, 0.052, 0.075), _u(rng, 0.07, 0.13)
    r, c = d / 2, 0.004
    band = [(r - c, 0.0), (r, c), (r, h - 0.008), (r - 0.004, h)]
    return _stacked_revolve([band], 32, dict(diameter=d, height=h))


def _bottle(rng):
    d, height = _u(rng, 0.045, 0.075), _u(rng, 0.14, 0.20)
    neck_d = _u(rng, 0.022, min(0.032, d - 0.016))
    cap_h, neck_h, shoulder_h = _u(rng, 0.012, 0.02), _u(rng, 0.02, 0.04), _u(rng, 0.025, 0.045)
    rb, rn = d / 2, neck_d / 2
    rc, c = rn + 0.0015, 0.003
    z_body = height - cap_h - neck_h - shoulder_h
    z_neck = z_body + shoulder_h
    z_cap = z_neck + neck_h
    body = [(rb - c, 0.0), (rb, c), (rb, z_body)]
    phi = np.linspace(0.0, np.pi / 2, 4)  # a quarter ellipse: a concave profile, a convex band
    shoulder = [(rn + (rb - rn) * np.cos(p), z_body + shoulder_h * np.sin(p)) for p in phi]
    neck = [(rn, z_neck), (rn, z_cap)]
    cap = [(rc, z_cap), (rc, height - 0.0015), (rc - 0.0015, height)]
    dims = dict(diameter=d, height=height, neck_diameter=neck_d, neck_length=neck_h, cap_height=cap_h,
                shoulder_height=shoulder_h)
    return _stacked_revolve([body, shoulder, neck, cap], 32, dims)


def _jar(rng):
    d, height, lid_h = _u(rng, 0.05, 0.071), _u(rng, 0.06, 0.13), _u(rng, 0.012, 0.02)
    rb = d / 2
    rn, rl, c, neck_h, shoulder_h = rb - 0.006, rb - 0.002, 0.003, 0.005, 0.005
    z_body = height - lid_h - neck_h - shoulder_h
    body = [(rb - c, 0.0), (rb, c), (rb, z_body), (rn, z_body + shoulder_h)]
    neck = [(rn, z_body + shoulder_h), (rn, height - lid_h)]
    lid = [(rl, height - lid_h), (rl, height - 0.002), (rl - 0.002, height)]
    return _stacked_revolve([body, neck, lid], 32,
                            dict(diameter=d, height=height, lid_height=lid_h, lid_diameter=2 * rl))


def _bowl(rng):
    top_d = _u(rng, 0.10, 0.15)
    rt = top_d / 2
    rb = rt * _u(rng, 0.45, 0.65)
    h, t, tb = _u(rng, 0.04, 0.07), _u(rng, 0.006, 0.009), _u(rng, 0.006, 0.01)
    r_tb = rb + (rt - rb) * tb / h  # outer radius at the height of the inner floor
    profile = [(0.0, 0.0), (rb, 0.0), (rt, h), (rt - t, h), (r_tb - t, tb), (0.0, tb)]
    sections, n_wall = 56, MAX_CONVEX_PIECES - 1
    mesh = _revolve(profile, sections)
    pieces = [_rings([(rb, 0.0), (r_tb, tb)], _piece_sections(2, sections))]
    wall = [(r_tb, tb), (rt, h), (rt - t, h), (r_tb - t, tb)]
    step = sections // n_wall
    pieces += [_rings(wall, sections, k * step, (k + 1) * step) for k in range(n_wall)]
    dims = dict(top_diameter=top_d, bottom_diameter=2 * rb, height=h, wall_thickness=t, floor_thickness=tb)
    return _Shape(mesh=mesh, piece_points=pieces, dimensions=dims)


def _mug(rng):
    d, height = _u(rng, 0.06, 0.075), _u(rng, 0.075, 0.11)
    t, tb, tube = _u(rng, 0.005, 0.007), _u(rng, 0.007, 0.01), _u(rng, 0.005, 0.007)
    arc = _u(rng, 0.016, min(0.026, height / 2 - tube - 0.008))
    r = d / 2
    sections, n_wall = 48, MAX_CONVEX_PIECES - 2
    body = _revolve([(0.0, 0.0), (r, 0.0), (r, height), (r - t, height), (r - t, tb), (0.0, tb)], sections)
    # Handle: a half torus in the xz plane whose flat-capped ends sit in the middle of the wall.
    x_c, z_c = r - t / 2, height / 2
    theta = np.linspace(-np.pi / 2, np.pi / 2, 17)
    radial = np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], axis=1)
    centers = np.array([x_c, 0.0, z_c]) + arc * radial
    handle, rings = _tube(centers, radial, np.tile([0.0, 1.0, 0.0], (len(theta), 1)),
                          np.full(len(theta), tube), 12)
    mesh = _union([body, handle])
    pieces = [_rings([(r, 0.0), (r, tb)], _piece_sections(2, sections))]
    step = sections // n_wall
    wall = [(r, tb), (r, height), (r - t, height), (r - t, tb)]
    pieces += [_rings(wall, sections, k * step, (k + 1) * step) for k in range(n_wall)]
    pieces.append(rings.reshape(-1, 3))
    dims = dict(diameter=d, height=height, wall_thickness=t, floor_thickness=tb, handle_radius=arc,
                handle_tube_radius=tube)
    return _Shape(mesh=mesh, piece_points=pieces, dimensions=dims)


def _ellipsoid_shape(semi_axes, dimensions) -> _Shape:
    """Icosphere mesh scaled to ``semi_axes``; its piece is the same scaling of evenly spread
    unit-sphere vertices (so that a flat ellipsoid's piece is as good as a sphere's)."""
    unit = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    spread = unit.vertices[farthest_point_indices(np.asarray(unit.vertices), MAX_PIECE_VERTICES)]
    mesh = _finish(trimesh.Trimesh(vertices=unit.vertices * semi_axes, faces=unit.faces, process=False))
    return _Shape(mesh=mesh, piece_points=[spread * semi_axes], dimensions=dimensions, round_pieces=True)


def _sphere(rng):
    d = _u(rng, 0.04, 0.075)
    return _ellipsoid_shape(np.full(3, d / 2), dict(diameter=d))


def _ellipsoid(rng):
    dx, dy = _u(rng, 0.05, 0.11), _u(rng, 0.035, 0.075)
    dz = _u(rng, 0.03, min(dy, 0.065))
    return _ellipsoid_shape(np.array([dx, dy, dz]) / 2, dict(diameter_x=dx, diameter_y=dy, diameter_z=dz))


def _cone(rng):
    d, h = _u(rng, 0.04, 0.075), _u(rng, 0.05, 0.14)
    return _convex(_finish(trimesh.creation.cone(radius=d / 2, height=h, sections=32)),
                   dict(diameter=d, height=h))


def _torus(rng):
    tube_d = _u(rng, 0.02, 0.026)
    outer_d = _u(rng, max(0.065, 2 * tube_d + 0.02), 0.075)
    r_minor = tube_d / 2
    r_major = outer_d / 2 - r_minor
    mesh = _finish(trimesh.creation.torus(r_major, r_minor, major_sections=32, minor_sections=16))
    angle = np.mod(np.arctan2(mesh.vertices[:, 1], mesh.vertices[:, 0]), 2 * np.pi)
    pieces = []
    width = 2 * np.pi / MAX_CONVEX_PIECES
    for k in range(MAX_CONVEX_PIECES):
        lo, hi = k * width - 1e-6, (k + 1) * width + 1e-6
        inside = (angle >= lo) & (angle <= hi)
        if k == MAX_CONVEX_PIECES - 1:
            inside |= angle <= 1e-6
        pieces.append(mesh.vertices[inside])
    dims = dict(outer_diameter=outer_d, tube_diameter=tube_d, hole_diameter=outer_d - 2 * tube_d)
    return _Shape(mesh=mesh, piece_points=pieces, dimensions=dims)


def _book(rng):
    thickness, width, length = _u(rng, 0.02, 0.045), _u(rng, 0.055, 0.075), _u(rng, 0.09, 0.17)
    cover, inset = 0.0025, 0.002
    parts = [
        _box_between((0, 0, 0), (width, length, cover)),  # back cover
        _box_between((0, 0, thickness - cover), (width, length, thickness)),  # front cover
        _box_between((0, 0, 0), (cover, length, thickness)),  # spine
        # pages
        _box_between((cover, inset, cover - 1e-4), (width - inset, length - inset, thickness - cover + 1e-4)),
    ]
    return _convex(_union(parts), dict(thickness=thickness, width=width, length=length))


def _prism(rng):
    side, length = _u(rng, 0.03, 0.065), _u(rng, 0.06, 0.16)
    tri = [(-side / 2, 0.0), (side / 2, 0.0), (0.0, side * np.sqrt(3) / 2)]
    points = [(x, y, z) for x in (0.0, length) for (y, z) in tri]
    return _convex(_finish(trimesh.convex.convex_hull(np.array(points))), dict(side=side, length=length))


def _capsule(rng):
    d = _u(rng, 0.03, 0.065)
    length = _u(rng, d + 0.02, 0.16)
    mesh = trimesh.creation.capsule(height=length - d, radius=d / 2, count=[16, 16])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # lying along x
    # Piece: two hemispherical caps of 32 points each (rings at 0, 30, 60 degrees latitude + pole).
    r, half = d / 2, (length - d) / 2
    cap = [np.array([[1.0, 0.0, 0.0]])]
    for latitude, count in ((0.0, 16), (np.pi / 6, 10), (np.pi / 3, 5)):
        a = 2 * np.pi * np.arange(count) / count
        cap.append(np.stack([np.full(count, np.sin(latitude)), np.cos(latitude) * np.cos(a),
                             np.cos(latitude) * np.sin(a)], axis=1))
    cap = r * np.vstack(cap)
    points = np.vstack([cap + [half, 0.0, 0.0], cap * [-1.0, 1.0, 1.0] - [half, 0.0, 0.0]])
    return _Shape(mesh=_finish(mesh), piece_points=[points], dimensions=dict(diameter=d, length=length),
                  round_pieces=True)


def _banana(rng):
    length, bend = _u(rng, 0.12, 0.19), _u(rng, np.radians(40), np.radians(80))
    r_max = _u(rng, 0.014, 0.02)
    n_pieces, per_piece = MAX_CONVEX_PIECES - 1, 4
    s = np.linspace(0.0, 1.0, n_pieces * per_piece + 1)
    phi = -bend / 2 + bend * s
    r_arc = length / bend
    radial = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    tangent = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=1)
    centers = r_arc * radial
    radii = r_max * (1.0 - 0.45 * (2.0 * s - 1.0) ** 2)
    start_tip = centers[0] - 0.6 * radii[0] * tangent[0]
    end_tip = centers[-1] + 0.6 * radii[-1] * tangent[-1]
    mesh, rings = _tube(centers, radial, np.tile([0.0, 0.0, 1.0], (len(s), 1)), radii, 12, start_tip, end_tip)
    pieces = []
    for k in range(n_pieces):
        points = rings[k * per_piece:(k + 1) * per_piece + 1].reshape(-1, 3)
        if k == 0:
            points = np.vstack([points, start_tip])
        if k == n_pieces - 1:
            points = np.vstack([points, end_tip])
        pieces.append(points)
    dims = dict(length=length, bend=bend, diameter=2 * r_max)
    return _Shape(mesh=mesh, piece_points=pieces, dimensions=dims)


_BUILDERS: dict[str, Callable[[np.random.Generator], _Shape]] = {
    "box": _box,
    "cylinder": _cylinder,
    "bottle": _bottle,
    "bowl": _bowl,
    "mug": _mug,
    "can": _can,
    "sphere": _sphere,
    "cone": _cone,
    "torus": _torus,
    "book": _book,
    "prism": _prism,
    "capsule": _capsule,
    "banana": _banana,
    "jar": _jar,
    "ellipsoid": _ellipsoid,
}

# ---------------------------------------------------------------------------------------------
# Wider families: what real objects look like and the household categories do not. Their own
# named set ("wide"), so that the household instances (and every result made with them) stay
# as they are.


def _primitive(rng, kind: int, scale_lo: float, scale_hi: float) -> trimesh.Trimesh:
    """A box (kind 0) or an upright cylinder (kind 1) of random size, centred at the origin."""
    if kind == 0:
        return trimesh.creation.box(extents=[_u(rng, scale_lo, scale_hi) for _ in range(3)])
    d, h = _u(rng, scale_lo, scale_hi), _u(rng, scale_lo, scale_hi)
    return trimesh.creation.cylinder(radius=d / 2, height=h, sections=24)


def _blocks(rng):
    """An irregular union of 2-4 boxes and cylinders, each overlapping the one before it (a
    toy built of parts, a tool, a lumpy package); its convex pieces are the parts."""
    n = int(rng.integers(2, 5))
    parts, centre = [], np.zeros(3)
    for k in range(n):
        m = _primitive(rng, int(rng.integers(0, 2)), 0.02, 0.055)
        if k:
            # the next part's centre inside the previous part's box, so that the union is one solid
            half = 0.35 * np.asarray(parts[-1].extents)
            centre = parts[-1].bounds.mean(axis=0) + rng.uniform(-half, half)
        m.apply_translation(centre)
        parts.append(m)
    lift = [0.0, 0.0, -min(m.bounds[0, 2] for m in parts)]   # the lowest part on z = 0
    for m in parts:
        m.apply_translation(lift)
    mesh = _union(parts)
    if mesh.body_count != 1:
        raise RuntimeError("blocks: the parts do not form one solid (a builder bug)")
    return _Shape(mesh=mesh, piece_points=[np.asarray(m.vertices) for m in parts],
                  dimensions=dict(parts=float(n)))


def _plate(rng):
    """A thin plate lying flat: a rectangle or a disc, 6-15 mm thick (a lid, a coaster, a tile);
    grasped across its thickness from the side, or across its width when it is small."""
    t = _u(rng, 0.006, 0.015)
    if rng.random() < 0.5:
        x, y = _u(rng, 0.05, 0.14), _u(rng, 0.04, 0.075)
        mesh = trimesh.creation.box(extents=(x, y, t))
        dims = dict(thickness=t, size_x=x, size_y=y)
    else:
        d = _u(rng, 0.05, 0.12)
        mesh = trimesh.creation.cylinder(radius=d / 2, height=t, sections=32)
        dims = dict(thickness=t, diameter=d)
    return _convex(_finish(mesh), dims)


def _handle(rng):
    """A bent bar lying flat: two square-section arms meeting at 60-150 deg (a handle, a bracket,
    an elbow of pipe); the arms are its convex pieces."""
    w = _u(rng, 0.012, 0.025)
    a1, a2 = _u(rng, 0.05, 0.12), _u(rng, 0.04, 0.10)
    bend = _u(rng, np.radians(60), np.radians(150))
    arm1 = _box_between((-w / 2, -w / 2, 0.0), (a1, w / 2, w))
    arm2 = _box_between((-w / 2, -w / 2, 0.0), (a2, w / 2, w))
    arm2.apply_transform(trimesh.transformations.rotation_matrix(np.pi - bend, [0, 0, 1]))
    mesh = _union([arm1, arm2])
    return _Shape(mesh=mesh, piece_points=[np.asarray(arm1.vertices), np.asarray(arm2.vertices)],
                  dimensions=dict(width=w, arm1=a1, arm2=a2, bend=bend))


def _rock(rng):
    """A lumpy, dented, noisy solid (a stone, a potato, a scanned toy): an ellipsoid whose radius
    is bent by 4-8 smooth bumps and dents of up to 25 % and roughened by 0.4 mm noise, the
    surface a scan would give; its one piece is the hull of 64 of its vertices spread over it,
    scaled to the mesh's volume (it is nearly convex; as the sphere's piece is)."""
    semi = np.array([_u(rng, 0.02, 0.045), _u(rng, 0.016, 0.035), _u(rng, 0.014, 0.03)])
    unit = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    u = np.asarray(unit.vertices)
    factor = np.ones(len(u))
    for _ in range(int(rng.integers(4, 9))):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        amp = _u(rng, -0.25, 0.2)                      # dents deeper than bumps
        width = _u(rng, 0.3, 0.7)
        factor += amp * np.exp(-(1.0 - u @ d) / width ** 2)
    factor = np.clip(factor, 0.6, 1.4)
    v = u * factor[:, None] * semi
    v += rng.normal(0.0, 0.0004, v.shape) * (np.linalg.norm(v, axis=1, keepdims=True) > 0)
    mesh = _finish(trimesh.Trimesh(vertices=v, faces=unit.faces, process=False))
    vertices = np.asarray(mesh.vertices)
    spread = vertices[farthest_point_indices(vertices, MAX_PIECE_VERTICES)]
    return _Shape(mesh=mesh, piece_points=[spread], round_pieces=True,
                  dimensions=dict(semi_x=semi[0], semi_y=semi[1], semi_z=semi[2]))


_WIDE_BUILDERS: dict[str, Callable[[np.random.Generator], _Shape]] = {
    "blocks": _blocks,
    "plate": _plate,
    "handle": _handle,
    "rock": _rock,
}

#: Every procedural category, in a fixed order.
CATEGORIES: tuple[str, ...] = tuple(_BUILDERS)
#: The wider families (the named set "wide"), in a fixed order.
WIDE_CATEGORIES: tuple[str, ...] = tuple(_WIDE_BUILDERS)
#: Categories whose mesh is not convex (several convex pieces).
CONCAVE_CATEGORIES: tuple[str, ...] = ("bottle", "bowl", "mug", "torus", "banana", "jar", "blocks",
                                       "handle", "rock")
#: The categories of the paper's physics grasp trials.
BBBCM_CATEGORIES: tuple[str, ...] = ("bottle", "bowl", "box", "cylinder", "mug")


def make_object(
    category: str,
    rng: np.random.Generator | int,
    name: str | None = None,
    *,
    density: float = DEFAULT_DENSITY,
    decomposition: str = "parts",
) -> ObjectModel:
    """Draws one procedural object.

    Args:
      category: one of ``CATEGORIES`` or ``WIDE_CATEGORIES``.
      rng: the generator that draws its dimensions (an int is taken as a seed). The same
        category and generator state give the same mesh, byte for byte.
      name: its name (default: the category); letters, digits, ``_``, ``-``.
      density: kg/m^3, for the mass (clamped into ``MASS_RANGE``) and the inertia.
      decomposition: ``"parts"`` (default): convex pieces from the construction (exact, fast);
        ``"coacd"``: CoACD's decomposition of concave objects (slow when not cached).

    Returns:
      The object in its frame O (origin at the centre of mass, z up in its resting pose).
    """
    builders = {**_BUILDERS, **_WIDE_BUILDERS}
    if category not in builders:
        raise ValueError(f"unknown object category {category!r}; known: "
                         f"{', '.join(CATEGORIES + WIDE_CATEGORIES)}")
    if decomposition not in ("parts", "coacd"):
        raise ValueError(f"decomposition must be 'parts' or 'coacd', got {decomposition!r}")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    shape = builders[category](rng)
    mesh, p_MO = centered_at_com(shape.mesh)
    if decomposition == "coacd" and category in CONCAVE_CATEGORIES:
        pieces = coacd_pieces(mesh)
    else:
        pieces = [reduced_hull(points - p_MO) for points in shape.piece_points]
        if shape.round_pieces:
            pieces = [scaled_to_volume(pieces[0], float(mesh.volume))]
    mass, inertia = mass_properties(mesh, density)
    return ObjectModel(
        name=sanitize_name(name if name is not None else category),
        category=category,
        mesh=mesh,
        mass=mass,
        inertia=inertia,
        convex_pieces=pieces,
        source=f"procedural:{category}",
        dimensions={k: float(v) for k, v in shape.dimensions.items()},
    )
