"""Detectors by name: what the scenario, ``--detector`` and ``--methods`` choose from."""
from __future__ import annotations

import dataclasses

from stack.detection.interface import DETECTORS, PEERS, DetectorError, GraspDetector
from stack.detection.networks import WeightsError
from stack.detection.oracle import OracleDetector
from stack.detection.qd import QDParams, make_qd_detector

#: ``DetectorConfig.precision`` -> ``QDParams.bf16``.
PRECISIONS = {"auto": None, "fp32": False, "bf16": True}


def make_detector(config, hand, *, seed: int = 0) -> GraspDetector:
    """The detector named by ``config.name`` (a ``systems.scenario.DetectorConfig``).

    ``oracle``: ground-truth grasps from the true meshes and poses; ``qd``, ``qd-rot``,
    ``qd-gc``: :class:`stack.detection.qd.QDDetector` and its ablations; ``gpd``: the GPD-style
    geometric candidates scored by GC; ``contact-graspnet``, ``gpg``, ``gpg-gc``: the peers
    (:func:`stack.detection.qd.make_peer_detector`, optional packages). The learned ones load the weights in
    ``config.weights`` (empty: the shipped ``models/qd``) and run in ``config.precision``
    (:data:`PRECISIONS`).
    """
    if config.name == "oracle":
        return OracleDetector(hand, max_grasps_per_object=config.max_grasps_per_object,
                              approach_cone_deg=config.approach_cone_deg,
                              friction_coefficient=config.friction_coefficient, seed=seed)
    if config.name in ("qd", "qd-rot", "qd-gc", "gpd") + PEERS:
        precision = getattr(config, "precision", "auto")
        if precision not in PRECISIONS:
            raise DetectorError(f"detector precision must be one of {', '.join(PRECISIONS)}, "
                                f"got {precision!r}")
        # the detector block carries some of QDParams' fields under their own names (standoff,
        # center, network_min_height, contact_*); a field it lacks keeps QDParams' default
        shared = {f.name: getattr(config, f.name) for f in dataclasses.fields(QDParams)
                  if f.name != "bf16" and hasattr(config, f.name)}
        params = QDParams(bf16=PRECISIONS[precision], **shared)
        try:
            return make_qd_detector(config.name, hand=hand,
                                    weights_dir=getattr(config, "weights", "") or None,
                                    seed=seed, params=params)
        except WeightsError as e:
            raise DetectorError(str(e)) from None
    raise DetectorError(f"unknown detector {config.name!r}; available: {', '.join(DETECTORS)}")
