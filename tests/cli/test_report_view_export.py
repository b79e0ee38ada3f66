"""``metro report``, ``metro view`` and ``metro export`` through Typer's CliRunner."""

from __future__ import annotations

import copy
import json
import shutil

import pytest
from typer.testing import CliRunner

from metro.cli.app import app
from metro.io.output import write_json_atomic
from metro.robot.transform import load_verified_transform

runner = CliRunner()


@pytest.fixture
def results_dir(results_2d_dir, tmp_path):
    folder = tmp_path / "results"
    shutil.copytree(results_2d_dir, folder)
    return folder


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


# --- report --------------------------------------------------------------------------------

def test_report_writes_html_and_refuses_to_overwrite(results_dir, tmp_path):
    out = tmp_path / "report.html"
    r = run("report", results_dir, "-o", out)
    assert r.exit_code == 0, r.output
    assert out.read_text().startswith("<!DOCTYPE html>") and "MC-20261213-3f9a1c2e" in r.output
    again = run("report", results_dir, "-o", out)
    assert again.exit_code == 1 and "--force" in again.output
    assert run("report", results_dir, "-o", out, "--force").exit_code == 0


def test_report_default_output_is_in_the_results_folder(results_dir):
    assert run("report", results_dir).exit_code == 0
    assert (results_dir / "report.html").is_file()


@pytest.mark.parametrize("breakage, message", [
    ("missing", "results.json: file not found"),
    ("not json", "not valid JSON"),
    ("wrong schema", "not a metro.certification"),
])
def test_report_bad_results_exit_1_with_one_message(results_dir, breakage, message):
    path = results_dir / "results.json"
    if breakage == "missing":
        path.unlink()
    elif breakage == "not json":
        path.write_text("{")
    else:
        path.write_text(json.dumps({"schema": "metro.verification", "version": 1}))
    r = run("report", results_dir, "-o", results_dir / "r.html")
    assert r.exit_code == 1 and message in r.output and "Traceback" not in r.output
    assert not (results_dir / "r.html").exists()


# --- view ----------------------------------------------------------------------------------

def test_view_writes_a_recording(results_dir, tmp_path):
    pytest.importorskip("rerun")
    from metro.viz import recorded_entities

    out = tmp_path / "cell.rrd"
    r = run("view", results_dir, "-o", out)
    assert r.exit_code == 0, r.output
    assert "/world/plane/deviation" in recorded_entities(out)
    assert run("view", results_dir, "-o", out).exit_code == 1  # exists, no --force


# --- export --------------------------------------------------------------------------------

@pytest.fixture
def model_and_verification_files(results_dir, results_2d, tmp_path):
    ver = tmp_path / "verification.json"
    write_json_atomic(ver, results_2d["plane"]["verification"])
    failed = copy.deepcopy(results_2d["plane"]["verification"])
    failed["verdict"] = "fail"
    bad = tmp_path / "failed.json"
    write_json_atomic(bad, failed)
    return results_dir / "models" / "plane.json", ver, bad


def test_export_a_passing_model(model_and_verification_files, tmp_path):
    model, ver, _ = model_and_verification_files
    out = tmp_path / "cell.transform.json"
    r = run("export", model, "--verification", ver, "-o", out)
    assert r.exit_code == 0, r.output
    vt = load_verified_transform(out)
    assert vt.verdict == "pass" and vt.document["sha256"] in r.output
    assert vt.document["model_sha256"] is not None and vt.document["verification"]["sha256"]


def test_export_refuses_a_failed_verification(model_and_verification_files, tmp_path):
    model, _, failed = model_and_verification_files
    out = tmp_path / "cell.transform.json"
    r = run("export", model, "--verification", failed, "-o", out)
    assert r.exit_code == 1 and "verdict is 'fail'" in r.output and not out.exists()


def test_export_refuses_a_missing_verification(model_and_verification_files, tmp_path):
    model, _, _ = model_and_verification_files
    r = run("export", model, "-o", tmp_path / "t.json")
    assert r.exit_code == 1 and "no verification" in r.output


def test_forced_export_is_written_and_says_so(model_and_verification_files, tmp_path):
    model, _, failed = model_and_verification_files
    out = tmp_path / "cell.transform.json"
    r = run("export", model, "--verification", failed, "-o", out, "--force")
    assert r.exit_code == 0 and "FORCED" in r.output
    assert json.loads(out.read_text())["forced"] is True


def test_every_command_is_listed_in_help():
    r = run("--help")
    for name in ("report", "view", "export"):
        assert name in r.output


def test_report_with_previous_shows_the_drift(results_dir, tmp_path, results_2d):
    old = tmp_path / "old"
    shutil.copytree(results_dir, old)
    results = json.loads((old / "results.json").read_text())
    coeffs = results["plane"]["model"]["params"]["coefficients"]
    coeffs[0] = [coeffs[0][0] + 0.03, coeffs[0][1] - 0.04]  # every point 0.05 mm away
    (old / "results.json").write_text(json.dumps(results))
    out = tmp_path / "report.html"
    r = run("report", results_dir, "-o", out, "--previous", old)
    assert r.exit_code == 0, r.output
    assert "0.0500 mm RMS, 0.0500 mm max" in r.output
    text = out.read_text()
    assert 'id="drift"' in text and 'id="fig-drift"' in text
    # results.json itself is not changed by a report
    assert json.loads((results_dir / "results.json").read_text())["drift"] is None


def test_report_previous_without_results_is_exit_1(results_dir, tmp_path):
    r = run("report", results_dir, "-o", tmp_path / "r.html", "--previous", tmp_path)
    assert r.exit_code == 1 and "results.json" in r.output
