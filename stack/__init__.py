"""QD grasp detection and clutter clearing: the computing half (pure numpy/torch, no simulator)."""
__version__ = "0.1.0"
