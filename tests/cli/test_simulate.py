"""``metro simulate`` end to end (issue 12, section 4): the closed loop — camera and robot base
calibrated and verified on simulated points, the rendered parts picked with them, the plans
executed by the arm in the MuJoCo cell — and its figures checked against their own parts."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from metro.cli.app import app
from metro.io.output import sha256_file


@pytest.fixture(scope="module")
def run(tmp_path_factory, mujoco):
    out = tmp_path_factory.mktemp("simulate") / "run"
    scratch = tmp_path_factory.mktemp("scratch")  # where the run's work folder is made
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tempfile, "tempdir", str(scratch))
        args = ["simulate", "-o", str(out), "--seed", "0", "--parts", "6"]
        result = CliRunner().invoke(app, args)
    assert [p.name for p in scratch.iterdir()] == []  # the work folder was made there, and gone
    return out, result, scratch


@pytest.mark.slow
def test_simulate_closes_the_loop(run):
    out, result, _scratch = run
    assert result.exit_code == 0, result.output
    assert "picks executed" in result.stdout and "grasp mm" in result.stdout
    assert "robot share within its U" in result.stdout and "robot U" in result.stdout
    doc = json.loads((out / "run.json").read_text())
    files = {"run.json", "picks.json", "scene.png", "colour.png", "cell", "certificate"}
    assert {p.name for p in out.iterdir()} >= files
    # the solids' colours from the front-lit exposure: none unknown for want of its colour
    assert not [p for p in doc["parts"] if "colour is not visible" in (p["reason"] or "")]
    assert doc["camera_transform"]["verdict"] == "pass"
    assert doc["robot_base"]["verdict"] == "pass"
    # the run picked with what metro certify exported, and its certificate is in the folder
    cert = doc["certificate"]
    assert cert["verdict"] == "pass" and (out / cert["report"]).is_file()
    assert [s["section"] for s in cert["sections"]] == ["plane", "robot"]
    picks = json.loads((out / "picks.json").read_text())
    assert picks["transforms"][0]["sha256"] == sha256_file(out / "certificate/cell.transform.json")
    assert picks["robot"]["sha256"] == sha256_file(out / "certificate/cell.robot_base.json")
    assert "certified (metro certify" in result.stdout
    # the touches are the physics arm's: settled within a micrometre of the commanded TCP
    assert 0 < doc["robot_base"]["touch_settled_minus_commanded_max_mm"] < 0.001
    executed = [p for p in doc["parts"] if p["executed"]]
    assert executed, doc["summary"]
    for p in executed:
        # the three shares add up to the whole grasp error
        total = np.sum([p["shares"][k] for k in ("camera_mm", "robot_mm", "control_mm")], axis=0)
        np.testing.assert_allclose(total, p["grasp_error_mm"], atol=1e-9)
        assert p["in_target"], p
        assert p["grasp_error_norm_mm"] <= 1.5, p  # the bound on the worst grasp
        assert p["yaw_error_deg"] is None or abs(p["yaw_error_deg"]) <= 1.0, p
        assert p["class_right"], p
        assert np.linalg.norm(p["shares"]["control_mm"]) < 0.01, p
        assert 0 < p["robot_U_mm"] < 0.1, p  # the base fit's U at this grasp (95 %)
    for p in doc["parts"]:
        if not p["executed"]:
            assert p["reason"], p  # not picked: the reason given, the run goes on
    s = doc["summary"]
    assert s["executed"] == len(executed) and s["in_target"] == len(executed)
    assert s["grasp_error_norm_mm"]["n"] == len(executed)
    assert s["robot_share_within_U"]["n"] == len(executed)


@pytest.mark.slow
def test_the_certificate_names_no_path_of_the_runs_work_folder(run):
    out, result, scratch = run
    assert result.exit_code == 0, result.output
    cert = out / "certificate"
    files = [cert / "results.json", cert / "report.html", cert / "cell.robot_base.json"]
    files += sorted((cert / "models").glob("*.json"))
    for path in files:
        text = path.read_text()
        assert str(scratch) not in text and str(scratch.resolve()) not in text, path
    results = json.loads((cert / "results.json").read_text())
    # as metro certify records a cell's inputs: relative to the cell file, here DIR/cell/
    context = results["robot"]["verification"]["context"]
    assert context["robot_points"] == "touches.tcp.csv", context
    assert context["reference"] == "artefact.cmm.csv", context
    assert (out / "cell" / context["robot_points"]).is_file()
    robot_base = json.loads((cert / "cell.robot_base.json").read_text())
    recorded = [i["path"] for i in robot_base["provenance"]["inputs"]]
    assert recorded == ["touches.tcp.csv", "artefact.cmm.csv"], recorded


@pytest.mark.slow
def test_picks_json_names_the_files_in_the_output_folder(run):
    out, result, scratch = run
    assert result.exit_code == 0, result.output
    text = (out / "picks.json").read_text()
    assert str(scratch) not in text and str(scratch.resolve()) not in text
    picks = json.loads(text)
    image = picks["images"][0]
    named = [picks["transforms"][0]["file"], picks["robot"]["file"], image["file"]]
    named.append(image["colour_image"]["file"])
    for file in named:
        assert Path(file).is_file() and Path(file).parent.resolve() in (
            out.resolve(),
            (out / "certificate").resolve(),
        ), file
    assert sha256_file(Path(image["file"])) == image["sha256"]


@pytest.mark.slow
def test_simulate_records_the_run(run):
    from metro.viz import recorded_columns, recorded_entities

    out, result, _scratch = run
    entities = recorded_entities(out / "run.rrd")
    want = {"/world/arm", "/world/tcp", "/world/parts", "/world/bins", "/world/plate"}
    assert want | {"/world/picks", "/world/camera/image"} <= set(entities), entities
    doc = json.loads((out / "run.json").read_text())
    tcp = recorded_columns(out / "run.rrd", "/world/tcp", "Points3D:positions")
    assert len(tcp) == doc["recorded_frames"] > 100  # 25 a second of a run of tens of seconds


@pytest.mark.slow
def test_a_camera_out_of_tolerance_stops_the_run_with_exit_3(tmp_path, mujoco):
    # seed 4's camera plane model misses one of its 150 check points by 0.107 mm (tolerance 0.1)
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["simulate", "-o", str(out), "--seed", "4"])
    assert result.exit_code == 3, result.output
    assert "OUT OF TOLERANCE: the camera's transform failed its verification" in result.stdout
    doc = json.loads((out / "run.json").read_text())
    assert doc["verdict"] == "fail" and doc["camera_transform"]["check_radial_max_mm"] > 0.1
    assert "parts" not in doc and not (out / "picks.json").exists()


@pytest.mark.slow
def test_a_robot_base_out_of_tolerance_stops_the_run_with_exit_3(tmp_path, mujoco, monkeypatch):
    """The controller's touches 20x noisier than the arm's repeatability (0.2 mm a coordinate):
    the certificate's robot section fails at its check points, nothing is exported for it, and
    the run stops before the parts, its certificate (with the report) kept."""
    from metro.workflows import simulate

    monkeypatch.setattr(simulate, "TOUCH_NOISE_MM", 0.2)
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["simulate", "-o", str(out), "--seed", "0"])
    assert result.exit_code == 3, result.output
    assert "OUT OF TOLERANCE: the robot's base failed its verification" in result.stdout
    doc = json.loads((out / "run.json").read_text())
    assert doc["verdict"] == "fail" and doc["camera_transform"]["verdict"] == "pass"
    assert doc["robot_base"]["verdict"] == "fail" and doc["robot_base"]["file"] is None
    assert doc["robot_base"]["check_radial_max_mm"] > doc["robot_base"]["tolerance_mm"]
    assert (
        doc["certificate"]["verdict"] == "fail" and (out / doc["certificate"]["report"]).is_file()
    )
    assert not (out / "certificate" / "cell.robot_base.json").exists()
    assert "parts" not in doc and not (out / "picks.json").exists()


def _stopped_doc(camera_verdict: str, robot_verdict: str) -> dict:
    """A run.json of a run that stopped at its certificate (the fields the printer reads)."""
    figures = {"check_radial_max_mm": 0.1466, "tolerance_mm": 0.1}
    return {
        "seed": 7,
        "verdict": "fail",
        "stopped": "the camera's transform failed its verification: not exported",
        "certificate": {"report": "certificate/report.html", "camera": {"views": 8}},
        "camera_transform": {**figures, "verdict": camera_verdict},
        "robot_base": {**figures, "check_radial_max_mm": 0.0292, "verdict": robot_verdict},
    }


def test_a_run_stopped_out_of_tolerance_says_not_certified(capsys, tmp_path):
    """Its first line said "certified (metro certify, ...) ... -> FAIL": now NOT certified, and
    where the failing check points are named (the report), with all it wrote."""
    from metro.cli.simulate import print_run

    assert print_run(_stopped_doc("fail", "pass"), tmp_path / "run7") is False
    first, stop = capsys.readouterr().out.splitlines()
    assert first.startswith(f"NOT certified (metro certify, {tmp_path / 'run7'}/certificate/")
    assert "camera from 8 rendered board views, check points max 0.1466 mm -> FAIL" in first
    assert stop.startswith("OUT OF TOLERANCE: the camera's transform failed its verification")
    assert "cell/" in stop and "certificate/report.html" in stop and "which check points" in stop


def test_twin_a_certified_run_says_certified(capsys, tmp_path):
    from metro.cli.simulate import print_run

    doc = {**_stopped_doc("pass", "pass"), "verdict": "pass", "parts": []}
    doc["summary"] = {
        "parts_in_scene": 0, "executed": 0, "picks": 0, "in_target": 0, "not_picked": [],
        "grasp_error_norm_mm": {"rms": None, "max": None}, "yaw_error_deg": {"max": None},
        "robot_share_within_U": {"within_U": 0, "n": 0},
    }  # fmt: skip
    assert print_run(doc, tmp_path / "run") is True
    assert capsys.readouterr().out.startswith("certified (metro certify, ")


def test_the_table_title_counts_parts_in_words(capsys, tmp_path):
    from metro.cli.simulate import print_run

    doc = {**_stopped_doc("pass", "pass"), "verdict": "pass", "parts": []}
    doc["summary"] = {
        "parts_in_scene": 1, "executed": 0, "picks": 0, "in_target": 0, "not_picked": [],
        "grasp_error_norm_mm": {"rms": None, "max": None}, "yaw_error_deg": {"max": None},
        "robot_share_within_U": {"within_U": 0, "n": 0},
    }  # fmt: skip
    print_run(doc, tmp_path / "run")
    out = capsys.readouterr().out
    assert "1 part\n" in out or "1 part " in out, out
    assert "1 parts" not in out
    doc["summary"]["parts_in_scene"] = 2  # twin: more than one
    print_run(doc, tmp_path / "run")
    assert "2 parts" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize("seed", [6, 7])
def test_a_bins_parts_are_dropped_at_their_own_spots_and_all_stay_in(tmp_path, mujoco, seed):
    """Seeds 6 and 7 of 12 parts put four solids into one bin (blue; green): dropped at one spot,
    the fourth pushed the pile out (seed 6 a blue triangular prism, seed 7 a green sphere and a
    green triangular prism ended outside). Each at its own spot, every part ends in its target."""
    out = tmp_path / "run"
    result = CliRunner().invoke(
        app, ["simulate", "-o", str(out), "--seed", str(seed), "--parts", "12"]
    )
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "run.json").read_text())
    executed = [p for p in doc["parts"] if p["executed"]]
    assert len(executed) == 12 and all(p["in_target"] for p in executed), doc["summary"]
    places = json.loads((out / "picks.json").read_text())["placements"]
    by_bin: dict[str, list[int]] = {}
    for p in places:
        if p.get("to") == "bin":
            by_bin.setdefault(p["bin"], []).append(p["spot"])
    assert max(len(s) for s in by_bin.values()) == 4, by_bin  # the bin of four solids
    for name, spots in by_bin.items():
        if name.endswith("solids"):
            assert spots == list(range(1, len(spots) + 1)), (name, spots)  # each its own spot
