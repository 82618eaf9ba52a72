"""Physics grasp trials: a floating 2F-85 closes on an object, is shaken, and must still hold it."""
import dataclasses

import numpy as np
import pytest
import trimesh

from stack.evaluation.physics import perturbations
from stack.geometry.grasp import make_pose
from stack.objects import make_object
from stack.objects.model import ObjectModel, mass_properties
from systems.physics_trial import (
    DIVERGED,
    DROPPED,
    HELD,
    IN_COLLISION,
    TrialConfig,
    closed_grip,
    initial_contacts,
    robust_label,
    run_trial,
)

SHORT = TrialConfig(shake_cycles_z=1, shake_cycles_rot=1, shake_frequency=1.0)


@pytest.fixture(scope="module")
def box():
    return make_object("box", np.random.default_rng(0), name="box")   # about 3.5 x 5.4 x 3.8 cm


def test_perturbations_stay_within_their_bounds():
    X = make_pose([0, 0, -1], [1, 0, 0], [0.01, 0.02, 0.03])
    for P in perturbations(X, np.random.default_rng(0), 50, max_rotation_deg=5.0, max_translation=0.003):
        np.testing.assert_allclose(P[:3, :3] @ P[:3, :3].T, np.eye(3), atol=1e-12)
        angle = np.degrees(np.arccos(np.clip((np.trace(X[:3, :3].T @ P[:3, :3]) - 1) / 2, -1, 1)))
        assert angle <= 5.0 + 1e-9
        assert np.linalg.norm(P[:3, 3] - X[:3, 3]) <= 0.003 + 1e-12


def test_the_shake_lasts_what_the_config_says():
    c = TrialConfig()
    assert c.shake_time == pytest.approx(8.0) and c.duration == pytest.approx(1.6 + 0.3 + 8.0 + 0.5)


@pytest.mark.slow
def test_a_centred_grasp_holds_and_a_grasp_beside_the_object_drops(box):
    close_x = box.mesh.extents[0] < box.mesh.extents[1]
    axis = [1, 0, 0] if close_x else [0, 1, 0]
    held = run_trial(box, make_pose([0, 0, -1], axis, [0, 0, 0]), config=SHORT)
    assert held.outcome == HELD and held.success and held.drift < 0.005, held
    assert held.sim_time == pytest.approx(SHORT.duration, abs=1e-6)
    beside = run_trial(box, make_pose([0, 0, -1], axis, [0.12, 0, 0]), config=SHORT)
    assert beside.outcome == DROPPED and not beside.success and beside.drift > 0.1, beside
    assert beside.sim_time < SHORT.duration     # stopped once the object had fallen away


@pytest.mark.slow
def test_a_thin_plate_is_held_the_fingers_have_closed_before_gravity_comes_on():
    """A fully open hand (85 mm) across a plate's 6 mm: the fingers must have closed on it when
    the object's weight comes on (with 0.6 s of closing they were still 19 mm apart, and it fell)."""
    mesh = trimesh.creation.box(extents=(0.08, 0.05, 0.006))
    mass, inertia = mass_properties(mesh)
    plate = ObjectModel("plate", "plate", mesh, mass, inertia, [mesh], "test")
    # approach along x_O onto the plate's edge, closing across its thickness; G 15 mm inside
    # the edge, so the palm (22.5 mm behind G) stays outside it
    r = run_trial(plate, make_pose([-1, 0, 0], [0, 0, 1], [0.04 - 0.015, 0, 0]), config=SHORT)
    assert r.outcome == HELD, r
    early = run_trial(plate, make_pose([-1, 0, 0], [0, 0, 1], [0.04 - 0.015, 0, 0]),
                      config=dataclasses.replace(SHORT, close_time=0.6))
    assert early.outcome == DROPPED, early
    # what the hand holds when gravity comes on: both pads on the plate, 6 mm apart; after 0.6 s
    # the fingers were still 19 mm apart and touched nothing
    grip = closed_grip(plate, make_pose([-1, 0, 0], [0, 0, 1], [0.04 - 0.015, 0, 0]), config=SHORT)
    assert 0.004 < grip.opening < 0.008 and not grip.in_collision, grip
    assert {"left_pad_collision", "right_pad_collision"} <= {c[0] for c in grip.contacts if c[3] > 10}, grip
    grip = closed_grip(plate, make_pose([-1, 0, 0], [0, 0, 1], [0.04 - 0.015, 0, 0]),
                       config=dataclasses.replace(SHORT, close_time=0.6))
    assert 0.015 < grip.opening < 0.025 and not grip.contacts, grip


@pytest.mark.slow
def test_a_hand_that_starts_inside_the_object_fails_without_simulating(box):
    # G 3.5 cm below the top: the palm (2.25 cm behind G) is inside the box
    r = run_trial(box, make_pose([0, 0, -1], [1, 0, 0], [0, 0, box.mesh.extents[2] / 2 - 0.035]),
                  config=SHORT)
    assert r.outcome == IN_COLLISION and not r.success and r.penetration > 0 and r.sim_time == 0.0
    assert "inside the object" in r.message and r.colliding_part == "palm_collision"
    contacts = initial_contacts(box, make_pose([0, 0, -1], [1, 0, 0],
                                               [0, 0, box.mesh.extents[2] / 2 - 0.035]))
    assert contacts[0] == ("palm_collision", pytest.approx(r.penetration))
    assert initial_contacts(box, make_pose([0, 0, -1], [1, 0, 0], [0, 0, 0])) == []


@pytest.mark.slow
def test_a_simulation_that_fails_is_the_outcome_diverged_not_a_crash(box, monkeypatch):
    import systems.physics_trial as pt

    class Failing(pt.Simulator):
        def AdvanceTo(self, t):
            if t > SHORT.close_time + 0.1:           # after the close, in the first step of the shake
                raise RuntimeError("SAP did not converge (injected)")
            return super().AdvanceTo(t)

    monkeypatch.setattr(pt, "Simulator", Failing)
    r = run_trial(box, make_pose([0, 0, -1], [1, 0, 0], [0, 0, 0]), config=SHORT)
    assert r.outcome == DIVERGED and not r.success and "did not converge" in r.message
    assert SHORT.close_time <= r.sim_time <= SHORT.close_time + 0.1


@pytest.mark.slow
def test_robust_label_is_the_majority(box):
    axis = [1, 0, 0] if box.mesh.extents[0] < box.mesh.extents[1] else [0, 1, 0]
    lab = robust_label(box, make_pose([0, 0, -1], axis, [0, 0, 0]), np.random.default_rng(0), count=2,
                       config=SHORT)
    assert len(lab.trials) == 3 and lab.successes == 3 and lab.label
    bad = robust_label(box, make_pose([0, 0, -1], axis, [0.12, 0, 0]), np.random.default_rng(0), count=2,
                       config=SHORT)
    assert bad.successes == 0 and not bad.label


def test_a_bad_pose_is_a_clear_error(box):
    with pytest.raises(ValueError, match="4x4"):
        run_trial(box, np.full((4, 4), np.nan))


@pytest.mark.slow
def test_physics_eval_killed_and_restarted_has_each_trial_once(tmp_path):
    """Kill a running physics evaluation after its first label, start it again: the results are
    complete and hold each grasp's label once."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    results = tmp_path / "pe" / "results.json"
    trials = tmp_path / "pe" / "results.trials.jsonl"
    args = [sys.executable, "-m", "stack.physics_eval", "--object-set", "bbbcm", "--detector", "qd",
            "--objects", "1", "--views", "1", "--grasps", "4", "--perturbations", "0", "--shake-cycles", "1",
            "--results", str(results), "--quiet"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 300 and (not trials.exists() or not trials.read_text().strip()):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(trials.read_text().splitlines())
    assert 1 <= done_before < 4, "the kill should land mid-run"
    rerun = subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    keys = [json.loads(line)["key"] for line in trials.read_text().splitlines()]
    assert len(keys) == len(set(keys)) == 4
    r = json.loads(results.read_text())
    assert r["executor"]["skipped"] == done_before and r["labels"] == 4 and r["trials"] == 4
    assert {"precision", "trials", "dps", "agreement"} <= set(r)


def test_the_trial_settings_of_a_run_record_the_time_step_and_the_close_time():
    from systems.physics_trial import parse_trial_config
    default = TrialConfig()
    assert parse_trial_config("{}") == {"close_time": default.close_time, "time_step": default.time_step}
    assert parse_trial_config("{close_time: 0.6}")["close_time"] == 0.6
    with pytest.raises(ValueError, match="close_time must be positive"):
        parse_trial_config("{close_time: 0}")
    with pytest.raises(ValueError, match="unknown field"):
        parse_trial_config("{close_tim: 1.0}")
