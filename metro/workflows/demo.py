"""``metro demo``: ``metro certify`` on the simulated cell that ships with metro.

It writes the cell's files exactly as a user would bring them — image points, the CMM reference
with control/check roles, and a cell file — then certifies that cell with the same code
``metro certify`` runs.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from metro.io.output import write_points_csv, write_text_atomic
from metro.sim.plane_cell import PlaneCell, PlaneCellSpec, simulate_plane_cell

DEMO_SEED = 2019  # the dissertation's year; any fixed seed makes the demo reproducible
DEMO_TOLERANCE_MM = 0.1
DEMO_MODELS = (
    "linear",
    "affine",
    "homography",
    "quadratic",
    "poly:3",
    "poly:4",
    "poly:5",
    "camera",
    "tsai",
    "auto",
)
DEMO_BOARD = "chessboard:11x8:20"
# Board poses for the camera calibration: (tilt about x, tilt about y, yaw) rad and the board
# centre's offset from the plate centre (mm, z up). Chosen so the whole board stays in view.
DEMO_BOARD_POSES = (
    (0.0, 0.0, 0.0, 0, 0, 0),
    (0.4, 0.0, 0.2, -60, 0, 60),
    (-0.4, 0.0, -0.2, 60, 0, 60),
    (0.0, -0.4, -0.3, 0, 30, 80),
)


def write_camera_views(
    cell: PlaneCell,
    folder: Path,
    rng: np.random.Generator,
    board_spec: str = DEMO_BOARD,
    poses: tuple[tuple[float, ...], ...] = DEMO_BOARD_POSES,
    **render: Any,
) -> list[Path]:
    """Render the calibration board at a few poses as the cell's camera sees it (PNG files).

    ``poses`` are (tilt about x, tilt about y, yaw) rad and the board centre's offset from the
    plate centre (mm), as :data:`DEMO_BOARD_POSES`. ``render`` goes to
    :func:`metro.sim.render.render_board` (e.g. ``lighting="back"``); the lens' rays are cast
    once for all the views.
    """
    import cv2
    from scipy.spatial.transform import RigidTransform, Rotation

    from metro.boards.geometry import parse_board
    from metro.io.output import write_bytes_atomic
    from metro.sim.render import pixel_rays, render_board_seen_by

    board = parse_board(board_spec)
    half = board.points_mm.max(axis=0) / 2
    face_up = Rotation.from_euler("x", np.pi)  # the board's z points into it (metro.boards)
    centre = np.array([cell.spec.plane_size_mm[0] / 2, cell.spec.plane_size_mm[1] / 2, 0.0])
    camera = cell.camera
    rays = pixel_rays(camera.camera_matrix, camera.distortion, camera.image_size)
    paths = []
    for k, (ax, ay, az, dx, dy, dz) in enumerate(poses, start=1):
        R = Rotation.from_euler("z", az) * Rotation.from_euler("xy", [ax, ay]) * face_up
        T_world_board = RigidTransform.from_components(centre + [dx, dy, dz] - R.apply(half), R)
        view = render_board_seen_by(
            board, camera, T_world_board, rng, **{"supersample": 2, "rays": rays, **render}
        )
        ok, png = cv2.imencode(".png", view.image)
        paths.append(write_bytes_atomic(folder / f"view{k}.png", png.tobytes()))
    return paths


def write_cell_files(cell: PlaneCell, folder: Path) -> dict[str, Path]:
    """Write what a QA engineer would bring: image points and the CMM reference with roles."""
    folder.mkdir(parents=True, exist_ok=True)
    ids = cell.control.ids + cell.check.ids
    image = np.vstack([cell.control.image_px, cell.check.image_px])
    world = np.vstack([cell.control.world_cmm_mm, cell.check.world_cmm_mm])
    truth = np.vstack([cell.control.world_true_mm, cell.check.world_true_mm])
    roles = ["control"] * len(cell.control.ids) + ["check"] * len(cell.check.ids)
    paths = {
        "image_points": folder / "image_points.csv",
        "reference": folder / "reference.csv",
        "truth": folder / "truth.csv",
    }
    write_points_csv(
        paths["image_points"],
        ids,
        image,
        ["u", "v"],
        comments=[
            "simulated camera image points, px",
            f"pixel_noise_px: {cell.spec.pixel_noise_px}",
        ],
    )
    sigma = np.full_like(world, cell.spec.cmm_noise_mm)
    lines = [
        "# simulated CMM measurement of the calibration plate",
        "# units: mm",
        "# frame: world (CMM)",
        "# artefact: SIM-PLATE-350x225",
        "# temperature_C: 20.0",
        "id,x,y,z,u_x,u_y,u_z,role",
    ]
    for pid, p, s, role in zip(ids, world, sigma, roles, strict=True):
        lines.append(",".join([pid, *(repr(float(v)) for v in (*p, *s)), role]))
    write_text_atomic(paths["reference"], "\n".join(lines) + "\n")
    write_points_csv(
        paths["truth"],
        ids,
        truth,
        ["x", "y", "z"],
        comments=["noise-free truth of the simulation, mm (not an input)"],
    )
    return paths


STEREO_TOLERANCE_MM = 0.25
STEREO_MPE = (0.2, 1000.0)  # length MPE 0.2 mm + L/1000, above the noise of short pairs


def write_demo_cell(folder: Path, seed: int = DEMO_SEED, stereo: bool = True) -> Path:
    """Simulate the demo cell and write its files and cell file into ``folder``.

    Returns the cell file's path.

    The 2-D part is the dissertation-like plate cell; with ``stereo`` the 3-D part is the
    simulated stereo cell (stepped part, two cameras), its files in ``folder/stereo``.
    """
    cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(seed))
    write_cell_files(cell, folder)
    views = write_camera_views(cell, folder / "camera", np.random.default_rng(seed + 2))
    view_list = ", ".join(f'"camera/{p.name}"' for p in views)
    stereo_text, stereo_floor = "", None
    if stereo:
        from metro.sim.stereo_cell import stereo_cell
        from metro.workflows.demo3d import noise_floor_rms_mm, write_stereo_cell_files

        scell = stereo_cell()
        write_stereo_cell_files(scell, folder / "stereo", np.random.default_rng(seed + 1))
        stereo_floor = noise_floor_rms_mm(scell)
        cams = "".join(
            f'\n[[stereo.cameras]]\nname = "{c.name}"\nimage_points = "stereo/{c.name}.csv"\n'
            f'image = "stereo/{c.name}.png"\nimage_size = [{c.image_size[0]}, {c.image_size[1]}]\n'
            f'serial = "SIM-CAM-{c.name}"\n'
            for c in scell.cameras
        )
        stereo_text = f"""
[stereo]
# two cameras over a stepped part (targets on 4 heights) measured on a CMM
reference = "stereo/reference.csv"
refine = "distortion"
method = "linear"
tolerance_mm = {STEREO_TOLERANCE_MM}
mpe = {{ A_mm = {STEREO_MPE[0]}, K = {STEREO_MPE[1]:g} }}
# the stepped part is its own artefact: its material and temperature while imaged
artefact = {{ serial = "SC-1 (simulated)", material = "steel", alpha_per_K = 11.5e-6, \
temperature_C = 20.0 }}
{cams}"""
    spec = cell.spec
    models = ", ".join(f'"{m}"' for m in DEMO_MODELS)
    description = (
        f"Simulated cell: 2-D like the dissertation's, {spec.image_size[0]}x{spec.image_size[1]} "
        f"camera {spec.height_mm:g} mm above a {spec.plane_size_mm[0]:g} x "
        f"{spec.plane_size_mm[1]:g} mm plate, k1 = {spec.distortion[0]}"
    )
    text = f'''# metro cell file for the simulated demo cell (written by `metro demo`)
[cell]
id = "SIM-CELL"
description = "{description}"
operator = "metro demo"
robot = "simulated 6-axis arm"
robot_serial = "SIM-ARM-0001"

[laboratory]
name = "metro demo laboratory (simulated)"
address = "none: the cell is simulated"

[customer]
name = "metro user (demo)"

[certificate]
calibration_date = {datetime.now(UTC).date().isoformat()}
revision = 0
approver = "metro demo"
approver_role = "simulated approver"
procedure = "metro certify on the simulated cell"
recalibration_interval_months = 12

[environment]
ambient_temperature_C = 20.0
relative_humidity_percent = 45

[artefact]
serial = "SIM-PLATE-350x225"
certificate = "simulated (no certificate)"
material = "aluminium"
alpha_per_K = 23.1e-6
temperature_C = 20.0

[cmm]
model = "simulated CMM"
mpe = "{spec.cmm_noise_mm * 1000:g} um per axis (standard deviation)"
temperature_C = 20.0

[metadata]
simulation_seed = {seed}
simulated_pixel_noise_px = {spec.pixel_noise_px}
simulated_noise_floor_rms_mm = {cell.noise_floor_rms_mm()!r}
{"" if stereo_floor is None else f"simulated_stereo_noise_floor_rms_mm = {stereo_floor!r}"}

[reference]
file = "reference.csv"

[plane]
image_points = "image_points.csv"
camera_serial = "SIM-CAM-2D"
lens_serial = "SIM-LENS-2D"
compare = [{models}]
certify = "auto"
# the camera, calibrated (Zhang) from rendered views of a board: the `camera` model competes
camera = {{ board = "{DEMO_BOARD}", images = [{view_list}], lens = "opencv5" }}
{stereo_text}
[verification]
tolerance_mm = {DEMO_TOLERANCE_MM}
decision_rule = "simple"

[uncertainty]
trials = 2000
seed = 0
'''
    path = folder / "cell.toml"
    write_text_atomic(path, text)
    return path


#: Parts on the plate in the demo's closed loop (``metro simulate``): a short run.
DEMO_SIMULATE_PARTS = 4


def demo_simulate(
    output: Path, seed: int = DEMO_SEED, progress: Callable[[str], None] | None = None
) -> tuple[dict | None, str | None]:
    """The demo's short closed loop: ``metro simulate -o OUTPUT --seed SEED --parts 4``
    (:func:`metro.workflows.simulate.run_simulate`; with the demo's seed its plate cell is the
    demo's). Needs MuJoCo (the ``sim`` extra): without it nothing is written and the reason
    comes back instead. Returns (the run's ``run.json`` document or None, the reason or None).
    """
    from metro.errors import MetroError
    from metro.sim.cell.physics import import_mujoco
    from metro.workflows.simulate import run_simulate

    try:
        import_mujoco()
    except MetroError as exc:
        return None, str(exc)
    return run_simulate(output, seed=seed, n_parts=DEMO_SIMULATE_PARTS, progress=progress), None


def run_demo(
    output: Path,
    seed: int = DEMO_SEED,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """``metro demo -o OUTPUT``: the demo cell's files in ``OUTPUT/cell``, certified into
    ``OUTPUT/results`` (:func:`metro.workflows.certify.run_certify`); returns the results.

    The whole folder is written atomically; an existing one is replaced only with ``force``.
    """
    from metro.io.output import OutputDir
    from metro.workflows.certify import run_certify

    with OutputDir(output, force) as tmp:
        cell_file = write_demo_cell(tmp / "cell", seed)
        return run_certify(
            cell_file,
            tmp / "results",
            force=False,
            progress=progress,
            cell_folder_label=str(output / "cell"),
        )
