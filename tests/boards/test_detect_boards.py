"""Circle grids, dots and ChArUco on rendered boards: accuracy against the truth, ids, partial
boards, and the projected-circle centroid bias (measured, then corrected with the camera)."""

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from metro.boards.detect import correct_circle_centres, detect_board, projected_circle_bias_px
from metro.boards.geometry import parse_board
from metro.sim.render import render_board

K = np.array([[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]])
DIST = np.array([-0.2, 0.08, 0.001, -0.0005, 0.0])
POSES = [(600, 0, 0, 3), (700, 20, -15, 10), (800, -30, 10, -5), (900, 10, 35, 20)]
# Bounds with ~1.5x margin over what was measured on these renders (clean / front / back RMS
# px): circles 0.028 / 0.033 / 0.030, acircles 0.017 / 0.021 / 0.019, dots 0.020 / 0.023 /
# 0.021, ChArUco 0.022 / 0.026 / 0.023.
_BOUND = {
    "circles:7x5:30": 0.045,
    "acircles:4x11:15": 0.03,
    "dots:7x5:30:12": 0.035,
    "charuco:7x5:30:22": 0.04,
}
MAX_RMS_PX = {
    (spec, light): bound for spec, bound in _BOUND.items() for light in ("clean", "front", "back")
}
BIAS_CORRECTED_MAX_RMS_PX = 0.015  # clean renders, circles, with the true camera


def pose(board, distance_mm, rx, ry, rz) -> RigidTransform:
    R = Rotation.from_euler("xyz", [rx, ry, rz], degrees=True)
    t = np.array([0.0, 0.0, distance_mm]) - R.apply(board.points_mm.mean(axis=0))
    return RigidTransform.from_components(t, R)


_CACHE: dict = {}


def views(spec, lighting):
    if (spec, lighting) not in _CACHE:
        board = parse_board(spec)
        noise = 0.0 if lighting == "clean" else 1.5
        _CACHE[(spec, lighting)] = [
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
    return parse_board(spec), _CACHE[(spec, lighting)]


def errors(board, vs, **kw):
    out = []
    for v in vs:
        det = detect_board(board, v.image, **kw)
        assert det.status == "found", det.summary()
        idx = [board.index()[i] for i in det.ids]
        out.append(det.image_px - v.true_px[idx])
    return np.vstack(out)


def rms(e):
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


@pytest.mark.slow
@pytest.mark.parametrize("spec, lighting", sorted(MAX_RMS_PX))
def test_rendered_board_accuracy(spec, lighting):
    board, vs = views(spec, lighting)
    assert rms(errors(board, vs)) < MAX_RMS_PX[(spec, lighting)]


@pytest.mark.slow
def test_charuco_without_saddle_refinement_is_worse():
    """Negative twin: OpenCV's own ChArUco corners miss the bound on the same renders."""
    board, vs = views("charuco:7x5:30:22", "clean")
    assert rms(errors(board, vs, refinement="none")) > MAX_RMS_PX[("charuco:7x5:30:22", "clean")]


@pytest.mark.slow
def test_charuco_partial_board_keeps_ids():
    board, vs = views("charuco:7x5:30:22", "clean")
    v = vs[0]
    img = np.array(v.image)
    visible_u = v.true_px[:, 0]
    cut = int(np.median(visible_u))
    img[:, cut:] = 120  # the right half of the board is hidden
    det = detect_board(board, img)
    assert det.status == "partial" and 0 < det.n < board.n_points
    assert "partial (" in det.summary()
    idx = [board.index()[i] for i in det.ids]
    assert np.all(v.true_px[idx, 0] < cut)
    assert rms(det.image_px - v.true_px[idx]) < 0.05


@pytest.mark.slow
def test_dots_ids_follow_the_orientation_mark():
    """Turn the board by 180 degrees: the ids must follow the board, not the image."""
    board = parse_board("dots:7x5:30:12")
    T = pose(board, 600, 10, 0, 180)
    v = render_board(
        board,
        K,
        DIST,
        (640, 480),
        T,
        np.random.default_rng(3),
        lighting="clean",
        noise_sigma=0,
        shot_noise=0,
    )
    det = detect_board(board, v.image)
    assert det.status == "found"
    assert rms(det.image_px - v.true_px) < 0.05  # id order matches the truth's, so errors are small


@pytest.mark.slow
@pytest.mark.parametrize("spec", ["circles:7x5:30", "dots:7x5:30:12"])
def test_circle_centroid_bias_measured_and_corrected(spec):
    board, vs = views(spec, "clean")
    raw = errors(board, vs)
    corrected = []
    bias = []
    for v in vs:
        det = detect_board(board, v.image)
        fixed = correct_circle_centres(board, det, K, DIST)
        corrected.append(fixed.image_px - v.true_px)
        bias.append(projected_circle_bias_px(board, K, DIST, v.T_camera_board))
    corrected, bias = np.vstack(corrected), np.vstack(bias)
    # The bias is real at these tilts (~0.02-0.05 px) and it is what the raw centres carry:
    assert rms(bias) > 0.015
    assert rms(raw - bias) < 0.6 * rms(raw)
    # Negative twin: without the correction the bound is missed; with it, it is met.
    assert rms(raw) > BIAS_CORRECTED_MAX_RMS_PX
    assert rms(corrected) < BIAS_CORRECTED_MAX_RMS_PX


def test_bias_is_zero_for_a_frontal_circle_at_the_centre():
    board = parse_board("circles:3x3:30")
    T = RigidTransform.from_components(np.array([-30.0, -30.0, 500.0]), Rotation.identity())
    bias = projected_circle_bias_px(board, K, np.zeros(5), T)
    assert np.abs(bias[4]).max() < 1e-9  # the middle circle, on the optical axis
    assert (
        np.abs(bias).max() < 1e-3
    )  # frontal, no distortion: a circle stays a circle (ellipse-free)


@pytest.mark.slow
def test_wrong_size_circles_not_found():
    board, vs = views("circles:7x5:30", "clean")
    for wrong in ("circles:6x5:30", "circles:7x4:30"):
        det = detect_board(parse_board(wrong), vs[0].image)
        assert det.status == "not_found" and "larger circle grid" in det.reason, det.summary()
        assert det.extra["likely_spec"] == "circles:7x5:30", det.reason
    board, vs = views("dots:7x5:30:12", "clean")
    det = detect_board(parse_board("dots:6x5:30:12"), vs[0].image)
    assert det.status == "not_found", det.summary()
    assert det.extra.get("likely_spec") in (None, "dots:7x5:30:12"), det.reason
