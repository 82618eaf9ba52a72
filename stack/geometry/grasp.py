"""Batches of grasps: poses of the grasp frame G, opening widths and scores.

The grasp frame is defined in :mod:`stack.geometry.hand` (and docs/DESIGN.md): +z_G approach, +y_G closing.
A grasp and its twin rotated by pi about z_G are the same grasp for a symmetric hand.
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class Grasps:
    """N grasps expressed in frame ``frame`` (for instance "W" or "C").

    Attributes:
      poses: (N, 4, 4) homogeneous transforms X_FG.
      widths: (N,) opening widths in metres needed at the grasp (<= the hand's aperture).
      scores: (N,) scores, higher is better (a probability for the learned detectors).
      frame: name of the frame F the poses are expressed in.
      info: optional per-grasp arrays (for instance "object_index"), each of length N.
    """

    poses: np.ndarray
    widths: np.ndarray
    scores: np.ndarray
    frame: str = "W"
    info: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        self.poses = np.asarray(self.poses, dtype=float).reshape(-1, 4, 4)
        n = len(self.poses)
        self.widths = np.asarray(self.widths, dtype=float).reshape(n)
        self.scores = np.asarray(self.scores, dtype=float).reshape(n)
        for k, v in self.info.items():
            if len(v) != n:
                raise ValueError(f"Grasps.info[{k!r}] has length {len(v)}, expected {n}")

    @classmethod
    def empty(cls, frame: str = "W") -> Grasps:
        """No grasps."""
        return cls(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), frame)

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) grasp-frame origins."""
        return self.poses[:, :3, 3]

    @property
    def approaches(self) -> np.ndarray:
        """(N, 3) approach directions (z_G)."""
        return self.poses[:, :3, 2]

    @property
    def closing_axes(self) -> np.ndarray:
        """(N, 3) closing axes (y_G)."""
        return self.poses[:, :3, 1]

    def scored_poses(self) -> np.ndarray:
        """(N, 4, 4) the poses as the detector scored them, before it moved them: each origin
        moved back by ``info["moved_G"]`` ((N, 3), the move in the pose's own axes, as
        :class:`stack.detection.qd.QDDetector` records its centring along y_G and its standoff
        along z_G); without that key, the poses themselves. A later move (the selection's
        centring and push) is not in it."""
        poses = self.poses.copy()
        if "moved_G" in self.info:
            moved = np.asarray(self.info["moved_G"], float)
            poses[:, :3, 3] -= np.einsum("nij,nj->ni", poses[:, :3, :3], moved)
        return poses

    def subset(self, index) -> Grasps:
        """The grasps at ``index`` (an index array or a boolean mask)."""
        index = np.asarray(index)
        return Grasps(self.poses[index], self.widths[index], self.scores[index], self.frame,
                      {k: np.asarray(v)[index] for k, v in self.info.items()})

    def sorted_by_score(self) -> Grasps:
        """The same grasps, best score first (stable)."""
        return self.subset(np.argsort(-self.scores, kind="stable"))

    def transformed(self, X_NF: np.ndarray, new_frame: str) -> Grasps:
        """The grasps expressed in frame N, given X_NF (4x4)."""
        return Grasps(np.einsum("ij,njk->nik", np.asarray(X_NF, float), self.poses),
                      self.widths.copy(), self.scores.copy(), new_frame, dict(self.info))

    @staticmethod
    def concatenate(batches: list[Grasps]) -> Grasps:
        """Joins batches that share a frame and info keys."""
        batches = [b for b in batches if len(b)]
        if not batches:
            return Grasps.empty()
        frame = batches[0].frame
        if any(b.frame != frame for b in batches):
            raise ValueError("Grasps.concatenate: batches are in different frames")
        keys = set(batches[0].info)
        info = {k: np.concatenate([np.asarray(b.info[k]) for b in batches]) for k in keys
                if all(k in b.info for b in batches)}
        return Grasps(np.concatenate([b.poses for b in batches]),
                      np.concatenate([b.widths for b in batches]),
                      np.concatenate([b.scores for b in batches]), frame, info)


def make_pose(approach: np.ndarray, closing: np.ndarray, position: np.ndarray) -> np.ndarray:
    """4x4 grasp pose from an approach (z_G) and closing (y_G) direction and a position.

    The closing axis is orthogonalised against the approach; both are normalised.
    """
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, float)
    y = y - z * (y @ z)
    ny = np.linalg.norm(y)
    if ny < 1e-9:
        raise ValueError("make_pose: closing axis is parallel to the approach")
    y = y / ny
    X = np.eye(4)
    X[:3, 0] = np.cross(y, z)
    X[:3, 1] = y
    X[:3, 2] = z
    X[:3, 3] = position
    return X
