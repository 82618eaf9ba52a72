"""Grasp selection: the paper's hierarchy and the ranking of reachable grasps."""
