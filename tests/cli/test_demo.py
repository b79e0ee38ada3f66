import json

from typer.testing import CliRunner

from metro.cli.app import app

runner = CliRunner()


def test_demo_writes_everything_and_names_the_winner(tmp_path):
    out = tmp_path / "demo"
    r = runner.invoke(app, ["demo", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "auto -> poly:3" in r.stdout and "winner: poly:3" in r.stdout
    summary = json.loads((out / "summary.json").read_text())
    rows = {row["model"]: row for row in summary["rows"]}
    assert rows["quadratic"]["verdict"] == "fail"
    assert rows["auto"]["check_rms_mm"] <= 1.15 * summary["noise_floor_rms_mm"]
    for name in ("cell/image_points.csv", "cell/reference.csv", "models/poly3.json",
                 "verification/auto.json"):
        assert (out / name).is_file(), name
    # Twice without --force: refused, the first result kept.
    r = runner.invoke(app, ["demo", "-o", str(out)])
    assert r.exit_code == 1 and "--force" in r.stderr
    assert json.loads((out / "summary.json").read_text()) == summary
