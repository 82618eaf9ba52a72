"""Values that never change once made, shared rather than copied when Drake copies state.

pydrake's ``Value[object]`` deep-copies its Python value whenever Drake copies a Context's state
(twice per update). Clouds, detections, selections and trajectories would be copied that often;
being immutable, they can be shared instead: :class:`SharedValue` makes ``copy.deepcopy`` return
the value itself.
"""
from __future__ import annotations


class SharedValue:
    """Base of an immutable value: ``copy.deepcopy(v) is v``."""

    __slots__ = ()

    def __deepcopy__(self, memo):
        return self
