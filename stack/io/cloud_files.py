"""A user's own sensor data read from files, with checks: clouds, depth images, intrinsics, poses.

What :func:`read_input` takes (by the file's suffix):

* a point cloud, metres: ``.ply`` and ``.pcd`` (read by open3d), ``.npy`` holding an (N, 3)
  array (an organised (H, W, 3) one is flattened; a structured array with fields x, y, z is
  stacked), ``.npz`` holding one such array (or one named ``points``);
* a depth image with its intrinsics (``intrinsics=`` a yaml, :func:`read_intrinsics`): a 16-bit
  single-channel ``.png`` in millimetres (what most RGB-D cameras write: ``depth_scale`` 0.001
  by default), a ``.npy`` / ``.npz`` (H, W) array or an ``.exr`` in metres (``depth_scale`` 1 by
  default; ``.exr`` needs the ``OpenEXR`` package). Pixels of 0, NaN or inf have no depth.

Points come back in the frame they were written in (the camera frame C unless the caller says
otherwise), finite rows only, with how many rows were dropped. Every problem is an
:class:`InputError` whose message says what is wrong and what to do: a file that is no cloud
(garbage bytes, text, an array of another shape), an empty or all-NaN cloud, one in millimetres
(its median distance or its extent over ``MAX_METRES``), a depth image without intrinsics or of
another size than they say, a camera pose that is not rigid, a missing file, an unknown suffix.
"""
from __future__ import annotations

import dataclasses
import re
import zipfile
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from stack.geometry.cloud import CloudError, Intrinsics, depth_to_points

CLOUD_SUFFIXES = (".ply", ".pcd", ".npy", ".npz")
DEPTH_SUFFIXES = (".png", ".exr", ".npy", ".npz")
#: A cloud whose median distance from the camera or whose extent (1st to 99th percentile,
#: largest axis) exceeds this many units is taken to be in millimetres.
MAX_METRES = 20.0
#: The keys of an intrinsics yaml (``depth_scale`` optional: metres per depth unit).
INTRINSICS_KEYS = ("fx", "fy", "cx", "cy", "width", "height", "depth_scale")
#: Default metres per unit of a depth image, by suffix (a PNG holds millimetres).
DEFAULT_DEPTH_SCALE = {".png": 0.001, ".exr": 1.0, ".npy": 1.0, ".npz": 1.0}
#: Tolerances of a rigid pose: |R^T R - I| and |det R - 1|, and the bottom row.
ROTATION_TOLERANCE = 1e-3


class InputError(ValueError):
    """Input data that cannot be used; the message says why and what to do."""


@dataclasses.dataclass
class InputCloud:
    """The points read from one input file.

    Attributes:
      points: (M, 3) finite points, metres, in the frame of the file.
      path: the file.
      kind: "cloud" or "depth image".
      rows: points (a cloud) or pixels (a depth image) in the file.
      dropped: rows that were not finite (a cloud) or pixels without depth (a depth image).
      scale: the factor applied to the file's numbers (``--scale``; a depth image's
        ``depth_scale`` on top).
      depth: the depth image in metres (NaN without depth), or None.
      intrinsics: the depth image's intrinsics, or None.
      depth_scale: metres per depth unit, or None.
    """

    points: np.ndarray
    path: Path
    kind: str
    rows: int
    dropped: int
    scale: float = 1.0
    depth: np.ndarray | None = None
    intrinsics: Intrinsics | None = None
    depth_scale: float | None = None

    def summary(self) -> dict:
        """The JSON of what was read (no arrays): a cloud's ``points_in`` and
        ``non_finite_dropped``, a depth image's ``pixels`` and ``without_depth`` and its
        intrinsics; ``points_used``, the finite points passed on."""
        out = {"path": str(self.path), "format": self.path.suffix.lower(), "kind": self.kind}
        if self.intrinsics is None:
            out.update(points_in=int(self.rows), non_finite_dropped=int(self.dropped))
        else:
            out.update(pixels=int(self.rows), without_depth=int(self.dropped))
        out.update(points_used=int(len(self.points)), scale=float(self.scale))
        if self.intrinsics is not None:
            out["intrinsics"] = dataclasses.asdict(self.intrinsics)
            out["depth_scale"] = self.depth_scale
        return out


# ------------------------------------------------------------------------------ small files


def _existing(path, what: str) -> Path:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{what} {path} does not exist")
    if not path.is_file():
        raise InputError(f"{what} {path} is not a file")
    return path


def _yaml(path: Path, what: str):
    try:
        return yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise InputError(f"{what} {path} is not readable yaml: {str(e).splitlines()[0]}") from None


def read_intrinsics(path) -> tuple[Intrinsics, float | None]:
    """(intrinsics, depth_scale or None) from a yaml mapping of ``INTRINSICS_KEYS``.

    ``fx``, ``fy``, ``cx``, ``cy`` in pixels, ``width``, ``height`` the image's size,
    ``depth_scale`` (optional) metres per unit of the depth image (0.001 for millimetres).
    """
    path = _existing(path, "intrinsics file")
    d = _yaml(path, "intrinsics file")
    if not isinstance(d, dict):
        raise InputError(f"intrinsics file {path} must hold a mapping of {', '.join(INTRINSICS_KEYS)}")
    unknown = sorted(set(map(str, d)) - set(INTRINSICS_KEYS))
    missing = [k for k in INTRINSICS_KEYS[:6] if k not in d]
    if unknown or missing:
        raise InputError(f"intrinsics file {path}: " + "; ".join(
            ([f"unknown key(s) {unknown}"] if unknown else []) + ([f"missing {missing}"] if missing else []))
            + f" (expected {', '.join(INTRINSICS_KEYS)}; depth_scale optional)")
    try:
        vals = {k: float(d[k]) for k in INTRINSICS_KEYS[:6]}
        scale = None if d.get("depth_scale") is None else float(d["depth_scale"])
    except (TypeError, ValueError) as e:
        raise InputError(f"intrinsics file {path}: every value must be a number ({e})") from None
    if not all(np.isfinite(v) for v in vals.values()) or vals["fx"] <= 0 or vals["fy"] <= 0:
        raise InputError(f"intrinsics file {path}: fx and fy must be positive and all values finite")
    if vals["width"] < 1 or vals["height"] < 1 or any(vals[k] != int(vals[k]) for k in ("width", "height")):
        raise InputError(f"intrinsics file {path}: width and height must be positive whole numbers "
                         f"of pixels, got {vals['width']} x {vals['height']}")
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise InputError(f"intrinsics file {path}: depth_scale must be > 0 (metres per unit), got {scale}")
    if scale is not None and scale > 1.0:
        raise InputError(f"intrinsics file {path}: depth_scale = {scale:g} metres per unit; it is "
                         f"metres per unit of the image (0.001 for millimetres), not units per metre "
                         f"as in Open3D: use {1.0 / scale:g}")
    K = Intrinsics(int(vals["width"]), int(vals["height"]), vals["fx"], vals["fy"], vals["cx"], vals["cy"])
    return K, scale


def check_rigid(X, what: str = "camera pose") -> np.ndarray:
    """A rigid 4x4 pose (float, its rotation made exactly orthonormal), or an InputError
    saying what is wrong: the shape, non-finite entries, the bottom row, a rotation that is not
    orthonormal or a reflection, a translation in millimetres."""
    try:
        X = np.asarray(X, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"the {what} must be a 4x4 matrix of numbers") from None
    if X.shape != (4, 4):
        raise InputError(f"the {what} must be a 4x4 matrix, got shape {X.shape}")
    if not np.isfinite(X).all():
        raise InputError(f"the {what} has non-finite entries")
    if not np.allclose(X[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9, rtol=0.0):
        raise InputError(f"the {what} is not rigid: its bottom row is {X[3].tolist()}, not [0, 0, 0, 1]")
    R = X[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > ROTATION_TOLERANCE:
        raise InputError(f"the {what} is not rigid: its rotation is not orthonormal "
                         f"(largest entry of R^T R - I: {err:.3g})")
    det = float(np.linalg.det(R))
    if abs(det - 1.0) > ROTATION_TOLERANCE:
        raise InputError(f"the {what} is not rigid: det R = {det:.4f}, not 1 (a reflection: "
                         "is one axis flipped?)")
    if np.linalg.norm(X[:3, 3]) > MAX_METRES:
        raise InputError(f"the {what}'s translation is {np.linalg.norm(X[:3, 3]):.1f} m from the "
                         "origin: metres are expected (millimetres? divide it by 1000)")
    u, _, vt = np.linalg.svd(R)
    out = X.copy()
    out[:3, :3] = u @ vt
    return out


def read_pose(path, what: str = "camera pose") -> np.ndarray:
    """A rigid 4x4 pose from a ``.npy``, a ``.txt`` (4 rows of 4 numbers) or a ``.yaml`` (a 4x4
    nested list, or a mapping with one such list); checked by :func:`check_rigid`."""
    path = _existing(path, f"{what} file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            X = np.load(path, allow_pickle=False)
        elif suffix == ".txt":
            X = np.loadtxt(path, ndmin=2)
        elif suffix in (".yaml", ".yml"):
            X = _yaml(path, f"{what} file")
            if isinstance(X, dict) and len(X) == 1:
                X = next(iter(X.values()))
        else:
            raise InputError(f"{what} file {path}: unknown suffix {suffix!r}; use .npy, .txt or .yaml")
    except InputError:
        raise
    except (ValueError, OSError, EOFError) as e:
        raise InputError(f"{what} file {path} holds no 4x4 matrix: {str(e).splitlines()[0]}") from None
    return check_rigid(X, f"{what} in {path}")


# ------------------------------------------------------------------------------ clouds


def _scale_check(points: np.ndarray, path: Path, scale: float, hint: str) -> None:
    if not len(points):
        return
    median = float(np.median(np.linalg.norm(points, axis=1)))
    lo, hi = np.percentile(points, [1, 99], axis=0)
    extent = float(np.max(hi - lo))
    if median > MAX_METRES or extent > MAX_METRES:
        raise InputError(f"{path}: the points lie a median {median:.1f} from the camera and span "
                         f"{extent:.1f} (scale {scale:g}); metres are expected and this looks like "
                         f"millimetres: {hint}")


def _text_head(path: Path, n: int = 2048) -> bytes:
    with open(path, "rb") as f:
        return f.read(n)


def _header_count(head: bytes, pattern: bytes) -> int | None:
    m = re.search(pattern, head)
    return int(m.group(1)) if m else None


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
              "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def _short_body(path: Path, head: bytes, end: bytes, rows: int, row_size: int | None,
                binary: bool) -> bool:
    """True when the data after the header cannot hold ``rows`` rows (a truncated file): by
    size for binary data of known row size, by line count for text; False when unknown."""
    at = head.find(end)
    if at < 0:
        return False
    start = at + len(end)
    if binary:
        return row_size is not None and path.stat().st_size - start < rows * row_size
    with open(path, "rb") as f:
        f.seek(start)
        return sum(1 for line in f if line.strip()) < rows


def _ply_layout(head: bytes) -> tuple[int | None, bool, int | None]:
    """(vertex count, binary, bytes per vertex when the vertex is the only element and has
    only scalar properties)."""
    text = head.split(b"end_header", 1)[0].decode("latin-1")
    n = re.search(r"element\s+vertex\s+(\d+)", text)
    binary = "format binary" in text
    elements = re.findall(r"(?m)^element\s+(\S+)", text)
    props = re.findall(r"(?m)^property\s+(.+)$", text)
    size = None
    if elements == ["vertex"] and all(p.split()[0] in _PLY_SIZES for p in props):
        size = sum(_PLY_SIZES[p.split()[0]] for p in props)
    return (int(n.group(1)) if n else None), binary, size


def _pcd_layout(head: bytes) -> tuple[int | None, bool, int | None]:
    text = head.decode("latin-1")
    n = re.search(r"(?m)^POINTS\s+(\d+)", text)
    data = re.search(r"(?m)^DATA\s+(\S+)", text)
    sizes = re.search(r"(?m)^SIZE\s+(.+)$", text)
    counts = re.search(r"(?m)^COUNT\s+(.+)$", text)
    kind = data.group(1) if data else ""
    size = None
    if kind == "binary" and sizes:
        sz = [int(v) for v in sizes.group(1).split()]
        ct = [int(v) for v in counts.group(1).split()] if counts else [1] * len(sz)
        size = sum(a * b for a, b in zip(sz, ct))
    rows = int(n.group(1)) if n else None
    return rows, kind != "ascii", (size if kind in ("binary", "ascii") else None)


def _read_o3d_cloud(path: Path) -> np.ndarray:
    """The points of a .ply or .pcd; checks the header first (open3d reads a broken file as an
    empty cloud, silently, and a truncated one as a full one), then the count read."""
    head = _text_head(path, 1 << 16)
    if path.suffix.lower() == ".ply":
        if not re.match(rb"ply\r?\n", head):
            raise InputError(f"{path} is not a PLY file (it does not start with 'ply')")
        expected, binary, row_size = _ply_layout(head)
        end = b"end_header\n"
    else:
        if not (re.search(rb"(?m)^FIELDS\s", head) and re.search(rb"(?m)^DATA\s", head)):
            raise InputError(f"{path} is not a PCD file (its header has no FIELDS or DATA line)")
        expected, binary, row_size = _pcd_layout(head)
        m = re.search(rb"(?m)^DATA\s+\S+\r?\n", head)
        end = m.group(0)
    if expected is None:
        raise InputError(f"{path}: its header names no vertex/point count: is it a point cloud?")
    if expected == 0:
        raise InputError(f"{path} holds an empty cloud (0 points)")
    if (row_size is not None or not binary) and _short_body(path, head, end, expected, row_size, binary):
        raise InputError(f"{path} is truncated: its data is shorter than the {expected} points its "
                         "header announces")
    import open3d as o3d  # heavy (0.9 s to import): only .ply and .pcd files need it

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.io.read_point_cloud(str(path), remove_nan_points=False,
                                        remove_infinite_points=False)
    points = np.asarray(cloud.points, dtype=np.float64).copy()
    if len(points) != expected:
        raise InputError(f"{path}: open3d read {len(points)} of the {expected} points its header "
                         "announces: the file is truncated or holds no x, y, z points")
    return points


def _array_from_npz(path: Path) -> np.ndarray:
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            for key in ("points", "cloud", "xyz", "depth"):
                if key in names:
                    return z[key]
            if len(names) == 1:
                return z[names[0]]
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise InputError(f"{path} is not a NumPy .npz archive: {str(e).splitlines()[0]}") from None
    raise InputError(f"{path} holds the arrays {names}: name the cloud 'points' or the depth image "
                     "'depth', or store one array")


def _read_array(path: Path) -> np.ndarray:
    if path.suffix.lower() == ".npz":
        a = _array_from_npz(path)
    else:
        try:
            a = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as e:
            raise InputError(f"{path} is not a NumPy .npy file: {str(e).splitlines()[0]}") from None
    if a.dtype.names is not None:  # a structured cloud (x, y, z fields, as ROS writes)
        if not {"x", "y", "z"} <= set(a.dtype.names):
            raise InputError(f"{path}: a structured array needs fields x, y, z; it has {a.dtype.names}")
        a = np.stack([a["x"], a["y"], a["z"]], axis=-1)
    if a.dtype.kind not in "fiu":
        raise InputError(f"{path} holds an array of {a.dtype}, not numbers")
    return a


def _cloud_points(a: np.ndarray, path: Path) -> np.ndarray:
    if a.ndim == 3 and a.shape[2] == 3:
        return a.reshape(-1, 3).astype(np.float64)
    if a.ndim == 2 and a.shape[1] == 3:
        return a.astype(np.float64)
    if a.ndim == 2 and a.shape[0] == 3:
        raise InputError(f"{path} holds a {a.shape} array: a cloud is N x 3 (one point a row); "
                         "transpose it")
    wide = a.ndim == 2 and a.shape[1] > 3
    hint = " (the first three columns, a[:, :3], if they are x, y, z)" if wide else ""
    raise InputError(f"{path} holds a {a.shape} array: expected an N x 3 cloud in metres{hint}, or "
                     "an H x W depth image with --intrinsics")


# ------------------------------------------------------------------------------ depth images


def _read_png_depth(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as img:
            img.load()
            mode = img.mode
            if mode not in ("I;16", "I;16B", "I;16L", "I", "F"):
                what = "8-bit" if mode in ("L", "P", "1") else "colour"
                raise InputError(f"{path} is a {mode} image ({what}): a depth image is a "
                                 "single-channel 16-bit PNG (millimetres)")
            return np.asarray(img).astype(np.float64)
    except (UnidentifiedImageError, OSError, SyntaxError) as e:
        raise InputError(f"{path} is not a readable PNG image: {e}") from None


def _read_exr_depth(path: Path) -> np.ndarray:
    try:
        import OpenEXR  # optional: only .exr depth images need it
    except ImportError:
        raise InputError(f"{path}: reading .exr needs the OpenEXR package (pip install OpenEXR); "
                         "or save the depth image as a .npy in metres") from None
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            channels = {k: v.pixels for k, v in f.channels().items()}
    except (RuntimeError, OSError, ValueError) as e:
        raise InputError(f"{path} is not a readable OpenEXR image: {e}") from None
    for name in ("Z", "depth", "D", "Y", "R"):
        if name in channels:
            return np.asarray(channels[name], np.float64)
    if len(channels) == 1:
        return np.asarray(next(iter(channels.values())), np.float64)
    raise InputError(f"{path}: no depth channel among {sorted(channels)} (expected Z, depth, Y or R)")


def _depth_input(raw: np.ndarray, path: Path, intrinsics, scale: float) -> InputCloud:
    if raw.ndim == 3 and raw.shape[2] == 1:
        raw = raw[..., 0]
    if raw.ndim != 2:
        raise InputError(f"{path} holds a {raw.shape} image: a depth image has one channel")
    if intrinsics is None:
        raise InputError(f"{path} is a depth image ({raw.shape[1]} x {raw.shape[0]}): it needs the "
                         "camera's intrinsics, --intrinsics FILE (a yaml with fx, fy, cx, cy, width, "
                         "height, depth_scale)")
    K, depth_scale = read_intrinsics(intrinsics) if not isinstance(intrinsics, tuple) else intrinsics
    if raw.shape != (K.height, K.width):
        raise InputError(f"{path} is {raw.shape[1]} x {raw.shape[0]} pixels, the intrinsics say "
                         f"{K.width} x {K.height}")
    if depth_scale is None:
        depth_scale = DEFAULT_DEPTH_SCALE[path.suffix.lower()]
    with np.errstate(invalid="ignore"):
        depth = raw * (depth_scale * scale)
        depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    try:
        points = depth_to_points(depth, K, depth_min=0.0, depth_max=np.inf)
    except CloudError as e:
        raise InputError(f"{path}: {e}") from None
    valid = depth[np.isfinite(depth)]
    if len(valid) and float(np.median(valid)) > MAX_METRES:
        raise InputError(f"{path}: the median depth is {float(np.median(valid)):.1f} m (depth_scale "
                         f"{depth_scale:g}, scale {scale:g}); this looks like millimetres: set depth_scale: "
                         "0.001 in the intrinsics file (or pass --scale 0.001)")
    return InputCloud(points, path, "depth image", int(depth.size), int(depth.size - len(points)),
                      float(scale), depth.astype(np.float32), K, float(depth_scale))


# ------------------------------------------------------------------------------ the entry


def read_input(path, *, intrinsics=None, scale: float = 1.0) -> InputCloud:
    """The points of a cloud or depth-image file (module docstring), checked.

    Args:
      path: the file; its suffix says what it is (``CLOUD_SUFFIXES``, ``DEPTH_SUFFIXES``).
      intrinsics: a yaml file (:func:`read_intrinsics`), or an (Intrinsics, depth_scale) pair,
        for a depth image; a ``.npy`` / ``.npz`` array is read as a depth image when given and
        the array is H x W.
      scale: multiplies the file's numbers (0.001 for a cloud in millimetres).
    Raises:
      InputError: see the module docstring.
    """
    path = _existing(path, "input file")
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES + DEPTH_SUFFIXES:
        raise InputError(f"{path}: unknown suffix {suffix!r}; a cloud is {', '.join(CLOUD_SUFFIXES)}, a "
                         f"depth image {', '.join(DEPTH_SUFFIXES)}")
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f"the scale must be > 0, got {scale}")
    if suffix == ".png":
        return _depth_input(_read_png_depth(path), path, intrinsics, scale)
    if suffix == ".exr":
        return _depth_input(_read_exr_depth(path), path, intrinsics, scale)
    if suffix in (".ply", ".pcd"):
        raw = _read_o3d_cloud(path)
    else:
        a = _read_array(path)
        if _is_depth_array(a, intrinsics):
            return _depth_input(a.astype(np.float64), path, intrinsics, scale)
        raw = _cloud_points(a, path)
    points = raw * scale
    finite = np.isfinite(points).all(axis=1)
    if len(points) == 0:
        raise InputError(f"{path} holds an empty cloud (0 points)")
    if not finite.any():
        raise InputError(f"{path}: all {len(points)} points are NaN or infinite: no finite point to use")
    points = points[finite]
    _scale_check(points, path, scale, "divide the points by 1000, or pass --scale 0.001")
    return InputCloud(points, path, "cloud", int(len(finite)), int((~finite).sum()), float(scale))


def _is_depth_array(a: np.ndarray, intrinsics) -> bool:
    """An array read as a depth image: (H, W, 1), or (H, W) that is no N x 3 cloud (with
    intrinsics, one of their size; else at least 8 x 8)."""
    if a.ndim == 3:
        return a.shape[2] == 1
    if a.ndim != 2:
        return False
    if intrinsics is not None:
        K = read_intrinsics(intrinsics)[0] if not isinstance(intrinsics, tuple) else intrinsics[0]
        if a.shape == (K.height, K.width):
            return True
    return min(a.shape) >= 8  # thinner: a cloud with extra or missing columns


def write_view_files(folder, points_C: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                     X_WC: np.ndarray | None = None) -> dict[str, Path]:
    """A rendered view written as the files :func:`read_input` reads, into ``folder``:
    ``scene.ply``, ``scene.pcd``, ``scene.npy`` (the cloud in C, metres), ``depth.png`` (16-bit,
    millimetres, 0 where no depth) with ``camera.yaml`` (its intrinsics, depth_scale 0.001), and
    with ``X_WC`` also ``X_WC.txt`` and ``scene_W.npy`` (the cloud in W). Returns name -> path."""
    import open3d as o3d  # heavy, as in _read_o3d_cloud

    folder = Path(folder)
    points_C = np.asarray(points_C, float).reshape(-1, 3)
    names = ("scene.ply", "scene.pcd", "scene.npy", "depth.png", "camera.yaml")
    out = {name: folder / name for name in names}
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(points_C)
    for name in ("scene.ply", "scene.pcd"):
        if not o3d.io.write_point_cloud(str(out[name]), pc):
            raise OSError(f"open3d could not write {out[name]}")
    np.save(out["scene.npy"], points_C)
    mm = np.where(np.isfinite(depth), np.round(1000 * depth), 0).astype(np.uint16)
    Image.fromarray(mm).save(out["depth.png"])
    K = intrinsics
    out["camera.yaml"].write_text(yaml.safe_dump(
        {"fx": float(K.fx), "fy": float(K.fy), "cx": float(K.cx), "cy": float(K.cy),
         "width": K.width, "height": K.height, "depth_scale": 0.001}))
    if X_WC is not None:
        out["X_WC.txt"], out["scene_W.npy"] = folder / "X_WC.txt", folder / "scene_W.npy"
        np.savetxt(out["X_WC.txt"], X_WC)
        np.save(out["scene_W.npy"], points_C @ X_WC[:3, :3].T + X_WC[:3, 3])
    return out


__all__ = ["CLOUD_SUFFIXES", "DEFAULT_DEPTH_SCALE", "DEPTH_SUFFIXES", "INTRINSICS_KEYS", "InputCloud",
           "InputError", "MAX_METRES", "check_rigid", "read_input", "read_intrinsics", "read_pose",
           "write_view_files"]
