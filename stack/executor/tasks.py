"""One way to run many independent tasks: inline, on a local process pool, or on Ray.

Heavy jobs (physics trials, dataset chunks, evaluation sweeps) are lists of tasks, each a
picklable function applied to its arguments, keyed by a string. :func:`run_tasks` runs the
ones whose key is not yet in a :class:`ResultStore` and appends each result to the store the
moment it finishes, so a killed job, started again, neither loses nor repeats work.

Backends:
  - ``"serial"``: in this process (``workers == 1``, the default without Ray);
  - ``"process"``: a local ``concurrent.futures`` process pool of ``workers`` (no set-up);
  - ``"ray"``: Ray tasks, on an existing cluster with ``ray_address`` ("auto", or
    "HOST:PORT" of a running head), else on a local Ray instance started on demand with
    ``workers`` CPUs (``pip install ray``).

Failures: a task that raises is recorded as failed with the exception as its reason (every
backend). With the process pool and Ray, a worker process that dies (killed, out of memory, a
crash in native code) has its task retried (pool: the tasks that were running beside it run
again one at a time, so the one that kills its worker is found, and it gets ``max_retries``
more runs alone; Ray: ``max_retries`` re-runs), then it is recorded as failed with reason
"worker died"; a task running longer than ``task_timeout`` seconds is recorded as failed
"timed out" (Ray cancels it; the pool is restarted). The serial backend runs in this process:
it has no timeout, and a crash ends the job (the store keeps what finished). A failed record
counts as done: a later run skips it (delete its line from the store to run it again).

Where the results go: any *sink*, an object with ``key in sink`` (already done?) and
``sink.add(record)`` (called in the parent, in the order tasks finish, with the record
``{"key", "attempts", "ok", "result" | "reason", "wall_s", ...}``). :class:`ResultStore` is
the JSON-lines sink; :mod:`stack.data.generate` has its own (a chunk file plus its manifest
entry), so physics trials, dataset chunks and evaluation rounds share this one executor.
An exception raised by ``add`` (a full disk) stops the job: the workers are killed, and what
was recorded stays. So does Ctrl-C or SIGTERM (as KeyboardInterrupt) in the parent; the
workers ignore SIGINT, so the parent alone decides.

Threads: each pool worker gets ``NUMBA_NUM_THREADS`` and ``OMP_NUM_THREADS`` of
``cpus // workers`` (unless already set), so two workers on two cores do not fight.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

from tqdm import tqdm

from stack.io.files import atomic_write, to_json

BACKENDS = ("serial", "process", "ray")


def read_records(path: str | Path) -> tuple[dict[str, dict], list[bytes], int, bool]:
    """A store file's records, read only: ``(records by key, the good lines each ending in a
    newline, how many lines were dropped (cut by a kill), whether the file ended in a newline)``.
    A later record of a key replaces an earlier one; a missing file is empty."""
    path = Path(path)
    records: dict[str, dict] = {}
    good, dropped = [], 0
    raw_all = path.read_bytes() if path.exists() else b""
    for raw in raw_all.splitlines(keepends=True):
        try:
            rec = json.loads(raw)
            records[str(rec["key"])] = rec
            good.append(raw if raw.endswith(b"\n") else raw + b"\n")
        except (json.JSONDecodeError, KeyError, TypeError):
            dropped += 1
    return records, good, dropped, (not raw_all or raw_all.endswith(b"\n"))


class ResultStore:
    """An append-only JSON-lines file of task records ``{"key", "ok", "result" | "reason", ...}``.

    Loading tolerates a last line cut short by a kill (it is dropped and rewritten when the
    task runs again); a later record of a key replaces an earlier one.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._records, good, self.dropped_lines, ended = read_records(self.path)
        if self.dropped_lines or not ended:
            # rewrite without the broken line(s) and with every line ended, atomically
            atomic_write(self.path, b"".join(good))

    def __contains__(self, key: str) -> bool:
        return str(key) in self._records

    def __len__(self) -> int:
        return len(self._records)

    def get(self, key: str) -> dict | None:
        return self._records.get(str(key))

    def records(self) -> list[dict]:
        return list(self._records.values())

    def add(self, record: dict) -> None:
        """Appends one record (it must have a "key") and flushes it to disk."""
        line = to_json(record) + "\n"
        with open(self.path, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        self._records[str(record["key"])] = record


def _call(fn, args):
    """Runs one task in a worker; an exception comes back as a failed record (not raised)."""
    t0 = time.perf_counter()
    try:
        return {"ok": True, "result": fn(*args), "wall_s": time.perf_counter() - t0, "pid": os.getpid()}
    except Exception as e:  # a task's failure is data, not the job's end
        return {"ok": False, "reason": f"{type(e).__name__}: {e}", "wall_s": time.perf_counter() - t0,
                "pid": os.getpid(), "traceback": traceback.format_exc(limit=5)}


def choose_backend(workers: int, ray_address: str | None, backend: str | None) -> str:
    if backend is not None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown executor backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        return backend
    if ray_address:
        return "ray"
    return "serial" if workers <= 1 else "process"


def run_tasks(fn: Callable, tasks: Iterable[tuple[str, tuple]], store, *, workers: int = 1,
              backend: str | None = None, ray_address: str | None = None, max_retries: int = 2,
              task_timeout: float | None = None, progress: bool = True, desc: str = "tasks",
              unit: str = "task") -> dict:
    """Runs ``fn(*args)`` for every ``(key, args)`` of ``tasks`` whose key is not in ``store``
    (a :class:`ResultStore` or another sink, see the module doc), adding each record to it as
    it finishes.

    Returns counts: ``{"backend", "submitted", "skipped", "ok", "failed", "wall_s"}``.
    """
    backend = choose_backend(workers, ray_address, backend)
    all_tasks = [(str(k), tuple(a)) for k, a in tasks]
    keys = [k for k, _ in all_tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("run_tasks: task keys must be unique")
    todo = [(k, a) for k, a in all_tasks if k not in store]
    counts = {"backend": backend, "submitted": len(todo), "skipped": len(all_tasks) - len(todo), "ok": 0,
              "failed": 0}
    t0 = time.perf_counter()
    bar = tqdm(total=len(all_tasks), initial=counts["skipped"], desc=desc, unit=unit, disable=not progress,
               file=sys.stderr)

    def record(key, rec, attempts):
        rec = {"key": key, "attempts": attempts, **rec}
        store.add(rec)
        counts["ok" if rec["ok"] else "failed"] += 1
        bar.update(1)

    # SIGTERM (a scheduler's or `kill`'s stop) ends the job as Ctrl-C does: the workers are
    # stopped, what finished is kept. Without this the parent dies and leaves its workers behind.
    catch_term = (threading.current_thread() is threading.main_thread()
                  and signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN)
    old_term = signal.signal(signal.SIGTERM, signal.default_int_handler) if catch_term else None
    try:
        if backend == "serial":
            for key, args in todo:
                record(key, _call(fn, args), 1)
        elif backend == "process":
            _run_pool(fn, todo, record, workers, max_retries, task_timeout)
        else:
            _run_ray(fn, todo, record, workers, ray_address, max_retries, task_timeout)
    finally:
        bar.close()
        if catch_term:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if old_term is None else old_term)
    counts["wall_s"] = time.perf_counter() - t0
    return counts


def _run_pool(fn, todo, record, workers, max_retries, task_timeout):
    """A process pool. When a worker dies the pool breaks and every task in flight fails with
    it, so the tasks in flight become suspects and run again one at a time: a death alone is
    that task's (retried up to ``max_retries``, then "worker died"); the others just finish."""
    normal, suspects = list(todo), []
    deaths: dict[str, int] = {}
    while normal or suspects:
        if normal:
            batch, parallel, normal = normal, workers, []
        else:
            batch, parallel = [suspects.pop(0)], 1
        not_started, in_flight = _pool_pass(fn, batch, parallel, record, task_timeout)
        if parallel == 1 and in_flight:  # it died alone: its own fault
            k, a = in_flight[0]
            deaths[k] = deaths.get(k, 0) + 1
            if deaths[k] > max_retries:
                record(k, {"ok": False, "reason": "worker died"}, deaths[k])
            else:
                suspects.insert(0, (k, a))
        else:
            suspects += in_flight
        normal = not_started + normal


def _init_worker() -> None:
    # Ctrl-C goes to the whole process group; the parent alone decides what to do about it.
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _worker_threads(workers: int):
    """While the pool starts its workers (spawn starts them at submit, copying the environment):
    ``NUMBA_NUM_THREADS`` and ``OMP_NUM_THREADS`` of ``cpus // workers``, unless already set.
    The parent's own libraries read them at import, long before, so it is not affected."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    saved = {k: os.environ.get(k) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
    for k in saved:
        os.environ.setdefault(k, str(max(1, cpus // workers)))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _pool_pass(fn, batch, workers, record, task_timeout):
    """Runs ``batch`` on a fresh pool until done or broken; returns (tasks not started, tasks in
    flight when a worker died)."""
    with _worker_threads(workers):
        return _pool_pass_inner(fn, batch, workers, record, task_timeout)


def _pool_pass_inner(fn, batch, workers, record, task_timeout):
    # spawn: no fork of a process holding Drake/torch threads
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                  initializer=_init_worker)
    queue = list(batch)
    futures, started = {}, {}
    in_flight, restart = [], False
    try:
        while queue or futures:
            try:
                while queue and len(futures) < workers:
                    f = pool.submit(_call, fn, queue[0][1])
                    futures[f], started[f] = queue.pop(0), time.monotonic()
            except cf.process.BrokenProcessPool:
                # a worker died before its future said so: whatever was running went with it
                in_flight = list(futures.values())
                futures.clear()
                restart = True
                break
            done, _ = cf.wait(list(futures), timeout=1.0, return_when=cf.FIRST_COMPLETED)
            for f in done:
                k, a = futures.pop(f)
                try:
                    rec = f.result()
                except cf.process.BrokenProcessPool:
                    in_flight.append((k, a))
                    continue
                except Exception as e:  # e.g. its arguments or result would not pickle
                    rec = {"ok": False, "reason": f"{type(e).__name__}: {e}"}
                record(k, rec, 1)
            if in_flight:  # the pool is broken: whatever else was running went with it
                in_flight += list(futures.values())
                futures.clear()
                restart = True
                break
            if task_timeout is not None:
                now = time.monotonic()
                for f, (k, _a) in list(futures.items()):
                    if now - started[f] > task_timeout:
                        futures.pop(f)
                        record(k, {"ok": False, "reason": f"timed out after {task_timeout:.0f} s"}, 1)
                        restart = True  # a hung worker cannot be stopped alone: restart the pool
                if restart:
                    queue = list(futures.values()) + queue  # the others start again, unharmed
                    futures.clear()
                    break
    except BaseException:
        restart = True  # interrupted, or the sink failed: stop the workers now, keep what is recorded
        raise
    finally:
        if restart:
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.kill()
            pool.shutdown(wait=False, cancel_futures=True)
        else:
            pool.shutdown(wait=True)
    return queue, in_flight


def _run_ray(fn, todo, record, workers, ray_address, max_retries, task_timeout):
    try:
        import ray  # optional and slow to import: only the Ray backend needs it
    except ImportError:
        raise RuntimeError("the ray backend needs Ray: pip install ray") from None
    started_here = False
    if not ray.is_initialized():
        kw = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if ray_address:
            ray.init(address=ray_address, **kw)
        else:
            ray.init(num_cpus=max(1, workers), **kw)
        started_here = True
    try:
        remote = ray.remote(max_retries=max_retries, num_cpus=1)(_call)
        fn_ref = ray.put(fn)
        queue = list(todo)
        refs = {}
        started = {}
        # As many in flight as the cluster has CPUs (so a task starts about when it is
        # submitted, and its timeout clock is right); on a local instance, ``workers``.
        cpus = int(ray.cluster_resources().get("CPU", workers)) if ray_address else workers
        limit = max(1, cpus)

        def submit():
            while queue and len(refs) < limit:
                k, a = queue.pop(0)
                r = remote.remote(fn_ref, a)
                refs[r] = k
                started[r] = time.monotonic()

        submit()
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            for r in done:
                k = refs.pop(r)
                try:
                    record(k, ray.get(r), None)
                except ray.exceptions.WorkerCrashedError:
                    record(k, {"ok": False, "reason": "worker died"}, max_retries + 1)
                except ray.exceptions.RayError as e:
                    record(k, {"ok": False, "reason": f"{type(e).__name__}: {e}"}, None)
            if task_timeout is not None:
                now = time.monotonic()
                for r, k in list(refs.items()):
                    if now - started[r] > task_timeout:
                        ray.cancel(r, force=True)
                        refs.pop(r)
                        record(k, {"ok": False, "reason": f"timed out after {task_timeout:.0f} s"}, None)
            submit()
    finally:
        if started_here:
            ray.shutdown()


def example_task(x: float, fail: str = "", marker: str = "") -> dict:
    """A tiny task for tests and for trying a cluster: returns ``{"x": x, "square": x * x}``.

    ``fail="raise"`` raises ValueError; ``fail="die"`` kills its worker process; with
    ``marker`` (a path) it dies only the first time (the marker file records that it did)."""
    if fail == "raise":
        raise ValueError(f"task {x} was asked to fail")
    if fail == "die":
        if not marker or not Path(marker).exists():
            if marker:
                Path(marker).write_text("died once")
            os._exit(3)
    if fail == "sleep":
        time.sleep(3600)
    return {"x": x, "square": x * x, "pid": os.getpid()}
