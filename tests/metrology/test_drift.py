"""Drift between two plane transforms: known answers on shifted and identical models."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from metro.errors import FitError, InputError
from metro.io.model_json import model_from_dict
from metro.metrology.drift import invert_plane_model, plane_drift

TOL_EXACT_MM = 1e-9  # Newton converges to INVERT_TOL_MM; the shifts are exact otherwise


@pytest.fixture
def plane(results_2d):
    p = results_2d["plane"]
    ctrl = p["control_points"]
    return (
        p["model"],
        np.array([[c["u"], c["v"]] for c in ctrl]),
        np.array([[c["x"], c["y"]] for c in ctrl]),
        p["work_area"],
    )


def _shifted(model_dict: dict, shift_mm) -> dict:
    # a polynomial's constant coefficient moves every mapped point by exactly that much
    d = copy.deepcopy(model_dict)
    d["params"]["coefficients"][0] = (np.array(d["params"]["coefficients"][0]) + shift_mm).tolist()
    return d


def test_inverse_maps_back_to_the_targets(plane):
    model_d, img, ref, _ = plane
    model = model_from_dict(model_d)
    targets = model.apply(img[:20])
    u = invert_plane_model(model, targets, img[:20] + 3.0)  # start 3 px off
    np.testing.assert_allclose(u, img[:20], atol=1e-6)
    assert np.max(np.abs(model.apply(u) - targets)) < TOL_EXACT_MM


@pytest.mark.slow
def test_identical_transforms_have_no_drift(plane):
    model_d, img, ref, area = plane
    m = model_from_dict(model_d)
    d = plane_drift(m, m, img, ref, area)
    assert d["max_mm"] == 0.0 and d["n_points"] > 100


def test_a_shifted_transform_drifts_by_the_shift_everywhere(plane):
    model_d, img, ref, area = plane
    new = model_from_dict(model_d)
    old = model_from_dict(_shifted(model_d, [0.03, -0.04]))
    d = plane_drift(new, old, img, ref, area, pitch_mm=25.0)
    assert abs(d["rms_mm"] - 0.05) < TOL_EXACT_MM and abs(d["max_mm"] - 0.05) < TOL_EXACT_MM
    values = [v for row in d["grid"]["shift_mm"] for v in row if v is not None]
    assert len(values) == d["n_points"] and all(abs(v - 0.05) < TOL_EXACT_MM for v in values)
    # the grid is the work area's, at the pitch asked for
    xs = d["grid"]["x_mm"]
    assert xs[0] == area["x_mm"][0] and xs[1] - xs[0] == 25.0


def test_grid_outside_the_control_hull_is_left_out(plane):
    model_d, img, ref, area = plane
    m = model_from_dict(model_d)
    wide = {"x_mm": [area["x_mm"][0] - 100, area["x_mm"][1] + 100], "y_mm": area["y_mm"]}
    d = plane_drift(m, m, img, ref, wide, pitch_mm=25.0)
    assert d["grid"]["shift_mm"][0][0] is None  # 100 mm outside the plate


def test_non_invertible_model_is_a_fit_error(plane):
    from metro.solvers.plane import LinearModel

    flat = LinearModel(matrix=np.zeros((2, 2)), translation=np.zeros(2))
    with pytest.raises(FitError, match="could not invert the linear model.*singular"):
        invert_plane_model(flat, [[1.0, 1.0]], [[0.0, 0.0]])
    # rank 1: every point maps onto a line; still a FitError, never numpy's LinAlgError
    line = LinearModel(matrix=np.array([[1.0, 2.0], [2.0, 4.0]]), translation=np.zeros(2))
    with pytest.raises(FitError, match="singular"):
        invert_plane_model(line, [[1.0, 1.0]], [[0.0, 0.0]])
    # twin: an invertible model inverts to the exact point
    good = LinearModel(matrix=np.array([[2.0, 0.0], [0.0, 2.0]]), translation=np.zeros(2))
    np.testing.assert_allclose(
        invert_plane_model(good, [[1.0, 1.0]], [[0.0, 0.0]]), [[0.5, 0.5]], atol=1e-9
    )


def test_bad_inputs(plane):
    model_d, img, ref, area = plane
    m = model_from_dict(model_d)
    with pytest.raises(InputError, match="control image points"):
        plane_drift(m, m, img[:5], ref[:6], area)
    with pytest.raises(InputError, match="pitch_mm"):
        plane_drift(m, m, img, ref, area, pitch_mm=0)
