"""Shared fixtures: the simulated cell, file writers, and the real data folder."""

from __future__ import annotations

import copy
import functools
import json
import os
from pathlib import Path

import numpy as np
import pytest
import typer.main
import typer.testing

# One test renders through the cell's MuJoCo camera (tests/sim/cell/test_scene.py): headless
# OpenGL through EGL (Mesa on the CPU), chosen before anything imports mujoco; metro itself
# imports it with OpenGL off (metro.sim.cell.physics).
os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("METRO_SHARED_DATA", REPO.parent / "shared" / "data"))

# Typer's CliRunner.invoke rebuilds the click command tree from the app on every call (0.1 to
# 0.2 s: it evaluates every annotation of every command), which was most of the time of a
# hostile-catalogue row. The tree is a function of the app alone and invoking it changes
# nothing in it (each invocation makes its own click Context), so it is built once per app.
if getattr(typer.testing, "_get_command", None) is typer.main.get_command:
    typer.testing._get_command = functools.cache(typer.main.get_command)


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


# --- results folders for the report, recording and export tests --------------------------
# The 2-D part is real: the simulated plate is fitted and verified by metro's own calibration
# code. The uncertainty grid, the stereo section and the drift grid are synthetic stand-ins with
# the shapes docs/results-format.md gives; the report and the recording only draw them, so their
# values need to be plausible, not computed.

TOLERANCE_MM = 0.1


def _plane_section(folder: Path, seed: int) -> tuple[dict, dict, list]:
    from metro.io.model_json import save_model
    from metro.io.output import provenance, sha256_file
    from metro.io.points_csv import read_image_points, read_reference
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from metro.workflows.calibration import calibrate_plane, verify_plane
    from metro.workflows.demo import write_cell_files

    cell = simulate_plane_cell(PlaneCellSpec(n_check=60), np.random.default_rng(seed))
    paths = write_cell_files(cell, folder / "cell")
    image = read_image_points(paths["image_points"])
    reference = read_reference(paths["reference"])
    comparison, chosen = [], None
    for spec in ("linear", "quadratic", "poly:3"):
        cal = calibrate_plane(image, reference, model=spec)
        ver, _ = verify_plane(cal.model, image, reference, TOLERANCE_MM)
        axes = ver.statistics["axes"]
        comparison.append(
            {
                "model": spec,
                "n_params": cal.model.n_params,
                "check_rms_mm": ver.statistics["radial"]["rms"],
                "max_pos_mm": [axes["x"]["max_pos"], axes["y"]["max_pos"]],
                "max_neg_mm": [axes["x"]["max_neg"], axes["y"]["max_neg"]],
                "max_radial_mm": ver.statistics["radial"]["max"],
                "verdict": ver.verdict,
            }
        )
        chosen = (cal, ver)
    cal, ver = chosen
    save_model(
        folder / "models" / "plane.json",
        cal.model,
        provenance([paths["image_points"], paths["reference"]]),
    )
    vdict = ver.to_dict()
    rng = np.random.default_rng(seed + 1)
    u_points = []
    for p in vdict["points"]:
        p["U_mm"] = float(0.01 + 0.004 * rng.random())
        p["decision"] = "pass" if p["radial_mm"] <= TOLERANCE_MM else "fail"
        u_points.append({"id": p["id"], "U_mm": p["U_mm"]})
    xs, ys = np.linspace(0, 350, 15), np.linspace(0, 225, 10)
    gx, gy = np.meshgrid(xs, ys)
    grid_u = 0.008 + 0.01 * (((gx - 175) / 175) ** 2 + ((gy - 112.5) / 112.5) ** 2)
    ctrl = cell.control
    plane = {
        "chosen": cal.model.spec,
        "reason": f"{cal.model.spec} as the cell file asks",
        "scored_on": None,
        "comparison": comparison,
        "model_file": "models/plane.json",
        "model": cal.model.to_dict(),
        "verification": vdict,
        "control_points": [
            {"id": i, "u": float(uv[0]), "v": float(uv[1]), "x": float(xyz[0]), "y": float(xyz[1])}
            for i, uv, xyz in zip(ctrl.ids, ctrl.image_px, ctrl.world_cmm_mm, strict=True)
        ],
        "residuals_per_view": [
            {"view": "img1", "rms_px": 0.051},
            {"view": "img2", "rms_px": 0.047},
        ],
        "uncertainty": {
            "method": "Monte Carlo (JCGM 101)",
            "trials": 2000,
            "k": 2,
            "pixel_sigma_px": 0.05,
            "seed": 0,
            "points": u_points,
            "grid": {"x_mm": xs.tolist(), "y_mm": ys.tolist(), "U_mm": grid_u.tolist()},
        },
        "work_area": {"x_mm": [0.0, 350.0], "y_mm": [0.0, 225.0]},
    }
    inputs = [
        {"path": str(p.relative_to(folder)), "sha256": sha256_file(p), "what": what}
        for what, p in (("image points", paths["image_points"]), ("reference", paths["reference"]))
    ]
    return plane, vdict, inputs


def _stereo_section(folder: Path, seed: int) -> dict:
    """Two cameras looking at a 3-D artefact; triangulation simulated as truth + noise."""
    import cv2

    from metro.frames import transform_to_dict
    from metro.metrology.deviation import verify_points
    from metro.sim.camera import SimCamera, look_at

    rng = np.random.default_rng(seed + 2)
    g = np.arange(3) * 100.0
    ref = np.array([[x, y, z] for x in g for y in g for z in (0.0, 80.0)])
    ids = [f"S{k:02d}" for k in range(len(ref))]
    measured = ref + rng.normal(0, 0.01, ref.shape)
    ver = verify_points(ids, measured, ref, 0.05, context={"model": "stereo"}).to_dict()
    pairs = []
    for a in range(len(ref)):
        for b in range(a + 1, len(ref), 5):
            L = float(np.linalg.norm(ref[a] - ref[b]))
            pairs.append(
                {
                    "a": ids[a],
                    "b": ids[b],
                    "L_mm": L,
                    "dL_mm": float(np.linalg.norm(measured[a] - measured[b]) - L),
                }
            )
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    cameras = []
    for name, eye in (("left", [-150.0, 100.0, 900.0]), ("right", [350.0, 100.0, 900.0])):
        cam = SimCamera(K, np.zeros(5), look_at(eye, [100.0, 100.0, 40.0]), (640, 480), name)
        uv = cam.project(ref)
        img = np.full((480, 640), 40, np.uint8)
        for u, v in uv:
            cv2.circle(img, (int(round(u)), int(round(v))), 6, 230, -1)
        rel = f"cell/{name}.png"
        cv2.imwrite(str(folder / rel), img)
        cameras.append(
            {
                "name": name,
                "model_file": f"models/{name}.json",
                "rms_reprojection_px": 0.1,
                "camera_matrix": K.tolist(),
                "image_size": [640, 480],
                "T_world_camera": transform_to_dict(cam.T_world_camera, "world", f"camera_{name}"),
                "image": rel,
                "points": [
                    {"id": i, "u": float(p[0]), "v": float(p[1])}
                    for i, p in zip(ids, uv, strict=True)
                ],
            }
        )
    return {
        "cameras": cameras,
        "alignment": "rigid",
        "verification": ver,
        "lengths": {
            "mpe": {"A_mm": 0.05, "K": 1000},
            "pairs": pairs,
            "max_abs_dL_mm": max(abs(p["dL_mm"]) for p in pairs),
            "verdict": "pass",
        },
    }


def build_results(
    folder: Path,
    *,
    stereo: bool = False,
    seed: int = 12,
    cell_id: str = "CELL-7",
    metadata: dict | None = None,
    report_id: str = "MC-20261213-3f9a1c2e",
) -> dict:
    """Write a results folder (inputs, model file, results.json) and return the results dict."""
    folder.mkdir(parents=True, exist_ok=True)
    plane, vdict, inputs = _plane_section(folder, seed)
    results = {
        "schema": "metro.certification",
        "version": 1,
        "report_id": report_id,
        "created_utc": "2026-12-13T12:00:00+00:00",
        "metro_version": "0.1.0",
        "command_line": ["metro", "certify", "cell.toml"],
        "cell": {
            "id": cell_id,
            "description": "simulated plate cell",
            "metadata": metadata
            if metadata is not None
            else {
                "operator": "A. Engineer",
                "artefact_serial": "SIM-PLATE-350x225",
                "artefact_certificate": "CERT-0001",
                "cmm_model": "sim CMM",
                "cmm_mpe": "1.5 + L/333 um",
                "temperature_C": 20.4,
            },
        },
        "inputs": inputs,
        "decision": {
            "rule": "simple",
            "tolerance_mm": TOLERANCE_MM,
            "statement": "simple acceptance: pass when every check point's "
            "|deviation| <= tolerance",
        },
        "verdict": vdict["verdict"],
        "temperature": {"artefact_C": 20.4, "alpha_per_K": 1.17e-05, "corrected": False},
        "plane": plane,
        "stereo": _stereo_section(folder, seed) if stereo else None,
        "drift": None,
        "export": None,
    }
    (folder / "results.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
    return results


@pytest.fixture(scope="session")
def results_2d_dir(tmp_path_factory) -> Path:
    """A 2-D-only results folder (``stereo``, ``drift``, ``export`` null)."""
    folder = tmp_path_factory.mktemp("results2d")
    build_results(folder)
    return folder


@pytest.fixture(scope="session")
def results_3d_dir(tmp_path_factory) -> Path:
    """A results folder with plane and stereo (cameras, images, lengths) sections."""
    folder = tmp_path_factory.mktemp("results3d")
    build_results(folder, stereo=True)
    return folder


@pytest.fixture
def results_2d(results_2d_dir) -> dict:
    """A fresh copy of the 2-D results dict (tests may change it)."""
    return copy.deepcopy(json.loads((results_2d_dir / "results.json").read_text()))


@pytest.fixture
def results_3d(results_3d_dir) -> dict:
    return copy.deepcopy(json.loads((results_3d_dir / "results.json").read_text()))


@pytest.fixture
def build_results_in():
    """The builder itself, for tests that need odd ids or metadata."""
    return build_results


@pytest.fixture(scope="session")
def mujoco():
    """MuJoCo (the ``sim`` extra), or skip saying why; CI (``.ci/run``) sets
    ``METRO_REQUIRE_MUJOCO``, and there a missing MuJoCo fails instead."""
    from metro.errors import MetroError
    from metro.sim.cell.physics import import_mujoco

    try:
        return import_mujoco()
    except MetroError as exc:
        if os.environ.get("METRO_REQUIRE_MUJOCO"):
            pytest.fail(f"METRO_REQUIRE_MUJOCO is set but {exc}")  # CI must not skip these
        pytest.skip(str(exc))
