"""``metro view --spawn`` without a display or with a viewer that dies: exit 1 with one message;
``METRO_DEBUG=1`` shows the traceback of an internal error instead of the one-line message."""

from __future__ import annotations

import shutil
import subprocess

import pytest
from typer.testing import CliRunner

from metro.cli import report
from metro.cli.app import app

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def results_dir(results_2d_dir, tmp_path):
    folder = tmp_path / "results"
    shutil.copytree(results_2d_dir, folder)
    return folder


class FakeViewer:
    """Stands in for the rerun viewer: exits with ``code`` at once, or runs (``code=None``)."""

    started: list = []

    def __init__(self, code, message=b""):
        self.code, self.message = code, message

    def __call__(self, args, **kwargs):
        FakeViewer.started.append(args)
        kwargs["stderr"].write(self.message)
        kwargs["stderr"].flush()
        return self

    def wait(self, timeout):
        if self.code is None:
            raise subprocess.TimeoutExpired("rerun", timeout)
        return self.code


def test_spawn_without_a_display_is_an_error_before_any_work(results_dir, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(report.sys, "platform", "linux")
    FakeViewer.started = []
    monkeypatch.setattr(report.subprocess, "Popen", FakeViewer(None))
    r = run("view", results_dir, "--spawn")
    assert r.exit_code == 1
    assert r.stderr.startswith("error: --spawn needs a display") and r.stderr.count("\n") == 1
    assert not (results_dir / "cell.rrd").exists() and FakeViewer.started == []


def test_a_viewer_that_dies_at_start_is_exit_1(results_dir, monkeypatch):
    pytest.importorskip("rerun")
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(
        report.subprocess,
        "Popen",
        FakeViewer(101, b"starting\nError: failed to open display :99\n"),
    )
    r = run("view", results_dir, "--spawn")
    assert r.exit_code == 1
    assert (
        "the rerun viewer exited with code 101 at start (Error: failed to open display" in r.stderr
    )
    assert (results_dir / "cell.rrd").is_file()  # the recording itself is kept


def test_a_running_viewer_is_success(results_dir, monkeypatch):
    pytest.importorskip("rerun")
    monkeypatch.setenv("DISPLAY", ":0")
    FakeViewer.started = []
    monkeypatch.setattr(report.subprocess, "Popen", FakeViewer(None))
    r = run("view", results_dir, "--spawn")
    assert r.exit_code == 0, r.output
    assert FakeViewer.started[0][-1] == str(results_dir / "cell.rrd")


def _broken_loader(path):
    raise RuntimeError("a bug")


def test_internal_error_is_one_line_and_metro_debug_reraises(tmp_path, monkeypatch):
    import metro.io.model_json

    monkeypatch.setattr(metro.io.model_json, "load_model", _broken_loader)
    (tmp_path / "cam.yml").write_text("x")
    args = ("convert", tmp_path / "cam.yml", "-o", tmp_path / "out.json")
    monkeypatch.delenv("METRO_DEBUG", raising=False)
    r = run(*args)
    assert r.exit_code == 1 and "internal error, please report it" in r.stderr
    assert "METRO_DEBUG=1" in r.stderr and "Traceback" not in r.output
    monkeypatch.setenv("METRO_DEBUG", "0")
    assert run(*args).exit_code == 1
    monkeypatch.setenv("METRO_DEBUG", "1")
    r = run(*args)
    assert isinstance(r.exception, RuntimeError) and str(r.exception) == "a bug"
