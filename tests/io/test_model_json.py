"""Model files: golden files of each schema version still load and map the same."""

import json
from pathlib import Path

import numpy as np
import pytest

from metro.errors import InputError
from metro.io.model_json import load_model

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.parametrize("name", ["plane_model_poly3_v1.json", "plane_model_linear_v1.json",
                                  "plane_model_homography_v1.json"])
def test_golden_v1_loads_and_maps_exactly(name):
    d = json.loads((DATA / name).read_text())
    model = load_model(DATA / name)
    got = model.apply(np.array(d["golden"]["probe_px"]))
    assert np.array_equal(got, np.array(d["golden"]["expected_mm"]))
    assert {k: v for k, v in model.to_dict().items()} == {k: v for k, v in d.items() if k != "golden"}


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
