"""The verified transform: what metro hands to the cell's robot runtime.

A verified-transform file (schema ``metro.verified_transform``, version 1) carries a fitted model
together with the proof that it was verified: verdict, tolerance, decision rule, the frames and
units it maps between, and the region where it was verified (the robot must not trust it
elsewhere). A sha256 over the canonical content protects it against edits on the way to the
robot.

The hash
--------
``sha256`` is the hex SHA-256 of the UTF-8 bytes of the document *without* its ``sha256`` key,
serialised as canonical JSON: ``json.dumps(doc, sort_keys=True, separators=(",", ":"),
ensure_ascii=False, allow_nan=False)``. Floats are written by Python's ``repr`` (shortest
round-trip form), so reading a file and re-serialising it gives the same bytes, and any change of
a value (one digit of one coefficient) gives a different hash. A 17-digit float can have its last
digit changed and still parse to the same double; the reader therefore also refuses any float not
spelled as ``repr`` spells it, so every changed digit is caught. The hash detects accidental or
careless edits; it is not a signature (anyone can recompute it).

Forced exports
--------------
``export_transform(..., force=True)`` writes a file for a model whose verification is missing or
did not pass, and records that: ``"forced": true`` and ``"forced_reason"``. The reader refuses
such files unless the caller passes ``allow_forced=True``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

import metro
from metro.errors import InputError, MetroError, SchemaError

SCHEMA = "metro.verified_transform"
VERSION = 1
PASS = "pass"


class UnverifiedTransformError(MetroError):
    """A transform's verification is missing or did not pass (and it was not forced)."""


def canonical_json(doc: dict) -> str:
    """The canonical serialisation the hash is computed over (see the module docstring)."""
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False)


def content_sha256(doc: dict) -> str:
    """SHA-256 (hex) of ``doc`` without its ``sha256`` key, canonically serialised.

    Examples
    --------
    >>> content_sha256({"a": 1.5, "sha256": "ignored"}) == content_sha256({"a": 1.5})
    True
    >>> content_sha256({"a": 1.5}) == content_sha256({"a": 1.6})
    False
    """
    body = {k: v for k, v in doc.items() if k != "sha256"}
    return hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()


def validity_region(reference_mm: np.ndarray, frame: str) -> dict:
    """Where a transform was verified: bounding box and convex hull of the verified points.

    Parameters
    ----------
    reference_mm : ndarray, shape (n, 2) or (n, 3)
        The reference (CMM) coordinates of the verified points, mm, in ``frame``.
    frame : str
        The frame the coordinates are in (the model's output frame).

    Returns
    -------
    dict
        ``frame``, ``unit``, ``n_points``, ``bounding_box`` {``min``, ``max``} and ``hull``
        (the hull's vertices, counter-clockwise in 2-D; ``null`` if the points span no area or
        volume).
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(reference_mm, dtype=np.float64)
    hull = None
    if len(pts) > pts.shape[1]:
        try:
            h = ConvexHull(pts)
            hull = pts[h.vertices].tolist()  # 2-D: vertices come counter-clockwise
        except QhullError:
            hull = None  # flat set: the bounding box still says where it was verified
    return {
        "frame": frame,
        "unit": "mm",
        "n_points": len(pts),
        "bounding_box": {"min": pts.min(axis=0).tolist(), "max": pts.max(axis=0).tolist()},
        "hull": hull,
    }


def _verified_reference(verification: dict) -> np.ndarray:
    try:
        return np.array([p["reference_mm"] for p in verification["points"]], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"verification has no usable per-point reference_mm: {exc}") from None


def export_transform(model_dict: dict, verification_dict: dict | None, *,
                     model_sha256: str | None = None, verification_sha256: str | None = None,
                     force: bool = False, created_utc: str | None = None) -> dict:
    """Build the verified-transform document for a model and its verification.

    Parameters
    ----------
    model_dict : dict
        A model's ``to_dict()`` (as in a model JSON file; its ``provenance`` is kept).
    verification_dict : dict or None
        The model's ``metro.verification`` dict; None when there is none.
    model_sha256, verification_sha256 : str, optional
        sha256 of the files they were read from, recorded for traceability.
    force : bool
        Export even though the verification is missing or did not pass; recorded in the file.
    created_utc : str, optional
        ISO time to stamp (default: now).

    Returns
    -------
    dict
        The document, ``sha256`` included; write it with ``metro.io.output.write_json_atomic``.

    Raises
    ------
    UnverifiedTransformError
        The verification is missing or its verdict is not ``pass`` and ``force`` is false.
    InputError
        The model is not a metro model, or the verification does not fit it.
    """
    from metro.io.model_json import model_from_dict

    model_from_dict(model_dict)  # proves the model is one metro can load back
    problem = None
    if verification_dict is None:
        problem = "the model has no verification"
    elif verification_dict.get("schema") != "metro.verification":
        raise InputError("not a metro.verification dict "
                         f"(schema {verification_dict.get('schema')!r})")
    elif verification_dict.get("verdict") != PASS:
        problem = f"the verification's verdict is {verification_dict.get('verdict')!r}, not 'pass'"
    if verification_dict is not None:
        # a verification names the model it checked (metro verify records its spec)
        checked = (verification_dict.get("context") or {}).get("model")
        spec = model_dict.get("spec")
        if checked is not None and spec is not None and checked != spec:
            raise InputError(f"the verification is of model {checked!r}, not of this {spec!r} "
                             "model: give the verification of the model being exported")
    if problem is not None and not force:
        raise UnverifiedTransformError(f"refusing to export: {problem}; use --force to export "
                                       "anyway (the file then records that it was forced)")
    frames = model_dict.get("frames") or {}
    region = None
    verification = None
    if verification_dict is not None:
        ref = _verified_reference(verification_dict)
        # Plane models map to 2-D plane mm; other models (3-D) are checked by their own shape.
        out_dim = 2 if model_dict.get("schema") == "metro.plane_model" else ref.shape[-1]
        if ref.ndim != 2 or ref.shape[1] != out_dim or len(ref) == 0:
            raise InputError(f"the verification's points have shape {ref.shape} but the model "
                             f"maps to {out_dim}-D: it is not this model's verification")
        region = validity_region(ref, frames.get("to", "world"))
        stats = verification_dict.get("statistics", {})
        verification = {
            "verdict": verification_dict.get("verdict"),
            "n_points": len(ref),
            "radial_rms_mm": stats.get("radial", {}).get("rms"),
            "radial_max_mm": stats.get("radial", {}).get("max"),
            "failing_ids": verification_dict.get("failing_ids", []),
            "sha256": verification_sha256,
        }
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "version": VERSION,
        "created_utc": created_utc or datetime.now(UTC).isoformat(timespec="seconds"),
        "metro_version": metro.__version__,
        "verdict": None if verification_dict is None else verification_dict.get("verdict"),
        "tolerance_mm": (verification_dict or {}).get("tolerance_mm"),
        "decision_rule": (verification_dict or {}).get("decision_rule"),
        "frames": frames,
        "units": model_dict.get("units") or {},
        "validity_region": region,
        "verification": verification,
        "model_sha256": model_sha256,
        "model": model_dict,
        "forced": problem is not None,
        "forced_reason": problem,
    }
    # Round-trip through JSON first so the hash is over exactly what a reader will see.
    doc = json.loads(canonical_json(doc))
    doc["sha256"] = content_sha256(doc)
    return doc


@dataclass(frozen=True)
class VerifiedTransform:
    """A verified transform read back from its file.

    Attributes
    ----------
    model
        The metro model (``apply`` maps ``frames['from']`` -> ``frames['to']``).
    document : dict
        The whole file.
    path : str or None
    """

    model: Any
    document: dict
    path: str | None = None

    @property
    def verdict(self) -> str | None:
        return self.document["verdict"]

    @property
    def forced(self) -> bool:
        return bool(self.document["forced"])

    def inside_validity_region(self, points_mm) -> np.ndarray:
        """True for each output-frame point, shape (n, d) mm, where the transform was verified.

        Inside the convex hull of the verified points when the file has one, else inside
        their bounding box. A runtime should refuse (or flag) picks outside it.
        """
        from scipy.spatial import Delaunay

        region = self.document["validity_region"]
        if region is None:
            raise InputError("this transform has no validity region (it was never verified)")
        p = np.asarray(points_mm, dtype=np.float64)
        box = region["bounding_box"]
        inside = np.all((p >= np.array(box["min"])) & (p <= np.array(box["max"])), axis=1)
        if region.get("hull"):
            inside &= Delaunay(np.array(region["hull"])).find_simplex(p) >= 0
        return inside


def check_document(doc: dict, allow_forced: bool = False, path: str | Path | None = None) -> None:
    """Raise unless ``doc`` is an intact verified-transform document that passed.

    Raises
    ------
    SchemaError
        Wrong schema/version or missing keys.
    InputError
        The stored sha256 does not match the content (the file was changed).
    UnverifiedTransformError
        Forced, or the verdict is not ``pass``, and ``allow_forced`` is false.
    """
    where = f"{path}: " if path is not None else ""
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise SchemaError(f"{where}not a {SCHEMA} file")
    if doc.get("version") != VERSION:
        raise SchemaError(f"{where}{SCHEMA} version {doc.get('version')} is not known")
    missing = {"sha256", "verdict", "forced", "model", "frames", "validity_region"} - set(doc)
    if missing:
        raise SchemaError(f"{where}missing key(s): {', '.join(sorted(missing))}")
    actual = content_sha256(doc)
    if actual != doc["sha256"]:
        raise InputError(f"sha256 mismatch: the file says {doc['sha256']}, its content hashes to "
                         f"{actual}; it was changed after export — do not use it", path=path)
    if (doc["forced"] or doc["verdict"] != PASS) and not allow_forced:
        reason = doc.get("forced_reason") or f"verdict {doc['verdict']!r}"
        raise UnverifiedTransformError(f"{where}this transform is not verified ({reason}); "
                                       "refusing to load it")


class _NonCanonicalNumber(ValueError):
    pass


def _canonical_float(token: str) -> float:
    # A 17-digit float can be edited in its last digit and still parse to the same double, so
    # the value-level hash would not see it. metro writes every float as repr(value) (shortest
    # round trip); any other spelling means the file was edited by hand.
    value = float(token)
    if repr(value) != token:
        raise _NonCanonicalNumber(token)
    return value


def _read_strict_json(path: str | Path) -> dict:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file: {exc}", path=path) from None
    try:
        return json.loads(text, parse_float=_canonical_float)
    except _NonCanonicalNumber as exc:
        raise InputError(f"the number {exc} is not spelled as metro writes it (repr, shortest "
                         "round trip): the file was edited after export — do not use it",
                         path=path) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None


def load_verified_transform(path: str | Path, allow_forced: bool = False) -> VerifiedTransform:
    """Read a verified-transform file, check its hash and verdict, and build its model.

    Parameters
    ----------
    path : str or Path
    allow_forced : bool
        Accept a forced export (verdict not ``pass``). Only for diagnosis, never production.
    """
    from metro.io.model_json import model_from_dict

    doc = _read_strict_json(path)
    check_document(doc, allow_forced=allow_forced, path=path)
    return VerifiedTransform(model=model_from_dict(doc["model"], path=path), document=doc,
                             path=str(path))
