"""The depth camera's noise model (stack.geometry.depth_noise), in the renderer and the loop's camera."""
import numpy as np
import pytest
import trimesh

from stack.data.generate import BadInput, DataConfig
from stack.geometry.cloud import Intrinsics
from stack.geometry.depth_noise import NAMED, DepthNoise, depth_edges, depth_noise
from stack.groundtruth.render import render_view

K = Intrinsics.from_fov(640, 480, 58.0)


def test_exact_model_changes_nothing_but_marks_no_return_as_inf():
    d = np.full((4, 5), 0.5)
    d[0, 0], d[1, 1], d[2, 2] = 0.0, np.nan, np.inf
    out = depth_noise("none").apply(d, K.fx, np.random.default_rng(0))
    seen = np.isfinite(d) & (d > 0)
    np.testing.assert_array_equal(out[seen], d[seen])
    assert np.isinf(out[~seen]).all()


@pytest.mark.parametrize("z", [0.55, 1.2])
def test_axial_noise_grows_with_depth_as_the_model_says(z):
    model = DepthNoise(axial_a=0.0012, axial_b=0.0019)
    out = model.apply(np.full((200, 200), z), K.fx, np.random.default_rng(1))
    assert np.isfinite(out).all()
    assert out.std() == pytest.approx(model.sigma(z), rel=0.05)
    assert abs(out.mean() - z) < 3 * model.sigma(z) / 200
    assert model.sigma(1.2) > 1.9 * model.sigma(0.55)


def test_disparity_steps():
    model = DepthNoise(disparity_step=0.125)
    z = np.linspace(0.5, 0.6, 4001)[None]
    out = model.apply(z, K.fx, np.random.default_rng(0))
    levels = np.unique(out)
    fb = K.fx * model.baseline
    # every value is the depth of a whole number of eighth-pixels of disparity, the nearest one
    disparity = fb / levels / 0.125
    np.testing.assert_allclose(disparity, np.round(disparity), atol=1e-6)
    step_at = np.diff(levels)
    np.testing.assert_allclose(step_at, levels[1:] ** 2 / fb * 0.125, rtol=0.02)
    assert np.abs(out - z).max() <= 0.5 * step_at.max() + 1e-9


def test_dropout_at_depth_edges_only():
    d = np.full((100, 100), 0.6)
    d[30:70, 30:70] = 0.5                                   # a box top 10 cm above the table
    edges = depth_edges(d, 0.01, 1)
    assert edges[30, 50] and edges[29, 50] and not edges[50, 50] and not edges[10, 10]
    assert edges.sum() == (4 * 40 - 4) + 4 * 40              # the ring inside the step and the one outside
    model = DepthNoise(edge_dropout=0.5, edge_width=1)
    lost = np.isinf(model.apply(d, K.fx, np.random.default_rng(2)))
    assert not (lost & ~edges).any()
    assert lost[edges].mean() == pytest.approx(0.5, abs=0.08)
    assert depth_edges(d, 0.01, 2).sum() > edges.sum()       # a wider band


def test_bad_parameters_and_names_are_refused():
    with pytest.raises(ValueError, match="dropout"):
        DepthNoise(dropout=1.5)
    with pytest.raises(ValueError, match="axial_a"):
        DepthNoise(axial_a=-1.0)
    with pytest.raises(ValueError, match="structured_light"):
        depth_noise("kinnect")
    with pytest.raises(BadInput, match="depth-noise"):
        DataConfig("household", views=1, samples=10, objects=1, depth_noise="kinnect").validate()
    assert "depth_noise" not in DataConfig("household", views=1, samples=10, objects=1).to_dict()
    assert DataConfig("household", views=1, samples=10, objects=1,
                      depth_noise="structured_light").to_dict()["depth_noise"] == "structured_light"


def test_rendered_view_with_the_camera_model():
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])                   # looking down at the box from 0.55 m
    X[2, 3] = 0.55
    clean = render_view(box, X)
    model = NAMED["structured_light"]
    a = render_view(box, X, depth_noise=model, rng=3)
    b = render_view(box, X, depth_noise=model, rng=3)
    np.testing.assert_array_equal(a.points_C, b.points_C)                 # seeded
    assert 0.9 * len(clean.points_C) < len(a.points_C) < len(clean.points_C)   # some returns lost
    assert len(a.points_C) == len(a.normals_C) == len(a.pixels)
    # the kept points stay on their pixels' rays, with their triangles' normals
    kept = {tuple(p): i for i, p in enumerate(clean.pixels)}
    j = np.array([kept[tuple(p)] for p in a.pixels])
    np.testing.assert_allclose(a.points_C[:, :2] / a.points_C[:, 2:],
                               clean.points_C[j, :2] / clean.points_C[j, 2:], atol=1e-9)
    np.testing.assert_allclose(a.normals_C, clean.normals_C[j])
    dz = a.points_C[:, 2] - clean.points_C[j, 2]
    assert 0.5 * model.sigma(0.52) < dz.std() < 2 * model.sigma(0.52)
    with pytest.raises(ValueError, match="rng"):
        render_view(box, X, depth_noise=model)
