"""Segmentation: threshold, closing, blobs with their holes (the dissertation's blob analysis).

Polarity comes from the lighting: under back light the parts are dark on a bright plate; under
front light they are brighter than a darker (or textured) background, or coloured on a grey
one. The automatic level: under back light the midpoint of the two classes
(:func:`midpoint_level`); under front light a background model, the lit table's smooth field
across the frame with its texture's spread (:func:`table_field`: a raking or a point lamp
lights the table unevenly by more than the parts differ from it), a part's pixels brighter
than that by ``TABLE_SIGMAS`` (grown by hysteresis into those brighter by
``TABLE_LOW_SIGMAS``), or more colourful than the grey table's noise
(:func:`chroma_threshold`). Thresholds: that automatic level, a fixed one, or local
(adaptive: each pixel against the Gaussian-weighted mean of its neighbourhood). Then a
morphological closing (a 3x3 square, ``closing`` times: the dissertation closes three times)
fills pinholes and specular gaps, and the contours of the blobs are traced with their holes
(the two-level contour hierarchy: outer boundaries and the holes in them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from metro.errors import InputError

__all__ = [
    "Blob",
    "SegmentOptions",
    "find_blobs",
    "foreground",
    "foreground_layers",
    "gray_of",
    "lighting_of",
]

LIGHTINGS = ("auto", "back", "front")
METHODS = ("otsu", "fixed", "adaptive")


@dataclass(frozen=True)
class SegmentOptions:
    """How a frame is segmented.

    Parameters
    ----------
    lighting : str
        ``back``, ``front`` or ``auto`` (back when most of the frame is brighter than Otsu's
        level: a lit plate with parts on it).
    method : str
        ``otsu``, ``fixed`` (``level``) or ``adaptive`` (``block_px``, ``offset``).
    closing : int
        How many 3x3 closings' reach to close by (0: none), done as one closing with a disc of
        that reach (see :func:`_closing_kernel`).
    """

    lighting: str = "auto"
    method: str = "otsu"
    level: int = 128
    block_px: int = 101
    offset: float = 10.0
    closing: int = 3

    def __post_init__(self) -> None:
        if self.lighting not in LIGHTINGS:
            raise InputError(
                f"lighting must be one of {', '.join(LIGHTINGS)}, got {self.lighting!r}"
            )
        if self.method not in METHODS:
            raise InputError(
                f"threshold method must be one of {', '.join(METHODS)}, got {self.method!r}"
            )
        if self.closing < 0:
            raise InputError(f"closing must be >= 0 iterations, got {self.closing}")
        if self.method == "adaptive" and (self.block_px < 3 or self.block_px % 2 == 0):
            raise InputError(f"adaptive block must be an odd number >= 3 px, got {self.block_px}")


@dataclass(frozen=True, eq=False)
class Blob:
    """One connected foreground region: its outer contour and its holes, px (pixel centres)."""

    outer: np.ndarray  # (n, 2) int32, the foreground's boundary pixels
    holes: tuple[np.ndarray, ...]
    touches_border: bool


def gray_of(image: np.ndarray, lighting: str) -> np.ndarray:
    """The channel segmented: grey under back light; under front light the maximum of B, G, R
    (HSV's value), so a saturated blue part is as bright as a yellow one."""
    if image.ndim == 2:
        return image
    if lighting == "front":
        return image.max(axis=2)
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


#: Back light: the lit plate is the brightest thing in the frame, so the frame's 99th percentile
#: is within this factor of its median (metro's back-lit scenes: 1.06); under front light parts
#: and highlights are brighter than the table (a raking lamp's frames: 2.5-3.6).
BACK_LIT_SPREAD = 1.5
#: Back light: the lit plate is exposed bright, its median in the upper half of the 8-bit range
#: (metro's back-lit plates: 228; the front-lit tables: 31-53). Without it an empty front-lit
#: table, one mode and no parts, falls on either side of Otsu's meaningless split.
BACK_LIT_MIN = 128


def lighting_of(gray: np.ndarray) -> str:
    """``back`` when the median pixel is above Otsu's level and at least ``BACK_LIT_MIN`` (a
    bright plate) and the frame has little brighter than its median (its 99th percentile within
    ``BACK_LIT_SPREAD`` of it), else ``front``. (A front-lit table with long shadows has its
    median above Otsu's level too: the split is then between the shadows and the lit table; its
    parts are brighter.)"""
    level, _ = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    sample = gray[::8, ::8]
    median, top = np.percentile(sample, (50, 99))
    back = (
        float(median) > level
        and float(median) >= BACK_LIT_MIN
        and float(top) <= BACK_LIT_SPREAD * float(median)
    )
    return "back" if back else "front"


def midpoint_level(gray: np.ndarray) -> float:
    """Otsu's split of the histogram, then the midpoint of the two classes' medians.

    A blurred edge between a part (level ``a``) and the plate (``b``) crosses ``(a + b) / 2``
    where the true edge is. Otsu's level itself lies nearer the more populous class (the plate)
    and the classes' means are pulled by the edge pixels between them, either of which would
    move every edge by a fraction of a pixel and bias every size; the medians are not.

    A silhouette is near black against the lit plate. When Otsu's dark class is not (its median
    above half the bright one's), the parts are too few pixels to be a class and Otsu split the
    plate's own shading (a lens' vignetting: 197-243 on metro's scenes): the plate is then the
    whole frame's median, the parts the pixels darker than half of it, and with none there is
    no part (a level under every pixel). Otherwise a lone small part was lost in a frame-wide
    blob of the plate's darker edge, and an empty plate was one part cut by the border.
    """
    hist = cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel()
    level, _ = cv2.threshold(gray[::4, ::4], 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    k = int(level) + 1
    low, high = np.cumsum(hist[:k]), np.cumsum(hist[k:])
    if low[-1] == 0 or high[-1] == 0:
        return float(level)
    median_low = float(np.searchsorted(low, low[-1] / 2))
    median_high = float(k + np.searchsorted(high, high[-1] / 2))
    if median_low > median_high / 2:
        total = np.cumsum(hist)
        plate = float(np.searchsorted(total, total[-1] / 2))
        dark = total[: int(plate / 2) + 1]  # the pixels at or below half the plate's level
        if dark[-1] == 0:
            return -1.0
        return (float(np.searchsorted(dark, dark[-1] / 2)) + plate) / 2
    return (median_low + median_high) / 2


#: Under front light a pixel is a part's when it is brighter than the table there by this many of
#: the table's robust standard deviations (of its log level about the lit table's smooth field).
TABLE_SIGMAS = 6.0
#: ... and a part's region is grown from those pixels into the connected ones brighter than the
#: table by this many (a hysteresis threshold: a part lit dimly, its top only a few spreads
#: above the table but with a highlight or a lit face above 6, is found whole; a patch of the
#: table's texture above this level but with no pixel above 6 is not a part). Each region's
#: edge is then where it crosses halfway between the table and the region's mean level,
#: within these two levels (a bright part keeps the high level's edge, as without the growth).
TABLE_LOW_SIGMAS = 4.0
#: The lit table's field: a polynomial of this degree in the image's u, v (the illumination's
#: gradient, a lamp's fall-off and the lens's vignetting are smooth and multiply), fitted to the
#: log of the frame sampled on a grid of this step (px), parts and shadows rejected as outliers.
FIELD_DEGREE = 4
FIELD_STEP = 16
FIELD_CLIP_SIGMAS = 3.0
FIELD_ITERATIONS = 6
#: ... and once more from the samples a fit of this degree keeps, the narrower of the two taken
#: (a raking lamp's field is the sensor's gain and the texture, smooth; a corner covered mostly
#: by shadows and parts pulled the full degree's first fit down there, and in its iterations it
#: had not let go of them: raking tuning seeds 101 and 111).
FIELD_START_DEGREE = 2


def _basis(n: int, size: int, degree: int) -> np.ndarray:
    """Legendre polynomials 0..degree at n sample centres spread evenly over an axis of
    ``size`` px, scaled to [-1, 1] (well conditioned), (n, degree + 1)."""
    x = ((np.arange(n) + 0.5) / n) * 2.0 - 1.0
    return np.polynomial.legendre.legvander(x, degree)


def _mode_and_spread(r: np.ndarray) -> tuple[float, float]:
    """The mode of samples ``r`` and their spread about it, from the half-width at half maximum
    of the histogram's upper side (/ 1.1774 for a Gaussian's sigma).

    Robust both ways: parts (brighter) lie beyond the peak's upper side, shadows (darker)
    in a tail below it; a median or a MAD would be pulled by either.
    """
    lo, hi = np.percentile(r, (0.5, 99.5))
    bins = max(16, min(400, int((hi - lo) / 0.005)))
    hist, edges = np.histogram(r, bins=bins, range=(lo, hi + 1e-9))
    hist = np.convolve(hist, np.ones(5) / 5, mode="same")
    peak = int(np.argmax(hist))
    width = edges[1] - edges[0]
    above = np.nonzero(hist[peak:] < hist[peak] / 2)[0]
    half = (above[0] if above.size else len(hist) - peak) * width
    return float(edges[peak] + width / 2), max(float(half) / 1.1774, width)


def table_field(gray: np.ndarray) -> tuple[np.ndarray, float]:
    """Front light: the lit table's log level at every pixel (float32, the smooth field) and
    the table's spread about it (log units: its texture and the noise).

    The frame is averaged onto a coarse grid (``FIELD_STEP``), a polynomial surface of degree
    ``FIELD_DEGREE`` in u and v fitted to its log by least squares, and samples further than
    ``FIELD_CLIP_SIGMAS`` deviations from it (the parts, brighter; their shadows, darker)
    dropped and the fit repeated; and again from the samples a fit of ``FIELD_START_DEGREE``
    keeps: of the two, the one whose residuals' peak is the narrower. The table is the
    residuals' mode, its spread that of the mode's peak (:func:`_mode_and_spread`). A global
    level cannot hold a table lit by a raking or a point lamp: its brightness changes across
    the frame by more than parts differ from it.
    """
    h, w = gray.shape
    step = FIELD_STEP
    small = cv2.resize(gray, (w // step, h // step), interpolation=cv2.INTER_AREA)
    y = np.log(np.maximum(small.astype(np.float64), 1.0)).ravel()
    bu = _basis(small.shape[1], w, FIELD_DEGREE)
    bv = _basis(small.shape[0], h, FIELD_DEGREE)
    terms = [(i, j) for i in range(FIELD_DEGREE + 1) for j in range(FIELD_DEGREE + 1 - i)]
    a = np.stack([np.outer(bv[:, j], bu[:, i]).ravel() for i, j in terms], axis=1)
    fits = []
    for degrees in ((FIELD_DEGREE,), (FIELD_START_DEGREE, FIELD_DEGREE)):
        # two fits: the full degree's from all samples, and the full degree's from the samples
        # a lower degree's fit keeps (it cannot bend into a corner that only shadows and parts
        # cover); where they differ by more than the table's spread, one has bent, and the lit
        # table's is the one that leaves its residuals' peak the narrower
        keep = np.ones(len(y), bool)
        for degree in degrees:
            part = a[:, [i + j <= degree for i, j in terms]]
            for _ in range(FIELD_ITERATIONS):
                kept = part[keep]  # the normal equations (lstsq's SVD is 100x slower)
                coef = np.linalg.solve(kept.T @ kept, kept.T @ y[keep])
                r = y - part @ coef
                centre, spread = _mode_and_spread(r[keep])
                new = np.abs(r - centre) <= FIELD_CLIP_SIGMAS * spread
                if np.array_equal(new, keep):
                    break
                keep = new
        fits.append((spread, coef))
    (spread_a, coef_a), (spread_b, coef_b) = fits
    bent = float(np.abs(a @ (coef_a - coef_b)).max()) > min(spread_a, spread_b)
    coef = coef_b if bent and spread_b < spread_a else coef_a
    # the field at every pixel, separably: V C U^T
    c = np.zeros((FIELD_DEGREE + 1, FIELD_DEGREE + 1))
    for (i, j), value in zip(terms, coef, strict=True):
        c[j, i] = value
    field_ = (_basis(h, h, FIELD_DEGREE) @ c @ _basis(w, w, FIELD_DEGREE).T).astype(np.float32)
    # the table's level and spread per pixel (the grid averages the pixel noise away): on
    # every 4th pixel
    sample = np.log(np.maximum(gray[::4, ::4].astype(np.float32), 1.0)) - field_[::4, ::4]
    centre, sigma = _mode_and_spread(sample.ravel())
    return field_ + np.float32(centre), max(sigma, 1.0 / 255.0)


_KERNEL = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))


def _closing_kernel(times: int) -> np.ndarray:
    """A disc as wide as ``times`` 3x3 closings reach (2 times + 1 px).

    Closing three times with a 3x3 square (the dissertation's) is one closing with a 7x7
    square, which is not round: it also fills slivers of a round hole where the square cannot
    reach into it (about 2 % of a 5 mm hole's diameter here). A disc closes pinholes and
    specular gaps as wide, and leaves convex outlines and holes rounder than it alone.
    """
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * times + 1, 2 * times + 1))


def chroma_of(image: np.ndarray) -> np.ndarray:
    """A colour image's chroma per pixel, ``max(B, G, R) - min(B, G, R)`` (uint8): about the
    noise on a grey table or metal, high on a painted part even where its face is dim."""
    return cv2.subtract(image.max(axis=2), image.min(axis=2))


#: A grey pixel's chroma is the range of its three channels' noise; the range of three
#: independent normal deviates exceeds this many of their sigma with probability ~1e-6
#: (``6 Phi(-r / sqrt 2)``), and its median is 1.588 sigma.
CHROMA_RANGE_SIGMAS = 7.2
RANGE_MEDIAN_SIGMAS = 1.588
#: ... and a coloured region is grown from those pixels into the connected ones whose chroma
#: exceeds this many sigma (a grey pixel's, with probability ~3e-4): a painted wall in its own
#: shadow, its colour a few noise sigmas strong, is found whole, not in patches.
CHROMA_LOW_SIGMAS = 5.5
CHROMA_LOW_FRACTION = np.float32(CHROMA_LOW_SIGMAS / CHROMA_RANGE_SIGMAS)


def _grown(seeds: np.ndarray, low: np.ndarray) -> np.ndarray:
    """The pixels of ``low`` (bool) 8-connected to a pixel of ``seeds`` (a hysteresis)."""
    n, labels = cv2.connectedComponents((low | seeds).astype(np.uint8), connectivity=8)
    hit = np.zeros(n, bool)
    hit[np.unique(labels[seeds])] = True
    hit[0] = False
    return hit[labels]


def chroma_threshold(chroma: np.ndarray, value: np.ndarray, table: np.ndarray) -> np.ndarray:
    """The grey table's highest credible chroma at each pixel (float32): its channels' noise
    is read noise plus shot noise, ``sigma^2 = a + b v`` at value ``v``, measured on the frame
    itself (the median chroma per value bin, on every 4th pixel where ``table`` says the
    brightness is the table's: coloured parts are a minority there), times
    :data:`CHROMA_RANGE_SIGMAS`. One level for the frame would be too low where the table is
    lit (more shot noise) or too high in its shadows."""
    where = table[::4, ::4]
    c = chroma[::4, ::4][where].astype(np.float64)
    v = value[::4, ::4][where].astype(np.float64)
    edges = np.unique(np.percentile(v, np.linspace(0, 100, 17)))
    which = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2)
    levels, var = [], []
    for k in range(len(edges) - 1):
        inside = which == k
        if inside.sum() >= 100:
            levels.append(float(np.median(v[inside])))
            var.append((float(np.median(c[inside])) / RANGE_MEDIAN_SIGMAS) ** 2)
    if len(levels) >= 2:
        b, a = np.polyfit(levels, var, 1)
    else:
        b, a = 0.0, var[0] if var else 1.0
    a, b = max(float(a), 0.25), max(float(b), 0.0)  # at least a quarter grey level of noise
    sigma = np.sqrt(a + b * value.astype(np.float32))
    return np.float32(CHROMA_RANGE_SIGMAS) * sigma


#: Front light, the table near each pixel (:func:`local_contrast`): the frame's residual about
#: the smooth field, averaged over the table's pixels within this Gaussian reach (px; its
#: texture followed, the parts and shadows left out), else within the wider one; the frame
#: smoothed by LOCAL_SMOOTH_PX first.
LOCAL_SIGMA_PX = 4.0
LOCAL_FILL_PX = 16.0
LOCAL_SMOOTH_PX = 1.0
LOCAL_ITERATIONS = 2


def _normalised_blur(values: np.ndarray, weights: np.ndarray, sigma_px: float):
    num = cv2.GaussianBlur(values * weights, (0, 0), sigma_px)
    den = cv2.GaussianBlur(weights, (0, 0), sigma_px)
    return num, den


def local_contrast(gray: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, float]:
    """Front light: each pixel's contrast against the table beside it, ``g / table - 1``
    (float32, the frame smoothed by ``LOCAL_SMOOTH_PX``), its spread on the table (the noise),
    the frame's log residual about the lit table's field (:func:`table_field`) and that
    field's spread.

    The table's level near a pixel is the field times the mean of the residual over the table's
    pixels within ``LOCAL_SIGMA_PX`` (a normalised convolution; parts, shadows and what is
    found of them left out, twice): its texture is low-frequency, so it is followed, and the
    spread left is the smoothed pixels' noise (a fifth to a third of the texture's on metro's
    scenes)."""
    field_, sigma = table_field(gray)
    residual = np.log(np.maximum(gray, 1).astype(np.float32)) - field_
    smooth = cv2.GaussianBlur(residual, (0, 0), LOCAL_SMOOTH_PX)
    dark = residual < np.float32(-FIELD_CLIP_SIGMAS * sigma)
    exclude = (residual > np.float32(FIELD_CLIP_SIGMAS * sigma)) | dark
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    contrast, spread = smooth, sigma
    for _ in range(LOCAL_ITERATIONS):
        w = (cv2.dilate(exclude.astype(np.uint8), disc) == 0).astype(np.float32)
        num, den = _normalised_blur(residual, w, LOCAL_SIGMA_PX)
        num2, den2 = _normalised_blur(residual, w, LOCAL_FILL_PX)
        table = np.where(den > 0.2, num / np.maximum(den, 1e-6), num2 / np.maximum(den2, 1e-6))
        contrast = np.expm1(smooth - table.astype(np.float32))
        _, spread = _mode_and_spread(contrast[::4, ::4][w[::4, ::4] > 0])
        exclude = (contrast > np.float32(TABLE_LOW_SIGMAS * spread)) | dark
    return contrast, max(spread, 1.0 / 255.0), residual, sigma


#: A part's edge under front light: where its contrast crosses half of the highest contrast
#: within this reach (px) inside it. A step blurred by the optics (sigma ~0.7 px) has risen to
#: 99.8 % of its height 2 px inside its edge, so there it is the face's own level and the half
#: is where the edge is, whatever the face's brightness (a fixed level is low on a bright
#: face's step: its outline grew by up to a pixel, and every size with it).
EDGE_REACH_PX = 2


def _half_step(log_gray: np.ndarray) -> np.ndarray:
    """The log contrast halfway between the table and the brightest pixel within
    ``EDGE_REACH_PX`` (float32, per pixel)."""
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * EDGE_REACH_PX + 1,) * 2)
    top = cv2.dilate(np.expm1(log_gray), reach)
    return np.log1p(np.float32(0.5) * np.maximum(top, 0))


#: A region found only against the table beside it (:func:`_beside_darker_table`) is a part's
#: when it is bounded by an edge: the mean gradient along its outline is beyond this many of the
#: table's own gradient spreads above the table's median gradient (a part's outline is a blurred
#: step, 25 of those spreads on metro's raking frames; the table's texture is smooth, a bump of it
#: standing out against its surroundings 1-4).
EDGE_SIGMAS = 6.0


def _beside_darker_table(inside, beside, labels, seeded, spread, log_gray, sigma, grown):
    """The pixels ``inside`` (bool: above each region's edge level against the lit table's
    field), and in the regions whose table is darker than the field there, those against the
    table beside them instead.

    A part whose own table is darker than the field (the table's texture, a raking lamp's
    gradient the field does not follow) may cross the field's levels nowhere, though it is
    many of the contrast's spreads above the table around it (``beside``: the log of
    :func:`local_contrast`'s contrast): its edge is then where that contrast crosses halfway
    between the table and the region's mean, within ``TABLE_LOW_SIGMAS`` and ``TABLE_SIGMAS`` of
    its spread and no lower than halfway up its own step, as against the field. A region is
    taken so when the field's levels keep less than half of what the contrast's keep, and its
    outline is an edge (:data:`EDGE_SIGMAS`): a bump of the table's texture, excluded from the
    table around it, stands out against it too, but has no step at its edge.
    """
    n = int(labels.max()) + 1
    count = np.bincount(labels.ravel(), minlength=n)
    total = np.bincount(labels.ravel(), weights=beside.ravel(), minlength=n)
    level = np.clip(
        total / np.maximum(count, 1) / 2,
        math.log1p(TABLE_LOW_SIGMAS * spread),
        math.log1p(TABLE_SIGMAS * spread),
    )
    besides = seeded[labels] & (
        beside > np.maximum(level[labels].astype(np.float32), _half_step(beside))
    )
    n_field = np.bincount(labels[seeded[labels] & inside], minlength=n)
    n_beside = np.bincount(labels[besides], minlength=n)
    darker = n_field < n_beside / 2
    darker[0] = False
    if not darker.any():
        return inside
    candidate = (besides & darker[labels]).astype(np.uint8)
    outline = candidate.astype(bool) & (cv2.erode(candidate, _KERNEL) == 0)
    smooth = cv2.GaussianBlur(log_gray, (0, 0), LOCAL_SMOOTH_PX)
    gradient = np.hypot(
        cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    ) / np.float32(8)
    table = (~grown & (log_gray > np.float32(-FIELD_CLIP_SIGMAS * sigma)))[::4, ::4]
    on_table = gradient[::4, ::4][table]
    median = float(np.median(on_table))
    spread_g = 1.4826 * float(np.median(np.abs(on_table - median)))
    sums = np.bincount(labels[outline], weights=gradient[outline], minlength=n)
    edges = np.bincount(labels[outline], minlength=n)
    sharp = sums > (median + EDGE_SIGMAS * spread_g) * edges
    use = darker & sharp & (edges > 0)
    return np.where(use[labels], besides, inside)


#: Front light, parts in a shadow (:func:`in_shadow`): the shadowed table is a region of its
#: own, lit by the ambient alone, and a part in it is brighter than it. Its pixels are smoothed
#: within the shadow over this Gaussian reach (px; the shadowed table is a few grey levels, the
#: noise as large) ...
SHADOW_SMOOTH_PX = 1.5
#: ... away from the lit table by this much (px: a lamp's penumbra, blurred by the optics, rises
#: from the shadow's level to the lit table's over about this reach: its lit side is brighter than
#: the shadow and is no part) ...
SHADOW_PENUMBRA_PX = 5.0
#: ... and the shadowed table's level near a pixel is the highest of its local means within this
#: reach (px): a shadow may have several levels (shadows that overlap), and a part is brighter
#: than each shadow around it, while a lighter shadow is brighter only than a darker one.
SHADOW_REACH_PX = 12
#: ... and a part wider than the local mean's reach is left out of its shadow's table whole where
#: a region above the lowest table within that reach is rimmed by steps above the local mean
#: over more than this share of its outline (a bump of the texture rises smoothly: no step).
RIM_STEPPED = 0.5
#: ... the table and the parts left out of it found again from each other this many times (or
#: until the parts left out stay the same), the table the one without the last parts left out:
#: the table falls as more of a wide part is left out, and more of it then steps above the
#: table. More would find more of a dim part in a shadow's middle (raking tuning seeds, missed:
#: 51 with 2, 43 with 3, 36 with 4, 28 with 8) and lose the rim of one at the shadow's edge,
#: the table there, the part left out, nearer the penumbra's rise (a washer 3 px from the
#: edge: set aside whole with its hole with 3; its hole filled with 4, 8 % of it lost with 8).
SHADOW_ITERATIONS = 3
#: ... and for the regions set aside as the lit table's edge (``in_shadow(aside=True)``'s
#: second) this many: more gave point-lit frames phantoms of the penumbra there, which the
#: joining of bolts' pieces took up (``test_bolts_cut_in_two_by_their_heads_shadow``).
ASIDE_ITERATIONS = 2


def in_shadow(
    gray: np.ndarray,
    log_gray: np.ndarray,
    sigma: float,
    found: np.ndarray,
    painted: np.ndarray | None = None,
    aside: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Front light: the pixels of parts lying in a shadow (bool).

    A part in another's shadow is lit by the ambient alone (a raking lamp's: 0.06 of the lamp),
    a few grey levels above the shadowed table and far below the lit one: the lit table's field
    and the table beside it call it shadow (darker than the field by ``FIELD_CLIP_SIGMAS``). The
    shadow is a region with its own level: its pixels (away from the lit table by the penumbra,
    ``SHADOW_PENUMBRA_PX``) smoothed over ``SHADOW_SMOOTH_PX`` within the shadow, its table the
    mean of those within 6 px (16 px where a part leaves too few), parts found left out
    (``SHADOW_ITERATIONS`` times, the table from the last),
    then the highest such mean within ``SHADOW_REACH_PX``. The noise is the spread of the
    smoothed pixels about their table, measured there. A part's pixels: above that table by
    ``TABLE_SIGMAS`` spreads, grown into the connected ones above ``TABLE_LOW_SIGMAS``, edged
    halfway between the table and the region's mean within those levels; a region whose growth
    over the shadow's pixels (the penumbra too) reaches the lit table is the lit table's edge,
    no part; one touching a ``painted`` pixel (a coloured part's, found by its chroma) is left
    to it. Empty where the frame has no shadow. With ``aside``: also the pixels of the regions
    set aside as the lit table's edge (the same rules but that one): a part in another's
    shadow near that shadow's edge is one of them, and so is the unlit side of a lit part.
    """
    dark = log_gray < np.float32(-FIELD_CLIP_SIGMAS * sigma)
    none = (np.zeros_like(dark), np.zeros_like(dark)) if aside else np.zeros_like(dark)
    if dark.sum() < 100:
        return none
    lit_table = ~dark & ~found
    away = cv2.distanceTransform((~lit_table).astype(np.uint8), cv2.DIST_L2, 5)
    core = dark & (away > np.float32(SHADOW_PENUMBRA_PX))
    g = gray.astype(np.float32)

    def within(values, weights, reach, step=1):
        num, den = values * weights, weights
        if step > 1:  # a wide reach on a coarser grid (the same to a fraction of its reach)
            coarse = (max(1, gray.shape[1] // step), max(1, gray.shape[0] // step))
            num = cv2.resize(num, coarse, interpolation=cv2.INTER_AREA)
            den = cv2.resize(den, coarse, interpolation=cv2.INTER_AREA)
        num = cv2.GaussianBlur(num, (0, 0), reach / step)
        den = cv2.GaussianBlur(den, (0, 0), reach / step)
        if step > 1:
            num = cv2.resize(num, gray.shape[::-1], interpolation=cv2.INTER_LINEAR)
            den = cv2.resize(den, gray.shape[::-1], interpolation=cv2.INTER_LINEAR)
        return num / np.maximum(den, np.float32(1e-6)), den

    smooth, den = within(g, dark.astype(np.float32), SHADOW_SMOOTH_PX)
    if core.sum() < 100:
        return none
    reach = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * SHADOW_REACH_PX + 1,) * 2)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    exclude = np.zeros_like(core)
    for k in range(SHADOW_ITERATIONS + 1):
        w = (core & (cv2.dilate(exclude.astype(np.uint8), disc) == 0)).astype(np.float32)
        if w.sum() < 100:
            return none
        near, den1 = within(smooth, w, 6.0)
        wide, _ = within(smooth, w, LOCAL_FILL_PX, step=4)
        table = np.where(den1 > 0.2, near, wide)
        d = (smooth - table)[::2, ::2][w[::2, ::2] > 0]
        centre = float(np.median(d))
        noise = max(1.4826 * float(np.median(np.abs(d - centre))), 0.05)
        if k <= ASIDE_ITERATIONS:
            edge_table = table, noise
        if k == SHADOW_ITERATIONS:
            break  # the table and its noise without the last exclusion's parts
        # a part's pixels are excluded from its shadow's table where they step above it, and
        # whole where a region above the lowest table within reach is rimmed by such steps: a
        # part wider than the local mean's reach (a washer in a plate's shadow) is left out,
        # not only its rim (its inside, averaged with itself, never stood above its own level);
        # a bump of the texture, its rim a smooth rise, is not
        step = core & (smooth - table > np.float32(TABLE_LOW_SIGMAS * noise))
        above_lowest = core & (smooth - cv2.erode(table, reach) > np.float32(TABLE_SIGMAS * noise))
        m, regions = cv2.connectedComponents(above_lowest.astype(np.uint8), connectivity=8)
        rim = above_lowest & (cv2.erode(above_lowest.astype(np.uint8), _KERNEL) == 0)
        stepped = rim & (cv2.dilate(step.astype(np.uint8), disc) > 0)
        rimmed = np.bincount(regions[stepped], minlength=m) > RIM_STEPPED * np.bincount(
            regions[rim], minlength=m
        )
        rimmed[0] = False
        left_out = step | rimmed[regions]
        if np.array_equal(left_out, exclude):
            break  # the table is the one without these
        exclude = left_out

    def parts_of(table, noise, at_edge):
        above = smooth - cv2.dilate(table, reach)
        seeds = core & (above > np.float32(TABLE_SIGMAS * noise))
        if not seeds.any():
            return np.zeros_like(core)
        # a region grown over the whole shadow (its penumbra too) into the lit table is its edge
        low = dark & (den > 0.3) & (above > np.float32(TABLE_LOW_SIGMAS * noise))
        n, labels = cv2.connectedComponents((low | lit_table).astype(np.uint8), connectivity=8)
        edge_of_lit = np.zeros(n, bool)
        edge_of_lit[np.unique(labels[lit_table])] = True
        region = core & (above > np.float32(TABLE_LOW_SIGMAS * noise))
        edge = edge_of_lit[labels]
        grown = _grown(seeds & (edge if at_edge else ~edge), region)
        n, labels = cv2.connectedComponents(grown.astype(np.uint8), connectivity=8)
        total = np.bincount(labels.ravel(), weights=above.ravel(), minlength=n)
        count = np.bincount(labels.ravel(), minlength=n)
        level = np.clip(
            total / np.maximum(count, 1) / 2, TABLE_LOW_SIGMAS * noise, TABLE_SIGMAS * noise
        )
        inside = grown & (above > level[labels].astype(np.float32))
        if painted is not None and painted.any():
            # a painted part's wall in its own shadow is its colour's (the chroma's growth): a
            # region touching a coloured one is left to it
            n, labels = cv2.connectedComponents(inside.astype(np.uint8), connectivity=8)
            touching = np.zeros(n, bool)
            touching[np.unique(labels[cv2.dilate(painted.astype(np.uint8), _KERNEL) > 0])] = 1
            touching[0] = False
            inside &= ~touching[labels]
        return inside

    inside = parts_of(table, noise, False)
    if not aside:
        return inside
    # the regions at the lit table's edge from the table of ASIDE_ITERATIONS: beside the
    # penumbra a table from more exclusions is nearer its rise (SHADOW_ITERATIONS)
    return inside, parts_of(*edge_table, True) & ~inside


def foreground(
    gray: np.ndarray, lighting: str, options: SegmentOptions, image: np.ndarray | None = None
) -> np.ndarray:
    """The binary foreground (uint8 0/255, parts 255), closed: :func:`foreground_layers`'s
    first."""
    return foreground_layers(gray, lighting, options, image)[0]


def foreground_layers(
    gray: np.ndarray, lighting: str, options: SegmentOptions, image: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """The binary foreground (uint8 0/255, parts 255), closed; and under front light with the
    automatic level, the same with the regions :func:`in_shadow` set aside as the lit table's
    edge added (closed too; else None): a part in another part's shadow near its edge, a part
    a shadow crosses (its shadowed piece beside its lit one), and the unlit sides of lit parts
    are among them (see :func:`metro.robot.vision.locate.locate_parts`, which uses it only
    where the first's blobs are not recognised).

    Front light, automatic level: a pixel brighter than the lit table's field there
    (:func:`table_field`) by ``TABLE_SIGMAS`` spreads (and, connected to those, by
    ``TABLE_LOW_SIGMAS``), or brighter than the table beside it by ``TABLE_SIGMAS`` of that
    contrast's spread (:func:`local_contrast`: the table's texture followed, so the spread is
    the noise's; a part lit dimly, its top a few texture spreads above the table, is found), or
    (given the colour ``image``) more colourful than the grey table's noise allows
    (:func:`chroma_threshold`; grown into the connected pixels above ``CHROMA_LOW_SIGMAS``): a
    painted part's walls, dim at a grazing light, still have its colour. A region's edge:
    where it crosses halfway between the table and the region's mean level, within
    ``TABLE_LOW_SIGMAS`` and ``TABLE_SIGMAS``, and no lower than halfway up its own blurred
    step (:data:`EDGE_REACH_PX`).
    """
    invert = lighting == "back"
    kind = cv2.THRESH_BINARY_INV if invert else cv2.THRESH_BINARY
    more = None
    if gray.dtype != np.uint8:
        gray = cv2.convertScaleAbs(gray, alpha=255.0 / max(float(gray.max()), 1.0))
    if options.method == "adaptive":
        c = options.offset if invert else -options.offset
        mask = cv2.adaptiveThreshold(
            gray, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C, kind, options.block_px, c
        )
    elif options.method == "fixed":
        _, mask = cv2.threshold(gray, options.level, 255, kind)
    else:
        if invert:
            _, mask = cv2.threshold(gray, midpoint_level(gray), 255, kind)
        else:
            contrast, spread, log_gray, sigma = local_contrast(gray)
            bright = log_gray > np.float32(TABLE_SIGMAS * sigma)
            coloured = np.zeros_like(bright)
            if image is not None and image.ndim == 3:
                chroma = chroma_of(image)
                limit = chroma_threshold(chroma, gray, ~bright)
                coloured = _grown(chroma > limit, chroma > limit * CHROMA_LOW_FRACTION)
            # or far enough above the table beside it (its texture followed: a lower level)
            bright |= (contrast > np.float32(TABLE_SIGMAS * spread)) | coloured
            # hysteresis: grown from those into the connected pixels above TABLE_LOW_SIGMAS
            grown = bright | (log_gray > np.float32(TABLE_LOW_SIGMAS * sigma))
            n, labels = cv2.connectedComponents(grown.astype(np.uint8), connectivity=8)
            seeded = np.zeros(n, bool)
            seeded[np.unique(labels[bright])] = True
            seeded[0] = False
            # each region's edge where it crosses halfway between the table and the region's
            # mean level (as the back light's midpoint), between the low and the high level
            total = np.bincount(labels.ravel(), weights=log_gray.ravel(), minlength=n)
            count = np.bincount(labels.ravel(), minlength=n)
            half = total / np.maximum(count, 1) / 2
            level = np.clip(half, TABLE_LOW_SIGMAS * sigma, TABLE_SIGMAS * sigma)
            # and no lower than halfway up its own blurred step (:func:`_half_step`)
            edge_level = np.maximum(level[labels].astype(np.float32), _half_step(log_gray))
            beside = np.log1p(np.maximum(contrast, np.float32(-0.99)))
            inside = _beside_darker_table(
                log_gray > edge_level, beside, labels, seeded, spread, log_gray, sigma, grown
            )
            bright = (seeded[labels] & inside) | (
                coloured & ~(log_gray > np.float32(TABLE_SIGMAS * sigma))
            )
            shadowed, aside = in_shadow(gray, log_gray, sigma, bright, coloured, aside=True)
            bright |= shadowed
            mask = np.where(bright, np.uint8(255), np.uint8(0))
            if aside.any():
                more = np.where(bright | aside, np.uint8(255), np.uint8(0))
    if options.closing:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _closing_kernel(options.closing))
        if more is not None:
            more = cv2.morphologyEx(more, cv2.MORPH_CLOSE, _closing_kernel(options.closing))
    return mask, more


def find_blobs(mask: np.ndarray, min_area_px: float = 4.0) -> list[Blob]:
    """Blobs of a binary mask with their holes (``RETR_CCOMP``: outer boundaries and holes)."""
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    h, w = mask.shape
    hier = hierarchy[0]
    blobs = []
    for i, contour in enumerate(contours):
        if hier[i, 3] != -1:
            continue  # a hole: collected with its parent
        if len(contour) < 3 or cv2.contourArea(contour) < min_area_px:
            continue
        holes = []
        child = hier[i, 2]
        while child != -1:
            if len(contours[child]) >= 3 and cv2.contourArea(contours[child]) >= min_area_px:
                holes.append(contours[child].reshape(-1, 2))
            child = hier[child, 0]
        pts = contour.reshape(-1, 2)
        border = bool(
            pts[:, 0].min() <= 0
            or pts[:, 1].min() <= 0
            or pts[:, 0].max() >= w - 1
            or pts[:, 1].max() >= h - 1
        )
        blobs.append(Blob(pts, tuple(holes), border))
    return blobs


def edge_offset(contour_px: np.ndarray) -> np.ndarray:
    """Move a traced contour (n, 2) from the boundary pixels' centres onto the edge (float px).

    The boundary pixels of a straight edge with unit normal ``(nx, ny)`` (inside pixels with a
    4-neighbour outside) lie between 0 and ``max(|nx|, |ny|)`` px inside it, evenly: on average
    half that. ``findContours`` traces outer boundaries and holes in opposite senses with the
    foreground on the same side of the direction of travel, so one rule moves both away from
    the foreground (outer contours grow, holes shrink). The normal is taken over 2 px either
    side, smoothing the staircase.
    """
    return edge_offsets([contour_px])


def edge_offsets(contours_px: Sequence[np.ndarray]) -> np.ndarray:
    """:func:`edge_offset` of several contours at once, stacked (sum of n, 2) in their order
    (a frame's contours in one pass instead of a few small numpy passes each)."""
    p = np.vstack(contours_px).astype(np.float64)
    sizes = np.array([len(c) for c in contours_px], np.intp)
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    n_of = np.repeat(sizes, sizes)
    i = np.arange(len(p)) - starts  # index within its own contour
    t = p[starts + (i + 2) % n_of] - p[starts + (i - 2) % n_of]  # p[i + 2] - p[i - 2], cyclic
    norm = np.hypot(t[:, 0], t[:, 1])
    norm[norm == 0] = 1.0
    n = np.column_stack([t[:, 1], -t[:, 0]]) / norm[:, None]
    moved = p - n * (0.5 * np.maximum(np.abs(n[:, 0]), np.abs(n[:, 1])))[:, None]
    short = n_of < 5  # too short for a normal: left where traced
    moved[short] = p[short]
    return moved
