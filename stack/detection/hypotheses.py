"""The QD hypothesis set: 196 hand orientations in the camera frame (the push is stack.geometry.push).

The paper (ten Pas, Keil, Platt; docs/DESIGN.md) scores ``m = 196`` orientations per sampled
point: "49 approach axes x 4 rotations about each axis", covering "roughly a half dome of
orientations pointed in the direction of the camera", "expressed in the reference frame of the
camera". Each output is the probability that a grasp exists "when the closing region of the
hand is centered on the sampled point and the hand is pushed forward until some part of it
contacts the point cloud". This module fixes the orientations as code;
:mod:`stack.geometry.push` fixes the push.

Frames: camera C as in :mod:`stack.geometry.cloud` (Drake/OpenCV: +z_C out of the lens into the scene,
+x_C right, +y_C down in the image); grasp frame G as in :mod:`stack.geometry.hand` (+z_G approach,
+y_G closing axis, origin at the centre of the closing region).

Approach directions (:func:`approach_directions`)
  An approach comes from the camera's side, so it points into the scene: z_C > 0. The set is a
  polar grid on the half dome z_C >= 0: the straight-on approach (0, 0, 1), then rings
  k = 1..K at polar angle ``theta_k = k * dtheta`` from +z_C, ring k holding ``8 k``
  directions at azimuths ``phi_j = 2 pi j / (8 k)``, j = 0..8k-1, measured from +x_C towards
  +y_C; ``n = 1 + 4 K (K + 1)`` (9, 25, 49, 81, ...; 49 is K = 3). The rings are evenly
  spaced in polar angle and the last ring's band ends at the horizon:
  ``dtheta = (pi / 2) / (K + 1/2)`` (25.7 deg for K = 3: rings at 25.7, 51.4 and 77.1 deg,
  so the most oblique approach still has z_C = 0.22). A ring of ``8 k`` keeps the azimuthal
  spacing near the polar spacing (14.6 to 19.5 deg between neighbours on a ring for K = 3)
  and makes the set exactly symmetric: closed under rotations about z_C by multiples of
  45 deg and under the mirrors x_C -> -x_C, y_C -> -y_C, so flipped or quarter-turned height
  maps map hypotheses onto hypotheses. (A Fibonacci spiral spreads points a little more
  evenly but has none of these symmetries and does not hold (0, 0, 1) naturally.)

Rotations about each approach (:func:`orientation_set`)
  A parallel-jaw hand is symmetric under a half turn about its approach (the twin grasp,
  :mod:`stack.geometry.grasp`), so the paper's "4 rotations about each axis" are taken over 180 deg,
  not 360: psi_r = r * 45 deg, r = 0..3 (in general ``r * pi / n_rotations``). Four rotations
  over 360 deg would spend two of the four on twins and leave the closing axis only two
  distinct directions. The reference for psi = 0 is the smallest rotation that takes z_C
  onto the approach a (about the axis z_C x a): ``R_CG(a, psi) = R_min(a) Rz(psi)``, so
  ``R_min = Rz(phi) Ry(theta) Rz(-phi)``. At the straight-on approach rotation 0 is the
  camera frame itself (closing axis +y_C, image down); for every approach, rotation r has a
  closing axis whose image-plane direction is near ``Rz(psi_r) y_C``, so an output index means
  roughly the same closing direction in the image whatever the approach's tilt.

Ordering (stable: the proposal network's 196 outputs use it)
  ``index = approach * n_rotations + rotation``; approach 0 is (0, 0, 1), then ring 1
  (azimuth increasing from +x_C towards +y_C), ring 2, ring 3; rotation r is psi_r = r * 45
  deg. ``orientation_set()[i]`` is R_CG of output i, its third column the approach.

Push to contact (:mod:`stack.geometry.push`)
  Each hypothesis (a sampled point, an orientation of this set) becomes a hand pose by the push
  of :func:`stack.geometry.push.push_to_contact` (:func:`stack.geometry.push.push_pairs` for
  chosen pairs): closing region centred on the point, the hand moved along its approach on a
  lattice until it touches the cloud, backed off when the centred hand already collides. The
  rule, its defaults and why are in that module's docstring.

Units: metres, radians.
"""
from __future__ import annotations

import numpy as np

N_APPROACHES = 49
N_ROTATIONS = 4
N_ORIENTATIONS = N_APPROACHES * N_ROTATIONS  # 196, the proposal network's outputs


# --------------------------------------------------------------------------------------------
# The orientation set.


def _n_rings(n: int) -> int:
    """K such that n = 1 + 4 K (K + 1); ValueError if there is none."""
    k = round((-1.0 + np.sqrt(n)) / 2.0) if n >= 1 else -1
    if k < 0 or 1 + 4 * k * (k + 1) != n:
        valid = [1 + 4 * j * (j + 1) for j in range(1, 7)]
        raise ValueError(f"approach_directions: n = {n} is not 1 + 4 K (K + 1); "
                         f"the polar grid has {valid}, ...")
    return k


def _approach_angles(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(theta, phi) of each approach (radians), in the documented order."""
    n_rings = _n_rings(n)
    dtheta = 0.5 * np.pi / (n_rings + 0.5)
    theta, phi = [0.0], [0.0]
    for k in range(1, n_rings + 1):
        m = 8 * k
        theta += [k * dtheta] * m
        phi += list(2.0 * np.pi * np.arange(m) / m)
    return np.array(theta), np.array(phi)


def approach_directions(n: int = N_APPROACHES) -> np.ndarray:
    """Unit approach directions a_C (z_G in C) covering the half dome that faces the camera.

    Args:
      n: how many; ``1 + 4 K (K + 1)`` for K rings (9, 25, 49, 81, ...).
    Returns:
      (n, 3) unit vectors with z_C > 0: index 0 is (0, 0, 1); then ring k = 1..K, at polar
      angle ``k * (pi / 2) / (K + 1/2)`` from +z_C, holds 8 k directions at azimuths
      ``2 pi j / (8 k)`` from +x_C towards +y_C (module docstring).
    """
    theta, phi = _approach_angles(n)
    s = np.sin(theta)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def orientation_set(n_approach: int = N_APPROACHES, n_rotations: int = N_ROTATIONS) -> np.ndarray:
    """The hypothesis orientations R_CG, in the proposal network's output order.

    Args:
      n_approach: number of approach directions (see :func:`approach_directions`).
      n_rotations: rotations about each approach, spread over 180 deg (the hand's symmetry):
        ``psi_r = r * pi / n_rotations``.
    Returns:
      (n_approach * n_rotations, 3, 3) proper rotations R_CG; entry
      ``approach * n_rotations + rotation`` is ``Rz(phi) Ry(theta) Rz(-phi) Rz(psi_r)``
      with (theta, phi) the approach's polar angles, so its third column is
      ``approach_directions(n_approach)[approach]`` and its second (the closing axis) is the
      camera's +y_C carried along the smallest rotation onto the approach, then turned by
      psi_r about it. For the defaults: 196 orientations, index = approach * 4 + rotation,
      rotation r at r * 45 deg.
    """
    if n_rotations < 1:
        raise ValueError(f"orientation_set: n_rotations must be >= 1, got {n_rotations}")
    theta, phi = _approach_angles(n_approach)
    out = np.empty((n_approach * n_rotations, 3, 3))
    for i, (th, ph) in enumerate(zip(theta, phi)):
        R_min = _rot_z(ph) @ _rot_y(th) @ _rot_z(-ph)
        for r in range(n_rotations):
            out[i * n_rotations + r] = R_min @ _rot_z(r * np.pi / n_rotations)
    return out


def orientation_index(approach: int, rotation: int, n_rotations: int = N_ROTATIONS) -> int:
    """Output index of (approach, rotation): ``approach * n_rotations + rotation``."""
    return approach * n_rotations + rotation


__all__ = ["N_APPROACHES", "N_ORIENTATIONS", "N_ROTATIONS", "approach_directions",
           "orientation_index", "orientation_set"]
