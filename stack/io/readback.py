"""Reads a run's ``.rrd`` recording back: its attempts, looks, plans and metrics, its clouds
and depth images, the per-attempt table, what takes the space, and the viewer (the library of
``python -m stack.replay``).

Reading uses rerun-sdk 0.41's chunk API (``rerun.chunk.RrdReader``): 0.41 has no
``rerun.dataframe`` module, and ``ChunkStore.reader`` needs the optional ``datafusion``
package, so we stream the file's chunks, keep the entities we wrote
(:class:`stack.io.recording.Recorder`), and decode their Arrow columns. Rows are ordered by
their row id, which rerun makes increase in logging order.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import rerun as rr
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from stack.io.recording import (
    ATTEMPT_JSON_FIELD,
    ATTEMPTS_ENTITY,
    CLOUD_ENTITY,
    DEPTH_ENTITY,
    METRICS_PREFIX,
    OBJECTS_PREFIX,
    OBSERVATION_JSON_FIELD,
    OBSERVATIONS_ENTITY,
    PLAN_ENTITY,
    PLAN_JSON_FIELD,
    ROBOT_PREFIX,
    SIM_TIME,
)

_ROW_ID = "rerun.controls.RowId"
_SCALARS = "Scalars:scalars"


class RecordingError(Exception):
    """A recording file is missing or cannot be read."""


def _chunks(rrd_path, content: str | list[str]):
    """The recording's chunks on the entities matched by ``content`` (rerun path filters).

    Raises RecordingError for a missing, unreadable or corrupt file.
    """
    path = Path(rrd_path)
    if not path.exists():
        raise RecordingError(f"recording not found: {path}")
    if not path.is_file():
        raise RecordingError(f"not a file: {path}")
    try:
        with warnings.catch_warnings():
            # A file without a footer (a run that did not close) is still readable by streaming.
            warnings.filterwarnings("ignore", message=".*no footer.*")
            reader = RrdReader(path)
            if not reader.recordings():
                raise RecordingError(f"{path} holds no recording")
            return list(reader.stream().filter(content=content))
    except RecordingError:
        raise
    except (RuntimeError, ValueError, OSError) as e:
        raise RecordingError(f"cannot read {path} as a rerun recording: {e}") from None


def _rows(chunk, column: str):
    """(row ids, values of ``column``, record batch) of a chunk; values None when absent."""
    batch = chunk.to_record_batch()
    names = batch.schema.names
    if column not in names:
        return [], [], batch
    return batch.column(_ROW_ID).to_pylist(), batch.column(column).to_pylist(), batch


def _read_json(rrd_path, entity: str, field: str) -> list:
    rows = []
    for chunk in _chunks(rrd_path, f"/{entity}"):
        row_ids, values, _ = _rows(chunk, field)
        for row_id, value in zip(row_ids, values):
            if value:  # a list of one string per row; None/empty where the row cleared it
                rows.append((row_id, value[0]))
    rows.sort(key=lambda r: r[0])
    return [json.loads(text) for _, text in rows]


def read_attempts(rrd_path: str | Path) -> list[dict]:
    """The attempts logged by :meth:`stack.io.recording.Recorder.log_attempt`, in logging order.

    Each is the dict that was logged (decoded from the ``attempt_json`` field at entity
    ``attempts``). Raises RecordingError for a missing or corrupt file.
    """
    return _read_json(rrd_path, ATTEMPTS_ENTITY, ATTEMPT_JSON_FIELD)


def read_observations(rrd_path: str | Path) -> list[dict]:
    """Every look of the wrist camera (:meth:`stack.io.recording.Recorder.log_observation`), in
    order: candidates, clusters, whether a grasp was executed and from which group, or why not."""
    return _read_json(rrd_path, OBSERVATIONS_ENTITY, OBSERVATION_JSON_FIELD)


def read_plans(rrd_path: str | Path) -> list[dict]:
    """The executed grasps' plans (:meth:`stack.io.recording.Recorder.log_plan`): group, score,
    IK solutions and trajectory durations; clears (None) are left out."""
    return [p for p in _read_json(rrd_path, PLAN_ENTITY, PLAN_JSON_FIELD) if p is not None]


def read_metrics(rrd_path: str | Path, timeline: str = SIM_TIME
                 ) -> dict[str, list[tuple[float | int | None, float]]]:
    """The scalars logged by :meth:`stack.io.recording.Recorder.log_metrics`.

    Returns key (the path under ``metrics/``) -> [(t, value), ...] in logging order, where t
    is the ``timeline`` value of the row: seconds for ``sim_time``, an int for the ``attempt``
    sequence, nanoseconds since the epoch for ``log_time``, None where the row was logged without
    that timeline.
    """
    out: dict[str, list[tuple[int | bytes, float | int | None, float]]] = {}
    for chunk in _chunks(rrd_path, f"/{METRICS_PREFIX}/**"):
        row_ids, values, batch = _rows(chunk, _SCALARS)
        if not row_ids:
            continue
        key = chunk.entity_path.strip("/")[len(METRICS_PREFIX) + 1:]
        if timeline in batch.schema.names:
            col = batch.column(timeline)
            if str(col.type).startswith("duration"):  # nanoseconds -> seconds
                times = [None if t is None else t / 1e9 for t in col.cast("int64").to_pylist()]
            elif str(col.type).startswith("timestamp"):  # nanoseconds since the epoch
                times = col.cast("int64").to_pylist()
            else:
                times = col.to_pylist()
        else:
            times = [None] * len(row_ids)
        rows = out.setdefault(key, [])
        for row_id, t, v in zip(row_ids, times, values):
            if v:  # a list of one float per row
                rows.append((row_id, t, float(v[0])))
    return {k: [(t, v) for _, t, v in sorted(rows, key=lambda r: r[0])]
            for k, rows in sorted(out.items())}


def _column_rows(rrd_path, entity: str, column: str, also: tuple[str, ...] = ()) -> list[tuple]:
    """(value, values of the ``also`` columns...) of every row of ``entity`` that has ``column``,
    in logging order."""
    rows = []
    for chunk in _chunks(rrd_path, f"/{entity}"):
        row_ids, values, batch = _rows(chunk, column)
        others = [batch.column(c).to_pylist() if c in batch.schema.names else [None] * len(row_ids)
                  for c in also]
        for k, (row_id, value) in enumerate(zip(row_ids, values)):
            if value is not None:
                rows.append((row_id, value, *(o[k] for o in others)))
    rows.sort(key=lambda r: r[0])
    return [r[1:] for r in rows]


def read_clouds(rrd_path: str | Path, entity: str = CLOUD_ENTITY) -> list[np.ndarray]:
    """The point clouds logged at ``entity`` (:meth:`stack.io.recording.Recorder.log_cloud`), in
    logging order: (M, 3) float32 arrays in W, metres."""
    return [np.asarray(v, np.float32).reshape(-1, 3)
            for (v,) in _column_rows(rrd_path, entity, "Points3D:positions")]


def read_poses(rrd_path: str | Path, entity: str) -> list[tuple[float | None, np.ndarray]]:
    """The poses logged at ``entity`` (:meth:`stack.io.recording.Recorder.log_body_poses`, e.g.
    ``world/robot/tool0``), in logging order: (``sim_time`` in seconds or None, X 4x4), from a
    3x3 matrix or a quaternion, whichever the recorder wrote."""
    out = []
    for translation, mat, quat, t in _column_rows(
            rrd_path, entity, "Transform3D:translation",
            ("Transform3D:mat3x3", "Transform3D:quaternion", SIM_TIME)):
        X = np.eye(4)
        X[:3, 3] = np.asarray(translation[0], float)
        if mat:
            X[:3, :3] = np.asarray(mat[0], float).reshape(3, 3, order="F")  # rerun: column-major
        elif quat:
            X[:3, :3] = Rotation.from_quat(np.asarray(quat[0], float)).as_matrix()
        out.append((None if t is None else _seconds(t), X))
    return out


def _seconds(t) -> float:
    """A ``sim_time`` cell (a timedelta or nanoseconds) in seconds."""
    return t.total_seconds() if hasattr(t, "total_seconds") else float(t) / 1e9


# rerun's ChannelDatatype codes (rerun.encodings) of the depth images we write
_CHANNEL_DTYPES = {6: np.uint8, 8: np.uint16, 9: np.int16, 10: np.uint32, 11: np.int32, 33: np.float16,
                   34: np.float32, 35: np.float64}


def read_depth_images(rrd_path: str | Path, entity: str = DEPTH_ENTITY) -> list[tuple[np.ndarray, str]]:
    """The depth images logged at ``entity`` (:meth:`stack.io.recording.Recorder.log_depth_image`),
    in logging order: (depth (H, W) in metres as float32, 0 where none; the stored dtype's name),
    at the resolution they were recorded at."""
    out = []
    for buffer, fmt, meter in _column_rows(rrd_path, entity, "DepthImage:buffer",
                                           ("DepthImage:format", "DepthImage:meter")):
        fmt = fmt[0]
        dtype = _CHANNEL_DTYPES[fmt["channel_datatype"]]
        raw = np.frombuffer(bytes(buffer[0]), dtype=dtype).reshape(fmt["height"], fmt["width"])
        scale = 1.0 if not meter else float(meter[0])
        out.append(((raw.astype(np.float32) / np.float32(scale)), np.dtype(dtype).name))
    return out


def entity_kind(entity_path: str) -> str:
    """The kind an entity belongs to in :func:`recording_sizes`: its path, with a body's or a
    link's name under ``world/objects`` or ``world/robot`` replaced by ``*``."""
    path = entity_path.strip("/")
    for prefix in (OBJECTS_PREFIX, ROBOT_PREFIX):
        if path.startswith(prefix + "/"):
            return prefix + "/*"
    return path or "/"


def recording_sizes(rrd_path: str | Path) -> list[dict]:
    """What takes the space in a recording: per entity kind (:func:`entity_kind`, static data
    apart), its chunks, rows and the bytes they take in a file of their own (its chunks written
    as they are, compressed as rerun writes them), largest first. The sum is the file's size
    within a few kilobytes (each file's header)."""
    groups: dict[tuple[str, bool], list] = {}
    for chunk in _chunks(rrd_path, "/**"):
        groups.setdefault((entity_kind(chunk.entity_path), chunk.is_static), []).append(chunk)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for (kind, static), chunks in groups.items():
            path = Path(tmp) / "kind.rrd"
            stream = rr.RecordingStream("sizes", send_properties=False,
                                        batcher_config=rr.ChunkBatcherConfig.NEVER())
            stream.save(str(path))
            stream.send_chunks(chunks)
            stream.flush()
            stream.disconnect()
            out.append({"kind": kind, "static": static, "chunks": len(chunks),
                        "rows": sum(c.num_rows for c in chunks), "bytes": path.stat().st_size})
    return sorted(out, key=lambda r: -r["bytes"])


def sizes_table(sizes: list[dict], total_bytes: int | None = None) -> str:
    """:func:`recording_sizes` as text, with each kind's share."""
    whole = sum(r["bytes"] for r in sizes) or 1
    lines = [f"{'entity kind':36s} {'chunks':>7s} {'rows':>7s} {'MB':>8s}  share"]
    for r in sizes:
        name = r["kind"] + (" (static)" if r["static"] else "")
        lines.append(f"{name:36s} {r['chunks']:7d} {r['rows']:7d} {r['bytes'] / 1e6:8.3f}  "
                     f"{100.0 * r['bytes'] / whole:5.1f} %")
    lines.append(f"{'sum':36s} {'':7s} {'':7s} {whole / 1e6:8.3f}"
                 + ("" if total_bytes is None else f"  (the file: {total_bytes / 1e6:.3f} MB)"))
    return "\n".join(lines)


def attempts_table(attempts: list[dict], observations: list[dict] | None = None) -> str:
    """The per-attempt table with totals (attempts, successes, grasp success rate), as text;
    with ``observations``, also the looks that found no executable grasp and why."""
    header = ("round", "attempt", "object", "category", "group", "score", "plan s", "success",
              "failure reason")
    lines = []
    for a in attempts:
        ok = bool(a.get("success", False))
        score = a.get("score")
        plan_s = a.get("plan_s")
        lines.append((str(a.get("round", "")), str(a.get("attempt", "")),
                      str(a.get("object", "")), str(a.get("category", "")), str(a.get("group", "")),
                      "" if score is None else f"{score:.2f}", "" if plan_s is None else f"{plan_s:.2f}",
                      "yes" if ok else "no", "" if ok else str(a.get("failure_reason") or "")))
    widths = [max([len(h)] + [len(row[i]) for row in lines]) for i, h in enumerate(header)]

    def fmt(row):
        return "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip()

    out = [fmt(header), fmt(["-" * w for w in widths])] + [fmt(row) for row in lines]
    n = len(attempts)
    successes = sum(bool(a.get("success", False)) for a in attempts)
    rate = f"{100.0 * successes / n:.2f} %" if n else "n/a"
    rounds = sorted({str(a["round"]) for a in attempts if "round" in a})
    out += ["", f"rounds: {len(rounds)}   attempts: {n}   successes: {successes}   "
                f"grasp success rate: {rate}"]
    if observations is not None:
        empty = [o for o in observations if not o.get("executed")]
        out.append(f"observations: {len(observations)}, {len(empty)} without an executable grasp")
        for o in empty:
            out.append(f"  round {o.get('round', '?')} t = {o.get('t', 0.0):.1f} s: "
                       f"{o.get('candidates', 0)} candidates; {o.get('reason') or o.get('error')}")
    return "\n".join(out)


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _rerun_cli() -> str | None:
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else shutil.which("rerun")


def open_viewer(rrd_path: str | Path) -> subprocess.Popen:
    """Starts the rerun viewer on the file (detached). Raises RecordingError without a display."""
    if not _has_display():
        raise RecordingError(
            "no display (neither DISPLAY nor WAYLAND_DISPLAY is set), so the rerun viewer "
            f"cannot open here; copy the file to a machine with one and run `rerun {rrd_path}`")
    cli = _rerun_cli()
    if cli is None:
        raise RecordingError("the `rerun` command is not installed (pip install rerun-sdk)")
    return subprocess.Popen([cli, str(rrd_path)], start_new_session=True)
