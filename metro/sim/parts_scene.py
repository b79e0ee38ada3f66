"""Simulated scenes of catalogue parts on the work plane, seen through a distorted camera, with
the truth of every part.

How a scene is made
-------------------
Parts (:mod:`metro.robot.parts`) are placed at random positions and yaws on the plate, each
resting as it really rests (a bolt on a head flat and its shank's end, its axis tilted; the
others on a face), never overlapping *in the image*: a candidate pose is drawn again when its
silhouette, grown by ``clearance_px``, meets one already placed.

Every body is a union of convex pieces: right prisms over a convex polygon or a circle (an exact
cylinder: a bolt's shank, a washer), each in its own frame (a bolt's tilted with its axis), and
spheres; with convex through holes along a prism's axis (a nut's, a washer's, a plate's). Images
are made by ray casting: each pixel's ray is the camera's own (lens distortion inverted,
:func:`camera_rays`), and is intersected exactly with those bodies, so the silhouette is that of
the 3-D body as the pinhole-plus-distortion camera sees it: a part's top is nearer the camera than
its foot, and a hole lets light through only where the ray passes both its top and bottom
openings. Pixels on a silhouette's edge are supersampled (``supersample``² rays), so edges are
anti-aliased without bias and a part's coverage (hence its centroid ``px``) is exact to the
sampling.

Lighting (:data:`LIGHTINGS`): ``back`` is a bright emissive panel under the parts (dark
silhouettes on bright, the dissertation's back light); the four front lights are the
geometries machine-vision practice (and the dissertation's §2.2.1, figures 2.12 and 2.14) sets
against it: ``diffuse`` (a dome: soft, almost shadowless), ``ring`` (a ring light round the
lens: specular highlights on every face that looks up), ``raking`` (a low-angle side light: long
shadows, lit and dark sides, a strong gradient), ``point`` (one lamp above and to one side: hard
shadows, highlights, inverse-square fall-off). Front-lit surfaces are shaded (Lambert plus
Blinn-Phong specular; metal is shiny, paint less so), shadows fall on the table (the exact
polygons of the pieces seen from each lamp, with a penumbra) and, by shadow rays, on the parts
(from their own pieces and from the parts whose shadows reach them); the background is a dark
matt table with a low-frequency texture; then the illumination gradient, vignetting, the lens'
blur, read and shot noise, 8-bit quantisation. Coloured solids are painted in their catalogue
colour (the centre of its HSV range); images are BGR, as OpenCV reads them.

Truth (:class:`PartTruth`)
--------------------------
``centre_mm``: the centre of the footprint (orthographic projection on the plane) in the world
(plane) frame; for a bolt the point on its axis halfway between the shank's end and the head's end
face, projected. ``yaw_deg`` in (-180, 180], from +x toward +y: a bolt's axis from the shank end
toward the head; a hexagon (nut, hex prism) and a triangle: from the centre toward a vertex; a
square (cube, square hole): along a side; each reduced modulo its symmetry (60, 120, 90) to
(-s/2, s/2]; a plate: its length axis from its first hole toward its last; ``None`` for circles
(washers, spheres, circular holes). ``px``: the centroid of the part's true silhouette (its
coverage, holes excluded). Random draws come only from the ``np.random.Generator`` passed in.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from metro.errors import InputError
from metro.robot.parts import Catalogue, Plate, bolt_rest_tilt

if TYPE_CHECKING:
    from metro.sim.camera import SimCamera

__all__ = [
    "FRONT_LIGHTINGS",
    "LIGHTINGS",
    "HoleTruth",
    "PartTruth",
    "PartsScene",
    "camera_rays",
    "demo_camera",
    "render_lit_scenes",
    "render_parts_scene",
    "render_stereo_parts_scene",
]

FRONT_LIGHTINGS = ("diffuse", "ring", "raking", "point")
LIGHTINGS = ("back", *FRONT_LIGHTINGS)

SYMMETRY_DEG = {"nut": 60.0, "hex_prism": 60.0, "cube": 90.0, "tri_prism": 120.0, "square": 90.0}
SYMMETRY_DEG["triangle"] = 120.0

# Surface materials: albedo (grey or from the colour), specular weight, Blinn-Phong exponent.
METAL = (0.42, 0.9, 60.0)
PAINT_SPECULAR = (0.2, 25.0)
PLATE = (0.55, 0.25, 15.0)


# --- geometry ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Shape2D:
    """A convex 2-D region: a circle (``centre``, ``radius``) or a polygon (half-planes
    ``normals @ p <= offsets`` and its ``corners``, counter-clockwise)."""

    centre: np.ndarray | None = None
    radius: float = 0.0
    normals: np.ndarray | None = None
    offsets: np.ndarray | None = None
    corners: np.ndarray | None = None

    def bound(self) -> tuple[np.ndarray, float]:
        """A circle (centre, radius) that holds the region."""
        if self.corners is None:
            return self.centre, self.radius
        centre = self.corners.mean(axis=0)
        return centre, float(np.max(np.hypot(*(self.corners - centre).T)))

    def outline(self) -> np.ndarray:
        """Points whose convex hull holds the region (for bounds), (k, 2)."""
        if self.corners is not None:
            return self.corners
        n = 48
        a = 2 * np.pi * np.arange(n) / n
        r = self.radius / math.cos(math.pi / n)  # the circumscribed polygon
        return self.centre + r * np.column_stack([np.cos(a), np.sin(a)])


def _circle(diameter: float, centre=(0.0, 0.0)) -> _Shape2D:
    return _Shape2D(centre=np.asarray(centre, dtype=float), radius=diameter / 2)


def _polygon(corners: np.ndarray) -> _Shape2D:
    edge = np.roll(corners, -1, axis=0) - corners
    n2 = np.column_stack([edge[:, 1], -edge[:, 0]])
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    return _Shape2D(normals=n2, offsets=np.einsum("ij,ij->i", n2, corners), corners=corners)


def _regular_polygon(n: int, circumradius: float, phase: float = 0.0, centre=(0.0, 0.0)):
    """A regular polygon, its first vertex at angle ``phase`` (rad) from +x."""
    a = phase + 2 * np.pi * np.arange(n) / n
    return _polygon(np.asarray(centre) + circumradius * np.column_stack([np.cos(a), np.sin(a)]))


@dataclass(frozen=True, eq=False)
class _Prism:
    """A right prism (or cylinder) over a convex 2-D ``shape`` from local z0 to z1, with convex
    through ``holes`` along its axis; its local frame maps to the world by x -> R x + t."""

    shape: _Shape2D
    z0: float
    z1: float
    holes: tuple[_Shape2D, ...] = ()
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def vertices(self) -> np.ndarray:
        ring = self.shape.outline()
        k = len(ring)
        local = np.vstack(
            [
                np.column_stack([ring, np.full(k, self.z0)]),
                np.column_stack([ring, np.full(k, self.z1)]),
            ]
        )
        return local @ self.R.T + self.t


@dataclass(frozen=True, eq=False)
class _Sphere:
    centre: np.ndarray  # (3,)
    radius: float

    @property
    def vertices(self) -> np.ndarray:
        # the corners of its bounding cube: their image bounds hold the silhouette
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        return self.centre + self.radius * corners


def _moved(piece, R: np.ndarray, t: np.ndarray):
    """``piece`` mapped by x -> R x + t."""
    if isinstance(piece, _Sphere):
        return _Sphere(R @ piece.centre + t, piece.radius)
    return _Prism(piece.shape, piece.z0, piece.z1, piece.holes, R @ piece.R, R @ piece.t + t)


def _hole_shape(shape: str, size: float, centre) -> _Shape2D:
    if shape == "circle":
        return _circle(size, centre)
    if shape == "square":
        return _regular_polygon(4, size / math.sqrt(2), math.pi / 4, centre)
    return _regular_polygon(3, size / math.sqrt(3), 0.0, centre)  # triangle, a vertex along +x


def _part_pieces(part) -> tuple[list, str]:
    """The part's pieces in its own frame (origin: footprint centre on the plane; x: its yaw
    direction; z up) and its material name."""
    if part.kind == "bolt":
        t = bolt_rest_tilt(part)
        r = part.shank_diameter / 2
        e_a = np.array([math.cos(t), 0.0, math.sin(t)])
        e_n = np.array([-math.sin(t), 0.0, math.cos(t)])
        # local (u, v, w) -> part frame: u across the axis (up; the head's flats at u = +-A/2),
        # w along the axis from the shank's end; a proper rotation.
        M = np.column_stack([e_n, [0.0, -1.0, 0.0], e_a])
        origin = np.array([-part.total_length / 2 * math.cos(t), 0.0, r * math.cos(t)])
        shank = _Prism(_circle(part.shank_diameter), 0.0, part.length, R=M, t=origin)
        # flats at u = +-A/2 (vertices at 30 + 60 k degrees): it rests on the lower one
        hexagon = _regular_polygon(6, part.head_across_flats / math.sqrt(3), math.pi / 6)
        head = _Prism(hexagon, part.length, part.total_length, R=M, t=origin)
        return [shank, head], "metal"
    if part.kind == "nut":
        hexagon = _regular_polygon(6, part.across_flats / math.sqrt(3))
        return [_Prism(hexagon, 0.0, part.thickness, (_circle(part.hole_diameter),))], "metal"
    if part.kind == "washer":
        outer, inner = _circle(part.outer_diameter), _circle(part.inner_diameter)
        return [_Prism(outer, 0.0, part.thickness, (inner,))], "metal"
    if part.kind == "solid":
        if part.shape == "sphere":
            return [_Sphere(np.array([0.0, 0.0, part.size / 2]), part.size / 2)], "paint"
        polygon = {
            "cube": lambda s: _regular_polygon(4, s / math.sqrt(2), math.pi / 4),
            "hex_prism": lambda s: _regular_polygon(6, s / math.sqrt(3)),
            "tri_prism": lambda s: _regular_polygon(3, s / math.sqrt(3)),
        }[part.shape](part.size)
        return [_Prism(polygon, 0.0, part.height)], "paint"
    if isinstance(part, Plate):
        a, b = part.length / 2, part.width / 2
        outline = _polygon(np.array([[-a, -b], [a, -b], [a, b], [-a, b]]))
        holes = tuple(
            _hole_shape(h.shape, h.size, c)
            for h, c in zip(part.holes, part.hole_centres(), strict=True)
        )
        return [_Prism(outline, 0.0, part.thickness, holes)], "plate"
    raise InputError(f"cannot render a part of kind {part.kind!r}")


def _footprint_radius(part) -> float:
    """Radius of a circle on the plane that holds the part's footprint, mm."""
    if part.kind == "bolt":
        return part.total_length / 2 + part.head_across_flats / 2
    if part.kind == "nut":
        return part.across_flats / math.sqrt(3)
    if part.kind == "washer":
        return part.outer_diameter / 2
    if part.kind == "solid":
        return part.size / 2 if part.shape == "sphere" else part.size / math.sqrt(3) * 1.0001
    return math.hypot(part.length, part.width) / 2


# --- rays -------------------------------------------------------------------------------------

_RAY_GRID_STEP = 4  # px: the undistortion map is smooth, bilinear error ~1e-4 px at this step
_ray_grids: dict = {}


def _camera_key(camera):
    K = np.asarray(camera.camera_matrix, dtype=np.float64)
    dist = np.asarray(camera.distortion, dtype=np.float64).reshape(-1)
    return K, dist, (K.tobytes(), dist.tobytes(), tuple(camera.image_size))


def _ray_grid(camera):
    """Undistorted normalised coordinates at every ``_RAY_GRID_STEP``-th pixel (memoised: it
    depends only on the intrinsics, and a scene needs it for every ray)."""
    K, dist, key = _camera_key(camera)
    grid = _ray_grids.get(key)
    if grid is None:
        width, height = camera.image_size
        s = _RAY_GRID_STEP
        us = np.arange(-2 * s, width + 2 * s + 1, s, dtype=np.float64)
        vs = np.arange(-2 * s, height + 2 * s + 1, s, dtype=np.float64)
        gu, gv = np.meshgrid(us, vs)
        pts = np.column_stack([gu.ravel(), gv.ravel()]).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        xy = cv2.undistortPointsIter(pts, K, dist, None, None, crit).reshape(len(vs), len(us), 2)
        grid = (us[0], vs[0], xy)
        if len(_ray_grids) > 8:
            _ray_grids.clear()
        _ray_grids[key] = grid
    return grid


def camera_rays(camera: SimCamera, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rays through image points (u, v) px: the camera centre (3,) and unit directions
    (n, 3), world frame. Lens distortion is inverted exactly on a 4-px grid (OpenCV's
    ``undistortPointsIter``) and interpolated bilinearly in between (error ~1e-4 px).
    """
    u0, v0, xy = _ray_grid(camera)
    s = float(_RAY_GRID_STEP)
    fu = (np.asarray(u, dtype=np.float64).ravel() - u0) / s
    fv = (np.asarray(v, dtype=np.float64).ravel() - v0) / s
    iu = np.clip(np.floor(fu).astype(np.intp), 0, xy.shape[1] - 2)
    iv = np.clip(np.floor(fv).astype(np.intp), 0, xy.shape[0] - 2)
    au, av = (fu - iu)[:, None], (fv - iv)[:, None]
    top = (1 - au) * xy[iv, iu] + au * xy[iv, iu + 1]
    bottom = (1 - au) * xy[iv + 1, iu] + au * xy[iv + 1, iu + 1]
    n = (1 - av) * top + av * bottom
    R = camera.T_world_camera.rotation.as_matrix()
    d = n @ R[:, :2].T + R[:, 2]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.asarray(camera.T_world_camera.translation, dtype=float), d


_pixel_fields: dict = {}


def _pixel_rays(camera) -> np.ndarray:
    """Unit ray directions (h, w, 3), world frame, through every pixel centre (memoised per
    camera and pose: a scene casts most of its rays through pixel centres)."""
    K, dist, key = _camera_key(camera)
    key = (*key, np.asarray(camera.T_world_camera.as_matrix()).tobytes())
    field_ = _pixel_fields.get(key)
    if field_ is None:
        width, height = camera.image_size
        gu, gv = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
        _, dirs = camera_rays(camera, gu, gv)
        field_ = dirs.reshape(height, width, 3)
        field_.flags.writeable = False
        if len(_pixel_fields) > 3:
            _pixel_fields.clear()
        _pixel_fields[key] = field_
    return field_


def _shape_interval(shape: _Shape2D, o: np.ndarray, d: np.ndarray):
    """Ray parameters (t_in, t_out) inside an infinite prism over ``shape`` (local xy of the
    rays ``o + t d``), and the outward 2-D normals where the ray enters and leaves."""
    if shape.normals is None:
        oc = o - shape.centre
        a = np.einsum("ij,ij->i", d, d)
        b = np.einsum("ij,ij->i", oc, d)
        c = np.einsum("ij,ij->i", oc, oc) - shape.radius**2
        disc = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            root = np.sqrt(disc)
            t_in, t_out = (-b - root) / a, (-b + root) / a
        parallel = a < 1e-18
        t_in = np.where(disc >= 0, t_in, np.inf)
        t_out = np.where(disc >= 0, t_out, -np.inf)
        t_in[parallel] = np.where(c[parallel] <= 0, -np.inf, np.inf)
        t_out[parallel] = np.where(c[parallel] <= 0, np.inf, -np.inf)
        with np.errstate(invalid="ignore"):
            n_in = (oc + np.where(np.isfinite(t_in), t_in, 0)[:, None] * d) / shape.radius
            n_out = (oc + np.where(np.isfinite(t_out), t_out, 0)[:, None] * d) / shape.radius
        return t_in, t_out, n_in, n_out
    num = shape.offsets - o @ shape.normals.T
    den = d @ shape.normals.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    t_enter = np.where(den < 0, t, -np.inf)
    t_leave = np.where(den > 0, t, np.inf)
    face_in, face_out = np.argmax(t_enter, axis=1), np.argmin(t_leave, axis=1)
    rows = np.arange(len(d))
    t_in, t_out = t_enter[rows, face_in], t_leave[rows, face_out]
    t_out = np.where(np.any((den == 0) & (num < 0), axis=1), -np.inf, t_out)
    return t_in, t_out, shape.normals[face_in], shape.normals[face_out]


def _intersect(pieces, origin, dirs, t_min: float = 0.0):
    """First hit of rays ``origin + t dirs`` (t > t_min) on the pieces of a part: t (inf where
    none) and the unit surface normal (n, 3), world frame. ``origin`` is (3,) or (n, 3)."""
    n = len(dirs)
    origin = np.broadcast_to(np.asarray(origin, dtype=float), (n, 3))
    best = np.full(n, np.inf)
    normal = np.zeros((n, 3))
    for piece in pieces:
        if isinstance(piece, _Sphere):
            oc = origin - piece.centre
            b = np.einsum("ij,ij->i", dirs, oc) / np.einsum("ij,ij->i", dirs, dirs)
            c = (np.einsum("ij,ij->i", oc, oc) - piece.radius**2) / np.einsum(
                "ij,ij->i", dirs, dirs
            )
            disc = b * b - c
            with np.errstate(invalid="ignore"):
                root = np.sqrt(disc)
            t = -b - root
            t = np.where(t > t_min, t, -b + root)
            t = np.where((disc >= 0) & (t > t_min), t, np.inf)
            better = t < best
            p = origin[better] + t[better, None] * dirs[better]
            normal[better] = (p - piece.centre) / piece.radius
            best[better] = t[better]
            continue
        # into the piece's local frame
        o = (origin - piece.t) @ piece.R
        d = dirs @ piece.R
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (piece.z0 - o[:, 2]) / d[:, 2], (piece.z1 - o[:, 2]) / d[:, 2]
        flat = d[:, 2] == 0
        inside_slab = (o[:, 2] >= piece.z0) & (o[:, 2] <= piece.z1)
        z_in = np.where(flat, np.where(inside_slab, -np.inf, np.inf), np.minimum(ta, tb))
        z_out = np.where(flat, np.where(inside_slab, np.inf, -np.inf), np.maximum(ta, tb))
        s_in, s_out, n_in, _ = _shape_interval(piece.shape, o[:, :2], d[:, :2])
        local_n = np.zeros((n, 3))
        through_side = s_in > z_in
        local_n[through_side, :2] = n_in[through_side]
        local_n[~through_side, 2] = np.where(d[~through_side, 2] > 0, -1.0, 1.0)
        t_in = np.maximum(z_in, s_in)
        t_out = np.minimum(z_out, s_out)
        t = np.maximum(t_in, t_min)
        local_n[t_in < t_min] = 0.0  # a ray starting inside (shadow rays): no face
        if piece.holes:
            # only the rays that enter the piece near a hole can pass into it: within its
            # bounding circle grown by the horizontal run of the ray through the piece
            hit = np.flatnonzero(t < t_out)
            entry = o[hit, :2] + np.minimum(t[hit], 1e12)[:, None] * d[hit, :2]
            run = (piece.z1 - piece.z0) * np.hypot(d[hit, 0], d[hit, 1]) / np.abs(d[hit, 2])
            spans = []
            for h in piece.holes:
                centre, radius = h.bound()
                near = hit[np.hypot(*(entry - centre).T) <= radius + run + 1e-9]
                spans.append((near, *_shape_interval(h, o[near, :2], d[near, :2])))
            for _ in piece.holes:  # a ray may pass from hole to hole across a wall
                for near, h_in, h_out, _n_in, h_n_out in spans:
                    tn = t[near]
                    inside = (h_in < tn) & (tn < h_out)
                    rows = near[inside]
                    t[rows] = h_out[inside]
                    local_n[rows, :2] = -h_n_out[inside]  # the wall, seen from the hole
                    local_n[rows, 2] = 0.0
        t = np.where(t < t_out, t, np.inf)
        better = t < best
        best[better] = t[better]
        normal[better] = local_n[better] @ piece.R.T
    return best, normal


# --- lighting ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Light:
    """A point light (``position`` in mm) or a directional one (``direction`` toward it);
    ``irradiance`` on a horizontal surface at the plate's centre."""

    irradiance: float
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class _Lighting:
    name: str
    panel: float = 0.0  # back light: emitted level (0..1) of the panel under the parts
    ambient: float = 0.0
    dome: float = 0.0  # diffuse light from the whole upper hemisphere
    lights: tuple[_Light, ...] = ()
    shadows: bool = False
    table_albedo: float = 0.22
    texture: float = 0.0
    gradient: tuple[float, float] = (0.0, 0.0)  # relative gain change across the image (u, v)
    vignetting: float = 0.3
    blur_sigma_px: float = 0.7
    noise_sigma: float = 2.0
    shot_noise: float = 2.0


def _lighting(name: str, camera, centre) -> _Lighting:
    c = np.asarray(centre, dtype=float)
    if name == "back":
        return _Lighting(
            "back",
            panel=0.93,
            ambient=0.06,
            vignetting=0.15,
            blur_sigma_px=0.6,
            noise_sigma=1.5,
        )
    if name == "diffuse":
        return _Lighting("diffuse", ambient=0.1, dome=0.75, texture=0.12, gradient=(0.08, 0.04))
    if name == "ring":
        eye = np.asarray(camera.T_world_camera.translation, dtype=float)
        R = camera.T_world_camera.rotation.as_matrix()
        ring = [
            eye + 70.0 * (math.cos(a) * R[:, 0] + math.sin(a) * R[:, 1])
            for a in 2 * np.pi * np.arange(8) / 8
        ]
        lights = tuple(_Light(0.8 / 8, position=tuple(p)) for p in ring)
        return _Lighting("ring", ambient=0.05, lights=lights, texture=0.12)
    if name == "raking":
        el, az = math.radians(18.0), math.radians(160.0)
        direction = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        return _Lighting(
            "raking",
            ambient=0.06,
            lights=(_Light(0.4, direction=direction),),
            shadows=True,
            texture=0.15,
            gradient=(-0.3, 0.1),
        )
    if name == "point":
        lamp = tuple(c + np.array([-260.0, -180.0, 520.0]))
        return _Lighting(
            "point", ambient=0.05, lights=(_Light(0.85, position=lamp),), shadows=True, texture=0.12
        )
    raise InputError(f"lighting {name!r} is not one of {', '.join(LIGHTINGS)}")


def _light_vectors(light: _Light, points: np.ndarray, centre: np.ndarray):
    """Unit vectors toward the light (n, 3), irradiance factor on a surface facing it (n,),
    and the largest shadow-ray parameter (n,)."""
    if light.direction is not None:
        d = np.asarray(light.direction, dtype=float)
        d = d / np.linalg.norm(d)
        scale = light.irradiance / d[2]
        return np.broadcast_to(d, points.shape), np.full(len(points), scale), np.inf
    p = np.asarray(light.position, dtype=float)
    to = p - points
    r = np.linalg.norm(to, axis=1)
    r0 = p - centre
    # irradiance at the centre on a horizontal surface = E  =>  intensity I = E r0^2 / cos
    intensity = light.irradiance * (r0 @ r0) / (r0[2] / np.linalg.norm(r0))
    return to / r[:, None], intensity / r**2, r


def _shade(points, normals, views, albedo, specular, shininess, lighting, visibility, centre):
    """Radiance (n, 3) of surface points: ambient, dome, lights (with visibility (n, L))."""
    n_z = normals[:, 2]
    diffuse = np.full(len(points), lighting.ambient) + lighting.dome * (1 + n_z) / 2
    spec = np.zeros(len(points))
    if lighting.dome:
        # the dome reflected: bright where the mirror direction looks up
        r_z = 2 * np.einsum("ij,ij->i", normals, views) * n_z - views[:, 2]
        spec += lighting.dome * np.clip(r_z, 0, 1) ** 3
    for k, light in enumerate(lighting.lights):
        to, irr, _ = _light_vectors(light, points, centre)
        cos = np.clip(np.einsum("ij,ij->i", normals, to), 0, None) * visibility[:, k]
        diffuse += irr * cos
        half = to + views
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        nh = np.clip(np.einsum("ij,ij->i", normals, half), 0, None)
        spec += irr * (cos > 0) * nh**shininess * visibility[:, k]
    return albedo * diffuse[:, None] + (specular * spec)[:, None]


# --- truth ------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class HoleTruth:
    """A plate's hole: its shape and size (mm), centre on the plane (mm) and yaw (deg)."""

    shape: str
    size: float
    centre_mm: np.ndarray
    yaw_deg: float | None


@dataclass(frozen=True, eq=False)
class PartTruth:
    """What is really in the scene, per part (see the module docstring for the conventions).

    Attributes
    ----------
    name, kind, colour : str (colour None for metal parts and plates)
    centre_mm : ndarray (2,)
        Footprint centre on the plane, world (plane) frame, mm.
    yaw_deg : float or None
        See the module docstring; None for circles.
    pose : RigidTransform
        ``T_world_part``: the part's frame (origin ``centre_mm`` on the plane, x along the yaw,
        z up) to world mm.
    centre_3d_mm : ndarray (3,)
        The middle of the part in 3-D: ``centre_mm`` at half its resting height (a bolt: its
        axis midpoint, a sphere: its centre).
    height_mm : float
        Top of the part above the plane.
    tilt_deg : float
        A bolt's axis against the plane (0 for the others).
    px : ndarray (2,)
        Centroid of the true silhouette in the image, px.
    area_px : float
        Its area (the sum of its coverage), px.
    bbox_px : (int, int, int, int)
        (u0, v0, u1, v1) bounds of its pixels, u1 and v1 exclusive.
    holes : tuple of HoleTruth
        A plate's holes (empty for the others).
    """

    name: str
    kind: str
    colour: str | None
    centre_mm: np.ndarray
    yaw_deg: float | None
    pose: RigidTransform
    centre_3d_mm: np.ndarray
    height_mm: float
    tilt_deg: float
    px: np.ndarray
    area_px: float
    bbox_px: tuple[int, int, int, int]
    holes: tuple[HoleTruth, ...] = ()


@dataclass(frozen=True, eq=False)
class PartsScene:
    """A rendered scene: the image, its truth, and how it was made.

    Attributes
    ----------
    image : ndarray (h, w, 3) uint8, BGR
    truth : tuple of PartTruth
    labels : ndarray (h, w) int16
        ``k + 1`` where part ``k`` covers at least half the pixel, else 0.
    lighting : str
    camera : SimCamera
    """

    image: np.ndarray
    truth: tuple[PartTruth, ...]
    labels: np.ndarray
    lighting: str
    camera: object = field(repr=False)

    def truth_records(self) -> list[dict]:
        """The truth as plain JSON-able rows, named as ``picks.json`` names a pick: ``class``,
        ``kind``, ``colour``, ``x_mm``, ``y_mm``, ``z_mm`` (the middle of the part), ``yaw_deg``,
        ``px``, ``height_mm``, ``tilt_deg`` and, for a plate, ``holes``."""
        rows = []
        for t in self.truth:
            row = {
                "class": t.name,
                "kind": t.kind,
                "colour": t.colour,
                "x_mm": float(t.centre_mm[0]),
                "y_mm": float(t.centre_mm[1]),
                "z_mm": float(t.centre_3d_mm[2]),
                "yaw_deg": t.yaw_deg,
                "px": [float(t.px[0]), float(t.px[1])],
                "height_mm": t.height_mm,
                "tilt_deg": t.tilt_deg,
            }
            if t.holes:
                row["holes"] = [
                    {
                        "shape": h.shape,
                        "size_mm": h.size,
                        "x_mm": float(h.centre_mm[0]),
                        "y_mm": float(h.centre_mm[1]),
                        "yaw_deg": h.yaw_deg,
                    }
                    for h in t.holes
                ]
            rows.append(row)
        return rows


def _reduce_yaw(yaw_deg: float, symmetry: float | None) -> float | None:
    if symmetry is None:
        return None
    y = math.fmod(yaw_deg, symmetry)
    if y > symmetry / 2:
        y -= symmetry
    elif y <= -symmetry / 2:
        y += symmetry
    return y


def _symmetry(part) -> float | None:
    if part.kind in ("washer",) or (part.kind == "solid" and part.shape == "sphere"):
        return None
    if part.kind == "solid":
        return SYMMETRY_DEG[part.shape]
    return SYMMETRY_DEG.get(part.kind, 360.0)


# --- one part in one camera -------------------------------------------------------------------


@dataclass(eq=False)
class _Placed:
    part: object
    pose: RigidTransform
    pieces: list
    material: str


@dataclass(eq=False)
class _View:
    """A placed part seen by one camera: its pixel box and its pixels' first hits."""

    u0: int
    v0: int
    u1: int
    v1: int
    t: np.ndarray  # (h, w): ray parameter of the first hit at pixel centres (inf: none)
    normal: np.ndarray  # (h, w, 3)

    @property
    def mask(self) -> np.ndarray:
        return np.isfinite(self.t)


def _hull(camera, placed: _Placed, pad: int = 4):
    """The union of the pieces' projected convex hulls (it holds the silhouette) in a pixel box:
    ((u0, v0, u1, v1), mask), or None when the part is not wholly inside the image."""
    polygons = [camera.project(p.vertices) for p in placed.pieces]
    px = np.vstack(polygons)
    width, height = camera.image_size
    u0, v0 = np.floor(px.min(axis=0)).astype(int) - pad
    u1, v1 = np.ceil(px.max(axis=0)).astype(int) + pad + 1
    if u0 < 0 or v0 < 0 or u1 > width or v1 > height:
        return None
    mask = np.zeros((v1 - v0, u1 - u0), dtype=np.uint8)
    for poly in polygons:
        hull = cv2.convexHull(((poly - [u0, v0]) * 16).round().astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
    return (int(u0), int(v0), int(u1), int(v1)), mask


def _view(camera, placed: _Placed, box, where: np.ndarray) -> _View:
    """Cast the pixel-centre rays of ``box`` where ``where`` is set (elsewhere: no hit)."""
    u0, v0, u1, v1 = box
    gu, gv = np.meshgrid(np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float))
    t = np.full(gu.shape, np.inf)
    normal = np.zeros((*gu.shape, 3))
    dirs = _pixel_rays(camera)[v0:v1, u0:u1][where]
    t[where], normal[where] = _intersect(placed.pieces, camera.T_world_camera.translation, dirs)
    return _View(u0, v0, u1, v1, t, normal)


def _place(part, xy, yaw: float) -> _Placed:
    pieces, material = _part_pieces(part)
    pose = RigidTransform.from_components(
        np.array([xy[0], xy[1], 0.0]), Rotation.from_euler("z", yaw)
    )
    R, t = pose.rotation.as_matrix(), pose.translation
    return _Placed(part, pose, [_moved(p, R, t) for p in pieces], material)


def _choose_parts(catalogue: Catalogue, parts_or_count, rng) -> list[tuple]:
    """(part, fixed pose (x_mm, y_mm, yaw_deg) or None) for every part of the scene."""
    if isinstance(parts_or_count, int | np.integer):
        if parts_or_count < 0:
            raise InputError(f"the number of parts must be >= 0, got {parts_or_count}")
        small = [p for p in catalogue.parts if p.kind != "plate"]
        plates = [p for p in catalogue.parts if p.kind == "plate"]
        chosen = [small[k] for k in rng.integers(0, len(small), int(parts_or_count))]
        if plates and parts_or_count >= 8 and rng.random() < 0.5:  # at most one big plate
            chosen[0] = plates[int(rng.integers(0, len(plates)))]
        return [(p, None) for p in chosen]
    out = []
    for item in parts_or_count:
        pose = None
        if isinstance(item, tuple | list):
            if len(item) != 4:
                raise InputError(f"a placed part is (name, x_mm, y_mm, yaw_deg), got {item!r}")
            item, pose = item[0], tuple(float(v) for v in item[1:])
        if isinstance(item, str):
            if item not in catalogue.by_name:
                raise InputError(f"no part named {item!r} in the catalogue")
            item = catalogue.by_name[item]
        out.append((item, pose))
    return out


def _region(camera, region_mm):
    if region_mm is not None:
        return tuple(float(x) for x in region_mm)
    from metro.sim.plane_cell import PlaneCellSpec

    w, h = PlaneCellSpec().plane_size_mm
    return (0.0, 0.0, float(w), float(h))


def place_parts(
    catalogue: Catalogue,
    parts_or_count: int | Iterable[Any],
    cameras: Sequence,
    rng: np.random.Generator,
    *,
    region_mm: Sequence[float] | None = None,
    clearance_px: int = 3,
    max_tries: int = 300,
) -> tuple[list[_Placed], list[list[_View]]]:
    """Random non-overlapping poses (in every camera's image) inside ``region_mm``."""
    region = _region(cameras[0], region_mm)
    chosen = _choose_parts(catalogue, parts_or_count, rng)
    parts = [p for p, _pose in chosen]
    # the given poses first, then the big ones: they are the hardest to fit
    order = sorted(
        range(len(parts)), key=lambda k: (chosen[k][1] is None, -_footprint_radius(parts[k]))
    )
    occupied = [np.zeros(cam.image_size[::-1], dtype=bool) for cam in cameras]
    # the hulls hold the silhouettes but for the bow of a distorted edge between two vertices
    # (< 0.2 px here): one pixel more than the clearance
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * clearance_px + 3,) * 2)
    ring = np.ones((5, 5), np.uint8)  # cast rays 2 px beyond the hull: the edge band
    placed: dict[int, tuple[_Placed, list[_View]]] = {}

    def try_place(candidate):
        hulls = [_hull(cam, candidate) for cam in cameras]
        if any(h is None for h in hulls):
            return "is not wholly inside the image"
        grown = [cv2.dilate(mask, kernel).astype(bool) for _box, mask in hulls]
        if any(
            np.any(g & occ[v0:v1, u0:u1])
            for g, occ, ((u0, v0, u1, v1), _m) in zip(grown, occupied, hulls, strict=True)
        ):
            return f"comes within {clearance_px} px of another part in the image"
        for g, occ, ((u0, v0, u1, v1), _m) in zip(grown, occupied, hulls, strict=True):
            occ[v0:v1, u0:u1] |= g
        return [
            _view(cam, candidate, box, cv2.dilate(mask, ring).astype(bool))
            for cam, (box, mask) in zip(cameras, hulls, strict=True)
        ]

    for k in order:
        part, pose = chosen[k]
        if pose is not None:
            candidate = _place(part, pose[:2], math.radians(pose[2]))
            views = try_place(candidate)
            if isinstance(views, str):
                raise InputError(f"part {part.name!r} at {pose} {views}")
            placed[k] = (candidate, views)
            continue
        r = _footprint_radius(part)
        x0, y0, x1, y1 = region[0] + r, region[1] + r, region[2] - r, region[3] - r
        if x0 >= x1 or y0 >= y1:
            raise InputError(f"part {part.name!r} does not fit in the region {region} mm")
        for _ in range(max_tries):
            xy = (rng.uniform(x0, x1), rng.uniform(y0, y1))
            candidate = _place(part, xy, rng.uniform(-math.pi, math.pi))
            views = try_place(candidate)
            if not isinstance(views, str):
                placed[k] = (candidate, views)
                break
        else:
            raise InputError(
                f"cannot place {len(parts)} parts without overlap in the region {region} mm "
                f"(failed at {part.name!r}): ask for fewer"
            )
    return [placed[k][0] for k in range(len(parts))], [placed[k][1] for k in range(len(parts))]


# --- rendering --------------------------------------------------------------------------------


def _albedo(placed: _Placed, catalogue: Catalogue) -> tuple[np.ndarray, float, float]:
    if placed.material == "metal":
        a, ks, shin = METAL
        return np.array([a, a, a * 1.02]), ks, shin
    if placed.material == "plate":
        a, ks, shin = PLATE
        return np.array([a, a, a]), ks, shin
    hsv = catalogue.colours[placed.part.colour]
    h, s, _v = hsv.centre
    s = min(0.85, hsv.s[1])
    rgb = np.array(colorsys.hsv_to_rgb(h / 360.0, s, 0.9))
    return rgb, *PAINT_SPECULAR


def _inside_convex(points: np.ndarray, hull: np.ndarray, margin: float = 0.05) -> np.ndarray:
    """True where 2-D ``points`` (n, 2) lie in the convex polygon ``hull`` (m, 2), grown by
    ``margin`` (mm)."""
    area2 = np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    sign = 1.0 if area2 >= 0 else -1.0
    inside = np.ones(len(points), dtype=bool)
    for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True):
        edge = b - a
        length = math.hypot(*edge)
        if length == 0:
            continue
        cross = edge[0] * (points[:, 1] - a[1]) - edge[1] * (points[:, 0] - a[0])
        inside &= sign * cross >= -margin * length
    return inside


def _visibility(points, normals, lighting, placements, centre, itself=None):
    """(n, L) 1 where a point sees each light, 0 where a part blocks it (shadow rays). Rays
    toward another part than ``itself`` are cast only from points whose line from the lamp
    meets the plane inside that part's shadow (a point it cannot shadow is not tried)."""
    vis = np.ones((len(points), len(lighting.lights)))
    if not lighting.shadows or not len(points):
        return vis
    start = points + 1e-4 * normals
    for k, light in enumerate(lighting.lights):
        to, _irr, t_max = _light_vectors(light, start, centre)
        to = np.ascontiguousarray(to)
        on_plane = _shadow_outline(points, light)
        for placed in placements:
            if placed is itself:
                rows = np.arange(len(points))
            else:
                hulls = _shadow_polygons(placed, light)[0]
                near = np.zeros(len(points), dtype=bool)
                for hull in hulls:
                    near |= _inside_convex(on_plane, hull)
                rows = np.flatnonzero(near & (vis[:, k] > 0))
            if not len(rows):
                continue
            limit = t_max if np.isscalar(t_max) else t_max[rows]
            t, _ = _intersect(placed.pieces, start[rows], to[rows], t_min=1e-6)
            vis[rows[t < limit], k] = 0.0
    return vis


def render_parts_scene(
    catalogue: Catalogue,
    parts_or_count: int | Iterable[Any],
    camera: SimCamera,
    rng: np.random.Generator,
    lighting: str = "back",
    *,
    region_mm: Sequence[float] | None = None,
    clearance_px: int = 3,
    supersample: int = 4,
) -> PartsScene:
    """Render catalogue parts at random non-overlapping poses on the plate, with their truth.

    Parameters
    ----------
    catalogue : Catalogue
    parts_or_count : int or sequence
        How many parts to draw at random from the catalogue (at most one plate), or the parts
        to place: catalogue names or part objects (at random poses), or ``(name, x_mm, y_mm,
        yaw_deg)`` for a part at a given pose (its footprint centre and yaw as in the truth).
    camera : SimCamera or None
        The camera (None: the demo cell's, :func:`demo_camera`).
    rng : np.random.Generator
        Every random draw (poses, parts, texture, noise): the same seed, the same image.
    lighting : str
        ``"back"`` or one of :data:`FRONT_LIGHTINGS`.
    region_mm : (x0, y0, x1, y1), optional
        Where footprints may lie on the plane (default: the demo cell's plate).
    clearance_px : int
        Smallest gap between two silhouettes in the image, px.
    supersample : int
        Rays per edge pixel along each axis.

    Returns
    -------
    PartsScene
    """
    camera = demo_camera() if camera is None else camera
    if lighting not in LIGHTINGS:
        raise InputError(f"lighting {lighting!r} is not one of {', '.join(LIGHTINGS)}")
    placements, views = place_parts(
        catalogue, parts_or_count, [camera], rng, region_mm=region_mm, clearance_px=clearance_px
    )
    return _render(
        catalogue, placements, [v[0] for v in views], camera, rng, lighting, region_mm, supersample
    )


def render_lit_scenes(
    catalogue: Catalogue,
    parts_or_count: int | Iterable[Any],
    camera: SimCamera,
    rng: np.random.Generator,
    lightings: Sequence[str] = ("back", "diffuse"),
    *,
    region_mm: Sequence[float] | None = None,
    clearance_px: int = 3,
    supersample: int = 4,
) -> tuple[PartsScene, ...]:
    """One placement of parts, unmoved, seen by one camera under several lightings in turn: the
    two exposures a cell takes for geometry (back light, the silhouette) and colour (a front
    light). A scene per lighting, the same truth in each.

    The placement and every ray cast (pixel centres and the supersampled edge pixels) are done
    once and shared; each lighting adds only its shading, shadows and sensor. With the same
    seed, the first lighting's scene is the one :func:`render_parts_scene` renders (the later
    ones draw their texture and noise after it).

    Parameters
    ----------
    lightings : sequence of str
        Each one of :data:`LIGHTINGS`, in the order they are rendered and returned.
    catalogue, parts_or_count, camera, rng, region_mm, clearance_px, supersample
        As :func:`render_parts_scene`.
    """
    camera = demo_camera() if camera is None else camera
    for lighting in lightings:
        if lighting not in LIGHTINGS:
            raise InputError(f"lighting {lighting!r} is not one of {', '.join(LIGHTINGS)}")
    placements, views = place_parts(
        catalogue, parts_or_count, [camera], rng, region_mm=region_mm, clearance_px=clearance_px
    )
    edge_casts: dict = {}
    return tuple(
        _render(
            catalogue,
            placements,
            [v[0] for v in views],
            camera,
            rng,
            lighting,
            region_mm,
            supersample,
            edge_casts,
        )
        for lighting in lightings
    )


STEREO_REGION_MM = (20.0, 10.0, 300.0, 190.0)


def render_stereo_parts_scene(
    catalogue: Catalogue,
    parts_or_count: int | Iterable[Any],
    cameras: Sequence[SimCamera],
    rng: np.random.Generator,
    lighting: str = "diffuse",
    *,
    region_mm: Sequence[float] | None = None,
    clearance_px: int = 3,
    supersample: int = 4,
) -> tuple[PartsScene, ...]:
    """One placement of parts seen by several cameras: a scene per camera, the same truth
    (``centre_mm``, ``centre_3d_mm``, ``yaw_deg``, pose) in each, ``px`` each camera's own.

    Parameters
    ----------
    cameras : sequence of SimCamera or None
        None: the stereo cell's two cameras (:func:`metro.sim.stereo_cell.stereo_cameras`).
    region_mm : (x0, y0, x1, y1), optional
        Default :data:`STEREO_REGION_MM`, the stereo cell's work area, seen by both cameras.
    lighting, rng, clearance_px, supersample
        As :func:`render_parts_scene`; silhouettes do not touch in any camera's image.
    """
    if cameras is None:
        from metro.sim.stereo_cell import stereo_cameras

        cameras = stereo_cameras()
    if lighting not in LIGHTINGS:
        raise InputError(f"lighting {lighting!r} is not one of {', '.join(LIGHTINGS)}")
    region = STEREO_REGION_MM if region_mm is None else region_mm
    placements, views = place_parts(
        catalogue, parts_or_count, list(cameras), rng, region_mm=region, clearance_px=clearance_px
    )
    return tuple(
        _render(
            catalogue, placements, [v[k] for v in views], camera, rng, lighting, region, supersample
        )
        for k, camera in enumerate(cameras)
    )


def _render(
    catalogue,
    placements,
    views,
    camera,
    rng,
    lighting_name,
    region_mm,
    supersample,
    edge_casts=None,
):
    """One lighting's image of a placement. ``edge_casts`` (a dict, filled on the first call):
    the supersampled edge rays' hits per part, which depend on the geometry alone, kept for
    the next lighting of the same placement and camera."""
    width, height = camera.image_size
    region = _region(camera, region_mm)
    centre = np.array([(region[0] + region[2]) / 2, (region[1] + region[3]) / 2, 0.0])
    lighting = _lighting(lighting_name, camera, centre)
    eye = np.asarray(camera.T_world_camera.translation, dtype=float)
    back = lighting.panel > 0

    # The background, per pixel (front light: the table, shaded, textured, shadowed).
    if back:
        radiance = np.full((height, width, 3), lighting.panel, dtype=np.float32)
        table = None
    else:
        coarse = rng.normal(0.0, 1.0, (height // 24 + 2, width // 24 + 2))
        texture = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
        table = lighting.table_albedo * (1.0 + lighting.texture * texture)
        # The lit table without its texture and shadows is smooth: shaded on every 8th pixel
        # (its diffuse and specular parts apart), interpolated, then times the texture.
        step = 8
        coarse = _pixel_rays(camera)[::step, ::step]
        dirs = coarse.reshape(-1, 3)
        points = eye - (eye[2] / dirs[:, 2])[:, None] * dirs
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), points.shape)
        unshadowed = np.ones((len(points), len(lighting.lights)))
        parts_of_light = []
        for albedo, specular in ((1.0, 0.0), (0.0, 1.0)):
            field_ = _shade(
                points,
                up,
                -dirs,
                np.full((1, 3), albedo),
                specular,
                5.0,
                lighting,
                unshadowed,
                centre,
            )[:, 0].reshape(coarse.shape[:2])
            # pixel (k * step) is sample k: align the sample centres, then crop
            big = cv2.resize(
                field_,
                (coarse.shape[1] * step, coarse.shape[0] * step),
                interpolation=cv2.INTER_LINEAR,
            )
            shift = np.float32([[1, 0, (step - 1) / 2], [0, 1, (step - 1) / 2]])
            big = cv2.warpAffine(
                big,
                shift,
                big.shape[::-1],
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_REPLICATE,
            )
            parts_of_light.append(big[:height, :width])
        diffuse_light, specular_light = parts_of_light
        flat = (table * diffuse_light + 0.05 * specular_light)[:, :, None] * np.ones(3)
        radiance = flat.reshape(height, width, 3).astype(np.float32)
        if lighting.shadows:
            _cast_shadows(radiance, table, camera, placements, lighting, centre, eye)

    truths = []
    labels = np.zeros((height, width), dtype=np.int16)
    offs = (np.arange(supersample) + 0.5) / supersample - 0.5
    occluders = _occluders(placements, lighting)
    for index, (placed, view) in enumerate(zip(placements, views, strict=True)):
        albedo, ks, shin = _albedo(placed, catalogue)
        mask = view.mask
        box_h, box_w = mask.shape
        gu, gv = np.meshgrid(
            np.arange(view.u0, view.u1, dtype=float), np.arange(view.v0, view.v1, dtype=float)
        )
        m8 = mask.astype(np.uint8)
        edge = (cv2.dilate(m8, np.ones((3, 3), np.uint8)) > 0) & ~(
            cv2.erode(m8, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
            > 0
        )
        coverage = mask.astype(float)
        local = radiance[view.v0 : view.v1, view.u0 : view.u1]

        surface = (placed, albedo, ks, shin, lighting, centre, occluders[index])
        inner = mask & ~edge
        if inner.any():
            dirs = _pixel_rays(camera)[view.v0 : view.v1, view.u0 : view.u1][inner]
            local[inner] = _part_radiance(surface, eye, dirs, view.t[inner], view.normal[inner])
        # edge pixels: supersampled, both coverage and radiance averaged over the sub-rays
        if edge_casts is not None and index in edge_casts:
            origin, dirs, t, normal = edge_casts[index]
        else:
            eu, ev = gu[edge], gv[edge]
            su = (eu[:, None, None] + offs[None, None, :]).repeat(supersample, axis=1).reshape(-1)
            sv = (ev[:, None, None] + offs[None, :, None]).repeat(supersample, axis=2).reshape(-1)
            origin, dirs = camera_rays(camera, su, sv)
            t, normal = _intersect(placed.pieces, origin, dirs)
            if edge_casts is not None:
                edge_casts[index] = (origin, dirs, t, normal)
        hit = np.isfinite(t)
        sub = np.empty((len(t), 3))
        if hit.any():
            sub[hit] = _part_radiance(surface, origin, dirs[hit], t[hit], normal[hit])
        if (~hit).any():
            # a sub-ray that misses sees the table (or the panel) of its own pixel, already
            # lit, textured and shadowed: it is smooth across a pixel
            own_pixel = np.repeat(local[edge], supersample * supersample, axis=0)
            sub[~hit] = own_pixel[~hit]
        n_sub = supersample * supersample
        coverage[edge] = hit.reshape(-1, n_sub).mean(axis=1)
        local[edge] = sub.reshape(-1, n_sub, 3).mean(axis=1)

        area = float(coverage.sum())
        if area <= 0:
            raise InputError(f"part {placed.part.name!r} is not seen by the camera")
        px = np.array([(coverage * gu).sum() / area, (coverage * gv).sum() / area])
        own = coverage >= 0.5
        labels[view.v0 : view.v1, view.u0 : view.u1][own] = index + 1
        truths.append(_truth(placed, px, area, (view.u0, view.v0, view.u1, view.v1)))
        del box_h, box_w

    image = _sensor(radiance, lighting, rng)
    image.flags.writeable = False
    labels.flags.writeable = False
    return PartsScene(image, tuple(truths), labels, lighting_name, camera)


def _part_radiance(surface, origin, dirs, t, normal):
    """Radiance (n, 3) of a part where the rays hit it (back light: the front ambient only)."""
    placed, albedo, ks, shin, lighting, centre, others = surface
    if lighting.panel > 0:
        return np.broadcast_to(albedo * lighting.ambient, (len(t), 3))
    pts = origin + t[:, None] * dirs
    # one convex piece shadows itself exactly where it faces away from the light
    alone = len(placed.pieces) == 1 and not getattr(placed.pieces[0], "holes", ())
    blockers = others if alone else [placed, *others]
    if blockers:
        vis = _visibility(pts, normal, lighting, blockers, centre, itself=placed)
    else:
        vis = np.ones((len(t), len(lighting.lights)))
    return _shade(pts, normal, -dirs, albedo, ks, shin, lighting, vis, centre)


def _occluders(placements, lighting) -> list[list]:
    """Per part, the other parts whose shadows (from any lamp) may fall on it: one of their
    shadow polygons on the plane meets its footprint's bounding box (grown by 1 mm); shadow
    rays are cast against these only."""
    if not lighting.shadows:
        return [[] for _ in placements]
    boxes = []
    for placed in placements:
        xy = np.vstack([p.vertices[:, :2] for p in placed.pieces])
        (x0, y0), (x1, y1) = xy.min(axis=0) - 1.0, xy.max(axis=0) + 1.0
        boxes.append(np.float32([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    shadows = [
        [
            cv2.convexHull(poly.astype(np.float32))
            for light in lighting.lights
            for poly in _shadow_polygons(placed, light)[0]
        ]
        for placed in placements
    ]
    return [
        [
            placements[j]
            for j in range(len(placements))
            if j != k and any(cv2.intersectConvexConvex(box, s)[0] > 0 for s in shadows[j])
        ]
        for k, box in enumerate(boxes)
    ]


def _shadow_outline(vertices: np.ndarray, light: _Light) -> np.ndarray:
    """Where a convex piece's shadow falls on the plane: its vertices projected from the light
    (their hull holds the shadow), (k, 2) mm."""
    if light.direction is not None:
        d = np.asarray(light.direction, dtype=float)
        return vertices[:, :2] - vertices[:, 2:3] * d[:2] / d[2]
    p = np.asarray(light.position, dtype=float)
    return p[:2] + (vertices[:, :2] - p[:2]) * (p[2] / (p[2] - vertices[:, 2:3]))


PENUMBRA_PX = 1.5  # Gaussian softening of shadow edges: a lamp is not a point


def _plane_polygon_px(camera, polygon_mm: np.ndarray) -> np.ndarray:
    """A polygon on the plane (k, 2) mm as the camera sees it: its sides sampled every ~2 mm
    (straight on the plane, bent by the lens), projected; (m, 2) px."""
    nxt = np.roll(polygon_mm, -1, axis=0)
    steps = np.maximum(1, np.ceil(np.hypot(*(nxt - polygon_mm).T) / 2.0)).astype(int)
    pts = np.vstack(
        [
            a + (b - a) * (np.arange(k)[:, None] / k)
            for a, b, k in zip(polygon_mm, nxt, steps, strict=True)
        ]
    )
    return camera.project(np.column_stack([pts, np.zeros(len(pts))]))


def _sphere_rim(sphere: _Sphere, light: _Light, n: int = 96) -> np.ndarray:
    """The circle where the light's rays graze a sphere (its shadow's outline), (n, 3)."""
    if light.direction is not None:
        axis, offset = np.asarray(light.direction, dtype=float), 0.0
        axis = axis / np.linalg.norm(axis)
        radius = sphere.radius
    else:
        to = np.asarray(light.position, dtype=float) - sphere.centre
        dist = np.linalg.norm(to)
        axis = to / dist
        offset = sphere.radius**2 / dist
        radius = sphere.radius * math.sqrt(1 - (sphere.radius / dist) ** 2)
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    a = 2 * np.pi * np.arange(n) / n
    # circumscribed: the hull of the samples holds the circle
    r = radius / math.cos(math.pi / n)
    return sphere.centre + offset * axis + r * (np.outer(np.cos(a), e1) + np.outer(np.sin(a), e2))


def _shadow_polygons(placed: _Placed, light: _Light):
    """Where a part keeps a light off the plane: the convex polygons (mm) of its pieces'
    shadows, and those of the light let through its holes (a hole's top and bottom openings,
    projected from the light, overlapping)."""
    shadows, through = [], []
    for piece in placed.pieces:
        rim = _sphere_rim(piece, light) if isinstance(piece, _Sphere) else piece.vertices
        xy = _shadow_outline(rim, light).astype(np.float32)
        shadows.append(cv2.convexHull(xy).reshape(-1, 2).astype(float))
        for hole in getattr(piece, "holes", ()):
            ring = hole.outline()
            openings = []
            for z in (piece.z0, piece.z1):
                local = np.column_stack([ring, np.full(len(ring), z)])
                world = local @ piece.R.T + piece.t
                openings.append(cv2.convexHull(_shadow_outline(world, light).astype(np.float32)))
            area, overlap = cv2.intersectConvexConvex(*openings)
            if area > 0 and overlap is not None:
                through.append(overlap.reshape(-1, 2).astype(float))
    return shadows, through


def _cast_shadows(radiance, table, camera, placements, lighting, centre, eye):
    """Take each light off the table where a part shadows it (polygons from the part's convex
    pieces and holes, see :func:`_shadow_polygons`), edges softened by :data:`PENUMBRA_PX`.

    Per light, the parts' shadows are joined first (the largest shadow fraction at a pixel) and
    the light taken off once: where two shadows of one lamp overlap the table is lit by the
    others and the ambient, not darker than that (taking it off once per part went below the
    ambient there, clipped black).
    """
    width, height = camera.image_size
    pixel_rays = _pixel_rays(camera)
    pad = int(math.ceil(4 * PENUMBRA_PX)) + 2
    for k, light in enumerate(lighting.lights):
        dark = np.zeros((height, width), np.float32)  # this light's shadow fraction
        for placed in placements:
            shadows, through = _shadow_polygons(placed, light)
            shadows_px = [_plane_polygon_px(camera, p) for p in shadows]
            through_px = [_plane_polygon_px(camera, p) for p in through]
            allpx = np.vstack(shadows_px)
            u0, v0 = np.clip(np.floor(allpx.min(axis=0)).astype(int) - pad, 0, None)
            u1 = min(int(np.ceil(allpx[:, 0].max())) + pad + 1, width)
            v1 = min(int(np.ceil(allpx[:, 1].max())) + pad + 1, height)
            if u0 >= u1 or v0 >= v1:
                continue
            fine = np.zeros(((v1 - v0) * 4, (u1 - u0) * 4), np.uint8)
            for polys, value in ((shadows_px, 255), (through_px, 0)):
                for poly in polys:
                    pts = ((poly - [u0, v0] + 0.5) * 4 - 0.5) * 16
                    cv2.fillPoly(fine, [np.round(pts).astype(np.int32)], value, shift=4)
            part = cv2.resize(fine, (u1 - u0, v1 - v0), interpolation=cv2.INTER_AREA)
            part = cv2.GaussianBlur(part.astype(np.float32) / 255, (0, 0), PENUMBRA_PX)
            np.maximum(dark[v0:v1, u0:u1], part, out=dark[v0:v1, u0:u1])
        where = dark > 1e-3
        if not where.any():
            continue
        dirs = pixel_rays[where]
        points = eye - (eye[2] / dirs[:, 2])[:, None] * dirs
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), points.shape)
        albedo = table[where][:, None] * np.ones(3)
        only = np.zeros((len(points), len(lighting.lights)))
        only[:, k] = 1.0
        # this light's share of the table's radiance: shaded with it alone minus without
        with_it = _shade(points, up, -dirs, albedo, 0.05, 5.0, lighting, only, centre)
        without = _shade(points, up, -dirs, albedo, 0.05, 5.0, lighting, 0 * only, centre)
        radiance[where] -= (dark[where][:, None] * (with_it - without)).astype(radiance.dtype)


def _sensor(radiance, lighting: _Lighting, rng) -> np.ndarray:
    """Illumination gradient, vignetting, blur, noise, 8 bits; RGB radiance -> BGR uint8."""
    height, width = radiance.shape[:2]
    u = ((np.arange(width) - (width - 1) / 2) / width).astype(np.float32)
    v = ((np.arange(height) - (height - 1) / 2) / height).astype(np.float32)
    gu, gv = np.meshgrid(u, v)
    r2 = (gu**2 + gv**2) / 0.5
    gain = (1.0 - lighting.vignetting * r2) * (
        1.0 + lighting.gradient[0] * gu + lighting.gradient[1] * gv
    )
    level = np.ascontiguousarray(radiance[:, :, ::-1], dtype=np.float32)
    level *= (255.0 * gain[:, :, None]).astype(np.float32)
    if lighting.blur_sigma_px > 0:
        level = cv2.GaussianBlur(
            level, (0, 0), lighting.blur_sigma_px, borderType=cv2.BORDER_REFLECT
        )
    # read noise plus shot noise (variance growing with the signal), in place: 6 M values
    sigma = np.maximum(level, 0)
    sigma *= np.float32(lighting.shot_noise**2 / 255)
    sigma += np.float32(lighting.noise_sigma**2)
    np.sqrt(sigma, out=sigma)
    noisy = rng.standard_normal(level.shape, dtype=np.float32)
    noisy *= sigma
    noisy += level
    np.rint(noisy, out=noisy)
    np.clip(noisy, 0, 255, out=noisy)
    return noisy.astype(np.uint8)


def _truth(placed: _Placed, px, area, bbox) -> PartTruth:
    part = placed.part
    pose = placed.pose
    yaw = math.degrees(pose.rotation.as_euler("zyx")[0])
    centre = np.asarray(pose.translation[:2], dtype=float)
    tilt = bolt_rest_tilt(part) if part.kind == "bolt" else 0.0
    if part.kind == "bolt":
        mid_z = part.shank_diameter / 2 * math.cos(tilt) + part.total_length / 2 * math.sin(tilt)
    else:
        mid_z = part.resting_height / 2
    holes = ()
    if isinstance(part, Plate):
        R2 = pose.rotation.as_matrix()[:2, :2]
        holes = tuple(
            HoleTruth(
                h.shape,
                h.size,
                centre + R2 @ c,
                _reduce_yaw(yaw, None if h.shape == "circle" else SYMMETRY_DEG[h.shape]),
            )
            for h, c in zip(part.holes, part.hole_centres(), strict=True)
        )
    colour = part.colour if part.kind == "solid" else None
    return PartTruth(
        name=part.name,
        kind=part.kind,
        colour=colour,
        centre_mm=centre,
        yaw_deg=_reduce_yaw(yaw, _symmetry(part)),
        pose=pose,
        centre_3d_mm=np.array([centre[0], centre[1], mid_z]),
        height_mm=float(part.resting_height),
        tilt_deg=math.degrees(tilt),
        px=px,
        area_px=area,
        bbox_px=tuple(int(b) for b in bbox),
        holes=holes,
    )


def demo_camera() -> SimCamera:
    """The demo cell's camera (``metro demo`` certifies it): 1920x1080, distorted, 620 mm up."""
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell

    return simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(0)).camera
