"""Human labels for the keys a report shows (cell-file metadata, environment, CMM-file lines).

A certificate is read by a customer, not a programmer: ``artefact_serial`` is shown as
"Artefact serial number", ``temperature_C`` as "Temperature (°C)". Keys not listed get a
generic label (underscores to spaces, a unit suffix to its symbol in brackets).
"""

from __future__ import annotations

import re

LABELS = {
    "operator": "Operator",
    "location": "Location",
    "robot": "Robot",
    "robot_serial": "Robot serial number",
    "customer": "Customer",
    "artefact_serial": "Artefact serial number",
    "artefact_certificate": "Artefact CMM certificate",
    "artefact_material": "Artefact material",
    "artefact_description": "Artefact",
    "artefact_alpha_per_K": "Artefact expansion coefficient α (1/K)",
    "artefact_temperature_C": "Artefact temperature in the cell (°C)",
    "cmm_model": "CMM",
    "cmm_serial": "CMM serial number",
    "cmm_mpe": "CMM maximum permissible error",
    "cmm_temperature_C": "CMM measurement temperature (°C)",
    "cmm_certificate": "CMM calibration certificate",
    "cmm_traceability": "CMM traceability",
    "ambient_temperature_C": "Ambient temperature (°C)",
    "relative_humidity_percent": "Relative humidity (%)",
    "pressure_hPa": "Air pressure (hPa)",
    "illuminance_lux": "Illuminance (lx)",
    "notes": "Notes",
}
# CMM files' "# key: value" lines reach the metadata as reference_<key> / stereo_reference_<key>.
PREFIXES = {"reference_": "CMM file: ", "stereo_reference_": "3-D CMM file: "}
UNITS = {
    "_C": "°C",
    "_K": "K",
    "_per_K": "1/K",
    "_mm": "mm",
    "_um": "µm",
    "_px": "px",
    "_percent": "%",
    "_hPa": "hPa",
    "_lux": "lx",
    "_deg": "°",
    "_s": "s",
}
ACRONYMS = {"cmm": "CMM", "mpe": "MPE", "rms": "RMS", "id": "id", "sn": "SN"}


def label(key: object) -> str:
    """The label shown for ``key``.

    Examples
    --------
    >>> label("artefact_serial"), label("simulated_noise_floor_rms_mm")
    ('Artefact serial number', 'Simulated noise floor RMS (mm)')
    >>> label("reference_temperature_C"), label("line")
    ('CMM file: temperature (°C)', 'Line')
    """
    text = str(key)
    if text in LABELS:
        return LABELS[text]
    for prefix, shown in PREFIXES.items():
        if text.startswith(prefix) and len(text) > len(prefix):
            rest = label(text[len(prefix) :])
            return shown + rest[:1].lower() + rest[1:]
    unit = ""
    for suffix in sorted(UNITS, key=len, reverse=True):
        if text.endswith(suffix) and len(text) > len(suffix):
            text, unit = text[: -len(suffix)], f" ({UNITS[suffix]})"
            break
    words = [ACRONYMS.get(w.lower(), w) for w in re.split(r"[_\s]+", text) if w]
    if not words:
        return str(key)
    first = words[0] if words[0].isupper() else words[0][:1].upper() + words[0][1:]
    return " ".join([first, *words[1:]]) + unit


def label_value(key: object, value: object) -> str:
    """``key`` and ``value`` as one phrase, the unit after the value.

    Examples
    --------
    >>> label_value("relative_humidity_percent", 45.0), label_value("notes", "door open")
    ('Relative humidity 45 %', 'Notes: door open')
    """
    text = label(key)
    m = re.fullmatch(r"(.*) \((.+)\)", text)
    shown = f"{value:g}" if isinstance(value, float) else str(value)
    if m and isinstance(value, int | float) and not isinstance(value, bool):
        return f"{m.group(1)} {shown} {m.group(2)}"
    return f"{text}: {shown}"
