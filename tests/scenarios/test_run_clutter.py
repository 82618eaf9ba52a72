"""Whole-scenario checks of ``python -m stack.run_clutter``: a short round end to end, its
results JSON and its rerun recording; and the clear errors for bad input."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stack import run_clutter
from stack.evaluation.loop import end_reason_class
from stack.io.readback import (
    read_attempts,
    read_clouds,
    read_depth_images,
    read_observations,
    read_plans,
    read_poses,
    recording_sizes,
)
from stack.io.recording import COMPACT_CLOUD_VOXEL, COMPACT_DEPTH_STRIDE
from systems import pick_loop

RESULT_KEYS = {"attempts", "successes", "grasp_success_rate", "objects", "removed",
               "object_removal_rate", "rounds", "wall_s", "failures", "per_category"}
ATTEMPT_KEYS = {"object", "category", "X_WG", "success", "failure_reason"}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    rrd, results = out / "smoke.rrd", out / "smoke.json"
    rc = run_clutter.main(["--scenario-name", "smoke", "--detector", "oracle", "--objects", "2",
                           "--rrd", str(rrd), "--results", str(results), "--quiet"])
    assert rc == 0
    return rrd, json.loads(results.read_text())


@pytest.mark.slow
def test_smoke_round_writes_results(smoke_run):
    _, r = smoke_run
    assert RESULT_KEYS <= set(r)
    assert r["objects"] >= 1 and len(r["rounds"]) == 1
    assert r["attempts"] == sum(len(x["attempts"]) for x in r["rounds"])
    assert r["successes"] <= r["attempts"]
    for a in r["rounds"][0]["attempts"]:
        assert ATTEMPT_KEYS <= set(a)
        assert a["success"] or a["failure_reason"]
        assert np.asarray(a["X_WG"]).shape == (4, 4)
    assert r["rounds"][0]["end_reason"], "every round says why it ended"
    # The oracle clears two separated objects: the motion stack works end to end.
    assert r["successes"] >= 1, r["rounds"][0]


@pytest.mark.slow
def test_recording_verifies_and_holds_the_attempts(smoke_run):
    rrd, r = smoke_run
    rerun = Path(sys.executable).parent / "rerun"
    proc = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    logged = read_attempts(rrd)
    assert [a["object"] for a in logged] == [a["object"] for a in r["rounds"][0]["attempts"]]
    assert [a["success"] for a in logged] == [a["success"] for a in r["rounds"][0]["attempts"]]


@pytest.mark.slow
def test_the_default_recording_is_compact_and_holds_every_attempt_look_and_plan(smoke_run):
    rrd, r = smoke_run
    rnd = r["rounds"][0]
    assert read_attempts(rrd) == rnd["attempts"]                 # every record, every field
    looks = read_observations(rrd)
    assert len(looks) == len(rnd["attempts"]) + len(rnd["empty_observations"])
    assert sum(o["executed"] for o in looks) == len(rnd["attempts"])
    plans = read_plans(rrd)
    assert len(plans) == len(rnd["attempts"])
    for plan, a in zip(plans, rnd["attempts"]):
        assert (plan["group"], plan["score"], plan["width"]) == (a["group"], a["score"], a["width"])
        np.testing.assert_allclose(plan["X_WG"], a["X_WG"], atol=1e-5)
    # compact: the clouds in 5 mm voxels, the depth at half resolution in mm, still every look
    clouds = read_clouds(rrd)
    assert len(clouds) == len(looks)
    for cloud, look in zip(clouds, looks):
        keys = np.floor(cloud.astype(float) / COMPACT_CLOUD_VOXEL).astype(np.int64)
        assert 0 < len(cloud) == len(np.unique(keys, axis=0)) < look["points"] / 5
    depths = read_depth_images(rrd)
    assert len(depths) == len(looks)
    assert all(dtype == "uint16" and d.shape == (480 // COMPACT_DEPTH_STRIDE, 640 // COMPACT_DEPTH_STRIDE)
               for d, dtype in depths)
    tool0 = read_poses(rrd, "world/robot/tool0")
    assert len(tool0) < rnd["sim_time_s"] / 0.1                 # only the poses that moved


def _main_fails(args, capsys, match):
    rc = run_clutter.main(args + ["--rrd", "", "--results", "", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert match in err, err
    assert "Traceback" not in err


def test_misspelt_scenario_key(capsys):
    _main_fails(["--scenario-text", "{planner: {lift_hieght: 0.3}}"], capsys, "lift_hieght")


def test_missing_and_empty_object_dirs(tmp_path, capsys):
    _main_fails(["--object-set", str(tmp_path / "nope")], capsys, "neither a named set")
    _main_fails(["--object-set", str(tmp_path)], capsys, "no mesh files")


def test_object_dir_with_only_a_too_big_mesh(tmp_path, capsys):
    trimesh.creation.box(extents=[0.2, 0.2, 0.2]).export(tmp_path / "crate.stl")
    _main_fails(["--object-set", str(tmp_path)], capsys, "too big for the gripper")


def test_unknown_detector(capsys):
    _main_fails(["--detector", "magic"], capsys, "unknown detector")


@pytest.mark.slow
def test_a_failing_simulation_ends_the_round_with_its_reason(monkeypatch):
    """A simulator error (a diverging contact solve, say) is caught, the round ends, and the
    reason is in the results instead of a traceback."""
    import pydrake.systems.analysis as analysis

    real = analysis.Simulator

    class Diverging:
        def __init__(self, diagram):
            self._sim = real(diagram)

        def __getattr__(self, name):
            return getattr(self._sim, name)

        def AdvanceTo(self, t):
            if t > 1.0:
                raise RuntimeError("SAP: the solver did not converge (injected)")
            return self._sim.AdvanceTo(t)

    import systems.clutter_scene as clutter_scene
    from systems.scenario import load_scenario

    scenario = load_scenario(scenario_name="smoke")
    scenario.objects.count = 1
    # the dump fails
    monkeypatch.setattr(clutter_scene, "Simulator", Diverging)
    r = pick_loop.run_round(scenario, 0, 0)
    assert r["end_reason"].startswith("clutter failed: RuntimeError: SAP"), r["end_reason"]
    assert r["objects"] == 0 and r["attempts"] == []
    # the round's simulation fails
    monkeypatch.setattr(clutter_scene, "Simulator", real)
    monkeypatch.setattr(pick_loop, "Simulator", Diverging)
    r = pick_loop.run_round(scenario, 0, 0)
    assert r["end_reason"].startswith("simulation failed at t = 1.00 s"), r["end_reason"]
    assert "did not converge" in r["end_reason"]


def test_dump_outcome_sorts_table_box_and_floor():
    from systems.clutter_scene import IN_BOX_HEIGHT, dump_outcome
    from systems.scene import TableTop

    def at(x, y, z):
        X = np.eye(4)
        X[:3, 3] = [x, y, z]
        return X

    center, size = (0.5, 0.0), (0.6, 0.7)
    poses = [at(0.5, 0.1, 0.03), at(0.6, 0.1, 0.2), at(0.66, 0.17, 0.89), at(0.9, 0.0, 0.03),
             at(0.5, 0.0, -0.7), at(0.5, 0.0, IN_BOX_HEIGHT + 1e-3)]
    assert dump_outcome(poses, TableTop(center, size, 0.0)) == ["table", "table", "box", "off", "off", "box"]
    # the box test measures from the table's top (the scene's is at z = 0; the fall test is absolute)
    raised = [X.copy() for X in poses[:3]]
    for X in raised:
        X[2, 3] += 0.75
    assert dump_outcome(raised, TableTop(center, size, 0.75)) == ["table", "table", "box"]


@pytest.mark.slow
def test_an_object_left_in_the_dump_box_is_not_on_the_table(monkeypatch):
    """An object the dump left in the lifted box is reported as such and left out of the round
    (on seed 185 one fell from there when the round began and the simulation diverged)."""
    from systems.scenario import load_scenario

    scenario = load_scenario(scenario_name="smoke")
    scenario.objects.count = 2
    scenario.max_sim_time = 0.5

    def dump(scenario, objects, rng):
        poses = [np.eye(4), np.eye(4)]
        poses[0][:3, 3] = [0.5, 0.0, 0.05]
        poses[1][:3, 3] = [0.55, 0.05, 0.89]   # wedged in the box, 0.8 m up
        return poses

    monkeypatch.setattr(pick_loop, "make_clutter", dump)
    r = pick_loop.run_round(scenario, 0, 0)
    assert r["objects_made"] == 2 and r["objects"] == 1
    assert len(r["objects_left_in_dump_box"]) == 1 and r["objects_fell_off_while_dumping"] == []
    assert r["objects_left_in_dump_box"][0] not in r["categories"]
    assert not r["end_reason"].startswith("simulation failed"), r["end_reason"]


@pytest.mark.slow
def test_a_killed_run_resumes_without_repeating_rounds(tmp_path):
    results, rrd = tmp_path / "r.json", tmp_path / "r.rrd"
    base = ["--scenario-name", "smoke", "--detector", "oracle", "--objects", "1", "--results", str(results),
            "--rrd", str(rrd), "--quiet"]
    assert run_clutter.main(base + ["--rounds", "1"]) == 0      # the run that was "killed" after round 0
    first = json.loads(results.read_text())["rounds"][0]
    assert run_clutter.main(base + ["--rounds", "2", "--resume"]) == 0
    r = json.loads(results.read_text())
    assert [x["seed"] for x in r["rounds"]] == [0, 1]
    assert r["rounds"][0] == first                               # kept, not run again
    assert r["attempts"] == sum(len(x["attempts"]) for x in r["rounds"])
    assert rrd.is_file() and (tmp_path / "r.from-1.rrd").is_file()  # the first recording is kept
    # a results file of another run is refused, naming what differs
    assert run_clutter.main(base + ["--rounds", "3", "--resume", "--detector", "qd"]) == 2
    assert run_clutter.main(base + ["--rounds", "3", "--resume",
                                    "--scenario-text", "{planner: {lift_height: 0.25}}"]) == 2


@pytest.mark.slow
def test_rounds_on_a_process_pool_match_the_rounds_run_here(tmp_path):
    base = ["--scenario-name", "smoke", "--detector", "oracle", "--objects", "1", "--rounds", "2", "--quiet"]
    assert run_clutter.main(base + ["--results", str(tmp_path / "here.json"),
                                    "--rrd", str(tmp_path / "here.rrd")]) == 0
    assert run_clutter.main(base + ["--results", str(tmp_path / "pool.json"), "--rrd-full",
                                    "--rrd", str(tmp_path / "pool.rrd"), "--workers", "2"]) == 0
    here, pool = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("here", "pool"))
    assert pool["executor"]["backend"] == "process" and here["executor"]["backend"] == "serial"

    def outcome(rounds):
        return [(r["round"], r["seed"], r["removed"], r["end_reason"],
                 [(a["object"], a["success"], a["failure_reason"]) for a in r["attempts"]]) for r in rounds]

    assert outcome(pool["rounds"]) == outcome(here["rounds"])
    assert pool["attempts"] == here["attempts"] and pool["successes"] == here["successes"]
    # in a worker each round writes its own recording, and it reads back; --rrd-full makes
    # them full (every cloud point up to the cap, full-resolution float32 depth, every pose),
    # what is recorded changes nothing else
    here_rrd = tmp_path / "here.rrd"
    for k in (0, 1):
        rrd = tmp_path / f"pool.round-{k:03d}.rrd"
        assert read_attempts(str(rrd)) == pool["rounds"][k]["attempts"]
        looks, depths = read_observations(rrd), read_depth_images(rrd)
        assert len(depths) == len(looks) > 0
        assert all(dtype == "float32" and d.shape == (480, 640) for d, dtype in depths)
        for cloud, look in zip(read_clouds(rrd), looks):
            assert len(cloud) == min(look["points"], 20000)
        assert len(read_poses(rrd, "world/robot/tool0")) >= pool["rounds"][k]["sim_time_s"] / 0.1 - 2
    assert [a["object"] for a in read_attempts(here_rrd)] == [a["object"] for x in here["rounds"]
                                                              for a in x["attempts"]]
    assert all(dtype == "uint16" for _, dtype in read_depth_images(here_rrd))
    def depth_bytes(path):
        return sum(r["bytes"] for r in recording_sizes(path) if r["kind"] == "camera/depth")

    full = sum(depth_bytes(tmp_path / f"pool.round-{k:03d}.rrd") for k in (0, 1))
    assert 0 < depth_bytes(here_rrd) < full / 4
    assert not (tmp_path / "pool.rrd").exists() and here_rrd.is_file()


@pytest.mark.slow
def test_a_round_that_fails_is_reported_kept_out_and_run_again_on_resume(tmp_path, monkeypatch, capsys):
    real = pick_loop.run_round

    def fails_on_seed_1(scenario, round_index, seed, **kw):
        if seed == 1:
            raise RuntimeError("an injected bug")
        return real(scenario, round_index, seed, **kw)

    base = ["--scenario-name", "smoke", "--detector", "oracle", "--objects", "1", "--rounds", "2", "--quiet",
            "--results", str(tmp_path / "r.json"), "--rrd", ""]
    monkeypatch.setattr(pick_loop, "run_round", fails_on_seed_1)
    assert run_clutter.main(base) == 1
    r = json.loads((tmp_path / "r.json").read_text())
    assert [x["seed"] for x in r["rounds"]] == [0]
    assert r["failed_rounds"][0]["round"] == 1 and "an injected bug" in r["failed_rounds"][0]["reason"]
    assert "--resume" in capsys.readouterr().err
    monkeypatch.setattr(pick_loop, "run_round", real)
    assert run_clutter.main(base + ["--resume"]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert [x["seed"] for x in r["rounds"]] == [0, 1] and r["failed_rounds"] == []


def test_end_reasons_are_classed():
    c = end_reason_class
    assert c("cleared") == "cleared" and c("no_grasp") == "no_grasp"
    assert c("simulation failed at t = 30.00 s: RuntimeError: NaN") == "simulation_failed"
    assert c("stopped at the round's time limit of 240.0 s simulated") == "time_limit"
    assert c("motion_error: the viewpoint move would hit ...") == "motion_error"
    assert c("clutter failed: RuntimeError: x") == "clutter_failed"


@pytest.mark.slow
def test_each_attempt_is_shown_as_it_ends(tmp_path, capsys):
    """Without --quiet a round shows its attempts one by one (stderr), not only a bar of rounds."""
    results = tmp_path / "r.json"
    assert run_clutter.main(["--scenario-name", "smoke", "--detector", "oracle", "--objects", "1",
                             "--rounds", "1", "--results", str(results), "--rrd", ""]) == 0
    err = capsys.readouterr().err
    attempts = json.loads(results.read_text())["rounds"][0]["attempts"]
    assert attempts
    lines = [line for line in err.splitlines() if line.startswith("round 0 (seed 0): attempt ")]
    assert len(lines) == len(attempts), err
    assert all("s simulated" in line for line in lines)
