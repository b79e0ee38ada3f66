"""Acceptance of the 2-D spine on the simulated dissertation-like cell, and model selection."""

import numpy as np
import pytest

from metro.solvers.plane import plane_fitter
from metro.solvers.select import select_plane_model


def floor_rms_mm(cell):
    """Radial RMS a perfect model shows at check points, from the simulation's noise and scale.

    Per axis a check deviation is the image noise scaled to mm plus the CMM noise of the
    reference point: var = (sigma_px * s)^2 + sigma_cmm^2, s = local mm/px; radial = 2 axes.
    """
    s = cell.mm_per_px(cell.check.image_true_px)
    var = (cell.spec.pixel_noise_px * s) ** 2 + cell.spec.cmm_noise_mm**2
    return float(np.sqrt(np.mean(2 * var)))


def check_rms(model, cell):
    d = model.apply(cell.check.image_px) - cell.check.world_cmm_mm[:, :2]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def control(cell):
    return cell.control.image_px, cell.control.world_cmm_mm[:, :2]


def checks(cell):
    return cell.check.image_px, cell.check.world_cmm_mm[:, :2]


def test_floor_formula_matches_the_true_map(plane_cell):
    """The exact image->plane map of the simulated camera scores the floor (within sampling)."""
    truth = plane_cell.camera.backproject_to_plane(plane_cell.check.image_px)
    d = truth - plane_cell.check.world_cmm_mm[:, :2]
    rms = np.sqrt(np.mean(np.sum(d**2, axis=1)))
    n = len(d)
    assert abs(rms / floor_rms_mm(plane_cell) - 1) < 3 / np.sqrt(4 * n)
    assert floor_rms_mm(plane_cell) == pytest.approx(plane_cell.noise_floor_rms_mm(), rel=1e-12)


def test_quadratic_shows_the_dissertations_order_of_error(plane_cell):
    rms = check_rms(plane_fitter("quadratic")(*control(plane_cell)), plane_cell)
    assert 0.2 < rms < 0.4, rms


def test_auto_reaches_the_noise_floor_on_check_points(plane_cell):
    selection = select_plane_model(*control(plane_cell), *checks(plane_cell))
    floor = floor_rms_mm(plane_cell)
    rms = check_rms(selection.model, plane_cell)
    assert rms <= 1.15 * floor, (selection.best.spec, rms, floor)
    assert rms * 4 <= check_rms(plane_fitter("quadratic")(*control(plane_cell)), plane_cell)
    assert selection.best.score_rms_mm == pytest.approx(rms, rel=1e-12)


def test_auto_by_cross_validation_reaches_the_floor_too(plane_cell):
    selection = select_plane_model(*control(plane_cell))
    assert "5-fold cross-validation" in selection.scored_on
    assert check_rms(selection.model, plane_cell) <= 1.15 * floor_rms_mm(plane_cell)


def test_twin_dissertation_models_cannot_reach_the_floor(plane_cell):
    selection = select_plane_model(*control(plane_cell), *checks(plane_cell),
                                   candidates=("linear", "affine", "quadratic"))
    assert selection.best.spec == "quadratic"
    assert check_rms(selection.model, plane_cell) > 1.15 * floor_rms_mm(plane_cell)


def test_simplest_within_noise_wins(plane_cell):
    selection = select_plane_model(*control(plane_cell), *checks(plane_cell))
    best = selection.best
    assert best.score_rms_mm <= min(c.score_rms_mm for c in selection.candidates) * (1 + selection.margin)
    simpler = [c for c in selection.candidates if c.n_params < best.n_params]
    assert all(c.score_rms_mm > min(x.score_rms_mm for x in selection.candidates) * (1 + selection.margin)
               for c in simpler)


def test_failed_candidates_are_reported_not_fatal():
    rng = np.random.default_rng(0)
    image = rng.uniform(0, 1000, (15, 2))
    selection = select_plane_model(image, image * 0.2 + 3)
    errors = {c.spec: c.error for c in selection.candidates if c.error}
    assert "poly:5" in errors and "needs at least 21 points" in errors["poly:5"]
    assert selection.best.spec == "linear"
