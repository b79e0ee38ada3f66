"""Rendered images of circular targets on a 3-D part, with their true image positions.

Each target is a bright disc (retro-reflective style) of radius ``radius_mm`` on a plane with a
given normal. Its outline is sampled in 3-D, projected with the camera's distortion, and filled
at ``supersample`` times the resolution; area-averaging down to the camera's pixels gives the
anti-aliased image. Pixel (0, 0) is the centre of the top-left pixel throughout.
"""

from __future__ import annotations

import cv2
import numpy as np

from metro.sim.camera import SimCamera

OUTLINE_SAMPLES = 96
BACKGROUND, FOREGROUND = 30.0, 220.0  # grey levels


def _disc_outline(centre_mm: np.ndarray, normal: np.ndarray, radius_mm: float) -> np.ndarray:
    normal = normal / np.linalg.norm(normal)
    a = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    phi = np.linspace(0, 2 * np.pi, OUTLINE_SAMPLES, endpoint=False)
    return centre_mm + radius_mm * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)


def render_targets(
    camera: SimCamera,
    centres_mm: np.ndarray,
    radius_mm: float,
    rng: np.random.Generator,
    normals: np.ndarray | None = None,
    supersample: int = 8,
    noise_grey: float = 2.0,
) -> np.ndarray:
    """Render the targets as one camera sees them; returns a uint8 (height, width) image.

    Parameters
    ----------
    camera : SimCamera
    centres_mm : ndarray, shape (n, 3)
        Target centres, world frame, mm.
    radius_mm : float
        Disc radius, mm.
    rng : np.random.Generator
        Source of the image noise.
    normals : ndarray, shape (n, 3), optional
        Disc normals (default +z: targets on horizontal faces).
    supersample : int
        Rendering scale before area-averaging (anti-aliasing).
    noise_grey : float
        Standard deviation of additive Gaussian image noise, grey levels.
    """
    w, h = camera.image_size
    s = supersample
    image = np.full((h, w), BACKGROUND, dtype=np.float64)
    normals = np.tile([0.0, 0.0, 1.0], (len(centres_mm), 1)) if normals is None else normals
    shift = 4  # cv2.fillPoly fixed-point bits: 1/16 of a high-resolution pixel
    for centre, normal in zip(centres_mm, normals, strict=True):
        px = camera.project(_disc_outline(centre, normal, radius_mm))
        # Render each disc in its own patch: a whole image at s x s would cost s^2 the memory.
        u0, v0 = np.floor(px.min(axis=0)).astype(int) - 2
        u1, v1 = np.ceil(px.max(axis=0)).astype(int) + 2
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w - 1), min(v1, h - 1)
        if u1 < u0 or v1 < v0:
            continue  # outside the image
        patch = np.zeros(((v1 - v0 + 1) * s, (u1 - u0 + 1) * s), dtype=np.float32)
        # camera px -> patch px: the centre of high-res pixel i is at (i + 0.5) / s - 0.5 + u0
        hi = (px - [u0, v0] + 0.5) * s - 0.5
        cv2.fillPoly(
            patch,
            [np.round(hi * (1 << shift)).astype(np.int32)],
            1.0,
            lineType=cv2.LINE_8,
            shift=shift,
        )
        cover = cv2.resize(patch, (u1 - u0 + 1, v1 - v0 + 1), interpolation=cv2.INTER_AREA)
        region = image[v0 : v1 + 1, u0 : u1 + 1]
        np.maximum(region, BACKGROUND + (FOREGROUND - BACKGROUND) * cover, out=region)
    image = image + rng.normal(0.0, noise_grey, image.shape)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def detect_targets(image: np.ndarray, min_area_px: int = 20) -> np.ndarray:
    """Centres (m, 2) px of bright blobs: grey-value-weighted centroids above the background.

    The weight is the grey value minus the threshold (Otsu), so the anti-aliased edge counts in
    proportion to the part of each pixel the disc covers.
    """
    threshold, mask = cv2.threshold(image, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = cv2.dilate(mask, np.ones((3, 3), np.uint8))  # keep the anti-aliased rim
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    weights = np.clip(image.astype(np.float64) - BACKGROUND, 0, None)
    centres = []
    for label in range(1, count):
        if stats[label, cv2.CC_STAT_AREA] < min_area_px:
            continue
        x0, y0, bw, bh = stats[label, :4]
        window = labels[y0 : y0 + bh, x0 : x0 + bw] == label
        wgt = weights[y0 : y0 + bh, x0 : x0 + bw] * window
        ys, xs = np.mgrid[y0 : y0 + bh, x0 : x0 + bw]
        total = wgt.sum()
        centres.append((float((wgt * xs).sum() / total), float((wgt * ys).sum() / total)))
    return np.array(centres).reshape(-1, 2)


def label_by_nearest(
    detected_px: np.ndarray, predicted_px: np.ndarray, max_distance_px: float
) -> np.ndarray:
    """Index into ``predicted_px`` of each detection (-1 when none is within ``max_distance_px``).

    In the simulation the predicted positions are known; a real cell would identify its targets
    by codes or by a coarse pose instead.
    """
    d = np.linalg.norm(detected_px[:, None, :] - predicted_px[None, :, :], axis=2)
    best = np.argmin(d, axis=1)
    return np.where(d[np.arange(len(best)), best] <= max_distance_px, best, -1)
