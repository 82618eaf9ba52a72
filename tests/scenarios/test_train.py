"""stack.train: reproducible, resumable, refuses mismatched checkpoints; shipped provenance."""
import json

import numpy as np
import pytest
import torch

from stack.data.dataset import Dataset
from stack.data.generate import DataConfig, generate
from stack.detection.descriptors import GCInput
from stack.detection.networks import load_network
from stack.learning.trainer import _concatenated, cached_arrays, evaluate_split
from stack.train import main as train_main


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "tiny"
    generate(DataConfig(object_set="household", views=2, samples=20, objects=6, seed=3,
                        split=(0.5, 0.5, 0.0)), out, workers=1, progress=False)
    return out


def weights(path):
    return torch.load(path, map_location="cpu", weights_only=False)["state_dict"]


def same(a, b):
    return all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("kind", ["rot", "gc"])
def test_same_seed_same_weights_and_resume(tiny_data, tmp_path, kind):
    args = [kind, "--data", str(tiny_data), "--seed", "4", "--threads", "1", "--quiet",
            "--cache", str(tmp_path / "cache")]
    assert train_main(args + ["--out", str(tmp_path / "a.pt"), "--epochs", "2"]) == 0
    assert train_main(args + ["--out", str(tmp_path / "b.pt"), "--epochs", "2"]) == 0
    assert same(weights(tmp_path / "a.pt"), weights(tmp_path / "b.pt"))
    # stopped after one epoch, then resumed: the same as the uninterrupted run
    assert train_main(args + ["--out", str(tmp_path / "c.pt"), "--epochs", "1"]) == 0
    assert not same(weights(tmp_path / "a.pt"), weights(tmp_path / "c.pt"))
    assert train_main(args + ["--out", str(tmp_path / "c.pt"), "--epochs", "2"]) == 0
    assert same(weights(tmp_path / "a.pt"), weights(tmp_path / "c.pt"))
    meta = json.loads((tmp_path / "a.pt.json").read_text())
    assert meta["kind"] == kind and len(meta["history"]) == 2
    assert meta["input"]["size"] == 32 and meta["hand"]["outer_diameter"] == 0.105
    assert meta["training"]["seed"] == 4 and meta["data"]["train_samples"] > 0
    assert "average_precision" in meta["metrics"]["val"]
    # another seed trains other weights
    assert train_main(args + ["--out", str(tmp_path / "d.pt"), "--epochs", "1", "--seed", "5"]) == 0
    assert not same(weights(tmp_path / "c.pt"), weights(tmp_path / "d.pt"))


def test_refusals(tiny_data, tmp_path, capsys):
    base = ["rot", "--data", str(tiny_data), "--threads", "1", "--quiet", "--cache", ""]
    assert train_main(base + ["--out", str(tmp_path / "w.pt"), "--epochs", "1"]) == 0
    assert train_main(base + ["--out", str(tmp_path / "w.pt"), "--epochs", "2", "--lr", "0.02"]) == 2
    assert "other arguments" in capsys.readouterr().err
    assert train_main(base + ["--out", str(tmp_path / "w.pt"), "--epochs", "2"]) == 0
    assert train_main(base + ["--out", str(tmp_path / "w.pt"), "--epochs", "1"]) == 2
    assert "already trained 2 epochs" in capsys.readouterr().err
    assert train_main(["gc", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "x.pt"),
                       "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_main(["rot", "--data", str(tiny_data), "--out", "x.pt", "--epochs", "0"])


def test_training_on_two_datasets_uses_their_union(tiny_data, tmp_path_factory, tmp_path, capsys):
    other = tmp_path_factory.mktemp("data") / "other"
    generate(DataConfig(object_set="household", views=2, samples=20, objects=6, seed=9,
                        split=(0.5, 0.5, 0.0)), other, workers=1, progress=False)
    base = ["gc", "--seed", "4", "--threads", "1", "--quiet", "--cache", str(tmp_path / "cache"),
            "--epochs", "1"]
    assert train_main(base + ["--data", str(tiny_data), "--out", str(tmp_path / "one.pt")]) == 0
    assert train_main(base + ["--data", str(other), "--out", str(tmp_path / "two.pt")]) == 0
    assert train_main(base + ["--data", str(tiny_data), "--data", str(other),
                              "--out", str(tmp_path / "both.pt")]) == 0
    one, two, both = (json.loads((tmp_path / f"{n}.pt.json").read_text())["data"]
                      for n in ("one", "two", "both"))
    assert "parts" not in one                                          # one dataset: the record as before
    assert both["train_samples"] == one["train_samples"] + two["train_samples"]
    assert both["val_samples"] == one["val_samples"] + two["val_samples"]
    assert [p["folder"] for p in both["parts"]] == [str(tiny_data), str(other)]
    assert [p["train_samples"] for p in both["parts"]] == [one["train_samples"], two["train_samples"]]
    assert all("average_precision" in p["val_metrics"] for p in both["parts"])
    # each part's metrics are the trained network's on that dataset's own validation inputs
    net, _ = load_network(tmp_path / "both.pt", "gc")
    for folder, part in zip((tiny_data, other), both["parts"]):
        val = cached_arrays(Dataset(folder), "gc", "val", GCInput(), cache_dir=str(tmp_path / "cache"),
                            gc_extra_per_view=150)
        assert evaluate_split(net, "gc", val) == pytest.approx(part["val_metrics"])
    assert not same(weights(tmp_path / "one.pt"), weights(tmp_path / "both.pt"))
    # the same folder twice is refused, as a bad argument
    with pytest.raises(SystemExit) as e:
        train_main(base + ["--data", str(other), "--data", str(other), "--out", str(tmp_path / "x.pt")])
    assert e.value.code == 2 and "different dataset folders" in capsys.readouterr().err


def test_the_union_is_copied_one_dataset_at_a_time():
    a = {"x": np.arange(6.0).reshape(3, 2), "y": np.array([True, False, True])}
    b = {"x": np.arange(4.0).reshape(2, 2) + 10, "y": np.array([False, False])}
    parts = [a, b]
    u = _concatenated(parts)
    assert parts == []                                   # each dataset's arrays let go
    np.testing.assert_array_equal(u["x"], np.concatenate([a["x"], b["x"]]))
    np.testing.assert_array_equal(u["y"], [True, False, True, False, False])
    assert u["x"].dtype == a["x"].dtype
