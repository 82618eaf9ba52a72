"""A depth camera's errors, applied to a depth image: the noise model of the data and the loop.

A structured-light camera (Kinect v1, PrimeSense, the Structure sensor our wrist camera is
modelled on) measures disparity, not depth, and its errors follow from that. The model
(:class:`DepthNoise`) applies, in order:

1. **Axial noise**, Gaussian along the optical axis, growing with depth:
   ``sigma(z) = axial_a + axial_b * (z - 0.4 m)^2`` (Nguyen, Izadi and Lovell, "Modeling
   Kinect sensor noise for improved 3D reconstruction and tracking", 3DIMPVT 2012, fitted on
   a Kinect: 1.2 mm + 1.9 mm/m^2; at 0.55 m, the loop's look, 1.2 mm).
2. **Disparity quantisation**: the depth is rounded to the nearest depth of a whole number of
   ``disparity_step`` pixels of disparity ``fx * baseline / z`` (a Kinect resolves 1/8 pixel
   over a 7.5 cm baseline; with the wrist camera's focal length of 577 pixels that is a step
   of 0.9 mm at 0.55 m and 2.3 mm at 0.9 m).
3. **Dropout at depth edges**: a pixel within ``edge_width`` pixels of a neighbour more than
   ``edge_jump`` nearer or farther loses its return with probability ``edge_dropout`` (the
   projector's shadow and the matcher's failures on silhouettes).
4. **Random dropout**: every pixel loses its return with probability ``dropout``.

A lost return is ``inf`` (no return), as a pixel that sees nothing. The named models
(:data:`NAMED`): ``none`` (exact depth) and ``structured_light`` (the figures above; edge
dropout 0.3 within 1 pixel of a 1 cm jump; random dropout 0.5 %).

The same model is applied where the data are rendered (``stack.generate_data --depth-noise``,
:func:`stack.groundtruth.render.render_view`) and where the loop's camera makes its cloud
(the scenario's ``camera.noise_model``, ``systems.cloud_source.DepthToPointCloud``).
Units: metres, pixels.
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class DepthNoise:
    """The parameters of the model (module docstring); all zero: exact depth."""

    axial_a: float = 0.0
    axial_b: float = 0.0
    axial_z0: float = 0.4
    baseline: float = 0.075
    disparity_step: float = 0.0
    edge_jump: float = 0.01
    edge_width: int = 1
    edge_dropout: float = 0.0
    dropout: float = 0.0

    def __post_init__(self):
        for name in ("axial_a", "axial_b", "baseline", "disparity_step", "edge_jump"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"DepthNoise.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("edge_dropout", "dropout"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"DepthNoise.{name} is a probability in [0, 1], got {getattr(self, name)}")
        if self.edge_width < 0:
            raise ValueError(f"DepthNoise.edge_width must be >= 0 pixels, got {self.edge_width}")

    @property
    def is_exact(self) -> bool:
        return (self.axial_a == self.axial_b == self.disparity_step == self.edge_dropout == self.dropout == 0)

    def sigma(self, z) -> np.ndarray:
        """Axial standard deviation at depth ``z``, metres."""
        z = np.asarray(z, float)
        return self.axial_a + self.axial_b * (z - self.axial_z0) ** 2

    def apply(self, depth: np.ndarray, fx: float, rng: np.random.Generator) -> np.ndarray:
        """The noisy copy of a depth image ((H, W) metres; 0, inf or NaN: no return, given back
        as ``inf``). ``fx``: the focal length in pixels (for the disparity)."""
        d = np.array(depth, dtype=np.float64)
        seen = np.isfinite(d) & (d > 0)
        d[~seen] = np.inf
        if self.is_exact or not seen.any():
            return d
        z = d[seen]
        if self.axial_a or self.axial_b:
            z = z + rng.standard_normal(z.shape) * self.sigma(z)
        if self.disparity_step > 0 and self.baseline > 0:
            fb = fx * self.baseline
            disparity = np.maximum(np.round(fb / np.maximum(z, 1e-6) / self.disparity_step), 1.0)
            z = fb / (disparity * self.disparity_step)
        out = np.full(d.shape, np.inf)
        out[seen] = np.maximum(z, 1e-6)
        lost = np.zeros(d.shape, bool)
        if self.edge_dropout > 0 and self.edge_width > 0:
            edge = depth_edges(d, self.edge_jump, self.edge_width)
            lost |= edge & (rng.random(d.shape) < self.edge_dropout)
        if self.dropout > 0:
            lost |= rng.random(d.shape) < self.dropout
        out[lost] = np.inf
        return out


def depth_edges(depth: np.ndarray, jump: float, width: int = 1) -> np.ndarray:
    """(H, W) True at returns within ``width`` pixels (4-neighbours, repeated) of a neighbour
    more than ``jump`` metres nearer or farther, or of a pixel with no return."""
    d = np.asarray(depth, float)
    seen = np.isfinite(d) & (d > 0)
    big = np.where(seen, d, 1e9)
    edge = np.zeros(d.shape, bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(big, axis=axis)) > jump
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        edge[tuple(a)] |= diff
        edge[tuple(b)] |= diff
    for _ in range(width - 1):
        grown = edge.copy()
        grown[1:] |= edge[:-1]
        grown[:-1] |= edge[1:]
        grown[:, 1:] |= edge[:, :-1]
        grown[:, :-1] |= edge[:, 1:]
        edge = grown
    return edge & seen


#: The named models.
NAMED = {
    "none": DepthNoise(),
    "structured_light": DepthNoise(axial_a=0.0012, axial_b=0.0019, disparity_step=0.125,
                                   edge_dropout=0.3, edge_width=1, dropout=0.005),
}


def depth_noise(name: str) -> DepthNoise:
    """The named model; ValueError listing the names for any other."""
    try:
        return NAMED[name]
    except KeyError:
        raise ValueError(f"unknown depth-noise model {name!r}: use one of {sorted(NAMED)}") from None


__all__ = ["NAMED", "DepthNoise", "depth_edges", "depth_noise"]
