"""``metro pick --robot --arm --urscript`` end to end: a front-lit scene of the dissertation's
second system (a hole plate, solids, a nut) seen by the certified camera, planned for the arm
whose base was calibrated on touch points, checked against the scene's truth."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from metro.cli.app import app
from metro.robot.parts import default_parts
from metro.robot.plans import grip_height_mm
from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD
from tests.robot.robot_cell import (
    gripper_arm,
    gripper_arm_file,
    moved_robot_base,
    robot_base_file,
)

SCENE = [
    ("hole plate", 175.0, 60.0, 20.0),
    ("red sphere", 60.0, 160.0, 0.0),
    ("green cube", 140.0, 170.0, 33.0),
    ("blue triangular prism", 230.0, 165.0, 47.0),
    ("yellow hexagonal prism", 300.0, 170.0, 10.0),
    ("M8 nut", 40.0, 60.0, 5.0),
]


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    from metro.sim.parts_scene import render_parts_scene
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from tests.robot.vision.scene import certified_transform

    folder = tmp_path_factory.mktemp("robot_cell")
    plane = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(0))
    scene = render_parts_scene(
        default_parts(), SCENE, plane.camera, np.random.default_rng(3), lighting="diffuse"
    )
    cv2.imwrite(str(folder / "scene.png"), scene.image)
    return {
        "folder": folder,
        "scene": scene,
        "image": folder / "scene.png",
        "transform": certified_transform(folder, plane, "camera"),
        "base": robot_base_file(folder),
        "arm": gripper_arm_file(folder),
    }


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.slow
def test_pick_plans_every_part_for_the_arm(cell, tmp_path):
    out, script = tmp_path / "picks.json", tmp_path / "pick.script"
    result = run(
        "pick", cell["image"], "--transform", cell["transform"], "--robot", cell["base"],
        "--arm", cell["arm"], "--urscript", script, "--home-deg", "0,-90,90,-90,-90,0", "-o", out,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    arm = gripper_arm()
    truth = {t.name: t for t in cell["scene"].truth}
    rows = {r["class"]: r for r in doc["images"][0]["parts"]}
    assert set(rows) == set(truth)
    assert doc["robot"]["verdict"] == "pass" and doc["robot"]["arm"]["name"] == "UR5e"
    assert doc["robot"]["program"] == str(script) and script.is_file()
    assert doc["robot"]["notes"] == []
    cat = default_parts()
    for name, r in rows.items():
        if name == "hole plate":
            assert not r["pickable"] and "assembly plate" in r["reason"]
            continue
        assert r["pickable"], r["reason"]
        # the joints put the real arm (the truth's base) where the camera saw the part: off
        # by the robot-to-world fit's error only (measured 0.005 - 0.006 mm here) ...
        T = DEFAULT_T_BASE_WORLD.inv() * arm.forward(r["joints_rad"])
        robot_err = np.hypot(T.translation[0] - r["x_mm"], T.translation[1] - r["y_mm"])
        assert robot_err < 0.03, (name, robot_err)
        # ... and over the part's true centre to the camera's error besides (front light:
        # 0.01 - 0.19 mm here, the triangular prism's the worst)
        err = np.hypot(*(T.translation[:2] - truth[name].centre_mm))
        assert err < 0.25, (name, err)
        assert T.translation[2] == pytest.approx(grip_height_mm(cat.by_name[name]), abs=0.05)
        np.testing.assert_allclose(r["base_mm"], r["grasp"]["base_mm"])
    places = {p["class"]: p for p in doc["placements"]}
    assert places["red sphere"]["to"] == "hole" and places["red sphere"]["shape"] == "circle"
    assert places["green cube"]["shape"] == "square"
    assert places["blue triangular prism"]["shape"] == "triangle"
    assert places["yellow hexagonal prism"] == {
        "id": rows["yellow hexagonal prism"]["id"],
        "class": "yellow hexagonal prism",
        "to": "bin",
        "bin": "yellow solids",
        "spot": 1,  # the first part into its bin: the bin's first drop spot
        "spots": 5,
        "round": 1,
        "reason": "no hole takes a hex prism: the plate has none",
    }
    assert places["M8 nut"]["bin"] == "nuts"
    # the triangle prism at its hole: turned to the hole's true yaw (mod 120), within 0.2 deg
    r = rows["blue triangular prism"]
    turn = r["place"]["yaw_deg"] - r["grasp"]["yaw_deg"]
    hole = truth["hole plate"].holes[1]
    after = truth["blue triangular prism"].yaw_deg + turn
    assert abs((after - hole.yaw_deg + 60.0) % 120.0 - 60.0) < 0.2
    np.testing.assert_allclose(r["place"]["world_mm"][:2], hole.centre_mm, atol=0.1)
    assert "plans for UR5e" in result.output and "hole 2 (triangle)" in result.output
    assert "movel(p[" in script.read_text()


@pytest.mark.slow
def test_the_arm_by_name_and_a_robot_that_reaches_nothing(cell, tmp_path):
    out = tmp_path / "picks.json"
    base = ["pick", cell["image"], "--transform", cell["transform"], "-o", out]
    ok = run(*base, "--robot", cell["base"], "--arm", "ur5e")
    assert ok.exit_code == 0, ok.output
    assert "the arm's TCP is UR5e's bare flange" in ok.output  # a gripper's TCP is wanted
    assert "at the start joints (--home-deg) a link would come" in ok.output  # all zeros
    assert json.loads(out.read_text())["robot"]["notes"]
    out.unlink()
    # a base file of a robot standing 3 m away: a file of another cell (signed as metro signs)
    far = moved_robot_base(cell["base"], tmp_path / "far.json", [3000.0, 0.0, 0.0])
    bad = run(*base, "--robot", far, "--arm", cell["arm"])
    assert bad.exit_code == 1
    assert "can pick none of the 5 part(s)" in bad.output and str(far) in bad.output
    assert not out.exists()


@pytest.mark.slow
def test_two_cameras_plan_the_parts_both_saw(tmp_path):
    """Two cameras tilted 6 deg either way over the plate: the parts both saw (parts_3d) are
    planned at the mean of the views' centres; the images' rows keep the views' own."""
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from tests.robot.vision.scene import certified_transform, render

    cat = default_parts()
    placed = [
        (cat.by_name["M8 nut"], (100.0, 80.0), 0.2),
        (cat.by_name["M8x40 bolt"], (250.0, 150.0), 2.0),
        (cat.by_name["M10 washer"], (160.0, 160.0), 0.0),
    ]
    args = ["pick"]
    transforms = []
    for k, tilt in enumerate((6.0, -6.0)):  # a wider lens than the demo's: the plate fits
        spec = PlaneCellSpec(tilt_deg=tilt, focal_px=1800.0)
        cell = simulate_plane_cell(spec, np.random.default_rng(5 + k))
        folder = tmp_path / f"cam{k}"
        folder.mkdir()
        cv2.imwrite(str(folder / "scene.png"), render(cell.camera, placed))
        args.append(str(folder / "scene.png"))
        transforms += ["--transform", str(certified_transform(folder, cell, "camera"))]
    out = tmp_path / "picks.json"
    base, arm_file = robot_base_file(tmp_path), gripper_arm_file(tmp_path)
    result = run(
        *args, *transforms, "--robot", base, "--arm", arm_file,
        "--home-deg", "0,-90,90,-90,-90,0", "-o", out,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert len(doc["parts_3d"]) == 3
    arm = gripper_arm()
    for s in doc["parts_3d"]:
        assert s["pickable"] and s["place"]["to"] == "bin", s
        truth = next(c for p, c, _ in placed if p.name == s["class"])
        T = DEFAULT_T_BASE_WORLD.inv() * arm.forward(s["joints_rad"])
        a, b = (
            next(r for r in i["parts"] if r["id"] == v)
            for i, v in zip(doc["images"], s["views"], strict=True)
        )
        mean = np.array([a["x_mm"] + b["x_mm"], a["y_mm"] + b["y_mm"]]) / 2
        assert np.hypot(*(T.translation[:2] - mean)) < 0.03
        assert np.hypot(*(T.translation[:2] - truth)) < 0.05  # measured 0.007 - 0.019 mm
    assert {p["id"] for p in doc["placements"]} == {"s1", "s2", "s3"}
    for image in doc["images"]:  # the views' own rows are not planned
        assert all("joints_rad" not in r for r in image["parts"])
