"""What every command shares: error handling, output checks, printing results."""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Annotated, Any, Literal

import typer
import typer.core

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE, EXIT_OUT_OF_TOLERANCE = 0, 1, 2, 3

# The fixed choices of the command line as types Typer makes real choices of (anything else is a
# usage error, exit 2, and --help lists them). They repeat the core's tuples so that
# `metro --help` imports no numerics; tests/cli/test_choices.py checks that they agree.
Refine = Literal["none", "distortion"]  # metro.solvers.dlt.REFINE_CHOICES
Method = Literal["linear", "optimal"]  # metro.stereo.triangulate.METHODS
Alignment = Literal["auto", "none", "rigid", "control"]  # "auto" + stereo.length.ALIGNMENTS
Lens = Literal["pinhole", "radial2", "opencv4", "opencv5", "opencv8"]  # solvers.camera.LENS_MODELS
Refinement = Literal["saddle", "subpix", "subpix-fixed", "none"]  # metro.boards.detect.REFINEMENTS
TsaiOptimise = Literal["basic", "full"]  # metro.solvers.tsai.OPTIMISE
TsaiObjective = Literal["sensor", "pixel"]  # metro.solvers.tsai.OBJECTIVES


def overwrite(help: str = "Overwrite an existing output.") -> Any:
    """The ``--force`` option of a command that writes (off by default); ``help`` says what."""
    return Annotated[bool, typer.Option("--force", help=help, show_default="off")]


#: ``--force`` as most commands say it: ``force: Overwrite = False``.
Overwrite = overwrite()

# ``metro --help`` lists the commands in the order of the job: the whole job for a cell, its
# steps one by one, what is done with the results, then the tools around them.
COMMAND_ORDER = (
    "certify",
    "demo",
    "calibrate",
    "verify",
    "apply",
    "triangulate",
    "report",
    "view",
    "export",
    "pick",
    "simulate",
    "board",
    "convert",
    "parts",
    "arm",
)


class MetroGroup(typer.core.TyperGroup):
    """metro's root command group: the commands in :data:`COMMAND_ORDER` (any other after
    them), and every flag (a bool option, ``--help`` too) shown as a flag, not as ``<bool>``,
    in the help of every command below it."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        _flags_as_flags(self)

    def list_commands(self, ctx: Any) -> list[str]:
        names = super().list_commands(ctx)
        rank = {name: k for k, name in enumerate(COMMAND_ORDER)}
        return sorted(names, key=lambda name: rank.get(name, len(rank)))


def _flags_as_flags(command: Any) -> None:
    for param in getattr(command, "params", ()):
        if getattr(param, "is_flag", False):
            param.metavar = ""  # Typer 0.29 prints the metavar; a flag takes no value
    help_option = command.get_help_option

    def get_help_option(ctx: Any, _help_option: Callable = help_option) -> Any:
        option = _help_option(ctx)
        if option is not None:
            option.metavar = ""
        return option

    command.get_help_option = get_help_option
    for sub in getattr(command, "commands", {}).values():
        _flags_as_flags(sub)


def fail(message: str) -> None:
    """Print one line on stderr and exit 1."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def note(message: str) -> None:
    typer.echo(f"note: {message}", err=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is, so that it unwinds like Ctrl-C (outputs cleaned up)."""


def _terminate(signum, frame):
    raise Terminated


@contextlib.contextmanager
def _sigterm_like_sigint():
    """While a command runs, SIGTERM (kill, a scheduler, systemd) interrupts it like SIGINT."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _paths(values) -> list:
    from pathlib import Path

    out = []
    for value in values:
        if isinstance(value, Path):
            out.append(value)
        elif isinstance(value, list | tuple):
            out += [v for v in value if isinstance(v, Path)]
    return out


def handles_errors(func: Callable) -> Callable:
    """Turn metro's errors (and unreadable files) into one stderr line and exit code 1.

    Also: no command reads or writes a path inside an unfinished results folder (one a stopped
    run left), and SIGTERM stops a command as Ctrl-C does: exit 130 (143 for SIGTERM), with
    what it was writing removed.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any):
        from metro.errors import MetroError
        from metro.io.output import check_not_partial

        try:
            with _sigterm_like_sigint():
                for path in _paths([*args, *kwargs.values()]):
                    check_not_partial(path)
                return func(*args, **kwargs)
        except MetroError as exc:
            fail(str(exc))
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            fail(f"{where}{exc.strerror or exc}")
        except Terminated:
            typer.echo("terminated (SIGTERM); nothing was written", err=True)
            raise typer.Exit(128 + signal.SIGTERM) from None
        except KeyboardInterrupt:
            typer.echo("interrupted; nothing was written", err=True)
            raise typer.Exit(130) from None
        except (typer.Exit, typer.Abort, typer.BadParameter, typer.exceptions.TyperException):
            raise  # Typer's own exits and usage errors (exit 2) reach Typer untouched
        except MemoryError:
            fail("out of memory: reduce the problem (points, trials) and try again")
        except (
            Exception
        ) as exc:  # last resort: a bug must still not greet the user with a traceback
            if os.environ.get("METRO_DEBUG", "") not in ("", "0"):
                raise  # METRO_DEBUG=1: the traceback, for whoever debugs it
            fail(
                f"internal error, please report it (METRO_DEBUG=1 shows the traceback): "
                f"{type(exc).__name__}: {exc}"
            )

    return wrapper


def expand_globs(paths: list, option: str) -> list:
    """Each path as given, or, when it holds a wildcard (``*``, ``?``, ``[``) and names no file,
    the files it matches, sorted: ``--left 'left*.jpg'`` as well as ``--left a.jpg --left b.jpg``.
    A pattern that matches nothing is a usage error (exit 2)."""
    import glob
    from pathlib import Path

    out = []
    for path in paths:
        text = str(path)
        if any(c in text for c in "*?[") and not Path(text).exists():
            matches = sorted(glob.glob(text))
            if not matches:
                raise typer.BadParameter(f"{text!r} matches no file", param_hint=option)
            out += [Path(m) for m in matches]
        else:
            out.append(path)
    return out


def positive_finite(value: float | None) -> float | None:
    """Option callback: a finite number > 0 (else a usage error, exit 2)."""
    import math

    if value is not None and not (math.isfinite(value) and value > 0):
        raise typer.BadParameter(f"must be a finite number > 0, got {value}")
    return value


def mpe_option(value: str | None) -> str | None:
    """Option callback: ``A_MM,K`` with A >= 0 and K > 0 (else a usage error, exit 2)."""
    if value is not None:
        from metro.errors import InputError
        from metro.stereo.length import parse_mpe

        try:
            parse_mpe(value)
        except InputError as exc:
            raise typer.BadParameter(str(exc)) from None
    return value


def image_size_option(value: str | None) -> str | None:
    """Option callback: ``WIDTHxHEIGHT`` in px, both > 0 (else a usage error, exit 2)."""
    if value is not None:
        from metro.errors import InputError
        from metro.workflows.calibration3d import parse_image_size

        try:
            parse_image_size(value)
        except InputError as exc:
            raise typer.BadParameter(str(exc)) from None
    return value


def load_camera(path):
    """The camera model in ``path`` (metro JSON or a foreign format ``load_model`` reads);
    another kind of model is refused naming the file."""
    from metro.errors import InputError
    from metro.io.model_json import load_model
    from metro.solvers.camera import CameraModel

    model = load_model(path)
    if not isinstance(model, CameraModel):
        raise InputError(f"is a {type(model).__name__} file, not a camera model", path=path)
    return model


def stdout_is_terminal() -> bool:
    return sys.stdout.isatty()


def format_mm(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:+.{digits}f}" if value < 0 else f"{value:.{digits}f}"


def print_table(title: str, columns: list[str], rows: list[list[str]]) -> None:
    """A rich table on a terminal; plain aligned text (easy to grep) otherwise."""
    if stdout_is_terminal():
        from rich.console import Console
        from rich.table import Table

        table = Table(title=title)
        for k, col in enumerate(columns):
            table.add_column(col, justify="left" if k == 0 else "right")
        for row in rows:
            table.add_row(*row)
        Console().print(table)
        return
    widths = [max([len(str(c)), *(len(str(r[k])) for r in rows)]) for k, c in enumerate(columns)]
    typer.echo(title)
    typer.echo(
        "  ".join(
            c.ljust(w) if k == 0 else c.rjust(w)
            for k, (c, w) in enumerate(zip(columns, widths, strict=True))
        )
    )
    for row in rows:
        typer.echo(
            "  ".join(
                str(v).ljust(w) if k == 0 else str(v).rjust(w)
                for k, (v, w) in enumerate(zip(row, widths, strict=True))
            )
        )


def print_verification(verification, title: str = "Deviation at check points (mm)") -> None:
    """The statistics of a Verification: per axis and radial, then the worst points."""
    stats = verification.statistics
    rows = []
    for axis, s in stats["axes"].items():
        rows.append(
            [
                axis,
                format_mm(s["mean"]),
                format_mm(s["std"]),
                format_mm(s["rms"]),
                format_mm(s["max_pos"]),
                format_mm(s["max_neg"]),
            ]
        )
    r = stats["radial"]
    rows.append(
        ["radial", "-", "-", format_mm(r["rms"]), format_mm(r["max"]), f"p95 {r['p95']:.4f}"]
    )
    print_table(
        f"{title}, n = {stats['n']}", ["axis", "mean", "std", "rms", "max +", "max -"], rows
    )
    worst = ", ".join(f"{w['id']} ({w['radial']:.4f})" for w in stats["worst"])
    typer.echo(f"worst points: {worst}")
    tol = verification.tolerance_mm
    if tol is None:
        typer.echo("verdict: not judged (give --tolerance MM)")
    else:
        extra = (
            f"; {len(verification.failing_ids)} point(s) outside"
            if verification.failing_ids
            else ""
        )
        typer.echo(
            f"verdict: {verification.verdict.upper()} at tolerance {tol:g} mm "
            f"({verification.decision_rule}){extra}"
        )
