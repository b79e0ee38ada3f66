"""A pinhole camera with OpenCV-model lens distortion, for simulation.

Pixel (0, 0) is the centre of the top-left pixel; camera frame x right, y down, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from metro.points import as_points


def distort_normalized(xy: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Apply OpenCV's distortion (k1 k2 p1 p2 k3 [k4 k5 k6]) to normalised coordinates.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Ideal normalised image coordinates (x/z, y/z).
    distortion : ndarray, shape (k,), k in {0, 4, 5, 8}
        Coefficients in OpenCV order; missing trailing ones are zero.
    """
    d = np.zeros(8)
    d[: len(distortion)] = distortion
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([xd, yd])


@dataclass(frozen=True, eq=False)
class SimCamera:
    """A simulated camera: intrinsics, distortion and pose in the world (CMM) frame.

    Parameters
    ----------
    camera_matrix : ndarray, shape (3, 3)
        K in px.
    distortion : ndarray, shape (5,)
        k1 k2 p1 p2 k3 (OpenCV order).
    T_world_camera : RigidTransform
        Camera pose: maps camera-frame points (mm) to world (mm).
    image_size : tuple of int
        (width, height) in px.
    name : str
        Camera name (frame ``camera_<name>``).
    """

    camera_matrix: np.ndarray
    distortion: np.ndarray
    T_world_camera: RigidTransform
    image_size: tuple[int, int]
    name: str = "cam"

    def project(self, world_mm: np.ndarray, distort: bool = True) -> np.ndarray:
        """Project world points (mm) to pixels; returns (n, 2) px.

        Parameters
        ----------
        world_mm : ndarray, shape (n, 3)
            Points in the world frame, mm.
        distort : bool
            Apply the lens distortion (False gives the ideal pinhole projection).
        """
        world_mm = as_points(world_mm, 3, "world_mm", "mm")
        cam = self.T_world_camera.inv().apply(world_mm)
        if np.any(cam[:, 2] <= 0):
            raise ValueError("a point is behind the camera")
        xy = cam[:, :2] / cam[:, 2:3]
        if distort:
            xy = distort_normalized(xy, np.asarray(self.distortion))
        K = self.camera_matrix
        return np.column_stack(
            [K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2], K[1, 1] * xy[:, 1] + K[1, 2]]
        )

    @property
    def projection_matrix(self) -> np.ndarray:
        """P = K [R | t] (3x4), world mm -> homogeneous px, without distortion."""
        T_camera_world = self.T_world_camera.inv().as_matrix()
        return self.camera_matrix @ T_camera_world[:3, :]


def look_at(eye_mm, target_mm, up_hint=(0.0, -1.0, 0.0)) -> RigidTransform:
    """``T_world_camera`` for a camera at ``eye_mm`` looking at ``target_mm`` (world frame).

    The camera's y axis (image down) is chosen as close as possible to ``up_hint``'s direction
    projected on the image plane, so images are upright for a camera above a plane.
    """
    eye = np.asarray(eye_mm, dtype=float)
    z = np.asarray(target_mm, dtype=float) - eye
    z /= np.linalg.norm(z)
    y = np.asarray(up_hint, dtype=float)
    y = y - z * (y @ z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])
    return RigidTransform.from_components(eye, Rotation.from_matrix(R))


def undistort_normalized(
    xy_d: np.ndarray, distortion: np.ndarray, iterations: int = 50
) -> np.ndarray:
    """Invert :func:`distort_normalized` by Newton iteration (converges to ~1e-15 for mild lenses).

    Parameters
    ----------
    xy_d : ndarray, shape (n, 2)
        Distorted normalised coordinates.
    """
    xy = xy_d.copy()
    eps = 1e-7
    for _ in range(iterations):
        f = distort_normalized(xy, distortion) - xy_d
        jx = (
            distort_normalized(xy + [eps, 0], distortion)
            - distort_normalized(xy - [eps, 0], distortion)
        ) / (2 * eps)
        jy = (
            distort_normalized(xy + [0, eps], distortion)
            - distort_normalized(xy - [0, eps], distortion)
        ) / (2 * eps)
        det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
        step_x = (f[:, 0] * jy[:, 1] - f[:, 1] * jy[:, 0]) / det
        step_y = (jx[:, 0] * f[:, 1] - jx[:, 1] * f[:, 0]) / det
        xy = xy - np.column_stack([step_x, step_y])
        if np.abs(f).max() < 1e-16:
            break
    return xy


def _backproject_to_plane(self: SimCamera, image_px: np.ndarray, z_mm: float = 0.0) -> np.ndarray:
    """Intersect the rays of image points with the world plane z = ``z_mm``; returns (n, 2) mm."""
    image_px = np.asarray(image_px, dtype=float)
    K = self.camera_matrix
    y = (image_px[:, 1] - K[1, 2]) / K[1, 1]
    x = (image_px[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    xy = undistort_normalized(np.column_stack([x, y]), np.asarray(self.distortion))
    rays = self.T_world_camera.rotation.apply(np.column_stack([xy, np.ones(len(xy))]))
    origin = self.T_world_camera.translation
    lam = (z_mm - origin[2]) / rays[:, 2]
    return (origin + lam[:, None] * rays)[:, :2]


SimCamera.backproject_to_plane = _backproject_to_plane
