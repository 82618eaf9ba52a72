"""QD's fast kernels against the reference implementations they replace: the same bits.

Every stage of the detection has a fast implementation (the default) and its reference (the
code before it; ``QDParams(fast=False)``, ``benchmarks/bench_qd.py``'s old path). In fp32 the
two must agree exactly, stage by stage and for the whole detection; bf16 is checked for what
it is, an approximation of fp32.
"""
import numpy as np
import pytest
import torch

from stack.detection import networks
from stack.detection import qd as qd_module
from stack.detection.descriptors import (
    RotInput,
    cloud_normals,
    cloud_normals_reference,
    rot_crops,
    rot_crops_reference,
    rot_height_maps,
    rot_height_maps_reference,
)
from stack.detection.networks import choose_precision, make_network, predict, predict_reference
from stack.detection.qd import QDDetector, QDParams, _clean_cloud, _clean_cloud_reference, _downsample
from stack.geometry.hand_collision import PointGrid
from stack.geometry.normals import estimate_normals, estimate_normals_reference, face_viewpoint


def _same_fp32_bits() -> bool:
    """Whether this CPU's torch / oneDNN kernels give the fast predict (channels-last) the same
    fp32 bits as the module's NCHW forward: so with the AVX-512 kernels of this project's
    machine; not with the AVX2 ones (ATEN_CPU_CAPABILITY=avx2, ONEDNN_MAX_CPU_ISA=AVX2). Probed
    on a small batch rather than read off the flags, since which kernels run is oneDNN's
    choice."""
    torch.manual_seed(1)
    net = make_network("rot", 32)
    x = np.random.default_rng(1).random((64, net.arch.in_channels, 32, 32)).astype(np.float32)
    return bool(np.array_equal(predict(net, x), predict_reference(net, x)))


SAME_FP32_BITS = _same_fp32_bits()


def table_scene(seed=0, width=320, height=240):
    """An organised cloud of a tilted camera over a table with two boxes and a cylinder, with
    holes (NaN rows) and a few returns beyond max_depth: (points_C, X_WC)."""
    rng = np.random.default_rng(seed)
    f = 0.5 * width / np.tan(np.deg2rad(30))
    v, u = np.mgrid[0:height, 0:width]
    rays = np.stack([(u - width / 2) / f, (v - height / 2) / f, np.ones_like(u, float)], -1).reshape(-1, 3)
    c, s = np.cos(np.deg2rad(200)), np.sin(np.deg2rad(200))
    R_WC = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    X_WC = np.eye(4)
    X_WC[:3, :3], X_WC[:3, 3] = R_WC, [0.0, -0.15, 0.5]
    d = rays @ R_WC.T
    o = X_WC[:3, 3]
    t = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = -o[2] / d[:, 2]
    hit = (t_table > 0) & (np.abs(o[0] + t_table * d[:, 0]) < 0.4) & (np.abs(o[1] + t_table * d[:, 1]) < 0.4)
    t[hit] = t_table[hit]
    for lo, hi in (((-0.08, -0.05, 0.0), (-0.02, 0.02, 0.09)), ((0.03, 0.0, 0.0), (0.09, 0.05, 0.05))):
        lo, hi = np.asarray(lo), np.asarray(hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lo - o) / d, (hi - o) / d
        tn, tf = np.minimum(a, b).max(axis=1), np.maximum(a, b).min(axis=1)
        box = (tn <= tf) & (tn > 0) & (tn < t)
        t[box] = tn[box]
    # a vertical cylinder of radius 3 cm at (0, 0.08), 12 cm high
    dx, dy, ox, oy = d[:, 0], d[:, 1], o[0], o[1] - 0.08
    qa, qb, qc = dx ** 2 + dy ** 2, 2 * (ox * dx + oy * dy), ox ** 2 + oy ** 2 - 0.03 ** 2
    disc = qb ** 2 - 4 * qa * qc
    with np.errstate(invalid="ignore"):
        tc = (-qb - np.sqrt(disc)) / (2 * qa)
    zc = o[2] + tc * d[:, 2]
    cyl = (disc > 0) & (tc > 0) & (tc < t) & (zc >= 0) & (zc <= 0.12)
    t[cyl] = tc[cyl]
    depth = t / np.linalg.norm(rays, axis=1) * np.linalg.norm(d, axis=1)
    p = rays * (depth + rng.normal(0, 5e-4, len(depth)))[:, None]
    p[~np.isfinite(t)] = np.nan
    p[rng.random(len(p)) < 0.01] = np.nan
    p[rng.choice(len(p), 50, replace=False)] *= 8.0          # returns far beyond max_depth
    return p, X_WC


@pytest.fixture(scope="module")
def scene():
    return table_scene()


def test_one_pass_cleaning_and_downsampling_equals_the_sort(scene):
    p, _ = scene
    for P in (QDParams(), QDParams(max_points=5000, voxel=0.004), QDParams(max_points=10 ** 9)):
        q, rows, reason = _clean_cloud(p, P, downsample=True)
        q0, rows0, reason0 = _clean_cloud_reference(p, P)
        q0, rows0 = _downsample(q0, rows0, P)
        assert reason == reason0 == ""
        np.testing.assert_array_equal(rows, rows0)
        np.testing.assert_array_equal(q, q0)
    assert len(_clean_cloud(p, QDParams(), downsample=True)[0]) < np.isfinite(p).all(axis=1).sum()
    # unusable clouds say the same
    for bad in (np.zeros((0, 3)), np.full((10, 3), np.nan), np.full((10, 3), 5.0)):
        reason = _clean_cloud(bad, QDParams(), downsample=True)[2]
        assert reason == _clean_cloud_reference(bad, QDParams())[2] != ""


def test_counting_sort_grid_equals_the_argsort_grid(scene):
    p, _ = scene
    q = p[np.isfinite(p).all(axis=1)]
    rng = np.random.default_rng(3)
    for pts, cell in ((q, 0.01), (q, 0.003), (rng.normal(size=(5000, 3)), 1e-4),   # 1e-4: the cell grows
                      (np.zeros((7, 3)), 0.01), (q[:1], 0.01), (np.zeros((0, 3)), 0.01)):
        a, b = PointGrid.build(pts, cell), PointGrid.build_reference(pts, cell)
        for f in ("points", "order", "origin", "dims", "cell_start"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        assert a.cell_size == b.cell_size


def test_height_maps_and_crops_equal_their_references(scene):
    p, _ = scene
    q = _clean_cloud(p, QDParams(), downsample=True)[0]
    rng = np.random.default_rng(1)
    for cfg in (RotInput(), RotInput(size=16, cell=0.005)):
        a, b = rot_height_maps(q, cfg), rot_height_maps_reference(q, cfg)
        np.testing.assert_array_equal(a.origin, b.origin)
        for ma, mb in zip(a.maps, b.maps):
            np.testing.assert_array_equal(ma, mb)
        # cloud points, and points outside the cloud (windows clamped to the maps' edges)
        centres = np.r_[q[rng.choice(len(q), 300, replace=False)], [q.min(axis=0) - 0.3, q.max(axis=0) + 0.2]]
        np.testing.assert_array_equal(rot_crops(a, centres, cfg), rot_crops_reference(b, centres, cfg))
        assert rot_crops(a, centres[:0], cfg).shape == (0, *cfg.shape)
    c = q.mean(axis=0) + 0.01
    np.testing.assert_array_equal(rot_height_maps(q, center_C=c).maps[0],
                                  rot_height_maps_reference(q, center_C=c).maps[0])


def test_normals_kernel_equals_numpy_eigh(scene):
    p, _ = scene
    q = _clean_cloud(p, QDParams(), downsample=True)[0]
    grid = PointGrid.build(q)
    for radius, min_n in ((0.01, 3), (0.004, 10)):
        a, b = estimate_normals(grid, radius, min_neighbours=min_n), estimate_normals_reference(
            grid, radius, min_neighbours=min_n)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert 0 < a[1].sum() < len(q) or min_n == 3
    mask = np.zeros(len(q), bool)
    mask[::7] = True
    np.testing.assert_array_equal(cloud_normals(q, grid=grid, mask=mask),
                                  cloud_normals_reference(q, grid=grid, mask=mask))
    off_cloud = np.array([[0.0, 0.0, 9.0], [0.0, 0.0, 0.45]])   # no neighbours; maybe a few
    np.testing.assert_array_equal(estimate_normals(q, 0.01, query_points=off_cloud)[0],
                                  estimate_normals_reference(q, 0.01, query_points=off_cloud)[0])


def test_a_normal_faces_the_camera_whatever_sign_lapack_gave_it():
    """n and -n give the same normal: facing the viewpoint, or, seen edge-on (perpendicular to
    the view ray, where two LAPACK builds were seen to disagree), with its largest component
    positive."""
    n = np.array([[0.0, 0.0, -1.0],                     # faces away: flipped
                  [0.6, 0.0, 0.8],                      # faces the camera: kept
                  [-0.998, 0.0, 0.0612],                # edge-on (to_view along y): lead made +
                  [0.0, 0.0, 0.0]])                     # no normal: stays zero
    n[2] /= np.linalg.norm(n[2])
    to_view = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]])
    a, b = face_viewpoint(n, to_view), face_viewpoint(-n, to_view)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[:2], [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    assert a[2, 0] > 0 and a[2, 2] < 0 and not a[3].any()
    assert face_viewpoint(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0, 3)


@pytest.mark.parametrize("kind, n", [("rot", 300), ("gc", 1100)])   # 1100: two FC batches
def test_fast_predict_equals_the_module_forward(kind, n):
    torch.manual_seed(0)
    net = make_network(kind, 32)
    rng = np.random.default_rng(0)
    x = rng.random((n, net.arch.in_channels, 32, 32)) * (rng.random((n, 1, 32, 32)) < 0.6)
    x = x.astype(np.float32)
    if SAME_FP32_BITS:
        np.testing.assert_array_equal(predict(net, x), predict_reference(net, x))
    else:  # torch's AVX2 kernels sum channels-last convolutions in another order
        np.testing.assert_allclose(predict(net, x), predict_reference(net, x), rtol=1e-5, atol=1e-6)
    assert predict(net, x[:0]).shape == (0, net.arch.outputs)
    b = predict(net, x, bf16=True)
    assert b.dtype == np.float32 and b.shape == (n, net.arch.outputs)
    np.testing.assert_allclose(b, predict_reference(net, x), atol=0.05)


@pytest.mark.parametrize("networks", ["the same", "fast"])
def test_fast_detection_equals_the_reference_detection(scene, networks, monkeypatch):
    """Every fast stage gives the reference's bits. With ``networks="the same"`` both paths run
    the networks by predict_reference, so this holds on every CPU; with ``"fast"`` the fast
    predict too, bit for bit where torch runs its AVX-512 kernels."""
    if networks == "the same":
        monkeypatch.setattr(qd_module, "predict", predict_reference)
    elif not SAME_FP32_BITS:
        pytest.skip(f"torch's kernels here ({torch.backends.cpu.get_cpu_capability()}) round the "
                    "channels-last convolutions differently from NCHW ones (AVX-512: the same bits)")
    p, X_WC = scene
    for mode, params in (("qd", {}), ("qd", {"network_min_height": 0.005}), ("qd-rot", {})):
        fast = QDDetector.load(mode=mode, params=QDParams(bf16=False, **params))
        ref = QDDetector.load(mode=mode, params=QDParams(fast=False, bf16=False, **params))
        a = fast.detect_cloud(p, X_WC=X_WC, table_z=0.0)
        b = ref.detect_cloud(p, X_WC=X_WC, table_z=0.0)
        assert len(a) > 20 and fast.last_reason == ref.last_reason == ""
        for f in ("poses", "widths", "scores"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        for k in b.info:
            np.testing.assert_array_equal(a.info[k], b.info[k])
        assert set(fast.last_timing) == set(ref.last_timing)
        assert fast.last_counts == ref.last_counts and fast.last_counts["placed"] >= len(a)
    # given samples: no downsampling on either path
    sample = np.flatnonzero(np.isfinite(p).all(axis=1) & (np.abs(p).max(axis=1) < 1.5))[::400]
    a = QDDetector.load(params=QDParams(bf16=False)).detect_cloud(p, sample_indices=sample)
    b = QDDetector.load(params=QDParams(fast=False, bf16=False)).detect_cloud(p, sample_indices=sample)
    np.testing.assert_array_equal(a.poses, b.poses)
    if SAME_FP32_BITS:
        np.testing.assert_array_equal(a.scores, b.scores)
    else:  # the two paths batch GC's images differently, and torch's AVX2 kernels round by batch
        np.testing.assert_allclose(a.scores, b.scores, atol=2e-3)   # (5e-4 seen on an AVX2 EPYC)


def test_precision_is_chosen_from_the_cpu(monkeypatch):
    arch = make_network("gc", 32).arch
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)
    monkeypatch.setattr(networks, "_CHOICES", {})
    monkeypatch.setattr(networks, "cpu_flags", lambda: frozenset({"avx2", "fma"}))
    c = choose_precision(arch, batch=16)
    assert c["choice"] == "fp32" and "no usable" in c["reason"] and "fp32_ms" not in c
    monkeypatch.setattr(networks, "_CHOICES", {})
    monkeypatch.setattr(networks, "cpu_flags", lambda: frozenset({"avx512f", "avx512_bf16", "amx_bf16"}))
    c = choose_precision(arch, batch=16)
    assert c["choice"] == "bf16" and c["flags"] == ["amx_bf16", "avx512_bf16"] and "fp32_ms" not in c
    monkeypatch.setattr(networks, "_CHOICES", {})
    monkeypatch.setattr(networks, "cpu_flags", lambda: frozenset({"avx512f", "avx512_bf16"}))
    c = choose_precision(arch, batch=16)
    assert c["choice"] == "bf16" and c["flags"] == ["avx512_bf16"] and "fp32_ms" not in c
    assert choose_precision(arch, batch=16) is c                  # chosen once
    det = QDDetector.load()                                          # the default: bf16=None
    assert det.params.bf16 is None and set(det.precision) == {"rot", "gc"}
    assert set(det.precision.values()) <= {"fp32", "bf16"}
    assert det.precision["gc"] == choose_precision(det.gc.net.arch, batch=256)["choice"]
    assert QDDetector.load(params=QDParams(bf16=True)).precision == {"rot": "bf16", "gc": "bf16"}
    assert QDDetector.load(params=QDParams(bf16=False)).precision == {"rot": "fp32", "gc": "fp32"}


def test_a_onednn_cap_takes_away_the_bf16_it_excludes(monkeypatch):
    """ONEDNN_MAX_CPU_ISA set below bf16: oneDNN would emulate it, so fp32 is chosen however
    the CPU is built; a cap at AVX512_CORE_BF16 takes away AMX only."""
    arch = make_network("gc", 32).arch
    monkeypatch.setattr(networks, "cpu_flags", lambda: frozenset({"avx512f", "avx512_bf16", "amx_bf16"}))
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)
    for cap, usable in (("", ["amx_bf16", "avx512_bf16"]), ("ALL", ["amx_bf16", "avx512_bf16"]),
                        ("avx2", []), ("AVX512_CORE", []), ("AVX512_CORE_BF16", ["avx512_bf16"])):
        monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", cap)
        assert networks.usable_bf16_flags() == usable, cap
    monkeypatch.setattr(networks, "_CHOICES", {})
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")
    c = choose_precision(arch, batch=16)
    assert c["choice"] == "fp32" and "ONEDNN_MAX_CPU_ISA" in c["reason"] and "fp32_ms" not in c


def test_machine_state_names_the_cpu_and_the_flags_that_choose_the_precision(monkeypatch):
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)
    monkeypatch.setattr(networks, "cpu_flags", lambda: frozenset({"avx512f", "avx512_bf16", "amx_bf16"}))
    state = networks.machine_state()
    assert state["bf16_flags"] == ["amx_bf16", "avx512_bf16"] and state["cpu"]
    monkeypatch.setattr(networks, "cpu_flags", lambda: frozenset({"avx2", "fma"}))
    assert networks.machine_state()["bf16_flags"] == []
