"""How a pick and a round are judged from the true body poses (the simulation's referee).

A real robot cannot know these; in simulation they decide the results (``systems.referee``):

* An object is **on the table** when its origin lies over the table top's footprint and not
  below it (:func:`object_on_table`).
* An object is **held** when it stayed with the hand since the fingers closed: its centre is no
  farther from the grasp frame G than it was then, plus ``held_distance`` (it may swing in the
  fingers), and it rose by at least ``min_rise`` above where it lay (:func:`held_objects`).
  After the lift ``min_rise`` is half the lift height. At the drop point, which lies off the
  table, an object is held when it is near the hand and not over the table, however high it
  hangs (an object held by its rim hangs lower than its centre rose on the table).
* An attempt **succeeds** when an object held at the drop point has left the table once the
  gripper opened, and is judged **where the object comes to rest**: at the start of the next
  attempt (the arm has gone back to the viewpoint and looked) or at the round's end, an object
  delivered must be neither on the table nor still in the open hand (:func:`came_to_rest`).
  Failure reasons (:func:`failure_reason`): ``missed`` (nothing held after the
  lift), ``collision_on_approach`` (nothing held and the target was pushed more than
  ``pushed_distance`` before the fingers closed), ``knocked_off`` (nothing held and the target
  left the table), ``slipped`` (held after the lift, lost before the drop), ``stuck_in_hand``
  (delivered, but it stayed in the opened hand: still there, or back on the table after the
  next move), ``motion_error`` (a move the arm could not make).
* The target of a grasp is the object the detector labelled it with (the oracle), else the
  object whose centre is nearest the grasp (:func:`target_of`).

Positions in metres, in W unless a name says otherwise (``p_GO``: object O's centre in G).
"""
from __future__ import annotations

import numpy as np

#: Objects nearer than this to G when the fingers close are followed (m).
FOLLOW_RADIUS = 0.3
#: The target moved farther than this before the close: a collision on the approach (m).
PUSHED_DISTANCE = 0.02

#: The fields of an attempt record, in the order results list them (planner and referee merged).
ATTEMPT_FIELDS = (
    "round", "attempt", "object", "category", "X_WG", "width", "score", "group", "in_view",
    "looked_closer", "searched", "after_empty_closer", "closer_look_error", "t_start", "detect_s",
    "select_s", "plan_s", "candidates", "q_grasp", "trajectory_s", "on_table_before",
    "empty_observations_before", "width_after_close", "target_moved_m", "held_after_lift",
    "held_at_drop", "removed", "motion_error", "success", "failure_reason", "t_end",
    "on_table_after", "knocked_off",
)


def object_on_table(X_WO: np.ndarray, table_center_xy, table_size_xy, margin: float = 0.0) -> bool:
    """Is the object's origin above the table top's footprint (and not fallen below it)?"""
    p = np.asarray(X_WO)[:3, 3]
    half = 0.5 * np.asarray(table_size_xy) + margin
    return bool(np.all(np.abs(p[:2] - np.asarray(table_center_xy)) <= half) and p[2] > -0.05)


def centres_in_grasp_frame(X_WG: np.ndarray, p_WO: dict) -> dict:
    """Every object's centre in G: name -> (3,)."""
    X_GW = np.linalg.inv(X_WG)
    return {name: X_GW[:3, :3] @ p + X_GW[:3, 3] for name, p in p_WO.items()}


def followed_at_close(p_GO: dict, p_WO: dict) -> dict:
    """The objects to follow from the close on: name -> (p_GO, height in W) of those within
    :data:`FOLLOW_RADIUS` of G."""
    return {n: (p, p_WO[n][2]) for n, p in p_GO.items() if np.linalg.norm(p) < FOLLOW_RADIUS}


def held_objects(p_GO_now: dict, p_WO_now: dict, at_close: dict, *, held_distance: float,
                 min_rise: float | None) -> list[str]:
    """Names of the objects held now (module docstring), in the order of ``p_GO_now``;
    ``min_rise`` None: near the hand, however high (at the drop point, off the table)."""
    held = []
    for name in p_GO_now:
        if name not in at_close:
            continue
        p_GO, z0 = at_close[name]
        near = np.linalg.norm(p_GO_now[name]) < np.linalg.norm(p_GO) + held_distance
        rose = min_rise is None or p_WO_now[name][2] - z0 > min_rise
        if near and rose:
            held.append(name)
    return held


def came_to_rest(delivered: dict, p_GO_now: dict, p_WO_now: dict, on_table: list[str], *,
                 held_distance: float) -> tuple[list[str], list[str]]:
    """Where the objects of a delivery came to rest: ``(removed, stuck)``.

    ``delivered``: name -> (p_GO, z) at the close, of the objects that left the table at the
    drop. ``stuck``: those on the table again, or still in the open hand (no farther from G than
    at the close, plus ``held_distance``); ``removed``: the others."""
    in_hand = held_objects({n: p_GO_now[n] for n in delivered}, p_WO_now, delivered,
                           held_distance=held_distance, min_rise=None)
    stuck = [n for n in delivered if n in on_table or n in in_hand]
    return [n for n in delivered if n not in stuck], stuck


def target_of(X_WG: np.ndarray, label: str | None, p_WO: dict) -> str:
    """The name of the object a grasp is meant for: ``label`` when the detector gave one that
    names an object, else the object whose centre is nearest the grasp."""
    if label is not None and label in p_WO:
        return label
    names = list(p_WO)
    d = [np.linalg.norm(p_WO[n] - np.asarray(X_WG)[:3, 3]) for n in names]
    return names[int(np.argmin(d))]


def failure_reason(sensed: str, *, target: str, target_moved_m: float | None, knocked: list[str]) -> str:
    """Today's failure reason of an attempt that failed, from what the planner sensed
    (``sensed``: "missed" — nothing held after the lift —, "slipped" or "motion_error")."""
    if sensed != "missed":
        return sensed
    reason = "collision_on_approach" if (target_moved_m or 0.0) > PUSHED_DISTANCE else "missed"
    return "knocked_off" if target in knocked else reason


def merge_attempt(planned: dict, judged: dict | None) -> dict:
    """One attempt record: what the planner did and sensed, with the referee's judgement
    (which decides ``success`` and ``failure_reason``), in :data:`ATTEMPT_FIELDS` order."""
    both = {**planned, **(judged or {})}
    out = {k: both[k] for k in ATTEMPT_FIELDS if k in both}
    out.update({k: v for k, v in both.items() if k not in out})
    return out
