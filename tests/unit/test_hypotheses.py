"""The QD hypothesis set (stack.detection.hypotheses): approach directions and orientations.

The push to contact is tested in test_push.py.
"""

import numpy as np
import pytest

from stack.detection.hypotheses import approach_directions, orientation_index, orientation_set

TWIN = np.diag([-1.0, -1.0, 1.0])   # half turn about z_G: the same grasp for a symmetric hand


def rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rot_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rotation_angles_deg(A, B):
    """(N, M) angles of A_i^T B_j, degrees."""
    cos = (np.einsum("nij,mij->nm", A, B) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


# --------------------------------------------------------------------------------------------
# The orientation set.


def test_approach_directions_half_dome():
    A = approach_directions()
    assert A.shape == (49, 3)
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0, atol=1e-12, err_msg="not unit vectors")
    assert np.all(A[:, 2] > 0.2), f"an approach does not point into the scene: min z_C {A[:, 2].min()}"
    np.testing.assert_allclose(A[0], [0, 0, 1], atol=1e-12, err_msg="approach 0 is not straight on")
    # Rings at k * pi / 7 (pi/2 / 3.5) holding 8, 16, 24 directions.
    theta = np.arccos(np.clip(A[:, 2], -1, 1))
    for k, (lo, hi) in enumerate([(1, 9), (9, 25), (25, 49)], start=1):
        np.testing.assert_allclose(theta[lo:hi], k * np.pi / 7, atol=1e-12, err_msg=f"ring {k} polar angle")
        phi = np.arctan2(A[lo:hi, 1], A[lo:hi, 0]) % (2 * np.pi)
        np.testing.assert_allclose(phi, 2 * np.pi * np.arange(8 * k) / (8 * k), atol=1e-12,
                                   err_msg=f"ring {k} azimuths (from +x_C towards +y_C)")
    assert approach_directions(9).shape == (9, 3) and approach_directions(25).shape == (25, 3)
    with pytest.raises(ValueError, match="1 \\+ 4 K"):
        approach_directions(50)


def test_orientation_set_proper_and_distinct():
    R = orientation_set()
    assert R.shape == (196, 3, 3)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12, err_msg="not orthonormal")
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12, err_msg="not proper rotations")
    # Distinct even as grasps (a rotation and its twin are the same grasp): nearest other
    # orientation at least 18 deg away (the closest pairs are neighbours on ring 3).
    d = np.minimum(rotation_angles_deg(R, R), rotation_angles_deg(R, R @ TWIN))
    np.fill_diagonal(d, np.inf)
    assert d.min() > 18.0, f"two orientations only {d.min():.2f} deg apart"


def test_orientation_ordering():
    R, A = orientation_set(), approach_directions()
    for a in range(49):
        for r in range(4):
            i = orientation_index(a, r)
            assert i == 4 * a + r
            np.testing.assert_allclose(R[i][:, 2], A[a], atol=1e-12, err_msg=f"output {i}: approach")
            np.testing.assert_allclose(R[i], R[4 * a] @ rot_z(r * np.pi / 4), atol=1e-12,
                                       err_msg=f"output {i}: not rotation {r} * 45 deg about approach {a}")
    # Hand-known entries: straight on, rotation 0 is the camera frame (closing axis +y_C);
    # approach 1 (theta = pi/7, azimuth 0) tilts about y_C; approach 11 is ring 2's third
    # direction, azimuth 45 deg.
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[2], rot_z(np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(R[4], rot_y(np.pi / 7), atol=1e-12)
    np.testing.assert_allclose(R[7], rot_y(np.pi / 7) @ rot_z(3 * np.pi / 4), atol=1e-12)
    ph = np.pi / 4
    np.testing.assert_allclose(R[44], rot_z(ph) @ rot_y(2 * np.pi / 7) @ rot_z(-ph), atol=1e-12)
    # The reference closing axis stays close to +y_C in the image for every approach tilt.
    y_img = R[0::4, :2, 1] / np.linalg.norm(R[0::4, :2, 1], axis=1, keepdims=True)
    assert np.all(y_img[:, 1] > 0.5), "rotation 0's closing axis is far from +y_C in the image"


def test_orientation_set_symmetric_coverage():
    R, A = orientation_set(), approach_directions()
    np.testing.assert_allclose(A.mean(axis=0)[:2], 0.0, atol=1e-12, err_msg="coverage leans to one side")

    def index_of(v, S):
        d = np.linalg.norm(S - v, axis=1)
        return int(np.argmin(d)) if d.min() < 1e-9 else None

    for name, M in [("mirror x", np.diag([-1.0, 1, 1])), ("mirror y", np.diag([1.0, -1, 1])),
                    ("45 deg about z_C", rot_z(np.pi / 4))]:
        image = A @ M.T
        missing = [i for i, v in enumerate(image) if index_of(v, A) is None]
        assert not missing, f"{name}: approaches {missing} map outside the set"
    # A quarter turn of the camera about z_C maps each orientation onto one in the set (or its
    # twin), so rotating height maps by 90 deg permutes the outputs.
    rotated = np.einsum("ij,njk->nik", rot_z(np.pi / 2), R)
    d = np.minimum(rotation_angles_deg(rotated, R), rotation_angles_deg(rotated, R @ TWIN))
    perm = d.argmin(axis=1)
    assert d.min(axis=1).max() < 1e-5, "a quarter turn maps an orientation outside the set"
    assert len(set(perm)) == 196, "the quarter turn is not a permutation of the outputs"
    # Nearest-neighbour spacing of the approaches: 14.6 to 25.7 deg.
    c = np.degrees(np.arccos(np.clip(A @ A.T, -1, 1)))
    np.fill_diagonal(c, np.inf)
    assert 14.0 < c.min() and c.min(axis=1).max() < 26.0, f"uneven spacing {c.min(axis=1)}"
