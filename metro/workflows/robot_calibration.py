"""``metro calibrate robot`` as Python: touch points and CMM points in, the robot-base file out.

Reads the controller's TCP positions and the CMM file, fits and verifies ``T_base_world``
(:func:`metro.robot.registration.calibrate_robot`), and builds the ``metro.robot_base``
document with provenance and its sha256 (:mod:`metro.io.robot_base`). Writing it is the
caller's (the command checks the output before any work).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from metro.io.output import provenance
from metro.io.points_csv import read_reference
from metro.io.robot_base import robot_base_document
from metro.robot.registration import RobotCalibration, calibrate_robot


@dataclass(frozen=True, eq=False)
class RobotCalibrationRun:
    """The calibration, the document to write, and the notes to show."""

    calibration: RobotCalibration
    document: dict
    notes: tuple[str, ...]


def calibrate_robot_files(
    robot_points: str | Path,
    reference: str | Path,
    *,
    tolerance_mm: float | None = None,
    rule: str = "simple",
    robot_sigma_mm: float | None = None,
    trials: int = 2000,
    seed: int = 0,
    arm: str | Path | None = None,
    argv: Sequence[str] | None = None,
    recorded: Callable[[Path], str] = str,
) -> RobotCalibrationRun:
    """Fit ``T_base_world`` from a touch file and a CMM file; verify it; build its document.

    Parameters
    ----------
    robot_points : path
        ``id,x,y,z`` (base frame; mm unless ``# units:`` declares another; optional
        ``u_x,u_y,u_z``: the TCP's standard uncertainty, optional ``role``).
    reference : path
        The CMM file (world frame) with ``role`` control / check.
    tolerance_mm, rule, robot_sigma_mm, trials, seed
        See :func:`metro.robot.registration.calibrate_robot`; the seed is recorded.
    arm : path or built-in name, optional
        The arm, recorded in the document (its file's sha256 among the inputs).
    recorded : callable, optional
        How an input's path is recorded (the verification's context, the provenance's inputs):
        default as given; ``metro certify`` records them relative to the cell file's folder.
    """
    notes: list[str] = []
    inputs = [Path(robot_points), Path(reference)]
    arm_description = None
    if arm is not None:
        from metro.robot.kinematics import load_arm

        arm_description = load_arm(arm).describe()
        if Path(arm).is_file():
            inputs.append(Path(arm))
    tcp = read_reference(robot_points, kind="robot points", require_z=True, default_role=None)
    ref = read_reference(reference, require_z=True)
    if robot_sigma_mm is None and tcp.sigma is not None:
        robot_sigma_mm = float(np.sqrt(np.mean(tcp.sigma**2)))
        notes.append(
            f"robot TCP sigma {robot_sigma_mm:.4f} mm per axis, from the u_x,u_y,u_z columns"
        )
    calibration = calibrate_robot(
        tcp,
        ref,
        np.random.default_rng(seed),
        tolerance_mm=tolerance_mm,
        rule=rule,
        robot_sigma_mm=robot_sigma_mm,
        trials=trials,
        context={
            "robot_points": recorded(Path(robot_points)),
            "reference": recorded(Path(reference)),
        },
    )
    prov = provenance(inputs, argv)
    for entry in prov["inputs"]:
        entry["path"] = recorded(Path(entry["path"]))
    prov["seed"] = seed
    document = robot_base_document(calibration, prov, arm_description)
    return RobotCalibrationRun(
        calibration=calibration, document=document, notes=(*notes, *calibration.notes)
    )
