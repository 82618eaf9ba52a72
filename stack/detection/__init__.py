"""Grasp detection: hypotheses, network inputs, the networks, QD, the GPD baseline and the oracle,
behind one interface."""
