"""Objects to grasp: procedural household objects, user meshes, and their Drake SDF models.

Public API::

    ObjectModel                    # name, category, mesh, mass, inertia, convex_pieces, source, dimensions
    CATEGORIES, CONCAVE_CATEGORIES, BBBCM_CATEGORIES, WIDE_CATEGORIES
    make_object(category, rng, name=None, *, density=300.0, decomposition="parts") -> ObjectModel
    make_object_set(name_or_dir, count, seed) -> list[ObjectModel]
    object_set_names() -> list[str]                       # ["household", "bbbcm", "wide"]
    load_mesh_file(path, *, target_max_extent=None, category=None, name=None, density=300.0)
    load_mesh_dir(directory, *, target_max_extent=None, density=300.0)
        -> (list[ObjectModel], list[(path, reason)])
    MeshError(path, reason)        # a ValueError
    write_sdf(obj, out_dir, *, friction=0.8, hydroelastic="rigid", hydroelastic_modulus=1e6,
              hunt_crossley_dissipation=None, color=None) -> Path
    object_sdf_string(obj, *, visual_uri, collision_uris, ...) -> str

Frames and units: every mesh of an ``ObjectModel`` is in its frame O, whose origin is the centre
of mass; procedural objects have +z_O up in their natural resting pose (listed below). Metres,
kilograms. Mass = volume x density (300 kg/m^3 by default, a light plastic/cardboard object)
clamped into [0.05, 1.0] kg, with the inertia of the same uniform solid (``MASS_RANGE``);
``obj.with_mass(0.5)`` gives the paper's uniform 0.5 kg for the physics grasp trials. Most
procedural objects weigh the 0.05 kg floor at this density.

Procedural categories (``make_object``), dimensions drawn uniformly in these ranges (metres):

=========  ========================================================================  ============
category   dimensions                                                                pieces
=========  ========================================================================  ============
box        sides 0.025-0.07, 0.025-0.075, 0.03-0.16, assigned to x/y/z at random     1 (hull)
cylinder   diameter 0.03-0.075, height 0.03-0.18; standing                           1
can        diameter 0.052-0.075, height 0.07-0.13; 4 mm chamfers; standing           1
bottle     body diameter 0.045-0.075, height 0.14-0.20, neck diameter 0.022-0.032    4: body,
           (<= body - 0.016), neck 0.02-0.04 long, cap 0.012-0.02 high (neck +       shoulder,
           3 mm), shoulder 0.025-0.045 high; solid; standing                         neck, cap
jar        diameter 0.05-0.071, height 0.06-0.13, lid 0.012-0.02 high (diameter      3: body,
           - 4 mm) over a 5 mm neck (diameter - 12 mm); standing                     neck, lid
bowl       rim diameter 0.10-0.15, floor diameter 0.45-0.65 x rim, height 0.04-0.07, 8: floor +
           straight flared wall 0.006-0.009 thick (horizontally), floor 0.006-0.01;  7 wall
           rim up                                                                    sectors
mug        diameter 0.06-0.075, height 0.075-0.11, wall 0.005-0.007, floor           8: floor +
           0.007-0.01; half-torus handle of radius 0.016-0.026 (<= h/2 - tube -      6 wall
           0.008), tube radius 0.005-0.007; standing                                 sectors +
                                                                                     handle
sphere     diameter 0.04-0.075                                                       1
ellipsoid  diameters x 0.05-0.11, y 0.035-0.075, z 0.03-min(y, 0.065); lying flat    1
cone       base diameter 0.04-0.075, height 0.05-0.14; standing on its base          1
torus      tube diameter 0.02-0.026, outer diameter max(0.065, 2 tube + 0.02)-0.075  8 sectors
           (hole >= 0.02); lying flat
book       thickness 0.02-0.045, width 0.055-0.075, length 0.09-0.17; 2.5 mm         1 (hull)
           covers and spine, page block inset 2 mm; lying flat
prism      equilateral triangle side 0.03-0.065, length 0.06-0.16; lying on a face   1
capsule    diameter 0.03-0.065, length (diameter + 0.02)-0.16; lying along x         1
banana     arc length 0.12-0.19, bend 40-80 deg, diameter 0.028-0.04 tapering to     7 segments
           55 % at the pointed ends; lying in the xy plane
=========  ========================================================================  ============

The wider families (``WIDE_CATEGORIES``, the named set ``wide``; not in ``household``, so its
instances and every result made with them stay as they were):

=========  ========================================================================  ============
category   dimensions                                                                pieces
=========  ========================================================================  ============
blocks     2-4 boxes and upright cylinders, sides 0.02-0.055, each centred inside    the parts
           the one before (an irregular union of primitives)
plate      6-15 mm thick; a rectangle 0.05-0.14 x 0.04-0.075 or a disc 0.05-0.12;    1
           lying flat
handle     two square-section arms 0.012-0.025 wide, 0.05-0.12 and 0.04-0.10 long,  2 arms
           meeting at 60-150 deg; lying flat
rock       an ellipsoid (semi-axes 0.02-0.045, 0.016-0.035, 0.014-0.03) bent by 4-8  1 (within
           smooth bumps and dents of up to 25 %, 0.4 mm noise: a scan-like surface   3 mm)
=========  ========================================================================  ============

Graspability with the 2F-85 (85 mm aperture): every category but ``bowl`` has, in its resting
pose, a horizontal width (``horizontal_min_width``) of at most 75 mm, and no part a finger must
close across is thinner than 15 mm nor an object lower than 20 mm or taller than 20 cm. Bowls
are wider (100-150 mm) and are grasped by the rim; their wall and the mug's (5-9 mm) are the
only thin parts, on purpose. Visual meshes have at most 1,280 triangles.

Convex pieces: convex categories use the hull (at most ``MAX_PIECE_VERTICES`` = 64 vertices,
thinned by farthest-point sampling; round shapes are then scaled to the mesh's volume, about
+-1 mm). Concave ones (``CONCAVE_CATEGORIES``) use at most ``MAX_CONVEX_PIECES`` = 8 pieces taken
from their construction (bands of a revolved profile, angular sectors of a shell, segments of a
tube): exact up to chords, a few milliseconds to make. ``decomposition="coacd"`` uses CoACD
instead (0.3-3 s per object when not cached, and its 8 pieces fill ~1.55x the volume of a
bowl or mug, against 1.2-1.4x for the construction's); user meshes that are not convex always
use CoACD. CoACD results are cached in ``$QD_CACHE_DIR/convex/`` (default
``~/.cache/qd-stack/convex/``).

Determinism: the same category and generator state give the same mesh, byte for byte
(``mesh_digest``); ``make_object_set`` draws object i from its own generator, so a set's first
objects do not depend on its size.
"""
from stack.objects.convex import (
    COACD_OPTIONS,
    MAX_CONVEX_PIECES,
    MAX_PIECE_VERTICES,
    cache_dir,
    coacd_pieces,
    reduced_hull,
)
from stack.objects.model import (
    DEFAULT_DENSITY,
    GRIPPER_MAX_APERTURE,
    MASS_RANGE,
    ObjectModel,
    horizontal_min_width,
    mass_properties,
    mesh_digest,
)
from stack.objects.procedural import (
    BBBCM_CATEGORIES,
    CATEGORIES,
    CONCAVE_CATEGORIES,
    WIDE_CATEGORIES,
    make_object,
)
from stack.objects.sdf import CATEGORY_COLORS, category_color, object_sdf_string, write_sdf
from stack.objects.sets import make_object_set, object_set_names
from stack.objects.user_mesh import MESH_SUFFIXES, MeshError, load_mesh_dir, load_mesh_file

__all__ = [
    "BBBCM_CATEGORIES",
    "CATEGORIES",
    "CATEGORY_COLORS",
    "COACD_OPTIONS",
    "CONCAVE_CATEGORIES",
    "WIDE_CATEGORIES",
    "DEFAULT_DENSITY",
    "GRIPPER_MAX_APERTURE",
    "MASS_RANGE",
    "MAX_CONVEX_PIECES",
    "MAX_PIECE_VERTICES",
    "MESH_SUFFIXES",
    "MeshError",
    "ObjectModel",
    "cache_dir",
    "category_color",
    "coacd_pieces",
    "horizontal_min_width",
    "load_mesh_dir",
    "load_mesh_file",
    "make_object",
    "make_object_set",
    "mass_properties",
    "mesh_digest",
    "object_sdf_string",
    "object_set_names",
    "reduced_hull",
    "write_sdf",
]
