"""``metro calibrate tsai``: the command on Willson's data and on synthetic files, and every
bad input refused with one ``error:`` line naming the file (and line), exit 1, nothing written.

These are Tsai's entries for the hostile-input catalogue.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from metro.cli.app import app
from metro.io.model_json import load_model
from metro.io.tsai_sensor import read_sensor
from metro.solvers.camera import CameraModel
from metro.solvers.tsai import TsaiModel
from tests.conftest import shared_data

runner = CliRunner()

SENSOR_TOML = """# Willson's Photometrics Star I constants
Ncx = 576
Nfx = 576
dx = 0.023
dy = 0.023
Cx = 258.0
Cy = 204.0
sx = 1.0
image_size = [576, 384]
"""


def write_points(folder, world, image, ids=None, roles=None):
    ids = ids or [f"p{i:03d}" for i in range(len(world))]
    img = "id,u,v\n" + "".join(f"{i},{u!r},{v!r}\n" for i, (u, v) in
                               zip(ids, image.tolist(), strict=True))
    head = "id,x,y,z" + (",role" if roles else "") + "\n"
    ref = head + "".join(f"{i},{x!r},{y!r},{z!r}" + (f",{roles[k]}" if roles else "") + "\n"
                         for k, (i, (x, y, z)) in enumerate(zip(ids, world.tolist(), strict=True)))
    (folder / "image.csv").write_text(img)
    (folder / "reference.csv").write_text(ref)
    return folder / "image.csv", folder / "reference.csv"


@pytest.fixture
def willson(tmp_path):
    d = np.loadtxt(shared_data("tsai-willson") / "ncc_cd.dat")
    image, reference = write_points(tmp_path, d[:, :3], d[:, 3:])
    sensor = tmp_path / "sensor.toml"
    sensor.write_text(SENSOR_TOML)
    return image, reference, sensor


def args(image, reference, sensor, out, *extra):
    return ["calibrate", "tsai", "--image-points", str(image), "--reference", str(reference),
            "--sensor", str(sensor), "-o", str(out), *extra]


@pytest.mark.realdata
def test_calibrate_tsai_on_willsons_data(willson, tmp_path):
    out, cam = tmp_path / "tsai.json", tmp_path / "camera.json"
    r = runner.invoke(app, args(*willson, out, "--optimise", "full", "--camera-out", str(cam)))
    assert r.exit_code == 0, r.output
    assert "f = 69.875823 mm" in r.stdout and "non-coplanar" in r.stdout
    assert "normalized calibration error" in r.stdout
    model = load_model(out)
    assert isinstance(model, TsaiModel) and model.optimise == "full" and model.objective == "sensor"
    saved = json.loads(out.read_text())
    assert saved["fit_info"]["extra"]["error_statistics"]["object_space_mm"]["mean"] == (
        pytest.approx(0.053606, abs=1e-6))
    assert {"f_mm", "kappa1", "Cx", "Cy", "sx", "R", "T"} <= set(saved["params"])
    camera = load_model(cam)
    assert isinstance(camera, CameraModel)
    approx = json.loads(cam.read_text())["provenance"]["approximation_px"]
    assert approx["max_px"] < 0.01  # measured 0.0041 px over the 576 x 384 image
    # the converted camera reprojects like Tsai's model
    assert abs(camera.rms_reprojection_px
               - np.sqrt(np.mean(model.residuals_px(*_points(willson)) ** 2))) < 1e-3


def _points(willson):
    d = np.loadtxt(shared_data("tsai-willson") / "ncc_cd.dat")
    return d[:, 3:], d[:, :3]


@pytest.mark.realdata
def test_converted_camera_feeds_the_camera_plane_model(willson, tmp_path):
    # the z = 0 layer of Willson's volume, mapped to the plane through the converted camera
    cam = tmp_path / "camera.json"
    r = runner.invoke(app, args(*willson, tmp_path / "t.json", "--optimise", "full",
                                "--camera-out", str(cam)))
    assert r.exit_code == 0, r.output
    d = np.loadtxt(shared_data("tsai-willson") / "ncc_cd.dat")[:100]
    image, reference = write_points(tmp_path, d[:, :3], d[:, 3:])
    r = runner.invoke(app, ["calibrate", "plane", "--image-points", str(image), "--reference",
                            str(reference), "--model", "camera", "--camera", str(cam), "-o",
                            str(tmp_path / "plane.json")])
    assert r.exit_code == 0, r.output
    assert load_model(tmp_path / "plane.json").spec == "camera"


def test_check_points_are_held_out(tmp_path):
    from tests.solvers.test_tsai import SENSOR, data

    truth, world, image = data(False, noise_px=0.05)
    roles = ["check" if k % 5 == 0 else "control" for k in range(len(world))]
    img, ref = write_points(tmp_path, world, image, roles=roles)
    sensor = tmp_path / "sensor.toml"
    sensor.write_text("Ncx = 640\nNfx = 640\ndx = 0.01\ndy = 0.01\nCx = 320\nCy = 240\n"
                      "image_size = [640, 480]\n")
    assert read_sensor(sensor) == SENSOR
    r = runner.invoke(app, args(img, ref, sensor, tmp_path / "t.json", "--objective", "pixel"))
    assert r.exit_code == 0, r.output
    assert "Error statistics at 49 check points" in r.stdout
    model = load_model(tmp_path / "t.json")
    assert model.fit_info.n_points == len(world) - 49 and model.objective == "pixel"


def test_calibrate_plane_model_tsai(tmp_path, plane_cell):
    c = plane_cell.control
    img, ref = write_points(tmp_path, c.world_cmm_mm, c.image_px)
    out = tmp_path / "plane.json"
    r = runner.invoke(app, ["calibrate", "plane", "--image-points", str(img), "--reference",
                            str(ref), "--model", "tsai", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith("tsai: fitted on") and load_model(out).spec == "tsai"


# -- the hostile-input catalogue: Tsai's entries --------------------------------------------------
HOSTILE_SENSORS = [
    ("not toml", "Ncx = = 3\n", "not valid TOML"),
    ("missing key", SENSOR_TOML.replace("dy = 0.023\n", ""), "missing key(s) dy"),
    ("unknown key", SENSOR_TOML + "focal = 8\n", "line 10: focal: unknown key"),
    ("text value", SENSOR_TOML.replace("dx = 0.023", 'dx = "0.023"'),
     "line 4: dx: expected a finite number"),
    ("zero pixel", SENSOR_TOML.replace("dx = 0.023", "dx = 0"), "line 4: dx: must be > 0"),
    ("nan centre", SENSOR_TOML.replace("Cx = 258.0", "Cx = nan"),
     "line 6: Cx: expected a finite number"),
    ("inconsistent dpx", SENSOR_TOML + "dpx = 0.03\n",
     "line 10: dpx: 0.03 disagrees with dx * Ncx / Nfx"),
    ("bad image size", SENSOR_TOML.replace("[576, 384]", "[576]"),
     "line 9: image_size: expected [width, height]"),
    ("negative sx", SENSOR_TOML.replace("sx = 1.0", "sx = -1.0"), "line 8: sx: must be > 0"),
    ("binary", b"\x00\xff\xfe", "not UTF-8 text"),
]


@pytest.mark.parametrize("label,text,message", HOSTILE_SENSORS, ids=[h[0] for h in HOSTILE_SENSORS])
def test_hostile_sensor_files(tmp_path, label, text, message):
    from tests.solvers.test_tsai import data

    truth, world, image = data(True)
    img, ref = write_points(tmp_path, world, image)
    sensor = tmp_path / "sensor.toml"
    (sensor.write_bytes if isinstance(text, bytes) else sensor.write_text)(text)
    out = tmp_path / "t.json"
    r = runner.invoke(app, args(img, ref, sensor, out))
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(sensor) in lines[0]
    assert message in lines[0]
    assert not out.exists()


def _synthetic(kind):
    from tests.solvers.test_tsai import data, grid, truth_model

    if kind == "volume as plane":
        truth, world, image = data(False)
        return world, image
    if kind == "parallel target":
        world = grid()
        return world, truth_model(angles=(0.0, 0.0, 0.3)).apply(world)
    if kind == "origin on the axis":
        world = grid() - [60.0, 60.0, 0.0]
        return world, truth_model(T=(0.0, 0.0, 520.0)).apply(world)
    if kind == "too few":
        truth, world, image = data(True)
        return world[[0, 8, 40, 72]], image[[0, 8, 40, 72]]
    if kind == "mirrored volume":
        truth, world, image = data(False)
        return world, image * [-1, 1] + [640, 0]
    raise AssertionError(kind)


HOSTILE_POINTS = [
    ("volume as plane", ["--optimise", "basic"], None),
    ("parallel target", [], "parallel to the image plane"),
    ("origin on the axis", [], "Ty ~ 0"),
    ("too few", [], "needs at least 5 points, got 4"),
    ("mirrored volume", [], "handedness"),
]


@pytest.mark.parametrize("kind,extra,message", HOSTILE_POINTS, ids=[h[0] for h in HOSTILE_POINTS])
def test_hostile_point_sets(tmp_path, kind, extra, message):
    world, image = _synthetic(kind)
    img, ref = write_points(tmp_path, world, image)
    sensor = tmp_path / "sensor.toml"
    # the synthetic camera's constants, the centre at the truth (so Ty ~ 0 is exact)
    sensor.write_text("Ncx = 640\nNfx = 640\ndx = 0.01\ndy = 0.01\nCx = 323.5\nCy = 236.25\n")
    out = tmp_path / "t.json"
    r = runner.invoke(app, args(img, ref, sensor, out, *extra))
    if message is None:  # a volume is calibrated as non-coplanar (auto): not hostile
        assert r.exit_code == 0, r.output
        return
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(img) in lines[0]
    assert message in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("option,value", [("--optimise", "everything"), ("--objective", "mm")])
def test_usage_errors(tmp_path, option, value):
    out = tmp_path / "t.json"
    r = runner.invoke(app, ["calibrate", "tsai", "--image-points", "a.csv", "--reference",
                            "b.csv", "--sensor", "s.toml", "-o", str(out), option, value])
    assert r.exit_code == 2 and not out.exists()


def test_existing_output_needs_force(tmp_path):
    from tests.solvers.test_tsai import data

    truth, world, image = data(True)
    img, ref = write_points(tmp_path, world, image)
    sensor = tmp_path / "sensor.toml"
    sensor.write_text("Ncx = 640\nNfx = 640\ndx = 0.01\ndy = 0.01\nCx = 320\nCy = 240\n")
    out = tmp_path / "t.json"
    out.write_text("keep me")
    r = runner.invoke(app, args(img, ref, sensor, out))
    assert r.exit_code == 1 and "--force" in r.stderr and out.read_text() == "keep me"


def test_cell_file_compares_tsai_but_does_not_certify_it(tmp_path):
    from metro.demo import write_demo_cell
    from metro.errors import InputError
    from metro.io.cell_file import load_cell

    path = write_demo_cell(tmp_path, stereo=False)
    assert '"tsai"' in path.read_text() and "tsai" in load_cell(path).plane.compare
    path.write_text(path.read_text().replace('certify = "auto"', 'certify = "tsai"'))
    with pytest.raises(InputError, match="compare lists only"):
        load_cell(path)
