"""Rendering a simulated parts scene (issue 11 section 3), against rendering a calibration board.

A 1920x1080 frame through the demo cell's distorted camera with 30 parts at random poses, per
lighting, against ``render_board`` of a 9x6 board at the same size (supersample 2, as the demo
renders its calibration views), in the same run: the scene is ray cast only where parts and
their shadows are, the board at every pixel. Then a back-lit and a diffuse exposure of one
placement (``render_lit_scenes``, the ray casts shared) against the two rendered apart.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from bench.timing import best_of
from metro.boards.geometry import parse_board
from metro.robot.parts import default_parts
from metro.sim.parts_scene import LIGHTINGS, demo_camera, render_lit_scenes, render_parts_scene
from metro.sim.render import render_board


def main() -> None:
    camera = demo_camera()
    catalogue = default_parts()
    board = parse_board("chessboard:9x6:30")
    pose = RigidTransform.from_components([-120.0, -75.0, 700.0], Rotation.identity())
    render_parts_scene(catalogue, 3, camera, np.random.default_rng(0))  # the camera's ray grid

    def board_frame():
        render_board(
            board,
            camera.camera_matrix,
            camera.distortion,
            camera.image_size,
            pose,
            np.random.default_rng(0),
            supersample=2,
        )

    t_board = best_of(board_frame, 3)
    print(f"render_board 9x6 at 1920x1080, supersample 2: {t_board * 1e3:.0f} ms")
    print(f"{'lighting':>9} {'30 parts [ms]':>14} {'/ board':>8} {'CPU [ms]':>9}")
    for lighting in LIGHTINGS:

        def scene(lighting=lighting):
            render_parts_scene(catalogue, 30, camera, np.random.default_rng(1), lighting)

        t = best_of(scene, 2)
        cpu = time.process_time()
        scene()
        cpu = time.process_time() - cpu  # this process's own time: less hurt by a busy machine
        print(f"{lighting:>9} {t * 1e3:>14.0f} {t / t_board:>7.2f}x {cpu * 1e3:>9.0f}")

    # a back-lit and a diffuse exposure of one placement (metro pick --colour): the ray casts
    # shared, against the two scenes rendered apart
    def pair():
        render_lit_scenes(catalogue, 30, camera, np.random.default_rng(1), ("back", "diffuse"))

    def apart():
        for lighting in ("back", "diffuse"):
            render_parts_scene(catalogue, 30, camera, np.random.default_rng(1), lighting)

    t_pair, t_apart = best_of(pair, 2), best_of(apart, 2)
    print(
        f"back + diffuse of one placement: {t_pair * 1e3:.0f} ms as a pair, "
        f"{t_apart * 1e3:.0f} ms apart ({t_pair / t_apart:.2f}x)"
    )


if __name__ == "__main__":
    main()
