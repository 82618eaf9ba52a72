"""The task executor: results written as they finish, resume without repeats, failures counted."""
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from stack.executor.tasks import ResultStore, example_task, run_tasks


def _tasks(n, **kw):
    return [(f"t{i}", (float(i),) + tuple(kw.get(i, ()))) for i in range(n)]


def test_serial_runs_records_and_counts_failures(tmp_path):
    store = ResultStore(tmp_path / "r.jsonl")
    tasks = _tasks(4) + [("bad", (9.0, "raise"))]
    c = run_tasks(example_task, tasks, store, progress=False)
    assert c["backend"] == "serial" and c["ok"] == 4 and c["failed"] == 1 and c["skipped"] == 0
    assert store.get("t3")["result"]["square"] == 9.0
    assert "ValueError" in store.get("bad")["reason"]
    lines = (tmp_path / "r.jsonl").read_text().splitlines()
    assert len(lines) == 5 and {json.loads(s)["key"] for s in lines} == {"t0", "t1", "t2", "t3", "bad"}


def test_resume_runs_only_what_is_missing_and_survives_a_cut_line(tmp_path):
    path = tmp_path / "r.jsonl"
    store = ResultStore(path)
    run_tasks(example_task, _tasks(2), store, progress=False)
    with open(path, "a") as f:
        f.write('{"key": "t2", "ok": tr')           # a kill in the middle of a write
    store = ResultStore(path)
    assert store.dropped_lines == 1 and len(store) == 2
    c = run_tasks(example_task, _tasks(4), store, progress=False)
    assert c["skipped"] == 2 and c["submitted"] == 2 and c["ok"] == 2
    keys = [json.loads(s)["key"] for s in path.read_text().splitlines()]
    assert sorted(keys) == ["t0", "t1", "t2", "t3"]          # each task once


def test_unique_keys_and_known_backends(tmp_path):
    store = ResultStore(tmp_path / "r.jsonl")
    with pytest.raises(ValueError, match="unique"):
        run_tasks(example_task, [("a", (1.0,)), ("a", (2.0,))], store, progress=False)
    with pytest.raises(ValueError, match="backend"):
        run_tasks(example_task, [("a", (1.0,))], store, backend="spark", progress=False)


@pytest.mark.slow
def test_process_pool_retries_a_dead_worker_then_gives_up(tmp_path):
    store = ResultStore(tmp_path / "r.jsonl")
    tasks = _tasks(3) + [("dies_once", (5.0, "die", str(tmp_path / "marker"))), ("always_dies", (6.0, "die"))]
    c = run_tasks(example_task, tasks, store, workers=2, max_retries=1, progress=False)
    assert c["backend"] == "process"
    assert store.get("dies_once")["ok"] and store.get("dies_once")["result"]["square"] == 25.0
    assert store.get("always_dies") == {**store.get("always_dies"), "ok": False, "reason": "worker died"}
    assert all(store.get(f"t{i}")["ok"] for i in range(3))
    assert c["ok"] == 4 and c["failed"] == 1


@pytest.mark.slow
def test_a_hung_task_times_out(tmp_path):
    store = ResultStore(tmp_path / "r.jsonl")
    c = run_tasks(example_task, _tasks(2) + [("hangs", (1.0, "sleep"))], store, workers=2, task_timeout=5,
                  progress=False)
    assert "timed out" in store.get("hangs")["reason"] and c["ok"] == 2


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_small_job_through_a_local_ray_head_on_loopback(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    # Ray 2.60 turns token authentication on for `ray start` when it finds a token (as a
    # previous run may leave): off for both the head and this driver, on loopback only.
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    env = dict(os.environ, RAY_AUTH_MODE="disabled")
    ray_cli = Path(sys.executable).parent / "ray"
    port = _free_port()
    import tempfile

    env_dir = Path(tempfile.mkdtemp(prefix="qdray", dir="/tmp"))  # Ray's socket paths must stay short
    start = subprocess.run([str(ray_cli), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                            "--num-cpus=2", "--include-dashboard=false", f"--temp-dir={env_dir}",
                            "--disable-usage-stats"], capture_output=True, text=True, timeout=120, env=env)
    assert start.returncode == 0, start.stdout + start.stderr
    try:
        store = ResultStore(tmp_path / "r.jsonl")
        tasks = _tasks(6) + [("bad", (1.0, "raise"))]
        c = run_tasks(example_task, tasks, store, ray_address=f"127.0.0.1:{port}", workers=2, progress=False)
        assert c["backend"] == "ray" and c["ok"] == 6 and c["failed"] == 1
        assert [store.get(f"t{i}")["result"]["square"] for i in range(6)] == [float(i * i) for i in range(6)]
        assert "task 1.0 was asked to fail" in store.get("bad")["reason"]
        # run again: nothing left to do
        assert run_tasks(example_task, tasks, store, ray_address=f"127.0.0.1:{port}",
                         progress=False)["submitted"] == 0
        # dataset generation through the same executor and head: the same bytes as in-process
        from stack.data import generate as gen

        cfg = gen.DataConfig(object_set="household", views=2, samples=6, objects=1, seed=0, chunk_size=1,
                            split=(1.0, 0.0, 0.0))
        m_ray = gen.generate(cfg, tmp_path / "ray", ray_address=f"127.0.0.1:{port}", progress=False)
        m_here = gen.generate(cfg, tmp_path / "here", progress=False)
        assert m_ray["complete"] and m_ray["chunks_done"] == 2
        assert m_ray["chunks"] == m_here["chunks"]  # names, stats and sha256 of every chunk
    finally:
        subprocess.run([str(ray_cli), "stop", "--force"], capture_output=True, timeout=120, env=env)
        shutil.rmtree(env_dir, ignore_errors=True)


def test_a_last_record_without_its_newline_is_kept_and_the_next_lands_on_its_own_line(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_text('{"key": "a", "ok": true, "result": 1}')   # killed just before the newline
    store = ResultStore(path)
    assert "a" in store and store.dropped_lines == 0
    store.add({"key": "b", "ok": True, "result": 2})
    again = ResultStore(path)
    assert len(again) == 2 and again.dropped_lines == 0


def _children(pid):
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.slow
def test_sigterm_stops_the_pool_workers_too(tmp_path):
    import signal
    import time

    code = ("import sys; from stack.executor.tasks import ResultStore, run_tasks, example_task\n"
            f"store = ResultStore({str(tmp_path / 'r.jsonl')!r})\n"
            "run_tasks(example_task, [('quick', (1.0,)), ('a', (2.0, 'sleep')), "
            "('b', (3.0, 'sleep'))], store,\n"
            "          workers=2, progress=False)\n")
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 60
    workers = []
    while time.time() < deadline and not (len(workers) >= 2 and (tmp_path / "r.jsonl").exists()):
        time.sleep(0.2)
        workers = [p for p in _children(proc.pid)
                   if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text(errors="ignore")]
    assert len(workers) >= 2, "the pool did not start"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) != 0
    time.sleep(1.0)
    alive = [p for p in workers if Path(f"/proc/{p}").exists()
             and "Z" not in (Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split() or ["Z"])[0]]
    assert not alive, f"workers {alive} outlived their parent"
    assert ResultStore(tmp_path / "r.jsonl").get("quick")["ok"]      # what finished is kept


@pytest.mark.slow
def test_a_result_that_cannot_be_pickled_is_a_failed_record_on_the_pool(tmp_path):
    import threading

    store = ResultStore(tmp_path / "r.jsonl")
    c = run_tasks(threading.Lock, [("lock", ())], store, workers=2, progress=False)
    assert c["failed"] == 1 and "pickle" in store.get("lock")["reason"]
