"""``metro certify`` and ``metro demo``: the whole job for one cell."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from metro.cli.common import (
    EXIT_OUT_OF_TOLERANCE,
    handles_errors,
    note,
    overwrite,
    print_table,
    stdout_is_terminal,
)


def _summarise(results: dict, out: Path) -> None:
    plane, stereo = results["plane"], results["stereo"]
    tol = results["decision"]["tolerance_mm"]
    if plane is not None:
        rows = [
            [
                r["model"],
                str(r["n_params"]),
                f"{r['check_rms_mm']:.4f}",
                f"{r['max_pos_mm'][0]:+.3f}",
                f"{r['max_neg_mm'][0]:+.3f}",
                f"{r['max_pos_mm'][1]:+.3f}",
                f"{r['max_neg_mm'][1]:+.3f}",
                r["verdict"].upper(),
            ]
            if r.get("check_rms_mm") is not None
            else [r["model"], "-", "-", "-", "-", "-", "-", r["verdict"].upper()]
            for r in plane["comparison"]
        ]
        n = plane["verification"]["statistics"]["n"]
        print_table(
            f"2-D: deviation at {n} check points (mm); verdict at {tol:g} mm",
            ["model", "params", "rms", "max +X", "max -X", "max +Y", "max -Y", "verdict"],
            rows,
        )
        for r in plane["comparison"]:
            if r.get("reason"):
                typer.echo(f"{r['model']}: {r['verdict']}: {r['reason']}")
        typer.echo(f"certified model: {plane['chosen']} — {plane['reason']}")
        u = plane["uncertainty"]
        U = [p["U_mm"] for p in u["points"]]
        typer.echo(
            f"uncertainty: {u['method']}, {u['trials']} trials, {_coverage(u)} of the "
            f"check deviations {_u_range(U)} mm (image noise {u['pixel_sigma_source']})"
        )
    if stereo is not None:
        _print_stereo_frame(stereo)
        rows = []
        for r in stereo["comparison"]:
            ax = r["axis_rms_mm"]
            dl = "-" if r["length_max_abs_mm"] is None else f"{r['length_max_abs_mm']:.4f}"
            rows.append(
                [
                    r["model"],
                    " / ".join(f"{v:.3f}" for v in r["check_rms_px"].values()),
                    f"{ax['x']:.4f}",
                    f"{ax['y']:.4f}",
                    f"{ax['z']:.4f}",
                    f"{r['check_rms_mm']:.4f}",
                    f"{r['max_radial_mm']:.4f}",
                    dl,
                    f"{r['verdict'].upper()} / {str(r['length_verdict']).upper()}",
                ]
            )
        cams = " / ".join(c["name"] for c in stereo["cameras"])
        print_table(
            f"3-D: cameras calibrated, check points triangulated ({stereo['method']}) (mm)",
            [
                "model",
                f"check px {cams}",
                "rms X",
                "rms Y",
                "rms Z",
                "rms 3-D",
                "max",
                "max |dL|",
                "verdict / lengths",
            ],
            rows,
        )
        s = stereo["verification"]["statistics"]
        rows = [
            [
                a,
                f"{v['mean']:+.4f}",
                f"{v['std']:.4f}",
                f"{v['rms']:.4f}",
                f"{v['max_pos']:+.4f}",
                f"{v['max_neg']:+.4f}",
            ]
            for a, v in s["axes"].items()
        ]
        rows.append(
            ["radial", "-", "-", f"{s['radial']['rms']:.4f}", f"{s['radial']['max']:.4f}", ""]
        )
        print_table(
            f"3-D: triangulated check points against the CMM, n = {s['n']} (mm)",
            ["axis", "mean", "std", "rms", "max +", "max -"],
            rows,
        )
        u3 = stereo.get("uncertainty")
        if u3:
            U = [p["U_map_mm"] for p in u3["points"]]
            source = u3.get("pixel_sigma_source")
            noise = f" (image noise {source})" if source else ""
            typer.echo(
                f"uncertainty: {u3['method']}, {u3['trials']} trials, {_coverage(u3)} of "
                f"the triangulated check points {_u_range(U)} mm{noise}"
            )
        lengths = stereo.get("lengths")
        if lengths:
            mpe = lengths.get("mpe")
            judged = (
                f"MPE {mpe['A_mm']:g} + L/{mpe['K']:g} mm"
                if mpe
                else "no [stereo] mpe in the cell file"
            )
            U = [p["U_mm"] for p in lengths["pairs"] if "U_mm" in p]
            with_u = f", U (95 %, k = 1.96) {_u_range(U)} mm" if U else ""
            typer.echo(
                f"lengths: max |dL| {lengths['max_abs_dL_mm']:.4f} mm over "
                f"{len(lengths['pairs'])} pairs{with_u}, {judged} -> "
                f"{str(lengths.get('verdict')).upper()}"
            )
    robot = results.get("robot")
    if robot is not None:
        fit, s = robot["fit"], robot["verification"]["statistics"]
        typer.echo(
            f"robot to world ({robot['arm']['name']}): T_base_world fitted on {fit['n_control']} "
            f"control points touched, residual RMS {fit['residual_rms_mm']:.4f} mm; "
            f"{robot['scale_check']['statement']}"
        )
        typer.echo(
            f"robot to world: {s['n']} check points touched, radial RMS {s['radial']['rms']:.4f}"
            f" mm, max {s['radial']['max']:.4f} mm -> "
            f"{str(robot['verification']['verdict']).upper()}"
        )
    if results.get("sections"):
        print_table(
            "verdict by section: each against its own tolerance, U at 95 % coverage",
            ["section", "tolerance", "max", "U", "U/T", "capability", "verdict"],
            [_section_row(sec) for sec in results["sections"]],
        )
        for sec in results["sections"]:
            if sec.get("risk"):
                typer.echo(f"{sec['label']}: {sec['risk']}")
    for finding in results.get("findings") or []:
        typer.echo(f"finding: {finding['message']}")
    typer.echo(f"VERDICT: {results['verdict'].upper()} ({results['decision']['statement']})")
    wrote = ["results.json", "models/", "verification/"]
    for name in ("report.html", "cell.rrd", "cell.transform.json", "cell.robot_base.json"):
        if (out / name).exists():
            wrote.append(name)
    if results["export"] and results["export"].get("refused"):
        note(f"no transform exported: {results['export']['refused']}")
    if robot is not None and robot["export"].get("refused"):
        note(f"no robot-to-world transform exported: {robot['export']['refused']}")
    typer.echo(f"wrote {out}/: {', '.join(wrote)}")
    if (out / "report.html").exists():
        typer.echo(f"open the report: {(out / 'report.html').resolve()}")


def _coverage(u: dict) -> str:
    """How U is stated: its coverage probability and factor (older results: k only)."""
    if u.get("coverage_probability"):
        return f"U ({u['coverage_probability'] * 100:g} %, k = {u['k']:.2f})"
    return f"U (k = {u.get('k', 2):g})"


def _u_range(U: list[float]) -> str:
    from metro.metrology.expression import format_uncertainty

    lo, hi = min(U), max(U)
    return (
        format_uncertainty(lo)
        if format_uncertainty(lo) == format_uncertainty(hi)
        else (f"{format_uncertainty(lo)} .. {format_uncertainty(hi)}")
    )


def _section_row(sec: dict) -> list[str]:
    """One section of the verdict: the result rounded like its U (GUM 7.2.6)."""
    from metro.metrology.expression import format_like, format_uncertainty

    if sec["section"] == "lengths":
        result = f"|dL|/MPE {sec['max_over_mpe']:.2f}"
    else:
        result = f"{format_like(sec['max_mm'], sec['U_mm'])} mm"
    return [
        sec["label"],
        sec["tolerance"],
        result,
        f"{format_uncertainty(sec['U_mm'])} mm",
        f"{sec['U_over_T']:.2f}",
        sec["capability"],
        sec["verdict"].upper(),
    ]


@contextlib.contextmanager
def _progress():
    """A live status line on a terminal (rich); silent when output is piped."""
    if not stdout_is_terminal():
        yield lambda _text: None
        return
    from rich.console import Console

    with Console(stderr=True).status("certifying") as status:
        yield lambda text: status.update(text)


@handles_errors
def certify(
    cell_file: Annotated[
        Path, typer.Argument(metavar="CELL.toml", help="The cell file (see README).")
    ],
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="Results folder (default: <cell file stem>-results)."),
    ] = None,
    force: overwrite("Replace an existing results folder.") = False,
) -> None:
    """Certify a cell: calibrate, verify on check points, uncertainty, decision, report, export.

    Exit 0 when the cell passes, 3 when it is out of tolerance.
    """
    from metro.workflows.certify import run_certify

    output = output or cell_file.with_name(f"{cell_file.stem}-results")
    with _progress() as step:
        results = run_certify(cell_file, output, force, progress=step)
    _summarise(results, output)
    if results["verdict"] in ("fail", "conditional fail"):
        raise typer.Exit(EXIT_OUT_OF_TOLERANCE)


@handles_errors
def demo(
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Folder for everything the demo writes.")
    ] = Path("metro-demo"),
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulation.", min=0)] = 2019,
    force: overwrite("Replace an existing output folder.") = False,
) -> None:
    """Certify the simulated cell that ships with metro: the whole job, no hardware needed."""
    from metro.workflows.demo import run_demo

    with _progress() as step:
        results = run_demo(output, seed, force, progress=step)
    picked = None
    transform = output / "results" / "cell.transform.json"
    if transform.is_file():  # the cell passed and its transform was exported: pick with it
        from metro.workflows.pick_demo import demo_pick

        picked = demo_pick(transform, output / "pick", seed)
    meta = results["cell"]["metadata"]
    typer.echo(
        f"{results['cell']['description']}; {meta['simulated_pixel_noise_px']} px image "
        "noise. 3-D: two cameras over a stepped part measured on a CMM."
    )
    _summarise(results, output / "results")
    typer.echo(
        f"noise floor of the 2-D cell (from its simulated noise): "
        f"{meta['simulated_noise_floor_rms_mm']:.4f} mm RMS"
    )
    if "simulated_stereo_noise_floor_rms_mm" in meta:
        typer.echo(
            f"noise floor of the 3-D cell (its pixel noise propagated): "
            f"{meta['simulated_stereo_noise_floor_rms_mm']:.4f} mm RMS"
        )
    typer.echo(
        f"the cell's inputs are in {output}/cell/ (cell.toml, image_points.csv, reference.csv): "
        f"try `metro certify {output}/cell/cell.toml`"
    )
    if picked is not None:
        _print_demo_pick(output, *picked)
    _demo_simulate(output, seed)


def _demo_simulate(output: Path, seed: int) -> None:
    """The demo's short closed loop in physics (``metro simulate``), when MuJoCo is installed."""
    from metro.cli.simulate import print_run
    from metro.workflows.demo import DEMO_SIMULATE_PARTS, demo_simulate

    typer.echo("")
    with _progress() as step:
        doc, reason = demo_simulate(output / "simulate", seed, progress=step)
    if doc is None:
        typer.echo(f"the closed loop (metro simulate) is skipped: {reason}")
        return
    typer.echo(
        f"the closed loop (metro simulate --seed {seed} --parts {DEMO_SIMULATE_PARTS}): the "
        "cell certified from its rendered board views and the arm's touches, the parts picked "
        "with the certified chain and placed by a UR5e in MuJoCo"
    )
    print_run(doc, output / "simulate")


def _print_demo_pick(output: Path, doc: dict, comparison: dict) -> None:
    """The demo's pick: a table of what was found, with its error against the scene's truth."""
    from metro.cli.pick import print_picks
    from metro.workflows.pick_demo import summary_line

    known = {p["id"] for p in doc["images"][0]["parts"] if p["class"] != "unknown"}
    errors = {
        (0, pid): (c[0], c[1]) if pid in known else (None, None) for pid, c in comparison.items()
    }
    typer.echo("")
    print_picks(doc, truth_errors=errors)
    typer.echo(summary_line(doc, comparison))
    typer.echo(
        f"wrote {output}/pick/: scene.png (back light), truth.json, picks.json, "
        f"scene.overlay.png: try `metro pick {output}/pick/scene.png --transform "
        f"{output}/results/cell.transform.json -o picks.json`"
    )


def _print_stereo_frame(stereo: dict) -> None:
    """A pair calibrated from board images: its calibration, and its alignment to the CMM frame."""
    cal, fa = stereo.get("calibration") or {}, stereo.get("frame_alignment")
    if cal.get("source") == "board":
        typer.echo(
            f"3-D: pair calibrated from {cal['pairs_used']} board image pairs "
            f"({cal['board']}): RMS {cal['rms_px']:.4f} px, baseline "
            f"{cal['baseline_mm']:.3f} mm, epipolar RMS {cal['epipolar_rms_px']:.4f} px; "
            f"frame {cal['frame']}"
        )
    if fa:
        typer.echo(
            f"3-D: {fa['from_frame']} aligned to the CMM frame on {fa['n_control']} "
            f"control points (rigid): residual RMS {fa['rms_mm']:.4f} mm, max "
            f"{fa['max_mm']:.4f} mm at {fa['worst_id']}; check points not used"
        )
