"""The wider object families (stack.objects.procedural, the named set "wide"): sound meshes,
convex pieces that cover them, seeded; the household set untouched by them."""
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from stack.objects import make_object_set
from stack.objects.convex import MAX_CONVEX_PIECES
from stack.objects.model import mesh_digest
from stack.objects.procedural import CATEGORIES, WIDE_CATEGORIES, make_object
from stack.objects.sets import object_set_names


@pytest.mark.parametrize("category", WIDE_CATEGORIES)
def test_each_family_is_a_sound_graspable_solid(category):
    for seed in range(6):
        obj = make_object(category, seed)
        m = obj.mesh
        assert m.is_watertight and m.volume > 0 and m.body_count == 1, (category, seed)
        assert 1 <= len(obj.convex_pieces) <= MAX_CONVEX_PIECES
        # the pieces cover the mesh: every vertex lies in one of their hulls (the rock's one
        # 64-vertex piece, scaled to its volume, misses its bumps by up to 3 mm)
        V = np.asarray(m.vertices)
        outside = np.full(len(V), np.inf)
        for piece in obj.convex_pieces:
            eq = ConvexHull(np.asarray(piece.vertices)).equations
            outside = np.minimum(outside, (V @ eq[:, :3].T + eq[:, 3]).max(axis=1))
        tol = 0.003 if category == "rock" else 1e-6
        assert outside.max() <= tol, f"{category} seed {seed}: {outside.max():.4f} m outside the pieces"
        # O is the centre of mass, and something at most 75 mm wide across (random_scale caps it)
        np.testing.assert_allclose(m.center_mass, 0.0, atol=1e-9)
        assert min(m.extents) <= 0.075


def test_the_wide_set_is_seeded_and_household_is_unchanged():
    assert "wide" in object_set_names()
    a, b = make_object_set("wide", 8, 3), make_object_set("wide", 8, 3)
    assert [mesh_digest(o.mesh) for o in a] == [mesh_digest(o.mesh) for o in b]
    assert {o.category for o in a} == set(WIDE_CATEGORIES)
    assert not set(WIDE_CATEGORIES) & set(CATEGORIES)
    assert len(CATEGORIES) == 15 and CATEGORIES[0] == "box" and CATEGORIES[-1] == "ellipsoid"
    with pytest.raises(ValueError, match="unknown object category"):
        make_object("spoon", 0)
