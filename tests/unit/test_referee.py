"""The referee's judgement of a pick from the true poses: held at the drop point however low the
object hangs, and a success judged where the object comes to rest (stack.pick.judge)."""
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from stack.pick import judge
from stack.pick.cycle import Event
from systems.referee import Referee, RefereeMemory
from systems.scene import TableTop

BASE, BOX, OTHER = 0, 1, 2  # body indices of the poses list
X_BASE_G = np.eye(4)
X_BASE_G[2, 3] = 0.15
TABLE = TableTop(center_xy=(0.5, 0.0), size_xy=(0.6, 0.8), z=0.0)
DROP = np.array([0.05, -0.55, 0.30])  # off the table
DOWN = np.diag([1.0, -1.0, -1.0])  # the hand pointing down: approach z_G = -z_W


class _Body:
    def __init__(self, i):
        self._i = i

    def index(self):
        return self._i


def _referee() -> Referee:
    plant = SimpleNamespace(GetBodyByName=lambda name, instance: _Body(BASE))
    station = SimpleNamespace(plant=plant, gripper=None, X_base_G=X_BASE_G,
                              object_bodies=[_Body(BOX), _Body(OTHER)],
                              objects=[SimpleNamespace(name="box", category="box"),
                                       SimpleNamespace(name="other", category="can")])
    return Referee(station, table=TABLE, lift_height=0.2, held_distance=0.03)


def _poses(hand, box, other=(0.6, 0.2, 0.03)):
    """Body poses: the hand's base (pointing down, G 0.15 below it) and the objects' centres."""
    return [RigidTransform(RotationMatrix(DOWN), np.asarray(hand, float)),
            RigidTransform(np.asarray(box, float)), RigidTransform(np.asarray(other, float))]


def _pick(referee, *, drop_box, after_release):
    """Runs one attempt at a tall box (its centre 12 cm above the table) through the referee's
    events, the box held
    2 cm below G from the close to the drop, then at ``drop_box`` at the drop and
    ``after_release`` after the open. Returns the memory."""
    m = RefereeMemory()
    on_table = (0.5, 0.0, 0.12)

    def hand_at(p):  # G 2 cm above the box's centre
        return np.asarray(p) + [0.0, 0.0, 0.17]

    grasp = np.eye(4)
    grasp[:3, 3] = on_table
    steps = [
        (Event("attempt_started", 0.0, 0, {"X_WG": grasp, "label": "box"}),
         _poses(hand_at(on_table), on_table)),
        (Event("pregrasp_reached", 1.0, 0), _poses(hand_at(on_table) + [0, 0, 0.1], on_table)),
        (Event("closed", 2.0, 0), _poses(hand_at(on_table), on_table)),
        (Event("lift_done", 3.0, 0), _poses(hand_at(on_table) + [0, 0, 0.2], np.add(on_table, [0, 0, 0.2]))),
        (Event("carry_done", 4.0, 0), _poses(DROP, drop_box)),
        (Event("released", 5.0, 0), _poses(DROP, after_release)),
        (Event("attempt_ended", 5.0, 0, {"sensed": "", "success": True}), _poses(DROP, after_release)),
    ]
    for e, poses in steps:
        referee._judge(m, e, poses)
    return m


def test_an_object_held_low_at_the_drop_point_is_held():
    """The drop point is off the table: an object near the hand there was carried, even when it
    hangs lower than it rose on the table (1 cm above where it lay: the drop point's tool0 is
    only 30 cm up, and a rim grasp leaves the object's centre far below G)."""
    referee = _referee()
    low = DROP - [0.0, 0.0, 0.17]
    m = _pick(referee, drop_box=low, after_release=(0.05, -0.55, -0.5))
    assert m.judged[0]["held_at_drop"] == ["box"] and m.judged[0]["success"]


def test_an_object_lost_in_the_carry_is_a_slip():
    referee = _referee()
    m = _pick(referee, drop_box=(0.3, -0.3, -0.5), after_release=(0.3, -0.3, -0.5))
    assert not m.judged[0]["success"] and m.judged[0]["failure_reason"] == "slipped"


def test_a_success_is_confirmed_where_the_object_comes_to_rest():
    referee = _referee()
    floor = (0.05, -0.55, -0.5)
    m = _pick(referee, drop_box=DROP - [0.0, 0.0, 0.17], after_release=floor)
    assert m.pending is not None
    referee._judge(m, Event("attempt_started", 9.0, 1, {"X_WG": np.eye(4), "label": "other"}),
                   _poses((0.5, 0.0, 0.6), floor))
    assert m.pending is None and m.judged[0]["success"] and m.judged[0]["removed"] == ["box"]


@pytest.mark.parametrize("where", ["back_on_the_table", "still_in_the_hand"])
def test_an_object_that_stays_in_the_open_hand_is_stuck_in_hand(where):
    referee = _referee()
    in_hand = DROP - [0.0, 0.0, 0.17]
    m = _pick(referee, drop_box=in_hand, after_release=in_hand)
    assert m.judged[0]["success"]  # judged at the release: it left the table
    view = np.array([0.5, 0.0, 0.6])
    box = (0.45, 0.05, 0.03) if where == "back_on_the_table" else view - [0.0, 0.0, 0.17]
    referee._judge(m, Event("attempt_started", 9.0, 1, {"X_WG": np.eye(4), "label": "other"}),
                   _poses(view, box))
    a = m.judged[0]
    assert not a["success"] and a["failure_reason"] == "stuck_in_hand"
    assert a["stuck_in_hand"] == ["box"] and a["removed"] == []


def test_an_object_in_the_open_hand_at_the_round_end_is_not_cleared():
    referee = _referee()
    in_hand = DROP - [0.0, 0.0, 0.17]
    m = _pick(referee, drop_box=in_hand, after_release=in_hand)
    referee._judge(m, Event("round_ended", 6.0, -1, {"reason": "cleared"}), _poses(DROP, in_hand))
    assert m.judged[0]["failure_reason"] == "stuck_in_hand" and m.in_hand_at_end == ["box"]


def test_came_to_rest_splits_the_delivered_objects():
    at_close = {"a": (np.array([0.0, 0.0, 0.02]), 0.03), "b": (np.array([0.0, 0.0, 0.02]), 0.03),
                "c": (np.array([0.0, 0.0, 0.02]), 0.03)}
    p_GO = {"a": np.array([0.0, 0.0, 0.03]), "b": np.array([0.0, 0.0, 0.5]), "c": np.array([0.0, 0.0, 0.5])}
    removed, stuck = judge.came_to_rest(at_close, p_GO, {}, ["c"], held_distance=0.03)
    assert removed == ["b"] and stuck == ["a", "c"]
