"""``metro simulate``: the whole chain, closed, in the simulated cell (issue 12, section 4).

1. The cell certified as a QA engineer certifies one (:func:`_certified_cell`): the cell's files
   are written (the demo's plane cell: the camera's detections of the plate's CMM-measured
   points, with pixel noise; eight views of a chessboard rendered through the cell camera by
   metro's renderer, :mod:`metro.sim.render`, with the camera's real lens distortion, which
   MuJoCo's pinhole cameras do not have; the physics arm's own controller positions at touches
   of the demo artefact with a 150 mm probe, the joints the servos settled at through the
   arm's FK, with repeatability noise; the artefact's CMM file; a cell file with ``[plane]``
   (the ``camera`` plane model of the board-calibrated camera) and ``[robot]``), then
   ``metro certify`` runs on it (:func:`metro.workflows.certify.run_certify`): Zhang from the
   detected corners, the camera plane model and ``T_base_world`` each fitted, verified at
   held-out check points and, when they pass, exported (``cell.transform.json``,
   ``cell.robot_base.json``), with the certificate (``report.html``).
2. The parts: ``N`` random catalogue parts on the back-lit plate, rendered through the demo
   camera by metro's ray-traced renderer (``metro.sim.parts_scene``: the real camera's
   distortion; MuJoCo's cameras are pinholes) twice, unmoved: back-lit (``scene.png``, the
   geometry) and under the dome (``colour.png``, the solids' colours), and picked by
   ``metro pick --colour --robot`` with the certificate's exported transform and base
   (``picks.json``), for a UR5e with a 150 mm suction gripper.
3. The physics: the MuJoCo cell (``metro.sim.cell``) with the parts at their true poses and the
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
from datetime import UTC, datetime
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
SEED_TOUCH, SEED_SCENE, SEED_VIEWS = 101, 202, 303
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


#: The board the camera is calibrated from (the demo's) and its views' poses (as the demo's: tilt
#: about x, about y and yaw, rad, and the board centre's offset from the plate centre, mm): flat,
#: tilted 25 deg about x, then about y towards the image's left and right edges, then 18 deg
#: about both towards its corners. The plate fills the image: views at its middle only leave
#: the lens' distortion unmeasured at the edges (seed 7's plate check max 0.147 mm with eight
#: views within 40 mm of the middle, 0.093 mm with these; the true camera's 0.093 mm).
CALIBRATION_BOARD = "chessboard:11x8:20"
CALIBRATION_POSES = tuple(
    (math.radians(ax), math.radians(ay), math.radians(az), dx, dy, 0.0)
    for ax, ay, az, dx, dy in (
        (0, 0, 0, 0, 0),
        (25, 0, 15, 0, -20),
        (-25, 0, -15, 0, 20),
        (0, 25, 10, -85, 0),
        (0, -25, -10, 85, 0),
        (18, 18, 20, 75, 15),
        (-18, -18, -20, -75, -15),
        (-18, 18, -25, 70, -10),
    )
)
#: The Monte Carlo trials of the certification (the plane's and the robot's uncertainty).
CERTIFY_TRIALS = 200


def _touch_files(folder: Path, seed: int) -> tuple[Path, Path, float]:
    """Touch the artefact with the physics arm: the robot's touch file and the artefact's CMM file.

    The touch poses and their joints come from :func:`metro.sim.robot_touch.simulate_touches`
    (the probe's tip on each point, the tool tilted and turned at random); the physics arm is
    driven to those joints, and the controller reports the TCP from the joints it *settled at*
    (its forward kinematics of ``qpos``) plus its repeatability (0.01 mm a coordinate). Returns
    (the touch file, the CMM file, the largest gap between the reported TCP before noise and
    the commanded one, mm).
    """
    from metro.io.output import write_points_csv, write_text_atomic
    from metro.io.points_csv import read_reference
    from metro.sim.cell.execute import PhysicsCell
    from metro.sim.cell.scene import CellSpec
    from metro.sim.robot_touch import DEFAULT_T_BASE_WORLD, probe_arm, simulate_touches
    from metro.sim.stereo_cell import cmm_csv_text

    cmm = write_text_atomic(folder / "artefact.cmm.csv", cmm_csv_text())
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
        comments=[
            "the physics arm's TCP at the touches (its FK of the settled joints + 0.01 mm noise)",
            "units: mm",
            "frame: base",
        ],
    )
    return tcp, cmm, gap


def _cell_text(seed: int, views: Sequence[Path]) -> str:
    """The simulated cell's cell file: the plate camera, its board views and the robot."""
    images = ", ".join(f'"camera/{p.name}"' for p in views)
    return f"""# metro cell file of metro simulate's cell (seed {seed}), written by metro simulate
[cell]
id = "SIM-CELL-{seed}"
description = "metro simulate: the demo's plate camera and a UR5e with a 150 mm probe"
robot = "UR5e (simulated, MuJoCo)"

[certificate]
calibration_date = {datetime.now(UTC).date().isoformat()}  # the run's: the touches are made now

[reference]
file = "reference.csv"

[plane]
image_points = "image_points.csv"
compare = ["camera"]
certify = "camera"
# Zhang from the board views rendered through the cell camera (its real lens distortion)
camera = {{ board = "{CALIBRATION_BOARD}", images = [{images}], lens = "opencv5" }}

[robot]
arm = "ur5e"
robot_points = "touches.tcp.csv"
reference = "artefact.cmm.csv"

[verification]
tolerance_mm = {TOLERANCE_MM}
decision_rule = "simple"

[uncertainty]
trials = {CERTIFY_TRIALS}
seed = {seed}
"""


def _certified_cell(work: Path, plane, seed: int, label: Path, views_of=None) -> dict:
    """What a QA engineer does, in the simulated cell: bring the cell's files, certify them.

    Into ``work/cell``: the plate's image points and CMM reference (the plane cell's), the board
    views rendered through the cell camera by metro's renderer (:mod:`metro.sim.render`: rays
    through the real lens distortion; MuJoCo's cameras are pinholes, so its images could not
    calibrate this lens), the artefact's CMM file and the physics arm's touches of it
    (:func:`_touch_files`) and the cell file (:func:`_cell_text`, with a ``[robot]``). Then
    ``metro certify`` (:func:`metro.workflows.certify.run_certify`) into ``work/certificate``:
    its exported, verified ``cell.transform.json`` and ``cell.robot_base.json`` are what the
    run picks with. ``views_of`` (a plane cell) renders the board views through another camera
    than the plate's (a test's wrong lens). Returns the figures for run.json, with the paths.
    """
    import time

    from metro.workflows.certify import run_certify
    from metro.workflows.demo import write_camera_views, write_cell_files

    cell_dir = work / "cell"
    start = time.perf_counter()
    write_cell_files(plane, cell_dir)
    views = write_camera_views(
        views_of or plane,
        cell_dir / "camera",
        np.random.default_rng(seed + SEED_VIEWS),
        CALIBRATION_BOARD,
        CALIBRATION_POSES,
    )
    rendered = time.perf_counter()
    _tcp, _cmm, touch_gap_mm = _touch_files(cell_dir, seed)
    cell_file = cell_dir / "cell.toml"
    cell_file.write_text(_cell_text(seed, views))
    touched = time.perf_counter()
    results = run_certify(cell_file, work / "certificate", cell_folder_label=str(label / "cell"))
    certified = time.perf_counter()
    return {
        "results": results,
        "touch_gap_mm": touch_gap_mm,
        "time_s": {
            "render_views": rendered - start,
            "touch": touched - rendered,
            "certify": certified - touched,
        },
    }


#: What run.json keeps of each section of the certificate (its page-1 row).
SECTION_KEYS = (
    "section",
    "tolerance_mm",
    "max_mm",
    "U_mm",
    "U_over_T",
    "capability",
    "n",
    "verdict",
)


def _certificate_figures(results: dict, true_camera, certified: dict) -> dict:
    """run.json's ``certificate``: the verdict and numbers of each section, and the camera's."""
    plane, robot = results["plane"], results["robot"]
    camera = plane["camera"]
    K = np.asarray(plane["model"]["params"]["camera_matrix"])  # the camera plane model's
    return {
        "folder": "certificate",
        "report": "certificate/report.html",
        "report_id": results["report_id"],
        "verdict": results["verdict"],
        "sections": [{k: s[k] for k in SECTION_KEYS} for s in results["sections"]],
        "camera": {
            "board": camera["board"],
            "views": len(camera["views"]),
            "rms_reprojection_px": camera["rms_reprojection_px"],
            "fx_px": float(K[0, 0]),
            "fx_true_px": float(true_camera.camera_matrix[0, 0]),
        },
        "exported": {
            "transform": results["export"]["file"] and "certificate/cell.transform.json",
            "robot_base": robot["export"]["file"] and "certificate/cell.robot_base.json",
        },
        "time_s": certified["time_s"],
    }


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
        say(
            f"certify: {len(CALIBRATION_POSES)} board views rendered, the arm's touches, "
            "metro certify (camera and robot)"
        )
        plane = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(seed))
        certified = _certified_cell(tmp, plane, seed, Path(output))
        results = certified["results"]
        certificate = _certificate_figures(results, plane.camera, certified)
        camera_figures = _camera_figures(results)
        robot_figures = _robot_figures(results, certified["touch_gap_mm"])
        base = {"schema": "metro.simulate", "version": 1, "seed": seed, "parts_requested": n_parts}

        def stop(why: str) -> dict:  # out of tolerance is a result: said, nothing picked
            document = {
                **base,
                "verdict": "fail",
                "stopped": why,
                "certificate": certificate,
                "camera_transform": camera_figures,
                "robot_base": robot_figures,
                "provenance": provenance([], argv),
            }
            _copy_into(tmp, out)
            write_json_atomic(out / "run.json", document)
            return document

        if camera_figures["file"] is None:
            return stop("the camera's transform failed its verification: not exported")
        if robot_figures["file"] is None:
            return stop("the robot's base failed its verification: not exported")
        transform = tmp / "certificate" / "cell.transform.json"
        base_path = tmp / "certificate" / "cell.robot_base.json"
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
        # the files it names are copied into OUTPUT under the same names: say so in picks.json
        doc = _relabelled(doc, str(tmp), str(Path(output)))
        write_json_atomic(tmp / "picks.json", doc, force=True)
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
        T_fit = load_robot_base(base_path).T_base_world
        # where the fitted base is off from the true one, over the plate (the robot's share's cause)
        corners = np.array([[0, 0, 0], [350, 0, 0], [0, 225, 0], [350, 225, 0]], dtype=float)
        base_error = (DEFAULT_T_BASE_WORLD.inv() * T_fit).apply(corners) - corners
        robot_figures["fit_minus_truth_at_plate_corners_mm"] = float(
            np.max(np.linalg.norm(base_error, axis=1))
        )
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
        robot_U = _robot_uncertainty(per_part, rows, tmp / "cell", results["robot"], seed)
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
        summary["robot_share_within_U"] = robot_U
        document = {
            **base,
            "verdict": "pass",
            "certificate": certificate,
            "camera_transform": camera_figures,
            "robot_base": robot_figures,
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
        _copy_into(tmp, out)
        write_json_atomic(out / "run.json", document)
    return document


#: Monte Carlo trials of the robot's share's uncertainty at each grasp.
GRASP_U_TRIALS = 2000
SEED_GRASP_U = 404


def _robot_uncertainty(per_part: list[dict], rows: list[dict], cell: Path, robot: dict, seed: int):
    """The robot's share's uncertainty at each executed grasp: ``robot_U_mm`` per part.

    ``T_base_world`` is fitted again in each of ``GRASP_U_TRIALS`` trials on the control touches
    perturbed by the robot's sigma (the certificate's, estimated from the control residuals) and
    the CMM points by their own, as the certificate's Monte Carlo does; each trial maps the
    plan's world grasp point into the base frame. U (95 %, k = 2.80: a ball) of that point is
    the uncertainty of where the certified base sends the TCP, which is the robot share (the
    TCP the grasp joints reach through the true base minus the planned point). Returns how many
    executed grasps' robot share lies within its U (about 95 % if U is right).
    """
    from metro.io.points_csv import read_reference
    from metro.metrology.uncertainty import coverage_factor, expanded_uncertainty
    from metro.robot.registration import batched_rigid

    tcp = read_reference(
        cell / "touches.tcp.csv", kind="robot points", require_z=True, default_role=None
    )
    ref = read_reference(cell / "artefact.cmm.csv", require_z=True)
    ref_index = ref.index()
    ids = [i for i in tcp.ids if ref.roles[ref_index[i]] == "control"]
    tcp_index = tcp.index()
    base = tcp.xyz[[tcp_index[i] for i in ids]]
    world = ref.xyz[[ref_index[i] for i in ids]]
    world_sigma = (
        np.zeros_like(world) if ref.sigma is None else ref.sigma[[ref_index[i] for i in ids]]
    )
    robot_sigma = robot["uncertainty"]["robot_sigma_mm"]
    grasp = {r["id"]: r["grasp"]["world_mm"] for r in rows if r.get("grasp")}
    done = [p for p in per_part if p["executed"] and p["shares"]]
    for p in per_part:
        p["robot_U_mm"] = None
    if not done:
        return {"n": 0, "within_U": 0}
    points = np.array([grasp[p["id"]] for p in done], dtype=float)
    rng = np.random.default_rng(seed + SEED_GRASP_U)
    shape = (GRASP_U_TRIALS, *world.shape)
    world_t = world + rng.normal(size=shape) * world_sigma
    base_t = base + rng.normal(0.0, robot_sigma, shape)
    R, t = batched_rigid(world_t, base_t)  # world -> base, one fit per trial
    mapped = np.einsum("tij,nj->tni", R, points) + t[:, None]
    centred = mapped - mapped.mean(axis=0)
    cov = np.einsum("tni,tnj->nij", centred, centred) / (GRASP_U_TRIALS - 1)
    U = expanded_uncertainty(cov, coverage_factor(3))
    within = 0
    for p, u in zip(done, U, strict=True):
        p["robot_U_mm"] = float(u)
        within += bool(np.linalg.norm(p["shares"]["robot_mm"]) <= u)
    return {
        "n": len(done),
        "within_U": within,
        "U_mm": _stats(U.tolist()),
        "trials": GRASP_U_TRIALS,
        "robot_sigma_mm": robot_sigma,
    }


def _relabelled(value, work: str, out: str):
    """``value`` with every path under the work folder ``work`` named under ``out`` instead."""
    if isinstance(value, dict):
        return {k: _relabelled(v, work, out) for k, v in value.items()}
    if isinstance(value, list):
        return [_relabelled(v, work, out) for v in value]
    if isinstance(value, str) and (value == work or value.startswith(work + "/")):
        return out + value[len(work) :]
    return value


def _copy_into(work: Path, out: Path) -> None:
    """The run's working files, folders too (the cell's files, the certificate), into ``out``."""
    for path in sorted(work.iterdir()):
        if path.is_dir():
            shutil.copytree(path, out / path.name)
        else:
            shutil.copyfile(path, out / path.name)


def _camera_figures(results: dict) -> dict:
    """run.json's ``camera_transform``: the certified camera plane model's verification."""
    v = results["plane"]["verification"]
    return {
        "file": results["export"]["file"] and "certificate/cell.transform.json",
        "model": results["plane"]["chosen"],
        "verdict": v["verdict"],
        "tolerance_mm": v["tolerance_mm"],
        "check_radial_rms_mm": v["statistics"]["radial"]["rms"],
        "check_radial_max_mm": v["statistics"]["radial"]["max"],
        "check_points": v["statistics"]["n"],
    }


def _robot_figures(results: dict, touch_gap_mm: float) -> dict:
    """run.json's ``robot_base``: the certified ``T_base_world``'s verification."""
    robot = results["robot"]
    v = robot["verification"]
    return {
        "file": robot["export"]["file"] and "certificate/cell.robot_base.json",
        "verdict": v["verdict"],
        "tolerance_mm": v["tolerance_mm"],
        "check_radial_rms_mm": v["statistics"]["radial"]["rms"],
        "check_radial_max_mm": v["statistics"]["radial"]["max"],
        "check_points": v["statistics"]["n"],
        "touches": "the physics arm's settled joints through its FK, + 0.01 mm noise",
        "touch_settled_minus_commanded_max_mm": touch_gap_mm,
    }


def _rgb(catalogue, truth) -> tuple[float, float, float]:
    import colorsys

    from metro.robot.parts import DEFAULT_COLOURS

    if truth.colour is None or truth.colour not in DEFAULT_COLOURS:
        return (0.6, 0.6, 0.62)
    h, s, v = DEFAULT_COLOURS[truth.colour].centre
    return colorsys.hsv_to_rgb(h / 360.0, s, v)
