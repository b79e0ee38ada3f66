"""Monte Carlo uncertainty: 2000 trials of a plane fit, against one plain fit in the same run.

Polynomial, affine, homography and camera models run all trials at once (vectorised); the
linear (similarity) model refits trial by trial.
"""

from __future__ import annotations

import time

import numpy as np

from metro.metrology.uncertainty import monte_carlo
from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
from metro.solvers.plane import plane_fitter


def main() -> None:
    cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(0))
    ctrl, plane = cell.control.image_px, cell.control.world_cmm_mm[:, :2]
    gx, gy = np.meshgrid(np.linspace(250, 1650, 30), np.linspace(150, 1050, 20))
    points = np.vstack([cell.check.image_px, np.column_stack([gx.ravel(), gy.ravel()])])
    print(f"Monte Carlo, 2000 trials, {len(ctrl)} control points, {len(points)} mapped points")
    print(f"{'model':>10} {'one fit [ms]':>13} {'2000 trials [s]':>16} {'ratio':>8}")
    for spec in ("linear", "quadratic", "poly:3", "homography"):
        fit = plane_fitter(spec)
        t0 = time.perf_counter()
        for _ in range(20):
            fit(ctrl, plane).apply(points)
        one = (time.perf_counter() - t0) / 20
        t0 = time.perf_counter()
        monte_carlo(fit, ctrl, plane, 0.05, 0.02, points, np.random.default_rng(1), trials=2000)
        mc = time.perf_counter() - t0
        print(f"{spec:>10} {one * 1e3:>13.2f} {mc:>16.2f} {mc / one:>7.0f}x")


if __name__ == "__main__":
    main()
