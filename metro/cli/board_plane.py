"""Inputs of ``metro calibrate plane --board SPEC --image IMG [--camera CAMERA.json]``."""

from __future__ import annotations

from pathlib import Path


def plane_inputs_from_board(spec: str, image: Path, reference: Path | None):
    """Detect the board in one image: (image PointSet, reference PointSet in the board frame)."""
    from metro.cli.board import detect_images, load_board
    from metro.points import PointSet

    board = load_board(spec, reference)
    (det,), _ = detect_images(board, [image])
    image_set = PointSet(ids=det.ids, xyz=det.image_px, source=str(image))
    ref = PointSet(
        ids=board.ids,
        xyz=board.points_mm,
        roles=("control",) * board.n_points,
        source=str(reference) if reference else board.spec,
    )
    return image_set, ref


def plane_candidates(model: str, camera: Path | None):
    """The model argument for ``calibrate_plane`` and its candidates (None: the defaults).

    ``camera`` fits only the camera plane model; ``auto`` with a camera adds it to the
    default candidates, so it competes on the same held-out scores.
    """
    if camera is None:
        return model, None
    from metro.errors import InputError
    from metro.io.model_json import load_model
    from metro.solvers.camera import CameraModel
    from metro.solvers.camera_plane import camera_plane_fitter
    from metro.solvers.select import DEFAULT_PLANE_CANDIDATES

    cam = load_model(camera)
    if not isinstance(cam, CameraModel):
        raise InputError(f"is a {type(cam).__name__} file, not a camera model", path=camera)
    fitter = ("camera", camera_plane_fitter(cam.camera_matrix, cam.distortion))
    if model == "camera":
        return "camera", (fitter,)
    if model == "auto":
        return "auto", (*DEFAULT_PLANE_CANDIDATES, fitter)
    return model, None
