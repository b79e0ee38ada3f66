"""Detection accuracy on rendered boards with known truth (the simulated camera).

Acceptance: chessboard corner RMS error against the truth under 0.05 px on clean renders.
Negative twin: the detector without refinement (its own estimate) misses that bound on the
same renders, so the check can fail.
"""

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from metro.boards.detect import DEFAULT_REFINEMENT, REFINEMENTS, detect_board
from metro.boards.geometry import parse_board
from metro.sim.render import render_board

CHESSBOARD_MAX_RMS_PX = 0.05  # acceptance, clean renders
K = np.array([[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]])
DIST = np.array([-0.2, 0.08, 0.001, -0.0005, 0.0])
# (distance mm, tilt about x, y, z in degrees): frontal to strongly tilted.
POSES = [(600, 0, 0, 3), (700, 20, -15, 10), (800, -30, 10, -5), (900, 10, 35, 20)]


def pose(board, distance_mm, rx, ry, rz) -> RigidTransform:
    R = Rotation.from_euler("xyz", [rx, ry, rz], degrees=True)
    t = np.array([0.0, 0.0, distance_mm]) - R.apply(board.points_mm.mean(axis=0))
    return RigidTransform.from_components(t, R)


_RENDERS: dict = {}


def renders(board, lighting, noise):
    """The rendered views of POSES (cached: renders are deterministic)."""
    key = (board.spec, lighting, noise)
    if key not in _RENDERS:
        _RENDERS[key] = [
            render_board(
                board,
                K,
                DIST,
                (640, 480),
                pose(board, *p),
                np.random.default_rng(k),
                lighting=lighting,
                noise_sigma=noise,
                shot_noise=noise,
            )
            for k, p in enumerate(POSES)
        ]
    return _RENDERS[key]


def corner_errors(board, refinement, lighting, noise):
    errs = []
    for view in renders(board, lighting, noise):
        det = detect_board(board, view.image, refinement=refinement)
        assert det.status == "found", det.summary()
        errs.append(det.image_px - view.true_px)
    return np.vstack(errs)


def rms(e):
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


@pytest.fixture(scope="module")
def chessboard():
    return parse_board("chessboard:9x6:30")


@pytest.mark.slow
@pytest.mark.parametrize("lighting", ["clean", "back"])
def test_chessboard_clean_render_corner_rms(chessboard, lighting):
    e = corner_errors(chessboard, DEFAULT_REFINEMENT, lighting, noise=0.0)
    assert rms(e) < CHESSBOARD_MAX_RMS_PX, rms(e)
    # and unbiased: the mean error is far below the RMS
    assert np.all(np.abs(e.mean(axis=0)) < 0.2 * CHESSBOARD_MAX_RMS_PX)


@pytest.mark.slow
def test_chessboard_without_refinement_misses_bound(chessboard):
    """Negative twin: the same renders, the detector's unrefined corners."""
    assert rms(corner_errors(chessboard, "none", "clean", noise=0.0)) > CHESSBOARD_MAX_RMS_PX


@pytest.mark.slow
def test_default_refinement_is_the_most_accurate(chessboard):
    """The default was chosen by measured error on renders; keep it honest (noisy front light)."""
    measured = {r: rms(corner_errors(chessboard, r, "front", noise=1.5)) for r in REFINEMENTS}
    assert min(measured, key=measured.get) == DEFAULT_REFINEMENT, measured


@pytest.mark.slow
def test_wrong_board_size_not_found(chessboard):
    view = renders(chessboard, "clean", 0.0)[0]
    det = detect_board(parse_board("chessboard:8x6:30"), view.image)
    assert det.status == "not_found" and "8x6" in det.reason
    blank = np.full((480, 640), 128, np.uint8)
    assert detect_board(chessboard, blank).status == "not_found"


@pytest.mark.slow
def test_grid_outliers_drops_a_misplaced_corner(chessboard):
    from metro.boards.detect import grid_outliers

    view = renders(chessboard, "clean", 0.0)[3]  # the most tilted pose
    assert not grid_outliers(view.true_px, 9, 6).any()
    moved = np.array(view.true_px)
    moved[9] += [3.0, -2.0]  # an edge corner, as a detector misplaces it at a board edge
    moved[31] += [0.0, 5.0]  # and an interior one (threshold: 0.15 of the ~25 px square)
    assert np.flatnonzero(grid_outliers(moved, 9, 6)).tolist() == [9, 31]


@pytest.mark.slow
def test_large_image_half_size_search_keeps_accuracy():
    """1920x1080: the grid is found on the half-size image, refined on the full one."""
    import cv2

    from metro.boards.detect import canonical_grid_order, refine_corners_saddle

    board = parse_board("chessboard:9x6:30")
    K_hd = np.array([[1800.0, 0.0, 959.5], [0.0, 1800.0, 539.5], [0.0, 0.0, 1.0]])
    view = render_board(
        board, K_hd, DIST, (1920, 1080), pose(board, 900, -30, 20, 0), np.random.default_rng(1)
    )
    det = detect_board(board, view.image)
    assert det.status == "found"
    # the same refinement started from a full-size search gives the same corners
    ok, c = cv2.findChessboardCornersSB(
        view.image, (9, 6), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    )
    full = refine_corners_saddle(
        view.image, canonical_grid_order(c.reshape(-1, 2).astype(float), 9, 6), (9, 6)
    )
    assert np.abs(det.image_px - full).max() < 1e-3
    assert rms(det.image_px - view.true_px) < CHESSBOARD_MAX_RMS_PX
