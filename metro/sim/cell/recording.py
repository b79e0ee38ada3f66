"""A rerun recording of a physics-cell run: the arm, the parts, the bins and the picks over
simulated time (timeline ``sim_time``), in the world (CMM) frame, mm.

Entities: ``world/plate`` and ``world/bins`` (outlines, static), ``world/picks`` (where each plan
grasps, static, labelled by pick id), ``world/camera`` (the cell camera, its image: static),
``world/arm`` (the chain base - link origins - TCP, a line strip per frame), ``world/tcp`` and
``world/parts`` (the parts' centres of mass, a held one in orange) per frame. rerun is imported
here only.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from metro.sim.cell.scene import CellSpec

if TYPE_CHECKING:
    from metro.sim.cell.execute import Frame

HELD = (255, 140, 0)
PART = (90, 160, 255)


def write_recording(
    path: str | Path,
    frames: Sequence[Frame],
    spec: CellSpec,
    picks: list[dict] = (),
    image_path: str | Path | None = None,
    force: bool = False,
) -> Path:
    """Write ``frames`` (:class:`metro.sim.cell.execute.Frame`) of the cell ``spec`` as ``.rrd``.

    ``picks``: picks.json part rows (their planned ``grasp.world_mm`` are shown);
    ``image_path``: the camera's image, shown in the camera's pinhole.
    """
    import rerun as rr

    from metro.io.output import atomic_path, check_writable

    path = check_writable(path, force)
    rec = rr.RecordingStream("metro-simulate")
    with atomic_path(path, force) as tmp:
        rec.save(str(tmp))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        w, h = spec.plane_size_mm
        plate = np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0], [0, 0, 0]], dtype=float)
        rec.log("world/plate", rr.LineStrips3D([plate], colors=[(230, 230, 230)]), static=True)
        boxes = []
        for b in spec.bins:
            x, y = b.xyz_mm[0], b.xyz_mm[1]
            hx, hy = b.inner_mm[0] / 2, b.inner_mm[1] / 2
            c = [[x - hx, y - hy], [x + hx, y - hy], [x + hx, y + hy],
                 [x - hx, y + hy], [x - hx, y - hy]]  # fmt: skip
            boxes.append(np.column_stack([c, np.zeros(5)]))
        if boxes:
            labels = [b.name for b in spec.bins]
            rec.log("world/bins", rr.LineStrips3D(boxes, labels=labels), static=True)
        grasps = [(r["id"], r["grasp"]["world_mm"]) for r in picks if r.get("grasp")]
        if grasps:
            rec.log(
                "world/picks",
                rr.Points3D([g for _i, g in grasps], labels=[i for i, _g in grasps], radii=1.5),
                static=True,
            )
        if spec.camera is not None:
            cam = spec.camera
            T = cam.T_world_camera
            rec.log(
                "world/camera",
                rr.Transform3D(translation=T.translation, mat3x3=T.rotation.as_matrix()),
                static=True,
            )
            rec.log(
                "world/camera/image",
                rr.Pinhole(
                    image_from_camera=np.asarray(cam.camera_matrix, dtype=float),
                    resolution=list(cam.image_size),
                    camera_xyz=rr.ViewCoordinates.RDF,
                ),
                static=True,
            )
            if image_path is not None:
                rec.log("world/camera/image", rr.EncodedImage(path=str(image_path)), static=True)
        for f in frames:
            rec.set_time("sim_time", duration=f.time_s)
            rec.log("world/arm", rr.LineStrips3D([f.chain_mm], radii=8.0))
            rec.log("world/tcp", rr.Points3D([f.chain_mm[-1]], radii=3.0, colors=[(255, 0, 0)]))
            if len(f.parts_mm):
                colours = [HELD if k in f.held else PART for k in range(len(f.parts_mm))]
                rec.log("world/parts", rr.Points3D(f.parts_mm, radii=4.0, colors=colours))
        rec.flush()
        rec.disconnect()
    return path
