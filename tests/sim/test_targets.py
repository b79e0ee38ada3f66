"""Rendered target images: detected centres match the truth; the whole 3-D job from images."""

import numpy as np
import pytest

from metro.points import PointSet
from metro.sim.stereo_cell import stereo_cell
from metro.sim.targets import detect_targets, label_by_nearest, render_targets
from metro.solvers.dlt import DLTCamera
from metro.stereo.triangulate import triangulate

RADIUS_MM = 3.0
# Bounds stated after a first run (RMS 0.017 px, max 0.039 px): the centroid of a projected disc
# is not exactly the projected centre (perspective and distortion bias, ~0.01 px here) and the
# image noise adds a little.
MAX_DETECTION_ERROR_PX = 0.06
RMS_DETECTION_ERROR_PX = 0.03
END_TO_END_RMS_MM = 0.01


@pytest.fixture(scope="module")
def cell():
    return stereo_cell()


@pytest.fixture(scope="module")
def detections(cell):
    out = []
    for k, cam in enumerate(cell.cameras):
        image = render_targets(cam, cell.xyz_mm, RADIUS_MM, np.random.default_rng(k))
        assert image.shape == (cam.image_size[1], cam.image_size[0]) and image.dtype == np.uint8
        truth = cam.project(cell.xyz_mm)
        found = detect_targets(image)
        label = label_by_nearest(found, truth, max_distance_px=5.0)
        assert len(found) == len(cell.ids) and sorted(label) == list(range(len(cell.ids)))
        ordered = np.empty_like(truth)
        ordered[label] = found
        out.append((ordered, truth))
    return out


def test_detected_centres_match_the_projected_truth(detections):
    for found, truth in detections:
        err = np.linalg.norm(found - truth, axis=1)
        assert err.max() < MAX_DETECTION_ERROR_PX
        assert np.sqrt(np.mean(err**2)) < RMS_DETECTION_ERROR_PX
        # Negative twin: a half-pixel origin error (pixel corner instead of centre) is caught.
        assert np.linalg.norm(found - (truth + 0.5), axis=1).min() > MAX_DETECTION_ERROR_PX


def test_from_rendered_images_to_triangulated_check_points(cell, detections):
    control, check = cell.role_mask("control"), cell.role_mask("check")
    ids = np.array(cell.ids)

    def check_rms(refine):
        cams = [
            DLTCamera.fit(found[control], cell.xyz_mm[control], cam.image_size, refine=refine)
            for (found, _), cam in zip(detections, cell.cameras, strict=True)
        ]
        tri = triangulate(cams, [PointSet(ids[check], found[check]) for found, _ in detections])
        return np.sqrt(np.mean(np.sum((tri.xyz_mm - cell.xyz_mm[check]) ** 2, axis=1)))

    assert check_rms("distortion") < END_TO_END_RMS_MM
    assert check_rms("none") > END_TO_END_RMS_MM  # negative twin: no distortion model
