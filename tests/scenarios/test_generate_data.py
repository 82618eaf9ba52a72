"""The dataset command (stack.generate_data), its library (stack.data.generate, stack.data.format)
and its reader (stack.data.dataset).

Most tests run the real pipeline around a fast stand-in for the geometry (this module is also
the stand-in backend: ``$QD_GENERATE_DATA_BACKEND=test_generate_data``), so that resume, kills,
write failures and determinism are checked in seconds; ``test_real_backend_*`` run the real
render / push / label functions on a tiny set.
"""
from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stack import generate_data as gd
from stack.data import format as data_format
from stack.data import generate as gen
from stack.data.dataset import Dataset, DatasetError
from stack.io.files import file_sha256

REPO = Path(__file__).resolve().parents[2]
FAKE = "test_generate_data"

# ------------------------------------------------------------------------------------------
# The stand-in backend (same API as stack.detection.hypotheses / stack.groundtruth.render /
# stack.groundtruth.labels).


class RenderError(ValueError):
    pass


#: A camera lower than this (z of its position in O, metres) sees "nothing": RenderError.
OUT_OF_FRAME_BELOW = float(os.environ.get("FAKE_OUT_OF_FRAME_BELOW", "-0.3"))
#: Seconds of sleep per rendered view (to kill a subprocess mid-run).
VIEW_DELAY_S = float(os.environ.get("FAKE_VIEW_DELAY_S", "0"))
#: NaN rows appended to every rendered cloud.
NAN_ROWS = 3


class _View:
    def __init__(self, points_C, normals_C):
        self.points_C, self.normals_C = points_C, normals_C


def orientation_set():
    from scipy.spatial.transform import Rotation

    return Rotation.random(196, random_state=0).as_matrix()


def view_poses(n_views, radius=0.5, rng=None):
    # (stack.groundtruth.render.look_at would import open3d: seconds per subprocess on a busy machine.)
    d = rng.normal(size=(n_views, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    X = np.tile(np.eye(4), (n_views, 1, 1))
    for X_OC, z in zip(X, -d):
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        X_OC[:3, 0], X_OC[:3, 1], X_OC[:3, 2], X_OC[:3, 3] = x, np.cross(z, x), z, -radius * z
    return X


#: random_scale raises RenderError (as the real one does for a degenerate mesh).
DEGENERATE = False


def random_scale(mesh, rng):
    if DEGENERATE:
        raise RenderError("the mesh has zero surface area (degenerate triangles)")
    m = mesh.copy()
    f = float(rng.uniform(0.8, 1.2))
    m.apply_scale(f)
    m.metadata["scale"] = f
    return m


def render_view(mesh, X_OC, intrinsics=None, *, noise_std=0.0, rng=None):
    if VIEW_DELAY_S:
        time.sleep(VIEW_DELAY_S)
    if X_OC[2, 3] < OUT_OF_FRAME_BELOW:
        raise RenderError("camera below the object")
    seed = int(abs(X_OC[:3, 3]).sum() * 1e6) % (2 ** 31)
    p_O, face = trimesh.sample.sample_surface(mesh, 300, seed=seed)
    X_CO = np.linalg.inv(X_OC)
    p_C = p_O @ X_CO[:3, :3].T + X_CO[:3, 3]
    n_C = mesh.face_normals[face] @ X_CO[:3, :3].T
    nan = np.full((NAN_ROWS, 3), np.nan)
    return _View(np.vstack([p_C, nan]), np.vstack([n_C, nan]))


def push_to_contact(points_C, centers_C, rotations, hand):
    K, R = len(centers_C), len(rotations)
    poses = np.zeros((K, R, 4, 4))
    poses[..., :3, :3] = rotations[None]
    poses[..., :3, 3] = centers_C[:, None, :]
    poses[..., 3, 3] = 1
    code = (np.floor(np.abs(centers_C).sum(1) * 1e5).astype(np.int64)[:, None] + np.arange(R)[None]) % 5
    return poses, code != 0


def label_grasps(mesh, X_CO, poses_CG, hand):
    return (np.floor(np.abs(poses_CG[:, :3, :]).sum((1, 2)) * 1e4).astype(np.int64) % 3) == 0


# ------------------------------------------------------------------------------------------
# Helpers.


@pytest.fixture
def fake_backend(monkeypatch):
    monkeypatch.setenv(gen.BACKEND_ENV, FAKE)
    monkeypatch.setattr(gen, "_BACKEND", None)
    yield
    gen._BACKEND = None


SMALL = dict(object_set="household", views=2, samples=10, objects=3, seed=0, chunk_size=1,
             split=(0.34, 0.33, 0.33))


def small_cfg(**kw) -> gen.DataConfig:
    return gen.DataConfig(**{**SMALL, **kw})


def chunk_hashes(out: Path) -> dict[str, str]:
    return {p.name: file_sha256(p) for p in sorted((out / data_format.CHUNK_DIR).glob("*.npz"))}


def cli_args(cfg: gen.DataConfig, out: Path, workers=1) -> list[str]:
    return ["--object-set", cfg.object_set, "--views", str(cfg.views), "--samples", str(cfg.samples),
            "--objects", str(cfg.objects), "--seed", str(cfg.seed), "--chunk-size", str(cfg.chunk_size),
            "--split", ",".join(map(str, cfg.split)), "--out", str(out), "--workers", str(workers),
            "--no-progress"]


def subprocess_env(**extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parent), str(REPO),
                                         env.get("PYTHONPATH", "")])
    env[gen.BACKEND_ENV] = FAKE
    env.update({k: str(v) for k, v in extra.items()})
    return env


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the small config with the stand-in backend (12 chunks)."""
    mp = pytest.MonkeyPatch()
    mp.setenv(gen.BACKEND_ENV, FAKE)
    mp.setattr(gen, "_BACKEND", None)
    out = tmp_path_factory.mktemp("reference")
    cfg = small_cfg(objects=4, views=3)
    manifest = gen.generate(cfg, out, progress=False)
    mp.undo()
    gen._BACKEND = None
    return cfg, out, manifest


# ------------------------------------------------------------------------------------------
# Tests.


def test_small_run_files_manifest_and_counts(fake_backend, tmp_path):
    m = gen.generate(small_cfg(), tmp_path, progress=False)
    assert m["complete"] and m["chunks_done"] == m["chunks_expected"] == 6
    on_disk = json.loads((tmp_path / "manifest.json").read_text())
    assert on_disk["complete"] and on_disk["chunks"] == m["chunks"]
    assert not list(tmp_path.rglob("*.tmp")), "temporary files left behind"
    t = m["totals"]
    assert t["views"] + t["views_skipped"] == 3 * 2
    assert t["rot_labels"] == t["views"] * 10 * 196
    rot_pos = rot_valid = gc = gc_pos = nan = 0
    for e in m["chunks"].values():
        path = tmp_path / e["file"]
        assert file_sha256(path) == e["sha256"] and path.stat().st_size == e["bytes"]
        with np.load(path) as z:
            assert tuple(k.removesuffix(".npy") for k in z.files) == data_format.CHUNK_KEYS
            c = {k: z[k] for k in z.files}
        n = len(c["view_index"])
        assert list(c["view_index"]) == e["views"]
        assert c["rot_labels"].shape == c["rot_valid"].shape == (n, 10, 196)
        assert not (c["rot_labels"] & ~c["rot_valid"]).any(), "a positive label on an invalid push"
        assert c["cloud_offsets"][-1] == len(c["points_C"]) == len(c["normals_C"])
        assert np.isfinite(c["points_C"]).all(), "NaN points were stored"
        for j in range(n):
            m_j = c["cloud_offsets"][j + 1] - c["cloud_offsets"][j]
            assert (c["sample_indices"][j] < m_j).all() and len(set(c["sample_indices"][j])) == 10
        for v in e["views"]:  # balanced GC subset per view
            sel = c["gc_view"] == v
            assert c["gc_labels"][sel].sum() * 2 == sel.sum()
        j_of = {int(v): j for j, v in enumerate(c["view_index"])}
        for v, s, o, lab in zip(c["gc_view"], c["gc_sample"], c["gc_orientation"], c["gc_labels"]):
            assert c["rot_labels"][j_of[int(v)], s, o] == lab and c["rot_valid"][j_of[int(v)], s, o]
        rot_pos += int(c["rot_labels"].sum())
        rot_valid += int(c["rot_valid"].sum())
        gc += len(c["gc_labels"])
        gc_pos += int(c["gc_labels"].sum())
        nan += e["nan_points_dropped"]
    assert (rot_pos, rot_valid, gc, gc_pos) == (t["rot_positives"], t["rot_valid"], t["gc_poses"],
                                                t["gc_positives"])
    assert t["nan_points_dropped"] == nan == NAN_ROWS * t["views"], "NaN points not counted as dropped"
    # The split is by instance: every object in exactly one split, all chunks of an object in its split.
    splits = {o["index"]: o["split"] for o in m["objects"]}
    assert sorted(splits.values()) == ["test", "train", "val"], f"split of 3 objects at 1/3 each: {splits}"
    for e in m["chunks"].values():
        assert e["split"] == splits[e["object"]]


def test_out_of_frame_views_are_skipped_and_counted(fake_backend, tmp_path, monkeypatch):
    import test_generate_data as me

    monkeypatch.setattr(me, "OUT_OF_FRAME_BELOW", 0.0)  # about half of the views
    m = gen.generate(small_cfg(views=4), tmp_path, progress=False)
    t = m["totals"]
    assert m["complete"]
    assert t["views_skipped"] > 0, "the test wants at least one view out of the frame"
    assert t["views"] + t["views_skipped"] == 3 * 4
    assert t["views_skipped_by_reason"] == {"out_of_frame": t["views_skipped"]}
    for e in m["chunks"].values():
        for s in e["skipped_views"]:
            assert (s["kind"] == "out_of_frame" and "camera below" in s["reason"]
                    and s["view"] not in e["views"])
    # A chunk whose only view was skipped is a complete, empty chunk that the reader handles.
    ds = Dataset(tmp_path)
    assert sum(1 for _ in ds.rot_views()) == t["views"]


def test_degenerate_mesh_skips_its_views(fake_backend, tmp_path, monkeypatch):
    import test_generate_data as me

    monkeypatch.setattr(me, "DEGENERATE", True)
    m = gen.generate(small_cfg(objects=1), tmp_path, progress=False)
    assert m["complete"] and m["totals"]["views"] == 0
    assert m["totals"]["views_skipped_by_reason"] == {"bad_mesh": 2}
    assert list(Dataset(tmp_path).rot_views()) == [] and len(Dataset(tmp_path).gc_samples()["labels"]) == 0


def test_split_is_by_instance_and_deterministic():
    cats = [c for c in ["box", "mug", "can", "bowl"] for _ in range(20)]
    s = gen.assign_splits(cats, (0.7, 0.15, 0.15), seed=3)
    assert s == gen.assign_splits(cats, (0.7, 0.15, 0.15), seed=3)
    assert (s.count("train"), s.count("val"), s.count("test")) == (56, 12, 12)
    for c in set(cats):  # every category reaches every split
        assert {s[i] for i in range(len(cats)) if cats[i] == c} == {"train", "val", "test"}
    assert gen.assign_splits(cats, (1.0, 0.0, 0.0), seed=3) == ["train"] * len(cats)


def test_same_arguments_give_identical_files(fake_backend, tmp_path, reference):
    cfg, ref_out, _ = reference
    gen.generate(cfg, tmp_path, progress=False)
    assert chunk_hashes(tmp_path) == chunk_hashes(ref_out)
    # A rerun of a complete dataset makes nothing and changes nothing.
    before = chunk_hashes(tmp_path)
    m = gen.generate(cfg, tmp_path, progress=False)
    assert m["complete"] and chunk_hashes(tmp_path) == before


def test_resume_after_task_failure(fake_backend, tmp_path, reference):
    cfg, ref_out, _ = reference
    calls = {"n": 0}

    def failing(spec):
        calls["n"] += 1
        if calls["n"] > 5:
            raise RuntimeError("simulated crash")
        return gen.make_chunk(spec)

    with pytest.raises(gen.ChunkFailed, match="simulated crash"):
        gen.generate(cfg, tmp_path, progress=False, task_fn=failing)
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert not m["complete"] and m["chunks_done"] == 5
    m = gen.generate(cfg, tmp_path, progress=False)
    assert m["complete"] and m["chunks_done"] == m["chunks_expected"] == 12
    assert chunk_hashes(tmp_path) == chunk_hashes(ref_out)
    runs = [(r["chunks_kept"], r["chunks_made"], r["ended"]) for r in m["runs"]]
    assert runs == [(0, 5, "failed: ChunkFailed"), (5, 7, "complete")], runs


def test_killed_subprocess_resumes_byte_identical(fake_backend, tmp_path, reference, capsys):
    cfg, ref_out, ref_manifest = reference
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "stack.generate_data", *cli_args(cfg, out)], cwd=REPO,
                            env=subprocess_env(FAKE_VIEW_DELAY_S=0.15), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 60
    done = 0
    while time.time() < deadline and done < 3:
        time.sleep(0.05)
        try:
            done = json.loads((out / "manifest.json").read_text())["chunks_done"]
        except (OSError, ValueError, KeyError):
            pass
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    m = json.loads((out / "manifest.json").read_text())
    assert 3 <= m["chunks_done"] < 12 and not m["complete"], f"kill came too late: {m['chunks_done']} chunks"
    # What a kill may leave: a half-written temporary file, a chunk file the manifest never saw.
    (out / "chunks" / "o0003_v002-002.npz.999.tmp").write_bytes(b"half")
    assert gd.main(cli_args(cfg, out)) == 0  # the rerun, in this process
    assert "resuming" in capsys.readouterr().err
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] and m["chunks"] == ref_manifest["chunks"]
    assert m["runs"][0]["ended"] == "running", "a SIGKILLed run cannot say how it ended"
    assert m["runs"][1]["chunks_kept"] + m["runs"][1]["chunks_made"] == 12
    assert chunk_hashes(out) == chunk_hashes(ref_out), "resumed run differs from an uninterrupted one"
    assert not list(out.rglob("*.tmp"))


def test_sigterm_with_process_pool_then_resume(fake_backend, tmp_path, reference):
    cfg, ref_out, _ = reference
    proc = subprocess.Popen([sys.executable, "-m", "stack.generate_data",
                             *cli_args(cfg, tmp_path, workers=2)],
                            cwd=REPO, env=subprocess_env(FAKE_VIEW_DELAY_S=0.3), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline, done = time.time() + 60, 0
    while time.time() < deadline and done < 2:
        time.sleep(0.05)
        try:
            done = json.loads((tmp_path / "manifest.json").read_text())["chunks_done"]
        except (OSError, ValueError, KeyError):
            pass
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "rerun the same command to resume" in err.lower()
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert not m["complete"] and m["chunks_done"] >= 2
    # What the spawn pool made so far is byte for byte what the in-process reference made.
    ref = chunk_hashes(ref_out)
    made = chunk_hashes(tmp_path)
    assert made and all(ref[name] == h for name, h in made.items()), "workers=2 changed the bytes"
    assert gd.main(cli_args(cfg, tmp_path)) == 0
    assert chunk_hashes(tmp_path) == chunk_hashes(ref_out)


def test_corrupt_and_missing_chunks_are_redone(fake_backend, tmp_path, reference):
    cfg, ref_out, _ = reference
    gen.generate(cfg, tmp_path, progress=False)
    chunks = sorted((tmp_path / "chunks").glob("*.npz"))
    data = chunks[0].read_bytes()
    chunks[0].write_bytes(data[: len(data) // 2])  # truncated
    flipped = bytearray(chunks[1].read_bytes())
    flipped[-100] ^= 0xFF  # one byte changed
    chunks[1].write_bytes(bytes(flipped))
    ds = Dataset(tmp_path, verify=True)  # the reader's checksum check sees it too
    with pytest.raises(DatasetError, match="corrupt"):
        ds.load_chunk(ds.chunks()[1])
    chunks[2].unlink()
    with pytest.raises(DatasetError, match="missing"):
        Dataset(tmp_path)
    m = gen.generate(cfg, tmp_path, progress=False)
    assert m["complete"] and m["runs"][-1]["chunks_redone"] == 3 and m["runs"][-1]["chunks_made"] == 3
    assert chunk_hashes(tmp_path) == chunk_hashes(ref_out)


def test_mismatched_arguments_are_refused(fake_backend, tmp_path, capsys):
    gen.generate(small_cfg(), tmp_path, progress=False)
    with pytest.raises(gen.ConfigMismatch) as e:
        gen.generate(small_cfg(samples=12), tmp_path, progress=False)
    msg = str(e.value)
    assert "samples: 10 in the existing dataset, 12 now" in msg and "start over" in msg
    rc = gd.main(cli_args(small_cfg(seed=5), tmp_path))
    err = capsys.readouterr().err
    assert rc == 2 and "seed: 0 in the existing dataset, 5 now" in err


def test_bad_input_exits_2(tmp_path, capsys):
    rc = gd.main(["--object-set", "no_such_set", "--views", "2", "--out", str(tmp_path / "a")])
    assert rc == 2 and "unknown object set 'no_such_set'" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    rc = gd.main(["--object-set", str(empty), "--views", "2", "--out", str(tmp_path / "b")])
    assert rc == 2 and "no mesh files" in capsys.readouterr().err
    rc = gd.main(["--object-set", "household", "--views", "0", "--out", str(tmp_path / "c")])
    assert rc == 2 and "--views must be >= 1" in capsys.readouterr().err
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "notes.txt").write_text("mine")
    rc = gd.main(["--object-set", "household", "--views", "1", "--objects", "1", "--out", str(stray)])
    assert rc == 2 and "holds no manifest.json" in capsys.readouterr().err


def test_rejected_mesh_is_skipped_and_listed(fake_backend, tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box([0.04, 0.05, 0.06]).export(meshes / "box_1.obj")
    trimesh.creation.icosphere(subdivisions=2, radius=0.03).export(meshes / "ball_1.obj")
    (meshes / "broken_1.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    args = gd.parse_args(["--object-set", str(meshes), "--views", "1", "--out", str(tmp_path / "x")])
    assert gd.config_from_args(args).objects == 2, "default --objects for a folder: its usable meshes"
    out = tmp_path / "out"
    m = gen.generate(small_cfg(object_set=str(meshes), objects=2, views=1), out, progress=False)
    assert m["complete"]
    assert [Path(r["path"]).name for r in m["rejected_meshes"]] == ["broken_1.obj"]
    assert sorted(o["category"] for o in m["objects"]) == ["ball", "box"]


def test_write_failure_is_reported_cleaned_and_resumable(fake_backend, tmp_path, reference, capsys,
                                                         monkeypatch):
    cfg, ref_out, _ = reference
    real_fsync, calls = os.fsync, {"n": 0}

    def full_disk(fd):
        calls["n"] += 1
        if calls["n"] == 6:  # manifest, chunk, manifest, chunk, manifest, chunk 3 <- fails
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", full_disk)
    rc = gd.main(cli_args(cfg, tmp_path))
    err = capsys.readouterr().err
    assert rc == 1
    assert "No space left on device" in err and str(tmp_path) in err and "rerun" in err
    assert not list(tmp_path.rglob("*.tmp")), "the half-written temporary file was left behind"
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert m["chunks_done"] == 2 and not m["complete"]
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert gd.main(cli_args(cfg, tmp_path)) == 0
    assert chunk_hashes(tmp_path) == chunk_hashes(ref_out)


def test_reader_reads_back(fake_backend, reference):
    cfg, out, m = reference
    ds = Dataset(out, verify=True)
    assert ds.complete and ds.hand.max_aperture == pytest.approx(0.085)
    assert ds.check_orientation_set(orientation_set())
    names = {s: {o["name"] for o in ds.objects(s)} for s in ("train", "val", "test")}
    assert not (names["train"] & names["val"]) and not (names["train"] & names["test"]) \
        and not (names["val"] & names["test"])
    assert sum(len(v) for v in names.values()) == cfg.objects
    n_views = 0
    for s in ("train", "val", "test"):
        for view in ds.rot_views(s):
            n_views += 1
            assert view["split"] == s and view["name"] in names[s]
            assert view["labels"].shape == view["valid"].shape == (cfg.samples, 196)
            assert view["points_C"].dtype == np.float32 and view["points_C"].shape == view["normals_C"].shape
            assert view["sample_indices"].max() < len(view["points_C"])
    assert n_views == m["totals"]["views"]
    gc_all = ds.gc_samples()
    assert len(gc_all["labels"]) == m["totals"]["gc_poses"] and gc_all["poses_CG"].shape[1:] == (4, 4)
    assert sum(len(ds.gc_samples(s)["labels"]) for s in ("train", "val", "test")) == len(gc_all["labels"])
    # A GC pose refers back to its view's ROT label.
    k = 0
    v = ds.view_cloud(int(gc_all["object"][k]), int(gc_all["view"][k]))
    assert v["labels"][gc_all["sample"][k], gc_all["orientation"][k]] == gc_all["labels"][k]


def test_reader_errors(tmp_path, fake_backend):
    with pytest.raises(DatasetError, match="does not exist"):
        Dataset(tmp_path / "nothing")
    with pytest.raises(DatasetError, match="no manifest.json"):
        Dataset(tmp_path)
    gen.generate(small_cfg(), tmp_path / "part", progress=False, max_chunks=2)
    with pytest.raises(DatasetError, match="incomplete .2 of 6 chunks"):
        Dataset(tmp_path / "part")
    ds = Dataset(tmp_path / "part", allow_incomplete=True)
    assert len(ds.chunks()) == 2
    next(iter((tmp_path / "part" / "chunks").glob("*.npz"))).unlink()
    with pytest.raises(DatasetError, match="missing"):
        Dataset(tmp_path / "part", allow_incomplete=True)


def test_npz_bytes_are_deterministic_and_loadable(tmp_path):
    arrays = [("a", np.arange(5, dtype=np.int32)), ("b", np.eye(3, dtype=np.float32))]
    data = data_format.npz_bytes(arrays)
    time.sleep(1.1)  # np.savez would stamp another time now
    assert data_format.npz_bytes(arrays) == data
    (tmp_path / "x.npz").write_bytes(data)
    with np.load(tmp_path / "x.npz") as z:
        np.testing.assert_array_equal(z["a"], arrays[0][1])
        np.testing.assert_array_equal(z["b"], arrays[1][1])


# ------------------------------------------------------------------------------------------
# The real geometry (render, push to contact, labels) on a tiny set.

def test_real_backend_small_run(tmp_path, monkeypatch):
    monkeypatch.delenv(gen.BACKEND_ENV, raising=False)
    monkeypatch.setattr(gen, "_BACKEND", None)
    cfg = gen.DataConfig(object_set="household", views=2, samples=10, objects=2, seed=1, chunk_size=1,
                        split=(0.5, 0.5, 0.0))
    m = gen.generate(cfg, tmp_path / "a", progress=False)
    assert m["complete"] and "backend" not in m["config"]
    t = m["totals"]
    assert t["views"] + t["views_skipped"] == 4 and t["rot_labels"] == t["views"] * 10 * 196
    assert 0 < t["rot_positives"] < t["rot_valid"] <= t["rot_labels"]
    assert t["gc_poses"] == 2 * t["gc_positives"] > 0
    from stack.detection.hypotheses import orientation_set as real_orientations

    ds = Dataset(tmp_path / "a", verify=True)
    assert ds.check_orientation_set(real_orientations())
    view = next(iter(ds.rot_views()))
    assert not (view["labels"] & ~view["valid"]).any()
    assert len(view["points_C"]) <= cfg.max_cloud_points
    # Determinism with the real kernels: a second run, one chunk at a time, same bytes.
    gen.generate(cfg, tmp_path / "b", progress=False, max_chunks=1)
    gen.generate(cfg, tmp_path / "b", progress=False)
    assert chunk_hashes(tmp_path / "a") == chunk_hashes(tmp_path / "b")
    gen._BACKEND = None
