"""Inputs the campaign found that are not errors: metro must run them to the end, correctly."""

import json

from typer.testing import CliRunner

from metro.cli.app import app
from tests.hostile.catalogue import cell_edit


def test_stereo_without_mpe_certifies_with_lengths_not_judged(valid, tmp_path):
    cell = cell_edit(lambda t: t.replace("mpe = { A_mm = 0.2, K = 1000 }\n", ""))(tmp_path, valid)[
        "bad"
    ]
    r = CliRunner().invoke(app, ["certify", str(cell), "-o", str(tmp_path / "res")])
    assert r.exit_code in (0, 3), r.output  # the small cell may fail its tolerance: a result
    assert "no [stereo] mpe in the cell file -> NOT JUDGED" in r.stdout
    results = json.loads((tmp_path / "res" / "results.json").read_text())
    assert results["stereo"]["lengths"]["verdict"] == "not judged"
    assert results["stereo"]["lengths"]["mpe"] is None
    # the overall verdict is that of the judged parts only
    from metro.metrology.decision import overall_verdict

    judged = [
        results["plane"]["verification"]["verdict"],
        results["stereo"]["verification"]["verdict"],
    ]
    assert results["verdict"] == overall_verdict(judged)
