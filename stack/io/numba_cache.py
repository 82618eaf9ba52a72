"""numba's on-disk cache of the package's kernels: which kernels, where the files are, and the
warm-up that fills it (``python -m stack.warm_up``, which ``venv-run`` runs at install time).

Every kernel of the package is ``@njit(cache=True)``: the first call with new argument types
compiles it (tens of seconds for the whole package on two cores, most of it in the parallel
kernels) and writes the machine code beside the source, in the module's ``__pycache__``
(``<module>.<function>-<line>.py311.nbi``, the index, and ``.nbc`` files, the code); later
processes load it in milliseconds. Where numba puts it:

  - an editable install (``pip install -e .``, what ``venv-run`` does) or a checkout on
    ``PYTHONPATH``: ``stack/<package>/__pycache__/`` of the checkout;
  - a non-editable install: ``site-packages/stack/<package>/__pycache__/`` when the process
    may write there, else numba's user-wide cache (``~/.cache/numba`` on Linux);
  - ``NUMBA_CACHE_DIR`` set: below that folder, whatever the install.

An index entry is keyed by the argument types, the CPU (LLVM's name for it and its feature
flags), the function's bytecode and the numba version; the whole index by the source file's
contents. So a cache made on another CPU, or by another numba, is never used (it is not
wrong, only a miss: numba compiles and adds its own entry), which is why the cache is made on
the machine at install time rather than shipped. A kernel's entry is checked against its own
file only: a kernel that inlines a building block of another module (GPD's search uses
:mod:`stack.geometry.push`'s) keeps a stale entry after that module is edited. ``venv-run``
keys its warm-up on the contents of every module that uses numba and, when they changed,
warms up ``--fresh``: :func:`clear_cache` first, then every kernel compiled anew.

:func:`warm_up` runs every detector (QD, QD:ROT, QD:GC, GPD, the oracle), the selection
hierarchy, the ground-truth labels and the geometry calls behind them on a small scene ray cast
at 160 x 120, through the same functions the loop, the benchmarks and the data pipeline call,
so the argument types (dtypes, layouts, read-only flags) are theirs.
"""
from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import re
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh
from numba.core.registry import CPUDispatcher

import stack
from stack.detection.descriptors import aligned_fraction, pad_clearances
from stack.detection.interface import GroundTruthObject, detect_in_world
from stack.detection.oracle import OracleDetector
from stack.detection.qd import QDParams, make_qd_detector
from stack.geometry.cloud import Intrinsics, transform_points
from stack.geometry.hand import HandGeometry, default_hand
from stack.geometry.hand_collision import (
    PointGrid,
    closing_region_any,
    closing_region_points,
    hand_collides,
)
from stack.geometry.normals import estimate_normals
from stack.geometry.push import push_offsets
from stack.groundtruth.antipodal import antipodal_labels_from_mesh
from stack.groundtruth.labels import check_grasps, label_grasps, pushed_grasps_from_view
from stack.groundtruth.render import invert_pose, look_at, render_view
from stack.selection.hierarchy import refine

_USES_NUMBA = re.compile(r"^(from|import) numba\b", re.MULTILINE)


def kernel_modules() -> list[str]:
    """The package's modules whose source imports numba, by name (sorted): those ``venv-run``
    keys its warm-up on."""
    out = []
    for info in pkgutil.walk_packages(stack.__path__, "stack."):
        if info.ispkg:
            continue
        spec = importlib.util.find_spec(info.name)
        if spec is None or not spec.origin or not spec.origin.endswith(".py"):
            continue
        if _USES_NUMBA.search(Path(spec.origin).read_text()):
            out.append(info.name)
    return sorted(out)


def cached_kernels() -> list[tuple[str, CPUDispatcher]]:
    """(dotted name, dispatcher) of every ``cache=True`` kernel of :func:`kernel_modules`."""
    out = []
    for name in kernel_modules():
        module = importlib.import_module(name)
        for attr, obj in vars(module).items():
            if (isinstance(obj, CPUDispatcher) and obj.__module__ == name
                    and type(obj._cache).__name__ != "NullCache"):
                out.append((f"{name}.{attr}", obj))
    return out


def inlined(kernel: CPUDispatcher) -> bool:
    """A kernel numba only ever inlines into its callers (``inline="always"``): it has no
    cache entries of its own."""
    return kernel.targetoptions.get("inline") == "always"


def _index_path(kernel: CPUDispatcher) -> Path:
    return Path(kernel._cache._cache_file._index_path)


def cache_files(kernels=None) -> list[Path]:
    """The cache files (index and code) that exist for ``kernels`` (default all), sorted."""
    out = []
    for _, kernel in kernels if kernels is not None else cached_kernels():
        index = _index_path(kernel)
        if index.is_file():
            out.append(index)
        out.extend(index.parent.glob(index.name[: -len(".nbi")] + ".*.nbc"))
    return sorted(set(out))


def cached_signatures(kernel: CPUDispatcher) -> int:
    """How many argument-type signatures the on-disk index of ``kernel`` holds for this machine
    (its CPU and numba), by loading none of them."""
    cache_file = kernel._cache._cache_file
    magic = kernel.targetctx.codegen().magic_tuple()
    return sum(1 for key in cache_file._load_index() if key[1] == magic)


def clear_cache(kernels=None) -> list[Path]:
    """Deletes the cache files of ``kernels`` (default all); returns what it deleted."""
    files = cache_files(kernels)
    for f in files:
        f.unlink(missing_ok=True)
    return files


def _scene(hand: HandGeometry):
    """A table, a box, a cylinder and a mug-like ring seen from above at 160 x 120: (points_W
    float32 as the station's camera gives them, X_WC, objects [(mesh in O, X_WO, name)])."""
    table = trimesh.creation.box([0.5, 0.5, 0.02]).apply_translation([0.5, 0.0, -0.01])
    shapes = [("box", trimesh.creation.box([0.05, 0.07, 0.09]), [0.45, -0.06]),
              ("cylinder", trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24), [0.55, 0.06]),
              ("ring", trimesh.creation.annulus(r_min=0.025, r_max=0.04, height=0.05, sections=24),
               [0.56, -0.08])]
    objects = []
    for name, mesh, (x, y) in shapes:
        X_WO = np.eye(4)
        X_WO[:3, 3] = [x, y, -mesh.bounds[0, 2]]
        objects.append((mesh, X_WO, name))
    scene = trimesh.util.concatenate([table] + [m.copy().apply_transform(X) for m, X, _ in objects])
    X_WC = look_at([0.5, 0.0, 0.55], [0.5, 0.0, 0.0])
    view = render_view(scene, X_WC, Intrinsics.from_fov(160, 120, 58.0))
    points_W = transform_points(X_WC, view.points_C).astype(np.float32)
    return points_W, X_WC, objects, view


def _workloads(hand: HandGeometry) -> list[tuple[str, Callable[[], object]]]:
    points_W, X_WC, objects, view = _scene(hand)
    truth = [GroundTruthObject(mesh, X_WO, name) for mesh, X_WO, name in objects]
    small = QDParams(n_samples=40, top_k=5, n_classify=40, n_keep=20, max_points=1000)
    found = {}

    def detect(name, params=small):
        def run():
            detector = (OracleDetector(hand, max_grasps_per_object=5, friction_coefficient=0.7)
                        if name == "oracle" else make_qd_detector(name, hand=hand, params=params))
            found[name] = detect_in_world(detector, points_W, X_WC, table_z=0.0,
                                          ground_truth=truth if name == "oracle" else None)
            if found[name].error:
                raise RuntimeError(f"{name}: {found[name].error}")
        return run

    def selection():
        for name in ("qd", "oracle"):
            refine(points_W, found[name].grasps_W, hand, table_z=0.0)

    def labels():
        mesh, X_WO, _ = objects[0]
        X_CO = invert_pose(X_WC) @ X_WO
        rng = np.random.default_rng(0)
        poses_CG = pushed_grasps_from_view(view.points_C, 10, 4, hand, rng)
        label_grasps(mesh, X_CO, poses_CG, hand)
        check_grasps(mesh, X_CO, poses_CG, hand)
        antipodal_labels_from_mesh(mesh, X_CO, poses_CG, hand)

    def geometry():
        p = view.points_C
        grid = PointGrid.build(p)
        poses = found["qd"].grasps_W.transformed(invert_pose(X_WC), "C").poses
        for points in (p, grid):
            hand_collides(points, poses, hand)
            hand_collides(points, poses, hand, widths=np.full(len(poses), 0.05), inflate=1e-9)
            closing_region_points(points, poses, hand)
            closing_region_any(points, poses, hand)
            closing_region_any(points, poses, hand, point_mask=np.arange(len(p)) % 2 == 0)
        estimate_normals(p, 0.01)
        estimate_normals(p, 0.01, query_points=p[:50])
        aligned_fraction(grid, estimate_normals(p, 0.01)[0], poses, hand, 25.0)   # cloud order
        pad_clearances(grid, poses, hand, 0.006)
        centers, rotations = p[:20], poses[:5, :3, :3]
        push_offsets(p, centers, rotations, hand)
        push_offsets(p, centers[:5], rotations, hand, grid=grid, paired=True, no_contact="farthest",
                     inflate=1e-9)

    # The reference path (QDParams.fast=False, what bench_qd compares against) has kernels of its
    # own: its voxel keys and height maps.
    reference = dataclasses.replace(small, fast=False)
    return ([(f"detect ({name})", detect(name)) for name in ("qd", "qd-rot", "qd-gc", "gpd", "oracle")]
            + [("detect (qd, reference path)", detect("qd", reference)),
               ("selection hierarchy", selection), ("ground-truth labels", labels),
               ("hand collision, normals, push", geometry)])


def warm_up(*, fresh: bool = False, progress: Callable[[str], None] | None = None) -> dict:
    """Calls every kernel on a small scene so that numba writes (or, when its cache already
    holds them, loads) their machine code; ``fresh`` deletes the cache first
    (:func:`clear_cache`). Returns the seconds per workload, and per kernel the signatures
    this process compiled and those it loaded from the cache."""
    say = progress or (lambda _msg: None)
    kernels = cached_kernels()
    deleted = clear_cache(kernels) if fresh else []
    hand = default_hand()
    seconds = {}
    for name, run in _workloads(hand):
        t0 = time.perf_counter()
        run()
        seconds[name] = time.perf_counter() - t0
        say(f"{name}: {seconds[name]:.1f} s")
    per_kernel = {name: {"compiled": sum(k.stats.cache_misses.values()),
                         "loaded": sum(k.stats.cache_hits.values()),
                         "on_disk": cached_signatures(k), "inlined": inlined(k)}
                  for name, k in kernels}
    return {"seconds": seconds, "kernels": per_kernel, "deleted_files": len(deleted),
            "cache_files": [str(f) for f in cache_files(kernels)]}
