"""``metro certify``: calibrate, verify, quantify uncertainty and decide, for one cell file.

Writes into a results folder: ``results.json`` (``docs/results-format.md``), the model and
verification files and, when the plane passes, the exported transform ``cell.transform.json``
(the CLI adds ``report.html`` and ``cell.rrd``). Everything is written into a temporary folder
that replaces the output folder only when all of it succeeded.
"""

from __future__ import annotations

import hashlib
import sys
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

import metro
from metro.errors import MetroError
from metro.io.cell_file import CellConfig
from metro.io.model_json import save_model
from metro.io.output import sha256_file, to_json_text, write_text_atomic
from metro.io.points_csv import read_image_points, read_reference
from metro.metrology.decision import overall_verdict
from metro.metrology.expression import format_uncertainty
from metro.metrology.uncertainty import (
    COVERAGE_PROBABILITY,
    PixelSigma,
    coverage_factor,
    deviation_covariance,
    estimate_pixel_sigma,
    expanded_uncertainty,
    monte_carlo,
    noise_floor_pixel_sigma,
    pixel_sigma_from_repeats,
)
from metro.points import PointSet
from metro.solvers.plane import plane_fitter
from metro.solvers.select import candidate_fit, plane_fitter_among
from metro.workflows.calibration import calibrate_plane, check_rows, plane_candidates, verify_plane
from metro.workflows.certificate import certificate_section

# Every U is stated at 95 % coverage of its measurand (docs/results-format.md, README):
K_POINT_2D = coverage_factor(2)  # a plane deviation vector: a circle of radius U (k = 2.45)
K_POINT_3D = coverage_factor(3)  # a 3-D deviation vector: a ball of radius U (k = 2.80)
K_LENGTH = coverage_factor(1)  # a length error, one number (k = 1.96)
# The certified model's residual sigma over the image noise above which its deviations are
# mostly model error: said as a finding, and that error is not counted as noise in U.
MODEL_ERROR_RATIO = 2.0
GRID_SHAPE = (24, 16)  # uncertainty map: points along x, y of the work area
GRID_3D_SHAPE = (6, 5, 4)  # uncertainty map of the volume: points along x, y, z


@dataclass(frozen=True)
class Certification:
    """What certify produced: the results dict and the overall verdict."""

    results: dict
    verdict: str


def temperature_corrected(
    reference: PointSet,
    alpha_per_K: float | None,
    artefact_C: float | None,
    cmm_C: float,
    correct: bool,
    what: str = "artefact",
) -> tuple[PointSet, dict | None]:
    """Expand reference coordinates from the CMM's temperature to the artefact's in the cell.

    The CMM measured the artefact at ``cmm_C`` (normally 20 C); in the cell it was at
    ``artefact_C``. With expansion coefficient alpha its points lie at
    ``c + (x - c)(1 + alpha dT)`` about the artefact's centroid c (where it is held is unknown;
    the centroid keeps the correction symmetric). Applied only when ``correct``; either way the
    returned info says what was done, in words, with the expansion over the artefact's extent.
    """
    if alpha_per_K is None or artefact_C is None:
        return reference, None
    dT = artefact_C - cmm_C
    scale = 1 + alpha_per_K * dT
    extent = float(np.ptp(reference.xyz, axis=0).max()) if len(reference) else 0.0
    expansion = alpha_per_K * dT * extent
    if dT == 0:
        statement = f"none needed: the {what} was at the CMM's temperature, {cmm_C:g} °C"
    elif correct:
        statement = (
            f"CMM coordinates expanded to the {what}'s {artefact_C:g} °C from the CMM's "
            f"{cmm_C:g} °C (scale {scale:.7f}: {expansion * 1000:+.1f} µm over "
            f"{extent:.0f} mm)"
        )
    else:
        statement = (
            f"not corrected: at {artefact_C:g} °C against the CMM's {cmm_C:g} °C the "
            f"{what} is {expansion * 1000:+.1f} µm longer over {extent:.0f} mm than the "
            "CMM measured it; that difference is in the deviations "
            "([uncertainty] correct_temperature = true expands the CMM coordinates)"
        )
    info = {
        "artefact_C": artefact_C,
        "reference_C": cmm_C,
        "alpha_per_K": alpha_per_K,
        "scale": scale,
        "corrected": correct,
        "extent_mm": extent,
        "expansion_mm": expansion,
        "statement": statement,
    }
    if not correct:
        return reference, info
    centre = reference.xyz.mean(axis=0)
    xyz = centre + (reference.xyz - centre) * scale
    return PointSet(
        ids=reference.ids,
        xyz=xyz,
        sigma=reference.sigma,
        roles=reference.roles,
        metadata=reference.metadata,
        source=reference.source,
    ), info


def _comparison_row(name: str, model, verification) -> dict:
    axes = verification.statistics["axes"]
    return {
        "model": name if name != "auto" else f"auto -> {model.spec}",
        "n_params": model.n_params_carried,  # the camera model's intrinsics count too
        "check_rms_mm": verification.statistics["radial"]["rms"],
        "max_pos_mm": [axes["x"]["max_pos"], axes["y"]["max_pos"]],
        "max_neg_mm": [axes["x"]["max_neg"], axes["y"]["max_neg"]],
        "max_radial_mm": verification.statistics["radial"]["max"],
        "verdict": verification.verdict,
    }


def _not_fitted_row(name: str, reason: str) -> dict:
    """A compared model that could not be fitted: no figures, the reason instead."""
    return {
        "model": name,
        "n_params": None,
        "check_rms_mm": None,
        "max_pos_mm": None,
        "max_neg_mm": None,
        "max_radial_mm": None,
        "verdict": "not fitted",
        "reason": reason,
    }


def _calibrate_camera(
    section, out: Path, provenance: dict, cell_path: Path | None = None
) -> tuple[object, dict]:
    """Zhang calibration of the plane camera from its board images, as ``calibrate camera``
    does it (:func:`~metro.workflows.board_calibration.calibrate_camera_from_board`).

    A wrong board spec (views showing a larger board), too few views, or a reprojection RMS the
    detector cannot explain fails the certification, naming the ``[plane] camera`` table of
    ``cell_path``.
    """
    from metro.errors import DegenerateInputError, InputError
    from metro.solvers.camera_evidence import camera_evidence
    from metro.workflows.board_calibration import (
        calibrate_camera_from_board,
        detect_images,
        implausible_rms_reason,
        load_board,
        wrong_spec_reason,
    )

    board = load_board(section.board)
    where = f"[plane] camera (board {section.board})"
    names = [p.name for p in section.images]
    try:
        detections, size = detect_images(board, section.images)
        views = [
            {"image": name, "detection": det.summary()}
            for name, det in zip(names, detections, strict=True)
        ]
        reason = wrong_spec_reason(board, names, detections)
        if reason is not None:
            raise InputError(f"{where}: {reason}", path=cell_path)
        cal = calibrate_camera_from_board(board, names, detections, size, lens=section.lens)
    except DegenerateInputError as exc:  # the board in too few images
        raise InputError(f"{where}: {exc}", path=cell_path) from None
    camera = cal.model
    reason = implausible_rms_reason(board, camera)
    if reason is not None:
        raise InputError(f"{where}: {reason}", path=cell_path)
    save_model(
        out / "models" / "camera.json",
        camera,
        {**provenance, "board": section.board, "views": views},
    )
    info = {
        "board": section.board,
        "lens": section.lens,
        "views": views,
        "model_file": "models/camera.json",
        "rms_reprojection_px": camera.rms_reprojection_px,
        "evidence": camera_evidence(camera, list(cal.board_mm), list(cal.image_px)),
    }
    if cal.notes:  # conditioning warnings, the circle-bias refit
        info["notes"] = list(cal.notes)
    return camera, info


def _plane_section(
    config: CellConfig, reference: PointSet, out: Path, rng: np.random.Generator, provenance: dict
) -> tuple[dict, dict, object]:
    section = config.plane
    tolerance = section.tolerance_mm or config.tolerance_mm
    image = read_image_points(section.image_points)
    camera, camera_info = (None, None)
    if section.camera is not None:
        camera, camera_info = _calibrate_camera(section.camera, out, provenance, config.path)
    candidates = plane_candidates(camera)
    comparison, certified = [], None
    for name in dict.fromkeys([*section.compare, section.certify]):  # keep order, no repeats
        try:
            cal = calibrate_plane(image, reference, model=name, candidates=candidates)
        except MetroError as exc:
            if name == section.certify:
                raise  # the certified model must fit: certify fails with the reason
            # a compared model that cannot fit these points is a row of the comparison, not
            # the end of the certification (Tsai on a telecentric lens, say)
            comparison.append(_not_fitted_row(name, str(exc)))
            continue
        verification, _ = verify_plane(cal.model, image, reference, tolerance)
        if name in section.compare:
            comparison.append(_comparison_row(name, cal.model, verification))
        if name == section.certify:
            certified = cal
    model = certified.model
    # Control points the fit used, for the uncertainty propagation.
    ref_index = reference.index()
    img_index = image.index()
    ctrl_ids = certified.control_ids
    ctrl_img = image.xyz[[img_index[i] for i in ctrl_ids]]
    ctrl_ref = reference.xyz[[ref_index[i] for i in ctrl_ids]]
    ctrl_sigma = (
        np.zeros((len(ctrl_ids), 2))
        if reference.sigma is None
        else reference.sigma[[ref_index[i] for i in ctrl_ids], :2]
    )
    fits = [candidate_fit(c) for c in candidates]
    noise = _pixel_sigma(config, fits, ctrl_img, ctrl_ref[:, :2], ctrl_sigma)
    sigma_px = noise.sigma_px
    certified_sigma = estimate_pixel_sigma(model, ctrl_img, ctrl_ref[:, :2], ctrl_sigma)
    findings = _model_error_findings(model.spec, certified_sigma, noise)
    rows = check_rows(image, reference)
    # Work area: the control points' extent; the map is evaluated on a grid over it, located in
    # the image by a cubic fitted the other way (plane mm -> image px: only to place the grid).
    lo, hi = ctrl_ref[:, :2].min(axis=0), ctrl_ref[:, :2].max(axis=0)
    gx = np.linspace(lo[0], hi[0], GRID_SHAPE[0])
    gy = np.linspace(lo[1], hi[1], GRID_SHAPE[1])
    grid_mm = np.column_stack([a.ravel() for a in np.meshgrid(gx, gy)])
    grid_px = plane_fitter("poly:3")(ctrl_ref[:, :2], ctrl_img).apply(grid_mm)
    fit = plane_fitter_among(model.spec, candidates)
    mc = monte_carlo(
        fit,
        ctrl_img,
        ctrl_ref[:, :2],
        sigma_px,
        ctrl_sigma,
        np.vstack([rows.image_px, grid_px]),
        rng,
        trials=config.trials,
        k=K_POINT_2D,
    )
    n_check = len(rows.ids)
    cov_check = mc.covariance_mm2[:n_check]
    # U of a deviation: the cell's measurement and the CMM reference (per axis), both uncertain.
    cov_dev = deviation_covariance(cov_check, rows.reference_sigma_mm)
    U_dev = expanded_uncertainty(cov_dev, K_POINT_2D)
    prov = {**provenance, "calibration": certified.summary()}
    model_dict = {**model.to_dict(), "provenance": prov}
    save_model(out / "models" / "plane.json", model, prov)
    verification, notes = verify_plane(
        model,
        image,
        reference,
        tolerance,
        rule=config.decision_rule,
        expanded_uncertainty_mm=U_dev,
        fitted_ids=ctrl_ids,
        context={
            "model_file": "models/plane.json",
            "model_sha256": sha256_file(out / "models" / "plane.json"),
            "notes": list(certified.notes),
        },
    )
    verification_dict = verification.to_dict()
    write_text_atomic(out / "verification" / "plane.json", to_json_text(verification_dict))
    U_grid = mc.expanded_mm[n_check:].reshape(GRID_SHAPE[1], GRID_SHAPE[0])
    section_dict = {
        "chosen": model.spec,
        "reason": certified.selection.reason
        if certified.selection
        else f"{model.spec} as the cell file asks",
        "scored_on": certified.selection.scored_on if certified.selection else None,
        "comparison": comparison,
        "selection": certified.selection.to_dict() if certified.selection else None,
        "model_file": "models/plane.json",
        "camera": camera_info,
        "model": model_dict,
        "verification": verification_dict,
        "control_points": [
            {"id": pid, "u": float(u[0]), "v": float(u[1]), "x": float(x[0]), "y": float(x[1])}
            for pid, u, x in zip(ctrl_ids, ctrl_img, ctrl_ref, strict=True)
        ],
        "residuals_per_view": None,
        "uncertainty": {
            "method": mc.method,
            "trials": mc.trials,
            "k": K_POINT_2D,
            "coverage_probability": COVERAGE_PROBABILITY,
            "measurand": (
                "the deviation of a check point (mapped - CMM), a 2-D vector: U is the "
                "radius of the circle that holds it with 95 % probability"
            ),
            "pixel_sigma_px": sigma_px,
            "pixel_sigma_source": noise.statement,
            "pixel_sigma_from": noise.source,
            "pixel_sigma_dof": noise.dof,
            "noise_floor_candidate": noise.candidate,
            "certified_residual_sigma_px": certified_sigma,
            "seed": config.seed,
            "points": [
                {"id": pid, "U_mm": float(u), "U_map_mm": float(m)}
                for pid, u, m in zip(rows.ids, U_dev, mc.expanded_mm[:n_check], strict=True)
            ],
            "grid": {"x_mm": gx.tolist(), "y_mm": gy.tolist(), "U_mm": U_grid.tolist()},
            "statement": (
                "U (95 %, k = 2.45 on the worst direction's standard deviation: a "
                "circle, not one coordinate) of each deviation combines the cell's "
                "measurement (Monte Carlo over image noise of the control and check "
                "points and the CMM uncertainty of the control points, per axis) with "
                "the CMM uncertainty of the check point, per axis; the map shows U of a "
                "position the cell measures."
                + (
                    " The camera model's intrinsics are held fixed in the trials."
                    if model.spec == "camera"
                    else ""
                )
            ),
        },
        "work_area": {"x_mm": [float(lo[0]), float(hi[0])], "y_mm": [float(lo[1]), float(hi[1])]},
        "notes": list(certified.notes) + list(notes),
        "findings": findings,
    }
    return section_dict, verification_dict, model_dict


def _pixel_sigma(config: CellConfig, fits, ctrl_img, ctrl_mm, ctrl_sigma) -> PixelSigma:
    """The image noise for the Monte Carlo: given, from repeated shots, or the noise floor.

    Never the certified model's own residuals: a model that cannot follow the lens would count
    its model error as noise and widen U by it (the error is in its deviations already).
    """
    if config.pixel_sigma_px is not None:
        given = format_uncertainty(config.pixel_sigma_px)
        return PixelSigma(
            sigma_px=config.pixel_sigma_px,
            source="cell file",
            statement=f"{given} px, given in the cell file ([uncertainty] pixel_sigma_px)",
        )
    if config.repeated_image_points:
        shots = []
        for path in config.repeated_image_points:
            points = read_image_points(path)
            if points.views is None:
                shots.append(points)
            else:  # one file, one shot per view
                views = np.asarray(points.views, dtype=object)
                shots += [
                    points.subset(np.flatnonzero(views == v)) for v in dict.fromkeys(points.views)
                ]
        return pixel_sigma_from_repeats(shots)
    return noise_floor_pixel_sigma(fits, ctrl_img, ctrl_mm, ctrl_sigma)


def _model_error_findings(spec: str, certified_sigma_px: float, noise: PixelSigma) -> list[dict]:
    """A finding when the certified model's residuals are far above the image noise."""
    ratio = certified_sigma_px / noise.sigma_px if noise.sigma_px > 0 else float("inf")
    if ratio <= MODEL_ERROR_RATIO:
        return []
    return [
        {
            "section": "plane",
            "kind": "model error dominates",
            "message": (
                f"model error dominates: {spec}'s residuals correspond to "
                f"{format_uncertainty(certified_sigma_px)} px, {ratio:.0f}x the image "
                f"noise ({format_uncertainty(noise.sigma_px)} px, {noise.source}); its "
                "deviations are mostly the model's error, which U (from the noise) does "
                "not contain: a model that follows the lens would do better"
            ),
        }
    ]


REFINE_LABELS = {"none": "DLT (linear)", "distortion": "DLT + distortion"}


def _lengths_contract(lengths) -> dict | None:
    """LengthErrors in the results.json form (``docs/results-format.md``)."""
    if lengths is None:
        return None
    d = lengths.to_dict()
    return {
        "definition": d["definition"],
        "mpe": d["mpe"],
        "verdict": d["verdict"],
        "max_abs_dL_mm": d["summary"]["max_abs_mm"],
        "rms_dL_mm": d["summary"]["rms_mm"],
        "failing_pairs": d["failing_pairs"],
        "pairs": [
            {
                "a": p["ids"][0],
                "b": p["ids"][1],
                "L_mm": p["length_mm"],
                "dL_mm": p["error_mm"],
                **{k: p[k] for k in ("mpe_mm", "U_mm", "decision") if k in p},
            }
            for p in d["pairs"]
        ],
        "rule": d["rule"],
        **(
            {}
            if lengths.expanded_uncertainty_mm is None
            else {
                "U_max_mm": float(np.max(lengths.expanded_uncertainty_mm)),
                "k": K_LENGTH,
                "coverage_probability": COVERAGE_PROBABILITY,
            }
        ),
    }


def _stereo_section(config: CellConfig, reference: PointSet, out: Path, provenance: dict) -> dict:
    """Calibrate each camera (linear DLT, and refined as the cell file asks), triangulate the
    check points, verify them per axis and by length error against the CMM."""
    import shutil

    from metro.workflows.calibration3d import (
        calibrate_dlt,
        image_size_of,
        monte_carlo_stereo,
        verify_cameras,
    )

    st = config.stereo
    if st.board is not None:
        return _stereo_board_section(config, reference, out, provenance)
    tolerance = st.tolerance_mm or config.tolerance_mm
    images = [read_image_points(cam.image_points) for cam in st.cameras]
    names = [cam.name for cam in st.cameras]
    comparison, certified, by_refine = [], None, {}
    for refine in dict.fromkeys(["none", st.refine]):  # the dissertation's linear DLT, then ours
        cals = [
            calibrate_dlt(image, reference, cam.image_size or image_size_of(image), refine=refine)
            for cam, image in zip(st.cameras, images, strict=True)
        ]
        result = verify_cameras(
            [c.model for c in cals],
            images,
            reference,
            tolerance_mm=tolerance,
            mpe=st.mpe,
            alignment=st.alignment,
            method=st.method,
            camera_names=names,
            rule=config.decision_rule,
        )
        stats = result.verification.statistics
        comparison.append(
            {
                "model": REFINE_LABELS[refine],
                "check_rms_px": {n: c.check_rms_px for n, c in zip(names, cals, strict=True)},
                "axis_rms_mm": {a: v["rms"] for a, v in stats["axes"].items()},
                "check_rms_mm": stats["radial"]["rms"],
                "max_radial_mm": stats["radial"]["max"],
                "length_max_abs_mm": None
                if result.lengths is None
                else float(np.abs(result.lengths.error_mm).max()),
                "verdict": result.verification.verdict,
                "length_verdict": None if result.lengths is None else result.lengths.verdict,
            }
        )
        by_refine[refine] = result
        if refine == st.refine:
            certified = (cals, result)
    cals, result = certified
    # Monte Carlo over the whole chain (recalibration included), then judge with that U. The
    # image noise: given, or the reprojection residuals of the candidate at the noise floor (a
    # linear DLT's residuals hold the lens distortion it cannot model: not noise).
    if "distortion" not in by_refine:
        by_refine["distortion"] = verify_cameras(
            [
                calibrate_dlt(
                    image, reference, cam.image_size or image_size_of(image), refine="distortion"
                ).model
                for cam, image in zip(st.cameras, images, strict=True)
            ],
            images,
            reference,
            method=st.method,
            camera_names=names,
        )
    floor_refine = min(by_refine, key=lambda r: by_refine[r].triangulation.sigma_px)
    floor_sigma = by_refine[floor_refine].triangulation.sigma_px
    certified_sigma = result.triangulation.sigma_px
    if config.pixel_sigma_px is not None:
        sigma_px, sigma_from = config.pixel_sigma_px, "cell file"
        sigma_source = (
            f"{format_uncertainty(sigma_px)} px, given in the cell file "
            "([uncertainty] pixel_sigma_px)"
        )
    else:
        sigma_px, sigma_from = floor_sigma, "noise-floor candidate"
        sigma_source = (
            f"{format_uncertainty(sigma_px)} px, the pooled reprojection residuals "
            f"of {REFINE_LABELS[floor_refine]}, the candidate at the noise floor"
        )
    findings = []
    if certified_sigma > MODEL_ERROR_RATIO * sigma_px:
        findings.append(
            {
                "section": "stereo",
                "kind": "model error dominates",
                "message": (
                    f"model error dominates: {REFINE_LABELS[st.refine]}'s reprojection "
                    f"residuals are {format_uncertainty(certified_sigma)} px, "
                    f"{certified_sigma / sigma_px:.0f}x the image noise "
                    f"({format_uncertainty(sigma_px)} px, {sigma_from}); its 3-D deviations "
                    "are mostly the model's error, which U does not contain"
                ),
            }
        )
    ctrl = reference.with_role("control").xyz
    lo, hi = ctrl.min(axis=0), ctrl.max(axis=0)
    axes = [np.linspace(lo[i], hi[i], n) for i, n in enumerate(GRID_3D_SHAPE)]
    grid = np.column_stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")])
    mc = monte_carlo_stereo(
        images,
        reference,
        [c.model.image_size for c in cals],
        sigma_px,
        np.random.default_rng(config.seed),
        trials=config.trials_3d,
        refine=st.refine,
        method=st.method,
        grid_mm=grid,
    )
    result = verify_cameras(
        [c.model for c in cals],
        images,
        reference,
        tolerance_mm=tolerance,
        mpe=st.mpe,
        alignment=st.alignment,
        method=st.method,
        camera_names=names,
        rule=config.decision_rule,
        covariance_by_id=dict(zip(mc.ids, mc.covariance_mm2, strict=True)),
        coverage_k=K_POINT_3D,
    )
    lengths = _lengths_with_uncertainty(result, reference, mc, st.mpe, config.decision_rule)
    entries = []
    for cam, cal, image in zip(st.cameras, cals, images, strict=True):
        name = f"models/{cam.name}.json"
        save_model(
            out / name, cal.model, {**provenance, "camera": cam.name, "calibration": cal.summary()}
        )
        entry = {
            "name": cam.name,
            "model_file": name,
            "rms_reprojection_px": cal.model.fit_info.residual_rms,
            "check_rms_px": cal.check_rms_px,
            "image_size": [int(x) for x in cal.model.image_size],
            "points": [
                {"id": pid, "u": float(u), "v": float(v)}
                for pid, (u, v) in zip(image.ids, image.xyz, strict=True)
            ],
        }
        if cam.image is not None:
            (out / "images").mkdir(exist_ok=True)
            target = out / "images" / f"{cam.name}{cam.image.suffix}"
            shutil.copyfile(cam.image, target)
            entry["image"] = f"images/{target.name}"
        entries.append(entry)
    verification_dict = result.verification.to_dict()
    write_text_atomic(out / "verification" / "stereo.json", to_json_text(verification_dict))
    U_grid = mc.expanded(mc.grid_covariance_mm2, K_POINT_3D).reshape(GRID_3D_SHAPE)
    U_map = mc.expanded(mc.covariance_mm2, K_POINT_3D)
    uncertainty = {
        "method": "Monte Carlo (JCGM 101): recalibration and triangulation",
        "trials": mc.trials,
        "k": K_POINT_3D,
        "coverage_probability": COVERAGE_PROBABILITY,
        "measurand": (
            "the deviation of a triangulated check point (measured - CMM), a 3-D "
            "vector: U is the radius of the ball that holds it with 95 % probability; "
            "a length error's U (k = 1.96) is that of one number"
        ),
        "pixel_sigma_px": sigma_px,
        "pixel_sigma_from": sigma_from,
        "pixel_sigma_source": sigma_source,
        "certified_residual_sigma_px": certified_sigma,
        "seed": config.seed,
        "points": [{"id": pid, "U_map_mm": float(u)} for pid, u in zip(mc.ids, U_map, strict=True)],
        "grid": {
            "x_mm": axes[0].tolist(),
            "y_mm": axes[1].tolist(),
            "z_mm": axes[2].tolist(),
            "U_mm": U_grid.tolist(),
        },  # U_mm[ix][iy][iz]
        "statement": (
            "U (95 %, k = 2.80 on the worst direction's standard deviation) of a "
            "triangulated point: every trial perturbs the image points of all cameras "
            "and the CMM points, recalibrates the cameras and triangulates; a check "
            "deviation's U adds the CMM uncertainty of the check point, per axis; a "
            "length's U (k = 1.96) comes from the same trials' lengths and the CMM "
            "uncertainty of its two end points along it."
        ),
    }
    return {
        "cameras": entries,
        "alignment": result.alignment,
        "method": st.method,
        "refine": st.refine,
        "comparison": comparison,
        "verification": verification_dict,
        "uncertainty": uncertainty,
        "lengths": _lengths_contract(lengths),
        "notes": list(result.notes),
        "findings": findings,
    }


def _lengths_with_uncertainty(result, reference: PointSet, mc, mpe, rule: str):
    """The length errors again, each pair with its U from the Monte Carlo trials, judged by the
    cell's decision rule (guard-banded lengths take their U into account)."""
    from metro.stereo.length import length_errors, length_uncertainty_mm

    if result.lengths is None:
        return None
    ver = result.verification
    order = {pid: k for k, pid in enumerate(mc.ids)}
    samples = mc.samples_mm[:, [order[pid] for pid in ver.ids]]
    index = {pid: k for k, pid in enumerate(ver.ids)}
    pair_idx = [(index[a], index[b]) for a, b in result.lengths.pairs]
    ref_index = reference.index()
    sigma = None if reference.sigma is None else reference.sigma[[ref_index[i] for i in ver.ids]]
    U = length_uncertainty_mm(pair_idx, samples, ver.reference_mm, sigma, k=K_LENGTH)
    return length_errors(
        ver.ids,
        ver.measured_mm,
        ver.reference_mm,
        pairs=result.lengths.pairs,
        mpe=mpe,
        rule=rule,
        expanded_uncertainty_mm=U,
    )


def _stereo_board_section(
    config: CellConfig, reference: PointSet, out: Path, provenance: dict
) -> dict:
    """A pair calibrated from board images (OpenCV stereoCalibrate), in its left camera's frame:
    aligned to the CMM frame by a rigid transform fitted on the control points, verified on the
    check points per axis and by length error. The saved camera models are in the CMM frame."""
    from metro.errors import InputError
    from metro.frames import transform_from_dict
    from metro.io.images import read_image
    from metro.solvers.stereo_calibrate import parse_chessboard, stereo_calibrate_images
    from metro.workflows.calibration3d import monte_carlo_aligned, verify_cameras

    st = config.stereo
    tolerance = st.tolerance_mm or config.tolerance_mm
    left, right = st.cameras
    frame = f"camera_{left.name}"
    board = parse_chessboard(st.board)
    calibration = stereo_calibrate_images(
        [read_image(p) for p in left.board_images],
        [read_image(p) for p in right.board_images],
        board,
        frame=frame,
        names=[
            f"{a.name} + {b.name}"
            for a, b in zip(left.board_images, right.board_images, strict=True)
        ],
    )
    cams = [calibration.left, calibration.right]
    for cam, model in zip(st.cameras, cams, strict=True):
        size = tuple(int(x) for x in model.image_size)
        if cam.image_size is not None and tuple(cam.image_size) != size:
            raise InputError(
                f"[stereo] camera {cam.name}: image_size {list(cam.image_size)} but "
                f"its board images are {size[0]}x{size[1]}",
                path=config.path,
            )
    images = [read_image_points(cam.image_points) for cam in st.cameras]
    names = [cam.name for cam in st.cameras]
    first = verify_cameras(
        cams,
        images,
        reference,
        tolerance_mm=tolerance,
        mpe=st.mpe,
        alignment="control",
        method=st.method,
        camera_names=names,
        rule=config.decision_rule,
    )
    sigma_px = config.pixel_sigma_px or first.triangulation.sigma_px
    mc = monte_carlo_aligned(
        cams,
        images,
        reference,
        sigma_px,
        np.random.default_rng(config.seed),
        trials=config.trials_3d,
        method=st.method,
    )
    result = verify_cameras(
        cams,
        images,
        reference,
        tolerance_mm=tolerance,
        mpe=st.mpe,
        alignment="control",
        method=st.method,
        camera_names=names,
        rule=config.decision_rule,
        covariance_by_id=dict(zip(mc.ids, mc.covariance_mm2, strict=True)),
        covariance_source="Monte Carlo over the triangulation and the alignment on control points",
        coverage_k=K_POINT_3D,
    )
    lengths = _lengths_with_uncertainty(result, reference, mc, st.mpe, config.decision_rule)
    alignment = result.frame_alignment
    T_world_frame = transform_from_dict(alignment[f"T_world_{frame}"])
    world_cams = [c.in_frame(T_world_frame, "world") for c in cams]
    check = reference.with_role("check")
    check_index = check.index()
    evidence = _stereo_camera_evidence(st, calibration, cams, board)
    entries = []
    for cam, model, image, ev in zip(st.cameras, world_cams, images, evidence, strict=True):
        name = f"models/{cam.name}.json"
        save_model(
            out / name,
            model,
            {
                **provenance,
                "camera": cam.name,
                "calibration": calibration.summary(),
                "frame_alignment": alignment,
            },
        )
        seen = [k for k, pid in enumerate(image.ids) if pid in check_index]
        check_px = model.residuals_px(
            image.xyz[seen], check.xyz[[check_index[image.ids[k]] for k in seen]]
        )
        entries.append(
            {
                "name": cam.name,
                "model_file": name,
                "rms_reprojection_px": calibration.rms_px,
                "check_rms_px": float(np.sqrt(np.mean(check_px**2))) if seen else None,
                "image_size": [int(x) for x in model.image_size],
                "points": [
                    {"id": pid, "u": float(u), "v": float(v)}
                    for pid, (u, v) in zip(image.ids, image.xyz, strict=True)
                ],
                "board": st.board,
                "evidence": ev,
            }
        )
    stats = result.verification.statistics
    comparison = [
        {
            "model": f"board pair ({st.board}), aligned on {alignment['n_control']} control points",
            "check_rms_px": {e["name"]: e["check_rms_px"] for e in entries},
            "axis_rms_mm": {a: v["rms"] for a, v in stats["axes"].items()},
            "check_rms_mm": stats["radial"]["rms"],
            "max_radial_mm": stats["radial"]["max"],
            "length_max_abs_mm": None if lengths is None else float(np.abs(lengths.error_mm).max()),
            "verdict": result.verification.verdict,
            "length_verdict": None if lengths is None else lengths.verdict,
        }
    ]
    verification_dict = result.verification.to_dict()
    write_text_atomic(out / "verification" / "stereo.json", to_json_text(verification_dict))
    uncertainty = {
        "method": "Monte Carlo (JCGM 101): triangulation and the alignment on control points",
        "trials": mc.trials,
        "k": K_POINT_3D,
        "coverage_probability": COVERAGE_PROBABILITY,
        "pixel_sigma_px": sigma_px,
        "seed": config.seed,
        "points": [
            {"id": pid, "U_map_mm": float(u)}
            for pid, u in zip(mc.ids, mc.expanded(mc.covariance_mm2, K_POINT_3D), strict=True)
        ],
        "grid": None,
        "statement": (
            "U (95 %, k = 2.80 on the worst direction) of a triangulated point: every trial "
            "perturbs the image points of both cameras and the CMM points, triangulates, "
            "refits the rigid alignment on the control points and maps the check points; "
            "the board calibration "
            "is held fixed (its own uncertainty is not included); a check deviation's "
            "U adds the CMM uncertainty of the check point."
        ),
    }
    return {
        "cameras": entries,
        "alignment": "control",
        "frame_alignment": alignment,
        "calibration": {
            "source": "board",
            "board": st.board,
            "frame": frame,
            **calibration.summary(),
        },
        "method": st.method,
        "refine": None,
        "comparison": comparison,
        "verification": verification_dict,
        "uncertainty": uncertainty,
        "lengths": _lengths_contract(lengths),
        "notes": list(calibration.notes) + list(result.notes),
    }


def _stereo_camera_evidence(st, calibration, cams, board) -> list[dict]:
    """Each board-calibrated stereo camera's evidence, as the plane camera's (report section).

    The pair's intrinsics are the certified ones; each camera is posed on the board views it
    saw with them held (:func:`metro.solvers.camera_evidence.posed_on_views`)."""
    from metro.solvers.camera_evidence import camera_evidence, posed_on_views

    out = []
    for cam, model, corners in zip(
        st.cameras, cams, (calibration.left_corners, calibration.right_corners), strict=True
    ):
        names = [cam.board_images[k].name for k in calibration.pairs_used]
        obj = [board.points_mm] * len(corners)
        img = [np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in corners]
        posed = posed_on_views(
            model.camera_matrix, model.distortion, model.image_size, obj, img, names
        )
        out.append(camera_evidence(posed, obj, img))
    return out


def run_certify(
    cell_file: Path,
    output: Path,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
    cell_folder_label: str | None = None,
) -> dict:
    """``metro certify CELL.toml -o OUTPUT``: everything it writes, atomically; returns the results.

    The results folder (see the module docstring) gains the report (``report.html``, as
    ``metro report`` makes it) and the recording (``cell.rrd``, as ``metro view``). It is built
    in a partial folder (:class:`~metro.io.output.OutputDir`) that replaces ``output`` only
    when all of it succeeded; an existing ``output`` is replaced only with ``force``.
    ``progress(text)`` is told each step.
    """
    from metro.io.cell_file import load_cell
    from metro.io.output import OutputDir

    step = progress or (lambda _text: None)
    config = load_cell(cell_file)
    inputs = [path for path, _ in config.input_files()]
    with OutputDir(output, force, inputs=inputs) as tmp:
        result = certify(config, tmp, progress=step, cell_folder_label=cell_folder_label)
        step("writing the report and the recording")
        _write_extras(result.results, tmp)
    return result.results


def _write_extras(results: dict, folder: Path) -> None:
    """The report and the recording, made from the results like `metro report` / `metro view`."""
    from metro.report.render import render_report
    from metro.viz import record

    write_text_atomic(folder / "report.html", render_report(results, folder))
    record(results, folder, folder / "cell.rrd")


def _relative(path: Path, folder: Path) -> str:
    try:
        return path.resolve().relative_to(folder.resolve()).as_posix()
    except ValueError:
        return str(path)


def certify(
    config: CellConfig,
    out: Path,
    argv: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
    cell_folder_label: str | None = None,
) -> Certification:
    """Run the whole job for ``config``, writing into the (empty, temporary) folder ``out``.

    ``progress``, if given, is called with a short description of each step as it starts.
    Input paths are recorded relative to the cell file's folder, which is recorded as
    ``cell_folder_label`` (default: its absolute path).
    """
    step = progress or (lambda _text: None)
    rng = np.random.default_rng(config.seed)
    created = datetime.now(UTC)
    folder = config.path.parent
    inputs = [
        {"path": _relative(p, folder), "sha256": sha256_file(p), "what": what}
        for p, what in config.input_files()
    ]
    digest = hashlib.sha256(
        "".join(i["sha256"] for i in inputs).encode() + created.isoformat().encode()
    )
    report_id = f"MC-{created:%Y%m%d}-{digest.hexdigest()[:8]}"
    provenance = {
        "metro_version": metro.__version__,
        "command_line": list(argv or sys.argv),
        "created_utc": created.isoformat(timespec="seconds"),
        "report_id": report_id,
        "inputs": [{"path": i["path"], "sha256": i["sha256"]} for i in inputs],
    }
    verdicts, temperature = [], None
    plane = stereo = export = None
    # Each CMM file is read once: its points feed the sections, its "# key: value" lines the
    # traceability (artefact serial, CMM, temperature).
    metadata = dict(config.metadata)
    references: dict[Path, PointSet] = {}
    for label, path in (
        ("reference", config.reference),
        ("stereo_reference", config.stereo.reference if config.stereo else None),
    ):
        if path is not None and path not in references:
            references[path] = read_reference(path)
            for key, value in references[path].metadata.items():
                metadata.setdefault(f"{label}_{key}", value)
    robot = None
    if config.robot is not None:  # first: its touch files are checked before the long work
        step(f"robot to world: fitting T_base_world, {config.trials} Monte Carlo trials")
        robot = _robot_section(config, out)
    if config.plane is not None:
        step(
            f"2-D: fitting and verifying {len(config.plane.compare)} plane models, "
            f"{config.trials} Monte Carlo trials"
        )
        reference, temperature = temperature_corrected(
            references[config.reference],
            config.alpha_per_K,
            config.artefact_temperature_C,
            config.reference_temperature_C,
            config.correct_temperature,
        )
        plane, plane_verification, plane_model = _plane_section(
            config, reference, out, rng, provenance
        )
        verdicts.append(plane_verification["verdict"])
        export = _export(plane_model, plane_verification, out)
    if config.stereo is not None:
        step(f"3-D: calibrating {len(config.stereo.cameras)} cameras, triangulating check points")
        art = config.stereo.artefact  # the 3-D artefact's own, else the [artefact]'s
        reference, stereo_temperature = temperature_corrected(
            references[config.stereo.reference],
            art.alpha_per_K if art else config.alpha_per_K,
            art.temperature_C if art else config.artefact_temperature_C,
            config.reference_temperature_C,
            config.correct_temperature,
            what="3-D artefact" if art else "artefact",
        )
        stereo = _stereo_section(config, reference, out, provenance)
        stereo["temperature"] = stereo_temperature
        verdicts.append(stereo["verification"]["verdict"])
        # without an MPE in the cell file the lengths are reported but "not judged"
        if stereo["lengths"] is not None and stereo["lengths"].get("mpe"):  # judged lengths
            verdicts.append(stereo["lengths"]["verdict"])
    if robot is not None:
        verdicts.append(robot["verification"]["verdict"])
        if robot["export"].get("file") and export is not None and export.get("file"):
            export["chain"] = ["image", "world", "base"]
            export["robot_base"] = robot["export"]
    verdict = overall_verdict(verdicts)
    decision = {
        "rule": config.decision_rule,
        "statement": (plane or stereo)["verification"]["decision_rule"],
        "tolerance_mm": config.tolerance_mm,
    }
    sections = _section_summaries(config, plane, stereo, robot)
    results = {
        "schema": "metro.certification",
        "version": 1,
        "report_id": report_id,
        "created_utc": provenance["created_utc"],
        "metro_version": metro.__version__,
        "command_line": provenance["command_line"],
        "cell": {
            "id": config.cell_id,
            "description": config.description,
            "metadata": metadata,
            "folder": cell_folder_label or str(folder),
        },
        "inputs": inputs,
        "decision": decision,
        "certificate": certificate_section(
            config, created, metadata, plane, stereo, decision, robot
        ),
        "verdict": verdict,
        "temperature": temperature,
        "findings": [
            f for section in (plane, stereo) if section for f in section.get("findings") or []
        ]
        + [f for summary in sections for f in summary.pop("findings")],
        "sections": sections,
        "plane": plane,
        "stereo": stereo,
        "drift": None,
        "export": export,
    }
    if robot is not None:  # only then: a cell without a robot keeps its results as they were
        results["robot"] = robot
        results["findings"] += robot.get("findings") or []
    write_text_atomic(out / "results.json", to_json_text(results))
    return Certification(results=results, verdict=verdict)


def _section_summaries(
    config: CellConfig, plane: dict | None, stereo: dict | None, robot: dict | None = None
) -> list[dict]:
    """Each judged section with its own tolerance, result, U, U/T and verdict (page 1)."""
    from metro.metrology.decision import capability

    rule, limit = config.decision_rule, config.capability_limit
    out = []

    def add(key, label, tolerance_text, tolerance, measured, U, verdict, extra=None):
        cap = capability(
            label,
            measured,
            tolerance,
            U,
            rule,
            limit,
            items="pair(s)" if key == "lengths" else "point(s)",
        )
        for finding in cap["findings"]:
            finding["section"] = key
        out.append(
            {
                "section": key,
                "label": label,
                "tolerance": tolerance_text,
                "max_mm": float(np.max(measured)),
                "U_mm": float(np.max(U)),
                "U_over_T": cap["U_over_T"],
                "capability": cap["status"],
                "capability_limit": limit,
                "at_risk": cap["at_risk"],
                "risk": cap["risk"],
                "n": len(measured),
                "verdict": verdict,
                "findings": cap["findings"],
                **(extra or {}),
            }
        )

    for key, label, section in (
        ("plane", "2-D points", plane),
        ("stereo", "3-D points", stereo),
        ("robot", "robot to world", robot),
    ):
        if section is None:
            continue
        ver = section["verification"]
        tol = ver["tolerance_mm"]
        add(
            key,
            label,
            f"|d| <= {tol:g} mm",
            tol,
            [p["radial_mm"] for p in ver["points"]],
            [p["U_mm"] for p in ver["points"]],
            ver["verdict"],
            {"tolerance_mm": tol},
        )
    lengths = (stereo or {}).get("lengths")
    if lengths and lengths.get("mpe") and lengths["pairs"] and "U_mm" in lengths["pairs"][0]:
        a, k = lengths["mpe"]["A_mm"], lengths["mpe"]["K"]
        pairs = lengths["pairs"]
        mpe = np.array([p["mpe_mm"] for p in pairs])
        dL = np.abs([p["dL_mm"] for p in pairs])
        add(
            "lengths",
            "lengths",
            f"|dL| <= MPE = {a:g} mm + L/{k:g}",
            mpe,
            dL,
            [p["U_mm"] for p in pairs],
            lengths["verdict"],
            {"max_over_mpe": float(np.max(dL / mpe)), "mpe": {"A_mm": a, "K": k}},
        )
    return out


def _robot_section(config: CellConfig, out: Path) -> dict:
    """``[robot]``: ``T_base_world`` fitted on the touch points and verified, as ``metro
    calibrate robot`` does (same code, same robot-base file), with the cell's seed, trials and
    decision rule; written to ``models/robot_base.json``. When it passes, it is exported beside
    the camera's transform (``cell.robot_base.json``): with ``cell.transform.json`` the chain
    image -> world -> base, each link verified.
    """
    from metro.frames import transform_to_dict
    from metro.io.robot_base import write_robot_base
    from metro.robot.kinematics import builtin_arms
    from metro.workflows.robot_calibration import calibrate_robot_files

    rc = config.robot
    folder = config.path.parent
    run = calibrate_robot_files(
        rc.robot_points,
        rc.reference,
        tolerance_mm=rc.tolerance_mm or config.tolerance_mm,
        rule=config.decision_rule,
        robot_sigma_mm=rc.robot_sigma_mm,
        trials=config.trials,
        seed=config.seed,
        arm=rc.arm,
        recorded=lambda p: _relative(p, folder),  # as the cell's inputs: not where it was run
    )
    cal, doc = run.calibration, run.document
    (out / "models").mkdir(parents=True, exist_ok=True)
    write_robot_base(out / "models" / "robot_base.json", doc)
    fit = cal.fit_summary()
    ppm = fit["similarity_scale_ppm"]
    ver = cal.verification.to_dict()
    if ver["verdict"] == "pass":
        write_robot_base(out / "cell.robot_base.json", doc)
        robot_export = {"file": "cell.robot_base.json", "sha256": doc["sha256"]}
    else:
        robot_export = {
            "file": None,
            "sha256": None,
            "refused": f"verdict {ver['verdict']!r}: only a passed robot-to-world transform "
            "is exported",
        }
    findings = []
    if abs(ppm) > 500.0:
        findings.append({"section": "robot", "message": next(n for n in cal.notes if "ppm" in n)})
    return {
        "arm": {
            "name": doc["arm"]["name"] if doc.get("arm") else None,
            "given": rc.arm if rc.arm in builtin_arms() else _relative(Path(rc.arm), folder),
        },
        "robot_points": _relative(rc.robot_points, folder),
        "reference": _relative(rc.reference, folder),
        "model_file": "models/robot_base.json",
        "sha256": doc["sha256"],
        "T_base_world": transform_to_dict(cal.T_base_world, "base", "world"),
        "fit": fit,
        "scale_check": {
            "similarity_scale": fit["similarity_scale"],
            "ppm": ppm,
            "note_above_ppm": 500.0,
            "statement": (
                f"similarity scale {fit['similarity_scale']:.6f} ({ppm:+.0f} ppm): "
                + (
                    "the arm's own kinematic calibration (or the CMM's) may be off"
                    if abs(ppm) > 500.0
                    else "units and the arm's own calibration agree with the CMM"
                )
            ),
        },
        "verification": ver,
        "uncertainty": cal.uncertainty,
        "notes": list(run.notes),
        "findings": findings,
        "export": robot_export,
    }


def _export(model_dict: dict, verification_dict: dict, out: Path) -> dict:
    """Export the verified plane transform for the robot runtime; none when it did not pass."""
    from metro.robot.transform import export_transform

    if verification_dict["verdict"] != "pass":
        return {
            "file": None,
            "sha256": None,
            "refused": f"verdict {verification_dict['verdict']!r}: "
            "only a passed transform is exported",
        }
    doc = export_transform(
        model_dict, verification_dict, model_sha256=sha256_file(out / "models" / "plane.json")
    )
    write_text_atomic(out / "cell.transform.json", to_json_text(doc))
    return {"file": "cell.transform.json", "sha256": doc["sha256"]}
