"""The cloud source: the wrist camera's depth image and pose -> a point cloud in W."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from stack.geometry.cloud import Intrinsics, depth_to_points, transform_points
from stack.geometry.depth_noise import DepthNoise


class DepthToPointCloud(LeafSystem):
    """Wrist camera depth image + camera pose -> point cloud in W.

    .. pydrake_system::
        name: DepthToPointCloud
        input_ports:
        - depth_image
        - X_WC
        output_ports:
        - point_cloud_W

    Wraps :func:`stack.geometry.cloud.depth_to_points`. Optional depth noise: the camera's
    model ``noise_model`` (a :class:`stack.geometry.depth_noise.DepthNoise`) on the image, then
    Gaussian ``noise_std``; seeded by the scenario's seed and the time of the picture, so runs
    repeat.
    """

    def __init__(self, intrinsics: Intrinsics, depth_min: float, depth_max: float,
                 noise_std: float = 0.0, seed: int = 0, noise_model: DepthNoise | None = None):
        super().__init__()
        self._K = intrinsics
        self._range = (depth_min, depth_max)
        self._noise = noise_std
        self._model = None if noise_model is None or noise_model.is_exact else noise_model
        self._seed = seed
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", Value(ImageDepth32F(intrinsics.width, intrinsics.height)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", Value(RigidTransform()))
        self.DeclareAbstractOutputPort("point_cloud_W", lambda: Value(PointCloud(0)), self._calc)

    def _calc(self, context, output):
        depth = self._depth.Eval(context).data
        rng = np.random.default_rng([self._seed, int(round(context.get_time() * 1000))])
        if self._model is not None:
            depth = self._model.apply(np.asarray(depth, float).reshape(self._K.height, self._K.width),
                                      self._K.fx, rng)
        p_C = depth_to_points(depth, self._K, depth_min=self._range[0], depth_max=self._range[1],
                              noise_std=self._noise, rng=rng)
        p_W = transform_points(self._X_WC.Eval(context).GetAsMatrix4(), p_C)
        cloud = PointCloud(len(p_W), Fields(BaseField.kXYZs))
        cloud.mutable_xyzs()[:] = p_W.T
        output.set_value(cloud)
