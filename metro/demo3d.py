"""The 3-D part of ``metro demo``: the simulated stereo cell, calibrated and verified end to end.

It writes the cell's files as a user would bring them (an image-points CSV per camera, the CMM
file of the stepped part with control/check roles), then runs what the commands run: calibrate
each camera by the linear DLT and by the DLT refined with distortion, triangulate the check
points, and judge them per axis and by length error against the CMM.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from metro.calibration3d import calibrate_dlt, image_size_of, verify_cameras
from metro.io.model_json import save_model
from metro.io.output import provenance, to_json_text, write_bytes_atomic, write_text_atomic
from metro.io.points_csv import read_image_points, read_reference
from metro.points import PointSet
from metro.sim.stereo_cell import (
    cmm_csv_text,
    image_points_csv_text,
    observe,
    stereo_cell,
    true_dlt_camera,
)
from metro.sim.targets import render_targets
from metro.stereo.triangulate import triangulate

STEREO_DEMO_TOLERANCE_MM = 0.25
TARGET_RADIUS_MM = 3.0
#: Length-error MPE of the demo: 0.2 mm + L / 1000 (above the noise floor of short pairs).
STEREO_DEMO_MPE = (0.2, 1000.0)
REFINES = ("none", "distortion")


def write_stereo_cell_files(cell, folder: Path, rng: np.random.Generator) -> dict[str, Path]:
    """Write the image points of each camera (with noise) and the part's CMM file."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"reference": folder / "reference.csv"}
    write_text_atomic(paths["reference"], cmm_csv_text(cell))
    for cam, px in zip(cell.cameras, observe(cell, rng), strict=True):
        paths[cam.name] = folder / f"{cam.name}.csv"
        write_text_atomic(paths[cam.name], image_points_csv_text(cell.ids, px, cam))
    # What the cameras see: the part's targets rendered from the same truth (3 mm discs).
    for cam in cell.cameras:
        _, png = cv2.imencode(".png", render_targets(cam, cell.xyz_mm, TARGET_RADIUS_MM, rng))
        paths[f"{cam.name}_image"] = write_bytes_atomic(folder / f"{cam.name}.png", png.tobytes())
    return paths


def noise_floor_rms_mm(cell) -> float:
    """RMS 3-D error the pixel noise alone causes at the check points (true cameras)."""
    check = cell.role_mask("check")
    world = cell.xyz_mm[check]
    ids = tuple(f"p{k}" for k in range(len(world)))
    cams = [true_dlt_camera(c) for c in cell.cameras]
    sets = [PointSet(ids, c.project(world)) for c in cell.cameras]
    tri = triangulate(cams, sets, method="optimal", sigma_px=cell.sigma_px)
    return float(np.sqrt(np.mean(np.trace(tri.covariance_mm2, axis1=1, axis2=2))))


def run_stereo_demo(folder: Path, seed: int = 2019) -> dict:
    """Simulate the stereo cell, write its files into ``folder``, calibrate and verify.

    Returns the summary (also written to ``folder/summary.json``).
    """
    cell = stereo_cell()
    paths = write_stereo_cell_files(cell, folder / "cell", np.random.default_rng(seed))
    reference = read_reference(paths["reference"])
    images = {cam.name: read_image_points(paths[cam.name]) for cam in cell.cameras}
    rows = []
    for refine in REFINES:
        models, check_px = [], []
        for cam in cell.cameras:
            image = images[cam.name]
            cal = calibrate_dlt(image, reference, image_size_of(image), refine=refine)
            prov = provenance([paths[cam.name], paths["reference"]])
            prov["calibration"] = cal.summary()
            save_model(folder / "models" / f"{cam.name}_{refine}.json", cal.model, prov)
            models.append(cal.model)
            check_px.append(cal.check_rms_px)
        result = verify_cameras(
            models,
            [images[c.name] for c in cell.cameras],
            reference,
            STEREO_DEMO_TOLERANCE_MM,
            STEREO_DEMO_MPE,
            camera_names=[c.name for c in cell.cameras],
        )
        write_text_atomic(
            folder / "verification" / f"{refine}.json", to_json_text(result.to_dict())
        )
        stats = result.verification.statistics
        lengths = result.lengths.summary()
        rows.append(
            {
                "refine": refine,
                "check_rms_px": dict(zip([c.name for c in cell.cameras], check_px, strict=True)),
                "check_rms_mm": stats["radial"]["rms"],
                "axis_rms_mm": {a: s["rms"] for a, s in stats["axes"].items()},
                "max_radial_mm": stats["radial"]["max"],
                "length_max_abs_mm": lengths["max_abs_mm"],
                "verdict": result.verification.verdict,
                "length_verdict": result.lengths.verdict,
            }
        )
    summary = {
        "seed": seed,
        "cameras": [
            {"name": c.name, "image_size": list(c.image_size), "distortion": c.distortion.tolist()}
            for c in cell.cameras
        ],
        "pixel_noise_px": cell.sigma_px,
        "control_points": int(cell.role_mask("control").sum()),
        "check_points": int(cell.role_mask("check").sum()),
        "tolerance_mm": STEREO_DEMO_TOLERANCE_MM,
        "mpe": {"A_mm": STEREO_DEMO_MPE[0], "K": STEREO_DEMO_MPE[1]},
        "noise_floor_rms_mm": noise_floor_rms_mm(cell),
        "rows": rows,
    }
    write_text_atomic(folder / "summary.json", to_json_text(summary))
    return summary
