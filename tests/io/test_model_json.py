"""Model files: golden files of each schema version still load and map the same."""

import json
from pathlib import Path

import numpy as np
import pytest

from metro.errors import InputError
from metro.io.model_json import load_model

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.parametrize(
    "name",
    ["plane_model_poly3_v1.json", "plane_model_linear_v1.json", "plane_model_homography_v1.json"],
)
def test_golden_v1_loads_and_maps_exactly(name):
    d = json.loads((DATA / name).read_text())
    model = load_model(DATA / name)
    got = model.apply(np.array(d["golden"]["probe_px"]))
    assert np.array_equal(got, np.array(d["golden"]["expected_mm"]))
    assert {k: v for k, v in model.to_dict().items()} == {
        k: v for k, v in d.items() if k != "golden"
    }


def test_missing_keys_are_named(tmp_path):
    d = json.loads((DATA / "plane_model_poly3_v1.json").read_text())
    del d["params"]["coefficients"], d["params"]["degree"]
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError, match="missing key\\(s\\): coefficients, degree"):
        load_model(path)


def test_unknown_version(tmp_path):
    d = json.loads((DATA / "plane_model_linear_v1.json").read_text())
    d["version"] = 99
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError, match="version 99 is not known"):
        load_model(path)


def test_not_json(tmp_path):
    path = tmp_path / "m.json"
    path.write_text("{\n  oops\n")
    with pytest.raises(InputError, match=r"m.json, line 2: not valid JSON"):
        load_model(path)


def test_not_a_model(tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"schema": "something.else"}')
    with pytest.raises(InputError, match="not a metro model file"):
        load_model(path)


def _poly3_edited(tmp_path, edit):
    d = json.loads((DATA / "plane_model_poly3_v1.json").read_text())
    edit(d)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    return path


CORRUPT = [
    (lambda d: d["params"].update(degree=9), "degree must be 1..5, got 9"),
    (lambda d: d["params"].update(degree=True), "degree must be 1..5"),
    (lambda d: d["params"]["coefficients"].pop(), r"coefficients must be \(10, 2\) numbers"),
    (lambda d: d["params"]["coefficients"][0].__setitem__(0, "abc"), "bad parameters"),
    (lambda d: d["params"]["coefficients"][0].__setitem__(0, None), "non-finite|bad parameters"),
    (lambda d: d["params"].update(input_scale=0), "input_scale must be a number > 0"),
    (lambda d: d["params"].update(input_offset=[1.0]), r"input_offset must be \(2,\) numbers"),
    (lambda d: d.update(spec="poly:4"), "says spec 'poly:4' but its parameters are a poly:3"),
    (lambda d: d["fit_info"].update(n_points="many", bogus=1), "bad parameters"),
]


@pytest.mark.parametrize(("edit", "message"), CORRUPT)
def test_corrupt_parameters_are_refused_naming_the_file(tmp_path, edit, message):
    path = _poly3_edited(tmp_path, edit)
    with pytest.raises(InputError, match=message) as info:
        load_model(path)
    assert str(info.value).startswith(str(path))


def test_nan_coefficient_is_refused(tmp_path):
    text = (DATA / "plane_model_poly3_v1.json").read_text()
    d = json.loads(text)
    first = repr(d["params"]["coefficients"][0][0])
    path = tmp_path / "m.json"
    path.write_text(text.replace(first, "NaN", 1))
    with pytest.raises(InputError, match="non-finite"):
        load_model(path)


def test_apply_with_a_corrupt_model_prints_one_line(tmp_path):
    from typer.testing import CliRunner

    from metro.cli.app import app

    path = _poly3_edited(tmp_path, lambda d: d["params"]["coefficients"].pop())
    pts = tmp_path / "p.csv"
    pts.write_text("id,u,v\na,1,2\n")
    r = CliRunner().invoke(
        app, ["apply", str(path), "--image-points", str(pts), "-o", str(tmp_path / "o.csv")]
    )
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert r.stderr.startswith(f"error: {path}") and len(r.stderr.strip().splitlines()) == 1
