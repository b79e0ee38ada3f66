"""Find a board's points in an image, to sub-pixel accuracy (OpenCV).

Images come in as arrays (reading files belongs in :mod:`metro.io`). Every detection says
what happened: ``found`` (every point), ``partial`` (some points, with ids; ChArUco only), or
``not_found`` with the reason.

Chessboard corners
    ``findChessboardCornersSB`` (exhaustive search, accuracy mode), falling back to the classic
    ``findChessboardCorners``; then ``cornerSubPix`` with a window sized to the local square
    size (see :func:`refine_corners`). The default refinement was chosen by its measured error
    on rendered boards with known truth (``tests/boards/test_detect_render.py`` keeps checking
    that choice).
Circle grids
    ``findCirclesGrid`` (symmetric / asymmetric), blob centroids.
ChArUco
    ``cv2.aruco.CharucoDetector``; partial boards accepted.
Dots
    Blob centroids ordered into the grid; the orientation mark fixes the ids.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from metro.boards.geometry import Board
from metro.errors import InputError

__all__ = ["Detection", "detect_board", "refine_corners", "REFINEMENTS", "DEFAULT_REFINEMENT"]

FOUND, PARTIAL, NOT_FOUND = "found", "partial", "not_found"
REFINEMENTS = ("saddle", "subpix", "subpix-fixed", "none")
# Measured on rendered boards with known truth (6 poses, front light, 640x480, k1 = -0.2):
# corner RMS saddle 0.042 px, subpix 0.072, subpix-fixed 0.08, none (SB's own) 0.103.
# tests/boards/test_detect_render.py keeps checking that this default is the most accurate.
DEFAULT_REFINEMENT = "saddle"

# cornerSubPix half-window as a fraction of the distance to the nearest neighbouring corner:
# the window must hold the corner's own two edges and none of its neighbours' (blur widens an
# edge by a couple of px, hence the margin).
SUBPIX_WINDOW_FRACTION = 0.35
SUBPIX_MIN_HALF_WINDOW = 2
SUBPIX_MAX_HALF_WINDOW = 8
CHARUCO_WINDOW_FRACTION = 0.15
FIXED_HALF_WINDOW = 5  # what most code uses: 11 x 11 (Bouguet's toolbox default)
# A corner further than this fraction of the local square size (and this many px) from every
# straight-line prediction by its neighbours is dropped (see grid_outliers).
GRID_OUTLIER_FRACTION = 0.15
GRID_OUTLIER_MIN_PX = 1.5
# Above this many pixels the grid is first searched on the half-size image.
PYRAMID_MIN_PIXELS = 1_200_000
_CLAHE = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8))
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
# Saddle-point fit: the image is smoothed so the corner's neighbourhood is a smooth saddle
# (sigma measured on renders; 0.7-1.5 px differ by < 0.002 px), then fitted by a Gaussian-
# weighted quadratic whose stationary point is the corner.
SADDLE_SMOOTH_SIGMA_PX = 1.0
SADDLE_ITERATIONS = 5
SADDLE_STEP_TOL_PX = 1e-4


@dataclass(frozen=True, eq=False)
class Detection:
    """The result of looking for a board in one image.

    Attributes
    ----------
    status : str
        ``"found"``, ``"partial"`` or ``"not_found"``.
    ids : tuple of str
        Ids of the detected points (board ids).
    image_px : ndarray, shape (n, 2)
        Their positions, px, (0, 0) the centre of the top-left pixel.
    image_size : (int, int)
        (width, height) px.
    reason : str
        Why nothing (or not everything) was found; empty when found.
    method : str
        Detector and refinement used.
    """

    status: str
    ids: tuple[str, ...]
    image_px: np.ndarray
    image_size: tuple[int, int]
    reason: str = ""
    method: str = ""
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        a = np.array(self.image_px, dtype=np.float64, copy=True).reshape(-1, 2)
        a.flags.writeable = False
        object.__setattr__(self, "image_px", a)
        object.__setattr__(self, "ids", tuple(str(i) for i in self.ids))

    @property
    def n(self) -> int:
        return len(self.ids)

    def summary(self) -> str:
        """One line: ``found (54 points)``, ``partial (31 of 48 points)``, ``not found: ...``."""
        if self.status == FOUND:
            return f"found ({self.n} points)"
        if self.status == PARTIAL:
            why = f": {self.reason}" if self.reason else ""
            return f"partial ({self.n} of {self.extra.get('n_board', '?')} points){why}"
        return f"not found: {self.reason}"


def as_gray(image: np.ndarray, name: str = "image") -> np.ndarray:
    """An 8-bit single-channel view of ``image`` (grey or BGR/BGRA, uint8 or uint16)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2:
        raise InputError(f"{name} must be a 2-D grey or 3-channel image, got shape {img.shape}")
    if min(img.shape) < 8:
        raise InputError(
            f"{name} is {img.shape[1]}x{img.shape[0]} px: too small to hold a board "
            "(at least 8 px each way)"
        )
    if img.dtype == np.uint16:
        img = (img / 257.0).round().astype(np.uint8)
    elif img.dtype != np.uint8:
        if not np.issubdtype(img.dtype, np.number):
            raise InputError(f"{name} has non-numeric pixels ({img.dtype})")
        lo, hi = float(np.min(img)), float(np.max(img))
        img = (
            np.zeros(img.shape, np.uint8)
            if hi <= lo
            else ((img - lo) * (255.0 / (hi - lo))).round().astype(np.uint8)
        )
    return np.ascontiguousarray(img)


def _not_found(board: Board, size, reason: str, method: str, **extra) -> Detection:
    return Detection(
        NOT_FOUND,
        (),
        np.zeros((0, 2)),
        size,
        reason=reason,
        method=method,
        extra={"n_board": board.n_points, **extra},
    )


def detect_board(
    board: Board,
    image: np.ndarray,
    *,
    refinement: str = DEFAULT_REFINEMENT,
    source: str | None = None,
) -> Detection:
    """Detect ``board`` in ``image``.

    Parameters
    ----------
    board : Board
        What to look for.
    image : ndarray, shape (h, w) or (h, w, 3)
        The image (grey or BGR), uint8 or uint16.
    refinement : str
        Chessboard corner refinement, one of :data:`REFINEMENTS`; for ChArUco, ``"none"``
        keeps OpenCV's own corners and anything else refines them as saddle points.
    source : str or Path, optional
        The file the image came from: an image that cannot hold a board is refused naming it.

    Returns
    -------
    Detection
        Never raises for "board not there": that is a ``not_found`` detection with a reason.
    """
    try:
        gray = as_gray(image)
    except InputError as exc:
        raise InputError(exc.reason, path=source) from None
    if refinement not in REFINEMENTS:
        raise InputError(f"refinement {refinement!r} is not one of {', '.join(REFINEMENTS)}")
    if board.kind == "chessboard":
        return _detect_chessboard(board, gray, refinement)
    if board.kind in ("circles", "acircles"):
        return _detect_circles(board, gray)
    if board.kind == "charuco":
        return _detect_charuco(board, gray, refine=refinement != "none")
    if board.kind == "dots":
        return _detect_dots(board, gray)
    raise InputError(f"no detector for board kind {board.kind!r}")


# ---------------------------------------------------------------------------------------------
# chessboard
def _detect_chessboard(board: Board, gray: np.ndarray, refinement: str) -> Detection:
    size = (gray.shape[1], gray.shape[0])
    pattern = board.grid_shape
    ok, corners = False, None
    if gray.size > PYRAMID_MIN_PIXELS and refinement != "none":
        # SB's exhaustive search costs ~1 s on a 1920x1080 image; on the half-size image it is
        # ~5x faster, and the refinement on the full image lands on the same corners (measured
        # on 1920x1080 renders: identical RMS to 1e-4 px). Without refinement the half-size
        # estimate would be coarser, so then the full image is searched.
        half = cv2.resize(gray, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
        ok, corners = cv2.findChessboardCornersSB(
            half, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        )
        if ok:
            # pixel centres: full-size u = 2 u_half + 0.5
            corners = corners.astype(np.float64) * 2.0 + 0.5
    method = "findChessboardCornersSB"
    if not ok:
        ok, corners = cv2.findChessboardCornersSB(
            gray, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        )
    if not ok:
        # Uneven light and low contrast defeat SB's checks; local contrast equalisation (only
        # to find the grid: refinement runs on the original image) recovers such views, e.g.
        # Bouguet's Image23, where the classic detector's edge corners are off by ~6 px.
        ok, corners = cv2.findChessboardCornersSB(
            _CLAHE.apply(gray), pattern, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        )
        method = "findChessboardCornersSB(CLAHE)"
    if not ok:
        ok, corners = cv2.findChessboardCorners(
            gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        method = "findChessboardCorners"
    if not ok or corners is None:
        n_found = _count_any_corners(gray)
        why = f"no {pattern[0]}x{pattern[1]} inner-corner grid in the image" + (
            " (is the board size right? check COLSxROWS counts inner corners)" if n_found else ""
        )
        return _not_found(board, size, why, method)
    px = corners.reshape(-1, 2).astype(np.float64)
    px = canonical_grid_order(px, *pattern)
    if refinement == "saddle":
        px = refine_corners_saddle(gray, px, pattern)
        method += "+saddle"
    elif refinement != "none":
        px = refine_corners(gray, px, pattern, fixed=refinement == "subpix-fixed")
        method += f"+cornerSubPix({refinement})"
    refused = wrong_size_reason(board, gray, px)
    if refused is not None:
        return _not_found(board, size, refused[0], method, likely_spec=refused[1])
    bad = grid_outliers(px, *pattern)
    if bad.any():
        keep = ~bad
        n_bad = int(bad.sum())
        return Detection(
            PARTIAL,
            tuple(np.array(board.ids)[keep]),
            px[keep],
            size,
            reason=f"{n_bad} corner(s) off the grid by more than {GRID_OUTLIER_FRACTION:g} of "
            "the square size (occlusion, glare, a board edge) were left out",
            method=method,
            extra={
                "n_board": board.n_points,
                "dropped_ids": [str(i) for i in np.array(board.ids)[bad]],
            },
        )
    return Detection(FOUND, board.ids, px, size, method=method, extra={"n_board": board.n_points})


def wrong_size_reason(
    board: Board, gray: np.ndarray, px: np.ndarray
) -> tuple[str, str | None] | None:
    """Why a detected chessboard grid is not the board the spec names, and the likely spec.

    None when the grid is a chessboard lattice that ends where the image's board does (see
    :mod:`metro.boards.extent`); else ``(reason, likely spec or None)``.
    """
    from metro.boards.extent import chessboard_extent

    cols, rows = board.grid_shape
    extent = chessboard_extent(gray, px, cols, rows)
    if not extent.lattice:
        return (
            f"the {cols}x{rows} corners found skip squares (not one square apart): the "
            "board is not the spec's size (is COLSxROWS the count of inner corners?)",
            None,
        )
    if extent.shape == (cols, rows):
        return None
    big, small = max(extent.shape), min(extent.shape)
    shape = (big, small) if cols >= rows else (small, big)
    likely = f"chessboard:{shape[0]}x{shape[1]}:{board.pitch_mm:g}"
    return (
        f"the board continues beyond {cols}x{rows}: it looks like {likely} "
        "(at least; corners outside the image are not counted)",
        likely,
    )


def grid_outliers(px: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Corners that do not sit where their neighbours along a row or column put them.

    Each corner is predicted from each straight line of two neighbours through it (the
    midpoint of the two on either side, or the extrapolation of the next two inwards); in a
    perspective image with moderate distortion at least one prediction is within a small
    fraction of a square. A corner that no prediction puts within ``GRID_OUTLIER_FRACTION``
    of the local square size (and ``GRID_OUTLIER_MIN_PX``) was misplaced by the detector.

    Returns
    -------
    ndarray of bool, shape (rows * cols,)
    """
    g = np.asarray(px, dtype=np.float64).reshape(rows, cols, 2)
    best = np.full((rows, cols), np.inf)

    def consider(pred: np.ndarray, sl: tuple) -> None:
        d = np.linalg.norm(g[sl] - pred, axis=-1)
        best[sl] = np.minimum(best[sl], d)

    if cols >= 3:
        consider(0.5 * (g[:, :-2] + g[:, 2:]), (slice(None), slice(1, -1)))
        consider(2 * g[:, 1:-1] - g[:, 2:], (slice(None), slice(0, -2)))
        consider(2 * g[:, 1:-1] - g[:, :-2], (slice(None), slice(2, None)))
    if rows >= 3:
        consider(0.5 * (g[:-2] + g[2:]), (slice(1, -1), slice(None)))
        consider(2 * g[1:-1] - g[2:], (slice(0, -2), slice(None)))
        consider(2 * g[1:-1] - g[:-2], (slice(2, None), slice(None)))
    spacing = _neighbour_spacing(g.reshape(-1, 2), cols, rows).reshape(rows, cols)
    tol = np.maximum(GRID_OUTLIER_FRACTION * spacing, GRID_OUTLIER_MIN_PX)
    return (best > tol).reshape(-1)


def _count_any_corners(gray: np.ndarray) -> int:
    """A rough count of corner-like features: tells "wrong size" from "no board at all"."""
    pts = cv2.goodFeaturesToTrack(gray, maxCorners=500, qualityLevel=0.05, minDistance=5)
    return 0 if pts is None else len(pts)


def canonical_grid_order(px: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Reorder a detected (rows x cols, row-major) grid so its ids do not depend on the detector.

    A chessboard looks the same turned by 180 degrees (and a square one by 90), so a detector
    may start its grid at any corner, and may mirror it. Of the orderings that keep the grid's
    shape, pick the one whose board x axis runs to the image right and y axis down (so the
    board's z points away from the camera) with point 0 nearest the image's top-left.
    """
    g = px.reshape(rows, cols, 2)
    candidates = []
    for flip_r in (False, True):
        for flip_c in (False, True):
            h = g[::-1] if flip_r else g
            h = h[:, ::-1] if flip_c else h
            candidates.append(h)
            if rows == cols:
                candidates.append(np.transpose(h, (1, 0, 2)))
    best, best_key = None, None
    for h in candidates:
        x_axis = h[0, -1] - h[0, 0]
        y_axis = h[-1, 0] - h[0, 0]
        right_handed = x_axis[0] * y_axis[1] - x_axis[1] * y_axis[0] > 0  # v points down
        key = (not right_handed, float(h[0, 0].sum()))
        if best_key is None or key < best_key:
            best, best_key = h, key
    return np.ascontiguousarray(best.reshape(-1, 2))


def _neighbour_spacing(px: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Distance (px) from each grid point to its nearest 4-neighbour."""
    g = px.reshape(rows, cols, 2)
    near = np.full((rows, cols), np.inf)
    dx = np.linalg.norm(np.diff(g, axis=1), axis=2)
    dy = np.linalg.norm(np.diff(g, axis=0), axis=2)
    near[:, :-1] = np.minimum(near[:, :-1], dx)
    near[:, 1:] = np.minimum(near[:, 1:], dx)
    near[:-1, :] = np.minimum(near[:-1, :], dy)
    near[1:, :] = np.minimum(near[1:, :], dy)
    return near.reshape(-1)


def refine_corners(
    gray: np.ndarray, px: np.ndarray, pattern: tuple[int, int], fixed: bool = False
) -> np.ndarray:
    """Refine chessboard corners with ``cornerSubPix``.

    Parameters
    ----------
    gray : ndarray, shape (h, w), uint8
    px : ndarray, shape (rows * cols, 2)
        Corner estimates, px, grid order.
    pattern : (cols, rows)
    fixed : bool
        Use the common fixed 11 x 11 window instead of one sized per corner.

    Notes
    -----
    The window half-size is ``SUBPIX_WINDOW_FRACTION`` times the distance to the nearest
    neighbouring corner (clipped to [2, 8] px): a fixed window that suits a near board takes in
    the neighbours' edges on a far or tilted one, and ``cornerSubPix``'s gradient condition
    then pulls the corner off. A refinement that moves a corner by more than
    its own half-window left the window it searched: it converged on something else (a
    neighbouring edge, noise), and the detector's value is kept for that corner.
    """
    start = np.asarray(px, dtype=np.float32).reshape(-1, 1, 2)
    out = start.copy()
    if fixed:
        w = np.full(len(start), FIXED_HALF_WINDOW)
    else:
        w = _half_windows(px, pattern)
    for half in np.unique(w):
        sel = np.flatnonzero(w == half)
        # cornerSubPix refines every corner independently, so one call per window size.
        out[sel] = cv2.cornerSubPix(
            gray, start[sel].copy(), (int(half), int(half)), (-1, -1), _SUBPIX_CRITERIA
        )
    out = out.reshape(-1, 2).astype(np.float64)
    moved = np.linalg.norm(out - np.asarray(px, float), axis=1) > w
    out[moved] = np.asarray(px, float)[moved]
    return out


def _half_windows(px: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    spacing = _neighbour_spacing(np.asarray(px, float), *pattern)
    return np.clip(
        np.round(SUBPIX_WINDOW_FRACTION * spacing), SUBPIX_MIN_HALF_WINDOW, SUBPIX_MAX_HALF_WINDOW
    ).astype(int)


def refine_corners_saddle(
    gray: np.ndarray,
    px: np.ndarray,
    pattern: tuple[int, int] | None,
    half_windows: np.ndarray | None = None,
) -> np.ndarray:
    """Refine chessboard corners as the saddle points of the smoothed image.

    Parameters
    ----------
    gray : ndarray, shape (h, w), uint8
    px : ndarray, shape (rows * cols, 2)
        Corner estimates, px, grid order.
    pattern : (cols, rows) or None
        Grid shape, to size the windows from the neighbour spacing.
    half_windows : ndarray of int, shape (n,), optional
        Window half-sizes (px) instead of those derived from ``pattern``.

    Notes
    -----
    Around an X-junction the smoothed intensity is a saddle surface; a quadratic
    ``f = a x^2 + b xy + c y^2 + d x + e y + g`` fitted by Gaussian-weighted least squares over
    a window sized as in :func:`refine_corners` has its stationary point at the corner. The fit
    is re-centred (bilinear resampling) until the step is below 1e-4 px. A corner whose fit is
    not a saddle (``4ac - b^2 >= 0``) or that leaves its window keeps the detector's value.

    References
    ----------
    L. Lucchese, S. K. Mitra, "Using saddle points for subpixel feature detection in camera
    calibration targets", APCCAS 2002.
    """
    g = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), SADDLE_SMOOTH_SIGMA_PX)
    start = np.asarray(px, dtype=np.float64)
    out = start.copy()
    w = (
        _half_windows(start, pattern)
        if half_windows is None
        else np.asarray(half_windows, dtype=int)
    )
    for half in np.unique(w):
        n = 2 * int(half) + 1
        yy, xx = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
        xx, yy = xx.ravel(), yy.ravel()
        weight = np.exp(-(xx**2 + yy**2) / (2 * (half / 1.5) ** 2))
        design = np.column_stack([xx**2, xx * yy, yy**2, xx, yy, np.ones_like(xx)])
        solve = np.linalg.pinv(design * weight[:, None]) * weight[None, :]  # (6, n*n)
        for k in np.flatnonzero(w == half):
            pos = start[k].copy()
            ok = True
            for _ in range(SADDLE_ITERATIONS):
                patch = cv2.getRectSubPix(g, (n, n), (float(pos[0]), float(pos[1]))).astype(
                    np.float64
                )
                a, b, c, d, e, _ = solve @ patch.ravel()
                det = 4 * a * c - b * b
                if det >= 0:
                    ok = False
                    break
                step = np.linalg.solve([[2 * a, b], [b, 2 * c]], [-d, -e])
                pos += step
                if np.hypot(*step) < SADDLE_STEP_TOL_PX:
                    break
            if ok and np.hypot(*(pos - start[k])) <= half:
                out[k] = pos
    return out


# ---------------------------------------------------------------------------------------------
# circle grids and dots
def _blob_detector(min_diameter_px: float, max_diameter_px: float):
    params = cv2.SimpleBlobDetector_Params()
    params.filterByColor = True
    params.blobColor = 0  # dark print on light paper
    params.filterByArea = True
    params.minArea = float(np.pi / 4 * min_diameter_px**2)
    params.maxArea = float(np.pi / 4 * max_diameter_px**2)
    params.filterByCircularity = True
    params.minCircularity = 0.6  # a tilted circle is an ellipse; 0.6 allows ~65 degrees of tilt
    params.filterByConvexity = True
    params.minConvexity = 0.85
    params.filterByInertia = True
    params.minInertiaRatio = 0.25
    params.minDistBetweenBlobs = max(1.0, 0.5 * min_diameter_px)
    return cv2.SimpleBlobDetector_create(params)


def _blob_sizes(gray: np.ndarray) -> np.ndarray:
    """Diameters (px) of every dark round blob: how big the board's circles are in this image."""
    kps = _blob_detector(3.0, 0.5 * min(gray.shape)).detect(gray)
    return np.array([k.size for k in kps])


# Grey-level centroid geometry, in disk radii: the disk and its blurred rim lie within
# DISK_RIM; the paper is sampled in the ring DISK_RIM..PAPER_RING (clear of the neighbours on
# every board metro prints: the nearest other disk edge is >= 3 radii away).
DISK_RIM = 1.5
PAPER_RING = 1.9


def refine_blob_centroids(
    gray: np.ndarray, px: np.ndarray, radius_px: np.ndarray, iterations: int = 3
) -> np.ndarray:
    """Grey-level centroids of dark disks.

    The weight of a pixel is how much darker it is than the paper, so the partly covered
    pixels on the rim count by their coverage: a sub-pixel estimate of the disk's area
    centroid, unlike the contour moments of a thresholded blob. The paper level is a plane
    fitted to a ring around the disk, so an illumination gradient (a lamp at one side,
    vignetting) does not pull the centroid towards the darker side. Measured on front-lit
    renders (circles:7x5:30): 0.055 px RMS with a constant paper level, 0.033 px with the
    plane; the ring radii (1.5, 1.9) were chosen on the same renders.
    """
    img = gray.astype(np.float64)
    out = np.asarray(px, dtype=np.float64).copy()
    h, w = img.shape
    for k in range(len(out)):
        r = float(radius_px[k])
        half = int(np.ceil(PAPER_RING * r)) + 1
        for _ in range(iterations):
            cx, cy = out[k]
            x0, x1 = int(round(cx)) - half, int(round(cx)) + half + 1
            y0, y1 = int(round(cy)) - half, int(round(cy)) + half + 1
            if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
                break
            win = img[y0:y1, x0:x1]
            yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
            d2 = (xx - cx) ** 2 + (yy - cy) ** 2
            disk = d2 <= (DISK_RIM * r) ** 2
            ring = ~disk & (d2 <= (PAPER_RING * r) ** 2)
            if ring.sum() < 6:
                break
            design = np.column_stack([np.ones(ring.sum()), xx[ring] - cx, yy[ring] - cy])
            coef, *_ = np.linalg.lstsq(design, win[ring], rcond=None)
            paper = coef[0] + coef[1] * (xx - cx) + coef[2] * (yy - cy)
            weight = np.clip(paper - win, 0, None) * disk
            total = weight.sum()
            if total <= 0:
                break
            out[k] = [(weight * xx).sum() / total, (weight * yy).sum() / total]
    return out


def _detect_circles(board: Board, gray: np.ndarray) -> Detection:
    size = (gray.shape[1], gray.shape[0])
    cols, rows = board.grid_shape
    sizes = _blob_sizes(gray)
    method = "findCirclesGrid"
    if len(sizes) < board.n_points:
        return _not_found(
            board,
            size,
            f"{len(sizes)} round dark blobs in the image, the board has {board.n_points}",
            method,
        )
    detector = _blob_detector(0.5 * np.median(sizes), 3.0 * np.max(sizes))
    flags = cv2.CALIB_CB_SYMMETRIC_GRID if board.kind == "circles" else cv2.CALIB_CB_ASYMMETRIC_GRID
    ok, centres = cv2.findCirclesGrid(
        gray, (cols, rows), flags=flags | cv2.CALIB_CB_CLUSTERING, blobDetector=detector
    )
    if not ok:
        ok, centres = cv2.findCirclesGrid(gray, (cols, rows), flags=flags, blobDetector=detector)
    if not ok or centres is None:
        return _not_found(
            board,
            size,
            f"no {cols}x{rows} {board.kind} grid among the {len(sizes)} blobs "
            "(is the board size right?)",
            method,
        )
    px = centres.reshape(-1, 2).astype(np.float64)
    if board.kind == "circles":
        px = canonical_grid_order(px, cols, rows)
        blobs = np.array([k.pt for k in detector.detect(gray)])
        larger = _larger_grid(board, px, blobs)
        if larger is not None:
            return _larger_grid_not_found(board, size, "circle", larger, method)
        spacing = _neighbour_spacing(px, cols, rows)
    else:
        # OpenCV orders an asymmetric grid to match its own layout, which is the board's.
        spacing = _acircles_spacing(px, board)
    radius = 0.5 * (board.feature_mm / board.pitch_mm) * spacing
    px = refine_blob_centroids(gray, px, radius)
    return Detection(
        FOUND,
        board.ids,
        px,
        size,
        method=method + "+grey-centroid",
        extra={"n_board": board.n_points},
    )


def _larger_grid(board: Board, px: np.ndarray, blobs: np.ndarray) -> str | None:
    """The spec of the larger grid the blobs continue ``px`` into, or None.

    ``findCirclesGrid`` happily returns a 6x5 block of a 7x5 board; every id would then be
    wrong. The grid is grown edge by edge while blobs continue it
    (:func:`metro.boards.extent.circle_grid_shape`).
    """
    from metro.boards.extent import circle_grid_shape

    cols, rows = board.grid_shape
    shape = circle_grid_shape(px, cols, rows, blobs)
    if shape == (cols, rows):
        return None
    big, small = max(shape), min(shape)
    c, r = (big, small) if cols >= rows else (small, big)
    rest = board.spec.split(":")[2:]
    return ":".join([board.kind, f"{c}x{r}", *rest])


def _larger_grid_not_found(board: Board, size, what: str, likely: str, method: str) -> Detection:
    cols, rows = board.grid_shape
    return _not_found(
        board,
        size,
        f"the image shows a larger {what} grid than {cols}x{rows}: "
        f"it looks like {likely} (is the board size right?)",
        method,
        likely_spec=likely,
    )


def _acircles_spacing(px: np.ndarray, board: Board) -> np.ndarray:
    """Image distance per board pitch at each point of an asymmetric grid (nearest neighbour)."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(px).query(px, k=2)
    return d[:, 1] / np.sqrt(2.0)  # nearest neighbours are sqrt(2) pitches apart


def _detect_dots(board: Board, gray: np.ndarray) -> Detection:
    size = (gray.shape[1], gray.shape[0])
    cols, rows = board.grid_shape
    method = "dots:blobs+findCirclesGrid"
    kps = _blob_detector(3.0, 0.5 * min(gray.shape)).detect(gray)
    if len(kps) < board.n_points:
        return _not_found(
            board,
            size,
            f"{len(kps)} round dark blobs in the image, the board has {board.n_points} dots",
            method,
        )
    sizes = np.array([k.size for k in kps])
    dot_size = float(np.median(np.sort(sizes)[-board.n_points :]))
    # The mark is half a dot's diameter: split the blobs at 3/4 of the dots' size.
    grid_detector = _blob_detector(0.75 * dot_size, 2.0 * dot_size)
    ok, centres = cv2.findCirclesGrid(
        gray, (cols, rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID, blobDetector=grid_detector
    )
    if not ok or centres is None:
        return _not_found(
            board,
            size,
            f"no {cols}x{rows} dot grid among the {len(kps)} blobs (is the board size right?)",
            method,
        )
    px = canonical_grid_order(centres.reshape(-1, 2).astype(np.float64), cols, rows)
    larger = _larger_grid(board, px, np.array([k.pt for k in grid_detector.detect(gray)]))
    if larger is not None:
        return _larger_grid_not_found(board, size, "dot", larger, method)
    marks = np.array([k.pt for k, s in zip(kps, sizes, strict=True) if s < 0.75 * dot_size])
    if len(marks) == 0:
        return _not_found(
            board, size, "the dot grid was found but not its orientation mark", method
        )
    px = _order_by_mark(px, cols, rows, marks)
    if px is None:
        return _not_found(
            board, size, "no blob sits where the orientation mark should (first cell)", method
        )
    radius = 0.5 * (board.feature_mm / board.pitch_mm) * _neighbour_spacing(px, cols, rows)
    px = refine_blob_centroids(gray, px, radius)
    return Detection(
        FOUND,
        board.ids,
        px,
        size,
        method=method + "+grey-centroid",
        extra={"n_board": board.n_points},
    )


def _order_by_mark(px: np.ndarray, cols: int, rows: int, marks: np.ndarray) -> np.ndarray | None:
    """The grid ordering whose first cell holds the orientation mark (None if no cell does)."""
    g = px.reshape(rows, cols, 2)
    best, best_d = None, np.inf
    for flip_r in (False, True):
        for flip_c in (False, True):
            h = g[::-1] if flip_r else g
            h = h[:, ::-1] if flip_c else h
            for cand in [h, np.transpose(h, (1, 0, 2))] if rows == cols else [h]:
                x_axis, y_axis = cand[0, 1] - cand[0, 0], cand[1, 0] - cand[0, 0]
                if x_axis[0] * y_axis[1] - x_axis[1] * y_axis[0] <= 0:
                    continue  # mirrored: not the printed side
                cell = cand[:2, :2].reshape(-1, 2).mean(axis=0)
                scale = np.linalg.norm(x_axis)
                d = np.min(np.linalg.norm(marks - cell, axis=1)) / scale
                if d < best_d:
                    best, best_d = cand, d
    if best is None or best_d > 0.25:
        return None
    return np.ascontiguousarray(best.reshape(-1, 2))


def projected_circle_bias_px(
    board: Board, camera_matrix, distortion, T_camera_board, n_boundary: int = 256
) -> np.ndarray:
    """Centroid of each projected disk minus the projection of its centre, px, shape (n, 2).

    A circle seen in perspective (and through a distorting lens) is not centred on the image
    of its centre: the near half is magnified more. This is the bias of any centroid-based
    circle detector; subtracting it gives the projection of the centre.

    Parameters
    ----------
    board : Board
        A circles, acircles or dots board (disk diameter ``feature_mm``).
    camera_matrix, distortion : ndarray
        The camera model (OpenCV K and coefficients).
    T_camera_board : RigidTransform
        Board pose.
    n_boundary : int
        Boundary samples per circle; the polygon's area centroid is used (error ~ n^-2).
    """
    if board.kind not in ("circles", "acircles", "dots"):
        raise InputError(f"a {board.kind} board has no circles")
    K = np.asarray(camera_matrix, dtype=np.float64)
    dist = np.asarray(distortion, dtype=np.float64)
    r = 0.5 * board.feature_mm
    t = np.linspace(0.0, 2 * np.pi, n_boundary, endpoint=False)
    ring = np.column_stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)])
    centres = board.points_mm
    pts = (centres[:, None, :] + ring[None, :, :]).reshape(-1, 3)
    cam = T_camera_board.apply(np.vstack([pts, centres]))
    proj, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
    proj = proj.reshape(-1, 2)
    poly = proj[: len(pts)].reshape(len(centres), n_boundary, 2)
    centre_px = proj[len(pts) :]
    x, y = poly[..., 0], poly[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = cross.sum(axis=1) / 2
    cx = ((x + xn) * cross).sum(axis=1) / (6 * area)
    cy = ((y + yn) * cross).sum(axis=1) / (6 * area)
    return np.column_stack([cx, cy]) - centre_px


def correct_circle_centres(
    board: Board, detection: Detection, camera_matrix, distortion, iterations: int = 2
) -> Detection:
    """Remove the perspective/distortion bias from detected circle centres, using a camera model.

    The board pose is estimated from the detected centres (``solvePnP``), the bias of each
    disk at that pose (:func:`projected_circle_bias_px`) is subtracted, and the pose is
    re-estimated from the corrected centres (the bias is smooth in the pose, so two passes
    suffice).
    """
    from scipy.spatial.transform import RigidTransform

    if detection.status == NOT_FOUND:
        return detection
    idx = [board.index()[i] for i in detection.ids]
    obj = board.points_mm[idx]
    K = np.asarray(camera_matrix, dtype=np.float64)
    dist = np.asarray(distortion, dtype=np.float64)
    px = detection.image_px.copy()
    for _ in range(iterations):
        ok, rvec, tvec = cv2.solvePnP(obj, px, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise InputError("could not estimate the board pose to correct the circle centres")
        R, _ = cv2.Rodrigues(rvec)
        T = RigidTransform.from_components(tvec.reshape(3), _rotation(R))
        px = detection.image_px - projected_circle_bias_px(board, K, dist, T)[idx]
    return Detection(
        detection.status,
        detection.ids,
        px,
        detection.image_size,
        detection.reason,
        detection.method + "+bias-corrected",
        dict(detection.extra),
    )


def _rotation(R):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R)


# ---------------------------------------------------------------------------------------------
# ChArUco
def _detect_charuco(board: Board, gray: np.ndarray, refine: bool = True) -> Detection:
    size = (gray.shape[1], gray.shape[0])
    method = "CharucoDetector"
    dic = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, "DICT_" + board.dictionary))
    cv_board = cv2.aruco.CharucoBoard(
        (board.cols, board.rows), board.pitch_mm, board.feature_mm, dic
    )
    detector = cv2.aruco.CharucoDetector(cv_board)
    corners, ids, marker_corners, marker_ids = detector.detectBoard(gray)
    n_markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or len(ids) == 0:
        why = (
            f"{n_markers} ArUco marker(s) of {board.dictionary} seen, "
            "no ChArUco corner interpolated"
        )
        return _not_found(board, size, why, method)
    ids = [str(int(i)) for i in np.asarray(ids).reshape(-1)]
    px = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    if refine and len(px) >= 2:
        # Saddle refinement in a small window: the markers' black borders start ~0.2 squares
        # from each corner. Measured on renders: corner RMS 0.067 px (OpenCV's own
        # cornerSubPix) -> 0.022 px with 0.15 of the corner spacing.
        from scipy.spatial import cKDTree

        spacing = cKDTree(px).query(px, k=2)[0][:, 1]
        half = np.clip(
            np.round(CHARUCO_WINDOW_FRACTION * spacing),
            SUBPIX_MIN_HALF_WINDOW,
            SUBPIX_MAX_HALF_WINDOW,
        )
        px = refine_corners_saddle(gray, px, None, half_windows=half.astype(int))
        method += "+saddle"
    status = FOUND if len(ids) == board.n_points else PARTIAL
    reason = "" if status == FOUND else f"{board.n_points - len(ids)} corner(s) not seen"
    return Detection(
        status,
        tuple(ids),
        px,
        size,
        reason=reason,
        method=method,
        extra={"n_board": board.n_points, "n_markers": n_markers},
    )
