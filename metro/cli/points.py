"""``metro apply`` and ``metro verify``: use a fitted model on image points."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from metro.cli.common import EXIT_OUT_OF_TOLERANCE, handles_errors, note, print_verification


@handles_errors
def apply(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL.json", help="A plane model written by metro calibrate plane.")],
    image_points: Annotated[Path, typer.Option("--image-points", help="Image points CSV (id,u,v), px.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="CSV to write: id,x,y in mm.")],
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")] = False,
) -> None:
    """Map image points to the plane: writes id,x,y (mm), same ids and order, full precision."""
    from metro.io.model_json import load_model
    from metro.io.output import check_writable, write_points_csv
    from metro.io.points_csv import read_image_points
    from metro.solvers.plane import PlaneModel

    check_writable(output, force)
    model = load_model(model_file)
    if not isinstance(model, PlaneModel):
        raise typer.BadParameter(f"{model_file} is a {model.kind} model; apply takes a plane model")
    image = read_image_points(image_points)
    xy = model.apply(image.xyz)
    # Exactly `id,x,y` and nothing else: users script against this file.
    write_points_csv(output, image.ids, xy, ["x", "y"], force=force)
    typer.echo(f"mapped {len(image)} points with {model.spec} -> {output}")


@handles_errors
def verify(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL.json", help="A model written by metro calibrate.")],
    image_points: Annotated[Path, typer.Option("--image-points", help="Check image points CSV (id,u,v), px.")],
    reference: Annotated[Path, typer.Option("--reference", help="Reference CSV with the true positions (mm).")],
    tolerance: Annotated[float | None, typer.Option("--tolerance", help="Radial tolerance, mm: pass when every check point is within it.", min=0.0)] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Verification JSON to write.")] = None,
    allow_unmatched: Annotated[bool, typer.Option("--allow-unmatched", help="Skip image ids that the reference lacks.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")] = False,
) -> None:
    """Verify a model at check points it never saw; exit 3 when out of tolerance."""
    from metro.calibration import verify_plane
    from metro.io.model_json import load_model
    from metro.io.output import check_writable, provenance, write_json_atomic
    from metro.io.points_csv import read_image_points, read_reference

    if output is not None:
        check_writable(output, force)
    model = load_model(model_file)
    image = read_image_points(image_points)
    ref = read_reference(reference)
    verification, notes = verify_plane(model, image, ref, tolerance, allow_unmatched,
                                       context={"model_file": str(model_file)})
    for text in notes:
        note(text)
    print_verification(verification)
    if output is not None:
        write_json_atomic(output, {**verification.to_dict(),
                                   "provenance": provenance([model_file, image_points, reference])},
                          force=force)
        typer.echo(f"-> {output}")
    if verification.verdict == "fail":
        raise typer.Exit(EXIT_OUT_OF_TOLERANCE)
