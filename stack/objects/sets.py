"""Named, seeded sets of objects for experiments, and sets made from a folder of user meshes."""
from __future__ import annotations

import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np

from stack.objects.model import ObjectModel, sanitize_name
from stack.objects.procedural import BBBCM_CATEGORIES, CATEGORIES, WIDE_CATEGORIES, make_object
from stack.objects.user_mesh import load_mesh_dir

_log = logging.getLogger(__name__)

#: Named sets and the categories they draw from.
_NAMED_SETS: dict[str, tuple[str, ...]] = {
    "household": CATEGORIES,
    "bbbcm": BBBCM_CATEGORIES,
    "wide": WIDE_CATEGORIES,
}


def object_set_names() -> list[str]:
    """The named object sets ``make_object_set`` knows (anything else is a directory)."""
    return list(_NAMED_SETS)


# Instance streams of make_object_set: the data generator's and the robot experiments'. The
# same seed in the two draws different instances, so a clutter round never meets an object the
# networks were trained on (for a named set).
DATA_STREAM = 1
LOOP_STREAM = 5


def make_object_set(name_or_dir, count: int, seed: int, *, stream: int = DATA_STREAM) -> list[ObjectModel]:
    """``count`` objects named ``obj00_<category>``, ``obj01_<category>``, ... (unique names).

    Args:
      name_or_dir: a named set or a folder of meshes.
      count: how many objects.
      seed: fixes the categories, their order and every dimension (0 is a seed).
      stream: which instance stream of a named set (``DATA_STREAM`` for training data,
        ``LOOP_STREAM`` for the robot experiments): object i comes from ``default_rng([seed,
        stream, i])``. A folder of meshes ignores it.

    Named sets (``object_set_names()``): the categories are shuffled by ``seed`` and dealt
    round-robin, so a set of at most ``len(categories)`` objects has no category twice; object
    i is drawn from its own generator ``default_rng([seed, stream, i])``, so it does not depend on
    ``count``. Otherwise ``name_or_dir`` is a folder of meshes (``load_mesh_dir``; rejected files
    are logged as warnings); ``count`` of its objects are chosen at random by ``seed``, without
    repetition while there are enough, then round-robin over a fresh shuffle.

    Raises:
      ValueError: ``count`` is negative, or ``name_or_dir`` is neither a named set nor a
        directory (the message lists the named sets), or the folder has no usable mesh.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    key = str(name_or_dir)
    if key in _NAMED_SETS:
        categories = _NAMED_SETS[key]
        order = np.random.default_rng([seed, 0]).permutation(len(categories))
        objects = []
        for i in range(count):
            category = categories[order[i % len(categories)]]
            objects.append(make_object(category, np.random.default_rng([seed, stream, i]),
                                       name=f"obj{i:02d}_{category}"))
        return objects
    directory = Path(name_or_dir)
    if not directory.is_dir():
        raise ValueError(
            f"unknown object set {key!r}: not one of the named sets ({', '.join(object_set_names())}) "
            "and not a directory of meshes"
        )
    accepted, rejected = load_mesh_dir(directory)
    for path, reason in rejected:
        _log.warning("object set %s: skipped %s: %s", directory, path, reason)
    rng = np.random.default_rng([seed, 2])
    picks: list[int] = []
    while len(picks) < count:
        picks.extend(rng.permutation(len(accepted)).tolist())
    return [
        dataclasses.replace(accepted[j], name=sanitize_name(f"obj{i:02d}_{accepted[j].category}"))
        for i, j in enumerate(picks[:count])
    ]


def check_object_set(name_or_dir: str) -> None:
    """Raises a clear error before any simulation when the object set cannot be used."""
    if name_or_dir in object_set_names():
        return
    path = Path(name_or_dir)
    if not path.exists():
        raise FileNotFoundError(f"object set {name_or_dir!r} is neither a named set "
                                f"({', '.join(object_set_names())}) nor an existing directory")
    accepted, rejected = load_mesh_dir(path)
    for p, reason in rejected:
        print(f"warning: skipping mesh {p}: {reason}", file=sys.stderr)
