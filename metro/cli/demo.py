"""``metro demo``: run the whole job on the simulated cell that ships with metro."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from metro.cli.common import handles_errors, print_table


@handles_errors
def demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for everything the demo writes.")] = Path("metro-demo"),
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulation.")] = 2019,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing output folder.")] = False,
) -> None:
    """Simulate a dissertation-like cell, fit every plane model, verify each, say which wins."""
    from metro.demo import DEMO_TOLERANCE_MM, run_plane_demo
    from metro.io.output import OutputDir

    with OutputDir(output, force) as tmp:
        summary = run_plane_demo(tmp, seed=seed)
    cell = summary["cell"]
    typer.echo(f"Simulated cell: {cell['image_size'][0]}x{cell['image_size'][1]} camera "
               f"{cell['height_mm']:.0f} mm above a {cell['plane_size_mm'][0]:.0f} x "
               f"{cell['plane_size_mm'][1]:.0f} mm plate, k1 = {cell['distortion'][0]}, "
               f"{cell['pixel_noise_px']} px point noise, CMM noise {cell['cmm_noise_mm']} mm; "
               f"{summary['control_points']} control points ({cell['grid_pitch_mm']:.0f} mm grid), "
               f"{summary['check_points']} check points.")
    rows = []
    for r in summary["rows"]:
        name = r["model"] if r["model"] != "auto" else f"auto -> {r['chosen_spec']}"
        rows.append([name, str(r["n_params"]), f"{r['check_rms_mm']:.4f}",
                     f"{r['max_pos_mm'][0]:+.3f}", f"{r['max_neg_mm'][0]:+.3f}",
                     f"{r['max_pos_mm'][1]:+.3f}", f"{r['max_neg_mm'][1]:+.3f}",
                     r["verdict"].upper()])
    print_table(f"Deviation at {summary['check_points']} check points (mm); verdict at "
                f"{DEMO_TOLERANCE_MM} mm",
                ["model", "params", "rms", "max +X", "max -X", "max +Y", "max -Y", "verdict"], rows)
    typer.echo(f"noise floor of this cell (from its simulated noise): "
               f"{summary['noise_floor_rms_mm']:.4f} mm RMS")
    typer.echo(f"winner: {summary['selection']['reason']}")
    typer.echo(f"wrote {output}/ (cell/ inputs, models/, verification/, summary.json)")
