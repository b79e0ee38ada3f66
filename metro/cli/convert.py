"""``metro convert``: camera models between metro, OpenCV, ROS and mrcal files."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from metro.cli.common import handles_errors, note


class CameraFormat(StrEnum):
    metro = "metro"
    opencv = "opencv"
    ros = "ros"
    mrcal = "mrcal"


# Extensions that more than one format uses: the default is said on stderr.
_AMBIGUOUS = {".json": "opencv", ".yml": "ros", ".yaml": "opencv"}


def _output_format(output: Path, to: CameraFormat | None) -> str:
    from metro.io.camera_formats import FORMAT_BY_SUFFIX, FORMAT_NAMES

    if to is not None:
        return to.value
    suffix = output.suffix.lower()
    if suffix not in FORMAT_BY_SUFFIX:
        raise typer.BadParameter(
            f"cannot tell the format from the extension {suffix or '(none)'!r} of {output}; "
            f"give --to metro, opencv, ros or mrcal",
            param_hint="--to",
        )
    fmt = FORMAT_BY_SUFFIX[suffix]
    if suffix in _AMBIGUOUS:
        other = _AMBIGUOUS[suffix]
        note(f"writing {FORMAT_NAMES[fmt]} (the default for {suffix}; --to {other} for "
             f"{FORMAT_NAMES[other]})")
    return fmt


@handles_errors
def convert(
    source: Annotated[
        Path,
        typer.Argument(
            metavar="CAMERA_IN",
            help="Camera model: metro JSON, OpenCV FileStorage (YAML/JSON/XML), ROS camera_info "
            "YAML or mrcal .cameramodel (the format is read from the content).",
        ),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="CAMERA_OUT", help="Camera file to write.")
    ],
    to: Annotated[
        CameraFormat | None,
        typer.Option(
            "--to",
            help="Output format. Default from the extension: .json metro, .yml/.xml opencv, "
            ".yaml ros, .cameramodel mrcal.",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")] = False,
) -> None:
    """Convert a camera model between metro, OpenCV, ROS and mrcal files (intrinsics exactly)."""
    from metro.errors import InputError
    from metro.io.camera_formats import FORMAT_NAMES, camera_text, sniff_format
    from metro.io.model_json import load_model, save_model
    from metro.io.output import check_writable, provenance, write_text_atomic
    from metro.io.text import read_text
    from metro.solvers.camera import CameraModel

    fmt = _output_format(output, to)
    check_writable(output, force)
    if output.resolve() == source.resolve():
        raise InputError("is both the input and the output; write to another file", path=output)
    camera = load_model(source)
    if not isinstance(camera, CameraModel):
        raise InputError(
            f"is a {camera.kind} model; convert takes a camera model (metro calibrate camera, "
            "or an OpenCV, ROS or mrcal camera file)",
            path=source,
        )
    source_fmt = sniff_format(source, read_text(source, "camera file"))
    prov = provenance([source])
    if fmt == "metro":
        save_model(output, camera, {**prov, "converted_from": FORMAT_NAMES[source_fmt]}, force)
    else:
        stamp = (f"written by metro {prov['metro_version']} at {prov['created_utc']}: "
                 f"{' '.join(prov['command_line'])}")
        write_text_atomic(output, camera_text(camera, fmt, output, note=stamp), force)
    if camera.view_names and fmt != "metro":
        note(f"{FORMAT_NAMES[fmt]} holds intrinsics only: the {len(camera.view_names)} board "
             "poses and per-view residuals of the calibration are not written")
    w, h = camera.image_size
    typer.echo(f"converted {source} ({FORMAT_NAMES[source_fmt]}, {camera.lens}, {w}x{h} px) -> "
               f"{output} ({FORMAT_NAMES[fmt]})")
