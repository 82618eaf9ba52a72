"""stack.detection.networks: shapes, cost, weight files and their checks."""
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from stack.detection.descriptors import GCInput, RotInput
from stack.detection.networks import (
    Architecture,
    WeightsError,
    load_network,
    make_network,
    predict,
    save_weights,
)
from stack.geometry.hand import HandGeometry, default_hand


def test_shapes_and_multiply_adds():
    rot = make_network("rot", 32)
    gc = make_network("gc", 32)
    assert rot(torch.zeros(2, 3, 32, 32)).shape == (2, 196)
    assert gc(torch.zeros(5, 4, 32, 32)).shape == (5, 1)
    a = Architecture(3, 32, 196)
    # conv1 28x28x16x3x25 + conv2 10x10x32x16x25 + fc 800x256 + 256x196
    assert a.multiply_adds() == 28 * 28 * 16 * 75 + 10 * 10 * 32 * 400 + 800 * 256 + 256 * 196
    with pytest.raises(ValueError):
        _ = Architecture(3, 12, 1).feature_size
    p = predict(gc, np.zeros((3, 4, 32, 32), np.float32))
    assert p.shape == (3, 1) and ((p > 0) & (p < 1)).all()
    assert predict(gc, np.zeros((0, 4, 32, 32), np.float32)).shape == (0, 1)


def _meta(kind, hand=None):
    from stack.data.format import orientation_checksum
    from stack.detection.hypotheses import orientation_set

    return {"kind": kind, "hand": (hand or default_hand()).to_dict(),
            "input": (RotInput() if kind == "rot" else GCInput()).to_dict(),
            "orientation_set_sha256": orientation_checksum(orientation_set()) if kind == "rot" else None}


def test_round_trip_and_refusals(tmp_path):
    from stack.data.format import orientation_checksum
    from stack.detection.hypotheses import orientation_set

    torch.manual_seed(0)
    net = make_network("rot", 32)
    path = tmp_path / "rot.pt"
    save_weights(path, net, _meta("rot"))
    assert json.loads((tmp_path / "rot.pt.json").read_text())["architecture"]["conv1"] == 16
    assert "# rot.pt: the ROT network's weights" in (tmp_path / "rot.pt.md").read_text()
    sha = orientation_checksum(orientation_set())
    loaded, _ = load_network(path, "rot", hand=default_hand(), input_config=RotInput(),
                             orientation_sha256=sha)
    x = np.random.default_rng(0).random((4, 3, 32, 32)).astype(np.float32)
    np.testing.assert_array_equal(predict(net, x), predict(loaded, x))

    other = HandGeometry(**{**default_hand().to_dict(), "finger_depth": 0.06})
    with pytest.raises(WeightsError, match="finger_depth"):
        load_network(path, "rot", hand=other)
    with pytest.raises(WeightsError, match="orientation set"):
        load_network(path, "rot", orientation_sha256="0" * 64)
    with pytest.raises(WeightsError, match="inputs"):
        load_network(path, "rot", input_config=RotInput(size=40))
    with pytest.raises(WeightsError, match="'rot' weights, expected 'gc'"):
        load_network(path, "gc")
    with pytest.raises(WeightsError, match="no weights"):
        load_network(tmp_path / "missing.pt", "gc")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="not a weights file"):
        load_network(tmp_path / "junk.pt", "gc")


def test_shipped_weights_fit_the_shipped_hand():
    from stack.detection.qd import DEFAULT_WEIGHTS, QDDetector

    det = QDDetector.load()
    assert det.rot_net.arch.outputs == 196 and det.gc.net.arch.in_channels == 4
    for kind in ("rot", "gc"):
        meta = json.loads((DEFAULT_WEIGHTS / f"{kind}.pt.json").read_text())
        assert meta["training"]["command"].startswith("python -m stack.train")
        val = meta["metrics"]["val"]   # well above chance (an untrained network's AP is the positive rate)
        assert val["average_precision"] > 2 * val["positive_rate"], val
        assert (DEFAULT_WEIGHTS / f"{kind}.pt").stat().st_size < 5_000_000


def test_the_card_s_data_command_parses_back_to_the_dataset_s_config():
    import shlex

    from stack import generate_data as gd
    from stack.data.generate import DataConfig
    from stack.detection.networks import generate_command, generate_config, provenance_card

    manifest = json.loads((Path(__file__).resolve().parents[2] / "data_manifests"
                           / "household300.json").read_text())
    g = generate_config(manifest["config"])
    cmd = generate_command(g, "data/household300")
    args = gd.parse_args(shlex.split(cmd)[3:])
    assert gd.config_from_args(args).to_dict() == {
        **DataConfig(**{**g, "split": tuple(g["split"])}).to_dict()}
    card = provenance_card("gc.pt", {"kind": "gc",
                                     "data": {"folder": "data/household300", "generate_config": g}})
    assert cmd in card


def test_the_card_s_data_command_keeps_every_argument_that_shapes_the_labels():
    """Scenes, the camera's noise model and the label friction reach the card's command."""
    import shlex

    from stack import generate_data as gd
    from stack.data.generate import DataConfig
    from stack.detection.networks import generate_command, generate_config

    want = DataConfig(object_set="household", views=10, samples=100, objects=300, chunk_size=10,
                      max_cloud_points=60000, scenes=300, scene_objects=(1, 10),
                      depth_noise="structured_light", label_friction=0.7).to_dict()
    cmd = generate_command(generate_config(want), "data/scenes300_mu07")
    assert "--label-friction 0.7" in cmd and "--depth-noise structured_light" in cmd
    assert gd.config_from_args(gd.parse_args(shlex.split(cmd)[3:])).to_dict() == want


def test_the_card_of_weights_trained_on_several_datasets_lists_each():
    from stack.detection.networks import generate_command, provenance_card

    def part(folder, n, ap):
        return {"folder": folder, "object_set": "household", "manifest_sha256": folder[-1] * 64,
                "train_samples": n, "val_samples": n // 5, "val_metrics": {"average_precision": ap},
                "generate_config": {"object_set": "household", "views": 10, "samples": 100, "objects": 30}}

    parts = [part("data/a", 100, 0.5), part("data/b", 50, 0.75)]
    card = provenance_card("rot.pt", {"kind": "rot", "data": {**parts[0], "train_samples": 150,
                                                              "val_samples": 30, "parts": parts}})
    assert "The union of 2 datasets: 150 training and 30 validation samples." in card
    for p, ap in zip(parts, ("0.5000", "0.7500")):
        assert f"`{p['folder']}`" in card and f"{p['train_samples']} training" in card
        assert generate_command(p["generate_config"], p["folder"]) in card
        assert f"average_precision {ap}" in card
    assert "## Validation metrics reached (over the union)" in card
