"""Hand files: what a good one gives, and how a bad one is refused (the file and the field named)."""
import argparse
import math

import pytest
import yaml

from models import MODELS_DIR
from stack.geometry.hand import (
    DEFAULT_HAND_FILE,
    HandFileError,
    HandGeometry,
    add_hand_arg,
    default_hand,
    hand_from_arg,
)

FRANKA_FILE = MODELS_DIR / "franka_hand" / "hand_geometry.yaml"


def write(tmp_path, d, name="hand.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(d))
    return path


def good() -> dict:
    return yaml.safe_load(FRANKA_FILE.read_text())


def test_the_two_shipped_hands_load_and_differ():
    franka, robotiq = HandGeometry.load(FRANKA_FILE), HandGeometry.load(DEFAULT_HAND_FILE)
    assert robotiq == default_hand() and robotiq.name == "robotiq_2f85"
    assert franka.name == "franka_hand"
    # the Franka Hand's stroke: 0-80 mm, 40 mm per finger (models/franka_hand/README.md)
    assert franka.max_aperture == pytest.approx(0.080, abs=1e-9) and franka.min_aperture == 0.0
    # G is the published TCP, and the pads (finger_depth long) end 0.1127 m from the flange
    assert franka.z_tool0_to_G + franka.finger_depth / 2 == pytest.approx(0.1034 + 0.0185 / 2)
    assert {line.split(" ")[0] for line in robotiq.differences(franka)} == {
        "finger_width", "outer_diameter", "finger_depth", "hand_height", "palm_depth", "z_tool0_to_G",
        "body"}
    assert robotiq.differences(robotiq) == []
    # the 2F-85's body: the chassis, the camera bracket and the camera (the Franka Hand's file
    # describes fingers and palm only)
    assert [p.name for p in robotiq.body] == ["chassis", "camera_bracket", "camera"] and franka.body == ()
    assert robotiq.differences(robotiq.without_body(), body=False) == []
    assert [line.split(" ")[0] for line in robotiq.differences(robotiq.without_body())] == ["body"]
    # a dict round trip keeps every field, the body's parts included
    assert HandGeometry.from_dict(franka.to_dict()) == franka
    assert HandGeometry.from_dict(robotiq.to_dict()) == robotiq
    # the records of older datasets and weights have no body: none
    old = robotiq.to_dict()
    del old["body"]
    assert HandGeometry.from_dict(old) == robotiq.without_body()


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(HandFileError, match=rf"hand file {tmp_path / 'nope.yaml'}: no such file"):
        HandGeometry.load(tmp_path / "nope.yaml")


@pytest.mark.parametrize("text, why", [("finger_width: [1, 2\n", "cannot be read as YAML"),
                                       ("- 0.01\n- 0.02\n", "holds no mapping"),
                                       ("", "holds no mapping")])
def test_a_file_that_is_not_a_mapping(tmp_path, text, why):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(HandFileError, match=why) as e:
        HandGeometry.load(path)
    assert str(path) in str(e.value)


@pytest.mark.parametrize("field", ["finger_width", "z_tool0_to_G", "name"])
def test_a_missing_field_is_named(tmp_path, field):
    d = good()
    del d[field]
    path = write(tmp_path, d)
    with pytest.raises(HandFileError, match=rf"missing field\(s\) \['{field}'\]") as e:
        HandGeometry.load(path)
    assert str(e.value).startswith(f"hand file {path}: ")


def test_an_unknown_field_is_named(tmp_path):
    d = good()
    d["fingre_depth"] = d.pop("finger_depth")   # a typo
    path = write(tmp_path, d)
    with pytest.raises(HandFileError, match=r"unknown field\(s\) \['fingre_depth'\]") as e:
        HandGeometry.load(path)
    assert str(path) in str(e.value) and "finger_depth" in str(e.value)


@pytest.mark.parametrize("field, value, named, why", [
    ("finger_width", -0.01, "finger_width", "must be > 0"),
    ("palm_depth", 0.0, "palm_depth", "must be > 0"),
    ("hand_height", "wide", "hand_height", "must be a number"),
    ("finger_depth", True, "finger_depth", "must be a number"),
    ("outer_diameter", math.inf, "outer_diameter", "must be finite"),
    ("hand_height", math.nan, "hand_height", "must be finite"),
    ("min_aperture", 0.08, "min_aperture", "must satisfy 0 <= min_aperture < max_aperture"),
    ("min_aperture", -0.001, "min_aperture", "must satisfy 0 <= min_aperture"),
    ("outer_diameter", 0.0304, "min_aperture", r"max_aperture \(= outer_diameter - 2 finger_width = 0\)"),
    ("z_tool0_to_G", 0.03, "z_tool0_to_G", r"must be >= finger_depth / 2 \+ palm_depth"),
    ("name", "my hand/v2", "name", "must be a plain name"),
    ("name", 3, "name", "must be a plain name"),
])
def test_invalid_values_are_named(tmp_path, field, value, named, why):
    path = write(tmp_path, {**good(), field: value})
    with pytest.raises(HandFileError, match=why) as e:
        HandGeometry.load(path)
    assert str(e.value).startswith(f"hand file {path}: field {named} "), str(e.value)


CHASSIS = {"name": "chassis", "shape": "cylinder", "center": [0.0, 0.0, -0.1], "size": [0.075, 0.075, 0.1]}


@pytest.mark.parametrize("part, why", [
    ({**CHASSIS, "shape": "sphere"}, r"body\[0\] \(chassis\): shape must be one of \['box', 'cylinder'\]"),
    ({**CHASSIS, "size": [0.075, 0.07, 0.1]}, r"a cylinder's size is \[diameter, diameter, length\]"),
    ({**CHASSIS, "size": [0.075, 0.075]}, r"size must be three finite numbers"),
    ({**CHASSIS, "center": [0, 0, math.nan]}, r"center must be three finite numbers"),
    ({**CHASSIS, "size": [0.075, 0.075, 0.0]}, r"every size must be > 0"),
    ({k: v for k, v in CHASSIS.items() if k != "shape"}, r"body\[0\] must have exactly the keys"),
    ({**CHASSIS, "centre": [0, 0, 0]}, r"body\[0\] must have exactly the keys"),
    ("chassis", r"body\[0\] must be a mapping"),
    ({**CHASSIS, "center": [0.0, 0.0, -0.05]}, r"body part chassis reaches into the closing region"),
])
def test_a_bad_body_part_is_named(tmp_path, part, why):
    path = write(tmp_path, {**good(), "body": [part]})
    with pytest.raises(HandFileError, match=why) as e:
        HandGeometry.load(path)
    assert str(e.value).startswith(f"hand file {path}: "), str(e.value)
    ok = HandGeometry.load(write(tmp_path, {**good(), "body": [CHASSIS]}, "ok.yaml"))
    assert ok.body[0].name == "chassis"


def test_body_part_names_differ(tmp_path):
    path = write(tmp_path, {**good(), "body": [CHASSIS, CHASSIS]})
    with pytest.raises(HandFileError, match=r"part names must differ"):
        HandGeometry.load(path)


def test_the_command_line_flag(tmp_path, capsys):
    p = argparse.ArgumentParser(prog="cmd")
    add_hand_arg(p)
    assert p.parse_args([]).hand is None
    franka = p.parse_args(["--hand", str(FRANKA_FILE)]).hand
    assert franka == HandGeometry.load(FRANKA_FILE)
    assert hand_from_arg(None) == default_hand()
    assert hand_from_arg(franka) is franka and hand_from_arg(str(FRANKA_FILE)) == franka
    bad = write(tmp_path, {**good(), "finger_width": -1})
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--hand", str(bad)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"argument --hand: hand file {bad}: field finger_width must be > 0" in err
    with pytest.raises(HandFileError, match="no such file"):
        hand_from_arg(tmp_path / "missing.yaml")


@pytest.mark.parametrize("command", ["stack.generate_data", "stack.train", "stack.evaluate"])
def test_each_command_refuses_a_bad_hand_file_before_it_starts(tmp_path, capsys, command):
    import importlib  # here: each command module is loaded only by its own case

    main = importlib.import_module(command).main
    d = str(tmp_path / "d")
    required = {"stack.generate_data": ["--object-set", "household", "--views", "1", "--out", d],
                "stack.train": ["rot", "--data", d, "--out", str(tmp_path / "w.pt")],
                "stack.evaluate": ["--object-set", "household"]}[command]
    bad = write(tmp_path, {k: v for k, v in good().items() if k != "palm_depth"})
    with pytest.raises(SystemExit) as e:
        main(required + ["--hand", str(bad)])
    assert e.value.code == 2
    assert f"hand file {bad}: missing field(s) ['palm_depth']" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
