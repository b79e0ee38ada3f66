"""Model selection: fit every candidate, score each on points it did not see, pick the best.

Score = radial RMS deviation (mm) at held-out points: the ``check`` points if there are any,
else k-fold cross-validation over the control points. The winner is the *simplest* candidate
(fewest parameters) whose score is within noise of the best score: an RMS estimated from n
points has a relative standard error of about 1/sqrt(2n), so candidates within that margin of
the best cannot be told apart by these data, and the simpler one generalises more safely.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from metro.errors import ConditioningWarning, InputError, MetroError
from metro.points import as_points
from metro.solvers.plane import PlaneModel, plane_fitter

# Scores closer than this are equal: below a nanometre, differences are float round-off.
ROUNDOFF_MM = 1e-9
DEFAULT_PLANE_CANDIDATES = ("linear", "affine", "homography", "quadratic", "poly:3", "poly:4", "poly:5")


@dataclass(frozen=True, eq=False)
class Candidate:
    """One candidate model and its score at held-out points (mm)."""

    spec: str
    n_params: int | None
    score_rms_mm: float | None
    score_max_mm: float | None
    model: PlaneModel | None
    error: str | None = None

    def to_dict(self) -> dict:
        return {"spec": self.spec, "n_params": self.n_params, "score_rms_mm": self.score_rms_mm,
                "score_max_mm": self.score_max_mm, "error": self.error}


@dataclass(frozen=True, eq=False)
class Selection:
    """The outcome of :func:`select_plane_model`: the winner, why, and every candidate."""

    best: Candidate
    candidates: tuple[Candidate, ...]
    scored_on: str
    margin: float
    reason: str

    @property
    def model(self) -> PlaneModel:
        return self.best.model

    def to_dict(self) -> dict:
        return {"best": self.best.spec, "scored_on": self.scored_on, "margin": self.margin,
                "reason": self.reason, "candidates": [c.to_dict() for c in self.candidates]}


def kfold_indices(n: int, k: int, rng: np.random.Generator) -> list[np.ndarray]:
    """k disjoint test folds covering 0..n-1 (shuffled by ``rng``)."""
    return [np.sort(f) for f in np.array_split(rng.permutation(n), k)]


def _score(fit: Callable, image_px, plane_mm, check_image_px, check_plane_mm, folds):
    if check_image_px is not None:
        model = fit(image_px, plane_mm)
        r = np.linalg.norm(model.apply(check_image_px) - check_plane_mm, axis=1)
        return model, r
    residuals = np.empty(len(image_px))
    for test in folds:
        train = np.setdiff1d(np.arange(len(image_px)), test)
        fold_model = fit(image_px[train], plane_mm[train])
        residuals[test] = np.linalg.norm(fold_model.apply(image_px[test]) - plane_mm[test], axis=1)
    return fit(image_px, plane_mm), residuals


def select_plane_model(
    image_px,
    plane_mm,
    check_image_px=None,
    check_plane_mm=None,
    candidates: Sequence[str | tuple[str, Callable]] = DEFAULT_PLANE_CANDIDATES,
    k: int = 5,
    rng: np.random.Generator | None = None,
) -> Selection:
    """Fit every candidate and choose the simplest one within noise of the best.

    Parameters
    ----------
    image_px, plane_mm : array_like, shape (n, 2)
        Control points: image px and plane mm.
    check_image_px, check_plane_mm : array_like, shape (m, 2), optional
        Held-out check points; without them k-fold cross-validation over the control points
        scores the candidates.
    candidates : sequence of str or (name, fit) pairs
        Model specs (see :func:`metro.solvers.plane.plane_fitter`) or custom fitters.
    k : int
        Folds for cross-validation.
    rng : numpy.random.Generator, optional
        Shuffles the folds (default: seed 0, so the choice is reproducible).

    Raises
    ------
    InputError
        No candidate could be fitted (each candidate's reason is in the message).
    """
    image_px = as_points(image_px, 2, "image_px", "px")
    plane_mm = as_points(plane_mm, 2, "plane_mm", "mm")
    if (check_image_px is None) != (check_plane_mm is None):
        raise InputError("check points need both image px and plane mm")
    if check_image_px is not None:
        check_image_px = as_points(check_image_px, 2, "check_image_px", "px", min_count=1)
        check_plane_mm = as_points(check_plane_mm, 2, "check_plane_mm", "mm", min_count=1)
        scored_on, n_scored, folds = f"{len(check_image_px)} check points", len(check_image_px), None
    else:
        k = min(k, len(image_px))
        if k < 2:
            raise InputError("cross-validation needs at least 2 control points")
        folds = kfold_indices(len(image_px), k, rng or np.random.default_rng(0))
        scored_on, n_scored = f"{k}-fold cross-validation over {len(image_px)} control points", len(image_px)

    results = []
    for cand in candidates:
        spec, fit = (cand, plane_fitter(cand)) if isinstance(cand, str) else cand
        try:
            with warnings.catch_warnings():
                # A poorly conditioned candidate is scored like any other: held-out points judge it.
                warnings.simplefilter("ignore", ConditioningWarning)
                model, r = _score(fit, image_px, plane_mm, check_image_px, check_plane_mm, folds)
        except MetroError as exc:
            results.append(Candidate(spec, None, None, None, None, error=str(exc)))
            continue
        results.append(Candidate(spec, model.n_params, float(np.sqrt(np.mean(r**2))),
                                 float(r.max()), model))
    scored = [c for c in results if c.error is None]
    if not scored:
        raise InputError("no candidate model could be fitted: "
                         + "; ".join(f"{c.spec}: {c.error}" for c in results))
    best_rms = min(c.score_rms_mm for c in scored)
    margin = 1.0 / np.sqrt(2 * n_scored)
    within = [c for c in scored if c.score_rms_mm <= best_rms * (1 + margin) + ROUNDOFF_MM]
    best = min(within, key=lambda c: (c.n_params, c.score_rms_mm))
    lowest = min(scored, key=lambda c: c.score_rms_mm)
    if best is lowest:
        reason = (f"{best.spec} has the lowest RMS at held-out points "
                  f"({best.score_rms_mm:.4f} mm on {scored_on})")
    else:
        reason = (f"{best.spec} ({best.n_params} parameters, {best.score_rms_mm:.4f} mm) is within "
                  f"noise ({margin:.0%}) of the lowest, {lowest.spec} ({lowest.score_rms_mm:.4f} mm), "
                  f"with fewer parameters (scored on {scored_on})")
    return Selection(best=best, candidates=tuple(results), scored_on=scored_on, margin=float(margin),
                     reason=reason)
