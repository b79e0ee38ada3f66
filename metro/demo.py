"""``metro demo``: the whole 2-D job on the simulated cell that ships with metro.

It writes the cell's files exactly as a user would bring them (image points, CMM reference with
control/check roles), then runs the same code the commands run on them: read, fit every plane
model, verify each at the check points, and compare.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from metro.calibration import calibrate_plane, verify_plane
from metro.io.model_json import save_model
from metro.io.output import provenance, to_json_text, write_points_csv, write_text_atomic
from metro.io.points_csv import read_image_points, read_reference
from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell

DEMO_SEED = 2019  # the dissertation's year; any fixed seed makes the demo reproducible
DEMO_TOLERANCE_MM = 0.1
DEMO_MODELS = ("linear", "affine", "homography", "quadratic", "poly:3", "poly:4", "poly:5", "auto")


@dataclass(frozen=True)
class DemoRow:
    model: str
    chosen_spec: str
    n_params: int
    check_rms_mm: float
    max_pos_mm: tuple[float, float]
    max_neg_mm: tuple[float, float]
    max_radial_mm: float
    verdict: str


def write_cell_files(cell, folder: Path) -> dict[str, Path]:
    """Write what a QA engineer would bring: image points and the CMM reference with roles."""
    folder.mkdir(parents=True, exist_ok=True)
    ids = cell.control.ids + cell.check.ids
    image = np.vstack([cell.control.image_px, cell.check.image_px])
    world = np.vstack([cell.control.world_cmm_mm, cell.check.world_cmm_mm])
    truth = np.vstack([cell.control.world_true_mm, cell.check.world_true_mm])
    roles = ["control"] * len(cell.control.ids) + ["check"] * len(cell.check.ids)
    paths = {"image_points": folder / "image_points.csv", "reference": folder / "reference.csv",
             "truth": folder / "truth.csv"}
    write_points_csv(paths["image_points"], ids, image, ["u", "v"],
                     comments=["simulated camera image points, px",
                               f"pixel_noise_px: {cell.spec.pixel_noise_px}"])
    sigma = np.full_like(world, cell.spec.cmm_noise_mm)
    lines = ["# simulated CMM measurement of the calibration plate", "# units: mm",
             "# frame: world (CMM)", "# artefact: SIM-PLATE-350x225", "# temperature_C: 20.0",
             "id,x,y,z,u_x,u_y,u_z,role"]
    for pid, p, s, role in zip(ids, world, sigma, roles, strict=True):
        lines.append(",".join([pid, *(repr(float(v)) for v in (*p, *s)), role]))
    write_text_atomic(paths["reference"], "\n".join(lines) + "\n")
    write_points_csv(paths["truth"], ids, truth, ["x", "y", "z"],
                     comments=["noise-free truth of the simulation, mm (not an input)"])
    return paths


def run_plane_demo(folder: Path, seed: int = DEMO_SEED, tolerance_mm: float = DEMO_TOLERANCE_MM,
                   spec: PlaneCellSpec | None = None) -> dict:
    """Simulate the cell, write its files into ``folder``, fit and verify every plane model.

    Returns the summary (also written to ``folder/summary.json``).
    """
    cell = simulate_plane_cell(spec or PlaneCellSpec(), np.random.default_rng(seed))
    paths = write_cell_files(cell, folder / "cell")
    image = read_image_points(paths["image_points"])
    reference = read_reference(paths["reference"])
    rows, selection = [], None
    for model_name in DEMO_MODELS:
        cal = calibrate_plane(image, reference, model=model_name)
        if cal.selection is not None:
            selection = cal.selection
        verification, _ = verify_plane(cal.model, image, reference, tolerance_mm,
                                       context={"model_requested": model_name})
        stem = model_name.replace(":", "")
        prov = provenance([paths["image_points"], paths["reference"]])
        prov["calibration"] = cal.summary()
        save_model(folder / "models" / f"{stem}.json", cal.model, prov)
        write_text_atomic(folder / "verification" / f"{stem}.json", to_json_text(verification.to_dict()))
        axes = verification.statistics["axes"]
        rows.append(DemoRow(
            model=model_name, chosen_spec=cal.model.spec, n_params=cal.model.n_params,
            check_rms_mm=verification.statistics["radial"]["rms"],
            max_pos_mm=(axes["x"]["max_pos"], axes["y"]["max_pos"]),
            max_neg_mm=(axes["x"]["max_neg"], axes["y"]["max_neg"]),
            max_radial_mm=verification.statistics["radial"]["max"],
            verdict=verification.verdict,
        ))
    summary = {
        "seed": seed,
        "cell": asdict(cell.spec),
        "tolerance_mm": tolerance_mm,
        "noise_floor_rms_mm": cell.noise_floor_rms_mm(),
        "control_points": len(cell.control.ids),
        "check_points": len(cell.check.ids),
        "rows": [asdict(r) for r in rows],
        "selection": selection.to_dict(),
    }
    write_text_atomic(folder / "summary.json", to_json_text(summary))
    return summary
