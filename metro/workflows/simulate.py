"""``metro simulate``: the whole chain, closed, in the simulated cell (issue 12, section 4).

1. The camera: the demo's plane cell (``metro.sim.plane_cell``: the demo camera's detections of
   the plate's CMM-measured points, with pixel noise) fitted with the ``camera`` plane model of
   the camera calibrated from board views (Zhang), verified on the held-out check points and
   exported as ``metro export`` does; the camera model corrects the parts' heights exactly.
2. The robot's base: the physics arm's own controller positions at touches of the demo
   artefact with a 150 mm probe (the touch joints from ``metro.sim.robot_touch``; the TCP the
   controller reports from the joints the servos settled at, with repeatability noise), fitted
   and verified as ``metro calibrate robot`` does (``robot_base.json``).
3. The parts: ``N`` random catalogue parts on the back-lit plate, rendered through the demo
   camera by metro's ray-traced renderer (``metro.sim.parts_scene``: the real camera's
   distortion; MuJoCo's cameras are pinholes) twice, unmoved: back-lit (``scene.png``, the
   geometry) and under the dome (``colour.png``, the solids' colours), and picked by
   ``metro pick --colour --robot`` with the exported transform and the calibrated base
   (``picks.json``), for a UR5e with a 150 mm suction gripper.
4. The physics: the MuJoCo cell (``metro.sim.cell``) with the parts at their true poses and the
   arm at its *true* base executes the plans; per part the grasp error and where it ended.

The grasp error (the TCP in physics minus the true grip point, world mm) is split exactly into
three shares: ``camera`` (where the plan grasps minus the true grip point: the vision and the
camera transform), ``robot`` (where the arm's joints put the TCP through the *true* base minus
where the plan grasps: the robot-to-world fit, and the inverse kinematics' tolerance) and
``control`` (the TCP in physics minus that: the servos and the contact).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

__all__ = ["GRIPPER_MM", "UR_HOME_DEG", "run_simulate"]

#: The suction gripper's TCP along the flange's z, mm.
GRIPPER_MM = 150.0
#: The joints the arm starts from (UR's usual home), deg.
UR_HOME_DEG = (0.0, -90.0, 90.0, -90.0, -90.0, 0.0)
#: A pick and a true part are the same part when their centres are this close (mm).
MATCH_MM = 5.0
#: Every third artefact point touched (48 of 144, both roles): the fit as with all of them.
TOUCH_EVERY = 3
SEED_TOUCH, SEED_SCENE = 101, 202
#: The scene's two exposures: back light for the geometry, the dome for the solids' colours.
SCENE_LIGHTINGS = ("back", "diffuse")
#: The recording keeps the cell every so often (simulated s): 25 frames a second.
RECORD_EVERY_S = 0.04
#: The controller's repeatability at the touches: standard, per coordinate, mm.
TOUCH_NOISE_MM = 0.01
#: The camera's and the robot base's tolerance (mm), as the demo's cell.
TOLERANCE_MM = 0.1


def _gripper_arm_text() -> str:
    from metro.robot.kinematics import ARMS_DIR

    text = (ARMS_DIR / "ur5e.toml").read_text()
    tool = "[tool]      # the bare flange; a pointed tool or gripper adds its TCP here\nxyz = "
    out = text.replace(
        f"{tool}[0.0, 0.0, 0.0]",
        f"[tool]      # metro simulate's suction gripper: its TCP {GRIPPER_MM:g} mm along the "
        f"flange's z\nxyz = [0.0, 0.0, {GRIPPER_MM!r}]",
    )
    if out == text:
        raise RuntimeError("the shipped ur5e.toml's [tool] is not the bare flange any more")
    return out


#: The board the camera is calibrated from, the views' tilts (deg, about the board's x and y)
#: and the detector's corner noise (px, standard, per coordinate; chessboard corners).
CALIBRATION_BOARD = "chessboard:13x9:20"
CALIBRATION_TILTS_DEG = tuple((a, b) for a in (-30, -15, 0, 15, 30) for b in (-30, -15, 0, 15, 30))
CORNER_NOISE_PX = 0.05


def _calibrated_camera(true_camera, centre_mm, rng: np.random.Generator):
    """Zhang's calibration of the cell's camera from board views: the board's corners at
    several tilts on the plate, projected through the true camera with the detector's noise
    (the corners a detector finds in rendered views; rendering them costs seconds a view)."""
    from scipy.spatial.transform import RigidTransform, Rotation

    from metro.boards.geometry import parse_board
    from metro.solvers.camera import CameraModel

    board = parse_board(CALIBRATION_BOARD)
    board_mm = np.asarray(board.points_mm, dtype=float)
    middle = board_mm.mean(axis=0)
    views = []
    for tx, ty in CALIBRATION_TILTS_DEG:
        R = Rotation.from_euler("xy", (tx, ty), degrees=True)
        T_world_board = RigidTransform.from_components(
            np.asarray(centre_mm, dtype=float) - R.apply(middle), R
        )
        px = true_camera.project(T_world_board.apply(board_mm))
        views.append(px + rng.normal(0.0, CORNER_NOISE_PX, px.shape))
    return CameraModel.fit(views, [board_mm] * len(views), true_camera.image_size)


def _camera_transform(folder: Path, plane, rng: np.random.Generator) -> tuple[Path | None, dict]:
    """Calibrate the camera from board views, fit its ``camera`` plane model on the plane
    cell's control points (the model that knows the camera centre, so the parts' heights are
    corrected exactly), verify it at the check points and export it; (the transform file or
    None when the verification failed, the verification's figures)."""
    from metro.io.output import write_json_atomic
    from metro.points import PointSet
    from metro.robot.transform import export_transform
    from metro.solvers.camera_plane import camera_plane_fitter
    from metro.workflows.calibration import verify_plane

    ctl, chk = plane.control, plane.check
    camera = _calibrated_camera(plane.camera, ctl.world_cmm_mm.mean(axis=0), rng)
    fit = camera_plane_fitter(camera.camera_matrix, camera.distortion)
    fitted = fit(ctl.image_px, ctl.world_cmm_mm[:, :2])
    image = PointSet(chk.ids, chk.image_px)
    reference = PointSet(chk.ids, chk.world_cmm_mm, roles=("check",) * len(chk.ids))
    verification, _ = verify_plane(fitted, image, reference, tolerance_mm=TOLERANCE_MM)
    v = verification.to_dict()
    figures = {
        "model": "camera",
        "calibration": {
            "board": CALIBRATION_BOARD,
            "views": len(CALIBRATION_TILTS_DEG),
            "rms_px": camera.fit_info.residual_rms,
            "fx_px": camera.fx,
            "fx_true_px": float(plane.camera.camera_matrix[0, 0]),
        },
        "verdict": v["verdict"],
        "tolerance_mm": TOLERANCE_MM,
        "check_radial_rms_mm": v["statistics"]["radial"]["rms"],
        "check_radial_max_mm": v["statistics"]["radial"]["max"],
        "check_points": v["statistics"]["n"],
    }
    if v["verdict"] != "pass":
        return None, figures
    doc = export_transform(fitted.to_dict(), v)
    return write_json_atomic(folder / "cell.transform.json", doc), {
        "file": "cell.transform.json",
        **figures,
    }


def _robot_base(folder: Path, seed: int):
    """Touch the artefact with the physics arm; fit and verify ``T_base_world``.

    The touch poses and their joints come from :func:`metro.sim.robot_touch.simulate_touches`
    (the probe's tip on each point, the tool tilted and turned at random); the physics arm is
    driven to those joints, and the controller reports the TCP from the joints it *settled at*
    (its forward kinematics of ``qpos``) plus its repeatability (0.01 mm a coordinate). Returns
    (the robot-base file, the calibration run, the largest gap between the reported TCP before
    noise and the commanded one, mm).
    """
    from metro.io.output import write_points_csv
    from metro.io.points_csv import read_reference
    from metro.io.robot_base import write_robot_base
    from metro.sim.cell.execute import PhysicsCell
    from metro.sim.cell.scene import CellSpec
    from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD, probe_arm, simulate_touches
    from metro.sim.stereo_cell import cmm_csv_text
    from metro.workflows.robot_calibration import calibrate_robot_files

    cmm = folder / "artefact.cmm.csv"
    cmm.write_text(cmm_csv_text())
    ref = read_reference(cmm)
    rng = np.random.default_rng(seed + SEED_TOUCH)
    probe = probe_arm()
    touches = simulate_touches(
        probe, ref, rng, T_base_world=DEFAULT_T_BASE_WORLD, ids=ref.ids[::TOUCH_EVERY]
    )
    cell = PhysicsCell(CellSpec(probe, DEFAULT_T_BASE_WORLD.inv()), np.radians(UR_HOME_DEG))
    reported, gap = [], 0.0
    for q in touches.joints_rad:
        cell.move_to(q)
        settled = probe.forward(cell.joints_rad).translation
        gap = max(gap, float(np.linalg.norm(settled - probe.forward(q).translation)))
        reported.append(settled + rng.normal(0.0, TOUCH_NOISE_MM, 3))
    tcp = write_points_csv(
        folder / "touches.tcp.csv",
        touches.robot.ids,
        np.array(reported),
        ["x", "y", "z"],
        comments=["units: mm"],
    )
    run = calibrate_robot_files(
        tcp, cmm, tolerance_mm=TOLERANCE_MM, arm="ur5e", trials=200, seed=seed
    )
    return write_robot_base(folder / "robot_base.json", run.document), run, gap


def _match(rows: list[dict], truth) -> dict[str, int]:
    """Pick id -> index of the true part under it (the nearest within MATCH_MM)."""
    out = {}
    for row in rows:
        d = [math.hypot(row["x_mm"] - t.centre_mm[0], row["y_mm"] - t.centre_mm[1]) for t in truth]
        if d and min(d) <= MATCH_MM:
            out[row["id"]] = int(np.argmin(d))
    return out


def _shares(row, run, arm, T_true, truth_part, catalogue) -> dict | None:
    """The grasp error's camera / robot / control shares (world mm), as the module says."""
    from metro.robot.plans import grip_height_mm

    if run.grasp_error_mm is None:
        return None
    planned = np.asarray(row["grasp"]["world_mm"], dtype=float)
    grasp_q = next(w for w in row["grasp"]["waypoints"] if w["name"] == "grasp")["joints_rad"]
    reached = (T_true.inv() * arm.forward(np.asarray(grasp_q))).translation
    true_point = truth_part.pose.apply(
        [0.0, 0.0, grip_height_mm(catalogue.by_name[truth_part.name])]
    )
    total = np.asarray(run.grasp_error_mm)
    # the physics part may have settled by micrometres since the scene: that is in "control"
    camera = planned - true_point
    robot = reached - planned
    control = total - camera - robot
    return {
        "camera_mm": camera.tolist(),
        "robot_mm": robot.tolist(),
        "control_mm": control.tolist(),
    }


def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if not len(v):
        return {"n": 0, "rms": None, "max": None}
    return {"n": int(len(v)), "rms": float(np.sqrt(np.mean(v**2))), "max": float(np.max(np.abs(v)))}


def run_simulate(
    output: Path,
    seed: int = 0,
    n_parts: int = 8,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
    argv: Sequence[str] | None = None,
) -> dict:
    """``metro simulate -o OUTPUT``: run the closed loop; the folder is written atomically.

    Returns the ``run.json`` document (also written into ``OUTPUT``).
    """
    import cv2

    from metro.errors import InputError
    from metro.io.output import OutputDir, provenance, write_bytes_atomic, write_json_atomic
    from metro.io.robot_base import load_robot_base
    from metro.robot.kinematics import load_arm
    from metro.robot.parts import default_parts
    from metro.robot.placements import DEFAULT_BINS
    from metro.sim.cell.execute import PhysicsCell, execute_plans
    from metro.sim.cell.physics import import_mujoco
    from metro.sim.cell.recording import write_recording
    from metro.sim.cell.scene import CellPart, CellSpec
    from metro.sim.parts_scene import render_lit_scenes
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD
    from metro.workflows.pick import pick

    if n_parts < 1:
        raise InputError(f"--parts must be at least 1, got {n_parts}")
    if seed < 0:
        raise InputError(f"--seed must be >= 0, got {seed}")
    import_mujoco()  # before any work: a missing extra is said at once
    say = progress or (lambda _msg: None)
    catalogue = default_parts()
    with OutputDir(output, force) as out, tempfile.TemporaryDirectory() as work:
        # metro pick refuses inputs inside an unfinished results folder (the OutputDir's): the
        # cell's files are made and picked in a work folder, then copied into the results
        tmp = Path(work)
        say("camera: calibrated from board views, its camera plane model verified, exported")
        rng = np.random.default_rng(seed)
        plane = simulate_plane_cell(PlaneCellSpec(), rng)
        transform, camera_figures = _camera_transform(tmp, plane, rng)
        base = {"schema": "metro.simulate", "version": 1, "seed": seed, "parts_requested": n_parts}

        def stop(why: str) -> dict:  # out of tolerance is a result: said, nothing picked
            document = {
                **base,
                "verdict": "fail",
                "stopped": why,
                "camera_transform": camera_figures,
                "provenance": provenance([], argv),
            }
            write_json_atomic(out / "run.json", document)
            return document

        if transform is None:
            return stop("the camera's transform failed its verification: not exported")
        say("robot: touches of the artefact, T_base_world fitted and verified")
        base_path, base_run, touch_gap_mm = _robot_base(tmp, seed)
        if base_run.document["verdict"] != "pass":
            return stop("the robot's base failed its verification")
        arm_path = tmp / "ur5e_suction.toml"
        arm_path.write_text(_gripper_arm_text())
        say(f"scene: {n_parts} parts rendered through the demo camera, back-lit and front-lit")
        rng = np.random.default_rng(seed + SEED_SCENE)
        scene, front = render_lit_scenes(catalogue, n_parts, plane.camera, rng, SCENE_LIGHTINGS)
        image, colour = (
            write_bytes_atomic(tmp / name, cv2.imencode(".png", s.image)[1].tobytes())
            for name, s in (("scene.png", scene), ("colour.png", front))
        )
        say("pick: metro pick --colour --robot")
        doc = pick(
            [image], [transform], tmp / "picks.json", robot_path=base_path, arm=arm_path,
            home_deg=UR_HOME_DEG, colour_paths=[colour],
        )  # fmt: skip
        rows = doc["images"][0]["parts"]
        say("physics: the arm executes the plans")
        arm = load_arm(arm_path)
        parts = tuple(
            CellPart(catalogue.by_name[t.name], t.pose, _rgb(catalogue, t)) for t in scene.truth
        )
        spec = CellSpec(arm, DEFAULT_T_BASE_WORLD.inv(), parts, DEFAULT_BINS, camera=plane.camera)
        cell = PhysicsCell(spec, np.radians(UR_HOME_DEG), record_every_s=RECORD_EVERY_S)
        matches = _match(rows, scene.truth)
        runs = execute_plans(cell, rows, matches, catalogue)
        base_doc = load_robot_base(base_path).document
        T_fit = load_robot_base(base_path).T_base_world
        # where the fitted base is off from the true one, over the plate (the robot's share's cause)
        corners = np.array([[0, 0, 0], [350, 0, 0], [0, 225, 0], [350, 225, 0]], dtype=float)
        base_error = (DEFAULT_T_BASE_WORLD.inv() * T_fit).apply(corners) - corners
        per_part = []
        for row, r in zip(rows, runs, strict=True):
            k = matches.get(row["id"])
            truth = None if k is None else scene.truth[k]
            entry = {
                **r.to_dict(),
                "true_class": None if truth is None else truth.name,
                "class_right": None if truth is None else truth.name == row["class"],
                "shares": None
                if truth is None or not r.executed
                else _shares(row, r, arm, DEFAULT_T_BASE_WORLD, truth, catalogue),
            }
            per_part.append(entry)
        executed = [p for p in per_part if p["executed"]]
        summary = {
            "parts_in_scene": len(scene.truth),
            "picks": len(rows),
            "executed": len(executed),
            "not_picked": [
                {"id": p["id"], "class": p["class"], "reason": p["reason"]}
                for p in per_part
                if not p["executed"]
            ],
            "in_target": sum(1 for p in executed if p["in_target"]),
            "grasp_error_norm_mm": _stats(p["grasp_error_norm_mm"] for p in executed),
            "grasp_error_xy_mm": _stats(p["grasp_error_xy_mm"] for p in executed),
            "yaw_error_deg": _stats(p["yaw_error_deg"] for p in executed),
        }
        for share in ("camera", "robot", "control"):
            summary[f"{share}_share_norm_mm"] = _stats(
                float(np.linalg.norm(p["shares"][f"{share}_mm"])) for p in executed if p["shares"]
            )
        document = {
            **base,
            "verdict": "pass",
            "camera_transform": camera_figures,
            "robot_base": {
                "file": "robot_base.json",
                "verdict": base_doc["verdict"],
                "tolerance_mm": base_doc["tolerance_mm"],
                "check_radial_rms_mm": base_doc["verification"]["statistics"]["radial"]["rms"],
                "check_radial_max_mm": base_doc["verification"]["statistics"]["radial"]["max"],
                "check_points": base_doc["verification"]["statistics"]["n"],
                "touches": "the physics arm's settled joints through its FK, + 0.01 mm noise",
                "touch_settled_minus_commanded_max_mm": touch_gap_mm,
                "fit_minus_truth_at_plate_corners_mm": float(
                    np.max(np.linalg.norm(base_error, axis=1))
                ),
            },
            "picks": "picks.json",
            "recording": "run.rrd",
            "recorded_frames": len(cell.frames),
            "simulated_time_s": float(cell.data.time),
            "summary": summary,
            "parts": per_part,
            "provenance": provenance([], argv),
        }
        say("recording: run.rrd")
        write_recording(tmp / "run.rrd", cell.frames, spec, rows, image_path=image)
        for name in sorted(p.name for p in tmp.iterdir()):
            shutil.copyfile(tmp / name, out / name)
        write_json_atomic(out / "run.json", document)
    return document


def _rgb(catalogue, truth) -> tuple[float, float, float]:
    import colorsys

    from metro.robot.parts import DEFAULT_COLOURS

    if truth.colour is None or truth.colour not in DEFAULT_COLOURS:
        return (0.6, 0.6, 0.62)
    h, s, v = DEFAULT_COLOURS[truth.colour].centre
    return colorsys.hsv_to_rgb(h / 360.0, s, v)
