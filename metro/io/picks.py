"""``picks.json``, the file ``metro pick`` writes (schema ``metro.picks``, version 1,
``docs/picks.md``): the structure its readers (the recording) rely on, and its loader.

Keys not listed are allowed and ignored; each value checked is named where it is
(``images[0].parts[3].x_mm``) with what was expected.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from metro.errors import InputError, SchemaError
from metro.io.results import BOOL, FINITE, ID, INT, STR, _List, _Obj, _Opt

SCHEMA = "metro.picks"
VERSION = 1

HOLE = _Obj(required={"x_mm": FINITE, "y_mm": FINITE}, optional={"yaw_deg": _Opt(FINITE)})
PART = _Obj(
    required={
        "id": ID,
        "class": STR,
        "x_mm": FINITE,
        "y_mm": FINITE,
        "z_mm": _Opt(FINITE),
        "yaw_deg": _Opt(FINITE),
        "pickable": BOOL,
    },
    optional={"holes": _List(HOLE)},
)
IMAGE = _Obj(
    required={"file": STR, "parts": _List(PART)},
    optional={"colour_image": _Obj(required={"file": STR, "sha256": STR})},
)
PART_3D = _Obj(
    required={"id": ID, "class": STR, "x_mm": FINITE, "y_mm": FINITE, "z_mm": FINITE},
    optional={"pickable": BOOL},
)
PICKS = _Obj(
    required={"schema": STR, "version": INT, "images": _List(IMAGE)},
    optional={"parts_3d": _List(PART_3D)},
)


def check_picks(doc: Any) -> None:
    """Raise :class:`SchemaError` unless ``doc`` is a ``metro.picks`` v1 document."""
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        got = doc.get("schema") if isinstance(doc, dict) else None
        raise SchemaError(f"schema: expected {SCHEMA!r} (a metro pick output), got {got!r:.60}")
    if doc.get("version") != VERSION:
        raise SchemaError(f"version: expected {VERSION}, got {doc.get('version')!r:.20}")
    PICKS.check(doc, "")


def load_picks(path: str | Path) -> dict:
    """Read and check a ``picks.json``; :class:`InputError` naming the file and the value."""
    from metro.io.model_json import read_json

    doc = read_json(path)
    try:
        check_picks(doc)
    except SchemaError as exc:
        raise InputError(str(exc), path=path) from None
    return doc
