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
FIXED_HALF_WINDOW = 5  # what most code uses: 11 x 11 (Bouguet's toolbox default)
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
            return f"partial ({self.n} of {self.extra.get('n_board', '?')} points)"
        return f"not found: {self.reason}"


def as_gray(image: np.ndarray, name: str = "image") -> np.ndarray:
    """An 8-bit single-channel view of ``image`` (grey or BGR/BGRA, uint8 or uint16)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2 or min(img.shape) < 8:
        raise InputError(f"{name} must be a 2-D grey or 3-channel image, got shape {img.shape}")
    if img.dtype == np.uint16:
        img = (img / 257.0).round().astype(np.uint8)
    elif img.dtype != np.uint8:
        if not np.issubdtype(img.dtype, np.number):
            raise InputError(f"{name} has non-numeric pixels ({img.dtype})")
        lo, hi = float(np.min(img)), float(np.max(img))
        img = np.zeros(img.shape, np.uint8) if hi <= lo else ((img - lo) * (255.0 / (hi - lo))).round().astype(np.uint8)
    return np.ascontiguousarray(img)


def _not_found(board: Board, size, reason: str, method: str) -> Detection:
    return Detection(NOT_FOUND, (), np.zeros((0, 2)), size, reason=reason, method=method, extra={"n_board": board.n_points})


def detect_board(board: Board, image: np.ndarray, *, refinement: str = DEFAULT_REFINEMENT) -> Detection:
    """Detect ``board`` in ``image``.

    Parameters
    ----------
    board : Board
        What to look for.
    image : ndarray, shape (h, w) or (h, w, 3)
        The image (grey or BGR), uint8 or uint16.
    refinement : str
        Chessboard corner refinement, one of :data:`REFINEMENTS`.

    Returns
    -------
    Detection
        Never raises for "board not there": that is a ``not_found`` detection with a reason.
    """
    gray = as_gray(image)
    if refinement not in REFINEMENTS:
        raise InputError(f"refinement {refinement!r} is not one of {', '.join(REFINEMENTS)}")
    if board.kind == "chessboard":
        return _detect_chessboard(board, gray, refinement)
    if board.kind in ("circles", "acircles"):
        return _detect_circles(board, gray)
    if board.kind == "charuco":
        return _detect_charuco(board, gray)
    if board.kind == "dots":
        return _detect_dots(board, gray)
    raise InputError(f"no detector for board kind {board.kind!r}")


# ---------------------------------------------------------------------------------------------
# chessboard
def _detect_chessboard(board: Board, gray: np.ndarray, refinement: str) -> Detection:
    size = (gray.shape[1], gray.shape[0])
    pattern = board.grid_shape
    ok, corners = cv2.findChessboardCornersSB(
        gray, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    )
    method = "findChessboardCornersSB"
    if not ok:
        ok, corners = cv2.findChessboardCorners(
            gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        method = "findChessboardCorners"
    if not ok or corners is None:
        n_found = _count_any_corners(gray)
        why = (
            f"no {pattern[0]}x{pattern[1]} inner-corner grid in the image"
            + (f" (is the board size right? check COLSxROWS counts inner corners)" if n_found else "")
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
    return Detection(FOUND, board.ids, px, size, method=method, extra={"n_board": board.n_points})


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


def refine_corners(gray: np.ndarray, px: np.ndarray, pattern: tuple[int, int], fixed: bool = False) -> np.ndarray:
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
        out[sel] = cv2.cornerSubPix(gray, start[sel].copy(), (int(half), int(half)), (-1, -1), _SUBPIX_CRITERIA)
    out = out.reshape(-1, 2).astype(np.float64)
    moved = np.linalg.norm(out - np.asarray(px, float), axis=1) > w
    out[moved] = np.asarray(px, float)[moved]
    return out


def _half_windows(px: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    spacing = _neighbour_spacing(np.asarray(px, float), *pattern)
    return np.clip(
        np.round(SUBPIX_WINDOW_FRACTION * spacing), SUBPIX_MIN_HALF_WINDOW, SUBPIX_MAX_HALF_WINDOW
    ).astype(int)


def refine_corners_saddle(gray: np.ndarray, px: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Refine chessboard corners as the saddle points of the smoothed image.

    Parameters
    ----------
    gray : ndarray, shape (h, w), uint8
    px : ndarray, shape (rows * cols, 2)
        Corner estimates, px, grid order.
    pattern : (cols, rows)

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
    w = _half_windows(start, pattern)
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
                patch = cv2.getRectSubPix(g, (n, n), (float(pos[0]), float(pos[1]))).astype(np.float64)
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
# circle grids, ChArUco, dots: filled in below
def _detect_circles(board: Board, gray: np.ndarray) -> Detection:
    raise InputError("circle grid detection is not implemented yet")


def _detect_charuco(board: Board, gray: np.ndarray) -> Detection:
    raise InputError("ChArUco detection is not implemented yet")


def _detect_dots(board: Board, gray: np.ndarray) -> Detection:
    raise InputError("dot grid detection is not implemented yet")
