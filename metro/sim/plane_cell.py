"""A simulated 2-D cell like the dissertation's: one camera above a work plane.

The world (CMM) frame has its x, y axes on the work plane and z up; the plane frame is the world
frame's x, y. Control points lie on a regular grid (a calibration plate), check points are
scattered at random over the plate; both are "measured" by a CMM with known noise and seen by the
camera with known pixel noise. Truth is kept alongside, so tests can compute the noise floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from metro.sim.camera import SimCamera, look_at


@dataclass(frozen=True)
class PlaneCellSpec:
    """Everything that defines a simulated plane cell. Defaults: the dissertation-like cell.

    Parameters
    ----------
    image_size : (int, int)
        (width, height) px.
    focal_px : float
        Focal length, px (fx = fy).
    principal_point_px : (float, float)
    distortion : tuple of 5 floats
        k1 k2 p1 p2 k3 (OpenCV order).
    height_mm : float
        Camera centre above the plane.
    tilt_deg : float
        Camera tilt from looking straight down (about the world x axis).
    yaw_deg : float
        Rotation of the image axes against the world axes about the vertical.
    plane_size_mm : (float, float)
        Plate extent in x, y (the plate's corner is the world origin).
    grid_pitch_mm : float
        Control grid pitch.
    n_check : int
        Random check points.
    pixel_noise_px : float
        Standard deviation of image point noise per axis.
    cmm_noise_mm : float
        Standard deviation of CMM point noise per axis (also written as u_x, u_y, u_z).
    """

    image_size: tuple[int, int] = (1920, 1080)
    focal_px: float = 2500.0
    principal_point_px: tuple[float, float] = (962.5, 537.0)
    distortion: tuple[float, ...] = (-0.1, 0.02, 0.0004, -0.0003, 0.0)
    height_mm: float = 620.0
    tilt_deg: float = 1.5
    yaw_deg: float = 2.0
    plane_size_mm: tuple[float, float] = (350.0, 225.0)
    grid_pitch_mm: float = 25.0
    n_check: int = 150
    check_margin_mm: float = 5.0
    pixel_noise_px: float = 0.05
    cmm_noise_mm: float = 0.02


@dataclass(frozen=True, eq=False)
class PlanePoints:
    """One set of simulated points: ids, truth and what the CMM and camera report."""

    ids: tuple[str, ...]
    world_true_mm: np.ndarray  # (n, 3) on z = 0
    world_cmm_mm: np.ndarray  # (n, 3): truth + CMM noise
    image_true_px: np.ndarray  # (n, 2): exact projection
    image_px: np.ndarray  # (n, 2): projection + pixel noise


@dataclass(frozen=True, eq=False)
class PlaneCell:
    """A simulated plane cell: its spec, camera, control and check points."""

    spec: PlaneCellSpec
    camera: SimCamera
    control: PlanePoints
    check: PlanePoints

    def mm_per_px(self, image_px: np.ndarray) -> np.ndarray:
        """Local image scale (mm per px) at image points: sqrt |det J| of image -> plane."""
        step = 0.5
        base = self.camera.backproject_to_plane(image_px)
        du = self.camera.backproject_to_plane(image_px + [step, 0]) - base
        dv = self.camera.backproject_to_plane(image_px + [0, step]) - base
        det = du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0]
        return np.sqrt(np.abs(det)) / step

    def noise_floor_rms_mm(self) -> float:
        """Radial RMS deviation a perfect model would show at the check points (expected value).

        Each axis of a check deviation carries the pixel noise of its image point scaled to mm
        and the CMM noise of its reference point: E|d|^2 = 2 (sigma_px^2 s^2 + sigma_cmm^2).
        """
        s = self.mm_per_px(self.check.image_true_px)
        per_axis = (self.spec.pixel_noise_px * s) ** 2 + self.spec.cmm_noise_mm**2
        return float(np.sqrt(np.mean(2 * per_axis)))

    def fresh_points(self, n: int, rng: np.random.Generator) -> PlanePoints:
        """``n`` new points drawn like the check points (same camera, plate and noise).

        An independent test set from the cell's truth: the RMS of a fitted model there is its
        true generalisation error, against which a check RMS can be judged.
        """
        ids = [f"T{k:05d}" for k in range(n)]
        return _observe(self.camera, ids, _random_plate_points(self.spec, n, rng), self.spec, rng)


def _random_plate_points(spec: PlaneCellSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points uniform over the plate inside its margin, z = 0."""
    w, h = spec.plane_size_mm
    m = spec.check_margin_mm
    return np.column_stack([rng.uniform(m, w - m, n), rng.uniform(m, h - m, n), np.zeros(n)])


def _camera(spec: PlaneCellSpec) -> SimCamera:
    w, h = spec.plane_size_mm
    centre = np.array([w / 2, h / 2, 0.0])
    eye = centre + [0.0, 0.0, spec.height_mm]
    T = look_at(eye, centre)
    # Tilt about the world x axis (through the eye), then yaw about the vertical.
    tilt = Rotation.from_euler("x", np.deg2rad(spec.tilt_deg))
    yaw = Rotation.from_euler("z", np.deg2rad(spec.yaw_deg))
    R = yaw * tilt * T.rotation
    K = np.array(
        [
            [spec.focal_px, 0, spec.principal_point_px[0]],
            [0, spec.focal_px, spec.principal_point_px[1]],
            [0, 0, 1.0],
        ]
    )
    return SimCamera(
        K,
        np.array(spec.distortion, dtype=float),
        RigidTransform.from_components(eye, R),
        spec.image_size,
        "cam",
    )


def _observe(camera: SimCamera, ids, world, spec: PlaneCellSpec, rng: np.random.Generator):
    image_true = camera.project(world)
    return PlanePoints(
        ids=tuple(ids),
        world_true_mm=world,
        world_cmm_mm=world + rng.normal(0.0, spec.cmm_noise_mm, world.shape) * [1, 1, 1],
        image_true_px=image_true,
        image_px=image_true + rng.normal(0.0, spec.pixel_noise_px, image_true.shape),
    )


def simulate_plane_cell(spec: PlaneCellSpec, rng: np.random.Generator) -> PlaneCell:
    """Simulate a plane cell; the same ``spec`` and seed give the same cell.

    Examples
    --------
    >>> cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(7))
    >>> len(cell.control.ids), len(cell.check.ids)
    (150, 150)
    """
    camera = _camera(spec)
    w, h = spec.plane_size_mm
    xs = np.arange(0.0, w + 1e-9, spec.grid_pitch_mm)
    ys = np.arange(0.0, h + 1e-9, spec.grid_pitch_mm)
    gx, gy = np.meshgrid(xs, ys)
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    grid_ids = [f"G{r:02d}-{c:02d}" for r in range(len(ys)) for c in range(len(xs))]
    check = _random_plate_points(spec, spec.n_check, rng)
    check_ids = [f"C{k:03d}" for k in range(spec.n_check)]
    control = _observe(camera, grid_ids, grid, spec, rng)
    checks = _observe(camera, check_ids, check, spec, rng)
    for pts in (control, checks):
        inside = (pts.image_true_px >= 0) & (pts.image_true_px <= np.array(spec.image_size) - 1)
        if not inside.all():
            raise ValueError("the plate does not fit in the image: change the cell spec")
    return PlaneCell(spec=spec, camera=camera, control=control, check=checks)
