"""Files that are never half-written, and JSON that takes numpy values.

Every file the project writes for later (results, weights, checkpoints, dataset chunks, caches,
trial stores) goes through :func:`atomic_write`: a temporary file beside the target
(``NAME.<pid>.tmp``), flushed and fsynced, then renamed over the target; on any error the
temporary file is removed and the error raised. A reader sees the old file or the new one,
never a torn one, and a killed job leaves at most a ``*.tmp`` file behind.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np


def atomic_write(path: str | Path, data: bytes | str | Callable[[BinaryIO], None]) -> Path:
    """Writes ``data`` (bytes, text, or a function that writes to a binary file object) to
    ``path`` atomically (module docstring); creates the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            if callable(data):
                data(f)
            else:
                f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """:func:`atomic_write` for a writer that wants a file name (rerun's file sink): yields the
    temporary path beside ``path`` (``NAME.<pid>.tmp``; the folder is created); when the block
    ends the file is renamed over ``path``, and when it raises the file is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def json_default(x):
    """The JSON of values ``json`` does not know: numpy arrays (lists), numpy scalars, paths."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def to_json(obj, *, indent: int | None = None, sort_keys: bool = False) -> str:
    """``json.dumps`` with :func:`json_default`."""
    return json.dumps(obj, indent=indent, sort_keys=sort_keys, default=json_default)


def write_json(obj, path: str | Path, *, indent: int = 1, sort_keys: bool = False) -> Path:
    """Writes ``obj`` as JSON, atomically."""
    return atomic_write(path, to_json(obj, indent=indent, sort_keys=sort_keys))


def file_sha256(path: str | Path) -> str | None:
    """sha256 of a file, or None when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def git_state(path: str | Path | None = None) -> dict:
    """The git commit of the checkout holding ``path`` (default: this package) and whether its
    tracked files differ from it: ``{"git_commit": sha or "unknown", "dirty": bool or None}``
    (``unknown`` / None outside git). Results record it so that two runs from different trees
    are never compared unknowingly."""
    here = Path(path) if path is not None else Path(__file__).resolve().parent

    def git(*args):
        try:
            r = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10,
                               check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout if r.returncode == 0 else None

    commit = (git("rev-parse", "HEAD") or "").strip() or "unknown"
    status = None if commit == "unknown" else git("status", "--porcelain", "--untracked-files=no")
    return {"git_commit": commit, "dirty": None if status is None else bool(status.strip())}
