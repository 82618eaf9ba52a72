"""``python -m stack.loop_report``: the combined table and plot of several loop runs."""
import json

from stack import loop_report
from stack.evaluation.loop import load_runs, report_rows


def _results(detector, attempts, successes, failures, empty):
    return {"protocol": "dense_clutter", "detector": detector, "attempts": attempts, "successes": successes,
            "grasp_success_rate": successes / attempts, "objects": 10, "removed": 9, "knocked_off": 1,
            "object_removal_rate": 0.9, "failures": failures, "empty_observations": empty,
            "planning_s": {"median": 0.4, "max": 0.9}, "rounds": [{}]}


def test_table_and_plot(tmp_path, capsys):
    a, b = tmp_path / "qd.json", tmp_path / "gpd.json"
    a.write_text(json.dumps(_results("qd", 10, 8, {"missed": 1, "slipped": 1}, {"unreachable": 2})))
    b.write_text(json.dumps(_results("gpd", 12, 6, {"missed": 5, "odd": 1}, {"no_grasp": 3})))
    assert loop_report.main([str(a), str(b), "--plot", str(tmp_path / "p.png"), "--markdown"]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("| dense_clutter")]
    assert len(lines) == 2
    # failures: missed, collision_on_approach, knocked_off, slipped, stuck_in_hand, motion_error
    assert ("| qd | 1 | 10 | 10 | 8 | 80.0 % | 9 (1) | 90.0 % | 0.40 / 0.90 "
            "| 1 | 0 | 0 | 1 | 0 | 0 | 0 | 0 | 2 |") in lines[0]
    assert "| 50.0 %" in lines[1] and "| odd 1 | 3 | 0 |" in lines[1]
    assert (tmp_path / "p.png").stat().st_size > 1000
    rows = report_rows(load_runs([b]))
    assert rows[0]["other_failures"] == {"odd": 1}        # a reason not in the list is kept, not lost


def test_bad_files_are_clear_errors(tmp_path, capsys):
    assert loop_report.main([str(tmp_path / "nope.json")]) == 2
    assert "not found" in capsys.readouterr().err
    (tmp_path / "x.json").write_text("{}")
    assert loop_report.main([str(tmp_path / "x.json")]) == 2
    assert "protocol" in capsys.readouterr().err


def test_runs_from_other_trees_are_flagged(tmp_path, capsys):
    clean = {"git_commit": "a" * 40, "dirty": False}
    paths = []
    for name, code in (("one", clean), ("two", clean), ("three", {**clean, "dirty": True}), ("four", None)):
        r = _results(name, 10, 8, {}, {})
        if code is not None:
            r["code"] = code
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps(r))
    assert loop_report.main([str(p) for p in paths[:2]]) == 0
    assert "warning" not in capsys.readouterr().err        # one committed tree: nothing to say
    assert loop_report.main([str(p) for p in paths]) == 0
    err = capsys.readouterr().err
    assert "not all made from one committed tree" in err
    assert "three.json: aaaaaaaaaa (uncommitted changes)" in err and "four.json: not recorded" in err
    # one commit on two kinds of CPU (bf16 on one): QD's networks ran in two precisions
    for name, flags in (("one", ["amx_bf16"]), ("two", [])):
        r = json.loads((tmp_path / f"{name}.json").read_text())
        r["code"]["machine"] = {"cpu": "X", "bf16_flags": flags}
        (tmp_path / f"{name}.json").write_text(json.dumps(r))
    assert loop_report.main([str(p) for p in paths[:2]]) == 0
    err = capsys.readouterr().err
    assert "bf16 amx_bf16" in err and "bf16 none" in err


def test_git_state_names_the_commit_and_changes(tmp_path):
    import subprocess

    from stack.io.files import git_state

    assert git_state(tmp_path) == {"git_commit": "unknown", "dirty": None}
    run = lambda *a: subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)  # noqa: E731
    run("init", "-q")
    (tmp_path / "f").write_text("1")
    run("add", "f")
    run("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    state = git_state(tmp_path)
    assert len(state["git_commit"]) == 40 and state["dirty"] is False
    (tmp_path / "f").write_text("2")
    assert git_state(tmp_path)["dirty"] is True


def test_rounds_table_marks_the_rounds_that_took_the_first_runs_course(tmp_path, capsys):
    def round_(seed, poses, successes, end="cleared"):
        return {"seed": seed, "successes": successes, "removed": successes, "objects": 3, "end_reason": end,
                "attempts": [{"X_WG": p} for p in poses]}

    a, b = _results("qd", 5, 4, {}, {}), _results("qd", 5, 3, {}, {})
    a["rounds"] = [round_(0, [[1], [2]], 2), round_(1, [[3], [4], [5]], 2)]
    b["rounds"] = [round_(0, [[1], [2]], 2), round_(1, [[3], [6], [7]], 1, "3_failures_in_a_row"),
                   round_(2, [[8]], 1)]
    pa, pb = tmp_path / "base.json", tmp_path / "change.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    assert loop_report.main([str(pa), str(pb), "--rounds"]) == 0
    lines = capsys.readouterr().out.splitlines()
    at = lines.index(next(line for line in lines if line.startswith("seed")))
    assert lines[at].split() == ["seed", "base", "change"]
    assert lines[at + 1].endswith("2/2, 2/3, cleared =")                  # seed 0: the same grasps
    assert lines[at + 2].split()[-3:] == ["1/3,", "1/3,", "3_failures_in_a_row"]   # seed 1: another course
    assert lines[at + 3].split()[:2] == ["2", "-"]                        # seed 2: only in the second run


def test_rounds_that_share_a_seed_are_told_apart_by_their_index(tmp_path, capsys):
    run = _results("qd", 2, 1, {}, {})
    # the isolated protocol: its configurations share one seed
    run["rounds"] = [{"seed": 0, "round": k, "successes": k, "removed": k, "objects": 1, "end_reason": "x",
                      "attempts": [{"X_WG": [k]}]} for k in range(2)]
    p = tmp_path / "iso.json"
    p.write_text(json.dumps(run))
    assert loop_report.main([str(p), str(p), "--rounds"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split()[:4] for line in lines if "(seed 0)" in line]
    assert rows == [["0", "(seed", "0)", "0/1,"], ["1", "(seed", "0)", "1/1,"]]
def test_by_view_splits_the_attempts_at_the_border_of_the_cameras_view(tmp_path, capsys):
    import numpy as np

    def top_down(x, y):
        X = np.eye(4)
        X[:3, :3] = [[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]]        # approach -z_W, closing along y_W
        X[:3, 3] = [x, y, 0.05]
        return X.tolist()

    # the default camera, 0.55 m above (0.5, 0) looking down, sees the table to about
    # y = +-0.21 m at the grasps' height (45 deg across its 480 rows): one grasp under the
    # camera, one reaching past that border, one beyond it
    attempts = [{"X_WG": top_down(0.5, 0.0), "width": 0.04, "success": True, "failure_reason": ""},
                {"X_WG": top_down(0.5, 0.19), "width": 0.04, "success": False,
                 "failure_reason": "collision_on_approach"},
                {"X_WG": top_down(0.5, -0.25), "width": 0.04, "success": True, "failure_reason": ""}]
    # an attempt that records its own view (a closer look's, from another camera) is taken at its word
    attempts.append({"X_WG": top_down(0.5, -0.25), "width": 0.04, "success": True, "failure_reason": "",
                     "in_view": True, "looked_closer": True})
    r = _results("qd", 4, 3, {"collision_on_approach": 1}, {})
    r["rounds"] = [{"seed": 0, "attempts": attempts}]
    p = tmp_path / "qd.json"
    p.write_text(json.dumps(r))
    assert loop_report.main([str(p), "--by-view", "--markdown"]) == 0
    cells = [c.strip() for c in capsys.readouterr().out.splitlines()[-1].strip("|").split("|")]
    assert cells == ["qd", "qd", "2/2 (100.0 %)", "1/2 (50.0 %)", "collision_on_approach 1", "1/1 (100.0 %)"]
    # a misspelt scenario key is a clear error
    assert loop_report.main([str(p), "--by-view", "--scenario-text", "{camera: {fov: 3}}"]) == 2
    assert "fov" in capsys.readouterr().err


def _seeded(seed, successes, attempts, removed=5, objects=5, round_index=None):
    return {"seed": seed, "round": seed if round_index is None else round_index, "successes": successes,
            "attempts": [{}] * attempts, "removed": removed, "objects": objects}


def test_compare_gives_the_paired_difference_and_its_interval(tmp_path, capsys):
    from stack.evaluation.loop import paired_difference

    base = [_seeded(s, 5, 5) for s in range(20)]
    same = paired_difference(base, base)
    assert same["rounds"] == 20 and same["grasp_success"]["difference"] == 0.0
    assert same["grasp_success"]["ci95"] == [0.0, 0.0]
    # one failed attempt more in each of 10 rounds: 100/100 against 100/110, removal the same
    worse = [_seeded(s, 5, 6 if s % 2 else 5) for s in range(20)]
    d = paired_difference(base, worse)
    assert abs(d["grasp_success"]["difference"] - (100 / 110 - 1.0)) < 1e-12
    lo, hi = d["grasp_success"]["ci95"]
    assert lo < d["grasp_success"]["difference"] < hi < 0.0           # below, the interval too
    assert d["removal"]["difference"] == 0.0
    # one failure in 20 rounds: the interval reaches 0
    once = [_seeded(s, 5, 6 if s == 3 else 5) for s in range(20)]
    assert paired_difference(base, once)["grasp_success"]["ci95"][1] == 0.0
    # only the rounds both played count, matched by seed and round index; the draw is seeded
    partial = paired_difference(base, worse[:5] + [_seeded(99, 0, 5)])
    assert partial["rounds"] == 5
    assert paired_difference(base, worse) == d
    assert paired_difference(base, [])["grasp_success"]["difference"] is None
    # the command's table
    paths = []
    for name, rounds in (("base", base), ("worse", worse)):
        attempts = sum(len(x["attempts"]) for x in rounds)
        r = _results(name, attempts, sum(x["successes"] for x in rounds), {}, {})
        r["rounds"] = rounds
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps(r))
    assert loop_report.main([str(p) for p in paths] + ["--compare"]) == 0
    out = capsys.readouterr().out
    assert "worse  base" in out and "100.0 % -> 90.9 %: -9.1 [" in out
    assert loop_report.main([str(paths[0]), "--compare"]) == 2
    assert "two runs or more" in capsys.readouterr().err
