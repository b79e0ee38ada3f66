"""The board renderer: deterministic, truth consistent with the camera, lighting variants."""

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from metro.boards.geometry import parse_board
from metro.errors import InputError
from metro.sim.camera import SimCamera
from metro.sim.render import render_board

K = np.array([[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]])
DIST = np.array([-0.2, 0.08, 0.001, -0.0005, 0.0])
BOARD = parse_board("chessboard:9x6:30")
T = RigidTransform.from_components(
    np.array([-120.0, -75.0, 600.0]), Rotation.from_euler("x", 15, degrees=True)
)


def render(seed=0, **kw):
    return render_board(BOARD, K, DIST, (640, 480), T, np.random.default_rng(seed), **kw)


@pytest.mark.slow
def test_deterministic_from_generator():
    a, b, c = render(1), render(1), render(2)
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)


@pytest.mark.slow
def test_truth_is_the_sim_camera_projection():
    cam = SimCamera(K, DIST, RigidTransform.identity(), (640, 480))
    v = render()
    np.testing.assert_allclose(v.true_px, cam.project(T.apply(BOARD.points_mm)), atol=1e-9)
    assert v.visible.all()


@pytest.mark.slow
def test_noise_level_matches_request():
    clean = render(noise_sigma=0.0, shot_noise=0.0, lighting="clean").image.astype(float)
    noisy = render(noise_sigma=3.0, shot_noise=0.0, lighting="clean").image.astype(float)
    diff = (noisy - clean)[100:380, 100:540]
    assert abs(diff.std() - 3.0) < 0.15  # 8-bit rounding adds 1/12 in variance


@pytest.mark.slow
def test_lighting_variants_differ_as_described():
    front = render(lighting="front", noise_sigma=0, shot_noise=0).image.astype(float)
    back = render(lighting="back", noise_sigma=0, shot_noise=0).image.astype(float)
    # back light: bright surround, higher contrast
    assert back[0:20, 0:20].mean() > 200 > front[0:20, 0:20].mean()
    assert np.ptp(back) > np.ptp(front)
    # front light: vignetting darkens the corners relative to the centre of the paper
    assert front[5, 5] < front[240, 60]


@pytest.mark.slow
def test_supersampling_antialiases_edges():
    hard = render(
        supersample=1, blur_sigma_px=0, noise_sigma=0, shot_noise=0, lighting="clean"
    ).image
    soft = render(
        supersample=4, blur_sigma_px=0, noise_sigma=0, shot_noise=0, lighting="clean"
    ).image
    levels = lambda img: len(np.unique(img))  # noqa: E731
    assert levels(soft) > 2 * levels(hard)


def test_bad_lighting():
    with pytest.raises(InputError, match="lighting 'disco' is not one of front, back, clean"):
        render(lighting="disco")


def test_points_behind_camera_are_not_visible():
    behind = RigidTransform.from_components(np.array([0.0, 0.0, -100.0]), Rotation.identity())
    v = render_board(BOARD, K, DIST, (640, 480), behind, np.random.default_rng(0))
    assert not v.visible.any()


@pytest.mark.slow
def test_board_on_the_cell_plane_seen_by_the_cell_camera(plane_cell):
    """A board lying on the simulated cell's work plane: truth = the cell camera's projection."""
    from metro.boards.detect import detect_board
    from metro.sim.render import render_board_seen_by

    board = parse_board("chessboard:13x8:25")
    # Face up on the plane (world z up): the board's z points into the board, i.e. down, so the
    # board frame is the world's turned 180 degrees about x (board y runs along world -y).
    T_world_board = RigidTransform.from_components(
        np.array([25.0, 200.0, 0.0]), Rotation.from_euler("x", np.pi)
    )
    v = render_board_seen_by(
        board, plane_cell.camera, T_world_board, np.random.default_rng(0), lighting="back"
    )
    np.testing.assert_allclose(
        v.true_px, plane_cell.camera.project(T_world_board.apply(board.points_mm)), atol=1e-9
    )
    det = detect_board(board, v.image)
    assert det.status == "found"
    err = np.linalg.norm(det.image_px - v.true_px, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.05


@pytest.mark.slow
def test_board_face_down_reads_mirrored_ids(plane_cell):
    """Negative twin: the same board with its frame not turned (printed side facing away) is
    seen mirrored, and the detector's ids then do not match the truth's."""
    from metro.boards.detect import detect_board
    from metro.sim.render import render_board_seen_by

    board = parse_board("chessboard:13x8:25")
    T_world_board = RigidTransform.from_components(np.array([25.0, 25.0, 0.0]), Rotation.identity())
    v = render_board_seen_by(
        board, plane_cell.camera, T_world_board, np.random.default_rng(0), lighting="back"
    )
    det = detect_board(board, v.image)
    assert det.status == "found"
    assert np.linalg.norm(det.image_px - v.true_px, axis=1).max() > 10


def _small(board_pose, **kw):
    """A 160 x 120 camera (the same lens): a render costs milliseconds."""
    K_small = np.array([[200.0, 0.0, 79.5], [0.0, 200.0, 59.5], [0.0, 0.0, 1.0]])
    return render_board(
        BOARD, K_small, DIST, (160, 120), board_pose, np.random.default_rng(3), **kw
    ), K_small


@pytest.mark.parametrize(
    "pose",
    [
        T,  # the whole board in view
        RigidTransform.from_components([40.0, -20.0, 500.0], Rotation.from_euler("y", 30, True)),
        RigidTransform.from_components([-400.0, -75.0, 600.0], Rotation.identity()),  # half out
        RigidTransform.from_components([5000.0, 0.0, 600.0], Rotation.identity()),  # none in view
        RigidTransform.from_components([0.0, 0.0, -600.0], Rotation.identity()),  # behind
    ],
)
def test_sampling_only_the_sheets_box_is_the_whole_images_render(monkeypatch, pose):
    """The renderer samples only where the sheet is (its box at the pixel centres, widened by
    BOX_MARGIN_PX); a margin as large as the image samples every pixel: the same image, bit
    for bit, wherever the board is. Twin: no margin at all (the box's edge pixels lose their
    samples that fall on the sheet) changes the image."""
    from metro.sim import render as render_module

    boxed, _ = _small(pose, supersample=3)
    monkeypatch.setattr(render_module, "BOX_MARGIN_PX", 10_000)
    whole, _ = _small(pose, supersample=3)
    assert np.array_equal(boxed.image, whole.image)
    if pose is T:
        monkeypatch.setattr(render_module, "BOX_MARGIN_PX", -1)
        assert not np.array_equal(_small(pose, supersample=3)[0].image, whole.image)


def test_rays_cast_once_give_the_same_image():
    from metro.sim.render import pixel_rays

    plain, K_small = _small(T)
    rays = pixel_rays(K_small, DIST, (160, 120))
    assert np.array_equal(_small(T, rays=rays)[0].image, plain.image)
    with pytest.raises(InputError, match=r"rays must have shape \(122, 162, 2\)"):
        _small(T, rays=rays[1:])
