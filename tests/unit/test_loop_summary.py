"""stack.evaluation.loop.summarize: the search looks, the closer looks that found nothing and the
networks' arithmetic of a run."""
from __future__ import annotations

from stack.evaluation.loop import format_table, summarize


def _round(i, attempts, empty, precision):
    return {"round": i, "seed": i, "objects": 2, "attempts": attempts,
            "successes": sum(a["success"] for a in attempts), "removed": 2, "removed_by_grasp": 2,
            "knocked_off": [], "empty_observations": empty, "end_reason": "cleared", "precision": precision}


def _attempt(success, searched=False, again=False):
    return {"category": "box", "success": success, "failure_reason": "" if success else "missed",
            "plan_s": 0.3, "searched": searched, "after_empty_closer": again}


def test_search_looks_and_the_arithmetic_are_summed_over_rounds():
    rounds = [
        _round(0, [_attempt(True), _attempt(True, searched=True)],
               [{"reason": "no_grasp", "view": "viewpoint"}], {"rot": "bf16", "gc": "bf16"}),
        _round(1, [_attempt(False, searched=True), _attempt(True)],
               [{"reason": "no_grasp", "view": "viewpoint"}, {"reason": "unreachable", "view": "search"},
                {"reason": "view_out_of_reach", "view": "search"}],
               {"rot": "fp32", "gc": "fp32"}),
        _round(2, [_attempt(True, again=True)], [{"reason": "unreachable", "view": "closer"}],
               {"gc": "fp32", "rot": "fp32"}),
    ]
    r = summarize(rounds, 1.0, fingerprint="abc", detector="qd", object_set="household")
    assert r["search_looks"] == {"empty": 1, "out_of_reach": 1, "attempts": 2, "successes": 1}
    assert r["empty_observations"] == {"no_grasp": 2, "unreachable": 2}
    assert r["closer_looks_empty"] == {"empty": 1, "attempts_after": 1, "successes_after": 1}
    assert r["precision"] == {"gc bf16 rot bf16": 1, "gc fp32 rot fp32": 2}
    text = format_table(r)
    assert ("search looks beyond the viewpoint's image: 1 found nothing, 1 out of reach; 2 attempts "
            "from one, 1 successes") in text
    assert "networks' arithmetic: gc bf16 rot bf16 (1 rounds), gc fp32 rot fp32 (2 rounds)" in text
    assert ("closer looks that found nothing: 1; 1 attempts from the viewpoint's look after one, "
            "1 successes") in text


def test_runs_without_search_looks_or_networks_print_neither():
    rounds = [_round(0, [_attempt(True)], [], {})]
    r = summarize(rounds, 1.0, fingerprint="abc", detector="oracle", object_set="household")
    assert r["search_looks"] == {"empty": 0, "out_of_reach": 0, "attempts": 0, "successes": 0}
    assert r["precision"] == {}
    text = format_table(r)
    assert "search looks" not in text and "arithmetic" not in text and "closer looks" not in text
