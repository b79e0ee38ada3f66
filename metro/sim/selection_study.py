"""Does ``auto`` certify honestly? A study on simulated plane cells near a tie between models.

Each cell is simulated (:mod:`metro.sim.plane_cell`) with a radial distortion ``k1`` where a
cubic and a quintic polynomial are close (k1 in [-0.15, -0.30]: at -0.15 the cubic wins,
at -0.30 the quintic, in between they tie), the model is chosen by a *rule*, and the chosen
model's RMS at the cell's check points (what a certificate states) is divided by its RMS on a
fresh, large, independent test set drawn from the same cell truth (its true error). An honest
procedure gives a mean ratio of 1; choosing on the check points and then certifying on them gives
less than 1 (the chosen model is partly chosen for its luck on those points).

The ratio of one cell scatters by about 1/(2 sqrt(n_check)) (4 % at 150 check points). Its mean
over cells is reported with its standard error, and also *paired* with the exact map of the
simulated camera on the same points (``ratio - truth_ratio``): the truth is chosen by no rule,
shares the check points' noise, and so removes most of the scatter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
from metro.solvers.select import select_plane_model

NEAR_TIE_K1 = (-0.15, -0.30)
NEAR_TIE_CANDIDATES = ("quadratic", "poly:3", "poly:4", "poly:5")
# Rules: how the model is chosen. Only "cross-validation" is what metro does; the others choose
# on the check points (the old, leaky rule; "check points, lowest" without the tie rule).
RULES = ("cross-validation", "check points", "check points, lowest")


@dataclass(frozen=True)
class RuleOutcome:
    """What one rule did over the cells: chosen specs and per cell ratios."""

    rule: str
    chosen: tuple[str, ...]
    ratio: np.ndarray  # check RMS / fresh RMS of the chosen model, per cell
    paired: np.ndarray  # ratio - the exact map's ratio on the same points, per cell

    def summary(self) -> dict:
        n = len(self.ratio)
        return {
            "rule": self.rule,
            "cells": n,
            "mean_ratio": float(self.ratio.mean()),
            "mean_ratio_se": float(self.ratio.std(ddof=1) / np.sqrt(n)),
            "paired_bias": float(self.paired.mean()),
            "paired_bias_se": float(self.paired.std(ddof=1) / np.sqrt(n)),
            "chosen": {s: self.chosen.count(s) for s in sorted(set(self.chosen))},
        }


def _rms(predicted_mm: np.ndarray, reference_mm: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((predicted_mm - reference_mm[:, :2]) ** 2, axis=1))))


def _check_over_fresh(apply, check, fresh) -> float:
    """RMS of a map (image px -> plane mm) at the check points over its RMS at the fresh ones."""
    return _rms(apply(check.image_px), check.world_cmm_mm) / _rms(
        apply(fresh.image_px), fresh.world_cmm_mm
    )


def near_tie_study(
    n_cells: int,
    seed: int = 0,
    n_check: int = 150,
    n_fresh: int = 5000,
    rules: Sequence[str] = RULES,
    candidates: Sequence[str] = NEAR_TIE_CANDIDATES,
    k1_range: tuple[float, float] = NEAR_TIE_K1,
) -> dict[str, RuleOutcome]:
    """Simulate ``n_cells`` cells near a tie and judge each rule's certified check RMS.

    Parameters
    ----------
    n_cells : int
        Cells; cell ``i`` has seed ``seed + i`` and ``k1`` evenly spaced over ``k1_range``.
    n_check, n_fresh : int
        Check points per cell; points of the fresh test set per cell.
    rules : sequence of str
        From :data:`RULES`.

    Returns
    -------
    dict of rule -> RuleOutcome
    """
    unknown = set(rules) - set(RULES)
    if unknown:
        raise ValueError(f"unknown rule(s) {sorted(unknown)}; expected some of {RULES}")
    base = PlaneCellSpec(n_check=n_check)
    k1s = np.linspace(*k1_range, n_cells) if n_cells > 1 else np.array([k1_range[0]])
    chosen = {r: [] for r in rules}
    ratio = {r: [] for r in rules}
    paired = {r: [] for r in rules}
    for i, k1 in enumerate(k1s):
        spec = replace(base, distortion=(float(k1), *base.distortion[1:]))
        rng = np.random.default_rng(seed + i)
        cell = simulate_plane_cell(spec, rng)
        fresh = cell.fresh_points(n_fresh, rng)
        control = (cell.control.image_px, cell.control.world_cmm_mm[:, :2])
        check = (cell.check.image_px, cell.check.world_cmm_mm[:, :2])

        truth_ratio = _check_over_fresh(cell.camera.backproject_to_plane, cell.check, fresh)
        for rule in rules:
            if rule == "cross-validation":
                sel = select_plane_model(
                    *control, candidates=candidates, rng=np.random.default_rng(seed + i)
                )
            else:
                sel = select_plane_model(
                    *control,
                    *check,
                    candidates=candidates,
                    tie_se=0.0 if rule.endswith("lowest") else 1.0,
                )
            r = _check_over_fresh(sel.model.apply, cell.check, fresh)
            chosen[rule].append(sel.best.spec)
            ratio[rule].append(r)
            paired[rule].append(r - truth_ratio)
    return {
        r: RuleOutcome(r, tuple(chosen[r]), np.array(ratio[r]), np.array(paired[r])) for r in rules
    }
