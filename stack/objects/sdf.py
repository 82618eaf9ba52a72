"""Drake SDFormat models of objects: one link, its inertia, a visual mesh, convex collisions."""
from __future__ import annotations

import colorsys
import hashlib
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import trimesh

from stack.objects.convex import reduced_hull
from stack.objects.model import ObjectModel

#: Visual RGBA per category (user categories get a colour hashed from their name).
CATEGORY_COLORS: dict[str, tuple[float, float, float, float]] = {
    "box": (0.80, 0.60, 0.35, 1.0),
    "cylinder": (0.25, 0.50, 0.85, 1.0),
    "bottle": (0.20, 0.70, 0.40, 1.0),
    "bowl": (0.90, 0.90, 0.85, 1.0),
    "mug": (0.85, 0.25, 0.20, 1.0),
    "can": (0.75, 0.75, 0.80, 1.0),
    "sphere": (0.95, 0.55, 0.10, 1.0),
    "cone": (0.95, 0.80, 0.15, 1.0),
    "torus": (0.60, 0.30, 0.70, 1.0),
    "book": (0.35, 0.25, 0.55, 1.0),
    "prism": (0.30, 0.75, 0.75, 1.0),
    "capsule": (0.90, 0.45, 0.60, 1.0),
    "banana": (0.95, 0.90, 0.30, 1.0),
    "jar": (0.55, 0.40, 0.25, 1.0),
    "ellipsoid": (0.50, 0.80, 0.30, 1.0),
}

HYDROELASTIC_KINDS = ("rigid", "compliant", "none")


def category_color(category: str) -> tuple[float, float, float, float]:
    """RGBA of a category: from ``CATEGORY_COLORS``, else a stable colour from its name."""
    if category in CATEGORY_COLORS:
        return CATEGORY_COLORS[category]
    hue = int(hashlib.sha256(category.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    r, g, b = colorsys.hsv_to_rgb(hue, 0.6, 0.85)
    return (r, g, b, 1.0)


def object_sdf_string(
    obj: ObjectModel,
    *,
    visual_uri: str,
    collision_uris: list[str],
    friction: float = 0.8,
    hydroelastic: str = "rigid",
    hydroelastic_modulus: float = 1e6,
    hunt_crossley_dissipation: float | None = None,
    color: tuple[float, float, float, float] | None = None,
) -> str:
    """SDFormat 1.9 text of ``obj`` as a model and link both named ``obj.name``.

    The link frame is O (origin at the centre of mass), so the inertial pose is the identity.
    The URIs are written as given: absolute paths, ``package://`` URIs, or paths relative to
    where the SDF file will be. Arguments as in ``write_sdf``.
    """
    if hydroelastic not in HYDROELASTIC_KINDS:
        raise ValueError(f"hydroelastic must be one of {HYDROELASTIC_KINDS}, got {hydroelastic!r}")
    if len(collision_uris) != len(obj.convex_pieces):
        raise ValueError(f"{len(collision_uris)} collision URIs for {len(obj.convex_pieces)} convex pieces")
    if not friction >= 0.0:
        raise ValueError(f"friction must be >= 0, got {friction}")
    if hydroelastic == "compliant" and not hydroelastic_modulus > 0.0:
        raise ValueError(f"hydroelastic_modulus must be positive (Pa), got {hydroelastic_modulus}")
    inertia = obj.inertia
    rgba = " ".join(f"{c:.3f}" for c in (color or category_color(obj.category)))
    proximity = [f"<drake:mu_dynamic>{_num(friction)}</drake:mu_dynamic>",
                 f"<drake:mu_static>{_num(friction)}</drake:mu_static>"]
    if hydroelastic == "rigid":
        proximity.append("<drake:rigid_hydroelastic/>")
    elif hydroelastic == "compliant":
        proximity += ["<drake:compliant_hydroelastic/>",
                      f"<drake:hydroelastic_modulus>{_num(hydroelastic_modulus)}</drake:hydroelastic_modulus>"]
    if hunt_crossley_dissipation is not None:
        proximity.append(f"<drake:hunt_crossley_dissipation>{_num(hunt_crossley_dissipation)}"
                         "</drake:hunt_crossley_dissipation>")
    proximity_xml = "\n          ".join(proximity)
    collisions = "".join(
        f"""
      <collision name="collision_{i:02d}">
        <geometry>
          <mesh>
            <uri>{escape(uri)}</uri>
            <drake:declare_convex/>
          </mesh>
        </geometry>
        <drake:proximity_properties>
          {proximity_xml}
        </drake:proximity_properties>
      </collision>"""
        for i, uri in enumerate(collision_uris)
    )
    name = escape(obj.name)
    return f"""<?xml version="1.0"?>
<!-- {escape(obj.category)} from {escape(obj.source)}; written by stack.objects.sdf -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{name}">
    <link name="{name}">
      <inertial>
        <pose>0 0 0 0 0 0</pose>
        <mass>{_num(obj.mass)}</mass>
        <inertia>
          <ixx>{_num(inertia[0, 0])}</ixx>
          <ixy>{_num(inertia[0, 1])}</ixy>
          <ixz>{_num(inertia[0, 2])}</ixz>
          <iyy>{_num(inertia[1, 1])}</iyy>
          <iyz>{_num(inertia[1, 2])}</iyz>
          <izz>{_num(inertia[2, 2])}</izz>
        </inertia>
      </inertial>
      <visual name="visual">
        <geometry>
          <mesh>
            <uri>{escape(visual_uri)}</uri>
          </mesh>
        </geometry>
        <material>
          <diffuse>{rgba}</diffuse>
        </material>
      </visual>{collisions}
    </link>
  </model>
</sdf>
"""


def write_sdf(
    obj: ObjectModel,
    out_dir,
    *,
    friction: float = 0.8,
    hydroelastic: str = "rigid",
    hydroelastic_modulus: float = 1e6,
    hunt_crossley_dissipation: float | None = None,
    color: tuple[float, float, float, float] | None = None,
    contact_vertices: int | None = None,
) -> Path:
    """Writes ``<name>.sdf``, ``<name>_visual.obj`` and ``<name>_convex_NN.obj`` into ``out_dir``.

    The SDF refers to the meshes by paths relative to itself, so the folder can move. Load it
    with ``Parser(plant).AddModels(str(path))``; the model instance and the body are both named
    ``obj.name`` (so give each object of a scene its own name).

    Args:
      obj: the object.
      out_dir: folder (created if missing).
      friction: Coulomb friction, both static and dynamic.
      hydroelastic: ``"rigid"`` (``<drake:rigid_hydroelastic/>``), ``"compliant"``
        (``<drake:compliant_hydroelastic/>`` with ``hydroelastic_modulus``), or ``"none"``
        (point contact only). Drake makes no hydroelastic contact between two rigid
        geometries (it falls back to point contact), so against a rigid table or rigid
        fingers choose ``"compliant"``.
      hydroelastic_modulus: Pa, for ``"compliant"``. A compliant convex piece's stiffness
        grows with its contact area over its thickness, so light flat objects are stiff: with
        SAP at a 2 ms step, a 0.05 kg book or mug dropped 2 cm onto a rigid plane bounced and
        flipped at 1e6 Pa, and settled at 1e5 Pa, at a 1 ms step, or at 0.15 kg.
      hunt_crossley_dissipation: s/m, written when given.
      color: visual RGBA (default: the category's colour).
      contact_vertices: most vertices of a convex piece: pieces with more are thinned to
        this many (:func:`stack.objects.convex.reduced_hull`, the hull of a farthest-point
        subset) for the collision geometry only; None keeps the pieces as they are.

    Returns:
      The path of the SDF file.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    visual_name = f"{obj.name}_visual.obj"
    _write_obj(obj.mesh, out_dir / visual_name, normals=True)
    piece_names = []
    if contact_vertices is not None and contact_vertices < 4:
        raise ValueError(f"contact_vertices must be at least 4 (a tetrahedron), got {contact_vertices}")
    for i, piece in enumerate(obj.convex_pieces):
        if contact_vertices is not None and len(piece.vertices) > contact_vertices:
            piece = reduced_hull(piece.vertices, contact_vertices)
        piece_names.append(f"{obj.name}_convex_{i:02d}.obj")
        _write_obj(piece, out_dir / piece_names[-1])
    text = object_sdf_string(
        obj,
        visual_uri=visual_name,
        collision_uris=piece_names,
        friction=friction,
        hydroelastic=hydroelastic,
        hydroelastic_modulus=hydroelastic_modulus,
        hunt_crossley_dissipation=hunt_crossley_dissipation,
        color=color,
    )
    path = out_dir / f"{obj.name}.sdf"
    path.write_text(text)
    return path


def _num(x: float) -> str:
    """Shortest text that reads back as the same float."""
    return repr(float(x))


def _write_obj(mesh: trimesh.Trimesh, path: Path, normals: bool = False) -> None:
    """Plain OBJ (full precision, so that the file is deterministic). With ``normals``, one
    normal per face (flat shading): Drake's VTK renderer refuses an OBJ without normals."""
    lines = [f"# {len(mesh.vertices)} vertices, {len(mesh.faces)} faces"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(mesh.vertices)]
    if normals:
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(mesh.face_normals)]
        lines += [f"f {a + 1}//{k + 1} {b + 1}//{k + 1} {c + 1}//{k + 1}"
                  for k, (a, b, c) in enumerate(np.asarray(mesh.faces))]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(mesh.faces)]
    path.write_text("\n".join(lines) + "\n")
