"""The warm-up fills numba's on-disk cache with every kernel, and venv-run runs it once per
version of the code that uses numba (stack.io.numba_cache, stack.warm_up, venv-run)."""
from __future__ import annotations

import hashlib
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from stack.io.numba_cache import cached_kernels, inlined, kernel_modules

REPO = Path(__file__).resolve().parents[2]


def _env(**extra):
    return dict(os.environ, PYTHONPATH=str(REPO), **extra)


def test_every_cached_kernel_is_found():
    modules = kernel_modules()
    assert {"stack.detection.qd", "stack.geometry.push", "stack.detection.gpd",
            "stack.groundtruth.antipodal"} <= set(modules)
    sources = [(REPO / (m.replace(".", "/") + ".py")).read_text() for m in modules]
    decorated = sum(len(re.findall(r"^@njit\([^)]*cache=True", text, re.MULTILINE)) for text in sources)
    names = [n for n, _ in cached_kernels()]
    assert len(names) == decorated, names
    assert "stack.detection.qd._voxel_keys" in names and "stack.geometry.push._push_kernel" in names


def test_a_second_process_after_the_warm_up_compiles_nothing():
    """What the warm-up leaves on disk is what a new process needs: every kernel's signatures
    load from the cache (the first run compiles whatever the cache lacks, as venv-run's does)."""
    runs = [subprocess.run([sys.executable, "-m", "stack.warm_up", "--list"], cwd=REPO, env=_env(),
                           capture_output=True, text=True, timeout=600) for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr
    listed = runs[1].stdout.split()
    assert listed and all(Path(f).is_file() for f in listed)
    assert {Path(f).suffix for f in listed} == {".nbi", ".nbc"}
    summary = re.search(r"(\d+) cached kernels: (\d+) signature\(s\) compiled, (\d+) loaded", runs[1].stderr)
    assert summary, runs[1].stderr
    n_kernels, compiled, loaded = map(int, summary.groups())
    assert compiled == 0, runs[1].stderr
    assert n_kernels == len(cached_kernels()) and loaded > 0
    # every kernel numba calls directly has its own entry on disk
    assert all(any(f"{n.rsplit('.', 2)[-2]}.{n.rsplit('.', 1)[-1]}-" in f for f in listed)
               for n, k in cached_kernels() if not inlined(k)), listed


def test_clear_cache_deletes_a_kernels_files(tmp_path):
    """In a cache of its own (NUMBA_CACHE_DIR), one small kernel compiled, listed, deleted."""
    code = (
        "from stack.io.numba_cache import cache_files, cached_kernels, clear_cache\n"
        "from stack.geometry.hand_collision import _hand_bounds\n"
        "_hand_bounds(0.04, 0.01, 0.011, 0.045, 0.0275, 0.0525, 0.0)\n"
        "k = [(n, d) for n, d in cached_kernels() if n.endswith('._hand_bounds')]\n"
        "files = cache_files(k)\n"
        f"print(len(files), all(str(f).startswith({str(tmp_path)!r}) for f in files))\n"
        "print(len(clear_cache(k)), len(cache_files(k)))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=_env(NUMBA_CACHE_DIR=str(tmp_path)),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    listed, deleted = r.stdout.split("\n")[:2]
    assert listed == "2 True" and deleted == "2 0", r.stdout


def _fake_project(tmp_path: Path):
    """venv-run beside a pyproject.toml and a module that uses numba, with a venv whose python
    is a script: it logs its calls, and as ``-m stack.warm_up`` lists one cache file it makes."""
    project = tmp_path / "project"
    (project / "stack").mkdir(parents=True)
    (project / "venv-run").write_text((REPO / "venv-run").read_text())
    (project / "venv-run").chmod(0o755)
    (project / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    (project / "stack" / "kernels.py").write_text("from numba import njit\n")
    (project / "stack" / "plain.py").write_text("x = 1\n")
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    log = tmp_path / "calls.log"
    python = venv / "bin" / "python"
    python.write_text(f"""#!/usr/bin/env bash
echo "$*" >> {log}
if [ "$1 $2" = "-m stack.warm_up" ]; then
  [ -f {tmp_path}/fail ] && exit 1
  mkdir -p {project}/stack/__pycache__ && touch {project}/stack/__pycache__/k.nbi
  echo {project}/stack/__pycache__/k.nbi
fi
""")
    python.chmod(python.stat().st_mode | stat.S_IEXEC)
    sha = hashlib.sha256((project / "pyproject.toml").read_bytes()).hexdigest()
    (venv / ".qd-stack-installed").write_text(sha + "\n")   # installed: venv-run skips pip
    return project, venv, log


def test_venv_run_warms_up_once_per_version_of_the_kernels(tmp_path):
    ldconfig = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True)
    if "libusb-1.0.so.0" not in ldconfig.stdout:
        pytest.skip("venv-run would install libusb-1.0-0 first")
    project, venv, log = _fake_project(tmp_path)

    def run():
        # (QD_PEERS off: CI sets it, and the peers' installer is not part of this small project)
        env = dict(os.environ, QD_VENV=str(venv), QD_PEERS="")
        r = subprocess.run([str(project / "venv-run"), "true"], env=env, capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr
        calls = log.read_text().splitlines() if log.exists() else []
        log.unlink(missing_ok=True)
        return [c for c in calls if c.startswith("-m stack.warm_up")], r.stderr

    first, _ = run()
    assert first == ["-m stack.warm_up --fresh --list"]
    assert run()[0] == []                                        # done: skipped
    (project / "stack" / "plain.py").write_text("x = 2\n")       # no numba there: still done
    assert run()[0] == []
    (project / "stack" / "kernels.py").write_text("from numba import njit  # edited\n")
    assert len(run()[0]) == 1                                    # a kernel module changed
    assert run()[0] == []
    (project / "stack" / "__pycache__" / "k.nbi").unlink()       # the cache went away
    assert len(run()[0]) == 1
    (project / "pyproject.toml").write_text("[project]\nname = 'y'\n")
    sha = hashlib.sha256((project / "pyproject.toml").read_bytes()).hexdigest()
    (venv / ".qd-stack-installed").write_text(sha + "\n")
    assert len(run()[0]) == 1                                    # the dependencies changed
    # a warm-up that fails warns, runs the command anyway, and is tried again next time
    (tmp_path / "fail").touch()
    (project / "stack" / "kernels.py").write_text("from numba import njit  # again\n")
    calls, err = run()
    assert len(calls) == 1 and "warm-up failed" in err
    (tmp_path / "fail").unlink()
    assert len(run()[0]) == 1
    assert run()[0] == []


def test_venv_run_passes_the_commands_output_through(tmp_path):
    """The command's stdout and stderr (its progress bars, its error messages) reach the caller,
    warm-up or not, and its exit status is venv-run's."""
    ldconfig = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True)
    if "libusb-1.0.so.0" not in ldconfig.stdout:
        pytest.skip("venv-run would install libusb-1.0-0 first")
    project, venv, _ = _fake_project(tmp_path)
    env = dict(os.environ, QD_VENV=str(venv), QD_PEERS="")
    for _ in range(2):    # the first run warms up, the second does not
        r = subprocess.run([str(project / "venv-run"), "bash", "-c", "echo out; echo err >&2; exit 3"],
                           env=env, capture_output=True, text=True, timeout=60)
        assert (r.returncode, r.stdout, r.stderr.splitlines()[-1:]) == (3, "out\n", ["err"]), r.stderr
