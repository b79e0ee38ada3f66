"""`metro demo` is bit-identical to its golden digest: every number it writes, and what it prints.

The golden file (``tests/data/demo_golden_v1.json``) holds one sha256 per section of the demo's
``results.json`` (two levels deep, so a failure names the section that moved), per model,
verification and export file, per cell input, and of the printed summary. Before hashing, what
legitimately changes from run to run is removed: the creation time, the report id made from it,
the command line and output folder, and the hashes of files that embed them. Floats are hashed
through ``json.dumps`` (shortest repr, an exact round trip), so a change in the last bit shows.

The demo's closed loop (``metro simulate``, when MuJoCo is installed: the sim extra) is digested
too, by its own keys (``simulate...``): its printed part, each section of its ``run.json`` (every
figure of the run, the certificate's verdict and numbers among them; its timings and provenance
dropped) and each of its cell's files (the rendered board views, the arm's touches). Two runs on
one machine give the same bytes (MuJoCo's physics is deterministic for one build). Without
MuJoCo the demo says it skipped the run and those keys are not compared (CI requires MuJoCo).

A deliberate change to the maths changes the digest: regenerate the file with
``METRO_UPDATE_GOLDEN=1 python -m pytest tests/cli/test_demo_golden.py`` and say why in the
commit.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from metro.cli.app import app

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "demo_golden_v1.json"
# Keys whose values differ on every run (time, the id made from it, argv, hashes of files that
# hold them) or every day (the demo's cell is calibrated on the day it runs); dropped wherever
# they occur.
VOLATILE_KEYS = {
    "created_utc",
    "report_id",
    "command_line",
    "model_sha256",
    "sha256",
    "calibration_date",
    "issue_date",
    "recalibration_due",
}
# The cell files' own line of that day.
CALIBRATION_DAY = re.compile(rb"^calibration_date = \d{4}-\d\d-\d\d", re.MULTILINE)
OUT = "<OUT>"
SEED = 2019
# Where the demo's printed closed loop begins (run or skipped), and what of its run.json varies.
SIMULATE_MARKER = "\nthe closed loop (metro simulate"
SIMULATE_VOLATILE = {"time_s", "provenance"}


def _normalised(value, out: str):
    if isinstance(value, dict):
        return {k: _normalised(v, out) for k, v in value.items() if k not in VOLATILE_KEYS}
    if isinstance(value, list):
        return [_normalised(v, out) for v in value]
    if isinstance(value, str):
        return value.replace(out, OUT)
    return value


def _dropped(value, keys: set[str]):
    if isinstance(value, dict):
        return {k: _dropped(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_dropped(v, keys) for v in value]
    return value


def _undated(text: bytes) -> bytes:
    return CALIBRATION_DAY.sub(b"calibration_date = <DAY>", text)


def _sha(value) -> str:
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def demo_digest(out: Path, stdout: str) -> dict[str, str]:
    """section / file name -> sha256 of its normalised content."""
    folder = str(out)
    stdout = stdout.replace(folder, OUT)
    printed, marker, simulated = stdout.partition(SIMULATE_MARKER)
    digest: dict[str, str] = {"stdout": _sha(printed)}
    run = out / "simulate" / "run.json"
    if run.is_file():
        digest["simulate:stdout"] = _sha(marker + simulated)
        doc = _normalised(json.loads(run.read_text()), folder)
        for key, value in doc.items():
            if key not in SIMULATE_VOLATILE:
                digest[f"simulate/run.json:{key}"] = _sha(_dropped(value, SIMULATE_VOLATILE))
        for path in sorted((out / "simulate" / "cell").rglob("*")):
            if path.is_file():
                name = f"simulate/cell/{path.relative_to(out / 'simulate' / 'cell')}"
                digest[name] = hashlib.sha256(_undated(path.read_bytes())).hexdigest()
    results = _normalised(json.loads((out / "results" / "results.json").read_text()), folder)
    for key, value in results.items():
        digest[f"results.json:{key}"] = _sha(value)
        if isinstance(value, dict):
            for sub, subvalue in value.items():
                digest[f"results.json:{key}.{sub}"] = _sha(subvalue)
    for path in sorted((out / "results").rglob("*.json")):
        if path.name != "results.json":
            content = _normalised(json.loads(path.read_text()), folder)
            digest[f"results/{path.relative_to(out / 'results')}"] = _sha(content)
    for path in sorted((out / "cell").rglob("*")):
        if path.is_file():
            text = path.read_bytes()
            if path.suffix in (".toml", ".csv"):
                text = _undated(text.decode().replace(folder, OUT).encode())
            digest[f"cell/{path.relative_to(out / 'cell')}"] = hashlib.sha256(text).hexdigest()
    return digest


def _have_mujoco() -> bool:
    from metro.errors import MetroError
    from metro.sim.cell.physics import import_mujoco

    try:
        import_mujoco()
    except MetroError:
        if os.environ.get("METRO_REQUIRE_MUJOCO"):
            pytest.fail("METRO_REQUIRE_MUJOCO is set but MuJoCo is not installed")
        return False
    return True


@pytest.mark.slow
def test_demo_results_match_the_golden_digest(tmp_path):
    out = tmp_path / "demo"
    r = CliRunner().invoke(app, ["demo", "-o", str(out), "--seed", str(SEED)])
    assert r.exit_code == 0, r.output
    digest = demo_digest(out, r.stdout)
    if os.environ.get("METRO_UPDATE_GOLDEN") == "1":
        GOLDEN.write_text(json.dumps(digest, indent=1, sort_keys=True) + "\n")
    golden = json.loads(GOLDEN.read_text())
    if not _have_mujoco():  # the closed loop was skipped, and said so: the rest is compared
        assert "the closed loop (metro simulate) is skipped: the simulated cell needs MuJoCo" in (
            r.stdout
        )
        golden = {k: v for k, v in golden.items() if not k.startswith("simulate")}
    assert sorted(digest) == sorted(golden), "the demo writes other sections or files"
    changed = [name for name in golden if digest[name] != golden[name]]
    assert not changed, f"the demo's output changed in: {', '.join(changed)}"


def test_the_digest_sees_a_last_bit_change(tmp_path):
    """Twin: one float off by one ulp in one section changes that section's digest, only it."""
    out = tmp_path / "demo"
    (out / "results").mkdir(parents=True)
    (out / "cell").mkdir()
    results = {"created_utc": "t0", "plane": {"rms": 0.1, "n": 3}, "stereo": {"rms": 0.2}}
    (out / "results" / "results.json").write_text(json.dumps(results))
    before = demo_digest(out, "summary")
    results["plane"]["rms"] = math.nextafter(0.1, 1.0)  # 0.1 plus one ulp
    results["created_utc"] = "t1"  # volatile: must not count
    (out / "results" / "results.json").write_text(json.dumps(results))
    after = demo_digest(out, "summary")
    assert results["plane"]["rms"] != 0.1
    assert {k for k in before if before[k] != after[k]} == {
        "results.json:plane",
        "results.json:plane.rms",
    }


def test_the_digest_sees_the_closed_loops_figures_not_its_timings(tmp_path):
    """Twin for the closed loop's run.json: a figure one ulp off changes its section's digest;
    its timings and provenance (they differ on every run) do not count."""
    out = tmp_path / "demo"
    for sub in ("results", "cell", "simulate/cell"):
        (out / sub).mkdir(parents=True)
    (out / "results" / "results.json").write_text(json.dumps({"plane": {"rms": 0.1}}))
    run = {
        "summary": {"grasp_rms_mm": 0.02},
        "certificate": {"verdict": "pass", "time_s": {"certify": 3.0}},
        "provenance": {"created_utc": "t0"},
    }
    path = out / "simulate" / "run.json"
    path.write_text(json.dumps(run))
    printed = "demo\nthe closed loop (metro simulate --seed 1): table"
    before = demo_digest(out, printed)
    run["certificate"]["time_s"]["certify"] = 9.0
    run["provenance"]["created_utc"] = "t1"
    path.write_text(json.dumps(run))
    assert demo_digest(out, printed) == before
    run["summary"]["grasp_rms_mm"] = math.nextafter(0.02, 1.0)
    path.write_text(json.dumps(run))
    after = demo_digest(out, printed)
    assert {k for k in before if before[k] != after[k]} == {"simulate/run.json:summary"}
    assert demo_digest(out, printed + " changed")["stdout"] == before["stdout"]
