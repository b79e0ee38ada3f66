"""Lens distortion: forward model equals the simulator's and OpenCV's, Newton inverse, Jacobian."""

import cv2
import numpy as np
import pytest

from metro.sim.camera import distort_normalized
from metro.solvers.lens import distort, distort_jacobian, undistort

TOL_EXACT = 1e-12  # same formula evaluated in double precision
DIST = np.array([-0.12, 0.08, 2e-4, -1e-4, 0.01])


@pytest.fixture
def xy():
    rng = np.random.default_rng(0)
    return rng.uniform(-0.4, 0.4, (500, 2))


def test_distort_equals_simulator_and_opencv(xy):
    np.testing.assert_allclose(distort(xy, DIST), distort_normalized(xy, DIST), atol=TOL_EXACT)
    pts = np.column_stack([xy, np.ones(len(xy))])
    cv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), np.eye(3), DIST)
    np.testing.assert_allclose(distort(xy, DIST), cv[:, 0, :], atol=1e-9)  # OpenCV works in float


def test_undistort_inverts_distort(xy):
    back = undistort(distort(xy, DIST), DIST)
    np.testing.assert_allclose(back, xy, atol=1e-13)


def test_undistort_agrees_with_opencv(xy):
    xd = distort(xy, DIST)
    cv = cv2.undistortPointsIter(
        xd[:, None, :],
        np.eye(3),
        DIST,
        None,
        None,
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14),
    )[:, 0, :]
    np.testing.assert_allclose(undistort(xd, DIST), cv, atol=1e-9)


def test_jacobian_equals_central_differences(xy):
    h = 1e-6
    jac = distort_jacobian(xy, DIST)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = (distort(xy + e, DIST) - distort(xy - e, DIST)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], fd, atol=1e-8)


def test_wrong_jacobian_is_caught(xy):
    # Negative twin: a Jacobian that drops the tangential terms differs from differences.
    jac = distort_jacobian(xy, np.array([*DIST[:2], 0, 0, DIST[4]]))
    fd = (distort(xy + [1e-6, 0], DIST) - distort(xy - [1e-6, 0], DIST)) / 2e-6
    assert np.max(np.abs(jac[:, :, 0] - fd)) > 1e-4
