"""Verified-transform export and reader: round trip, tamper detection, refusal of failures."""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest

from metro.errors import InputError, SchemaError
from metro.io.model_json import model_from_dict
from metro.io.output import write_json_atomic
from metro.robot.transform import (
    UnverifiedTransformError,
    content_sha256,
    export_transform,
    load_verified_transform,
)


@pytest.fixture
def model_and_verification(results_2d):
    return results_2d["plane"]["model"], results_2d["plane"]["verification"]


def _failed(verification: dict) -> dict:
    v = copy.deepcopy(verification)
    v["verdict"] = "fail"
    v["failing_ids"] = [v["points"][0]["id"]]
    return v


def test_round_trip_gives_the_same_model_and_mapping(tmp_path, model_and_verification):
    model_d, ver_d = model_and_verification
    doc = export_transform(model_d, ver_d)
    path = write_json_atomic(tmp_path / "cell.transform.json", doc)
    loaded = load_verified_transform(path)
    original = model_from_dict(model_d)
    assert loaded.model == original  # exact: parameters round-trip at full precision
    uv = np.array([[100.0, 200.0], [1500.0, 900.0]])
    np.testing.assert_array_equal(loaded.model.apply(uv), original.apply(uv))
    assert loaded.verdict == "pass" and not loaded.forced
    assert loaded.document["tolerance_mm"] == ver_d["tolerance_mm"]
    assert loaded.document["frames"] == {"from": "image", "to": "plane"}


def test_validity_region_is_the_verified_points_box(model_and_verification):
    model_d, ver_d = model_and_verification
    region = export_transform(model_d, ver_d)["validity_region"]
    ref = np.array([p["reference_mm"] for p in ver_d["points"]])
    assert region["bounding_box"]["min"] == ref.min(axis=0).tolist()
    assert region["bounding_box"]["max"] == ref.max(axis=0).tolist()
    assert region["n_points"] == len(ref) and region["frame"] == "plane"
    # every verified point is inside or on the hull (counter-clockwise: cross products >= 0)
    hull = np.array(region["hull"])
    edges = np.roll(hull, -1, axis=0) - hull
    rel = ref[:, None, :] - hull[None, :, :]
    cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
    assert (cross >= -1e-9).all()


def test_hash_is_over_the_canonical_content_as_documented(model_and_verification):
    doc = export_transform(*model_and_verification)
    body = {k: v for k, v in doc.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    import hashlib

    assert doc["sha256"] == hashlib.sha256(text.encode()).hexdigest() == content_sha256(doc)


def _change_one_digit(text: str, pattern: str, which: int) -> str:
    """Change one non-zero digit (``which``: 0 first, -1 last) of the first match of ``pattern``."""
    m = re.search(pattern, text)
    assert m, pattern
    digits = [k for k in range(m.start(1), m.end(1)) if text[k].isdigit() and text[k] != "0"]
    k = digits[which]
    new = str((int(text[k]) % 9) + 1)  # a different non-zero digit
    return text[:k] + new + text[k + 1 :]


TAMPER_SITES = [
    r'"coefficients": \[\s*\[\s*(-?[0-9.e-]+)',  # a model coefficient
    r'"tolerance_mm": ([0-9.e-]+)',  # the tolerance the robot trusts
    r'"max": \[\s*([0-9.e-]+)',  # the validity region
]


@pytest.mark.parametrize("pattern", TAMPER_SITES)
def test_one_changed_leading_digit_is_refused(tmp_path, model_and_verification, pattern):
    path = write_json_atomic(tmp_path / "t.json", export_transform(*model_and_verification))
    load_verified_transform(path)  # the untampered file loads (the twin of the refusal below)
    tampered = _change_one_digit(path.read_text(), pattern, 0)
    assert tampered != path.read_text()
    path.write_text(tampered)
    # a re-spelled 17-digit float may also fail the spelling check first; either refuses
    with pytest.raises(InputError, match="sha256 mismatch|edited after export"):
        load_verified_transform(path)


def test_changed_tolerance_digit_is_refused_by_the_hash(tmp_path, model_and_verification):
    path = write_json_atomic(tmp_path / "t.json", export_transform(*model_and_verification))
    text = path.read_text()
    assert text.count('"tolerance_mm": 0.1,') == 1
    path.write_text(text.replace('"tolerance_mm": 0.1,', '"tolerance_mm": 0.2,'))
    with pytest.raises(InputError, match="sha256 mismatch"):
        load_verified_transform(path)


@pytest.mark.parametrize("pattern", TAMPER_SITES)
def test_one_changed_last_digit_is_refused(tmp_path, model_and_verification, pattern):
    # The last of 17 digits may not change the double (then the value hash cannot see it); the
    # reader's canonical-spelling check catches it either way.
    path = write_json_atomic(tmp_path / "t.json", export_transform(*model_and_verification))
    path.write_text(_change_one_digit(path.read_text(), pattern, -1))
    with pytest.raises(InputError, match="sha256 mismatch|edited after export"):
        load_verified_transform(path)


def test_a_digit_change_that_keeps_the_double_is_caught_by_spelling(
    tmp_path, model_and_verification
):
    model_d, ver_d = model_and_verification
    doc = export_transform(model_d, ver_d)
    text = write_json_atomic(tmp_path / "t.json", doc).read_text()
    value = doc["model"]["params"]["coefficients"][0][0]
    token = repr(value)
    # find a one-digit respelling that parses to the very same double
    twins = [
        token[:-1] + d
        for d in "0123456789"
        if token[:-1] + d != token and float(token[:-1] + d) == value
    ]
    if not twins:
        pytest.skip(f"{token} has no same-value one-digit twin")
    (tmp_path / "t.json").write_text(text.replace(token, twins[0], 1))
    with pytest.raises(InputError, match="edited after export"):
        load_verified_transform(tmp_path / "t.json")


def test_a_changed_verdict_is_refused_by_the_hash(tmp_path, model_and_verification):
    model_d, ver_d = model_and_verification
    doc = export_transform(model_d, ver_d)
    doc["validity_region"]["bounding_box"]["max"][0] += 100.0  # widen where it is "valid"
    path = write_json_atomic(tmp_path / "t.json", doc)
    with pytest.raises(InputError, match="sha256 mismatch"):
        load_verified_transform(path)


def test_failed_verification_is_refused(model_and_verification):
    model_d, ver_d = model_and_verification
    with pytest.raises(UnverifiedTransformError, match="verdict is 'fail'"):
        export_transform(model_d, _failed(ver_d))


def test_missing_verification_is_refused(model_and_verification):
    with pytest.raises(UnverifiedTransformError, match="no verification"):
        export_transform(model_and_verification[0], None)


def test_conditional_pass_is_not_a_pass(model_and_verification):
    model_d, ver_d = model_and_verification
    v = copy.deepcopy(ver_d)
    v["verdict"] = "conditional pass"
    with pytest.raises(UnverifiedTransformError, match="conditional pass"):
        export_transform(model_d, v)


def test_forced_export_is_recorded_and_refused_by_default(tmp_path, model_and_verification):
    model_d, ver_d = model_and_verification
    doc = export_transform(model_d, _failed(ver_d), force=True)
    assert doc["forced"] is True and "fail" in doc["forced_reason"]
    path = write_json_atomic(tmp_path / "forced.json", doc)
    with pytest.raises(UnverifiedTransformError, match="not verified"):
        load_verified_transform(path)
    loaded = load_verified_transform(path, allow_forced=True)
    assert loaded.forced and loaded.verdict == "fail"


def test_force_on_a_passing_verification_is_not_recorded_as_forced(model_and_verification):
    assert export_transform(*model_and_verification, force=True)["forced"] is False


def test_verification_of_another_dimension_is_rejected(results_3d, model_and_verification):
    v = results_3d["stereo"]["verification"]
    v["context"] = {}  # no model named: the shape check is what must catch it
    with pytest.raises(InputError, match="not this model's verification"):
        export_transform(model_and_verification[0], v)


def test_not_a_transform_file(tmp_path):
    path = write_json_atomic(tmp_path / "x.json", {"schema": "metro.plane_model"})
    with pytest.raises(SchemaError, match="not a metro.verified_transform"):
        load_verified_transform(path)


def test_inside_validity_region(tmp_path, model_and_verification):
    path = write_json_atomic(tmp_path / "t.json", export_transform(*model_and_verification))
    vt = load_verified_transform(path)
    box = vt.document["validity_region"]["bounding_box"]
    centre = (np.array(box["min"]) + np.array(box["max"])) / 2
    assert vt.inside_validity_region([centre, np.array(box["max"]) + 1.0]).tolist() == [True, False]


def test_verification_of_another_model_is_rejected(model_and_verification):
    model_d, ver_d = model_and_verification
    v = copy.deepcopy(ver_d)
    v["context"]["model"] = "linear"
    with pytest.raises(InputError, match="verification is of model 'linear'"):
        export_transform(model_d, v)


def test_validity_uses_the_hull_not_only_the_box(tmp_path, model_and_verification):
    path = write_json_atomic(tmp_path / "t.json", export_transform(*model_and_verification))
    vt = load_verified_transform(path)
    region = vt.document["validity_region"]
    hull = np.array(region["hull"])
    # the box's corner: inside the box, but no check point sits there, so outside the hull
    corner = np.array(region["bounding_box"]["min"]) + 1e-6
    assert not any(np.allclose(v, region["bounding_box"]["min"]) for v in hull)
    assert vt.inside_validity_region([hull.mean(axis=0), corner]).tolist() == [True, False]


def _with(ver: dict, **context) -> dict:
    v = copy.deepcopy(ver)
    v["context"].update(context)
    return v


def test_model_sha256_must_be_recorded_by_the_verification(model_and_verification):
    model_d, ver_d = model_and_verification
    sha = "ab" * 32
    doc = export_transform(model_d, _with(ver_d, model_sha256=sha), model_sha256=sha)
    assert doc["forced"] is False and doc["model_sha256"] == sha
    v = copy.deepcopy(ver_d)
    v["provenance"] = {"inputs": [{"path": "m.json", "sha256": sha}]}
    assert export_transform(model_d, v, model_sha256=sha)["forced"] is False
    with pytest.raises(UnverifiedTransformError, match="of another model"):
        export_transform(model_d, _with(ver_d, model_sha256="cd" * 32), model_sha256=sha)
    with pytest.raises(UnverifiedTransformError, match="of another model"):
        export_transform(model_d, ver_d, model_sha256=sha)  # records nothing
    forced = export_transform(model_d, ver_d, model_sha256=sha, force=True)
    assert forced["forced"] and "of another model" in forced["forced_reason"]
    # without a model sha256 to compare (dicts from memory) there is nothing to check
    assert export_transform(model_d, ver_d)["forced"] is False


def test_held_out_false_is_refused_true_is_accepted(model_and_verification):
    model_d, ver_d = model_and_verification
    with pytest.raises(UnverifiedTransformError, match="used in the fit"):
        export_transform(model_d, _with(ver_d, held_out=False))
    assert export_transform(model_d, _with(ver_d, held_out=True))["forced"] is False
    forced = export_transform(model_d, _with(ver_d, held_out=False), force=True)
    assert forced["forced"] and "held_out" in forced["forced_reason"]


def _guard_banded(ver: dict, U: float) -> dict:
    v = copy.deepcopy(ver)
    v["rule"] = "guard-banded"
    for p in v["points"]:
        p["U_mm"] = U
        p["decision"] = "pass"
    return v


def test_guard_banded_pass_is_rechecked_with_U(model_and_verification):
    model_d, ver_d = model_and_verification
    tol = ver_d["tolerance_mm"]
    worst = max(p["radial_mm"] for p in ver_d["points"])
    ok = _guard_banded(ver_d, (tol - worst) / 2)
    assert export_transform(model_d, ok)["verdict"] == "pass"
    too_big = _guard_banded(ver_d, tol - worst + 1e-3)
    with pytest.raises(InputError, match=r"inconsistent: .*radial_mm \+ U_mm > tolerance"):
        export_transform(model_d, too_big)
    conditional = copy.deepcopy(ok)
    conditional["points"][0]["decision"] = "conditional pass"
    with pytest.raises(InputError, match="not decided 'pass'"):
        export_transform(model_d, conditional)
    no_u = copy.deepcopy(ok)
    del no_u["points"][1]["U_mm"]
    with pytest.raises(InputError, match="needs a finite U_mm"):
        export_transform(model_d, no_u)
    # an inconsistent pass is refused even with force: the file contradicts itself
    with pytest.raises(InputError, match="inconsistent"):
        export_transform(model_d, too_big, force=True)


def _dlt_model_dict() -> dict:
    from metro.solvers.dlt import DLTCamera

    rng = np.random.default_rng(0)
    world = rng.uniform([-100, -100, 0], [100, 100, 80], (20, 3))
    K = np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
    cam = world + [0.0, 0.0, 900.0]
    image = (cam @ K.T)[:, :2] / cam[:, 2:]
    return DLTCamera.fit(image, world, (640, 480)).to_dict()


def test_camera_model_is_verified_in_its_world_frame(results_3d, model_and_verification):
    model_d = _dlt_model_dict()
    assert model_d["frames"] == {"from": "world", "to": "image"}
    ver = results_3d["stereo"]["verification"]
    ver["context"] = {}
    doc = export_transform(model_d, ver)
    assert doc["validity_region"]["frame"] == "world"  # not "image": the points are world mm
    assert len(doc["validity_region"]["bounding_box"]["min"]) == 3
    # negative twin: a 2-D (plane) verification is not a camera's
    with pytest.raises(InputError, match="not this model's verification"):
        export_transform(model_d, model_and_verification[1] | {"context": {}})
