"""Scenario loading: named scenarios, overrides, and clear errors for bad keys."""
import pytest

from systems.scenario import DEFAULT_SCENARIO_FILE, Scenario, ScenarioError, load_scenario


def test_every_named_scenario_loads():
    import yaml

    names = list(yaml.safe_load(DEFAULT_SCENARIO_FILE.read_text()))
    assert "default" in names
    for name in names:
        s = load_scenario(scenario_name=name)
        assert isinstance(s, Scenario)
    assert load_scenario(scenario_name="smoke").objects.count == 3


def test_defaults_are_the_papers_protocol():
    s = load_scenario()
    assert s.objects.count == 10
    assert s.plant_config.discrete_contact_approximation == "sap"
    assert s.plant_config.contact_model == "hydroelastic_with_fallback"
    assert s.detector.name == "qd"  # with the shipped weights
    assert s.selection.cluster_distance == 0.02 and s.selection.push_threshold is None


def test_selection_block_loads_and_is_checked():
    s = load_scenario(scenario_text="{selection: {cluster_min_inliers: 5, push_threshold: 0.01}}")
    assert s.selection.cluster_min_inliers == 5 and s.selection.push_threshold == 0.01
    with pytest.raises(ScenarioError, match="cluster_min_inliers"):
        load_scenario(scenario_text="{selection: {cluster_min_inliers: 0}}")
    with pytest.raises(ScenarioError, match="clustr_distance"):
        load_scenario(scenario_text="{selection: {clustr_distance: 0.01}}")


def test_override_text_applies():
    s = load_scenario(scenario_text="{random_seed: 7, planner: {lift_height: 0.3}}")
    assert s.random_seed == 7 and s.planner.lift_height == 0.3


def test_misspelt_key_is_an_error_naming_it(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("default:\n  planner:\n    lift_hieght: 0.3\n")
    with pytest.raises(ScenarioError, match="lift_hieght"):
        load_scenario(filename=f)
    with pytest.raises(ScenarioError, match="radnom_seed"):
        load_scenario(scenario_text="{radnom_seed: 1}")


def test_missing_file_and_name(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(filename=tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="not in"):
        load_scenario(scenario_name="no_such_scenario")


def test_bad_values_are_named():
    with pytest.raises(ScenarioError, match="gripper.force_limit"):
        load_scenario(scenario_text="{gripper: {force_limit: 500.0}}")
    with pytest.raises(ScenarioError, match="camera.noise_model.*structured_light"):
        load_scenario(scenario_text="{camera: {noise_model: kinect}}")
    with pytest.raises(ScenarioError, match="retry_distance"):
        load_scenario(scenario_text="{selection: {retry_distance: -0.01}}")
    with pytest.raises(ScenarioError, match="selection.lift_order.*group, last, score"):
        load_scenario(scenario_text="{selection: {lift_order: first}}")
    with pytest.raises(ScenarioError, match="selection.lift_max"):
        load_scenario(scenario_text="{selection: {lift_max: -0.008}}")
    with pytest.raises(ScenarioError, match="discrete_contact_approximation"):
        load_scenario(scenario_text="{plant_config: {discrete_contact_approximation: tamsi}}")
    with pytest.raises(ScenarioError, match="detector.name"):
        load_scenario(scenario_text="{detector: {name: magic}}")
    with pytest.raises(ScenarioError, match="detector.precision.*fp16"):
        load_scenario(scenario_text="{detector: {precision: fp16}}")
    assert load_scenario(scenario_text="{detector: {precision: fp32}}").detector.precision == "fp32"


def test_the_detectors_standoff_comes_from_the_scenario():
    from stack.detection.factory import make_detector
    from stack.geometry.hand import default_hand

    s = load_scenario(scenario_text="{detector: {standoff: 0.003}}")
    assert make_detector(s.detector, default_hand()).params.standoff == 0.003
    assert make_detector(load_scenario().detector, default_hand()).params.standoff == 0.001
    with pytest.raises(ScenarioError, match="detector.standoff"):
        load_scenario(scenario_text="{detector: {standoff: 0.05}}")


def test_the_detectors_contact_weight_comes_from_the_scenario():
    from stack.detection.factory import make_detector
    from stack.detection.qd import QDParams
    from stack.geometry.hand import default_hand

    s = load_scenario(scenario_text="{detector: {contact_weight: 0.2}}")
    assert make_detector(s.detector, default_hand()).params.contact_weight == 0.2
    assert load_scenario().detector.contact_weight == QDParams().contact_weight   # one default
    with pytest.raises(ScenarioError, match="detector.contact_weight"):
        load_scenario(scenario_text="{detector: {contact_weight: -0.1}}")
    s = load_scenario(scenario_text="{detector: {contact_fraction: 0.1, contact_angle: 35}}")
    params = make_detector(s.detector, default_hand()).params
    assert (params.contact_fraction, params.contact_angle) == (0.1, 35.0)
    with pytest.raises(ScenarioError, match="detector.contact_angle"):
        load_scenario(scenario_text="{detector: {contact_angle: 90}}")
    with pytest.raises(ScenarioError, match="detector.contact_fraction"):
        load_scenario(scenario_text="{detector: {contact_fraction: 0}}")


def test_the_detectors_pad_clearance_comes_from_the_scenario():
    from stack.detection.factory import make_detector
    from stack.detection.qd import QDParams
    from stack.geometry.hand import default_hand

    s = load_scenario(scenario_text="{detector: {pad_weight: 0.5, pad_clearance: 0.004}}")
    params = make_detector(s.detector, default_hand()).params
    assert (params.pad_weight, params.pad_clearance) == (0.5, 0.004)
    d = load_scenario().detector
    assert (d.pad_weight, d.pad_clearance) == (QDParams().pad_weight, QDParams().pad_clearance)  # one default
    with pytest.raises(ScenarioError, match="detector.pad_weight"):
        load_scenario(scenario_text="{detector: {pad_weight: 2}}")
    with pytest.raises(ScenarioError, match="detector.pad_clearance"):
        load_scenario(scenario_text="{detector: {pad_clearance: 0.1}}")
