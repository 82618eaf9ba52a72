"""Reading a user's clouds, depth images, intrinsics and poses (stack.io.cloud_files), and every
refusal with its message."""
import numpy as np
import open3d as o3d
import pytest
import yaml
from PIL import Image

from stack.geometry.cloud import Intrinsics, depth_to_points
from stack.io.cloud_files import InputError, read_input, read_intrinsics, read_pose

K = Intrinsics(40, 30, 35.0, 36.0, 19.5, 14.5)


def _cloud(n=500, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([-0.2, -0.15, 0.4], [0.2, 0.15, 0.7], (n, 3))


def _write_o3d(path, points):
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(points)
    assert o3d.io.write_point_cloud(str(path), pc)
    return path


def _intrinsics_file(path, K=K, **extra):
    d = {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy, "width": K.width, "height": K.height, **extra}
    path.write_text(yaml.safe_dump(d))
    return path


def _depth(seed=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.45, 0.65, (K.height, K.width))
    d[rng.random(d.shape) < 0.1] = 0.0  # no return
    return d


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_ply_and_pcd_clouds_with_nan_rows(tmp_path, suffix):
    p = _cloud()
    p[[3, 7]] = np.nan
    data = read_input(_write_o3d(tmp_path / f"c{suffix}", p))
    assert data.kind == "cloud" and data.rows == 500 and data.dropped == 2 and len(data.points) == 498
    np.testing.assert_allclose(data.points, p[np.isfinite(p).all(axis=1)], atol=1e-6)
    assert data.summary()["non_finite_dropped"] == 2 and data.summary()["points_in"] == 500
    assert data.summary()["points_used"] == 498


def test_numpy_clouds_flat_organised_structured_and_npz(tmp_path):
    p = _cloud(600)
    np.save(tmp_path / "a.npy", p)
    np.testing.assert_array_equal(read_input(tmp_path / "a.npy").points, p)
    np.save(tmp_path / "org.npy", p.reshape(20, 30, 3))
    np.testing.assert_array_equal(read_input(tmp_path / "org.npy").points, p)
    s = np.zeros(len(p), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("rgb", "f4")])
    s["x"], s["y"], s["z"] = p.T
    np.save(tmp_path / "s.npy", s)
    np.testing.assert_allclose(read_input(tmp_path / "s.npy").points, p, atol=1e-6)
    np.savez(tmp_path / "n.npz", points=p, other=np.zeros(3))
    np.testing.assert_array_equal(read_input(tmp_path / "n.npz").points, p)
    np.savez(tmp_path / "two.npz", a=p, b=p)
    with pytest.raises(InputError, match="name the cloud 'points'"):
        read_input(tmp_path / "two.npz")
    # --scale: a cloud in millimetres read as metres
    np.save(tmp_path / "mm.npy", 1000 * p)
    np.testing.assert_allclose(read_input(tmp_path / "mm.npy", scale=0.001).points, p)


def test_files_that_are_not_clouds_are_refused(tmp_path):
    garbage = bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8))
    (tmp_path / "g.ply").write_bytes(garbage)
    with pytest.raises(InputError, match="not a PLY file"):
        read_input(tmp_path / "g.ply")
    (tmp_path / "t.pcd").write_text("hello, this is a text file\n")
    with pytest.raises(InputError, match="not a PCD file"):
        read_input(tmp_path / "t.pcd")
    whole = _write_o3d(tmp_path / "whole.ply", _cloud()).read_bytes()
    (tmp_path / "cut.ply").write_bytes(whole[: len(whole) // 2])
    with pytest.raises(InputError, match="truncated"):
        read_input(tmp_path / "cut.ply")
    whole = _write_o3d(tmp_path / "whole.pcd", _cloud()).read_bytes()
    (tmp_path / "cut.pcd").write_bytes(whole[: len(whole) - 100])
    with pytest.raises(InputError, match="truncated"):
        read_input(tmp_path / "cut.pcd")
    text = "\n".join(" ".join(map(str, r)) for r in _cloud(10))
    (tmp_path / "cut_ascii.ply").write_text("ply\nformat ascii 1.0\nelement vertex 20\nproperty float x\n"
                                            "property float y\nproperty float z\nend_header\n" + text)
    with pytest.raises(InputError, match="truncated"):
        read_input(tmp_path / "cut_ascii.ply")
    (tmp_path / "g.npy").write_bytes(garbage)
    with pytest.raises(InputError, match="not a NumPy .npy file"):
        read_input(tmp_path / "g.npy")
    (tmp_path / "g.npz").write_bytes(garbage)
    with pytest.raises(InputError, match="not a NumPy .npz archive"):
        read_input(tmp_path / "g.npz")
    np.save(tmp_path / "four.npy", np.zeros((100, 4)))
    with pytest.raises(InputError, match=r"expected an N x 3 cloud in metres \(the first three columns"):
        read_input(tmp_path / "four.npy")
    np.save(tmp_path / "t3.npy", _cloud().T)
    with pytest.raises(InputError, match="transpose it"):
        read_input(tmp_path / "t3.npy")
    np.save(tmp_path / "str.npy", np.array(["a", "b", "c"]))
    with pytest.raises(InputError, match="not numbers"):
        read_input(tmp_path / "str.npy")
    (tmp_path / "c.xyz").write_text("0 0 1\n")
    with pytest.raises(InputError, match="unknown suffix '.xyz'"):
        read_input(tmp_path / "c.xyz")
    with pytest.raises(InputError, match="does not exist"):
        read_input(tmp_path / "missing.ply")


def test_empty_all_nan_and_millimetre_clouds_are_refused(tmp_path):
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    with pytest.raises(InputError, match="empty cloud"):
        read_input(tmp_path / "empty.npy")
    (tmp_path / "empty.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                        "property float y\nproperty float z\nend_header\n")
    with pytest.raises(InputError, match="empty cloud"):
        read_input(tmp_path / "empty.ply")
    np.save(tmp_path / "nan.npy", np.full((50, 3), np.nan))
    with pytest.raises(InputError, match="all 50 points are NaN"):
        read_input(tmp_path / "nan.npy")
    _write_o3d(tmp_path / "mm.pcd", 1000 * _cloud())
    with pytest.raises(InputError, match="millimetres: divide the points by 1000, or pass --scale 0.001"):
        read_input(tmp_path / "mm.pcd")


def test_depth_images_png_npy_and_their_checks(tmp_path):
    d = _depth()
    mm = np.round(d * 1000).astype(np.uint16)
    Image.fromarray(mm).save(tmp_path / "d.png")
    cam = _intrinsics_file(tmp_path / "cam.yaml")
    data = read_input(tmp_path / "d.png", intrinsics=cam)  # PNG: millimetres by default
    expect = depth_to_points(np.where(mm > 0, mm / 1000.0, np.nan), K, depth_min=0.0, depth_max=np.inf)
    np.testing.assert_allclose(data.points, expect, atol=1e-12)
    assert data.kind == "depth image" and data.rows == K.width * K.height
    assert data.dropped == int((mm == 0).sum()) and data.depth_scale == 0.001
    assert data.summary()["without_depth"] == data.dropped and data.summary()["pixels"] == 1200
    np.save(tmp_path / "d.npy", np.where(d > 0, d, np.nan))  # metres, NaN without depth
    np.testing.assert_allclose(read_input(tmp_path / "d.npy", intrinsics=cam).points,
                               depth_to_points(d, K, depth_min=1e-9, depth_max=np.inf), atol=1e-12)

    with pytest.raises(InputError, match="needs the camera's intrinsics, --intrinsics FILE"):
        read_input(tmp_path / "d.png")
    with pytest.raises(InputError, match="needs the camera's intrinsics"):
        read_input(tmp_path / "d.npy")
    other = _intrinsics_file(tmp_path / "other.yaml", Intrinsics(64, 48, 50.0, 50.0, 32.0, 24.0))
    with pytest.raises(InputError, match="40 x 30 pixels, the intrinsics say 64 x 48"):
        read_input(tmp_path / "d.png", intrinsics=other)
    Image.fromarray((d * 200).astype(np.uint8)).save(tmp_path / "gray.png")
    with pytest.raises(InputError, match="8-bit"):
        read_input(tmp_path / "gray.png", intrinsics=cam)
    Image.fromarray(np.zeros((K.height, K.width, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(InputError, match="colour"):
        read_input(tmp_path / "rgb.png", intrinsics=cam)
    (tmp_path / "bad.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(InputError, match="not a readable PNG"):
        read_input(tmp_path / "bad.png", intrinsics=cam)
    metres_scale = _intrinsics_file(tmp_path / "m.yaml", depth_scale=1.0)
    with pytest.raises(InputError, match="looks like millimetres: set depth_scale: 0.001"):
        read_input(tmp_path / "d.png", intrinsics=metres_scale)


def test_exr_depth(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    d = _depth().astype(np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"Z": d}) as f:
        f.write(str(tmp_path / "d.exr"))
    cam = _intrinsics_file(tmp_path / "cam.yaml")
    data = read_input(tmp_path / "d.exr", intrinsics=cam)
    np.testing.assert_allclose(data.points, depth_to_points(d, K, depth_min=1e-9, depth_max=np.inf),
                               atol=1e-6)
    (tmp_path / "bad.exr").write_bytes(b"not an exr")
    with pytest.raises(InputError, match="not a readable OpenEXR image"):
        read_input(tmp_path / "bad.exr", intrinsics=cam)


def test_intrinsics_files_are_checked(tmp_path):
    K2, scale = read_intrinsics(_intrinsics_file(tmp_path / "a.yaml", depth_scale=0.001))
    assert K2 == K and scale == 0.001
    assert read_intrinsics(_intrinsics_file(tmp_path / "b.yaml"))[1] is None
    (tmp_path / "c.yaml").write_text("fx: 1\nfy: 1\ncx: 0\n")
    with pytest.raises(InputError, match=r"missing \['cy', 'width', 'height'\]"):
        read_intrinsics(tmp_path / "c.yaml")
    with pytest.raises(InputError, match=r"unknown key\(s\) \['focal'\]"):
        read_intrinsics(_intrinsics_file(tmp_path / "d.yaml", focal=3))
    with pytest.raises(InputError, match="not units per metre as in Open3D: use 0.001"):
        read_intrinsics(_intrinsics_file(tmp_path / "e.yaml", depth_scale=1000))
    with pytest.raises(InputError, match="whole numbers"):
        read_intrinsics(_intrinsics_file(tmp_path / "f.yaml", Intrinsics(40.5, 30, 1.0, 1.0, 0.0, 0.0)))
    (tmp_path / "g.yaml").write_text("fx: [1\n")
    with pytest.raises(InputError, match="not readable yaml"):
        read_intrinsics(tmp_path / "g.yaml")


def _pose():
    c, s = np.cos(0.4), np.sin(0.4)
    X = np.eye(4)
    X[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]] @ np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [0.1, -0.2, 0.55]
    return X


def test_camera_poses_from_npy_txt_and_yaml(tmp_path):
    X = _pose()
    np.save(tmp_path / "p.npy", X)
    np.savetxt(tmp_path / "p.txt", X)
    (tmp_path / "p.yaml").write_text(yaml.safe_dump({"X_WC": X.tolist()}))
    (tmp_path / "q.yaml").write_text(yaml.safe_dump(X.tolist()))
    for name in ("p.npy", "p.txt", "p.yaml", "q.yaml"):
        np.testing.assert_allclose(read_pose(tmp_path / name), X, atol=1e-12)


@pytest.mark.parametrize("change,message", [
    (lambda X: X[:3, :3].__imul__(1.05), "not orthonormal"),
    (lambda X: X[:3, 0].__imul__(-1.0), "det R = -1.0000, not 1"),
    (lambda X: X[3].__setitem__(slice(None), [0, 0, 1, 1]), "bottom row is"),
    (lambda X: X[:3, 3].__imul__(1000.0), "millimetres"),
    (lambda X: X.__setitem__((0, 0), np.nan), "non-finite"),
])
def test_poses_that_are_not_rigid_are_refused(tmp_path, change, message):
    X = _pose()
    change(X)
    np.savetxt(tmp_path / "p.txt", X)
    with pytest.raises(InputError, match=message):
        read_pose(tmp_path / "p.txt")


def test_pose_files_of_another_shape_or_kind(tmp_path):
    np.savetxt(tmp_path / "p.txt", np.eye(3))
    with pytest.raises(InputError, match=r"must be a 4x4 matrix, got shape \(3, 3\)"):
        read_pose(tmp_path / "p.txt")
    (tmp_path / "words.txt").write_text("a b c d\n")
    with pytest.raises(InputError, match="holds no 4x4 matrix"):
        read_pose(tmp_path / "words.txt")
    (tmp_path / "p.json").write_text("{}")
    with pytest.raises(InputError, match="unknown suffix"):
        read_pose(tmp_path / "p.json")
    with pytest.raises(InputError, match="does not exist"):
        read_pose(tmp_path / "nope.npy")
