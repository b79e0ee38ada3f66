"""The ``tsai`` plane model on the simulated cell, against the camera model and the quadratic."""

from __future__ import annotations

import json

import numpy as np
import pytest

from metro.errors import DegenerateInputError, NotInvertibleError
from metro.io.model_json import model_from_dict
from metro.solvers.camera_plane import CameraPlaneModel
from metro.solvers.plane import plane_fitter
from metro.solvers.tsai_plane import TsaiPlaneModel


def check_rms(model, cell) -> float:
    r = np.linalg.norm(model.apply(cell.check.image_px) - cell.check.world_cmm_mm[:, :2], axis=1)
    return float(np.sqrt(np.mean(r**2)))


def test_tsai_stands_with_the_camera_model_far_ahead_of_the_quadratic(plane_cell):
    ctrl = plane_cell.control
    fits = {
        "tsai": plane_fitter("tsai")(ctrl.image_px, ctrl.world_cmm_mm[:, :2]),
        "quadratic": plane_fitter("quadratic")(ctrl.image_px, ctrl.world_cmm_mm[:, :2]),
        # the camera model with the simulated camera's true intrinsics: the best a map can do
        "camera": CameraPlaneModel.fit(
            ctrl.image_px,
            ctrl.world_cmm_mm[:, :2],
            plane_cell.camera.camera_matrix,
            plane_cell.camera.distortion,
        ),
    }
    rms = {name: check_rms(m, plane_cell) for name, m in fits.items()}
    floor = plane_cell.noise_floor_rms_mm()
    # measured (seed 7): tsai 0.0345, camera 0.0344, quadratic 0.298, floor 0.0333 mm
    assert rms["camera"] <= 1.05 * floor
    assert rms["tsai"] <= 1.05 * rms["camera"]
    assert rms["quadratic"] >= 8 * rms["tsai"]
    # Tsai's single kappa1 follows the lens (k1 -0.1, k2 0.02) to the noise floor, and its
    # model is a real camera: x, y of the plane from the back-projected line of sight
    # barrel distortion in Tsai's direction: undistorted = distorted (1 + kappa1 r^2), kappa1 > 0
    assert fits["tsai"].tsai.kappa1 > 0
    assert fits["tsai"].spec == "tsai" and fits["tsai"].n_params == 10


def test_without_its_distortion_tsai_is_no_better_than_the_homography(plane_cell):
    # negative twin: kappa1 = 0 is a pinhole, i.e. a homography; it cannot follow the lens
    ctrl = plane_cell.control
    fit = plane_fitter("tsai")(ctrl.image_px, ctrl.world_cmm_mm[:, :2])
    camera = dict(fit.camera, kappa1=0.0)
    bare = TsaiPlaneModel(camera=camera, offset_mm=fit.offset_mm)
    assert check_rms(bare, plane_cell) > 5 * check_rms(fit, plane_cell)


def test_origin_at_the_target_centre_is_moved_off_it(plane_cell):
    # Tsai needs Ty != 0: a plane frame centred under the camera is offset before calibrating
    ctrl = plane_cell.control
    plane = ctrl.world_cmm_mm[:, :2]
    centred = plane - plane.mean(axis=0)
    fit = plane_fitter("tsai")(ctrl.image_px, centred)
    assert np.abs(fit.offset_mm).min() > 100
    r = np.linalg.norm(fit.apply(ctrl.image_px) - centred, axis=1)
    assert np.sqrt(np.mean(r**2)) < 0.05


def test_round_trip_and_refusals(plane_cell):
    ctrl = plane_cell.control
    fit = plane_fitter("tsai")(ctrl.image_px, ctrl.world_cmm_mm[:, :2])
    again = model_from_dict(json.loads(json.dumps(fit.to_dict())))
    assert again == fit and isinstance(again, TsaiPlaneModel)
    np.testing.assert_array_equal(again.apply(ctrl.image_px[:5]), fit.apply(ctrl.image_px[:5]))
    with pytest.raises(NotInvertibleError, match="tsai"):
        fit.inverse()
    with pytest.raises(DegenerateInputError, match="needs at least 11 points"):
        plane_fitter("tsai")(ctrl.image_px[:10], ctrl.world_cmm_mm[:10, :2])
