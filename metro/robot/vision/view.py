"""How one camera sees the work plane, taken from a verified transform.

Everything the pick runtime measures is measured on the plane in mm: an image outline is mapped
through the transform first (image px -> plane mm, the plane being the transform's world x, y at
z = 0). A part's outline is seen at its height, not on the plane. When the transform carries a
camera (the ``camera`` and ``tsai`` plane models, a DLT camera), the camera centre ``C`` is known
in the plane frame, and a point at height ``z`` above the plane that maps to ``p`` on the plane
lies over

    q = N + (p - N) (H - z) / H,        N = (C_x, C_y), H = C_z,

the central projection from ``C`` undone (exact for any camera orientation). With a 2-D
transform (a polynomial, a homography) no such centre exists: the outline is taken on the plane
and the output says so, with a bound on the parallax.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from metro.errors import InputError

if TYPE_CHECKING:
    from metro.robot.transform import VerifiedTransform

__all__ = ["PlaneView", "camera_centre_from_homography"]

#: With a 2-D transform the camera's distance is unknown. The parallax bound assumes the camera
#: is at least as far from the plane as the field of view is wide along its diagonal (a lens of
#: at most about 53 degrees diagonal view), centred over the image centre.
PARALLAX_ASSUMPTION = (
    "2-D transform, no camera model: outlines are taken on the plane (no height correction); "
    "parallax bound assumes the camera is over the image centre at a distance of at least the "
    "field's diagonal"
)


TABLE_STEP_PX = 8
#: :meth:`PlaneView.lookup` of this many points or fewer in plain Python floats (the same
#: arithmetic on float64 points, each IEEE operation rounded alike: the same to the bit; a few
#: points' numpy passes cost more than the points).
SCALAR_LOOKUP_MAX = 4


def camera_centre_from_homography(homography: np.ndarray, plane_point_mm: ArrayLike) -> np.ndarray:
    """Camera centre (3,) mm in the plane frame from a homography normalised image -> plane mm.

    ``H^-1 ~ [r1 r2 t]`` (Zhang 2000, section 3.1): the scale makes ``r1``, ``r2`` unit vectors,
    its sign puts the plane in front of the camera, and the camera centre is ``-R^T t``. The z
    of the result is the camera's height over the plane, with the sign of the plane frame's
    ``z = x cross y``.
    """
    M = np.linalg.inv(np.asarray(homography, dtype=np.float64))
    scale = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
    x, y = np.asarray(plane_point_mm, dtype=np.float64)[:2]
    if (M @ [x, y, 1.0])[2] * scale < 0:  # the plane must be in front of the camera (depth > 0)
        scale = -scale
    r1, r2, t = M[:, 0] * scale, M[:, 1] * scale, M[:, 2] * scale
    u, _, vt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
    R = u @ vt  # the nearest rotation: a fitted homography is a rotation only up to noise
    return -R.T @ t


@dataclass(frozen=True, eq=False)
class PlaneView:
    """One camera's view of the work plane.

    Parameters
    ----------
    to_plane : callable
        Image px (n, 2) -> plane mm (n, 2) at z = 0.
    centre_mm : ndarray, shape (3,), or None
        The camera centre in the plane frame, mm, z toward the camera positive (heights are
        measured that way); None for a 2-D transform.
    model_spec : str
        The transform's model (``camera``, ``poly:3``, ``dlt_camera``...).
    image_size : (int, int) or None
        (width, height) px the transform was made for, when it records it.
    """

    to_plane: Callable[[np.ndarray], np.ndarray]
    centre_mm: np.ndarray | None
    model_spec: str
    image_size: tuple[int, int] | None = None
    up: float = 1.0
    _table: dict = field(default_factory=dict, repr=False)

    def lookup(self, image_px: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
        """:meth:`to_plane` by bilinear interpolation in a table of it every ``TABLE_STEP_PX``.

        The map is smooth (a lens and a homography): on the demo cell the table is within
        0.0003 mm of the exact map everywhere, and a frame's outlines are mapped in a few ms
        instead of undistorting every point. Built once per image size.
        """
        step = TABLE_STEP_PX
        table, tx, ty = self.tables(image_size)
        rows, cols = table.shape[:2]
        if len(image_px) <= SCALAR_LOOKUP_MAX and image_px.dtype == np.float64:
            return _lookup_scalar(table, image_px, step, rows, cols)
        fx = image_px[:, 0] / step + 1.0
        fy = image_px[:, 1] / step + 1.0
        ix = np.minimum(np.maximum(fx.astype(np.intp), 0), cols - 2)
        iy = np.minimum(np.maximum(fy.astype(np.intp), 0), rows - 2)
        ax, ay = fx - ix, fy - iy
        bx, by = 1 - ax, 1 - ay
        at = iy * cols + ix  # the four corners by their flat index: one gather each
        below = at + cols
        out = np.empty((len(image_px), 2))
        for k, t in enumerate((tx.ravel(), ty.ravel())):
            top = t.take(at) * bx + t.take(at + 1) * ax
            bottom = t.take(below) * bx + t.take(below + 1) * ax
            out[:, k] = top * by + bottom * ay
        return out

    def tables(self, image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`lookup`'s table (rows, cols, 2) mm of the plane point every ``TABLE_STEP_PX``
        from (-step, -step) px, and its x and y apart (rows, cols), each contiguous (a gather
        from each is a third of the time); built once per image size (w, h)."""
        tables = self._table.get(tuple(image_size))
        if tables is None:
            step = TABLE_STEP_PX
            w, h = image_size
            gx = np.arange(-step, w + 2 * step, step, dtype=np.float64)
            gy = np.arange(-step, h + 2 * step, step, dtype=np.float64)
            grid = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
            table = self.to_plane(grid).reshape(len(gy), len(gx), 2)
            tables = table, np.ascontiguousarray(table[..., 0]), np.ascontiguousarray(table[..., 1])
            self._table[tuple(image_size)] = tables
        return tables

    @property
    def has_camera(self) -> bool:
        return self.centre_mm is not None

    @property
    def nadir_mm(self) -> np.ndarray:
        """The point of the plane under the camera centre (2,), mm."""
        return self.centre_mm[:2]

    @property
    def height_mm(self) -> float:
        """The camera centre's height over the plane, mm."""
        return float(self.centre_mm[2])

    def plane_to_footprint(self, plane_mm: np.ndarray, z_mm: ArrayLike) -> np.ndarray:
        """Points seen at ``plane_mm`` (n, 2) lying at height ``z_mm`` -> their footprint (n, 2)."""
        n = self.nadir_mm
        return (
            n + (plane_mm - n) * ((self.height_mm - np.asarray(z_mm)) / self.height_mm)[..., None]
        )

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """3-D points (n, 3) mm, plane frame (z up) -> where the camera sees them on the plane."""
        n = self.nadir_mm
        scale = self.height_mm / (self.height_mm - points_mm[:, 2])
        return n + (points_mm[:, :2] - n) * scale[:, None]

    def parallax_bound_mm(
        self, plane_mm: np.ndarray, height_mm: float, field_mm: tuple[np.ndarray, float]
    ) -> float:
        """Upper bound (mm) of the parallax at ``plane_mm`` for a part ``height_mm`` tall.

        Exact with a camera; with a 2-D transform, under :data:`PARALLAX_ASSUMPTION` (``field_mm``
        is (centre (2,), diagonal length) of the field on the plane).
        """
        if self.has_camera:
            r = float(np.linalg.norm(plane_mm - self.nadir_mm))
            return r * height_mm / self.height_mm
        centre, diagonal = field_mm
        r = float(np.linalg.norm(plane_mm - centre))
        return r * height_mm / max(diagonal - height_mm, 1e-9)

    # ---- construction ---------------------------------------------------------------------
    @classmethod
    def from_transform(cls, vt: VerifiedTransform) -> PlaneView:
        """The view of a :class:`~metro.robot.transform.VerifiedTransform` (image -> plane)."""
        from metro.solvers.camera_plane import CameraPlaneModel
        from metro.solvers.dlt import DLTCamera
        from metro.solvers.plane import PlaneModel
        from metro.solvers.tsai_plane import TsaiPlaneModel

        model = vt.model
        spec = str(vt.document.get("model", {}).get("spec") or getattr(model, "kind", "?"))
        region = vt.document.get("validity_region") or {}
        box = region.get("bounding_box") or {}
        mid = (np.asarray(box["min"]) + np.asarray(box["max"])) / 2 if box else np.zeros(2)
        if isinstance(model, DLTCamera):
            size = tuple(int(v) for v in model.image_size)
            return cls(_dlt_to_plane(model), model.centre_mm, "dlt_camera", size)
        if not isinstance(model, PlaneModel):
            raise InputError(
                f"a {type(model).__name__} transform does not map the image to the work plane",
                path=vt.path,
            )
        if isinstance(model, CameraPlaneModel):
            centre = camera_centre_from_homography(model.homography, mid[:2])
        elif isinstance(model, TsaiPlaneModel):
            centre = _centre_from_rays(model.tsai.image_to_world, model.offset_mm, mid[:2], model)
        else:
            return cls(model.apply, None, spec)
        up = 1.0 if centre[2] > 0 else -1.0
        if up < 0:  # a left-handed plane frame: heights toward the camera are negative z
            centre = centre * [1.0, 1.0, -1.0]
        return cls(model.apply, centre, spec, None, up)


def _dlt_to_plane(camera) -> Callable[[np.ndarray], np.ndarray]:
    R, t = camera.Rt
    intrinsics = camera.intrinsics
    centre = camera.centre_mm

    def to_plane(image_px: np.ndarray) -> np.ndarray:
        xy = intrinsics.undistort(image_px)  # ideal normalised (x/z, y/z): K and lens undone
        rays = np.column_stack([xy, np.ones(len(xy))]) @ R  # R^T ray
        lam = -centre[2] / rays[:, 2]
        return centre[:2] + lam[:, None] * rays[:, :2]

    return to_plane


def _centre_from_rays(image_to_world, offset_mm, mid_mm, model) -> np.ndarray:
    """Camera centre from where the lines of sight of a few pixels meet (least squares)."""
    from metro.robot.transform import _sample_inputs_px

    px = _sample_inputs_px(model, np.asarray([mid_mm + d for d in ((0, 0), (50, 0), (0, 50))]))
    a = image_to_world(px, 0.0)
    b = image_to_world(px, 50.0)
    d = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for p, u in zip(a, d, strict=True):
        P = np.eye(3) - np.outer(u, u)
        A += P
        rhs += P @ p
    centre = np.linalg.solve(A, rhs)
    return centre - np.array([*np.asarray(offset_mm, dtype=float), 0.0])


def _lookup_scalar(table: np.ndarray, image_px: np.ndarray, step: int, rows: int, cols: int):
    """:meth:`PlaneView.lookup`'s bilinear interpolation of a few points, one at a time."""
    out = []
    for u, v in image_px.tolist():
        fx, fy = u / step + 1.0, v / step + 1.0
        ix, iy = min(max(int(fx), 0), cols - 2), min(max(int(fy), 0), rows - 2)
        ax, ay = fx - ix, fy - iy
        (c00, c01), (c10, c11) = table[iy : iy + 2, ix : ix + 2].tolist()
        out.append(
            [
                (c00[k] * (1 - ax) + c01[k] * ax) * (1 - ay)
                + (c10[k] * (1 - ax) + c11[k] * ax) * ay
                for k in (0, 1)
            ]
        )
    return np.array(out, dtype=np.float64).reshape(-1, 2)
