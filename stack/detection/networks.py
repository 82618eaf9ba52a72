"""ROT and GC, the two convolutional networks of QD, and their weight files.

Architecture (the paper's: "two convolutional layers (no zero padding, stride 1, kernel size
5) followed by two FC layers", the same for both networks):

  conv 5x5 (C_in -> 16) - ReLU - max-pool 2 - conv 5x5 (16 -> 32) - ReLU - max-pool 2
  - FC (32 * s * s -> 256) - ReLU - FC (256 -> outputs)

with s = ((S - 4) / 2 - 4) / 2 (5 for S = 32). ROT: 3 channels in, one logit per orientation
(196), read through a sigmoid and trained with multi-label binary cross entropy. GC: 4
channels in, one logit, trained with (binary) cross entropy.

Choices: the paper does not give pooling or widths. Max-pooling after each convolution is
what GPD's LeNet does (the network GC descends from) and cuts the first FC layer 16-fold;
16 and 32 filters and 256 hidden units keep a forward pass at 2.4 M multiply-adds per image
(500 ROT crops in about 40 ms on this machine's two cores, fp32), the widest that leaves the
whole QD detection under 250 ms; GPD's 20/50/500 costs 2.8x the time for these inputs
(``benchmarks/bench_qd.py`` measures both).

Weight files: ``NAME.pt`` (a torch state dict and the metadata) and ``NAME.pt.json`` beside it
(the same metadata, readable): kind, architecture, input geometry, hand geometry,
orientation-set checksum (ROT), the data and command that made it, the metrics it reached.
:func:`load_network` refuses weights made for another hand, another orientation set or
another input geometry, and says which.
"""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from stack.detection.hypotheses import N_ORIENTATIONS
from stack.io.files import atomic_write

KINDS = ("rot", "gc")
IN_CHANNELS = {"rot": 3, "gc": 4}


class WeightsError(ValueError):
    """Weights that cannot be used here; the message says why and what to do."""


@dataclasses.dataclass(frozen=True)
class Architecture:
    """Sizes of a QD network (see the module docstring)."""

    in_channels: int
    image_size: int
    outputs: int
    conv1: int = 16
    conv2: int = 32
    hidden: int = 256
    kernel: int = 5

    @property
    def feature_size(self) -> int:
        s = ((self.image_size - self.kernel + 1) // 2 - self.kernel + 1) // 2
        if s < 1:
            raise ValueError(f"image size {self.image_size} is too small for two {self.kernel}x"
                             f"{self.kernel} convolutions and two poolings")
        return s

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def multiply_adds(self) -> int:
        """Multiply-adds of one forward pass of one image."""
        k, S = self.kernel, self.image_size
        o1 = S - k + 1
        p1 = o1 // 2
        o2 = p1 - k + 1
        f = self.feature_size
        return (o1 * o1 * self.conv1 * self.in_channels * k * k
                + o2 * o2 * self.conv2 * self.conv1 * k * k
                + f * f * self.conv2 * self.hidden + self.hidden * self.outputs)


class QDNet(nn.Module):
    """Two 5x5 convolutions, two FC layers; returns logits (N, outputs)."""

    def __init__(self, arch: Architecture):
        super().__init__()
        self.arch = arch
        k = arch.kernel
        self.features = nn.Sequential(
            nn.Conv2d(arch.in_channels, arch.conv1, k), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(arch.conv1, arch.conv2, k), nn.ReLU(), nn.MaxPool2d(2), nn.Flatten())
        f = arch.feature_size
        self.classifier = nn.Sequential(nn.Linear(arch.conv2 * f * f, arch.hidden), nn.ReLU(),
                                        nn.Linear(arch.hidden, arch.outputs))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classifier(self.features(x))


def make_network(kind: str, image_size: int, outputs: int | None = None, **sizes) -> QDNet:
    """A fresh ROT (``outputs`` = orientations, default 196) or GC (1 output) network."""
    if kind not in KINDS:
        raise ValueError(f"network kind must be one of {KINDS}, got {kind!r}")
    if outputs is None:
        outputs = N_ORIENTATIONS if kind == "rot" else 1
    return QDNet(Architecture(IN_CHANNELS[kind], int(image_size), int(outputs), **sizes))


#: images per pass of the convolutions in :func:`predict` (their activations stay in the L2
#: cache: 16 x 28 x 28 floats are 50 kB an image).
FEATURE_CHUNK = 128


def _max_pool2(y: torch.Tensor) -> torch.Tensor:
    """``F.max_pool2d(y, 2)`` of a channels-last ``y`` as two maxima of strided views (rows,
    then columns): the same values, without the indices max_pool2d computes, 1.3x faster."""
    H, W = y.shape[2] // 2 * 2, y.shape[3] // 2 * 2
    z = y.permute(0, 2, 3, 1)[:, :H, :W]            # NHWC, the memory order
    z = torch.maximum(z[:, 0::2], z[:, 1::2])
    return torch.maximum(z[:, :, 0::2], z[:, :, 1::2]).permute(0, 3, 1, 2)


def _features_fast(net: QDNet, x: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """The convolutional half of ``net`` on channels-last ``x``: conv, max-pool, then ReLU
    (ReLU commutes with max-pooling, so the order changes no bit and the ReLU runs on a
    quarter of the values), in place where it can."""
    c1, c2 = net.features[0], net.features[3]
    w1 = c1.weight.to(dtype).contiguous(memory_format=torch.channels_last)
    w2 = c2.weight.to(dtype).contiguous(memory_format=torch.channels_last)
    b1, b2 = c1.bias.to(dtype), c2.bias.to(dtype)
    out = []
    for i in range(0, len(x), FEATURE_CHUNK):
        y = x[i:i + FEATURE_CHUNK].to(dtype).contiguous(memory_format=torch.channels_last)
        y = _max_pool2(F.conv2d(y, w1, b1)).relu_()
        y = _max_pool2(F.conv2d(y, w2, b2)).relu_()
        out.append(y.flatten(1))
    return torch.cat(out) if len(out) > 1 else out[0]


def _classifier(net: QDNet, h: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    l1, l2 = net.classifier[0], net.classifier[2]
    h = F.linear(h, l1.weight.to(dtype), l1.bias.to(dtype)).relu_()
    return F.linear(h, l2.weight.to(dtype), l2.bias.to(dtype))


@torch.inference_mode()
def predict(net: QDNet, images: np.ndarray, *, batch: int = 1024, bf16: bool = False) -> np.ndarray:
    """Sigmoid probabilities of ``images`` ((N, C, S, S) float32): (N, outputs) float32.

    The layers of :class:`QDNet` called one by one on channels-last tensors, the convolutions
    in chunks of :data:`FEATURE_CHUNK` images (oneDNN's direct convolution on the channels-
    last layout, no reorders), the FC layers per ``batch`` as before: in fp32 the same bits
    as :func:`predict_reference` (the module's own forward), 2.5-3x faster on two cores.
    ``bf16``: weights and activations in bfloat16 (AMX where the CPU has it; see
    :func:`choose_precision`), the FC layers' output read back in fp32.
    """
    if not isinstance(net, QDNet):
        return predict_reference(net, images, batch=batch, bf16=bf16)
    x = torch.from_numpy(np.ascontiguousarray(images, dtype=np.float32))
    if len(x) == 0:
        return np.zeros((0, net.arch.outputs), np.float32)
    net.eval()
    dtype = torch.bfloat16 if bf16 else torch.float32
    out = []
    for i in range(0, len(x), batch):
        y = _classifier(net, _features_fast(net, x[i:i + batch], dtype), dtype)
        out.append(torch.sigmoid(y.float()))
    return torch.cat(out).numpy()


def _cpuinfo(field: str) -> str | None:
    """The value of the first ``field`` line of ``/proc/cpuinfo`` (None where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(field):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (``/proc/cpuinfo``; empty where there is none to read)."""
    return frozenset((_cpuinfo("flags") or "").split())


def machine_state() -> dict:
    """What of this machine can change a run's course: the CPU's model name and the bfloat16
    flags QD's precision is chosen by (:func:`choose_precision`: bf16 with AMX or AVX512-BF16,
    fp32 without), ``{"cpu": str, "bf16_flags": [...]}``. The same round on two CPUs can go two ways."""
    return {"cpu": _cpuinfo("model name") or "unknown", "bf16_flags": sorted(usable_bf16_flags())}


#: the flags of a CPU that runs bfloat16 matrix work in hardware: AMX tiles, AVX-512 BF16.
BF16_FLAGS = ("amx_bf16", "avx512_bf16")
_CHOICES: dict = {}

#: oneDNN's instruction-set caps (``ONEDNN_MAX_CPU_ISA``, older ``DNNL_MAX_CPU_ISA``) below
#: which it has no bf16 dot-product instructions (AVX2_VNNI_2 converts bf16 but has none), and
#: those with AVX512-BF16 but no AMX tiles.
_ISA_WITHOUT_BF16 = ("SSE41", "AVX", "AVX2", "AVX2_VNNI", "AVX2_VNNI_2", "AVX512_CORE", "AVX512_CORE_VNNI")
_ISA_WITHOUT_AMX = ("AVX512_CORE_BF16", "AVX512_CORE_FP16", "AVX10_1_512", "AVX10_2_512")


def usable_bf16_flags() -> list[str]:
    """The :data:`BF16_FLAGS` the CPU has and oneDNN may use: a cap set in the environment
    (``ONEDNN_MAX_CPU_ISA=AVX2``, say) takes away what it excludes, since oneDNN would then
    emulate bf16 however the CPU is built."""
    flags = [f for f in BF16_FLAGS if f in cpu_flags()]
    cap = (os.environ.get("ONEDNN_MAX_CPU_ISA") or os.environ.get("DNNL_MAX_CPU_ISA") or "").strip().upper()
    if cap in _ISA_WITHOUT_BF16:
        return []
    if cap in _ISA_WITHOUT_AMX:
        return [f for f in flags if f != "amx_bf16"]
    return flags


def choose_precision(arch: Architecture, *, batch: int = 256) -> dict:
    """The precision for a network of ``arch`` on this CPU, from its flags alone, so that every
    process on one CPU makes the same choice however loaded the machine is (cached per
    architecture and batch; ``arch`` and ``batch`` only label the record).

    - no flag of :data:`BF16_FLAGS` (:func:`usable_bf16_flags`: those the CPU has and no
      ``ONEDNN_MAX_CPU_ISA`` cap excludes): fp32 (oneDNN would emulate bf16, several times
      slower: 9x on an AVX2 EPYC);
    - ``amx_bf16``: bf16 (AMX tiles: about twice fp32's speed on these networks);
    - ``avx512_bf16`` without AMX: bf16 (AVX-512 BF16 dot products; on an AMD EPYC with it,
      bf16 took 0.49-0.58 of fp32's time for GC and 0.62-0.68 for ROT, at 1 and 2 threads,
      batches of 256 and 500). This choice was once made by timing both precisions in each
      process, which let a loaded machine choose fp32 in one process and bf16 in the next;
      ``benchmarks/bench_qd.py`` times both side by side.

    Returns:
      ``{"choice": "fp32" | "bf16", "reason": ..., "flags": [...]}``.
    """
    key = (arch, int(batch))
    if key in _CHOICES:
        return _CHOICES[key]
    flags = sorted(usable_bf16_flags())
    capped = [f for f in BF16_FLAGS if f in cpu_flags() and f not in flags]
    cap = f" (oneDNN capped below {', '.join(capped)} by ONEDNN_MAX_CPU_ISA)" if capped else ""
    if not flags:
        out = {"choice": "fp32", "reason": f"no usable {' or '.join(BF16_FLAGS)}{cap}", "flags": flags}
    elif "amx_bf16" in flags:
        out = {"choice": "bf16", "reason": "the CPU has AMX (amx_bf16)", "flags": flags}
    else:
        out = {"choice": "bf16", "reason": f"the CPU has AVX-512 BF16 (avx512_bf16){cap}", "flags": flags}
    _CHOICES[key] = out
    return out


@torch.inference_mode()
def predict_reference(net: QDNet, images: np.ndarray, *, batch: int = 1024, bf16: bool = False) -> np.ndarray:
    """:func:`predict` through the module's forward (NCHW; ``bf16``: under bf16 autocast), as
    before: the reference of the tests and of ``benchmarks/bench_qd.py``'s old path."""
    x = torch.from_numpy(np.ascontiguousarray(images, dtype=np.float32))
    if len(x) == 0:
        return np.zeros((0, net.arch.outputs), np.float32)
    net.eval()
    out = []
    for i in range(0, len(x), batch):
        if bf16:
            with torch.autocast("cpu", dtype=torch.bfloat16):
                y = net(x[i:i + batch])
        else:
            y = net(x[i:i + batch])
        out.append(torch.sigmoid(y.float()))
    return torch.cat(out).numpy()


# --------------------------------------------------------------------------------------------
# Weight files.


def metadata_path(path) -> Path:
    """The provenance JSON beside a weights file: ``NAME.pt`` -> ``NAME.pt.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def generate_config(config: dict) -> dict:
    """The ``generate_data`` arguments of a dataset manifest's config (for provenance)."""
    keys = ("object_set", "objects", "views", "samples", "seed", "chunk_size", "split", "gc_per_view",
            "max_cloud_points", "noise_std", "scenes", "scene_objects", "depth_noise", "label_friction")
    return {k: config[k] for k in keys if k in config}


def generate_command(g: dict, folder: str) -> str:
    """The ``python -m stack.generate_data`` command that makes the dataset of :func:`generate_config`."""
    flags = {"object_set": "--object-set", "objects": "--objects", "views": "--views", "samples": "--samples",
             "seed": "--seed", "chunk_size": "--chunk-size", "gc_per_view": "--gc-per-view",
             "max_cloud_points": "--max-cloud-points", "noise_std": "--noise-std",
             "depth_noise": "--depth-noise", "label_friction": "--label-friction"}
    parts = [f"{flags[k]} {g[k]}" for k in flags if k in g]
    if "split" in g:
        parts.append("--split " + ",".join(str(x) for x in g["split"]))
    if g.get("scenes"):
        objects = ",".join(str(x) for x in g["scene_objects"])
        parts.append(f"--scenes {g['scenes']} --scene-objects {objects}")
    return "python -m stack.generate_data " + " ".join(parts) + f" --out {folder}"


def provenance_card(name: str, meta: dict) -> str:
    """A readable provenance card (markdown) of weights from their metadata: how they were
    trained (command, seed, recipe), on what (dataset, manifest checksum, sizes) and the
    validation metrics reached. The JSON beside the weights holds the whole record."""
    t, d, m = meta.get("training", {}), meta.get("data", {}), meta.get("metrics", {}).get("val", {})
    lines = [f"# {name}: the {meta.get('kind', '?').upper()} network's weights", "",
             ("Written by `stack.detection.networks.save_weights` with the weights; the full record "
              "(architecture,"),
             f"input geometry, hand, orientation set, per-epoch history) is `{name}.json` beside them.", "",
             "## How to rebuild", "", "```bash", f"./venv-run {t.get('command', '?')}", "```", "",
             f"Seed {t.get('seed')}, {t.get('threads')} thread(s), torch {t.get('torch')}; "
             f"{t.get('optimizer')} lr {t.get('lr')} x {t.get('lr_decay')} per epoch, "
             f"momentum {t.get('momentum')}, batch {t.get('batch')}, {t.get('epochs')} epochs.", "",
             "## Data", ""]
    parts = d.get("parts") or [d]
    if len(parts) > 1:
        lines += [f"The union of {len(parts)} datasets: {d.get('train_samples')} training and "
                  f"{d.get('val_samples')} validation samples.", ""]
    for k, part in enumerate(parts):
        lines += [f"`{part.get('folder')}` (object set {part.get('object_set')}, objects per split "
                  f"{part.get('objects')}, manifest sha256 `{part.get('manifest_sha256')}`): "
                  f"{part.get('train_samples')} training and {part.get('val_samples')} validation samples."]
        if len(parts) > 1 and part.get("val_metrics"):
            metrics = sorted((key, v) for key, v in part["val_metrics"].items() if isinstance(v, float))
            lines += ["", "Its validation metrics: "
                      + ", ".join(f"{key} {v:.4f}" for key, v in metrics) + "."]
        if part.get("generate_config"):
            lines += ["", "Made with:", "", "```bash",
                      f"./venv-run {generate_command(part['generate_config'], part.get('folder', 'DATA'))}",
                      "```"]
        if k < len(parts) - 1:
            lines += [""]
    if t.get("finetuned_from"):
        f = t["finetuned_from"]
        lines += ["", f"Fine-tuned from `{f.get('path')}` "
                  f"(made by `{(f.get('training') or {}).get('command')}`), "
                  f"on {d.get('physics_train_samples')} physics trial outcomes "
                  f"({d.get('physics_val_samples')} held out) mixed with {t.get('mix')} samples of the "
                  "data above per outcome, from the physics runs (add `--workers N` to run their trials "
                  "in parallel; the labels are the same):", ""]
        for r in d.get("physics", []):
            lines += ["```bash", f"./venv-run {r.get('command') or r.get('results')}", "```"]
    lines += ["", "## Validation metrics reached" + (" (over the union)" if len(parts) > 1 else ""), ""]
    lines += [f"- {k}: {v:.4f}" if isinstance(v, float) else f"- {k}: {v}" for k, v in sorted(m.items())]
    return "\n".join(lines) + "\n"


def card_path(path) -> Path:
    """The provenance card beside a weights file: ``NAME.pt`` -> ``NAME.pt.md``."""
    path = Path(path)
    return path.with_name(path.name + ".md")


def save_weights(path, net: QDNet, meta: dict) -> None:
    """Writes ``path`` (.pt), the metadata as JSON beside it (:func:`metadata_path`) and a
    readable provenance card (:func:`card_path`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {**meta, "architecture": net.arch.to_dict()}
    atomic_write(path, lambda f: torch.save({"state_dict": net.state_dict(), "meta": meta}, f))
    metadata_path(path).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    card_path(path).write_text(provenance_card(path.name, meta))


def load_network(path, kind: str, *, hand=None, input_config=None,
                 orientation_sha256: str | None = None) -> tuple[QDNet, dict]:
    """Loads weights and checks them against what the caller will feed them.

    Args:
      path: the .pt file.
      kind: "rot" or "gc".
      hand: the HandGeometry in use (checked against the one the weights were trained with).
      input_config: the RotInput / GCInput in use (checked).
      orientation_sha256: checksum of the orientation set in use (ROT; checked).
    Returns:
      ``(net, meta)`` with the net in eval mode.
    Raises:
      WeightsError: a missing or unreadable file, another kind, or a mismatch (it names the
        field, both values and how to get matching weights).
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"no weights at {path}; train them with python -m stack.train {kind} "
                           f"--data DIR --out {path}")
    try:
        with torch.serialization.safe_globals([torch.torch_version.TorchVersion]):
            blob = torch.load(path, map_location="cpu", weights_only=True)
        meta, state = blob["meta"], blob["state_dict"]
    except Exception as e:  # noqa: BLE001 - torch raises many kinds for a bad file
        raise WeightsError(f"{path} is not a weights file written by stack.train ({e})") from None
    how = f"retrain with python -m stack.train {kind} (or pass weights made for this set-up)"
    if meta.get("kind") != kind:
        raise WeightsError(f"{path} holds {meta.get('kind')!r} weights, expected {kind!r}")
    if hand is not None:
        theirs = meta.get("hand", {})
        for k, v in hand.to_dict().items():
            if k in ("name", "body"):   # the body changes which grasps collide, not what a
                continue                # network sees (the crops are of the closing region)
            t = theirs.get(k)
            if t is None or not np.isclose(float(t), float(v), rtol=0, atol=1e-6):
                raise WeightsError(f"{path} was trained for a hand with {k} = {t}, this hand has "
                                   f"{k} = {v}; {how}")
    if input_config is not None:
        mine = input_config.to_dict()
        theirs = meta.get("input", {})
        if any(not np.isclose(float(theirs.get(k, np.nan)), float(v)) for k, v in mine.items()):
            raise WeightsError(f"{path} was trained on inputs {theirs}, the detector makes {mine}; {how}")
    if orientation_sha256 is not None and meta.get("orientation_set_sha256") != orientation_sha256:
        raise WeightsError(f"{path} was trained for another orientation set (sha256 "
                           f"{meta.get('orientation_set_sha256')}, this one {orientation_sha256}); {how}")
    try:
        arch = Architecture(**meta["architecture"])
        net = QDNet(arch)
        net.load_state_dict(state)
    except (KeyError, TypeError, RuntimeError, ValueError) as e:
        raise WeightsError(f"{path}: the weights do not fit their stated architecture ({e})") from None
    net.eval()
    return net, meta


__all__ = [
    "BF16_FLAGS",
    "FEATURE_CHUNK",
    "IN_CHANNELS",
    "KINDS",
    "Architecture",
    "QDNet",
    "WeightsError",
    "choose_precision",
    "cpu_flags",
    "load_network",
    "make_network",
    "metadata_path",
    "predict",
    "predict_reference",
    "save_weights",
]
