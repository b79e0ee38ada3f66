"""``metro simulate``: the closed loop in the simulated cell (thin over workflows.simulate)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from metro.cli.common import handles_errors, overwrite, print_table


def _mm(value) -> str:
    return "-" if value is None else f"{value:.3f}"


@handles_errors
def simulate(
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Folder for everything the run writes.")
    ] = Path("metro-simulate"),
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulation.", min=0)] = 0,
    parts: Annotated[int, typer.Option("--parts", help="Parts on the plate.", min=1, max=20)] = 8,
    force: overwrite("Replace an existing output folder.") = False,
) -> None:
    """Closed loop in a simulated cell: certify, see, plan, and pick the parts in physics.

    The cell's files are written (board views rendered through the camera, the arm's touches of
    an artefact) and certified (metro certify: camera and robot base), the parts rendered
    back-lit and front-lit and picked with the certified chain (metro pick --colour --robot),
    and a UR5e in a MuJoCo cell executes the plans; per part the grasp error against the part's
    true pose (split into camera, robot and control shares) and whether it ended in its bin or
    hole. Needs MuJoCo (metro's sim extra). Exit 3 when the camera or the robot's base fails
    its verification (nothing is picked then).
    """
    from metro.workflows.simulate import run_simulate

    doc = run_simulate(output, seed=seed, n_parts=parts, force=force)
    if not print_run(doc, output):
        raise typer.Exit(3)


def print_run(doc: dict, output: Path) -> bool:
    """What a run certified, its table of parts and its summary (``metro simulate`` and
    ``metro demo`` print it alike); False when it stopped out of tolerance."""
    from rich.markup import escape

    seed = doc["seed"]
    c, r = doc["camera_transform"], doc["robot_base"]
    # a run that stopped was not certified: its first word must not say it was
    certified = "certified" if doc["verdict"] == "pass" else "NOT certified"
    typer.echo(
        f"{certified} (metro certify, {output}/{doc['certificate']['report']}): camera from "
        f"{doc['certificate']['camera']['views']} rendered board views, check points max "
        f"{c['check_radial_max_mm']:.4f} mm -> {c['verdict'].upper()}; robot base from the "
        f"arm's touches, check points max {r['check_radial_max_mm']:.4f} mm -> "
        f"{r['verdict'].upper()} (tolerance {c['tolerance_mm']:g} mm)"
    )
    if doc["verdict"] != "pass":
        typer.echo(
            f"OUT OF TOLERANCE: {doc['stopped']}; nothing picked; wrote {output}/: run.json, "
            f"cell/ (the cell's files), certificate/ ({doc['certificate']['report']} names "
            "which check points failed)"
        )
        return False
    rows = []
    for p in doc["parts"]:
        s = p["shares"] or {}

        def norm(key, s=s):
            v = s.get(key)
            return None if v is None else sum(x * x for x in v) ** 0.5

        rows.append(
            [
                escape(p["id"]),
                escape(p["class"]),
                escape(p["true_class"] or "-"),
                "yes" if p["executed"] else "no",
                _mm(p["grasp_error_norm_mm"]),
                _mm(norm("camera_mm")),
                _mm(norm("robot_mm")),
                _mm(p.get("robot_U_mm")),
                _mm(norm("control_mm")),
                "-" if p["yaw_error_deg"] is None else f"{p['yaw_error_deg']:.3f}",
                escape(p["target"] or "-"),
                {True: "yes", False: "NO", None: "-"}[p["in_target"]],
            ]
        )
    n = doc["summary"]["parts_in_scene"]
    print_table(
        f"metro simulate: seed {seed}, {n} part{'' if n == 1 else 's'}",
        ["id", "class", "true class", "picked", "grasp mm", "camera", "robot", "robot U",
         "control", "yaw deg", "target", "in it"],
        rows,
    )  # fmt: skip
    s = doc["summary"]
    g, y = s["grasp_error_norm_mm"], s["yaw_error_deg"]
    typer.echo(
        f"{s['executed']} of {s['picks']} picks executed, {s['in_target']} in their bin or hole; "
        f"grasp error RMS {_mm(g['rms'])} mm, max {_mm(g['max'])} mm; yaw error max "
        f"{'-' if y['max'] is None else format(y['max'], '.3f')} deg"
    )
    u = s["robot_share_within_U"]
    typer.echo(
        f"robot share within its U (95 %, the base fit's Monte Carlo at each grasp): "
        f"{u['within_U']} of {u['n']}"
    )
    for item in s["not_picked"]:
        typer.echo(f"not picked: {escape(item['id'])} ({escape(item['class'])}): "
                   f"{escape(item['reason'] or '')}")  # fmt: skip
    typer.echo(
        f"wrote {output}/: run.json, run.rrd (open it with rerun), picks.json, scene.png, "
        "colour.png, cell/ (the cell's files), certificate/ (metro certify's results and report)"
    )
    return True
