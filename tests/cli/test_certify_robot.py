"""``metro certify`` with a ``[robot]`` section (issue 12, section 2): the robot-to-world
calibration certified with the camera, in the results, the report and the exported chain."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation
from typer.testing import CliRunner

from metro.cli.app import app
from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD
from tests.robot.robot_cell import CMM

CELL = """[cell]
id = "ROBOT-CELL"

[reference]
file = "reference.csv"

[plane]
image_points = "image_points.csv"
compare = ["poly:3"]
certify = "poly:3"

[robot]
arm = "ur5e"
robot_points = "{tcp}"
reference = "artefact.csv"

[verification]
tolerance_mm = 0.15

[uncertainty]
trials = 50
seed = 0
"""


def touches(folder: Path, name: str, tcp_error=None) -> Path:
    from metro.io.points_csv import read_reference
    from metro.sim.robot_touch import probe_arm, simulate_touches

    s = simulate_touches(
        probe_arm(), read_reference(CMM), np.random.default_rng(1), tcp_error=tcp_error
    )
    rows = [
        f"{i},{x!r},{y!r},{z!r}"
        for i, (x, y, z) in zip(s.robot.ids, s.robot.xyz.tolist(), strict=True)
    ]
    path = folder / name
    path.write_text("\n".join(["# units: mm", "id,x,y,z", *rows]) + "\n")
    return path


@pytest.fixture(scope="module")
def cell_folder(tmp_path_factory):
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from metro.workflows.demo import write_cell_files

    folder = tmp_path_factory.mktemp("robot_cell")
    write_cell_files(simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(7)), folder)
    (folder / "artefact.csv").write_bytes(CMM.read_bytes())
    touches(folder, "tcp.csv")
    touches(folder, "tcp_1mm.csv", RigidTransform.from_translation([1.0, 0.0, 0.0]))
    (folder / "cell.toml").write_text(CELL.format(tcp="tcp.csv"))
    (folder / "cell_1mm.toml").write_text(CELL.format(tcp="tcp_1mm.csv"))
    return folder


def certify(cell: Path, out: Path):
    r = CliRunner().invoke(app, ["certify", str(cell), "-o", str(out)])
    return r, json.loads((out / "results.json").read_text())


def kabsch(src: np.ndarray, dst: np.ndarray) -> RigidTransform:
    """An independent rigid fit: scipy's align_vectors on the centred points."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    R, _ = Rotation.align_vectors(dst - cd, src - cs)
    return RigidTransform.from_components(cd - R.apply(cs), R)


@pytest.mark.slow
def test_certify_certifies_the_robot_with_the_camera(cell_folder, tmp_path):
    from metro.frames import transform_from_dict
    from metro.io.points_csv import read_reference
    from metro.io.robot_base import load_robot_base

    out = tmp_path / "res"
    r, results = certify(cell_folder / "cell.toml", out)
    assert r.exit_code == 0, r.output
    robot = results["robot"]
    assert robot["verification"]["verdict"] == "pass" and results["verdict"] == "pass"
    assert robot["arm"] == {"name": "UR5e", "given": "ur5e"}
    # the fitted T_base_world is an independent Kabsch on the control points, to 1e-9 mm
    tcp, ref = read_reference(cell_folder / "tcp.csv", default_role=None), read_reference(CMM)
    index = ref.index()
    control = [k for k, i in enumerate(tcp.ids) if ref.roles[index[i]] == "control"]
    world = ref.xyz[[index[tcp.ids[k]] for k in control]]
    T_world_base = kabsch(tcp.xyz[control], world)
    T = transform_from_dict(robot["T_base_world"])
    probe = np.vstack([world, [[0.0, 0.0, 0.0], [300.0, 200.0, 100.0]]])
    assert np.abs(T.apply(probe) - T_world_base.inv().apply(probe)).max() < 1e-9
    # ... and the truth to the touches' noise
    assert np.abs(T.apply(probe) - DEFAULT_T_BASE_WORLD.apply(probe)).max() < 0.05
    stats = robot["verification"]["statistics"]
    n_check = sum(ref.roles[index[i]] == "check" for i in tcp.ids)
    assert stats["n"] == n_check == 48 and stats["radial"]["max"] < 0.05
    assert list(stats["axes"]) == ["x", "y", "z"]  # per-axis deviations
    assert abs(robot["scale_check"]["ppm"]) < 100
    assert "units and the arm's own calibration agree" in robot["scale_check"]["statement"]
    # in the summary, with its own tolerance, U and verdict
    row = next(s for s in results["sections"] if s["section"] == "robot")
    assert row["verdict"] == "pass" and row["n"] == 48 and row["U_mm"] > 0
    # ... and in the certificate's results table, beside the camera's (its verdict is the
    # cell's too)
    cert = {r["section"]: r for r in results["certificate"]["results"]}
    assert list(cert) == ["plane", "robot"]
    assert cert["robot"]["n"] == 48 and cert["robot"]["verdict"] == "pass"
    assert cert["robot"]["max_mm"] == stats["radial"]["max"] and cert["robot"]["U_max_mm"] > 0
    # the chain image -> world -> base exported, each file read by its own loader
    assert results["export"]["chain"] == ["image", "world", "base"]
    base = load_robot_base(out / results["export"]["robot_base"]["file"])
    assert base.document["sha256"] == robot["sha256"] == results["export"]["robot_base"]["sha256"]
    assert (out / "models" / "robot_base.json").is_file()
    report = " ".join((out / "report.html").read_text().split())
    assert "8. Robot to world (T_base_world)" in report and 'id="robot-points"' in report
    assert "Deviation at the check points touched, world frame (mm), n = 48" in report
    assert "the verified chain image → world → base" in report
    inputs = {i["what"] for i in results["inputs"]}
    assert {"robot TCP points (base frame)", "robot reference (CMM)"} <= inputs
    # metro report re-renders it from the results alone; the verdict check accepts it
    again = CliRunner().invoke(app, ["report", str(out), "-o", str(tmp_path / "again.html")])
    assert again.exit_code == 0, again.output


@pytest.mark.slow
def test_twin_a_tcp_1_mm_off_fails_the_cell_and_exports_no_robot(cell_folder, tmp_path):
    out = tmp_path / "res"
    r, results = certify(cell_folder / "cell_1mm.toml", out)
    assert r.exit_code == 3, r.output
    robot = results["robot"]
    assert robot["verification"]["verdict"] == "fail" and results["verdict"] == "fail"
    assert robot["verification"]["statistics"]["radial"]["max"] > 0.3
    cert = {r["section"]: r for r in results["certificate"]["results"]}
    assert cert["robot"]["verdict"] == "fail" and cert["robot"]["max_mm"] > 0.3
    assert robot["export"]["file"] is None and "only a passed" in robot["export"]["refused"]
    assert "chain" not in results["export"] and not (out / "cell.robot_base.json").exists()
    # the camera passed and is still exported: its own link of the chain is good
    assert results["plane"]["verification"]["verdict"] == "pass"
    assert (out / "cell.transform.json").is_file()


@pytest.mark.slow
def test_the_exported_chain_picks_a_part_where_it_lies(cell_folder, tmp_path):
    """image -> world -> base, both links from certify's results folder: metro pick with
    cell.transform.json and cell.robot_base.json puts the true arm over the true part."""
    import cv2

    from metro.robot.parts import default_parts
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from tests.robot.robot_cell import gripper_arm, gripper_arm_file
    from tests.robot.vision.scene import render

    out = tmp_path / "res"
    r, _ = certify(cell_folder / "cell.toml", out)
    assert r.exit_code == 0, r.output
    camera = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(7)).camera  # the cell's
    image = tmp_path / "nut.png"
    cv2.imwrite(str(image), render(camera, [(default_parts().by_name["M8 nut"], (150, 90), 0.3)]))
    picks = tmp_path / "picks.json"
    result = CliRunner().invoke(
        app,
        [
            "pick", str(image), "--transform", str(out / "cell.transform.json"),
            "--robot", str(out / "cell.robot_base.json"), "--arm", str(gripper_arm_file(tmp_path)),
            "-o", str(picks),
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    (row,) = json.loads(picks.read_text())["images"][0]["parts"]
    assert row["class"] == "M8 nut" and row["pickable"], row["reason"]
    T = DEFAULT_T_BASE_WORLD.inv() * gripper_arm().forward(row["joints_rad"])
    # the robot's link: where the camera said (the fit's error, measured 0.0015 mm) ...
    assert np.hypot(T.translation[0] - row["x_mm"], T.translation[1] - row["y_mm"]) < 0.03
    # ... the camera's: a poly:3 plane model has no height correction, within its stated bound
    # of the parallax (0.61 mm here; measured 0.24 mm from the true centre)
    err = np.hypot(T.translation[0] - 150.0, T.translation[1] - 90.0)
    assert err < row["parallax_bound_mm"] + 0.03
