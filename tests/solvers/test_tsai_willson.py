"""Tsai's calibration on Reg Willson's sample data (v3.0b3), with his camera constants.

The data (``../shared/data/tsai-willson``, see its SOURCE.md) are read in place. His printed
parameters for the non-coplanar data are the sample output ``ncc_cpcc.dat`` that ships beside
them in his distribution (GitHub cnr-isti-vclab/meshlab,
unsupported/plugins_unsupported/external/tsai-30b3/ncc_cpcc.dat, commit 3737a0a9): Cx, Cy, sx
moved from their start, so it is the fully optimised calibration. No coplanar output ships.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import least_squares

from metro.solvers.tsai import TsaiModel, TsaiSensor, rpy_angles, rpy_matrix
from tests.conftest import shared_data
from tests.solvers.test_tsai import assert_statistics_equal, willson_statistics

pytestmark = pytest.mark.realdata

# ncc_cpcc.dat: Cx, Cy, sx, f, kappa1, Tx, Ty, Tz, Rx, Ry, Rz (his dump order, after the
# constants Ncx Nfx dx dy dpx dpy = 576 576 0.023 0.023 0.023 0.023).
WILLSON_NCC_FULL = dict(
    Cx=262.41093943,
    Cy=212.45332863,
    sx=1.0001750178,
    f_mm=69.974574039,
    kappa1=-6.0670974902e-04,
    T=(-100.26888844, -85.323234810, 1999.7618730),
    rpy=(0.52348854202, 0.017487199438, 0.035000242904),
)
SENSOR = TsaiSensor.photometrics_star_i()


def load(name):
    d = np.loadtxt(shared_data("tsai-willson") / name)
    return d[:, 3:], d[:, :3]


def willson_model(fitted: TsaiModel) -> TsaiModel:
    w = dict(WILLSON_NCC_FULL)
    R = rpy_matrix(w.pop("rpy"))
    return dataclasses.replace(fitted, **{**w, "T": np.array(w["T"])}, R=R, fit_info=None)


def sensor_objective(image, world, dp=0.023):
    """Willson's objective, written out again: residuals for (Rx Ry Rz Tx Ty Tz k1 f sx Cx Cy)."""

    def residual(p):
        rx, ry, rz, tx, ty, tz, k, f, sx, cx, cy = p
        pc = world @ rpy_matrix([rx, ry, rz]).T + [tx, ty, tz]
        xd, yd = dp * (image[:, 0] - cx) / sx, dp * (image[:, 1] - cy)
        g = 1 + k * (xd**2 + yd**2)
        return np.concatenate([f * pc[:, 0] / pc[:, 2] - xd * g, f * pc[:, 1] / pc[:, 2] - yd * g])

    return residual


def vector(m: TsaiModel) -> np.ndarray:
    return np.concatenate([m.rpy_rad, m.T, [m.kappa1, m.f_mm, m.sx, m.Cx, m.Cy]])


def test_statistics_of_willsons_parameters_follow_his_definitions():
    image, world = load("ncc_cd.dat")
    his = willson_model(TsaiModel.fit(image, world, SENSOR, optimise="full"))
    expected = willson_statistics(his, image, world)
    assert_statistics_equal(his.error_statistics(image, world), expected)
    # the figures (his definitions, his parameters, his data)
    assert expected["distorted_image_plane_px"]["mean"] == pytest.approx(0.079657, abs=1e-6)
    assert expected["object_space_mm"]["mean"] == pytest.approx(0.053611, abs=1e-6)
    assert expected["normalized_calibration_error"]["mean"] == pytest.approx(0.193568, abs=1e-6)


def test_full_fit_reaches_the_minimum_willson_stops_short_of():
    image, world = load("ncc_cd.dat")
    ours = TsaiModel.fit(image, world, SENSOR, optimise="full", objective="sensor")
    his = willson_model(ours)
    obj_ours, obj_his = ours.objective_value(image, world), his.objective_value(image, world)
    # independent: the objective written again, minimised by scipy (trf) from his parameters
    sol = least_squares(
        sensor_objective(image, world),
        vector(his),
        method="trf",
        x_scale="jac",
        ftol=1e-15,
        xtol=1e-15,
        gtol=1e-15,
    )
    assert np.sum(sol.fun**2) == pytest.approx(obj_ours, rel=1e-9)
    diff = vector(ours) - sol.x
    assert np.abs(diff[[0, 1, 2, 6, 8]]).max() < 1e-8  # angles rad, kappa1, sx
    assert np.abs(diff[[3, 4, 5, 7]]).max() < 1e-3  # Tx Ty Tz f, mm (the flat f-Tz valley)
    assert np.abs(diff[9:]).max() < 1e-4  # Cx Cy, px
    # his printed parameters are 0.054 % above the minimum, f 0.099 mm and Tz 2.9 mm along it
    assert obj_his / obj_ours - 1 == pytest.approx(5.42e-4, rel=0.01)
    assert his.f_mm - ours.f_mm == pytest.approx(0.0988, abs=5e-4)
    assert his.T[2] - ours.T[2] == pytest.approx(2.915, abs=0.01)


@pytest.mark.parametrize("name", ["cc_cd.dat", "ncc_cd.dat"])
def test_basic_fit_reaches_its_minimum(name):
    image, world = load(name)
    ours = TsaiModel.fit(image, world, SENSOR, optimise="basic")
    fixed = vector(ours)
    residual = sensor_objective(image, world)

    def three(p):  # f, Tz, kappa1 free; everything else as the closed form left it
        q = fixed.copy()
        q[[7, 5, 6]] = p
        return residual(q)

    sol = least_squares(
        three,
        [ours.f_mm * 1.1, ours.T[2] * 1.1, 0.0],
        method="trf",
        x_scale="jac",
        ftol=1e-15,
        xtol=1e-15,
        gtol=1e-15,
    )
    assert np.sum(sol.fun**2) == pytest.approx(ours.objective_value(image, world), rel=1e-10)
    np.testing.assert_allclose(sol.x, [ours.f_mm, ours.T[2], ours.kappa1], rtol=1e-7)
    assert ours.Cx == SENSOR.Cx and ours.Cy == SENSOR.Cy  # basic holds the centre


def test_coplanar_full_fit_reaches_the_minimum():
    image, world = load("cc_cd.dat")
    ours = TsaiModel.fit(image, world, SENSOR, optimise="full")
    assert ours.coplanar and ours.sx == 1.0  # sx cannot be estimated from a plane
    residual = sensor_objective(image, world)
    free = [0, 1, 2, 3, 4, 5, 6, 7, 9, 10]

    def coplanar(p):
        q = np.ones(11)
        q[free] = p
        return residual(q)

    start = vector(ours)[free] * np.array([1.02, 0.9, 1.0, 1.02, 1.02, 0.97, 0.9, 0.97, 1.01, 1.01])
    sol = least_squares(
        coplanar,
        start,
        method="trf",
        x_scale="jac",
        ftol=1e-15,
        xtol=1e-15,
        gtol=1e-15,
        max_nfev=20000,
    )
    assert np.sum(sol.fun**2) == pytest.approx(ours.objective_value(image, world), rel=1e-8)
    np.testing.assert_allclose(sol.x[[7, 8, 9]], [ours.f_mm, ours.Cx, ours.Cy], rtol=1e-6)


def test_a_perturbed_model_is_not_the_minimum():
    # negative twin of the minimum checks
    image, world = load("ncc_cd.dat")
    ours = TsaiModel.fit(image, world, SENSOR, optimise="full")
    worse = dataclasses.replace(ours, f_mm=ours.f_mm * 1.0001)
    assert worse.objective_value(image, world) > ours.objective_value(image, world) * 1.0001


def test_pixel_objective_lowers_the_reprojection_error():
    image, world = load("ncc_cd.dat")
    sensor = TsaiModel.fit(image, world, SENSOR, optimise="full", objective="sensor")
    pixel = TsaiModel.fit(image, world, SENSOR, optimise="full", objective="pixel")
    assert pixel.objective == "pixel"
    assert np.sum(pixel.residuals_px(image, world) ** 2) < np.sum(
        sensor.residuals_px(image, world) ** 2
    )
    assert pixel.objective_value(image, world) == pytest.approx(
        pixel.fit_info.extra["objective_value"], rel=1e-12
    )
    np.testing.assert_allclose(rpy_angles(pixel.R), rpy_angles(sensor.R), atol=1e-4)
