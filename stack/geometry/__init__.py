"""Shared geometry: the hand, grasp batches, clouds, hand collision and the push to contact."""
