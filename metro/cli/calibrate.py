"""``metro calibrate ...``: fit models. One command per model family."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from metro.cli.common import handles_errors, note, print_table

app = typer.Typer(help="Fit image->world models from image points and reference (CMM) points.",
                  no_args_is_help=True)


@app.command("plane")
@handles_errors
def plane(
    image_points: Annotated[Path, typer.Option("--image-points", help="Image points CSV (id,u,v), px.")],
    reference: Annotated[Path, typer.Option("--reference", help="Reference CSV (id,x,y,z[,role]); rows with role 'check' are never fitted.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Model JSON to write.")],
    model: Annotated[str, typer.Option("--model", help="linear, affine, quadratic, poly:N (N=1..5), homography or auto.")] = "auto",
    allow_unmatched: Annotated[bool, typer.Option("--allow-unmatched", help="Fit on the matched ids when some image ids are not in the reference.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")] = False,
) -> None:
    """Fit a plane model (image px -> plane mm) and write it as a model JSON."""
    from metro.calibration import calibrate_plane
    from metro.io.model_json import save_model
    from metro.io.output import check_writable, provenance
    from metro.io.points_csv import read_image_points, read_reference
    from metro.solvers.plane import plane_fitter

    from metro.errors import InputError

    if model != "auto":
        try:
            plane_fitter(model)  # an unknown spec is a usage error, found before any work
        except InputError as exc:
            raise typer.BadParameter(str(exc), param_hint="--model") from None
    check_writable(output, force)
    image = read_image_points(image_points)
    ref = read_reference(reference)
    result = calibrate_plane(image, ref, model=model, allow_unmatched=allow_unmatched)
    for text in result.notes:
        note(text)
    if result.selection is not None:
        rows = [[c.spec, str(c.n_params or "-"),
                 "-" if c.score_rms_mm is None else f"{c.score_rms_mm:.4f}",
                 "-" if c.score_max_mm is None else f"{c.score_max_mm:.4f}",
                 "<- chosen" if c is result.selection.best else (c.error or "")]
                for c in result.selection.candidates]
        print_table(f"Candidates scored on {result.selection.scored_on} (mm)",
                    ["model", "params", "rms", "max", ""], rows)
        typer.echo(f"chosen: {result.selection.reason}")
    prov = provenance([image_points, reference])
    prov["calibration"] = result.summary()
    save_model(output, result.model, prov, force=force)
    info = result.model.fit_info
    typer.echo(f"{result.model.spec}: fitted on {info.n_points} control points, residual RMS "
               f"{info.residual_rms:.4f} mm, max {info.residual_max:.4f} mm -> {output}")
