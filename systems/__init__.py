"""Drake LeafSystems that wrap the functions of :mod:`stack`, and the station builder."""
