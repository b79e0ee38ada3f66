"""The catalogue of hostile inputs: one row per way a careful attacker or a clumsy user can
hurt metro, and the promise every row is checked against.

The promise (``docs/conventions.md``, issue 9): bad input exits 1 with exactly one ``error:``
line on stderr that names the file to blame, never a traceback or an "internal error"; usage
errors exit 2; nothing is written and nothing that existed is changed.

How a row is checked (``test_catalogue.py``), for free, whatever the row:

- the command runs in-process (Typer's ``CliRunner``; ``subprocess=True`` for the rare row that
  needs a real process) with the row's temp folder as the working directory;
- the exit code is ``exit``;
- exit 1: stderr holds exactly one line starting with ``error:``, it is the last line, it
  matches ``stderr`` (``re.search``) and, when the builder returned a file under the key
  ``"bad"`` (or the key given in ``blame``), it names that file;
- exit 2: the whole stderr matches ``stderr``;
- nothing at the file-descriptor level (no ``libpng error`` or OpenCV warning that bypasses
  Python's ``sys.stderr``), no ``Traceback``, no ``internal error``;
- every file in the row's temp folder after the run is exactly as it was before (so no output
  created, pre-existing outputs unchanged byte for byte, no temp files left behind), and the
  shared valid inputs are untouched.

How to add a row: append a :class:`Case` to ``CASES`` in one of the ``cases_*.py`` modules of
this folder (each section of the catalogue has its own module, so engineers do not conflict;
a new module named ``cases_*.py`` is collected automatically)::

    Case("apply-nan-u",                                    # unique id, shown by pytest
         "apply {plane_model} --image-points {bad} -o {tmp}/out.csv",
         edit("image_points", lambda t: t.replace(",", ",nan,", 1)),   # or any builder
         exit=1, stderr=r"expected a finite number")

A row for a hole that is not fixed yet carries ``marks=(hole("why"),)``: it must fail until
the fix lands (strict xfail), then the mark goes.

``argv`` is split like a shell line (``shlex``), then each word is formatted with the
placeholders: every path of :class:`~tests.hostile.conftest.Valid` (``{image_points}``,
``{reference}``, ``{plane_model}``, ``{verification}``, ``{cmm}``, ``{left_points}``,
``{left_model}``, ``{right_points}``, ``{right_model}``, ``{board_png}``, ``{cell}``, ...),
``{tmp}`` (the row's temp folder) and whatever the builder returns. A builder is
``build(tmp: Path, valid: Valid) -> dict[str, Path]``; it writes its hostile files into
``tmp`` (never into the valid folder). The helpers below cover most rows: :func:`text`,
:func:`data`, :func:`edit`, :func:`edit_json`, :func:`existing`, :func:`cell_edit`, and
:func:`combine` to join several.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

Builder = Callable[[Path, object], dict[str, Path]]


@dataclass(frozen=True)
class Case:
    """One hostile input: the command line, the files it needs, and what metro must answer."""

    id: str
    argv: str
    build: Builder | None = None
    exit: int = 1
    stderr: str = ""
    blame: str = "bad"  # the placeholder whose file the error line must name ("" = none)
    env: dict[str, str] = field(default_factory=dict)
    subprocess: bool = False
    marks: tuple = ()  # pytest marks, e.g. (hole("why"),) for a hole not fixed yet


def hole(reason: str, run: bool = True):
    """Mark a row as a known hole not fixed yet: it must fail (strict xfail) until it is fixed."""
    import pytest

    return pytest.mark.xfail(strict=True, reason=f"known hole: {reason}", run=run)


def _nothing(tmp: Path, valid) -> dict[str, Path]:
    return {}


def text(name: str, content: str) -> Builder:
    """Write ``content`` (UTF-8) to ``tmp/name``: the bad file."""
    return data(name, content.encode("utf-8"))


def data(name: str, content: bytes) -> Builder:
    """Write ``content`` (bytes) to ``tmp/name``: the bad file."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
        return {"bad": path}

    return build


def edit(
    source: str, change: Callable[[str], str], name: str | None = None, key: str = "bad"
) -> Builder:
    """A copy of the valid file ``source`` (an attribute of Valid) with ``change`` applied."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        src: Path = getattr(valid, source)
        path = tmp / (name or src.name)
        before = src.read_text(encoding="utf-8")
        after = change(before)
        assert after != before, f"the edit of {src.name} changed nothing"
        path.write_text(after, encoding="utf-8")
        return {key: path}

    return build


def edit_json(
    source: str, change: Callable[[dict], object], name: str | None = None, key: str = "bad"
) -> Builder:
    """A copy of the valid JSON file ``source`` after ``change(d)`` edited ``d`` in place
    (or returned a replacement)."""

    def text_change(before: str) -> str:
        d = json.loads(before)
        out = change(d)
        return json.dumps(d if out is None else out, indent=1)

    return edit(source, text_change, name, key)


def existing(name: str, content: bytes = b"precious\n") -> Builder:
    """A pre-existing output file that must survive unchanged (placeholder ``{existing}``)."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
        return {"existing": path}

    return build


def cell_edit(change: Callable[[str], str] | None = None, name: str = "cell.toml") -> Builder:
    """A copy of the valid cell file in ``tmp`` (its input paths made absolute, so they still
    point at the valid files) with ``change`` applied to its text."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        text_ = valid.cell.read_text(encoding="utf-8")
        text_ = re.sub(
            r'= "((?:stereo/)?[\w.]+\.csv)"',
            lambda m: f'= "{(valid.root / m.group(1)).as_posix()}"',
            text_,
        )
        if change is not None:
            text_ = change(text_)
        path = tmp / name
        path.write_text(text_, encoding="utf-8")
        return {"bad": path}

    return build


def copy(source: str, name: str | None = None, key: str = "copy") -> Builder:
    """A verbatim copy of a valid file (e.g. an input that must not be overwritten)."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        src: Path = getattr(valid, source)
        path = tmp / (name or src.name)
        shutil.copyfile(src, path)
        return {key: path}

    return build


def folder(name: str, key: str = "bad") -> Builder:
    """An empty folder where a file is expected."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        path = tmp / name
        path.mkdir(parents=True)
        return {key: path}

    return build


def combine(*builders: Builder) -> Builder:
    def build(tmp: Path, valid) -> dict[str, Path]:
        out: dict[str, Path] = {}
        for b in builders:
            out.update(b(tmp, valid))
        return out

    return build


def build_row(case: Case, tmp: Path, valid) -> dict[str, Path]:
    return (case.build or _nothing)(tmp, valid)
