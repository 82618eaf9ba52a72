"""What ``python -m stack.detect`` writes for a detection on a user's data, and its table.

:func:`write_detection` writes three files into a folder (default ``out/detect/<input stem>/``),
each atomically (:mod:`stack.io.files`):

* ``grasps.json``: :meth:`stack.detection.on_data.DataDetection.to_dict` (every grasp as X_CG,
  and X_WG with the camera pose; widths, scores; the detector, its weights and their sha256,
  the hand, the QDParams; timings; the table; the input), plus ``top`` and the files written;
* ``grasps.rrd``: a rerun recording (``rerun grasps.rrd``) of the cloud coloured by height
  above the table (by depth without one), the table as a rectangle over its inliers, every
  grasp as the hand's outline at its width coloured by score (``world/grasps/candidates``), the
  best ``top`` thicker (``world/grasps/top``), the best in magenta (``world/grasps/best``), the
  camera (with its depth image for a depth input) and the JSON (``detect``, field
  ``detect_json``). Its frame is W when the camera pose is given; else the table frame T (z up
  from the table) when there is a table; else C turned so that z is up in the image;
* ``grasps.png``: the cloud seen from the camera coloured by depth (the depth image itself for a
  depth input; a sparse cloud's points as squares of up to 9 x 9 pixels), the best ``top``
  grasps drawn over it as the hand's outline (both faces of the fingers) with their ranks, the
  best in magenta.

:func:`format_grasp_table` is the terminal's table: rank, score, width, position and approach
(in W with the camera pose, else in C).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
from scipy.ndimage import minimum_filter

from stack.detection.on_data import DataDetection
from stack.geometry.cloud import transform_points
from stack.geometry.grasp import Grasps
from stack.geometry.plane import Plane
from stack.io.files import atomic_output, atomic_write, to_json, write_json
from stack.io.recording import CHOSEN_GRASP_COLOR, Recorder, hand_outline_G, score_colors

OUT_ROOT = Path("out") / "detect"
JSON_NAME, RRD_NAME, PNG_NAME = "grasps.json", "grasps.rrd", "grasps.png"
#: C turned so that z is up in the image: x_R = x_C, y_R = z_C (forward), z_R = -y_C.
R_LEVEL_C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
TABLE_COLOR = (150, 120, 90, 110)
SNAPSHOT_WIDTH = 640


def default_out_dir(input_path) -> Path:
    """``out/detect/<input stem>/``."""
    return OUT_ROOT / Path(input_path).stem


def _shown(result: DataDetection) -> tuple[Grasps, str]:
    g = result.grasps_W
    return (g, "W") if g is not None else (result.grasps, "C")


def format_grasp_table(result: DataDetection, top: int = 10) -> str:
    """The best ``top`` grasps as a table, with a header line of what was found."""
    g, frame = _shown(result)
    src = result.source
    if "pixels" in src:
        counts = f"{src['pixels']} pixels, {src['without_depth']} without depth"
    else:
        counts = f"{src['points_in']} points, {src['non_finite_dropped']} non-finite dropped"
    lines = [f"{result.detector} on {src.get('path', 'an array')}: {len(g)} grasps "
             f"({counts}; {_table_text(result)})"]
    if not len(g):
        lines.append(f"no grasp found: {result.reason}")
        return "\n".join(lines)
    lines.append(f"{'rank':>4}  {'score':>6}  {'width mm':>8}  {'position (' + frame + ') m':<26}  "
                 f"approach ({frame})")
    for i in range(min(top, len(g))):
        p, a = g.positions[i], g.approaches[i]
        lines.append(f"{i + 1:>4}  {g.scores[i]:6.3f}  {1e3 * g.widths[i]:8.1f}  "
                     f"[{p[0]:+.3f} {p[1]:+.3f} {p[2]:+.3f}]    [{a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f}]")
    return "\n".join(lines)


def _table_text(result: DataDetection) -> str:
    t = result.table
    if t is None:
        return "no table"
    n = np.round(t.normal, 3).tolist()
    text = (f"table {result.table_source}: normal {n} in C, {t.offset:.3f} m from the camera, "
            f"{t.inliers} inliers")
    if result.below_table:
        text += f"; {result.below_table} grasps reaching into the table dropped"
    return text


def write_detection(result: DataDetection, out_dir, *, top: int = 10) -> dict[str, Path]:
    """Writes grasps.json, grasps.rrd and grasps.png into ``out_dir`` (module docstring);
    returns their paths by kind."""
    out = Path(out_dir)
    paths = {"json": out / JSON_NAME, "rrd": out / RRD_NAME, "png": out / PNG_NAME}
    record = {**result.to_dict(), "top": int(top), "files": {k: str(v) for k, v in paths.items()}}
    write_recording(result, paths["rrd"], top=top, record=record)
    write_snapshot(result, paths["png"], top=top)
    write_json(record, paths["json"])
    return paths


# ------------------------------------------------------------------------------ the recording


def recording_frame(result: DataDetection) -> tuple[np.ndarray, str]:
    """(X_RC, name): the recording's frame R (module docstring) and the camera in it."""
    if result.X_WC is not None:
        return np.asarray(result.X_WC, float), "W"
    if result.table is not None:
        return np.linalg.inv(result.table.frame()), "T"
    X = np.eye(4)
    X[:3, :3] = R_LEVEL_C
    return X, "C_level"


def _table_quad_C(plane: Plane, points_C: np.ndarray, distance: float = 0.005) -> np.ndarray:
    """(4, 3) corners in C of the rectangle, in the plane, over its inliers (all points' feet
    on it when none lie on it)."""
    X_CT = plane.frame()
    p_T = transform_points(np.linalg.inv(X_CT), points_C)
    on = np.abs(p_T[:, 2]) <= distance
    xy = p_T[on, :2] if on.any() else p_T[:, :2]
    lo, hi = np.percentile(xy, 0.5, axis=0), np.percentile(xy, 99.5, axis=0)
    corners_T = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]])
    return transform_points(X_CT, corners_T)


def _cloud_colors(result: DataDetection) -> np.ndarray:
    p = result.points_C
    value = result.table.heights(p) if result.table is not None else -p[:, 2]
    lo, hi = np.percentile(value, [2, 98]) if len(value) else (0.0, 1.0)
    s = np.clip((value - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    return (np.stack([0.2 + 0.8 * s, 0.35 + 0.4 * s, 1.0 - 0.8 * s], axis=1) * 255).astype(np.uint8)


def write_recording(result: DataDetection, path, *, top: int = 10, record: dict | None = None) -> Path:
    """The rerun recording of a detection (module docstring), written atomically."""
    X_RC, frame = recording_frame(result)
    g, hand = result.grasps, result.hand
    with atomic_output(path) as tmp:
        rec = Recorder(tmp, application_id="qd_stack_detect")
        try:
            rec.log_cloud(transform_points(X_RC, result.points_C), colors=_cloud_colors(result),
                          radius=0.001)
            if result.table is not None:
                quad = transform_points(X_RC, _table_quad_C(result.table, result.points_C))
                rec.log_meshes_static({"table": (quad, np.array([[0, 1, 2], [0, 2, 3]]), TABLE_COLOR)},
                                      prefix="world")
            rec.log_grasps(g, hand, path="world/grasps/candidates", X_WF=X_RC, at_width=True)
            best = g.subset(np.arange(min(top, len(g))))
            rec.log_grasps(best, hand, path="world/grasps/top", X_WF=X_RC, at_width=True, radius=0.0015)
            rec.log_chosen_grasp(X_RC @ g.poses[0] if len(g) else None,
                                 float(g.widths[0]) if len(g) else None, hand, path="world/grasps/best")
            if result.depth is not None and result.intrinsics is not None:
                K = result.intrinsics
                rec.log_depth_image(np.nan_to_num(result.depth, nan=0.0), "camera/depth", X_WC=X_RC,
                                    intrinsics=(K.fx, K.fy, K.cx, K.cy, K.width, K.height))
            else:
                rec.stream.log("camera", rr.Transform3D(translation=X_RC[:3, 3], mat3x3=X_RC[:3, :3]))
                rec.stream.log("camera", rr.TransformAxes3D(0.05), static=True)
            if record is not None:
                rec.stream.log("detect", rr.AnyValues(detect_json=to_json({**record, "frame": frame})))
            rec.log_text(format_grasp_table(result, top).splitlines()[0] + f" (recording frame {frame})")
        finally:
            rec.close()
    return Path(path)


# ------------------------------------------------------------------------------ the snapshot


def _image_plane(result: DataDetection):
    """(fx, fy, cx, cy, width, height) to project C onto: the depth image's intrinsics, or a
    virtual camera framing the cloud."""
    K = result.intrinsics
    if K is not None:
        return K.fx, K.fy, K.cx, K.cy, K.width, K.height
    p = result.points_C[result.points_C[:, 2] > 1e-6]
    uv = p[:, :2] / p[:, 2:3]
    lo, hi = np.percentile(uv, 0.5, axis=0), np.percentile(uv, 99.5, axis=0)
    span = np.maximum(hi - lo, 1e-6)
    f = (SNAPSHOT_WIDTH - 1) / span[0]
    height = int(np.clip(np.ceil(span[1] * f) + 1, 2, 4 * SNAPSHOT_WIDTH))
    return f, f, -lo[0] * f, -lo[1] * f, SNAPSHOT_WIDTH, height


def _depth_raster(result: DataDetection, cam) -> np.ndarray:
    fx, fy, cx, cy, w, h = cam
    if result.depth is not None and result.depth.shape == (h, w):
        return result.depth
    p = result.points_C[result.points_C[:, 2] > 1e-6]
    u = np.round(fx * p[:, 0] / p[:, 2] + cx).astype(np.int64)
    v = np.round(fy * p[:, 1] / p[:, 2] + cy).astype(np.int64)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    img = np.full(h * w, np.inf)
    np.minimum.at(img, v[ok] * w + u[ok], p[ok, 2])  # the nearest point of each pixel
    img = img.reshape(h, w)
    # A sparse cloud (thinned, or far) hits few pixels and reads as dust: each point is drawn
    # as a square of k x k pixels, k from the share of pixels hit within the points' bounds.
    if ok.any():
        box = img[v[ok].min():v[ok].max() + 1, u[ok].min():u[ok].max() + 1]
        hit = float(np.isfinite(box).mean())
        k = min(int(np.ceil(np.sqrt(1.0 / max(hit, 1e-3)))), 9)
        if k > 1:
            img = np.where(np.isfinite(img), img, minimum_filter(img, size=k, mode="constant", cval=np.inf))
    img[~np.isfinite(img)] = np.nan
    return img


def grasp_outlines_C(grasps: Grasps, hand) -> np.ndarray:
    """(N, 2, 11, 3) each grasp's hand outline at its width, on both faces of the fingers
    (x_G = +-hand_height / 2), in the grasps' frame."""
    out = np.zeros((len(grasps), 2, 11, 3))
    for i in range(len(grasps)):
        p_G = hand_outline_G(hand, float(grasps.widths[i]))
        for k, x in enumerate((-0.5 * hand.hand_height, 0.5 * hand.hand_height)):
            q = p_G.copy()
            q[:, 0] = x
            out[i, k] = transform_points(grasps.poses[i], q)
    return out


def write_snapshot(result: DataDetection, path, *, top: int = 10) -> Path:
    """The PNG snapshot (module docstring), written atomically."""
    # matplotlib is heavy: only the snapshot pays for it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # (heavy, as above)

    cam = _image_plane(result)
    fx, fy, cx, cy, w, h = cam
    depth = _depth_raster(result, cam)
    g = result.grasps.subset(np.arange(min(top, len(result.grasps))))
    fig, ax = plt.subplots(figsize=(8.0, 8.0 * h / w + 0.6), dpi=100)
    try:
        finite = depth[np.isfinite(depth)]
        lo, hi = (np.percentile(finite, [1, 99]) if len(finite) else (0.0, 1.0))
        im = ax.imshow(depth, cmap="bone", vmin=lo, vmax=max(hi, lo + 1e-3), interpolation="nearest")
        fig.colorbar(im, ax=ax, fraction=0.035, pad=0.02, label="depth (m)")
        colors = score_colors(g.scores) / 255.0
        outlines = grasp_outlines_C(g, result.hand)
        for i in reversed(range(len(g))):  # the best drawn last, on top
            color = np.array(CHOSEN_GRASP_COLOR) / 255.0 if i == 0 else colors[i]
            for face in outlines[i]:
                z = np.maximum(face[:, 2], 1e-6)
                ax.plot(fx * face[:, 0] / z + cx, fy * face[:, 1] / z + cy, color=color,
                        lw=2.2 if i == 0 else 1.2)
            c = g.positions[i]
            if c[2] > 1e-6:
                ax.text(fx * c[0] / c[2] + cx, fy * c[1] / c[2] + cy, str(i + 1), color="white",
                        fontsize=8, ha="center", va="center",
                        bbox={"boxstyle": "round,pad=0.1", "fc": color, "ec": "none", "alpha": 0.8})
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.grid(False)
        ax.set_axis_off()
        best = f", best score {g.scores[0]:.3f}" if len(g) else f": {result.reason}"
        ax.set_title(f"{result.detector}: {len(result.grasps)} grasps, the best {len(g)} drawn{best}",
                     fontsize=10)
        fig.tight_layout()
        atomic_write(path, lambda f: fig.savefig(f, format="png"))
    finally:
        plt.close(fig)
    return Path(path)


__all__ = ["JSON_NAME", "OUT_ROOT", "PNG_NAME", "RRD_NAME", "default_out_dir", "format_grasp_table",
           "grasp_outlines_C", "recording_frame", "write_detection", "write_recording", "write_snapshot"]
