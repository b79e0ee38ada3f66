"""metro simulate's certification: the cell's files written as a QA engineer brings them (board
views rendered through the cell camera, the physics arm's touches) and ``metro certify`` run on
them; the camera and the robot's base it exports are what the run picks with."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from metro.io.cell_file import load_cell
from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
from metro.workflows import simulate


def _plane(seed: int = 0):
    return simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(seed))


def _true_camera_check(plane) -> tuple[float, float]:
    """(max, RMS) radial check deviation, mm, of the camera plane model with the true camera."""
    from metro.solvers.camera_plane import camera_plane_fitter

    cam, ctl, chk = plane.camera, plane.control, plane.check
    fitted = camera_plane_fitter(cam.camera_matrix, cam.distortion)(
        ctl.image_px, ctl.world_cmm_mm[:, :2]
    )
    radial = np.linalg.norm(fitted.apply(chk.image_px) - chk.world_cmm_mm[:, :2], axis=1)
    return float(radial.max()), float(np.sqrt(np.mean(radial**2)))


@pytest.fixture(scope="module")
def certified(tmp_path_factory, mujoco):
    work = tmp_path_factory.mktemp("certified")
    plane = _plane()
    return work, plane, simulate._certified_cell(work, plane, 0, work / "label")


@pytest.mark.slow
def test_the_cell_is_certified_from_its_rendered_views_and_the_arms_touches(certified):
    work, plane, run = certified
    results = run["results"]
    assert results["verdict"] == "pass"
    camera = results["plane"]["camera"]
    # eight rendered views, every one detected; the detector's corners on a rendered chessboard
    # are ~0.03 px off the truth a coordinate, so the reprojection RMS is about 0.04 px
    assert [v["detection"] for v in camera["views"]] == ["found (88 points)"] * 8, camera["views"]
    assert 0.02 < camera["rms_reprojection_px"] < 0.06, camera["rms_reprojection_px"]
    figures = simulate._certificate_figures(results, plane.camera, run)
    # fx 0.74 px low (0.03 %; the views reaching the image's edges pull it so, measured on
    # seeds 0 and 7: -0.6 to -0.7 px): what matters is the plate, below
    assert abs(figures["camera"]["fx_px"] - figures["camera"]["fx_true_px"]) < 1.0, figures
    assert results["plane"]["chosen"] == "camera"
    ver = results["plane"]["verification"]
    assert ver["statistics"]["radial"]["max"] < ver["tolerance_mm"]
    # the plate's check points as the true camera's own plane model gives them (0.0733 mm max,
    # 0.0369 mm RMS on seed 0): the calibration from rendered views adds nothing measurable
    true_max, true_rms = _true_camera_check(plane)
    assert abs(ver["statistics"]["radial"]["max"] - true_max) < 0.002, (ver, true_max)
    assert abs(ver["statistics"]["radial"]["rms"] - true_rms) < 0.001, (ver, true_rms)
    robot = results["robot"]
    assert robot["verification"]["verdict"] == "pass" and robot["verification"]["statistics"]["n"]
    # the exported chain the run picks with, and the certificate beside it
    cert = work / "certificate"
    for name in ("cell.transform.json", "cell.robot_base.json", "report.html", "results.json"):
        assert (cert / name).is_file(), name
    assert results["export"]["chain"] == ["image", "world", "base"]
    # the touch file holds the physics arm's TCP: within a micrometre of the commanded one
    assert 0 < run["touch_gap_mm"] < 0.001
    assert json.loads((cert / "results.json").read_text())["report_id"] == results["report_id"]
    # the cell file is one metro certify reads: [plane] with its camera, [robot]
    config = load_cell(work / "cell" / "cell.toml")
    assert config.plane.certify == "camera" and config.robot.arm == "ur5e"
    assert len(config.plane.camera.images) == len(simulate.CALIBRATION_POSES)


@pytest.mark.slow
def test_twin_board_views_of_another_lens_fail_the_certification(tmp_path, mujoco):
    """The board views rendered through the same camera without its lens distortion (a camera
    calibrated on another lens than the plate's): Zhang is content (a pinhole fits them), the
    plate's check points are not, and nothing is exported."""
    plane = _plane()
    pinhole = dataclasses.replace(plane.camera, distortion=np.zeros_like(plane.camera.distortion))
    run = simulate._certified_cell(
        tmp_path, plane, 0, tmp_path / "label", views_of=dataclasses.replace(plane, camera=pinhole)
    )
    results = run["results"]
    assert results["verdict"] == "fail"
    assert results["plane"]["camera"]["rms_reprojection_px"] < 0.06  # the views are fine
    ver = results["plane"]["verification"]
    assert ver["statistics"]["radial"]["max"] > 4 * ver["tolerance_mm"], ver["statistics"]
    assert results["export"]["file"] is None
    assert simulate._camera_figures(results)["file"] is None
    assert results["robot"]["verification"]["verdict"] == "pass"  # the robot's own link holds


def test_the_demo_skips_its_closed_loop_without_mujoco_and_says_why(tmp_path, monkeypatch):
    import sys

    from metro.workflows.demo import demo_simulate

    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if the sim extra were not installed
    doc, reason = demo_simulate(tmp_path / "simulate", 2019)
    assert doc is None and "needs MuJoCo" in reason and "pip install 'metro[sim]'" in reason
    assert not (tmp_path / "simulate").exists()  # nothing written


def _robot_share_coverage(tmp_path, sessions: int, sigma_factor: float = 1.0) -> float:
    """The fraction of grasp points whose true base-fit error lies within simulate's U, over
    independent touch sessions (no physics: the controller's TCP with 0.01 mm noise, the CMM's
    coordinates with their declared 0.01 mm): each session a new CMM file, touch file and fit."""
    from metro.io.points_csv import read_reference
    from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD, probe_arm, simulate_touches
    from metro.sim.stereo_cell import cmm_csv_text
    from metro.workflows.robot_calibration import calibrate_robot_files

    tmp_path.mkdir()
    truth = tmp_path / "truth.csv"
    truth.write_text(cmm_csv_text())
    true_ref = read_reference(truth)
    grasps = [[x, y, 10.0] for x in (30.0, 175.0, 320.0) for y in (30.0, 195.0)]
    within = total = 0
    for s in range(sessions):
        rng = np.random.default_rng(1000 + s)
        cell = tmp_path / f"s{s}"
        cell.mkdir()
        lines = cmm_csv_text().splitlines()
        header = lines.index("id,x,y,z,u_x,u_y,u_z,role")
        rows = []
        for line in lines[header + 1 :]:
            pid, x, y, z, ux, uy, uz, role = line.split(",")
            xyz = np.array([float(x), float(y), float(z)]) + rng.normal(0.0, float(ux), 3)
            rows.append(",".join([pid, *(repr(float(v)) for v in xyz), ux, uy, uz, role]))
        (cell / "artefact.cmm.csv").write_text("\n".join(lines[: header + 1] + rows) + "\n")
        touches = simulate_touches(
            probe_arm(), true_ref, rng, T_base_world=DEFAULT_T_BASE_WORLD, ids=true_ref.ids[::3]
        )
        tcp = cell / "touches.tcp.csv"
        tcp.write_text(
            "id,x,y,z\n"
            + "".join(
                f"{i},{x!r},{y!r},{z!r}\n"
                for i, (x, y, z) in zip(touches.robot.ids, touches.robot.xyz.tolist(), strict=True)
            )
        )
        run = calibrate_robot_files(tcp, cell / "artefact.cmm.csv", trials=50)
        T_fit = run.calibration.T_base_world
        robot = {"uncertainty": {"robot_sigma_mm": sigma_factor * 0.01}}
        error = (DEFAULT_T_BASE_WORLD.inv() * T_fit).apply(grasps) - np.array(grasps)
        rows = [{"id": f"g{k}", "grasp": {"world_mm": g}} for k, g in enumerate(grasps)]
        parts = [
            {"id": f"g{k}", "executed": True, "shares": {"robot_mm": e.tolist()}}
            for k, e in enumerate(error)
        ]
        summary = simulate._robot_uncertainty(parts, rows, cell, robot, s)
        within += summary["within_U"]
        total += summary["n"]
    return within / total


@pytest.mark.slow
def test_the_robot_shares_uncertainty_covers_the_base_fits_error(tmp_path, monkeypatch):
    """U (95 %) of the robot share at a grasp, from the base fit's Monte Carlo: over 25 touch
    sessions the fit's true error at six points over the plate lies within it at about 95 %
    of them. Twin: a robot sigma a fifth of the truth makes U cover far fewer."""
    monkeypatch.setattr(simulate, "GRASP_U_TRIALS", 400)
    coverage = _robot_share_coverage(tmp_path / "right", 25)
    assert 0.85 <= coverage <= 1.0, coverage
    assert _robot_share_coverage(tmp_path / "small", 25, sigma_factor=0.2) < 0.7


def test_the_cell_file_is_one_metro_certify_reads(tmp_path):
    """Fast twin of the certified cell: the cell file simulate writes parses as metro certify's
    (its files present, empty), with the camera model, its eight views and the [robot]."""
    views = [tmp_path / "camera" / f"view{k}.png" for k in range(1, 9)]
    (tmp_path / "camera").mkdir()
    names = ["reference.csv", "image_points.csv", "touches.tcp.csv", "artefact.cmm.csv"]
    for path in [*views, *(tmp_path / n for n in names)]:
        path.write_bytes(b"")
    (tmp_path / "cell.toml").write_text(simulate._cell_text(3, views))
    config = load_cell(tmp_path / "cell.toml")
    assert config.plane.certify == "camera" and config.plane.compare == ("camera",)
    assert [p.name for p in config.plane.camera.images] == [p.name for p in views]
    assert config.plane.camera.board == simulate.CALIBRATION_BOARD
    assert config.robot.arm == "ur5e" and config.robot.robot_points.name == "touches.tcp.csv"
    assert config.tolerance_mm == simulate.TOLERANCE_MM and config.seed == 3
    assert config.trials == simulate.CERTIFY_TRIALS
