"""Robot-to-world calibration: ``T_base_world`` fitted on touch points, verified on held-out ones.

The robot's TCP, a pointed tool, is jogged to artefact points measured on the CMM; the
controller's TCP positions (base frame, mm) and the CMM coordinates (world frame, mm) of the same
ids give the rigid transform between the frames. It is fitted on the ``control`` points only,
by least squares (the SVD solution of Kabsch 1976 / Umeyama 1991), and judged at the ``check``
points: each check point's TCP position mapped into the world frame, minus its CMM coordinates,
is its deviation (per axis and radial, mm), judged against a tolerance by metro's decision
rules. A similarity fit (rigid plus one scale) is reported beside it as a check: a scale far
from 1 means mixed units, a few hundred ppm an arm whose own kinematic calibration is off.

Uncertainty: JCGM 101 Monte Carlo. Each trial perturbs the robot's TCP positions by its
repeatability (per axis, standard) and the CMM coordinates by their ``u_x, u_y, u_z``, refits the
transform on the control points and maps the check points; the covariance over trials, plus the
CMM's own at the check point, is the deviation's, and U its worst direction times the 3-D
coverage factor at 95 %.

No I/O, no global state: pass a ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import RigidTransform, Rotation

from metro.errors import DegenerateInputError, InputError
from metro.metrology.deviation import Verification, verify_points
from metro.metrology.uncertainty import (
    COVERAGE_PROBABILITY,
    coverage_factor,
    deviation_covariance,
    expanded_uncertainty,
)
from metro.points import PointSet, as_points

#: Control points whose spread across their line is below this fraction of their extent are
#: collinear: the rotation about that line is not determined.
COLLINEAR_RTOL = 1e-6
#: Below this (second / first singular value ratio of the spread) the points lie in a plane.
COPLANAR_RTOL = 1e-3
#: A fitted scale outside this range is a unit mix-up, not a calibration.
SCALE_RANGE = (0.5, 2.0)
#: A scale further than this from 1 (ppm) gets a note: the arm's own calibration may be off.
SCALE_NOTE_PPM = 500.0


@dataclass(frozen=True)
class Procrustes:
    """The least-squares rigid fit ``dst ~ R src + t``, the similarity's scale, and what the
    SVD says about the points."""

    rotation: np.ndarray  # (3, 3), proper (det +1)
    translation: np.ndarray  # (3,), of the rigid fit
    scale: float  # the similarity fit's scale s (dst ~ s R src + t'); 1 without with_scale
    mirrored: bool  # the best orthogonal fit is a reflection, clearly better than any rotation
    sse_rotation: float  # sum of squared residuals of the best rotation, mm^2
    sse_reflection: float  # ... of the best orthogonal map with det -1
    spread_sv: np.ndarray  # singular values of the centred source points (3,)


def procrustes(src: ArrayLike, dst: ArrayLike, with_scale: bool = False) -> Procrustes:
    """Least-squares rotation and translation taking ``src`` onto ``dst`` (Kabsch, Umeyama).

    Parameters
    ----------
    src, dst : array_like, shape (n, 3)
        Corresponding points, mm (rows matched).
    with_scale : bool
        Also compute the scale of the least-squares similarity (Umeyama): same rotation, the
        scale reported beside the rigid fit.

    Notes
    -----
    With centred points and ``H = src_c^T dst_c = U S V^T``, the best orthogonal map is
    ``V U^T``; when its determinant is -1 the best *rotation* flips the last singular vector
    (``V diag(1, 1, -1) U^T``) and leaves ``4 s_3`` more squared residual than the reflection.
    For points in a plane s_3 is about the noise and the flip is the right answer; when the
    rotation leaves more than four times the reflection's residual the data are a mirror image
    (a left-handed frame, an axis flipped, or ids mismatched) and ``mirrored`` is set.

    References
    ----------
    W. Kabsch, Acta Cryst. A32 (1976) 922. S. Umeyama, IEEE PAMI 13 (1991) 376.
    """
    src = as_points(src, 3, "src", "mm", min_count=3)
    dst = as_points(dst, 3, "dst", "mm", min_count=3)
    if len(src) != len(dst):
        raise InputError(f"{len(src)} source and {len(dst)} destination points")
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - cs, dst - cd
    U, S, Vt = np.linalg.svd(xs.T @ xd)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    D = np.diag([1.0, 1.0, d])
    R = Vt.T @ D @ U.T
    total = float(np.sum(xs**2) + np.sum(xd**2))
    sse_rotation = max(total - 2 * float(S[0] + S[1] + d * S[2]), 0.0)
    # the orthogonal map of the other determinant (for d = -1 the best one, a reflection)
    sse_reflection = max(total - 2 * float(S[0] + S[1] - d * S[2]), 0.0)
    floor = (1e-9 * max(1.0, float(np.abs(dst).max()))) ** 2 * len(src)
    mirrored = bool(d < 0 and sse_rotation > 4 * sse_reflection + floor)
    scale = 1.0
    if with_scale:
        var = float(np.sum(xs**2))
        scale = float((S[0] + S[1] + d * S[2]) / var) if var > 0 else 1.0
    t = cd - R @ cs  # the rigid fit's: the scale is a diagnostic, not part of the model
    spread = np.linalg.svd(xs, compute_uv=False)
    return Procrustes(R, t, scale, mirrored, sse_rotation, sse_reflection, spread)


def batched_rigid(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kabsch for every trial at once: src, dst (T, n, 3) -> R (T, 3, 3), t (T, 3)."""
    cs, cd = src.mean(axis=1), dst.mean(axis=1)
    H = np.einsum("tni,tnj->tij", src - cs[:, None], dst - cd[:, None])
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)
    d = np.sign(np.linalg.det(V @ Ut))
    D = np.zeros((len(src), 3, 3))
    D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = 1.0, 1.0, np.where(d == 0, 1.0, d)
    R = V @ D @ Ut
    return R, cd - np.einsum("tij,tj->ti", R, cs)


@dataclass(frozen=True, eq=False)
class RobotCalibration:
    """``T_base_world`` fitted on control touch points, its check and its uncertainty.

    Attributes
    ----------
    T_base_world : RigidTransform
        World (CMM) mm -> robot base mm: ``p_base = T_base_world.apply(p_world)``.
    control_ids : tuple of str
        The points it was fitted on.
    residuals_mm : ndarray, shape (n_control,)
        Radial residual of each control point after the fit (world frame), mm.
    scale : float
        The similarity fit's scale (a check of units and of the arm's own calibration).
    coplanar : bool
        The control points lie in a plane (a mirrored frame cannot be told from them).
    verification : Verification
        At the check points: the TCP mapped to world minus the CMM coordinates, mm.
    uncertainty : dict
        Monte Carlo summary (trials, sigma used, k, translation / rotation standard deviation).
    notes : tuple of str
        What the user should know (a scale off 1, coplanar points, the sigma estimated).
    """

    T_base_world: RigidTransform
    control_ids: tuple[str, ...]
    residuals_mm: np.ndarray
    scale: float
    coplanar: bool
    verification: Verification
    uncertainty: dict
    notes: tuple[str, ...]

    @property
    def T_world_base(self) -> RigidTransform:
        return self.T_base_world.inv()

    def fit_summary(self) -> dict:
        rms = float(np.sqrt(np.mean(self.residuals_mm**2)))
        worst = int(np.argmax(self.residuals_mm))
        return {
            "method": (
                "rigid least squares (Kabsch/Umeyama SVD) on the control points only; "
                "check points held out"
            ),
            "n_control": len(self.control_ids),
            "control_ids": list(self.control_ids),
            "residual_rms_mm": rms,
            "residual_max_mm": float(self.residuals_mm[worst]),
            "worst_id": self.control_ids[worst],
            "similarity_scale": self.scale,
            "similarity_scale_ppm": (self.scale - 1.0) * 1e6,
            "coplanar": self.coplanar,
        }


def match_touch_points(
    robot: PointSet, reference: PointSet
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, tuple[str, ...], np.ndarray]:
    """Pair the robot's TCP points with the CMM points by id.

    Returns ``(ids, base_mm, world_mm, roles, world_sigma_mm)`` in the robot file's order. Roles
    come from the reference file; a ``role`` column in the robot file must agree with them.

    Raises
    ------
    InputError
        A robot id missing from the reference (a mislabelled touch), or a role that disagrees.
    """
    if robot.dim != 3:
        raise InputError(
            f"robot points must be x, y, z, got {robot.dim} columns", path=robot.source
        )
    index = reference.index()
    missing = [pid for pid in robot.ids if pid not in index]
    if missing:
        shown = ", ".join(repr(m) for m in missing[:5]) + (" ..." if len(missing) > 5 else "")
        raise InputError(
            f"{len(missing)} robot point id(s) are not in the reference file "
            f"{reference.source}: {shown} (the ids of both files must match)",
            path=robot.source,
        )
    rows = [index[pid] for pid in robot.ids]
    ref_roles = reference.roles or ("control",) * len(reference)
    roles = tuple(ref_roles[r] for r in rows)
    if robot.roles is not None:
        for pid, mine, theirs in zip(robot.ids, robot.roles, roles, strict=True):
            if mine != theirs:
                raise InputError(
                    f"point {pid!r} has role {mine!r} here but {theirs!r} in the reference "
                    f"file {reference.source} (roles are taken from the reference)",
                    path=robot.source,
                )
    sigma = np.zeros((len(rows), 3)) if reference.sigma is None else reference.sigma[rows]
    return robot.ids, robot.xyz, reference.xyz[rows], roles, sigma


def calibrate_robot(
    robot: PointSet,
    reference: PointSet,
    rng: np.random.Generator,
    tolerance_mm: float | None = None,
    rule: str = "simple",
    robot_sigma_mm: float | None = None,
    trials: int = 2000,
    context: dict | None = None,
) -> RobotCalibration:
    """Fit ``T_base_world`` on the control touch points; verify it on the check points.

    Parameters
    ----------
    robot : PointSet
        The controller's TCP positions, base frame, mm (ids of the reference's points).
    reference : PointSet
        The CMM points, world frame, mm, with roles (``control`` / ``check``) and optionally
        their standard uncertainties.
    rng : numpy.random.Generator
        The Monte Carlo's draws.
    tolerance_mm : float, optional
        Radial tolerance at the check points; None: not judged.
    rule : str
        ``simple`` or ``guard-banded`` (the latter uses the Monte Carlo's U).
    robot_sigma_mm : float, optional
        The TCP positions' standard uncertainty per axis (the arm's repeatability); default:
        estimated from the control residuals (less the CMM's part).
    trials : int
        Monte Carlo trials.

    Raises
    ------
    InputError, DegenerateInputError
        Mismatched ids, fewer than 3 non-collinear control points, no check point, a mirrored
        fit, a scale that says the units are mixed.
    """
    ids, base, world, roles, world_sigma = match_touch_points(robot, reference)
    control = np.array([r == "control" for r in roles])
    check = np.array([r == "check" for r in roles])
    control_ids = tuple(np.array(ids, dtype=object)[control])
    where = robot.source
    if control.sum() < 3:
        raise DegenerateInputError(
            f"{int(control.sum())} control point(s) touched; a rigid fit needs at least 3 not on "
            "one line",
            path=where,
        )
    if not check.any():
        raise InputError(
            "no check point touched: mark some reference points 'check' and touch them too, so "
            "the transform is verified on points it was not fitted on",
            path=where,
        )
    fit = procrustes(base[control], world[control], with_scale=True)
    extent = float(fit.spread_sv[0])
    if not fit.spread_sv[1] > COLLINEAR_RTOL * max(extent, 1.0):
        raise DegenerateInputError(
            f"the {int(control.sum())} control points lie on one line (spread across it "
            f"{fit.spread_sv[1]:.2g} mm): the rotation about that line is not determined; touch "
            "points spread over an area and a height",
            path=where,
        )
    if fit.mirrored:
        raise InputError(
            "the best fit is a mirror image (determinant -1): the robot points and the CMM "
            "points are not related by a rotation — one frame is left-handed or has an axis "
            "flipped, or the ids do not match the points touched (a proper rotation leaves "
            f"{np.sqrt(fit.sse_rotation / control.sum()):.3g} mm RMS, the mirror "
            f"{np.sqrt(fit.sse_reflection / control.sum()):.3g} mm)",
            path=where,
        )
    if not SCALE_RANGE[0] <= fit.scale <= SCALE_RANGE[1]:
        hint = {1000.0: "m", 25.4: "in", 0.001: "um"}
        guess = min(hint, key=lambda k: abs(np.log(fit.scale / k)))
        raise InputError(
            f"the fitted scale between the robot and CMM points is {fit.scale:.6g}: their "
            f"units differ (the robot points look like {hint[guess]}? declare '# units: ...' "
            "in the file)",
            path=where,
        )
    T_world_base = RigidTransform.from_components(
        fit.translation, Rotation.from_matrix(fit.rotation)
    )
    residuals = np.linalg.norm(T_world_base.apply(base[control]) - world[control], axis=1)
    notes = []
    coplanar = bool(fit.spread_sv[2] < COPLANAR_RTOL * extent)
    if coplanar:
        notes.append(
            "the control points lie in a plane: the fit cannot tell a mirrored frame from a "
            "rotation, and tilts about the plane rest on its extent only; touch points at "
            "several heights"
        )
    ppm = (fit.scale - 1.0) * 1e6
    if abs(ppm) > SCALE_NOTE_PPM:
        notes.append(
            f"the similarity fit's scale is {fit.scale:.6f} ({ppm:+.0f} ppm, "
            f"{abs(ppm) * extent * 1e-6:.3f} mm over the points' extent): the arm's own "
            "kinematic calibration (or the CMM's) may be off"
        )
    n_ctrl = int(control.sum())
    if robot_sigma_mm is None:
        dof = 3 * n_ctrl - 6
        if dof <= 0:
            raise InputError(
                f"{n_ctrl} control points leave no degree of freedom to estimate the robot's "
                "repeatability: give --robot-sigma-mm or touch more control points",
                path=where,
            )
        var = float(np.sum(residuals**2)) / dof - float(np.mean(world_sigma[control] ** 2))
        robot_sigma_mm = float(np.sqrt(max(var, 0.0)))
        sigma_source = f"estimated from the control residuals ({dof} degrees of freedom)"
        notes.append(f"robot TCP sigma {robot_sigma_mm:.4f} mm per axis, {sigma_source}")
    else:
        sigma_source = "given"
    measured = T_world_base.apply(base[check])
    mc = _monte_carlo(base, world, world_sigma, control, check, robot_sigma_mm, rng, trials)
    k = coverage_factor(3)
    cov = deviation_covariance(mc["covariance_mm2"], world_sigma[check])
    U = expanded_uncertainty(cov, k)
    verification = verify_points(
        tuple(np.array(ids, dtype=object)[check]),
        measured,
        world[check],
        tolerance_mm,
        context={
            "what": "robot-to-world: check points' TCP positions mapped to world by T_world_base",
            "frame": "world",
            "held_out": True,
            **(context or {}),
        },
        rule=rule,
        expanded_uncertainty_mm=U,
    )
    uncertainty = {
        "method": "Monte Carlo (JCGM 101): TCP and CMM points perturbed, refitted per trial",
        "trials": trials,
        "robot_sigma_mm": robot_sigma_mm,
        "robot_sigma_source": sigma_source,
        "k": k,
        "coverage_probability": COVERAGE_PROBABILITY,
        "translation_std_mm": mc["translation_std_mm"].tolist(),
        "rotation_std_mrad": mc["rotation_std_mrad"].tolist(),
    }
    return RobotCalibration(
        T_base_world=T_world_base.inv(),
        control_ids=control_ids,
        residuals_mm=residuals,
        scale=fit.scale,
        coplanar=coplanar,
        verification=verification,
        uncertainty=uncertainty,
        notes=tuple(notes),
    )


def _monte_carlo(base, world, world_sigma, control, check, robot_sigma_mm, rng, trials) -> dict:
    if trials < 2:
        raise InputError(f"Monte Carlo needs at least 2 trials, got {trials}")
    n = len(base)
    base_t = base + rng.normal(0.0, robot_sigma_mm, (trials, n, 3))
    world_t = world + rng.normal(size=(trials, n, 3)) * world_sigma
    R, t = batched_rigid(base_t[:, control], world_t[:, control])
    mapped = np.einsum("tij,tnj->tni", R, base_t[:, check]) + t[:, None]
    centred = mapped - mapped.mean(axis=0)
    cov = np.einsum("tni,tnj->nij", centred, centred) / (trials - 1)
    mean_R = Rotation.from_matrix(R).mean()
    rot_dev = (Rotation.from_matrix(R) * mean_R.inv()).as_rotvec()
    return {
        "covariance_mm2": cov,
        "translation_std_mm": t.std(axis=0, ddof=1),
        "rotation_std_mrad": rot_dev.std(axis=0, ddof=1) * 1e3,
    }
