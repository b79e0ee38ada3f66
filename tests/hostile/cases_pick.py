"""``metro pick`` (issue 11): bad images, transforms and catalogues are refused, nothing written.

The valid transform is the hostile fixture's affine plane model exported with its verification;
the valid image is a blank 1920x1080 plate (an empty scene is not an error). How to add a row:
see ``catalogue.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

from tests.hostile.cases_input import png
from tests.hostile.catalogue import Case, combine, data, existing, folder, text


def _transform(tmp: Path, valid) -> dict[str, Path]:
    from metro.io.model_json import read_json
    from metro.io.output import sha256_file, write_json_atomic
    from metro.robot.transform import export_transform

    doc = export_transform(
        read_json(valid.plane_model),
        read_json(valid.verification),
        model_sha256=sha256_file(valid.plane_model),
    )
    return {"transform": write_json_atomic(tmp / "cell.transform.json", doc)}


def _plate(tmp: Path, valid) -> dict[str, Path]:
    path = tmp / "plate.png"
    path.write_bytes(png(1920, 1080))
    return {"plate": path}


def _tampered(tmp: Path, valid) -> dict[str, Path]:
    path = _transform(tmp, valid)["transform"]
    doc = json.loads(path.read_text())
    doc["tolerance_mm"] = 5.0
    bad = tmp / "tampered.transform.json"
    bad.write_text(json.dumps(doc))
    return {"bad": bad}


def _forced(tmp: Path, valid) -> dict[str, Path]:
    from metro.io.model_json import read_json
    from metro.io.output import write_json_atomic
    from metro.robot.transform import export_transform

    doc = export_transform(read_json(valid.plane_model), None, force=True)
    return {"bad": write_json_atomic(tmp / "forced.transform.json", doc)}


def _colour_png(width: int, height: int, dtype=None) -> bytes:
    """A colour PNG (random BGR noise, seeded), 8-bit unless ``dtype`` says otherwise."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, (height, width, 3)).astype(dtype or np.uint8)
    if pixels.dtype == np.uint16:
        pixels *= 257
    return cv2.imencode(".png", pixels)[1].tobytes()


def _grey_png(width: int, height: int) -> bytes:
    """A one-channel 8-bit PNG (not the plate's bytes)."""
    import cv2
    import numpy as np

    return cv2.imencode(".png", np.full((height, width), 100, np.uint8))[1].tobytes()


def _equal_channels_png(width: int, height: int) -> bytes:
    """A three-channel 8-bit PNG whose channels are equal (a grey image saved as BGR)."""
    import cv2
    import numpy as np

    grey = np.random.default_rng(1).integers(0, 256, (height, width)).astype(np.uint8)
    return cv2.imencode(".png", cv2.merge([grey, grey, grey]))[1].tobytes()


def _copy_of_plate(tmp: Path, valid) -> dict[str, Path]:
    """The image's very bytes under another name: not a second exposure."""
    path = tmp / "copy.png"
    path.write_bytes(_plate(tmp, valid)["plate"].read_bytes())
    return {"bad": path}


def _colour(tmp: Path, valid) -> dict[str, Path]:
    path = tmp / "colour.png"
    path.write_bytes(_colour_png(1920, 1080))
    return {"colour": path}


BASE = combine(_transform, _plate)
PICK = "pick {plate} --transform {transform} -o {tmp}/picks.json"

CASES = [
    Case(
        "pick-image-missing",
        "pick {tmp}/nope.png --transform {transform} -o {tmp}/picks.json",
        combine(_transform, lambda tmp, valid: {"bad": tmp / "nope.png"}),
        stderr=r"no such image file",
    ),
    Case(
        "pick-image-not-an-image",
        "pick {bad} --transform {transform} -o {tmp}/picks.json",
        combine(_transform, text("notes.png", "these are not pixels\n")),
        stderr=r"not an image metro reads",
    ),
    Case(
        "pick-image-truncated",
        "pick {bad} --transform {transform} -o {tmp}/picks.json",
        combine(_transform, data("cut.png", png(1920, 1080, truncate=60))),
        stderr=r"truncated|corrupt",
    ),
    Case(
        "pick-image-wrong-size",
        "pick {bad} --transform {transform} -o {tmp}/picks.json",
        combine(_transform, data("small.png", png(640, 480))),
        stderr=r"image is 640x480 px but the transform .* was verified on image points",
    ),
    Case(
        "pick-transform-tampered",
        "pick {plate} --transform {bad} -o {tmp}/picks.json",
        combine(_plate, _tampered),
        stderr=r"sha256 mismatch",
    ),
    Case(
        "pick-transform-forced",
        "pick {plate} --transform {bad} -o {tmp}/picks.json",
        combine(_plate, _forced),
        stderr=r"not verified",
    ),
    Case(
        "pick-transform-not-json",
        "pick {plate} --transform {bad} -o {tmp}/picks.json",
        combine(_plate, text("t.json", "{nope")),
        stderr=r"not valid JSON",
    ),
    Case(
        "pick-parts-duplicate-name",
        PICK + " --parts {bad}",
        combine(
            BASE,
            text(
                "parts.toml",
                '[[part]]\nname = "a"\nkind = "washer"\nouter_diameter = 16.0\n'
                'inner_diameter = 8.4\nthickness = 1.6\n\n[[part]]\nname = "a"\nkind = "washer"\n'
                "outer_diameter = 24.0\ninner_diameter = 13.0\nthickness = 2.5\n",
            ),
        ),
        stderr=r"duplicate",
    ),
    Case(
        "pick-images-and-transforms-differ",
        "pick {plate} {plate} --transform {transform} -o {tmp}/picks.json",
        BASE,
        stderr=r"2 image\(s\) for 1 transform\(s\)",
        blame="",
    ),
    Case(
        "pick-output-exists",
        "pick {plate} --transform {transform} -o {existing}",
        combine(BASE, existing("picks.json")),
        stderr=r"exists",
        blame="existing",
    ),
    Case(
        "pick-colour-missing",
        PICK + " --colour {tmp}/nope.png",
        combine(BASE, lambda tmp, valid: {"bad": tmp / "nope.png"}),
        stderr=r"no such image file",
    ),
    Case(
        "pick-colour-not-an-image",
        PICK + " --colour {bad}",
        combine(BASE, text("colour.png", "these are not pixels\n")),
        stderr=r"not an image metro reads",
    ),
    Case(
        "pick-colour-wrong-size",
        PICK + " --colour {bad}",
        combine(BASE, data("colour.png", _colour_png(640, 480))),
        stderr=r"colour image is 640x480 px but its image .*plate.png is 1920x1080 px",
    ),
    Case(
        "pick-colour-grey",
        PICK + " --colour {bad}",
        combine(BASE, data("grey.png", _grey_png(1920, 1080))),
        stderr=r"a grey image",
    ),
    Case(
        "pick-colour-16-bit",
        PICK + " --colour {bad}",
        combine(BASE, data("deep.png", _colour_png(1920, 1080, "uint16"))),
        stderr=r"a 16-bit image: only 8-bit images are picked",
    ),
    Case(
        "pick-image-16-bit",
        "pick {bad} --transform {transform} -o {tmp}/picks.json",
        combine(_transform, data("deep.png", png(1920, 1080, bit_depth=16))),
        stderr=r"a 16-bit image: only 8-bit images are picked",
    ),
    Case(
        "pick-colour-is-the-image",
        PICK + " --colour {plate}",
        BASE,
        stderr=r"the same image as .*plate.png",
        blame="plate",
    ),
    Case(
        "pick-colour-truncated",
        PICK + " --colour {bad}",
        combine(BASE, data("cut.png", _colour_png(1920, 1080)[:5000])),
        stderr=r"truncated|corrupt",
    ),
    Case(
        "pick-colour-a-folder",
        PICK + " --colour {bad}",
        combine(BASE, folder("colour.png")),
        stderr=r"is a folder; expected an image file",
    ),
    Case(
        "pick-colour-equal-channels",
        PICK + " --colour {bad}",
        combine(BASE, data("grey3.png", _equal_channels_png(1920, 1080))),
        stderr=r"a grey image \(its three channels are equal\)",
    ),
    Case(
        "pick-colour-copy-of-the-image",
        PICK + " --colour {bad}",
        combine(BASE, _copy_of_plate),
        stderr=r"copy.png: the same image as .*plate.png",
    ),
    Case(
        "pick-colour-fewer-than-images",
        "pick {plate} {plate} --transform {transform} --transform {transform} --colour {colour}"
        " -o {tmp}/picks.json",
        combine(BASE, _colour),
        stderr=r"1 colour image\(s\) for 2 image\(s\)",
        blame="",
    ),
    Case(
        "pick-colour-count-differs",
        PICK + " --colour {colour} --colour {colour}",
        combine(BASE, _colour),
        stderr=r"2 colour image\(s\) for 1 image\(s\)",
        blame="",
    ),
    Case(
        "pick-lighting-bogus",
        PICK + " --lighting sideways",
        BASE,
        exit=2,
        stderr=r"sideways",
        blame="",
    ),
]
