import numpy as np

from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell


def test_deterministic_from_seed():
    a = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(1))
    b = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(1))
    c = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(2))
    assert np.array_equal(a.check.image_px, b.check.image_px)
    assert not np.array_equal(a.check.image_px, c.check.image_px)


def test_dissertation_like_geometry():
    cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(0))
    assert len(cell.control.ids) == 15 * 10  # 25 mm grid over 350 x 225 mm
    assert len(cell.check.ids) >= 60
    assert cell.camera.T_world_camera.translation[2] == 620.0
    scale = cell.mm_per_px(cell.check.image_true_px)
    assert 0.2 < scale.mean() < 0.3  # ~ 620 mm / 2500 px


def test_noise_is_what_the_spec_says():
    spec = PlaneCellSpec(n_check=2000)
    cell = simulate_plane_cell(spec, np.random.default_rng(0))
    px = cell.check.image_px - cell.check.image_true_px
    mm = cell.check.world_cmm_mm - cell.check.world_true_mm
    assert abs(px.std() / spec.pixel_noise_px - 1) < 0.05
    assert abs(mm.std() / spec.cmm_noise_mm - 1) < 0.05


def test_truth_projection_round_trip():
    cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(0))
    back = cell.camera.backproject_to_plane(cell.check.image_true_px)
    assert np.abs(back - cell.check.world_true_mm[:, :2]).max() < 1e-9
