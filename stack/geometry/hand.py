"""The parallel-jaw hand geometry that grasp detection, labelling and selection share.

One definition, read from ``models/robotiq_2f85/hand_geometry.yaml`` (next to the gripper
model that it describes; ``tests/systems/test_gripper_model.py`` checks that the two agree).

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

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from models import MODELS_DIR

DEFAULT_HAND_FILE = MODELS_DIR / "robotiq_2f85" / "hand_geometry.yaml"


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
        """Builds from a dict; an unknown or missing key is a ValueError naming it."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"hand geometry: unknown key(s) {unknown}; expected some of {sorted(names)}")
        required = {f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING}
        missing = sorted(required - set(d))
        if missing:
            raise ValueError(f"hand geometry: missing key(s) {missing}")
        hand = cls(**{k: (float(v) if k != "name" else str(v)) for k, v in d.items()})
        hand.validate()
        return hand

    @classmethod
    def load(cls, path: str | Path = DEFAULT_HAND_FILE) -> HandGeometry:
        """Reads a hand geometry yaml file (default: the 2F-85's)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"hand geometry file not found: {path}")
        with open(path) as f:
            d = yaml.safe_load(f)
        if not isinstance(d, dict):
            raise ValueError(f"hand geometry file {path} does not hold a mapping")
        return cls.from_dict(d)

    def validate(self) -> None:
        """Raises ValueError when the dimensions are not a physical hand."""
        for name in ("finger_width", "outer_diameter", "finger_depth", "hand_height", "palm_depth"):
            if not getattr(self, name) > 0:
                raise ValueError(f"hand geometry: {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.min_aperture < self.max_aperture:
            raise ValueError(
                f"hand geometry: need 0 <= min_aperture < max_aperture, got "
                f"{self.min_aperture} and {self.max_aperture}")


def default_hand() -> HandGeometry:
    """The Robotiq 2F-85's hand geometry."""
    return HandGeometry.load(DEFAULT_HAND_FILE)
