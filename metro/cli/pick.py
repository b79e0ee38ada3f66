"""``metro pick``: parts in camera images -> picks.json (thin over metro.workflows.pick)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import typer

from metro.cli.common import handles_errors, overwrite, print_table

Lighting = Literal["auto", "back", "front"]  # metro.robot.vision.segment.LIGHTINGS


@handles_errors
def pick(
    images: Annotated[
        list[Path],
        typer.Argument(metavar="IMAGE...", help="One image per --transform, in the same order."),
    ],
    transform: Annotated[
        list[Path],
        typer.Option(
            "--transform",
            metavar="T.json",
            help="A verified transform (metro export / certify); give it twice for two cameras.",
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="picks.json to write.")] = Path(
        "picks.json"
    ),
    colour: Annotated[
        list[Path] | None,
        typer.Option(
            "--colour",
            "--colour-image",
            metavar="IMAGE",
            help=(
                "A front-lit image of the same unmoved scene by the same camera, to read the "
                "solids' colours from (the geometry stays the back-lit IMAGE's); one per "
                "--transform, in the same order."
            ),
        ),
    ] = None,
    parts: Annotated[
        Path | None,
        typer.Option(
            "--parts", metavar="P.toml", help="The parts catalogue.", show_default="metro's own"
        ),
    ] = None,
    lighting: Annotated[
        Lighting, typer.Option("--lighting", help="Back light: dark parts on a bright plate.")
    ] = "auto",
    overlay: Annotated[
        Path | None,
        typer.Option(
            "--overlay",
            metavar="DIR",
            help="Write each image with what was found drawn on it (PNG).",
        ),
    ] = None,
    robot: Annotated[
        Path | None,
        typer.Option(
            "--robot",
            metavar="BASE.json",
            help="A robot-base file (metro calibrate robot): plan each part for the arm.",
        ),
    ] = None,
    arm: Annotated[
        str | None,
        typer.Option(
            "--arm",
            metavar="ARM",
            help="The arm with the gripper as its TCP: an arm file or a built-in name (ur5e).",
        ),
    ] = None,
    bins: Annotated[
        Path | None,
        typer.Option(
            "--bins", metavar="B.toml", help="Where parts go.", show_default="metro's own"
        ),
    ] = None,
    home_deg: Annotated[
        str | None,
        typer.Option(
            "--home-deg",
            metavar="Q1,Q2,...",
            help="The joints the arm starts from, deg.",
            show_default="all 0",
        ),
    ] = None,
    urscript: Annotated[
        Path | None,
        typer.Option(
            "--urscript", metavar="FILE", help="Also write the plans as a URScript program."
        ),
    ] = None,
    force: overwrite("Overwrite existing outputs.") = False,
) -> None:
    """Find, classify, measure and locate the catalogue's parts, in the transform's world mm.

    With --robot and --arm, also plan each part for the arm: the grasp pose in the base frame,
    the joints, its bin or the plate hole it fits (docs/picks.md); --urscript writes the program.
    """
    from metro.workflows.pick import pick as run_pick

    home = None if home_deg is None else _floats(home_deg, "--home-deg")
    doc = run_pick(
        images,
        transform,
        output,
        parts,
        lighting,
        overlay,
        force=force,
        robot_path=robot,
        arm=arm,
        bins_path=bins,
        home_deg=home,
        urscript_path=urscript,
        colour_paths=colour or None,
    )
    print_picks(doc)
    _note_colour_astray(doc)
    if robot is not None:
        from metro.cli.common import note

        print_plans(doc)
        for text in doc["robot"]["notes"]:
            note(text)
    wrote = [str(output)] + ([str(urscript)] if urscript else [])
    typer.echo(f"wrote {' and '.join(wrote)}" + (f" and overlays in {overlay}/" if overlay else ""))


def _note_colour_astray(doc: dict) -> None:
    """Say so once per image when its colour image does not show parts where the image does."""
    from metro.cli.common import note
    from metro.robot.vision.locate import COLOUR_FRAME_ASTRAY

    for image in doc["images"]:
        if "colour_image" not in image:
            continue
        astray = [p["id"] for p in image["parts"] if COLOUR_FRAME_ASTRAY in (p["reason"] or "")]
        if astray:
            note(
                f"{len(astray)} part(s) of {image['file']} ({', '.join(astray[:8])}"
                f"{', ...' if len(astray) > 8 else ''}) are not where the colour image "
                f"{image['colour_image']['file']} shows them: is it of this scene, taken with "
                "the parts unmoved?"
            )


def _floats(text: str, option: str) -> list[float]:
    import math

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values):
        raise typer.BadParameter(
            f"expected finite numbers separated by commas, got {text!r}", param_hint=option
        )
    return values


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_picks(doc: dict, truth_errors: dict | None = None) -> None:
    """One table per image: class, x, y, yaw (and the error against truth when given)."""
    from rich.markup import escape

    for k, image in enumerate(doc["images"]):
        columns = ["id", "class", "x mm", "y mm", "yaw deg", "pickable"]
        if truth_errors is not None:
            columns += ["err mm", "yaw err"]
        columns.append("reason")
        rows = []
        for p in image["parts"]:
            row = [
                p["id"],
                escape(p["class"]),
                _fmt(p["x_mm"], ".3f"),
                _fmt(p["y_mm"], ".3f"),
                _fmt(p["yaw_deg"], ".2f"),
                "yes" if p["pickable"] else "no",
            ]
            if truth_errors is not None:
                err = truth_errors.get((k, p["id"]), (None, None))
                row += [_fmt(err[0], ".3f"), _fmt(err[1], ".2f")]
            # why a part is unknown or not pickable; last, so a long reason does not widen the rest
            row.append(escape(p["reason"] or "") if not p["pickable"] else "")
            rows.append(row)
        known = sum(p["class"] != "unknown" for p in image["parts"])
        title = (
            f"{escape(image['file'])}: {len(image['parts'])} part(s), {known} recognised, "
            f"{image['lighting']} light"
        )
        if rows:
            print_table(title, columns, rows)
        else:
            typer.echo(title)


def print_plans(doc: dict) -> None:
    """The arm's plan per part: where it grasps (base frame), where it puts it."""
    from rich.markup import escape

    robot = doc["robot"]
    rows = []
    # two cameras: the parts both saw are the ones planned
    for p in doc.get("parts_3d") or doc["images"][0]["parts"]:
        if p["class"] == "unknown":
            continue
        if not p["pickable"]:
            rows.append(
                [p["id"], escape(p["class"]), "-", "-", "-", "-", escape(p["reason"] or "")]
            )
            continue
        place = p["place"]
        to = (
            f"bin {place['bin']}"
            if place["to"] == "bin"
            else f"hole {place['hole']} ({place['shape']}) of {place['plate']}"
        )
        x, y, z = p["base_mm"]
        rows.append(
            [
                p["id"],
                escape(p["class"]),
                f"{x:.2f}, {y:.2f}, {z:.2f}",
                f"{p['grasp']['yaw_deg']:.2f}",
                " ".join(f"{v:.1f}" for v in np.degrees(p["joints_rad"])),
                escape(to),
                escape(place["note"] or ""),
            ]
        )
    print_table(
        f"plans for {escape(robot['arm']['name'])} (robot base {escape(robot['file'])})",
        ["id", "class", "grasp in base mm", "tool yaw deg", "joints deg", "to", "note / reason"],
        rows,
    )
