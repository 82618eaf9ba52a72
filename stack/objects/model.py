"""The object description that the rest of the stack consumes, and its mass properties.

An :class:`ObjectModel` is a rigid object in its own frame O: the origin of O is the centre of
mass, and for procedural objects +z_O is "up" in the object's natural resting pose (a bottle
standing, a book lying flat). Every array is in metres / kilograms.
"""
from __future__ import annotations

import dataclasses
import hashlib
import re

import numpy as np
import trimesh

#: Default density, kg/m^3: about that of a light plastic or cardboard object, so that the
#: procedural objects weigh 0.05-0.3 kg. Every object is uniformly dense and solid.
DEFAULT_DENSITY = 300.0
#: Masses are clamped into this range, kg: below 50 g contact becomes stiff relative to the
#: object's inertia (small time steps); above 1 kg the 2F-85's grip force would not hold the
#: object against the shake of the physics grasp trials. The inertia is scaled with the mass, so
#: a clamped object has a uniform (effective) density of ``mass / volume``.
MASS_RANGE = (0.05, 1.0)
#: Largest distance between the 2F-85's pads, metres.
GRIPPER_MAX_APERTURE = 0.085


@dataclasses.dataclass(frozen=True, eq=False)  # eq=False: compared by identity (it holds arrays)
class ObjectModel:
    """A rigid object: geometry for rendering and labelling, pieces for contact, mass properties.

    Attributes:
      name: unique name; used as the Drake model instance and link name (``obj03_mug``).
      category: what kind of object it is (``mug``; for user meshes, see ``load_mesh_file``).
      mesh: watertight triangle mesh in O (origin at the centre of mass), metres.
      mass: kg.
      inertia: 3x3 rotational inertia about the centre of mass, expressed in O, kg m^2.
      convex_pieces: convex meshes in O whose union approximates ``mesh``; one piece (the hull)
        for convex shapes; each has at most ``MAX_PIECE_VERTICES`` vertices.
      source: ``"procedural:<category>"`` or the path of the file it was loaded from.
      dimensions: the generating parameters (metres, radians) for procedural objects, so that a
        test or a log can say what was drawn; empty for user meshes.
    """

    name: str
    category: str
    mesh: trimesh.Trimesh
    mass: float
    inertia: np.ndarray
    convex_pieces: list[trimesh.Trimesh]
    source: str
    dimensions: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def volume(self) -> float:
        """Volume of ``mesh``, m^3."""
        return float(self.mesh.volume)

    def with_mass(self, mass: float) -> ObjectModel:
        """A copy with another mass (e.g. the uniform 0.5 kg of the physics grasp trials).

        The inertia is scaled by the same factor, so it stays that of a uniform solid.
        """
        if not mass > 0.0:
            raise ValueError(f"mass must be positive, got {mass}")
        return dataclasses.replace(self, mass=float(mass), inertia=self.inertia * (mass / self.mass))

    def with_name(self, name: str) -> ObjectModel:
        """A copy with another name (sanitised like every name: letters, digits, ``_`` and ``-``)."""
        return dataclasses.replace(self, name=sanitize_name(name))


def sanitize_name(name: str) -> str:
    """Replaces what a Drake/SDF name or a file name should not hold with ``_``."""
    cleaned = re.sub(r"[^A-Za-z0-9_\-]", "_", str(name)).strip("_")
    if not cleaned:
        raise ValueError(f"name {name!r} has no usable character (letters, digits, _ or -)")
    return cleaned


def mesh_digest(mesh: trimesh.Trimesh) -> str:
    """SHA-256 of a mesh's vertex (float64) and face (int64) arrays: equal digests, equal bytes."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def centered_at_com(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Returns (a copy of ``mesh`` translated so that its centre of mass is the origin, p_MO).

    p_MO is the centre of mass in the mesh's original frame M; subtract it from any other
    geometry (convex pieces) given in M to express it in O.
    """
    p_MO = np.asarray(mesh.center_mass, dtype=np.float64).copy()
    centered = trimesh.Trimesh(vertices=mesh.vertices - p_MO, faces=mesh.faces.copy(), process=False)
    return centered, p_MO


def mass_properties(mesh: trimesh.Trimesh, density: float = DEFAULT_DENSITY) -> tuple[float, np.ndarray]:
    """(mass kg, 3x3 inertia about the centre of mass in the mesh frame) of a uniform solid.

    mass = clip(volume * density, *MASS_RANGE); the inertia is trimesh's unit-density inertia
    scaled by mass / volume, so mass and inertia always describe the same uniform body.
    """
    volume = float(mesh.volume)
    if not volume > 0.0:
        raise ValueError(f"mass properties need a positive volume, got {volume}")
    mass = float(np.clip(volume * density, *MASS_RANGE))
    # trimesh's moment_inertia is about the centre of mass, at density 1 (mesh.density).
    inertia = np.asarray(mesh.moment_inertia, dtype=np.float64) * (mass / (volume * mesh.density))
    inertia = 0.5 * (inertia + inertia.T)
    return mass, inertia


def horizontal_min_width(mesh: trimesh.Trimesh) -> float:
    """Smallest side of the minimum-area rectangle around the mesh's projection onto z = 0, m.

    For an object resting in the pose its frame describes (z up), the narrowest width a top-down
    grasp could close across.
    """
    hull_xy = np.asarray(mesh.convex_hull.vertices)[:, :2]
    _, rectangle = trimesh.bounds.oriented_bounds_2D(hull_xy)
    return float(np.min(rectangle))
