"""Convex pieces for contact: vertex-limited hulls and a cached CoACD decomposition.

Drake's ``<drake:declare_convex/>`` collides the convex hull of each piece; a few convex pieces
per object with few vertices each keep the contact queries (and compliant-hydroelastic
tetrahedralisation) cheap.

CoACD takes seconds per mesh, so its results are cached on disk under
``$QD_CACHE_DIR/convex/`` (default ``~/.cache/qd-stack/convex/``), one ``.npz`` per
(mesh bytes, CoACD options, CoACD version), written atomically so that parallel workers can
share the cache.
"""
from __future__ import annotations

import hashlib
import json
import os
from importlib import metadata
from pathlib import Path

import numpy as np
import trimesh

from stack.io.files import atomic_write
from stack.objects.model import mesh_digest

#: Most vertices of one convex piece.
MAX_PIECE_VERTICES = 64
#: Most convex pieces for one concave object.
MAX_CONVEX_PIECES = 8

#: CoACD options used for concave user meshes (and ``decomposition="coacd"``). Measured on this
#: 2-core CPU, cold: mug 3.0 s, bowl 2.2 s, torus 1.1 s, bottle/banana/jar 0.3-0.4 s; cached
#: 5-30 ms (CoACD's defaults: 8.6 s and 49 pieces for a bowl). ``threshold`` is CoACD's
#: concavity tolerance (relative to the mesh size); a lower value gives more pieces, which
#: ``max_convex_hull`` then merges back to 8 at the cost of some volume.
COACD_OPTIONS = dict(
    threshold=0.05,
    max_convex_hull=MAX_CONVEX_PIECES,
    preprocess_mode="auto",
    preprocess_resolution=50,
    resolution=1000,
    mcts_nodes=10,
    mcts_iterations=60,
    mcts_max_depth=3,
    pca=False,
    merge=True,
    decimate=True,
    max_ch_vertex=MAX_PIECE_VERTICES,
    extrude=False,
    apx_mode="ch",
    seed=0,
)


def cache_dir() -> Path:
    """The CoACD cache folder: ``$QD_CACHE_DIR/convex`` or ``~/.cache/qd-stack/convex``."""
    root = os.environ.get("QD_CACHE_DIR")
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "qd-stack"
    return base / "convex"


def reduced_hull(points: np.ndarray, max_vertices: int = MAX_PIECE_VERTICES) -> trimesh.Trimesh:
    """Convex hull of ``points`` with at most ``max_vertices`` vertices.

    When the full hull has more, its vertices are thinned by farthest-point sampling (starting
    from the vertex farthest from their centroid) and the hull of those is returned: it lies
    inside the full hull. Deterministic.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    hull = trimesh.convex.convex_hull(points)
    vertices = np.asarray(hull.vertices)
    if len(vertices) <= max_vertices:
        return hull
    return trimesh.convex.convex_hull(vertices[farthest_point_indices(vertices, max_vertices)])


def scaled_to_volume(piece: trimesh.Trimesh, volume: float) -> trimesh.Trimesh:
    """``piece`` scaled about its centroid to ``volume``: for a round shape approximated by an
    inscribed polytope, so that the polytope errs both ways instead of only inwards."""
    center = np.asarray(piece.center_mass)
    scale = (volume / piece.volume) ** (1.0 / 3.0)
    return trimesh.Trimesh(vertices=center + scale * (piece.vertices - center), faces=piece.faces,
                           process=False)


def farthest_point_indices(points: np.ndarray, count: int) -> np.ndarray:
    """Sorted indices of ``count`` points spread by farthest-point sampling (deterministic)."""
    first = int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))
    chosen = [first]
    distance = np.linalg.norm(points - points[first], axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(distance))
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(points - points[nxt], axis=1))
    return np.array(sorted(chosen))


def is_nearly_convex(mesh: trimesh.Trimesh, tolerance: float = 0.02) -> bool:
    """True when the hull's volume exceeds the mesh's by at most ``tolerance`` (relative)."""
    return float(mesh.convex_hull.volume) <= (1.0 + tolerance) * float(mesh.volume)


def coacd_pieces(mesh: trimesh.Trimesh, *, use_cache: bool = True, **overrides) -> list[trimesh.Trimesh]:
    """Convex decomposition of a watertight mesh by CoACD, cached on disk (see module doc).

    Args:
      mesh: watertight mesh, metres.
      use_cache: read and write the on-disk cache.
      **overrides: replace entries of ``COACD_OPTIONS``.

    Returns:
      At most ``max_convex_hull`` convex meshes, each with at most ``MAX_PIECE_VERTICES``
      vertices (CoACD's own vertex limit, enforced again with ``reduced_hull``).
    """
    options = {**COACD_OPTIONS, **overrides}
    unknown = sorted(set(options) - set(COACD_OPTIONS))
    if unknown:
        raise ValueError(f"unknown CoACD option(s) {unknown}; known: {sorted(COACD_OPTIONS)}")
    key = _cache_key(mesh, options)
    path = cache_dir() / f"{key}.npz"
    if use_cache and path.is_file():
        try:
            return _read_pieces(path)
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry is recomputed and overwritten
    pieces = _run_coacd(mesh, options)
    if use_cache:
        _write_pieces(path, pieces)
    return pieces


def _cache_key(mesh: trimesh.Trimesh, options: dict) -> str:
    h = hashlib.sha256()
    h.update(mesh_digest(mesh).encode())
    h.update(json.dumps(options, sort_keys=True).encode())
    h.update(_coacd_version().encode())
    h.update(str(MAX_PIECE_VERTICES).encode())
    return h.hexdigest()[:32]


def _coacd_version() -> str:
    try:
        return metadata.version("coacd")
    except metadata.PackageNotFoundError:
        return "unknown"


def _run_coacd(mesh: trimesh.Trimesh, options: dict) -> list[trimesh.Trimesh]:
    import coacd  # imported here: loading its shared library costs time and prints nothing

    coacd.set_log_level("off")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), **options)
    pieces = [reduced_hull(np.asarray(vertices)) for vertices, _ in parts if len(vertices) >= 4]
    pieces = [p for p in pieces if p.volume > 0.0]
    if not pieces:
        raise RuntimeError("CoACD returned no convex piece")
    return pieces


def _write_pieces(path: Path, pieces: list[trimesh.Trimesh]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for i, piece in enumerate(pieces):
        arrays[f"v{i}"] = np.asarray(piece.vertices, dtype=np.float64)
        arrays[f"f{i}"] = np.asarray(piece.faces, dtype=np.int64)
    atomic_write(path, lambda f: np.savez(f, count=np.array(len(pieces)), **arrays))


def _read_pieces(path: Path) -> list[trimesh.Trimesh]:
    with np.load(path) as data:
        count = int(data["count"])
        return [
            trimesh.Trimesh(vertices=data[f"v{i}"], faces=data[f"f{i}"], process=False)
            for i in range(count)
        ]
