"""Run every row of the hostile catalogue (``cases_*.py``); check the promise (catalogue.py)."""

from __future__ import annotations

import importlib
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from metro.cli.app import app
from tests.hostile.catalogue import Case, build_row

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def _all_cases() -> list[Case]:
    cases: list[Case] = []
    for module_path in sorted(HERE.glob("cases_*.py")):
        module = importlib.import_module(f"tests.hostile.{module_path.stem}")
        cases += module.CASES
    ids = [c.id for c in cases]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    assert not duplicates, f"duplicate case ids: {duplicates}"
    return cases


CASES = _all_cases()


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root`` with its bytes (None for a folder)."""
    out: dict[str, bytes | None] = {}
    for path in sorted(root.rglob("*")):
        rel = str(path.relative_to(root))
        out[rel] = (
            None
            if path.is_dir() and not path.is_symlink()
            else (path.read_bytes() if path.is_file() else b"<special>")
        )
    return out


def listing(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


def run_case(case: Case, places: dict[str, Path], tmp: Path) -> tuple[int, str]:
    argv = [
        word.format(**{k: str(v) for k, v in places.items()}) for word in shlex.split(case.argv)
    ]
    if case.subprocess:
        env = {**os.environ, **case.env, "PYTHONPATH": str(REPO)}
        proc = subprocess.run(
            [sys.executable, "-m", "metro", *argv],
            cwd=tmp,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        return proc.returncode, proc.stderr
    result = CliRunner().invoke(app, argv, env=case.env or None)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # an uncaught exception is a failure of the row, with its traceback
    return result.exit_code, result.stderr


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=c.marks) for c in CASES])
def test_hostile(case: Case, valid, tmp_path, monkeypatch, capfd):
    check_case(case, valid, tmp_path, monkeypatch, capfd)


def check_case(case: Case, valid, tmp_path, monkeypatch, capfd) -> None:
    work = tmp_path / "work"
    work.mkdir()
    places = {**valid.placeholders(), "tmp": work}
    places.update(build_row(case, work, valid))
    before, valid_before = snapshot(work), listing(valid.root)
    monkeypatch.chdir(work)
    capfd.readouterr()

    code, stderr = run_case(case, places, work)

    fd_out, fd_err = capfd.readouterr()
    assert code == case.exit, f"exit {code}, expected {case.exit}; stderr:\n{stderr}"
    for bad in ("Traceback", "internal error"):
        assert bad not in stderr, stderr
    if not case.subprocess:
        assert fd_err == "" and fd_out == "", f"output bypassing Python: {fd_out}{fd_err}"
    lines = [line for line in stderr.splitlines() if line.strip()]
    if case.exit == 1:
        errors = [line for line in lines if line.startswith("error:")]
        assert len(errors) == 1, f"expected one error: line, got:\n{stderr}"
        assert lines[-1] == errors[0], f"the error: line is not the last:\n{stderr}"
        assert re.search(case.stderr, errors[0]), f"{case.stderr!r} not in {errors[0]!r}"
        if case.blame and case.blame in places and case.blame not in ("tmp",):
            name = places[case.blame].name
            assert name in errors[0], f"the error does not name {name}: {errors[0]!r}"
    else:
        assert re.search(case.stderr, stderr, re.S), f"{case.stderr!r} not in:\n{stderr}"
    assert snapshot(work) == before, "files in the working folder changed"
    assert listing(valid.root) == valid_before, "the shared valid inputs changed"


@pytest.mark.parametrize(
    "case",
    [
        # writes its output: "nothing written" must catch it
        Case("twin-writes", "board render chessboard:9x6:30 -o {tmp}/b.svg", exit=0),
        # exits 1 but the message does not name the file
        Case(
            "twin-unnamed",
            "apply {plane_model} --image-points {tmp}/absent.csv -o {tmp}/o.csv",
            stderr=r"not found",
            blame="plane_model",
        ),
        # overwrites an existing output with --force
        Case(
            "twin-overwrites",
            "board render chessboard:9x6:30 -o {existing} --force",
            lambda tmp, valid: {"existing": (tmp / "b.svg", (tmp / "b.svg").write_text("x"))[0]},
            exit=0,
        ),
    ],
    ids=lambda c: c.id,
)
def test_the_checks_can_fail(case, valid, tmp_path, monkeypatch, capfd):
    """Negative twins: rows that break the promise must fail the checks."""
    with pytest.raises(AssertionError):
        check_case(case, valid, tmp_path, monkeypatch, capfd)
