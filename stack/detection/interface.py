"""The one detector interface: a single-view cloud in, scored grasps out.

Every detector (QD, QD:ROT, QD:GC, the GPD baseline, the ground-truth oracle and the peers,
Contact-GraspNet and GPG) implements
:class:`GraspDetector`, so the evaluation harness, the Drake diagram and the command line can
swap them (``stack.detection.factory.make_detector`` builds one by name). :func:`detect_in_world`
runs one on a cloud in W and returns a :class:`Detection`, what the loop's systems pass on.
"""
from __future__ import annotations

import abc
import dataclasses
import time

import numpy as np

from stack.geometry.cloud import transform_points
from stack.geometry.grasp import Grasps
from stack.io.shared import SharedValue


@dataclasses.dataclass
class GroundTruthObject:
    """An object's true mesh and pose, for detectors allowed to cheat (the oracle).

    Attributes:
      mesh: trimesh.Trimesh in the object frame O.
      X_WO: 4x4 pose of O in W.
      name: the object's name.
    """

    mesh: object
    X_WO: np.ndarray
    name: str


@dataclasses.dataclass
class Observation:
    """What a detector sees.

    Attributes:
      points_C: (M, 3) points in the camera frame C (z forward, x right, y down), metres.
      X_WC: 4x4 camera pose in W.
      table_z: height of the support plane in W (its normal is +z_W).
      ground_truth: the true objects, or None (only the oracle reads it).
    """

    points_C: np.ndarray
    X_WC: np.ndarray
    table_z: float = 0.0
    ground_truth: list[GroundTruthObject] | None = None


#: The peer detectors (optional packages: README, "Peer detectors"): Contact-GraspNet and GPG.
PEERS = ("contact-graspnet", "gpg", "gpg-gc")
#: The detectors ``stack.detection.factory.make_detector`` builds, by name.
DETECTORS = ("oracle", "qd", "qd-rot", "qd-gc", "gpd") + PEERS


class DetectorError(RuntimeError):
    """A detector that cannot run on its input; the message says what to do."""


class GraspDetector(abc.ABC):
    """Finds grasps in an observation.

    ``detect`` returns grasps in the camera frame C (``Grasps.frame == "C"``), best first,
    with widths (metres) and scores (higher is better). It returns an empty batch, never
    raises, when the cloud holds nothing to grasp; it raises :class:`DetectorError` only for
    input it cannot interpret.
    """

    #: short name used on the command line and in results ("oracle", "qd", ...).
    name: str = "detector"
    #: True when successive calls should draw from one random stream (``rng``): the caller
    #: keeps the stream (the detector system, in its Context). False: every call draws from a
    #: fresh generator of the detector's seed, so the same cloud gives the same grasps.
    random_stream: bool = False
    #: True when the detector reads ``Observation.ground_truth`` (the oracle); the detector
    #: system then gives it the true meshes and poses of the objects on the table.
    reads_ground_truth: bool = False

    @abc.abstractmethod
    def detect(self, observation: Observation, rng: np.random.Generator | None = None) -> Grasps:
        """Grasps in C for ``observation``; ``rng``: the draws' stream (see ``random_stream``)."""

    def score(self, observation: Observation, grasps: Grasps) -> np.ndarray | None:
        """(N,) this detector's scores of given hands ``grasps`` (in C, in the form :meth:`detect`
        returns them) in ``observation``, where it can score hands it did not place (QD's and
        GPD's GC); None (the default) where it cannot."""
        return None

    @property
    def precision(self) -> dict[str, str]:
        """The arithmetic of each network the detector runs (``{"rot": "bf16", "gc": "fp32"}``,
        say), which the results record since it can change a round's course; empty (the default)
        for a detector without networks."""
        return {}


@dataclasses.dataclass(frozen=True)
class Detection(SharedValue):
    """One detection: the cloud a detector saw and the grasps it found, in W.

    Attributes:
      grasps_W: the detector's grasps, in W, best first.
      points_W: (M, 3) the cloud, W.
      X_WC: 4x4 camera pose.
      visible_objects: names of the ground-truth objects given to the detector (the oracle).
      detect_s: wall time of the detector call, seconds.
      error: a message when the detector could not run (then grasps_W is empty).
      depth: the depth image it came from (for the recording), or None.
      reason: why a detector that ran found no grasp (its ``last_reason``: an empty cloud,
        nothing above the table, ...), else "".
      rng_state: the state of the random stream after the call (``random_stream`` detectors),
        else None.
      view_bounds: (4,) the camera image's ``[x_lo, x_hi, y_lo, y_hi]`` in x/z and y/z of C
        (:meth:`stack.geometry.cloud.Intrinsics.view_bounds`), where the caller knows the camera;
        None: the selection takes the cloud's own extent (:func:`stack.geometry.cloud.view_bounds`),
        which is the image's only for a cloud that fills it (not one cropped to a workspace).
    """

    grasps_W: Grasps
    points_W: np.ndarray
    X_WC: np.ndarray
    visible_objects: list
    detect_s: float
    error: str = ""
    depth: np.ndarray | None = None
    reason: str = ""
    rng_state: dict | None = None
    view_bounds: np.ndarray | None = None

    @classmethod
    def empty(cls) -> Detection:
        return cls(Grasps.empty("W"), np.zeros((0, 3)), np.eye(4), [], 0.0)


def detect_in_world(detector: GraspDetector, points_W: np.ndarray, X_WC: np.ndarray, *,
                    table_z: float = 0.0, ground_truth: list[GroundTruthObject] | None = None,
                    depth: np.ndarray | None = None, rng_state: dict | None = None,
                    view_bounds: np.ndarray | None = None) -> Detection:
    """Runs ``detector`` on a cloud in W (seen from ``X_WC``) and returns its grasps in W.

    A detector that raises gives an empty detection with the error, never an exception (the
    loop reports it). ``rng_state``: the random stream's state for a ``random_stream``
    detector (``numpy`` bit-generator state; None: a fresh stream from seed 0). ``view_bounds``:
    the camera image's bounds (:attr:`Detection.view_bounds`), kept with the detection."""
    X_WC = np.asarray(X_WC, float)
    points_C = transform_points(np.linalg.inv(X_WC), points_W)
    obs = Observation(points_C=points_C, X_WC=X_WC, table_z=table_z, ground_truth=ground_truth)
    rng = None
    if detector.random_stream:
        rng = np.random.default_rng(0)
        if rng_state is not None:
            rng.bit_generator.state = rng_state
    t0 = time.perf_counter()
    error = ""
    try:
        grasps_W = detector.detect(obs, rng).transformed(X_WC, "W")
    except Exception as e:  # a detector failure ends in an empty detection, with the reason
        grasps_W, error = Grasps.empty("W"), f"{type(e).__name__}: {e}"
    reason = "" if error or len(grasps_W) else (getattr(detector, "last_reason", "")
                                               or "the detector returned no grasp")
    return Detection(grasps_W=grasps_W, points_W=points_W, X_WC=X_WC,
                     visible_objects=[g.name for g in (ground_truth or [])],
                     detect_s=time.perf_counter() - t0, error=error, depth=depth, reason=reason,
                     rng_state=None if rng is None else rng.bit_generator.state,
                     view_bounds=None if view_bounds is None else np.asarray(view_bounds, float))


