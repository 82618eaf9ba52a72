"""Fixtures the three levels of tests share.

``tests/unit`` checks pure functions and classes (no simulator), ``tests/systems`` single Drake
systems, the station and the models, ``tests/scenarios`` whole commands (short runs; the
longest are marked ``slow``).
"""
from pathlib import Path

import numpy as np
import pytest

from stack.geometry.hand import HandGeometry, default_hand

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository's root folder."""
    return REPO


@pytest.fixture(scope="session")
def hand() -> HandGeometry:
    """The shipped 2F-85 hand geometry (models/robotiq_2f85/hand_geometry.yaml)."""
    return default_hand()


@pytest.fixture
def scenario():
    """A fresh default scenario (scenarios/clutter.yaml, ``default``); change it freely."""
    from systems.scenario import load_scenario  # pydrake: only the tests that ask pay for it

    return load_scenario()


@pytest.fixture(scope="session")
def default_station():
    """The default station without objects, for its fixed frames and table (read it; do not add
    its diagram to a builder, a diagram has one owner)."""
    from systems.scenario import load_scenario  # pydrake: only the tests that ask pay for it
    from systems.station import MakeStation

    return MakeStation(load_scenario())


@pytest.fixture(scope="session")
def arm_checker():
    """Collision checks of the UR5 against the default scene."""
    from systems.arm_collision import ArmCollisionChecker  # pydrake, as above
    from systems.scenario import load_scenario

    return ArmCollisionChecker(load_scenario())


@pytest.fixture(scope="session")
def q_view(default_station) -> np.ndarray:
    """The arm's configuration at the default viewpoint (camera 0.55 m above the table centre)."""
    from stack.motion import moves
    from systems.scenario import load_scenario  # pydrake, as above

    s = load_scenario()
    return moves.viewpoint_configuration(s.planner.view_position, default_station.X_tool0_C, s.arm.q_home)
