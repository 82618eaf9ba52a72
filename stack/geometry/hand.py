"""The parallel-jaw hand geometry that grasp detection, labelling and selection share.

A hand is a small YAML file of the fields of :class:`HandGeometry`. The default is the Robotiq
2F-85's, ``models/robotiq_2f85/hand_geometry.yaml`` (next to the gripper model that it
describes; ``tests/systems/test_gripper_model.py`` checks that the two agree); another gripper
is another file (``models/franka_hand/hand_geometry.yaml``), given to the commands as ``--hand
FILE`` (:func:`add_hand_arg`, :func:`hand_from_arg`). The simulated station is always the 2F-85.

Grasp frame G (see docs/DESIGN.md): origin at the centre of the closing region (midway between the
finger pads, halfway along the finger depth); +z_G is the approach direction (palm towards the
object); +y_G is the closing axis (finger travel); x_G = y_G x z_G.

In G, with the hand fully open:
  - the closing region is the box |x| <= hand_height/2, |y| <= aperture/2, |z| <= finger_depth/2;
  - each finger is the box |x| <= hand_height/2, aperture/2 <= |y| <= outer_diameter/2,
    |z| <= finger_depth/2;
  - the palm is the box |x| <= hand_height/2, |y| <= outer_diameter/2,
    -finger_depth/2 - palm_depth <= z <= -finger_depth/2.

Behind the palm, a hand file may list the rest of the hand as ``body`` parts (:class:`HandPart`):
boxes and cylinders along z_G, fixed in G (the 2F-85's chassis, camera bracket and wrist camera;
``tests/systems/test_gripper_model.py`` checks them against the simulated model's collision
geometry). They collide like the fingers and the palm in every check that asks for the whole hand
(:func:`stack.geometry.hand_collision.hand_collides`, ``lowest_height``, the labels, the push's
check); they never hold anything.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import yaml

from models import MODELS_DIR

DEFAULT_HAND_FILE = MODELS_DIR / "robotiq_2f85" / "hand_geometry.yaml"
#: A hand's name goes into folder names (``stack.evaluate``'s test views): letters, digits, ``_.-``.
_NAME = re.compile(r"[A-Za-z0-9_.-]+")


class HandFileError(ValueError):
    """A hand file (or dict) that is not a usable hand; the message names the file and the field."""


#: Shapes of a body part: an axis-aligned box in G, or a cylinder whose axis is parallel to z_G.
PART_SHAPES = ("box", "cylinder")


@dataclasses.dataclass(frozen=True)
class HandPart:
    """A solid of the hand behind the palm, fixed in G (metres).

    Attributes:
      name: what it is (``chassis``, ``camera``); names the part in messages and results.
      shape: ``box`` (edges along G's axes) or ``cylinder`` (axis parallel to z_G).
      center: its centre in G, (x, y, z).
      size: full extents along x_G, y_G, z_G; a cylinder's are (diameter, diameter, length).
    """

    name: str
    shape: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]

    @property
    def half_extents(self) -> np.ndarray:
        """Half sizes along x_G, y_G, z_G (a cylinder's first two are its radius)."""
        return 0.5 * np.asarray(self.size, float)

    @classmethod
    def from_dict(cls, d, where: str) -> HandPart:
        """Builds from ``{name, shape, center: [x, y, z], size: [sx, sy, sz]}``.

        Raises:
          HandFileError: a missing or unknown key, an unknown shape, a centre or size that is
            not three finite numbers, a size that is not > 0, or a cylinder whose first two
            sizes differ; the message starts with ``where`` (the part's place in the file).
        """
        keys = ("name", "shape", "center", "size")
        if not isinstance(d, dict):
            raise HandFileError(f"{where} must be a mapping with the keys {list(keys)}, got {d!r}")
        if sorted(d) != sorted(keys):
            raise HandFileError(f"{where} must have exactly the keys {list(keys)}, got {sorted(d)}")
        name, shape = d["name"], d["shape"]
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise HandFileError(f"{where}: name must be a plain name, got {name!r}")
        if shape not in PART_SHAPES:
            raise HandFileError(f"{where} ({name}): shape must be one of {list(PART_SHAPES)}, got {shape!r}")
        vec = {}
        for k in ("center", "size"):
            v = d[k]
            if (not isinstance(v, (list, tuple)) or len(v) != 3
                    or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                           for x in v)):
                raise HandFileError(f"{where} ({name}): {k} must be three finite numbers (metres), got {v!r}")
            vec[k] = tuple(float(x) for x in v)
        if not all(x > 0 for x in vec["size"]):
            raise HandFileError(f"{where} ({name}): every size must be > 0, got {list(vec['size'])}")
        if shape == "cylinder" and vec["size"][0] != vec["size"][1]:
            raise HandFileError(f"{where} ({name}): a cylinder's size is [diameter, diameter, length], "
                                f"got {list(vec['size'])}")
        return cls(name, shape, vec["center"], vec["size"])

    def to_dict(self) -> dict:
        """The hand file's form (lists, not tuples)."""
        return {"name": self.name, "shape": self.shape, "center": list(self.center),
                "size": list(self.size)}


@dataclasses.dataclass(frozen=True)
class HandGeometry:
    """Dimensions of a parallel-jaw hand, metres.

    Attributes:
      finger_width: thickness of one finger along the closing axis y_G.
      outer_diameter: distance between the outer faces of the fingers, fully open
        (= max aperture + 2 * finger_width).
      finger_depth: length of the fingers along the approach z_G.
      hand_height: extent of the fingers along x_G.
      palm_depth: thickness along z_G of the palm box behind the fingers (for collision).
      min_aperture: smallest distance between the pads (fully closed).
      z_tool0_to_G: distance along the flange z axis from ``tool0`` to the grasp frame origin.
      name: the hand this describes.
      body: the hand's other solids (:class:`HandPart`), which collide but never hold; empty:
        the hand is its fingers and palm (an older hand file, or a hand described no further).
    """

    finger_width: float
    outer_diameter: float
    finger_depth: float
    hand_height: float
    palm_depth: float
    min_aperture: float
    z_tool0_to_G: float
    name: str = "robotiq_2f85"
    body: tuple[HandPart, ...] = ()

    def __post_init__(self):
        # HandGeometry(**hand.to_dict()) gives the parts as dicts: make them HandParts.
        object.__setattr__(self, "body", tuple(
            p if isinstance(p, HandPart) else HandPart.from_dict(p, f"body[{i}]")
            for i, p in enumerate(self.body)))

    @property
    def max_aperture(self) -> float:
        """Largest distance between the pads, metres."""
        return self.outer_diameter - 2.0 * self.finger_width

    def X_tool0_G(self) -> np.ndarray:
        """4x4 pose of the grasp frame in the flange frame: a pure translation along z.

        The flange's x/y axes are aligned with G's (x_tool0 = x_G, y_tool0 = y_G), so a
        wrist rotation of pi about z maps a grasp onto its symmetric twin.
        """
        X = np.eye(4)
        X[2, 3] = self.z_tool0_to_G
        return X

    def to_dict(self) -> dict:
        """Plain dict, for storing with trained weights and results (``body`` as a list of the
        parts' dicts)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["body"] = [p.to_dict() for p in self.body]
        return d

    def without_body(self) -> HandGeometry:
        """The same hand without its body parts: fingers and palm only."""
        return dataclasses.replace(self, body=())

    @classmethod
    def from_dict(cls, d: dict) -> HandGeometry:
        """Builds from a dict of every field (``name`` included; ``body`` may be left out, as in
        the records of older datasets and weights: no parts) and validates it.

        Raises:
          HandFileError: an unknown or missing field, a value that is not a number (or, for
            ``name``, not a plain name), a bad body part (:meth:`HandPart.from_dict`), or
            dimensions that are not a hand (:meth:`validate`); the message names the field.
        """
        fields = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(fields))
        if unknown:
            raise HandFileError(f"unknown field(s) {unknown}; a hand has exactly the fields {fields}")
        missing = [k for k in fields if k not in d and k != "body"]
        if missing:
            raise HandFileError(f"missing field(s) {missing}; a hand has exactly the fields {fields}")
        values = {}
        for k in fields:
            v = d.get(k, [])
            if k == "body":
                if not isinstance(v, (list, tuple)):
                    raise HandFileError(f"field body must be a list of parts, got {v!r}")
                parts = tuple(HandPart.from_dict(p, f"body[{i}]") for i, p in enumerate(v))
                names = [p.name for p in parts]
                if len(set(names)) != len(names):
                    raise HandFileError(f"field body: part names must differ, got {names}")
                values[k] = parts
            elif k == "name":
                if not isinstance(v, str) or not _NAME.fullmatch(v):
                    raise HandFileError(f"field name must be a plain name (letters, digits, '_', '.', '-'), "
                                        f"got {v!r}")
                values[k] = v
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                raise HandFileError(f"field {k} must be a number (metres), got {v!r}")
            else:
                values[k] = float(v)
        hand = cls(**values)
        hand.validate()
        return hand

    @classmethod
    def load(cls, path: str | Path = DEFAULT_HAND_FILE) -> HandGeometry:
        """Reads a hand geometry yaml file (default: the 2F-85's).

        Raises:
          HandFileError: no such file, not YAML, not a mapping, or a bad field
            (:meth:`from_dict`); the message starts with the file's path.
        """
        path = Path(path)
        if not path.is_file():
            raise HandFileError(f"hand file {path}: no such file")
        try:
            d = yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise HandFileError(f"hand file {path}: cannot be read as YAML ({e})") from None
        if not isinstance(d, dict):
            raise HandFileError(f"hand file {path}: holds no mapping of field: value")
        try:
            return cls.from_dict(d)
        except HandFileError as e:
            raise HandFileError(f"hand file {path}: {e}") from None

    def validate(self) -> None:
        """Raises HandFileError (a ValueError) naming the field when the dimensions are not a
        physical hand: every length finite, the boxes' sizes > 0, ``0 <= min_aperture <
        max_aperture``, and the palm box in front of the flange (``z_tool0_to_G >=
        finger_depth / 2 + palm_depth``)."""
        for f in dataclasses.fields(self):
            if f.name not in ("name", "body") and not math.isfinite(getattr(self, f.name)):
                raise HandFileError(f"field {f.name} must be finite, got {getattr(self, f.name)}")
        for name in ("finger_width", "outer_diameter", "finger_depth", "hand_height", "palm_depth"):
            if not getattr(self, name) > 0:
                raise HandFileError(f"field {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.min_aperture < self.max_aperture:
            raise HandFileError(
                f"field min_aperture must satisfy 0 <= min_aperture < max_aperture (= outer_diameter - "
                f"2 finger_width = {self.max_aperture:g}), got {self.min_aperture}")
        a, hh, fd = 0.5 * self.max_aperture, 0.5 * self.hand_height, 0.5 * self.finger_depth
        for p in self.body:
            lo = np.asarray(p.center) - p.half_extents
            hi = np.asarray(p.center) + p.half_extents
            if (lo < [hh, a, fd]).all() and (hi > [-hh, -a, -fd]).all():
                raise HandFileError(f"body part {p.name} reaches into the closing region (|x| <= {hh:g}, "
                                    f"|y| <= {a:g}, |z| <= {fd:g} in G): every grasp would collide "
                                    "with what it holds")
        if not self.z_tool0_to_G >= 0.5 * self.finger_depth + self.palm_depth:
            raise HandFileError(
                f"field z_tool0_to_G must be >= finger_depth / 2 + palm_depth (= "
                f"{0.5 * self.finger_depth + self.palm_depth:g}: the palm box would reach behind the "
                f"flange), got {self.z_tool0_to_G}")

    def differences(self, other: HandGeometry, atol: float = 1e-6, *, body: bool = True) -> list[str]:
        """The dimensions (not the name) in which ``other`` differs from this hand by more than
        ``atol``, as ``"field: mine vs theirs"`` lines (empty: the same hand); ``body=False``
        compares the fingers and the palm only."""
        out = [f"{f.name} = {getattr(self, f.name)} vs {getattr(other, f.name)}"
               for f in dataclasses.fields(self) if f.name not in ("name", "body")
               and not abs(getattr(self, f.name) - getattr(other, f.name)) <= atol]
        if body and not _same_body(self.body, other.body, atol):
            out.append(f"body = {[p.name for p in self.body]} vs {[p.name for p in other.body]} "
                       "(parts, or their shapes, centres or sizes, differ)")
        return out


def _same_body(a: tuple[HandPart, ...], b: tuple[HandPart, ...], atol: float) -> bool:
    """Whether two bodies have the same parts in the same order, to ``atol``."""
    return len(a) == len(b) and all(
        p.name == q.name and p.shape == q.shape
        and np.allclose(p.center, q.center, rtol=0, atol=atol)
        and np.allclose(p.size, q.size, rtol=0, atol=atol) for p, q in zip(a, b))


def default_hand() -> HandGeometry:
    """The Robotiq 2F-85's hand geometry."""
    return HandGeometry.load(DEFAULT_HAND_FILE)


def hand_from_arg(value: str | Path | HandGeometry | None) -> HandGeometry:
    """The hand of a ``--hand`` value: None -> :func:`default_hand` (the 2F-85), a HandGeometry
    (what :func:`add_hand_arg` parses) -> itself, a path -> :meth:`HandGeometry.load`.

    Raises:
      HandFileError: the file is missing or bad; the message names the file and the field.
    """
    if value is None:
        return default_hand()
    if isinstance(value, HandGeometry):
        return value
    return HandGeometry.load(value)


def _hand_file(text: str) -> HandGeometry:
    """argparse ``type`` of ``--hand``: a bad file is a usage error (exit 2) with its reason."""
    try:
        return HandGeometry.load(text)
    except HandFileError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_hand_arg(parser: argparse.ArgumentParser, *, help: str | None = None) -> None:
    """Adds ``--hand FILE`` to a command's parser.

    The parsed ``args.hand`` is the :class:`HandGeometry` read from FILE, or None when the flag
    is absent (pass it to :func:`hand_from_arg` for "the 2F-85 unless given"). A missing or bad
    file stops the parse with exit status 2 and a message naming the file and the field.
    """
    parser.add_argument("--hand", metavar="FILE", type=_hand_file, default=None,
                        help=help or "hand geometry file (default: the Robotiq 2F-85's, "
                                     "models/robotiq_2f85/hand_geometry.yaml; another gripper: "
                                     "models/franka_hand/hand_geometry.yaml)")
