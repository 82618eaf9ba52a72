"""Evaluation: metrics, the antipodal benchmark, loop and physics results."""
