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
    """

    finger_width: float
    outer_diameter: float
    finger_depth: float
    hand_height: float
    palm_depth: float
    min_aperture: float
    z_tool0_to_G: float
    name: str = "robotiq_2f85"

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
        """Plain dict, for storing with trained weights and results."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> HandGeometry:
        """Builds from a dict of every field (``name`` included) and validates it.

        Raises:
          HandFileError: an unknown or missing field, a value that is not a number (or, for
            ``name``, not a plain name), or dimensions that are not a hand (:meth:`validate`);
            the message names the field.
        """
        fields = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(fields))
        if unknown:
            raise HandFileError(f"unknown field(s) {unknown}; a hand has exactly the fields {fields}")
        missing = [k for k in fields if k not in d]
        if missing:
            raise HandFileError(f"missing field(s) {missing}; a hand has exactly the fields {fields}")
        values = {}
        for k in fields:
            v = d[k]
            if k == "name":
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
            if f.name != "name" and not math.isfinite(getattr(self, f.name)):
                raise HandFileError(f"field {f.name} must be finite, got {getattr(self, f.name)}")
        for name in ("finger_width", "outer_diameter", "finger_depth", "hand_height", "palm_depth"):
            if not getattr(self, name) > 0:
                raise HandFileError(f"field {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.min_aperture < self.max_aperture:
            raise HandFileError(
                f"field min_aperture must satisfy 0 <= min_aperture < max_aperture (= outer_diameter - "
                f"2 finger_width = {self.max_aperture:g}), got {self.min_aperture}")
        if not self.z_tool0_to_G >= 0.5 * self.finger_depth + self.palm_depth:
            raise HandFileError(
                f"field z_tool0_to_G must be >= finger_depth / 2 + palm_depth (= "
                f"{0.5 * self.finger_depth + self.palm_depth:g}: the palm box would reach behind the "
                f"flange), got {self.z_tool0_to_G}")

    def differences(self, other: HandGeometry, atol: float = 1e-6) -> list[str]:
        """The dimensions (not the name) in which ``other`` differs from this hand by more than
        ``atol``, as ``"field: mine vs theirs"`` lines (empty: the same hand)."""
        return [f"{f.name} = {getattr(self, f.name)} vs {getattr(other, f.name)}"
                for f in dataclasses.fields(self) if f.name != "name"
                and not abs(getattr(self, f.name) - getattr(other, f.name)) <= atol]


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
