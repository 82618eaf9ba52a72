"""GPD-style candidates (stack.detection.gpd): frames on known surfaces, candidates on a rendered scene.

Collision and closing-region checks use a plain-numpy reference of the hand's boxes (docs/DESIGN.md
/ stack.geometry.hand), written out here independently of the numba kernels.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stack.detection.gpd import (
    UNIFORM_SCORE,
    GPDCandidateGenerator,
    GPDDetector,
    estimate_local_frames,
    orientation_angles,
    placement_offsets,
)
from stack.detection.interface import DetectorError, Observation
from stack.detection.networks import cpu_flags
from stack.geometry.hand import default_hand
from stack.geometry.normals import estimate_normals
from stack.geometry.push import VALID, push_offsets

HAND = default_hand()


# --------------------------------------------------------------------------------------------
# Helpers.


def render_points_C(meshes_W, X_WC, width=160, height=120, fov_x_deg=60.0):
    """Single-view cloud in C (z forward, x right, y down) of trimesh meshes in W, by ray cast."""
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes_W:
        scene.add_triangles(o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    f = 0.5 * width / np.tan(0.5 * np.deg2rad(fov_x_deg))
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    d_C = np.stack([(u - 0.5 * (width - 1)) / f, (v - 0.5 * (height - 1)) / f,
                    np.ones(u.shape)], axis=-1).reshape(-1, 3)
    d_W = d_C @ X_WC[:3, :3].T
    rays = np.concatenate([np.broadcast_to(X_WC[:3, 3], d_W.shape), d_W], axis=1)
    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    hit = np.isfinite(t)
    return d_C[hit] * t[hit, None]


def camera_above(tilt_deg=20.0, position=(0.0, -0.2, 0.55)):
    """X_WC of a camera looking down at the table origin, tilted about x_W."""
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("x", tilt_deg, degrees=True).as_matrix() @ np.diag([1, -1, -1])
    X[:3, 3] = position
    return X


def box_on_table_scene():
    table = trimesh.creation.box([0.8, 0.8, 0.02]).apply_translation([0, 0, -0.01])
    box = trimesh.creation.box([0.06, 0.04, 0.08]).apply_translation([0.0, 0.0, 0.04])
    X_WC = camera_above()
    return render_points_C([table, box], X_WC), X_WC


def to_G(points, X):
    return (points - X[:3, 3]) @ X[:3, :3]


def reference_collides(points, X, hand, inflate=0.0):
    """Fully open hand at X: any point in a finger or the palm box (closed boxes, each grown
    by ``inflate`` on every side)."""
    p = to_G(points, X)
    e = inflate
    h, f, d, pd, D = (hand.hand_height / 2, hand.finger_width, hand.finger_depth / 2,
                      hand.palm_depth, hand.outer_diameter / 2)
    a = hand.max_aperture / 2
    in_x = np.abs(p[:, 0]) <= h + e
    fingers = (in_x & (np.abs(p[:, 2]) <= d + e) & (np.abs(p[:, 1]) >= a - e)
               & (np.abs(p[:, 1]) <= a + f + e))
    palm = in_x & (np.abs(p[:, 1]) <= D + e) & (p[:, 2] <= -d + e) & (p[:, 2] >= -d - pd - e)
    return bool(np.any(fingers | palm))


def reference_closing(points, X, hand):
    half = np.array([hand.hand_height, hand.max_aperture, hand.finger_depth]) / 2
    p = to_G(points, X)
    return p[np.all(np.abs(p) <= half, axis=1)]


@pytest.fixture(scope="module")
def scene():
    points_C, X_WC = box_on_table_scene()
    height_W = points_C @ X_WC[2, :3] + X_WC[2, 3]
    gen = GPDCandidateGenerator(HAND, n_samples=150, seed=0)
    grasps = gen.generate(points_C, sample_mask=height_W > 0.01)
    return points_C, X_WC, gen, grasps


# --------------------------------------------------------------------------------------------
# Normals and frames.


def test_normals_on_a_tilted_plane_face_the_camera():
    rng = np.random.default_rng(0)
    n_true = Rotation.from_euler("xy", [25, -30], degrees=True).apply([0, 0, -1.0])
    t1 = np.cross(n_true, [1.0, 0, 0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n_true, t1)
    st = rng.uniform(-0.1, 0.1, (8000, 2))
    pts = np.array([0.0, 0.0, 0.6]) + st[:, :1] * t1 + st[:, 1:] * t2
    normals, ok = estimate_normals(pts, 0.015)
    assert ok.all(), "every point of a dense plane has enough neighbours"
    np.testing.assert_allclose(normals, np.broadcast_to(n_true, normals.shape), atol=1e-6,
                               err_msg="plane normals should equal the true normal, camera side")
    frames = estimate_local_frames(pts, np.arange(0, 8000, 97))
    np.testing.assert_allclose(frames.normals, np.broadcast_to(n_true, frames.normals.shape), atol=1e-6)
    # Frames are orthonormal and right-handed; on a plane the curvature axis is tangent.
    R = frames.rotations
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    np.testing.assert_allclose(frames.curvature_axes @ n_true, 0.0, atol=1e-6)


def test_normals_on_a_sphere_point_outwards_to_the_camera():
    rng = np.random.default_rng(1)
    centre, r = np.array([0.02, -0.01, 0.5]), 0.05
    d = rng.normal(size=(30000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[d @ (-centre) > 0.2 * np.linalg.norm(centre)]  # the part the camera sees
    pts = centre + r * d
    inner = np.flatnonzero(d @ (-centre) > 0.4 * np.linalg.norm(centre))  # away from the rim
    idx = rng.choice(inner, 200, replace=False)
    frames = estimate_local_frames(pts, idx, normal_radius=0.01, frame_radius=0.01)
    assert len(frames) == 200
    cos = np.einsum("ij,ij->i", frames.normals, d[frames.sample_indices])
    worst = np.rad2deg(np.arccos(cos.min()))
    assert worst < 5, f"sphere normals off by up to {worst:.1f} deg"
    assert np.all(np.einsum("ij,ij->i", frames.normals, -frames.samples) > 0), "normals must face the camera"


def test_curvature_axis_along_a_cylinder():
    rng = np.random.default_rng(2)
    axis = Rotation.from_euler("z", 35, degrees=True).apply([1.0, 0, 0])  # across the view
    centre, r, half_len = np.array([0.0, 0.0, 0.55]), 0.03, 0.08
    e1 = np.array([0, 0, -1.0])                  # towards the camera
    e2 = np.cross(axis, e1)
    phi = rng.uniform(-0.45 * np.pi, 0.45 * np.pi, 20000)  # the visible half
    s = rng.uniform(-half_len, half_len, 20000)
    radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    pts = centre + s[:, None] * axis + r * radial
    idx = np.flatnonzero((np.abs(s) < half_len - 0.02) & (np.abs(phi) < 0.25 * np.pi))[:300]
    frames = estimate_local_frames(pts, idx)
    along = np.abs(frames.curvature_axes @ axis)
    worst = np.rad2deg(np.arccos(along.min()))
    assert worst < 5, f"curvature axis off the cylinder axis by up to {worst:.1f} deg"
    cos = np.einsum("ij,ij->i", frames.normals, radial[frames.sample_indices])
    assert cos.min() > np.cos(np.deg2rad(5)), "cylinder normals should be radial, outwards"


# --------------------------------------------------------------------------------------------
# Candidates.


def test_orientation_and_placement_sets():
    np.testing.assert_allclose(np.rad2deg(orientation_angles(8)), np.arange(-90, 90, 22.5))
    off = placement_offsets(HAND, 10)
    assert len(off) == 10 and np.all(np.abs(off) < HAND.max_aperture / 2)
    np.testing.assert_allclose(off, -off[::-1], atol=1e-15)


def test_candidates_on_a_box_are_collision_free_and_hold_points(scene):
    points_C, X_WC, gen, grasps = scene
    assert grasps.frame == "C"
    assert len(grasps) > 50, f"only {len(grasps)} candidates on a box on a table"
    np.testing.assert_array_equal(grasps.scores, UNIFORM_SCORE)
    R = grasps.poses[:, :3, :3]
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9, err_msg="grasp rotations must be orthonormal")
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9, err_msg="grasp frames must be right-handed")
    assert np.all(grasps.widths <= HAND.max_aperture + 1e-12), "width beyond the aperture"
    step = gen.deepen_step
    for i, X in enumerate(grasps.poses):
        assert not reference_collides(points_C, X, HAND), f"candidate {i} collides with the cloud"
        inside = reference_closing(points_C, X, HAND)
        assert len(inside) >= gen.min_points, f"candidate {i}: {len(inside)} closing-region points"
        need = 2 * np.abs(inside[:, 1]).max()
        assert grasps.widths[i] >= min(need, HAND.max_aperture) - 1e-9, f"candidate {i}: width below the need"
        # Pushed as far as it goes: one more step along the approach collides (or is past max).
        # (At the deepest bite the sample lies on the palm's face: a touch, so a collision; a
        # micrometre of inflation makes the reference see it through round-off.)
        bite = grasps.info["bite"][i]
        if bite + step <= gen.max_bite + 1e-12:
            X_next = X.copy()
            X_next[:3, 3] += step * X[:3, 2]
            assert reference_collides(points_C, X_next, HAND, inflate=1e-6), f"candidate {i} could go deeper"
    # The sample sits where its placement and bite say, in G.
    p_s = points_C[grasps.info["sample_index"]]
    p_sG = np.einsum("nji,nj->ni", R, p_s - grasps.positions)
    np.testing.assert_allclose(p_sG[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(p_sG[:, 1], -gen.offsets[grasps.info["placement_index"]], atol=1e-9)
    np.testing.assert_allclose(p_sG[:, 2], HAND.finger_depth / 2 - grasps.info["bite"], atol=1e-9)


def test_candidates_approach_against_the_surface(scene):
    points_C, X_WC, gen, grasps = scene
    n = grasps.info["sample_normal_C"]
    cos = np.einsum("ij,ij->i", grasps.approaches, n)
    np.testing.assert_allclose(cos, -np.cos(grasps.info["angle"]), atol=1e-9,
                               err_msg="approach = normal rotated by the orientation angle")
    assert cos.max() <= 1e-9, "no approach may point out of the surface"
    assert cos.mean() < -0.5, f"approaches should mostly oppose the normals, mean cos {cos.mean():.2f}"
    assert np.all(np.einsum("ij,ij->i", n, -points_C[grasps.info["sample_index"]]) > 0), \
        "sample normals must face the camera"
    # The box is grasped from above as well as from the sides: several orientations survive.
    assert len(np.unique(grasps.info["orientation_index"])) >= 4


def test_deterministic_for_a_seed(scene):
    points_C, X_WC, gen, grasps = scene
    height_W = points_C @ X_WC[2, :3] + X_WC[2, 3]
    again = gen.generate(points_C, sample_mask=height_W > 0.01)
    np.testing.assert_array_equal(again.poses, grasps.poses)
    np.testing.assert_array_equal(again.widths, grasps.widths)
    other = GPDCandidateGenerator(HAND, n_samples=150, seed=1).generate(points_C, sample_mask=height_W > 0.01)
    other_samples, samples = np.unique(other.info["sample_index"]), np.unique(grasps.info["sample_index"])
    assert not np.array_equal(other_samples, samples), \
        "another seed should draw other samples"


REFERENCE = Path(__file__).parent / "data" / "gpd_candidates.npz"


def reference_cases():
    with np.load(REFERENCE) as z:
        return sorted({k.rsplit("/", 1)[0] for k in z.files if k.endswith("/kwargs")})


#: The stored references were made on an Intel CPU with AVX-512 and AMX (numpy's LAPACK kernels
#: follow the CPU). An AMD EPYC with AVX-512 but no AMX picks other tangents on the table plane
#: as an AVX2 one does (146 candidates where the reference has 204), so AVX-512 alone is not enough.
REFERENCE_CPU = {"avx512f", "amx_bf16"} <= cpu_flags()


@pytest.mark.parametrize("case", reference_cases())
def test_candidates_equal_the_stored_reference(case):
    if case.startswith("scene_") and not REFERENCE_CPU:
        # The scene clouds hold the table plane. On a plane the two smaller eigenvalues of a
        # sample's normal moments are equal, so its curvature axis is any tangent direction and
        # numpy's eigh picks one by its CPU's kernels: the frames, and so the candidates, differ
        # (an AVX2 EPYC, and an AVX-512 one: 146 candidates where the reference has 204). Not a
        # change of the code; a canonical tangent on planar patches would remove it, and change
        # GPD's candidates.
        pytest.skip("the table plane's local frames are degenerate and follow the CPU's LAPACK "
                    "kernels; the references were made with AVX-512 and AMX")
    # tests/unit/data/gpd_candidates.npz holds the candidates of the code before GPD's
    # deepening moved to the shared push (stack.geometry.push), made by
    # tests/unit/data/make_gpd_candidates.py on its stored clouds: the same clouds must give
    # the same candidates, bit for bit (poses, widths, every info array) on the CPU that made
    # them; elsewhere the floating-point arrays may differ in their last bits (2.5e-14 on an
    # AVX2 EPYC: numpy's kernels sum in another order), while every count, index and flag
    # must still be the same.
    with np.load(REFERENCE) as z:
        kwargs = json.loads(str(z[f"{case}/kwargs"]))
        cloud = z[f"{kwargs.pop('cloud')}/cloud"].astype(np.float64)
        want = {k[len(case) + 1:]: z[k] for k in z.files
                if k.startswith(case + "/") and k != f"{case}/kwargs"}
    got = GPDCandidateGenerator(HAND, **kwargs).generate(cloud)
    assert len(got) == len(want["widths"]) and len(got) > 100, \
        f"{len(got)} candidates, want {len(want['widths'])}"
    assert sorted(f"info/{k}" for k in got.info) == sorted(k for k in want if k.startswith("info/"))
    same = {"poses": got.poses, "widths": got.widths, "scores": got.scores,
            **{f"info/{k}": v for k, v in got.info.items()}}
    for k, v in same.items():
        assert v.dtype == want[k].dtype, k
        if np.issubdtype(v.dtype, np.floating):
            np.testing.assert_allclose(v, want[k], rtol=0, atol=1e-12, err_msg=k)
        else:
            np.testing.assert_array_equal(v, want[k], err_msg=k)


@pytest.mark.parametrize("case", reference_cases())
def test_the_deepening_is_push_offsets(case):
    # GPD pushes in its own search kernel, from the shared push's building blocks on the points
    # it gathered per sample; push_offsets pushes the same hands (paired, from the pose at
    # init_bite, no back-off, at most max_bite, the farthest step when nothing is touched, the
    # search's boxes grown by 1e-9 m) to the same bites, bit for bit.
    with np.load(REFERENCE) as z:
        kwargs = json.loads(str(z[f"{case}/kwargs"]))
        cloud = z[f"{kwargs.pop('cloud')}/cloud"].astype(np.float64)
    gen = GPDCandidateGenerator(HAND, **kwargs)
    got = gen.generate(cloud)
    approach, closing = got.poses[:, :3, 2], got.poses[:, :3, 1]
    start = (cloud[got.info["sample_index"]] + (gen.init_bite - HAND.finger_depth / 2) * approach
             + gen.offsets[got.info["placement_index"]][:, None] * closing)
    n_steps = int(np.floor((gen.max_bite - gen.init_bite) / gen.deepen_step + 1e-9))
    offsets, status = push_offsets(
        cloud, start, got.poses[:, :3, :3],
        dataclasses.replace(HAND, palm_depth=HAND.palm_depth + gen.palm_clearance),
        step=gen.deepen_step, max_back=0.0, max_forward=n_steps * gen.deepen_step, paired=True,
        no_contact="farthest", inflate=1e-9, body=False)   # GPD's own push has no body
    assert np.all(status == VALID)
    np.testing.assert_array_equal(gen.init_bite + offsets, got.info["bite"])
    assert len(np.unique(got.info["bite"])) >= 3, "the push should end at several depths"


def test_deepen_step_at_most_the_palm_depth():
    # The deepening is the shared push, which refuses a step that could jump through the palm.
    with pytest.raises(ValueError, match="palm depth"):
        GPDCandidateGenerator(HAND, deepen_step=HAND.palm_depth + 0.001)
    GPDCandidateGenerator(HAND, deepen_step=HAND.palm_depth + 0.001, palm_clearance=0.01)


def test_empty_and_bad_clouds():
    gen = GPDCandidateGenerator(HAND, n_samples=50)
    for empty in (np.zeros((0, 3)), np.full((100, 3), np.nan), np.ones((2, 3))):
        g = gen.generate(empty)
        assert len(g) == 0 and g.frame == "C", "a cloud without usable points gives no grasps"
        assert len(g.info["sample_index"]) == 0
    for bad in (np.zeros((10, 2)), np.zeros(9), [[1, 2, 3], [4, 5]]):
        with pytest.raises(DetectorError):
            gen.generate(bad)


def test_nan_points_are_dropped():
    points_C, _ = box_on_table_scene()
    rng = np.random.default_rng(3)
    noisy = points_C.copy()
    bad = rng.choice(len(noisy), 500, replace=False)
    noisy[bad[:250], 1] = np.nan
    noisy[bad[250:], 2] = np.inf
    keep = np.isfinite(noisy).all(axis=1)
    gen = GPDCandidateGenerator(HAND, n_samples=60, seed=4)
    got = gen.generate(noisy)
    want = gen.generate(noisy[keep])
    assert len(got) > 0
    np.testing.assert_array_equal(got.poses, want.poses, err_msg="NaN rows should just be dropped")
    np.testing.assert_array_equal(np.flatnonzero(keep)[want.info["sample_index"]], got.info["sample_index"],
                                  err_msg="sample_index should name rows of the input cloud")


def test_detector_samples_above_the_table_and_uses_the_scorer():
    points_C, X_WC = box_on_table_scene()
    det = GPDDetector(HAND, n_samples=80, seed=0)
    assert det.name == "gpd"
    g = det.detect(Observation(points_C, X_WC, table_z=0.0))
    assert len(g) > 0 and g.frame == "C"
    height = points_C[g.info["sample_index"]] @ X_WC[2, :3] + X_WC[2, 3]
    assert height.min() >= 0.01, "samples must come from above the table"

    def by_height(cloud_C, grasps):  # a stand-in for GC: prefer high grasps
        return grasps.positions @ X_WC[2, :3]

    with_scorer = GPDDetector(HAND, n_samples=80, seed=0, scorer=by_height, max_grasps=10)
    scored = with_scorer.detect(Observation(points_C, X_WC, table_z=0.0))
    assert len(scored) == 10
    assert np.all(np.diff(scored.scores) <= 0), "best first"
    np.testing.assert_allclose(scored.scores[0], by_height(None, g).max())
    # score: the scorer on given hands (None without one)
    obs = Observation(points_C, X_WC, table_z=0.0)
    np.testing.assert_allclose(with_scorer.score(obs, g), by_height(None, g))
    assert det.score(obs, g) is None
    # ... on the points detect gives the scorer: those scorer_min_height above the table
    clouds = []
    recording = GPDDetector(HAND, n_samples=20, seed=0, scorer_min_height=0.01,
                            scorer=lambda c, gr: clouds.append(c) or np.zeros(len(gr)))
    recording.detect(obs)
    recording.score(obs, g)
    assert len(clouds) == 2 and len(clouds[1]) == len(clouds[0]) < len(points_C)
    np.testing.assert_array_equal(clouds[1], clouds[0])
    assert (clouds[1] @ X_WC[2, :3] + X_WC[2, 3]).min() >= 0.01
    with pytest.raises(DetectorError):
        GPDDetector(HAND, n_samples=20, scorer=lambda c, gr: np.zeros(1)).detect(
            Observation(points_C, X_WC))
    with pytest.raises(DetectorError):
        det.detect(Observation(np.zeros((4, 4)), X_WC))
