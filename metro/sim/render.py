"""Render a calibration board as seen by a simulated, distorted camera, with the true points.

Each output pixel is the mean of ``supersample``² rays cast through the lens (distortion
inverted exactly per ray) onto the board plane, where the printed pattern is evaluated
analytically (:func:`metro.boards.pattern.ink`) - so edges carry no texture aliasing and the
true point positions are exact projections. Then: illumination (front light with a gradient,
or back light), lens vignetting, a slight Gaussian blur (the lens' point spread), sensor noise
(read noise plus shot noise) and 8-bit quantisation. Every random draw comes from the
``np.random.Generator`` passed in, so a render is deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from scipy.spatial.transform import RigidTransform

from metro.boards.geometry import Board
from metro.boards.pattern import ink, paper_extent_mm
from metro.errors import InputError

if TYPE_CHECKING:
    from metro.sim.camera import SimCamera

#: Pixels beyond the sheet's bounding box (at the pixel centres) that are still sampled.
BOX_MARGIN_PX = 2

__all__ = ["Lighting", "LIGHTINGS", "RenderedView", "pixel_rays", "render_board"]


@dataclass(frozen=True)
class Lighting:
    """Grey levels (0-255 before noise) and their spatial variation.

    Attributes
    ----------
    paper, ink_level, background : float
        Grey level of white paper, of the print, and of what lies beyond the sheet.
    gradient : float
        Relative change of illumination across the image width (a lamp at one side).
    vignetting : float
        Relative fall-off at the image corners (cos^4-like, modelled as 1 - v r^2).
    """

    paper: float
    ink_level: float
    background: float
    gradient: float = 0.0
    vignetting: float = 0.0


LIGHTINGS = {
    # A lamp above and to one side of the cell: moderate contrast, uneven.
    "front": Lighting(paper=190.0, ink_level=35.0, background=80.0, gradient=0.25, vignetting=0.3),
    # A light panel behind a translucent print: high contrast, bright surround, even.
    "back": Lighting(paper=235.0, ink_level=12.0, background=250.0, gradient=0.0, vignetting=0.15),
    # Ideal: for measuring the detectors without the lighting's effect.
    "clean": Lighting(paper=220.0, ink_level=30.0, background=120.0),
}


@dataclass(frozen=True, eq=False)
class RenderedView:
    """A rendered image and the truth behind it.

    Attributes
    ----------
    image : ndarray, shape (h, w), uint8
    ids : tuple of str
        Board point ids, all of them (visible or not).
    true_px : ndarray, shape (n, 2)
        Exact projection of every board point, px ((0, 0) = centre of the top-left pixel).
    visible : ndarray of bool, shape (n,)
        Point projects inside the image, in front of the camera.
    T_camera_board : RigidTransform
        The pose used.
    noise_sigma : float
        Read-noise standard deviation (grey levels) used.
    """

    image: np.ndarray
    ids: tuple[str, ...]
    true_px: np.ndarray
    visible: np.ndarray
    T_camera_board: RigidTransform
    noise_sigma: float


def pixel_rays(
    camera_matrix: np.ndarray, distortion: np.ndarray, image_size: tuple[int, int]
) -> np.ndarray:
    """The undistorted ray (normalised x, y at z = 1) through every pixel centre of a camera,
    with a one-pixel border: shape (height + 2, width + 2, 2), entry [j + 1, i + 1] for pixel
    (i, j).

    The rays depend on the lens only, not on where the board is: compute them once and pass
    them to :func:`render_board` (``rays=``) for every view of the same camera. Inverting the
    distortion is most of a render's cost (0.32 s of 0.9 s at 1920 x 1080).
    """
    width, height = (int(s) for s in image_size)
    K = np.asarray(camera_matrix, dtype=np.float64)
    dist = np.asarray(distortion, dtype=np.float64).reshape(-1)
    gu, gv = np.meshgrid(
        np.arange(-1, width + 1, dtype=np.float64), np.arange(-1, height + 1, dtype=np.float64)
    )
    pts = np.column_stack([gu.reshape(-1), gv.reshape(-1)]).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    xy = cv2.undistortPointsIter(pts, K, dist, None, None, crit)
    return xy.reshape(height + 2, width + 2, 2)


def _rays_to_board(rays: np.ndarray, T_camera_board: RigidTransform):
    """Board-plane (x, y) mm hit by the rays (``pixel_rays``); NaN where they miss."""
    xy = rays.reshape(-1, 2)
    d = np.column_stack([xy, np.ones(len(xy))])
    T_board_camera = T_camera_board.inv()
    R = T_board_camera.rotation.as_matrix()
    origin = T_board_camera.translation  # camera centre in the board frame
    d_b = d @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = -origin[2] / d_b[:, 2]
    hit = origin[None, :2] + lam[:, None] * d_b[:, :2]
    hit[~(lam > 0)] = np.nan
    shape = rays.shape[:2]
    return hit[:, 0].reshape(shape), hit[:, 1].reshape(shape)


def _sheet_rays_to_board(rays: np.ndarray, T_camera_board: RigidTransform, sheet) -> tuple:
    """:func:`_rays_to_board` where the rays can hit the sheet; NaN (a miss) elsewhere.

    The sheet is a rectangle on the board plane: with its four corners in front of the camera
    its image in the normalised (undistorted) plane is a convex quadrilateral, so every ray
    that hits it has x and y within the corners' range. Rays are cast only in the window of the
    grid where that holds, widened by what the sampling reads beyond the hits
    (``BOX_MARGIN_PX`` and the bilinear neighbour): the same numbers there as casting them all.
    """
    x0, y0, x1, y1 = sheet
    corners = T_camera_board.apply([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    if np.any(corners[:, 2] <= 0):  # the sheet reaches behind the camera: cast every ray
        return _rays_to_board(rays, T_camera_board)
    xy = corners[:, :2] / corners[:, 2:]
    (xmin, ymin), (xmax, ymax) = xy.min(axis=0), xy.max(axis=0)
    rx, ry = rays[..., 0], rays[..., 1]
    near = (rx >= xmin) & (rx <= xmax) & (ry >= ymin) & (ry <= ymax)
    rows, cols = np.flatnonzero(near.any(axis=1)), np.flatnonzero(near.any(axis=0))
    gx = np.full(rays.shape[:2], np.nan)
    gy = np.full(rays.shape[:2], np.nan)
    if len(rows):
        pad = BOX_MARGIN_PX + 2
        r0, r1 = max(0, rows[0] - pad), min(rays.shape[0], rows[-1] + pad + 1)
        c0, c1 = max(0, cols[0] - pad), min(rays.shape[1], cols[-1] + pad + 1)
        gx[r0:r1, c0:c1], gy[r0:r1, c0:c1] = _rays_to_board(rays[r0:r1, c0:c1], T_camera_board)
    return gx, gy


def render_board(
    board: Board,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    image_size: tuple[int, int],
    T_camera_board: RigidTransform,
    rng: np.random.Generator,
    *,
    lighting: str | Lighting = "front",
    supersample: int = 4,
    blur_sigma_px: float = 0.5,
    noise_sigma: float = 1.5,
    shot_noise: float = 1.5,
    rays: np.ndarray | None = None,
) -> RenderedView:
    """Render ``board`` at pose ``T_camera_board`` through a camera with OpenCV distortion.

    Parameters
    ----------
    board : Board
    camera_matrix : ndarray, shape (3, 3)
        K, px.
    distortion : ndarray, shape (k,)
        OpenCV coefficients (k1 k2 p1 p2 k3 ...).
    image_size : (int, int)
        (width, height) px.
    T_camera_board : RigidTransform
        Maps board mm to camera mm (camera x right, y down, z forward).
    rng : np.random.Generator
        Source of the sensor noise.
    lighting : str or Lighting
        ``"front"``, ``"back"``, ``"clean"`` or a :class:`Lighting`.
    supersample : int
        Rays per pixel along each axis (anti-aliasing).
    blur_sigma_px : float
        Gaussian point spread, px (0 for none).
    noise_sigma : float
        Read noise, grey levels (standard deviation).
    shot_noise : float
        Shot-noise standard deviation at grey level 255 (its variance grows with the signal).
    rays : ndarray, shape (height + 2, width + 2, 2), optional
        :func:`pixel_rays` of this camera, when several views of it are rendered (the same
        image as without them, bit for bit, for less time).

    Returns
    -------
    RenderedView
    """
    light = LIGHTINGS.get(lighting) if isinstance(lighting, str) else lighting
    if light is None:
        raise InputError(f"lighting {lighting!r} is not one of {', '.join(LIGHTINGS)}")
    if supersample < 1:
        raise InputError(f"supersample must be >= 1, got {supersample}")
    width, height = (int(s) for s in image_size)
    K = np.asarray(camera_matrix, dtype=np.float64)
    dist = np.asarray(distortion, dtype=np.float64).reshape(-1)
    s = int(supersample)
    # Exact ray casting at every pixel centre (plus a one-pixel border); the sub-pixel samples
    # interpolate that map bilinearly. The map (undistortion then a homography) is smooth, so
    # across one pixel the interpolation error is ~1e-5 px, far below what is measured here.
    if rays is None:
        rays = pixel_rays(K, dist, (width, height))
    elif rays.shape != (height + 2, width + 2, 2):
        raise InputError(
            f"rays must have shape {(height + 2, width + 2, 2)} (pixel_rays of a "
            f"{width}x{height} camera), got {rays.shape}"
        )
    x0, y0, x1, y1 = paper_extent_mm(board)
    gx, gy = _sheet_rays_to_board(rays, T_camera_board, (x0, y0, x1, y1))
    # s x s sample centres per pixel, symmetric about the pixel centre: the mean is unbiased.
    offs = (np.arange(s) + 0.5) / s - 0.5
    # Off the sheet every sample is the background: a pixel whose samples all miss the sheet
    # has the background's mean, summed in the same order as below (the same float, bit for
    # bit). Samples are cast only in the sheet's bounding box (where the rays at the pixel
    # centres hit the sheet), widened by BOX_MARGIN_PX: the sheet spans many pixels, so none
    # of its samples lies farther than a pixel from a pixel centre on it.
    outside = 0.0
    for _ in range(s * s):
        outside += light.background
    level = np.full((height, width), outside / (s * s))
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(gx) & (gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1)
    rows, cols = np.flatnonzero(hit.any(axis=1)), np.flatnonzero(hit.any(axis=0))
    if len(rows):  # grid index g is pixel g - 1
        ja, jb = max(0, rows[0] - 1 - BOX_MARGIN_PX), min(height, rows[-1] + BOX_MARGIN_PX)
        ia, ib = max(0, cols[0] - 1 - BOX_MARGIN_PX), min(width, cols[-1] + BOX_MARGIN_PX)
        h, w = jb - ja, ib - ia
        box_x, box_y = gx[ja : jb + 2, ia : ib + 2], gy[ja : jb + 2, ia : ib + 2]
        box = np.zeros((h, w))
        for ov in offs:
            j0, fy = (1, ov) if ov >= 0 else (0, 1.0 + ov)
            for ou in offs:
                i0, fx = (1, ou) if ou >= 0 else (0, 1.0 + ou)

                def sample(grid, i0=i0, j0=j0, fx=fx, fy=fy):
                    top = (1 - fx) * grid[j0 : j0 + h, i0 : i0 + w] + fx * grid[
                        j0 : j0 + h, i0 + 1 : i0 + 1 + w
                    ]
                    bot = (1 - fx) * grid[j0 + 1 : j0 + 1 + h, i0 : i0 + w] + fx * grid[
                        j0 + 1 : j0 + 1 + h, i0 + 1 : i0 + 1 + w
                    ]
                    return (1 - fy) * top + fy * bot

                bx, by = sample(box_x), sample(box_y)
                with np.errstate(invalid="ignore"):
                    on_paper = np.isfinite(bx) & (bx >= x0) & (bx < x1) & (by >= y0) & (by < y1)
                cover = np.zeros(bx.shape)
                cover[on_paper] = ink(board, bx[on_paper], by[on_paper])
                box += np.where(
                    on_paper,
                    light.paper + (light.ink_level - light.paper) * cover,
                    light.background,
                )
        level[ja:jb, ia:ib] = box / (s * s)

    u = np.arange(width) - (width - 1) / 2
    v = np.arange(height) - (height - 1) / 2
    gu, gv = np.meshgrid(u, v)
    r2 = (gu**2 + gv**2) / ((width / 2) ** 2 + (height / 2) ** 2)
    gain = (1.0 - light.vignetting * r2) * (1.0 + light.gradient * gu / width)
    level = level * gain
    if blur_sigma_px > 0:
        level = cv2.GaussianBlur(level, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    noisy = level + rng.normal(0.0, 1.0, level.shape) * np.sqrt(
        noise_sigma**2 + shot_noise**2 * np.maximum(level, 0.0) / 255.0
    )
    image = np.clip(np.round(noisy), 0, 255).astype(np.uint8)

    pts_cam = T_camera_board.apply(board.points_mm)
    in_front = pts_cam[:, 2] > 0
    true_px = np.full((board.n_points, 2), np.nan)
    if in_front.any():
        proj, _ = cv2.projectPoints(
            pts_cam[in_front].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist
        )
        true_px[in_front] = proj.reshape(-1, 2)
    inside = in_front & np.all(np.isfinite(true_px), axis=1)
    inside[inside] = (
        (true_px[inside, 0] >= -0.5)
        & (true_px[inside, 0] <= width - 0.5)
        & (true_px[inside, 1] >= -0.5)
        & (true_px[inside, 1] <= height - 0.5)
    )
    image.flags.writeable = False
    true_px.flags.writeable = False
    return RenderedView(image, board.ids, true_px, inside, T_camera_board, float(noise_sigma))


def render_board_seen_by(
    board: Board,
    camera: SimCamera,
    T_world_board: RigidTransform,
    rng: np.random.Generator,
    **kwargs: Any,
) -> RenderedView:
    """Render a board placed in the world (e.g. on a cell's work plane) as ``camera`` sees it.

    Parameters
    ----------
    board : Board
    camera : metro.sim.camera.SimCamera
        Intrinsics, distortion, image size and pose ``T_world_camera``.
    T_world_board : RigidTransform
        Where the board lies: board mm -> world mm. The board's z points into the board (see
        :mod:`metro.boards.geometry`), so a board lying face up on a plane whose z points up
        is turned 180 degrees about x.
    rng : np.random.Generator
    **kwargs
        Passed to :func:`render_board` (lighting, noise, blur, supersampling).
    """
    T_camera_board = camera.T_world_camera.inv() * T_world_board
    return render_board(
        board,
        camera.camera_matrix,
        camera.distortion,
        camera.image_size,
        T_camera_board,
        rng,
        **kwargs,
    )
