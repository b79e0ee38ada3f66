import json

import pytest
from typer.testing import CliRunner

from metro.cli.app import app

runner = CliRunner()


@pytest.mark.slow
def test_demo_certifies_the_simulated_cell(tmp_path):
    out = tmp_path / "demo"
    r = runner.invoke(app, ["demo", "-o", str(out)])
    assert r.exit_code == 0, r.output
    # The camera calibrated from the rendered board views makes the physical model win.
    assert "auto -> camera" in r.stdout and "certified model: camera" in r.stdout
    assert "VERDICT: PASS" in r.stdout
    results = json.loads((out / "results" / "results.json").read_text())
    rows = {row["model"]: row for row in results["plane"]["comparison"]}
    assert rows["quadratic"]["verdict"] == "fail"
    floor = results["cell"]["metadata"]["simulated_noise_floor_rms_mm"]
    assert rows["auto -> camera"]["check_rms_mm"] <= 1.15 * floor
    assert rows["poly:3"]["check_rms_mm"] <= 1.15 * floor
    assert rows["quadratic"]["check_rms_mm"] >= 4 * rows["auto -> camera"]["check_rms_mm"]
    # Tsai's method (the dissertation compared it) beside metro's best: measured 0.0349 mm vs
    # the camera's 0.0342 and the quadratic's 0.285 (floor 0.0333)
    assert rows["tsai"]["check_rms_mm"] <= 1.05 * rows["auto -> camera"]["check_rms_mm"]
    assert rows["quadratic"]["check_rms_mm"] >= 8 * rows["tsai"]["check_rms_mm"]
    assert rows["tsai"]["verdict"] == "pass" and rows["tsai"]["n_params"] == 10
    views = results["plane"]["camera"]["views"]
    assert len(views) == 4 and all(v["detection"].startswith("found") for v in views)
    assert results["plane"]["camera"]["rms_reprojection_px"] < 0.05
    for name in (
        "cell/cell.toml",
        "cell/image_points.csv",
        "cell/reference.csv",
        "results/models/plane.json",
        "results/verification/plane.json",
        "results/report.html",
        "results/cell.rrd",
        "results/cell.transform.json",
    ):
        assert (out / name).is_file(), name
    assert results["stereo"]["verification"]["verdict"] == "pass"
    # The CMM file's "# artefact: ..." line reaches the report's traceability section.
    assert results["cell"]["metadata"]["reference_artefact"] == "SIM-PLATE-350x225"
    report = (out / "results" / "report.html").read_text()
    assert 'id="comparison"' in report and 'id="stereo-comparison"' in report
    assert "DLT + distortion" in r.stdout and "lengths: max |dL|" in r.stdout
    # Twice without --force: refused, the first result kept.
    r = runner.invoke(app, ["demo", "-o", str(out)])
    assert r.exit_code == 1 and "--force" in r.stderr
    assert json.loads((out / "results" / "results.json").read_text()) == results
