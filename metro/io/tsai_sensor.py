"""The sensor file of ``metro calibrate tsai --sensor SENSOR.toml``: Tsai's camera constants.

Keys use Tsai's (and Willson's) names; ``docs/tsai.md`` says what each means::

    Ncx = 576        # sensor elements in x [sel]
    Nfx = 576        # pixels per line in the frame buffer [pix]
    dx = 0.023       # sensor element size in x [mm/sel]
    dy = 0.023       # sensor element size in y [mm/sel]
    dpx = 0.023      # effective pixel size in x, dx * Ncx / Nfx [mm/pix] (optional)
    dpy = 0.023      # effective pixel size in y, = dy [mm/pix] (optional)
    Cx = 258.0       # image centre x [pix]: start value (held by --optimise basic)
    Cy = 204.0       # image centre y [pix]
    sx = 1.0         # horizontal scale factor (optional, default 1; held for a coplanar target)
    image_size = [576, 384]   # width, height [pix] (optional; for the camera-model conversion)
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

from metro.errors import InputError
from metro.io.text import read_text
from metro.solvers.tsai import TsaiSensor

REQUIRED = ("Ncx", "Nfx", "dx", "dy", "Cx", "Cy")
OPTIONAL = ("dpx", "dpy", "sx", "image_size")
# dpx and dpy follow from the other constants; a file that gives them must agree this closely.
CONSISTENT_RTOL = 1e-9


def _line_of(text: str, key: str) -> int | None:
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf"\s*{re.escape(key)}\s*=", line):
            return number
    return None


def read_sensor(path: str | Path) -> TsaiSensor:
    """Read a sensor TOML file; every rejection names the file, the line and what was expected."""
    path = Path(path)
    text = read_text(path, "sensor file (TOML)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path=path) from None

    def fail(key: str, message: str):
        raise InputError(f"{key}: {message}", path=path, line=_line_of(text, key))

    unknown = sorted(set(data) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        fail(unknown[0], f"unknown key (expected: {', '.join(REQUIRED + OPTIONAL)})")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise InputError(
            f"missing key(s) {', '.join(missing)} (Tsai's sensor constants: "
            f"{', '.join(REQUIRED)} are required)",
            path=path,
        )
    values = {}
    for key in (*REQUIRED, "dpx", "dpy", "sx"):
        if key not in data:
            continue
        value = data[key]
        numeric = isinstance(value, int | float) and not isinstance(value, bool)
        if not numeric or not math.isfinite(value):
            fail(key, f"expected a finite number, got {value!r}")
        if key not in ("Cx", "Cy") and value <= 0:
            fail(key, f"must be > 0, got {value!r}")
        values[key] = float(value)
    derived = {"dpx": values["dx"] * values["Ncx"] / values["Nfx"], "dpy": values["dy"]}
    for key, expected in derived.items():
        if key in values and not math.isclose(values[key], expected, rel_tol=CONSISTENT_RTOL):
            formula = "dx * Ncx / Nfx" if key == "dpx" else "dy"
            fail(key, f"{values[key]!r} disagrees with {formula} = {expected!r}")
        values.setdefault(key, expected)
    size = data.get("image_size")
    if size is not None:
        if (
            not isinstance(size, list)
            or len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)
        ):
            fail(
                "image_size", f"expected [width, height] in pixels (two integers > 0), got {size!r}"
            )
        size = (size[0], size[1])
    return TsaiSensor(**values, image_size=size)
