"""Rendering calibration-board views (``metro.sim.render.render_board``), as ``metro simulate``
and ``metro demo`` render them: the 11x8 chessboard at 1920x1080 through the demo camera,
supersample 2, eight views of one camera.

The baseline, in the same run, is the renderer casting every ray and sampling every pixel (the
sheet's window and box widened to the whole image: what it did before it sampled only the
sheet, and before the lens' rays were cast once for all views). The images are the same, bit
for bit (checked here too).
"""

from __future__ import annotations

import time

import numpy as np

import metro.sim.render as render
from metro.boards.geometry import parse_board
from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
from metro.workflows.demo import DEMO_BOARD
from metro.workflows.simulate import CALIBRATION_POSES


def main() -> None:
    from scipy.spatial.transform import RigidTransform, Rotation

    camera = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(0)).camera
    board = parse_board(DEMO_BOARD)
    half = board.points_mm.max(axis=0) / 2
    centre = np.array([175.0, 112.5, 0.0])
    poses = []
    for ax, ay, az, dx, dy, dz in CALIBRATION_POSES:
        R = Rotation.from_euler("z", az) * Rotation.from_euler("xy", [ax, ay])
        R = R * Rotation.from_euler("x", np.pi)
        poses.append(RigidTransform.from_components(centre + [dx, dy, dz] - R.apply(half), R))

    def views(whole: bool):
        margin = render.BOX_MARGIN_PX
        if whole:
            render.BOX_MARGIN_PX = 10**6  # every pixel sampled, every ray cast
        try:
            rays = (
                None
                if whole
                else render.pixel_rays(camera.camera_matrix, camera.distortion, camera.image_size)
            )
            return [
                render.render_board_seen_by(
                    board, camera, pose, np.random.default_rng(k), supersample=2, rays=rays
                ).image
                for k, pose in enumerate(poses)
            ]
        finally:
            render.BOX_MARGIN_PX = margin

    same = all(np.array_equal(a, b) for a, b in zip(views(True), views(False), strict=True))
    wall = {True: [], False: []}
    cpu = {True: [], False: []}
    for _ in range(3):  # alternated, each timed by the wall and by this process's CPU
        for whole in (True, False):
            t0, c0 = time.perf_counter(), time.process_time()
            views(whole)
            wall[whole].append(time.perf_counter() - t0)
            cpu[whole].append(time.process_time() - c0)
    print(f"{len(poses)} views of {DEMO_BOARD} at {camera.image_size[0]}x{camera.image_size[1]}, "
          f"supersample 2; the same images: {same}")  # fmt: skip
    print(f"{'renderer':>27} {'wall best [s]':>14} {'CPU best [s]':>13} {'ratio (CPU)':>12}")
    for name, whole in (("every ray, every pixel", True), ("rays once, the sheet only", False)):
        ratio = min(cpu[whole]) / min(cpu[True])
        print(f"{name:>27} {min(wall[whole]):>14.2f} {min(cpu[whole]):>13.2f} {ratio:>11.2f}x")


if __name__ == "__main__":
    main()
