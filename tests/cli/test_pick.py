"""``metro pick`` end to end: a rendered scene and an empty plate, picks.json and overlays."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from metro.cli.app import app
from metro.robot.parts import default_parts
from tests.robot.vision.scene import certified_transform, render


@pytest.fixture(scope="module")
def cell():
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell

    return simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(5))


@pytest.mark.slow
def test_pick_a_scene_writes_picks_and_overlay(cell, tmp_path):
    cat = default_parts()
    placed = [
        (cat.by_name["M8 nut"], (100.0, 80.0), 0.2),
        (cat.by_name["M8x40 bolt"], (250.0, 150.0), 2.0),
        (cat.by_name["M10 washer"], (60.0, 180.0), 0.0),
    ]
    image = tmp_path / "scene.png"
    cv2.imwrite(str(image), render(cell.camera, placed))
    transform = certified_transform(tmp_path, cell, "camera")
    out = tmp_path / "picks.json"
    result = CliRunner().invoke(
        app,
        [
            "pick",
            str(image),
            "--transform",
            str(transform),
            "-o",
            str(out),
            "--overlay",
            str(tmp_path / "ov"),
        ],
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert doc["schema"] == "metro.picks" and doc["version"] == 1
    assert doc["transforms"][0]["verdict"] == "pass"
    assert doc["transforms"][0]["height_correction"] == "camera model"
    parts = doc["images"][0]["parts"]
    assert sorted(p["class"] for p in parts) == ["M10 washer", "M8 nut", "M8x40 bolt"]
    for p in parts:
        truth = next(c for part, c, _ in placed if part.name == p["class"])
        assert np.hypot(p["x_mm"] - truth[0], p["y_mm"] - truth[1]) < 0.1
        assert p["pickable"] and p["inside_validity_region"] and p["reason"] is None
        assert p["z_mm"] is None  # one camera does not measure it
    bolt = next(p for p in parts if p["kind"] == "bolt")
    assert bolt["yaw_deg"] == pytest.approx(np.degrees(2.0), abs=1.0)  # toward the head
    washer = next(p for p in parts if p["kind"] == "washer")
    assert washer["yaw_deg"] is None
    assert (tmp_path / "ov" / "scene.overlay.png").is_file()
    assert "M8x40 bolt" in result.output


@pytest.mark.slow
def test_pick_an_empty_plate_is_not_an_error(cell, tmp_path):
    w, h = cell.camera.image_size
    image = tmp_path / "empty.png"
    cv2.imwrite(str(image), np.full((h, w), 220, np.uint8))
    transform = certified_transform(tmp_path, cell, "poly:3")
    out = tmp_path / "picks.json"
    result = CliRunner().invoke(
        app, ["pick", str(image), "--transform", str(transform), "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert doc["images"][0]["parts"] == []
    assert doc["transforms"][0]["height_correction"] == "none (2-D transform)"


@pytest.mark.slow
def test_pick_with_a_colour_image_names_the_solids(cell, tmp_path):
    """``--colour``: the back-lit image's geometry, the front-lit image's colours; picks.json
    records the colour image. The twin: the same back-lit image without it leaves the solids
    unknown."""
    from metro.errors import InputError
    from metro.io.output import sha256_file
    from metro.io.picks import load_picks
    from metro.sim.parts_scene import render_lit_scenes

    names = ["red cube", "blue cube", "yellow sphere", "M8 nut"]
    poses = [(n, 80.0 + 50.0 * k, 100.0, 10.0 * k) for k, n in enumerate(names)]
    back, front = render_lit_scenes(default_parts(), poses, cell.camera, np.random.default_rng(7))
    image, colour = tmp_path / "back.png", tmp_path / "front.png"
    cv2.imwrite(str(image), back.image)
    cv2.imwrite(str(colour), front.image)
    transform = certified_transform(tmp_path, cell, "camera")
    argv = ["pick", str(image), "--transform", str(transform)]
    result = CliRunner().invoke(app, [*argv, "--colour", str(colour), "-o", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "c").read_text())
    entry = doc["images"][0]
    assert entry["colour_image"] == {"file": str(colour), "sha256": sha256_file(colour)}
    load_picks(tmp_path / "c")  # the recording's reader takes it (an optional key of v1)
    entry["colour_image"]["sha256"] = 7  # its twin: a value that is not what it should be
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"images\[0\]\.colour_image\.sha256"):
        load_picks(tmp_path / "bad.json")
    assert entry["lighting"] == "back"
    assert sorted(p["class"] for p in entry["parts"]) == sorted(names)
    assert {p["class"]: p["colour"] for p in entry["parts"] if p["kind"] == "solid"} == {
        "red cube": "red",
        "blue cube": "blue",
        "yellow sphere": "yellow",
    }
    assert "note:" not in result.stderr
    # the twin: a colour image of the scene moved: the solids unknown, said once
    shifted = tmp_path / "shifted.png"
    cv2.imwrite(str(shifted), np.roll(front.image, 30, axis=1))
    result = CliRunner().invoke(app, [*argv, "--colour", str(shifted), "-o", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output
    parts = json.loads((tmp_path / "s").read_text())["images"][0]["parts"]
    assert sorted(p["class"] for p in parts) == ["M8 nut", "unknown", "unknown", "unknown"]
    assert "note: 3 part(s) of" in result.stderr and "is it of this scene" in result.stderr
    result = CliRunner().invoke(app, [*argv, "-o", str(tmp_path / "b")])
    parts = json.loads((tmp_path / "b").read_text())["images"][0]["parts"]
    assert "colour_image" not in json.loads((tmp_path / "b").read_text())["images"][0]
    assert sorted(p["class"] for p in parts) == ["M8 nut", "unknown", "unknown", "unknown"]


def test_lighting_choices_are_the_cores():
    import typing

    from metro.cli.pick import Lighting
    from metro.robot.vision.segment import LIGHTINGS

    assert typing.get_args(Lighting) == LIGHTINGS


def _verified_dlt_pair(tmp_path):
    """The stereo cell's two cameras as DLT models (their truth), verified together on the
    stepped part's check points (triangulated from noisy image points) and exported."""
    from metro.io.output import write_json_atomic
    from metro.points import PointSet
    from metro.robot.transform import export_transform
    from metro.sim.stereo_cell import observe, stereo_cell, true_dlt_camera
    from metro.workflows.calibration3d import verify_cameras

    cell = stereo_cell()
    cameras = [true_dlt_camera(c) for c in cell.cameras]
    seen = observe(cell, np.random.default_rng(3))
    images = [PointSet(cell.ids, px) for px in seen]
    reference = PointSet(cell.ids, cell.xyz_mm, roles=cell.roles)
    verification = verify_cameras(cameras, images, reference, tolerance_mm=0.5)
    assert verification.to_dict()["verdict"] == "pass"
    paths = []
    for k, camera in enumerate(cameras):
        doc = export_transform(camera.to_dict(), verification.to_dict())
        paths.append(write_json_atomic(tmp_path / f"cam{k}.transform.json", doc))
    return cell, paths


@pytest.mark.slow
def test_pick_a_stereo_pair_with_two_verified_dlt_transforms(tmp_path):
    """Two cameras, each with its verified DLT transform: the parts are matched across the
    views and triangulated, ``z_mm`` measured, the 3-D centre within 0.3 mm of the truth. The
    twin: the transforms given in the wrong order (each image with the other camera's
    transform) are refused, nothing written."""
    from metro.sim.parts_scene import render_stereo_parts_scene

    cat = default_parts()
    cell, transforms = _verified_dlt_pair(tmp_path)
    names = ["M12 nut", "M10 washer", "M8x40 bolt", "M8 nut"]
    scenes = render_stereo_parts_scene(
        cat, names, list(cell.cameras), np.random.default_rng(8), "back"
    )
    images = []
    for k, scene in enumerate(scenes):
        images.append(tmp_path / f"view{k}.png")
        cv2.imwrite(str(images[k]), scene.image)
    out = tmp_path / "picks.json"
    argv = ["pick", *map(str, images)]
    for t in transforms:
        argv += ["--transform", str(t)]
    result = CliRunner().invoke(app, [*argv, "-o", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert [t["model"] for t in doc["transforms"]] == ["dlt_camera", "dlt_camera"]
    assert all(t["verdict"] == "pass" for t in doc["transforms"])
    parts = doc["images"][0]["parts"]
    assert sorted(p["class"] for p in parts) == sorted(names)
    errors = []
    for p in parts:
        truth = next(t for t in scenes[0].truth if t.name == p["class"])
        assert p["z_mm"] is not None
        xyz = np.array([p["x_mm"], p["y_mm"], p["z_mm"]])
        errors.append(float(np.linalg.norm(xyz - np.asarray(truth.centre_3d_mm))))
    assert max(errors) < 0.3, errors
    # inside the cameras' verified volume is judged at the part's 3-D centre (was a crash:
    # the 3-D region was probed with 2-D points)
    assert all(isinstance(p["inside_validity_region"], bool) for p in parts)
    assert len(doc["parts_3d"]) == len(names)
    # the twin: the transforms swapped
    swapped = [*argv[: 1 + len(images)]]
    for t in reversed(transforms):
        swapped += ["--transform", str(t)]
    bad = tmp_path / "swapped.json"
    result = CliRunner().invoke(app, [*swapped, "-o", str(bad)])
    assert result.exit_code == 1 and "error:" in result.output
    assert not bad.exists()
