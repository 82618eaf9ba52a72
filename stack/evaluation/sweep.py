"""Rounds of a protocol as tasks of the executor: in this process, on a pool or on Ray, resumable.

In this process the rounds share one recording (:class:`SharedRecording`), each placed after
the last on its timeline; in workers each round writes its own ``NAME.round-NNN.rrd``
(:func:`stack.evaluation.loop.round_recording`). The results JSON is rewritten after every round.
"""
from __future__ import annotations

import dataclasses
import time

from stack.evaluation.loop import round_recording
from stack.executor.tasks import choose_backend, run_tasks
from stack.io.files import write_json
from stack.io.recording import RECORDING_DETAILS, Recorder


class SharedRecording:
    """One recording that in-process rounds share, each placed after the last on its timeline."""

    def __init__(self, recorder, offset: float = 0.0):
        self.recorder, self.offset = recorder, offset


@dataclasses.dataclass(frozen=True)
class RecordingFile:
    """A worker's round recording: where it goes and its ``detail``
    (:data:`stack.io.recording.RECORDING_DETAILS`)."""

    path: str
    detail: str = RECORDING_DETAILS[0]


def run_sweep(task_fn, scenario, jobs, *, kept: list[dict], rrd: str | None, results_path: str | None,
              summarize_fn, to_worker, workers: int = 1, ray_address: str | None = None,
              quiet: bool = False, desc: str = "rounds", rrd_detail: str = RECORDING_DETAILS[0]) -> dict:
    """Runs rounds as tasks through :func:`stack.executor.tasks.run_tasks` and returns the results.

    ``task_fn(scenario, round_index, seed, recording, placement, extra, report) -> dict`` runs
    one round (``systems.pick_loop.round_task``; ``report``: not ``quiet``, a line per
    attempt); ``to_worker(scenario)`` is what a worker gets in place of the scenario (the typed
    yaml text: Drake's configs do not pickle).
    ``jobs``: ``(round_index, seed, placement, extra)`` per round;
    ``kept``: records of rounds already done (a resumed run), not run again. In this process
    (``workers == 1``, no Ray) the rounds share the recording ``rrd``, one after another; on a
    pool or Ray each round writes its own (:func:`round_recording`, a :class:`RecordingFile`);
    ``rrd_detail``: "compact" or "full" (:class:`stack.io.recording.Recorder`). The results JSON is
    rewritten after every round (``summarize_fn(rounds in order, wall_s)``), so a killed run
    keeps what it did; a round whose task fails (raises, or its worker dies) is listed in
    ``failed_rounds`` (round index and reason) and is not kept: ``--resume`` runs it again.
    """
    t0 = time.perf_counter()
    backend = choose_backend(workers, ray_address, None)
    in_process = backend == "serial"
    rounds = {f"round {r['round']}": r for r in kept}
    failed: dict[str, str] = {}

    def results() -> dict:
        out = summarize_fn([rounds[k] for k in sorted(rounds, key=lambda k: rounds[k]["round"])],
                           time.perf_counter() - t0)
        out["failed_rounds"] = [{"round": int(k.split()[1]), "reason": v}
                                for k, v in sorted(failed.items(), key=lambda kv: int(kv[0].split()[1]))]
        out["executor"] = {"backend": backend, "workers": workers,
                           "ray_address": ray_address}
        return out

    class Sink:
        def __contains__(self, key):
            return key in rounds

        def add(self, rec):
            if rec["ok"]:
                rounds[rec["key"]] = rec["result"]
                failed.pop(rec["key"], None)
            else:
                failed[rec["key"]] = rec["reason"]
            if results_path:
                write_json(results(), results_path)

    shared = (SharedRecording(Recorder(rrd, detail=rrd_detail), sum(r["sim_time_s"] + 1.0 for r in kept))
              if rrd and in_process else None)
    if in_process:
        sent = scenario
    else:
        sent = to_worker(scenario)

    def recording(k):
        """Round ``k``'s recording: the shared one in process, else the round's own (or none)."""
        if in_process:
            return shared
        return RecordingFile(round_recording(rrd, k), rrd_detail) if rrd else None

    try:
        tasks = [(f"round {k}", (sent, k, seed, recording(k), placement, extra, not quiet))
                 for k, seed, placement, extra in jobs]
        run_tasks(task_fn, tasks, Sink(), workers=workers, ray_address=ray_address, progress=not quiet,
                  desc=desc, unit="round")
    finally:
        if shared is not None:
            shared.recorder.close()
    out = results()
    if results_path:
        write_json(out, results_path)
    return out
