"""Hostile inputs of ``metro calibrate tsai`` and of Tsai in a cell file (issue 14).

The valid run: the hostile catalogue's plane cell (a CMM-measured plate, z ~ 0) with a sensor
file of square 0.005 mm pixels; each row breaks one thing.
"""

from __future__ import annotations

import numpy as np

from tests.hostile.catalogue import Case, cell_edit, combine, existing, folder, text

SENSOR = """# square pixels, the image centre as the start
Ncx = 1920
Nfx = 1920
dx = 0.005
dy = 0.005
Cx = 959.5
Cy = 539.5
image_size = [1920, 1080]
"""
TSAI = (
    "calibrate tsai --image-points {image_points} --reference {reference} "
    "--sensor {sensor} -o {tmp}/tsai.json"
)
WITH_BAD_SENSOR = TSAI.replace("{sensor}", "{bad}")


def sensor(content: str = SENSOR, name: str = "sensor.toml", key: str = "sensor"):
    def build(tmp, valid):
        return {key: text(name, content)(tmp, valid)["bad"]}

    return build


def points(kind: str):
    """Image and reference CSVs of a synthetic camera for the degenerate geometries."""

    def build(tmp, valid):
        g = np.arange(9) * 15.0
        world = np.array([(x, y, 0.0) for x in g for y in g])
        angles, T = (0.6, -0.15, 0.2), (-60.0, -45.0, 520.0)
        if kind == "parallel":
            angles = (0.0, 0.0, 0.3)
        if kind == "on-axis":
            world = world - [60.0, 60.0, 0.0]
            T = (0.0, 0.0, 520.0)
        if kind == "tilted-plane":
            c, s = np.cos(0.3), np.sin(0.3)
            world = world @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T + [0, 0, 5]
        from metro.solvers.tsai import TsaiModel, rpy_matrix

        camera = TsaiModel(
            coplanar=True,
            optimise="basic",
            objective="sensor",
            Ncx=640,
            Nfx=640,
            dx=0.01,
            dy=0.01,
            dpx=0.01,
            dpy=0.01,
            Cx=323.5,
            Cy=236.25,
            sx=1.0,
            f_mm=8.0,
            kappa1=2e-3,
            R=rpy_matrix(angles),
            T=np.array(T),
            image_size=(640, 480),
        )
        image = camera.apply(world)
        if kind == "too-few":
            world, image = world[[0, 8, 40, 72]], image[[0, 8, 40, 72]]
        ids = [f"p{k}" for k in range(len(world))]
        img = tmp / "image.csv"
        img.write_text(
            "id,u,v\n"
            + "".join(f"{i},{u!r},{v!r}\n" for i, (u, v) in zip(ids, image.tolist(), strict=True))
        )
        ref = tmp / "reference.csv"
        ref.write_text(
            "id,x,y,z\n"
            + "".join(
                f"{i},{x!r},{y!r},{z!r}\n" for i, (x, y, z) in zip(ids, world.tolist(), strict=True)
            )
        )
        sens = tmp / "sensor.toml"
        sens.write_text("Ncx = 640\nNfx = 640\ndx = 0.01\ndy = 0.01\nCx = 323.5\nCy = 236.25\n")
        return {"bad": img, "ref": ref, "sensor": sens}

    return build


SYNTH = "calibrate tsai --image-points {bad} --reference {ref} --sensor {sensor} -o {tmp}/tsai.json"

SENSOR_ROWS = [
    ("not-toml", "Ncx = = 3\n", r"not valid TOML"),
    ("missing-key", SENSOR.replace("dy = 0.005\n", ""), r"missing key\(s\) dy"),
    ("unknown-key", SENSOR + "focal = 8\n", r"line 9: focal: unknown key"),
    (
        "text-value",
        SENSOR.replace("dx = 0.005", 'dx = "0.005"'),
        r"line 4: dx: expected a finite number",
    ),
    ("zero-pixel", SENSOR.replace("dx = 0.005", "dx = 0"), r"line 4: dx: must be > 0"),
    (
        "nan-centre",
        SENSOR.replace("Cx = 959.5", "Cx = nan"),
        r"line 6: Cx: expected a finite number",
    ),
    (
        "inf-centre",
        SENSOR.replace("Cy = 539.5", "Cy = inf"),
        r"line 7: Cy: expected a finite number",
    ),
    ("dpx-disagrees", SENSOR + "dpx = 0.03\n", r"line 9: dpx: 0.03 disagrees with dx \* Ncx / Nfx"),
    (
        "image-size-one",
        SENSOR.replace("[1920, 1080]", "[1920]"),
        r"line 8: image_size: expected \[width, height\]",
    ),
    (
        "image-size-float",
        SENSOR.replace("[1920, 1080]", "[1920.5, 1080]"),
        r"line 8: image_size: expected \[width, height\]",
    ),
    ("sx-negative", SENSOR + "sx = -1\n", r"line 9: sx: must be > 0"),
    ("bool-value", SENSOR.replace("Ncx = 1920", "Ncx = true"), r"line 2: Ncx: expected a finite"),
    ("table", "[sensor]\n" + SENSOR, r"unknown key|missing key"),
    ("binary", None, r"not UTF-8 text"),
]

CASES = [
    *[
        Case(
            f"tsai-sensor-{label}",
            WITH_BAD_SENSOR,
            text("sensor.toml", content)
            if content is not None
            else (
                lambda tmp, valid: {
                    "bad": (
                        tmp / "sensor.toml",
                        (tmp / "sensor.toml").write_bytes(b"\x00\xff\xfe"),
                    )[0]
                }
            ),
            stderr=message,
        )
        for label, content, message in SENSOR_ROWS
    ],
    Case(
        "tsai-sensor-missing",
        TSAI.replace("{sensor}", "{tmp}/absent.toml"),
        stderr=r"absent\.toml: file not found",
        blame="",
    ),
    Case("tsai-sensor-folder", WITH_BAD_SENSOR, folder("sensor.toml"), stderr=r"is a folder"),
    Case(
        "tsai-existing-output",
        TSAI.replace("{tmp}/tsai.json", "{existing}"),
        combine(sensor(), existing("tsai.json")),
        stderr=r"exists; use --force",
        blame="existing",
    ),
    Case(
        "tsai-camera-out-existing",
        TSAI + " --camera-out {existing}",
        combine(sensor(), existing("camera.json")),
        stderr=r"exists; use --force",
        blame="existing",
    ),
    Case(
        "tsai-choice-optimise",
        TSAI + " --optimise everything",
        sensor(),
        exit=2,
        stderr=r"--optimise",
    ),
    Case(
        "tsai-choice-objective", TSAI + " --objective mm", sensor(), exit=2, stderr=r"--objective"
    ),
    Case(
        "tsai-camera-out-is-output",
        TSAI + " --camera-out {tmp}/tsai.json",
        sensor(),
        exit=2,
        stderr=r"--camera-out",
    ),
    Case("tsai-too-few-points", SYNTH, points("too-few"), stderr=r"needs at least 5 points, got 4"),
    Case("tsai-parallel-target", SYNTH, points("parallel"), stderr=r"parallel to the image plane"),
    Case("tsai-origin-on-axis", SYNTH, points("on-axis"), stderr=r"Ty ~ 0"),
    Case("tsai-plane-not-at-z0", SYNTH, points("tilted-plane"), stderr=r"lie on one plane"),
    Case(
        "tsai-image-file-as-reference",
        SYNTH.replace("{ref}", "{left_points}"),
        points("too-few"),
        stderr=r"column|header|expected",
        blame="left_points",
    ),
    Case(
        "certify-tsai",
        "certify {bad}",
        cell_edit(lambda t: t.replace('certify = "affine"', 'certify = "tsai"')),
        stderr=r"\[plane\] certify: 'tsai' competes in compare lists only",
    ),
    Case(
        "plane-tsai-too-few",
        "calibrate plane --image-points {bad} --reference {reference} --model tsai -o {tmp}/m.json",
        lambda tmp, valid: text(
            "few.csv", "".join(valid.image_points.read_text().splitlines(keepends=True)[:12])
        )(tmp, valid),
        stderr=r"needs at least 11 points",
        blame="",
    ),
]
