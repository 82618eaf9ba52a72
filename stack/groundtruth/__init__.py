"""Grasp ground truth: antipodal checks, labels of hypotheses, rendered views."""
