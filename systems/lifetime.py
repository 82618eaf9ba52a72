"""Freeing a finished diagram: pydrake keeps every Python system alive, and with it the diagram.

In the pydrake of this project (drake 1.51.1, the pip wheel) an instance of a Python
``LeafSystem`` subclass is never freed, even alone and with no port (Drake's issues #22515 and
#24162: the C++ side keeps a reference to the Python object that Python's collector cannot
see). Each of our systems also keeps, in its ``__dict__``, the references pydrake adds between a
system and its builder (``_pydrake_internal_ref_cycle_peers``), so the builder, the diagram, the
plant and scene graph with every object's contact geometry, and whatever the system holds (a
detector, a round's memory, clouds) stayed alive after each round: 14 MiB more resident memory
for each station built and dropped, 18 MiB for each round's diagram built, simulated for 0.3 s
and dropped, 0.5 MiB once released (measured in one process, 6 times each).

:func:`release_diagram` empties the ``__dict__`` of every Python system in a diagram once the
caller is done with it; the diagram, the plant and what the systems held can then be freed.
What stays is each system's empty Python shell and its port callbacks, a few kilobytes.

Most of what a round left behind was not the diagram, though, but memory that glibc's
allocator keeps after it is freed (a round's clouds, images and contact data come and go in
many sizes): resident memory grew by about 25 MiB a round with or without the release, and by
3.6 MiB a round when the allocator was asked to give the free memory back after each round
(six 6-object rounds, measured with ``malloc_trim``). :func:`return_memory` does that: a
collection, then glibc's ``malloc_trim(0)`` where the C library has it (elsewhere only the
collection). ``systems.pick_loop.run_round`` calls both after every round.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc

from pydrake.systems.framework import Diagram


def release_diagram(diagram) -> int:
    """Drops what the Python systems of ``diagram`` (and of its sub-diagrams) hold, so that the
    diagram and everything it owns can be freed when the caller lets go of it. The diagram, its
    systems and their contexts must not be used afterwards. Returns how many systems were
    emptied."""
    emptied = 0
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            emptied += release_diagram(system)
        attributes = getattr(system, "__dict__", None)
        if attributes:
            attributes.clear()
            emptied += 1
    attributes = getattr(diagram, "__dict__", None)
    if attributes:
        attributes.clear()
    return emptied


@functools.cache
def _malloc_trim():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):   # not glibc: no trim
        return None


def return_memory() -> bool:
    """Collects garbage and asks the C allocator to return its free memory to the system;
    returns whether the allocator could be asked (glibc)."""
    gc.collect()
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


__all__ = ["release_diagram", "return_memory"]
