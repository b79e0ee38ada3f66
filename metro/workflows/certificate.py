"""The certificate part of a certification: what ISO/IEC 17025 section 7.8 asks a calibration
certificate to carry, gathered from the cell file and the results.

:func:`certificate_section` returns the ``certificate`` object of ``results.json``
(``docs/results-format.md``); the report places it on page 1. The cell file keys that fill it
are in ``docs/certificate.md``. Nothing here is computed anew: the results (U, verdicts) come
from the sections, this module only states them with their measurand and where they came from.
Values a certificate needs but the cell file does not give are listed in ``missing``, so the
report can say so instead of leaving a blank that reads like an oversight.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from metro.io.cell_file import CellConfig, CertificateFields

ITEMS_STATEMENT = (
    "The results relate only to the items calibrated, as identified above, at the "
    "date and under the conditions of the calibration."
)
REPRODUCTION_STATEMENT = (
    "This certificate shall not be reproduced except in full without the "
    "written approval of the issuing laboratory."
)


def _joined(*parts: Any) -> str | None:
    text = ", ".join(str(p) for p in parts if p not in (None, ""))
    return text or None


def _items(config: CellConfig, metadata: dict) -> list[dict]:
    """Every item the certificate is about, with its identification (None: not stated)."""
    fields = config.certificate or CertificateFields(laboratory={}, customer={})
    items = [{"item": "Robot cell", "identification": config.cell_id}]
    robot = metadata.get("robot")
    items.append(
        {
            "item": "Robot",
            "identification": _joined(
                robot, fields.robot_serial and f"serial {fields.robot_serial}"
            ),
        }
    )
    if config.plane is not None:
        items.append(
            {
                "item": "Plane camera",
                "identification": _joined(
                    config.plane.camera_serial and f"serial {config.plane.camera_serial}",
                    config.plane.lens_serial and f"lens serial {config.plane.lens_serial}",
                ),
            }
        )
    if config.stereo is not None:
        for cam in config.stereo.cameras:
            items.append(
                {
                    "item": f"Camera {cam.name}",
                    "identification": _joined(
                        cam.serial and f"serial {cam.serial}",
                        cam.lens_serial and f"lens serial {cam.lens_serial}",
                    ),
                }
            )
    # [artefact] describes the cell file's reference artefact; a CMM file's "# artefact:" line
    # names the artefact it measured (reference_* for [reference], stereo_reference_* for the
    # 3-D one when it is another file)
    serial, material = metadata.get("artefact_serial"), metadata.get("artefact_material")
    main = metadata.get("reference_artefact")
    other = metadata.get("stereo_reference_artefact")
    if config.reference is None:  # a 3-D cell only: its reference is the artefact
        main, other = other, None
    items.append(
        {
            "item": "Artefact (reference)",
            "identification": _joined(
                serial and f"serial {serial}", main if main != serial else None, material
            ),
        }
    )
    if other and other != main:
        items.append({"item": "3-D artefact (reference)", "identification": other})
    return items


def _traceability(metadata: dict) -> dict:
    """Where the reference's values come from, as the cell file and the CMM files state it."""
    certificate = metadata.get("artefact_certificate") or metadata.get("reference_certificate")
    cmm = _joined(
        metadata.get("cmm_model") or metadata.get("reference_cmm"),
        metadata.get("cmm_serial") and f"serial {metadata['cmm_serial']}",
        metadata.get("cmm_mpe") and f"MPE {metadata['cmm_mpe']}",
    )
    parts = []
    if certificate:
        parts.append(
            f"The reference coordinates of the artefact are those of its CMM "
            f"measurement certificate {certificate}"
        )
    else:
        parts.append(
            "No CMM measurement certificate of the artefact is stated: the "
            "traceability of the reference is not established by this certificate"
        )
    if cmm:
        parts[-1] += f", measured on {cmm}"
    if metadata.get("cmm_certificate"):
        parts.append(f"The CMM's own calibration: certificate {metadata['cmm_certificate']}")
    if metadata.get("cmm_traceability"):
        parts.append(f"Traceability to the SI metre: {metadata['cmm_traceability']}")
    return {
        "statement": ". ".join(parts) + ".",
        "artefact_certificate": certificate,
        "cmm": cmm,
        "cmm_certificate": metadata.get("cmm_certificate"),
        "chain": metadata.get("cmm_traceability"),
        "stated": bool(certificate),
    }


def _u_summary(verification: dict, uncertainty: dict | None) -> dict:
    """The largest U of the section's check points, with k and the coverage probability given."""
    us = [p["U_mm"] for p in verification.get("points", []) if p.get("U_mm") is not None]
    unc = uncertainty or {}
    return {
        "U_max_mm": max(us) if us else None,
        "k": unc.get("k"),
        "coverage_probability": unc.get("coverage_probability"),
    }


def _results(plane: dict | None, stereo: dict | None, robot: dict | None = None) -> list[dict]:
    """One row per result the certificate states: measurand, value, U, tolerance, verdict.
    The robot-to-world link is one of them when the cell has one: its verdict is in the overall
    verdict, so the results table must state it too."""

    def row(section: str, title: str, measurand: str, part: dict) -> dict:
        ver, stats = part["verification"], part["verification"]["statistics"]
        return {
            "section": section,
            "title": title,
            "measurand": measurand,
            "n": stats["n"],
            "max_mm": stats["radial"]["max"],
            "rms_mm": stats["radial"]["rms"],
            "tolerance_mm": ver.get("tolerance_mm"),
            "verdict": ver.get("verdict"),
            **_u_summary(ver, part.get("uncertainty")),
        }

    rows = []
    if plane:
        rows.append(
            row(
                "plane",
                f"2-D, plane model {plane.get('chosen')}",
                "|deviation| of a mapped point from its CMM position, in the plane",
                plane,
            )
        )
    if stereo:
        rows.append(
            row(
                "stereo",
                f"3-D, {len(stereo.get('cameras') or [])} cameras",
                "|deviation| of a triangulated point from its CMM position",
                stereo,
            )
        )
        lengths = stereo.get("lengths")
        if lengths:
            mpe = lengths.get("mpe")
            rows.append(
                {
                    "section": "lengths",
                    "title": "3-D lengths",
                    "measurand": "length error dL between two triangulated points",
                    "n": len(lengths.get("pairs") or []),
                    "max_mm": lengths.get("max_abs_dL_mm"),
                    "rms_mm": lengths.get("rms_dL_mm"),
                    "mpe": None if not mpe else f"{mpe['A_mm']:g} mm + L/{mpe['K']:g}",
                    "tolerance_mm": None,
                    "verdict": lengths.get("verdict"),
                    "U_max_mm": lengths.get("U_max_mm"),
                    "k": lengths.get("k"),
                    "coverage_probability": lengths.get("coverage_probability"),
                }
            )
    if robot:
        rows.append(
            row(
                "robot",
                "Robot to world",
                "|deviation| of a touched point (the TCP through the fitted base-to-world "
                "transform) from its CMM position",
                robot,
            )
        )
    return rows


def _method(config: CellConfig, plane: dict | None, stereo: dict | None) -> list[str]:
    lines = []
    if plane:
        chosen_by = f", chosen by {plane['scored_on']}," if plane.get("scored_on") else ","
        lines.append(
            f"2-D: image points mapped to the work plane by the {plane.get('chosen')} "
            f"model fitted on control points of the artefact{chosen_by} verified at "
            f"{plane['verification']['statistics']['n']} check points that neither "
            "fitted nor chose it."
        )
    if stereo and (stereo.get("calibration") or {}).get("source") == "board":
        fa = stereo.get("frame_alignment") or {}
        lines.append(
            f"3-D: a camera pair calibrated from board images "
            f"({stereo['calibration'].get('board')}), aligned to the CMM frame on "
            f"{fa.get('n_control')} control points, its points triangulated "
            f"({stereo.get('method')}) and compared with the CMM at "
            f"{stereo['verification']['statistics']['n']} check points, per axis and by "
            "length error."
        )
    elif stereo:
        lines.append(
            f"3-D: {len(stereo.get('cameras') or [])} cameras, each point triangulated "
            f"({stereo.get('method')}) and compared with the CMM at "
            f"{stereo['verification']['statistics']['n']} check points, per axis and by "
            "length error."
        )
    return lines


def certificate_section(
    config: CellConfig,
    created: datetime,
    metadata: dict,
    plane: dict | None,
    stereo: dict | None,
    decision: dict,
    robot: dict | None = None,
) -> dict:
    """The ``certificate`` object of ``results.json`` for a certification made at ``created``."""
    f = config.certificate or CertificateFields(laboratory={}, customer={})
    due = f.recalibration_due()
    trace = _traceability(metadata)
    cert = {
        "laboratory": f.laboratory,
        "customer": f.customer,
        "items": _items(config, metadata),
        "calibration_date": None if f.calibration_date is None else f.calibration_date.isoformat(),
        "issue_date": created.date().isoformat(),
        "revision": f.revision,
        "recalibration_interval_months": f.recalibration_interval_months,
        "recalibration_due": None if due is None else due.isoformat(),
        "approver": {"name": f.approver, "role": f.approver_role},
        "procedure": f.procedure,
        "method": _method(config, plane, stereo),
        "environment": dict(f.environment),
        "results": _results(plane, stereo, robot),
        "decision_rule": {"rule": decision.get("rule"), "statement": decision.get("statement")},
        "traceability": trace,
        "statements": [ITEMS_STATEMENT, REPRODUCTION_STATEMENT],
    }
    missing = [
        label
        for label, value in (
            ("laboratory name", f.laboratory.get("name")),
            ("laboratory address", f.laboratory.get("address")),
            ("customer", f.customer.get("name")),
            ("date of calibration", f.calibration_date),
            ("approver", f.approver),
            ("CMM certificate of the artefact", trace["stated"]),
        )
        if not value
    ]
    missing += [
        f"identification of the {i['item'].lower()}"
        for i in cert["items"]
        if not i["identification"]
    ]
    cert["missing"] = missing
    return cert
