"""The simulated stereo cell: deterministic part, committed CMM file, cameras that see it all."""

from pathlib import Path

import numpy as np

from metro.io.points_csv import read_reference
from metro.sim.stereo_cell import CMM_FILE, cmm_csv_text, stereo_cell

REPO = Path(__file__).resolve().parents[2]


def test_committed_cmm_file_is_what_the_code_generates():
    # Regenerate with:
    # python -c "from metro.sim.stereo_cell import *; open(CMM_FILE,'w').write(cmm_csv_text())"
    assert (REPO / CMM_FILE).read_text() == cmm_csv_text()


def test_cmm_file_reads_back_as_the_truth():
    cell = stereo_cell()
    ref = read_reference(REPO / CMM_FILE)
    assert ref.ids == cell.ids and ref.roles == cell.roles
    np.testing.assert_array_equal(ref.xyz, cell.xyz_mm)  # exact: repr floats
    np.testing.assert_array_equal(ref.sigma, np.full((len(cell.ids), 3), 0.002))


def test_part_is_stepped_with_control_and_check_points_on_every_height():
    cell = stereo_cell()
    heights = np.unique(np.round(cell.xyz_mm[:, 2], -1))
    assert heights.tolist() == [0.0, 30.0, 60.0, 90.0]
    for h in heights:
        on = np.abs(cell.xyz_mm[:, 2] - h) < 1
        roles = {r for r, o in zip(cell.roles, on, strict=True) if o}
        assert roles == {"control", "check"}
    assert cell.role_mask("check").sum() == 48


def test_cameras_see_every_target_inside_the_image_with_mild_distortion():
    cell = stereo_cell()
    assert [c.image_size for c in cell.cameras] == [(1920, 1080), (1280, 720)]
    for cam in cell.cameras:
        px = cam.project(cell.xyz_mm)
        w, h = cam.image_size
        assert px.min() > 50 and (px[:, 0] < w - 50).all() and (px[:, 1] < h - 30).all()
        shift = np.linalg.norm(px - cam.project(cell.xyz_mm, distort=False), axis=1)
        assert 1.0 < shift.max() < 10.0  # mild: a few px, enough that the linear DLT cannot follow
