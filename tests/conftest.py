"""Shared fixtures: the simulated cell, file writers, and the real data folder."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("METRO_SHARED_DATA", REPO.parent / "shared" / "data"))


def shared_data(name: str) -> Path:
    """A folder of ../shared/data, or skip the test saying why."""
    path = SHARED_DATA / name
    if not path.is_dir():
        pytest.skip(f"real data set {name!r} not found at {path} (set METRO_SHARED_DATA)")
    return path


@pytest.fixture(scope="session")
def plane_cell():
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell

    return simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(7))


@pytest.fixture
def write(tmp_path):
    """write(name, text) -> path of a new file in tmp_path."""

    def _write(name: str, text: str | bytes) -> Path:
        path = tmp_path / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, encoding="utf-8")
        return path

    return _write


# Results folders for the report, recording and export tests (built in tests/results_fixtures.py).
from results_fixtures import (  # noqa: E402, F401
    build_results_in,
    results_2d,
    results_2d_dir,
    results_3d,
    results_3d_dir,
)
