"""OpenCV's lens distortion (k1 k2 p1 p2 k3) on normalised coordinates, its Jacobian and inverse.

Normalised coordinates are ``(x/z, y/z)`` of a point in the camera frame (x right, y down,
z forward). The forward model is OpenCV's; the inverse is solved by Newton's method, vectorised.
"""

from __future__ import annotations

import numpy as np

#: Names of the distortion coefficients in OpenCV order.
DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")


def _coefficients(distortion: np.ndarray) -> np.ndarray:
    d = np.zeros(5)
    d[: len(distortion)] = distortion
    return d


def distort(xy: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Apply the distortion to ideal normalised coordinates.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Ideal normalised coordinates (x/z, y/z), dimensionless.
    distortion : ndarray, shape (k,), k <= 5
        k1 k2 p1 p2 k3 (OpenCV order); missing trailing coefficients are zero.

    Returns
    -------
    ndarray, shape (n, 2)
        Distorted normalised coordinates.

    Examples
    --------
    >>> distort(np.array([[0.1, 0.0]]), np.array([-0.2, 0, 0, 0, 0]))
    array([[0.0998, 0.    ]])
    """
    k1, k2, p1, p2, k3 = _coefficients(distortion)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([xd, yd])


def distort_jacobian(xy: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """d(distorted)/d(ideal) per point, shape (n, 2, 2), analytic."""
    k1, k2, p1, p2, k3 = _coefficients(distortion)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial_dr2 = k1 + r2 * (2 * k2 + 3 * k3 * r2)
    jac = np.empty((len(xy), 2, 2))
    # d r2 / dx = 2x, d r2 / dy = 2y
    jac[:, 0, 0] = radial + x * dradial_dr2 * 2 * x + 2 * p1 * y + p2 * 6 * x
    jac[:, 0, 1] = x * dradial_dr2 * 2 * y + 2 * p1 * x + p2 * 2 * y
    jac[:, 1, 0] = y * dradial_dr2 * 2 * x + p1 * 2 * x + 2 * p2 * y
    jac[:, 1, 1] = radial + y * dradial_dr2 * 2 * y + p1 * 6 * y + 2 * p2 * x
    return jac


def undistort(xy_distorted: np.ndarray, distortion: np.ndarray, iterations: int = 20) -> np.ndarray:
    """Invert :func:`distort` by Newton's method, vectorised over points.

    Parameters
    ----------
    xy_distorted : ndarray, shape (n, 2)
        Distorted normalised coordinates.
    distortion : ndarray, shape (k,), k <= 5
        k1 k2 p1 p2 k3.
    iterations : int
        Newton steps; mild distortion converges to machine precision in fewer than 6.

    Returns
    -------
    ndarray, shape (n, 2)
        Ideal normalised coordinates ``xy`` with ``distort(xy) == xy_distorted``.

    Notes
    -----
    Newton's method rather than OpenCV's fixed-point iteration, because the fixed point converges
    slowly (or not at all) towards the image corners of a wide lens, while Newton converges
    quadratically wherever the distortion is locally invertible.
    """
    target = np.asarray(xy_distorted, dtype=np.float64)
    if not np.any(distortion):
        return target.copy()
    xy = target.copy()
    for _ in range(iterations):
        err = distort(xy, distortion) - target
        if np.max(np.abs(err), initial=0.0) < 1e-15:
            break
        step = np.linalg.solve(distort_jacobian(xy, distortion), err[:, :, None])[:, :, 0]
        xy = xy - step
    return xy
