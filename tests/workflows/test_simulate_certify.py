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
    assert abs(figures["camera"]["fx_px"] - figures["camera"]["fx_true_px"]) < 0.5, figures
    assert results["plane"]["chosen"] == "camera"
    ver = results["plane"]["verification"]
    assert ver["statistics"]["radial"]["max"] < ver["tolerance_mm"]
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
