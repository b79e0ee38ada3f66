"""What the camera sees of a catalogue part at a pose: its silhouette on the plane, in mm.

A part rests on the plane at a footprint centre ``(x, y)`` with a yaw ``theta`` (rad, from +x
toward +y). Its body, built from the catalogue's nominal dimensions, is a few convex pieces
(a prism; a bolt's shank and head), through holes (a nut's, a washer's, a plate's) and, for a
sphere, the sphere. Seen from the camera centre ``C`` and mapped onto the plane (as the
verified transform maps an image outline), a convex piece becomes the convex hull of its
vertices' central projections, a through hole the intersection of its bottom and top openings'
projections (light passes only where both let it), a sphere the projection of the circle where
the cone from ``C`` touches it. With no camera model (or the height correction switched off) the
projection is orthographic: the silhouette is the footprint.

The body frame (yaw 0): a polygon has a vertex on +x (hexagon, triangle), a square has its sides
along the axes; a bolt's +x is its axis from the shank end toward the head and its origin is the
footprint of the axis point halfway between the shank end and the head's end face; a plate's
+x is its length, its holes in catalogue order along +x.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import numpy as np

from metro.robot.vision import kernels
from metro.robot.vision.shape import union_area

if TYPE_CHECKING:
    from metro.robot.parts import Part

__all__ = ["Body", "Silhouette", "body_of", "silhouette", "silhouette_holes", "symmetry_of"]

MAX_LIT_WALL_SIDES = 8  # prisms of up to this many sides have their walls tried one by one
CIRCLE_SIDES = 72  # polygon standing in for a circle: area low by 0.13 %, radius by 0.1 %


def regular_polygon(n: int, circumradius: float, phase: float = 0.0) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(n) / n
    return circumradius * np.column_stack([np.cos(a), np.sin(a)])


def hole_polygon(shape: str, size: float) -> np.ndarray:
    """A hole's (or a footprint's) outline (m, 2) mm around its centre, counter-clockwise."""
    if shape == "circle":
        return regular_polygon(CIRCLE_SIDES, size / 2)
    if shape == "triangle":  # size = edge, vertex on +x
        return regular_polygon(3, size / math.sqrt(3))
    if shape == "square":  # size = edge, sides along the axes
        return regular_polygon(4, size / math.sqrt(2), math.pi / 4)
    if shape == "hexagon":  # size = across flats, vertex on +x
        return regular_polygon(6, size / math.sqrt(3))
    raise ValueError(f"unknown outline shape {shape!r}")


SOLID_OUTLINE = {
    "sphere": "circle",
    "cube": "square",
    "hex_prism": "hexagon",
    "tri_prism": "triangle",
}


def symmetry_of(part: Part) -> int:
    """Rotational symmetry order of the part's footprint (0: a circle, yaw undefined)."""
    if part.kind in ("washer",) or (part.kind == "solid" and part.shape == "sphere"):
        return 0
    if part.kind == "nut":
        return 6
    if part.kind == "solid":
        return {"cube": 4, "hex_prism": 6, "tri_prism": 3}[part.shape]
    return 1  # bolt, plate: the yaw is a direction


@dataclass(frozen=True, eq=False)
class Body:
    """A part's body in its frame: convex pieces (m, 3), through holes (bottom, top) (m, 3)."""

    pieces: tuple[np.ndarray, ...]
    holes: tuple[tuple[np.ndarray, np.ndarray], ...]
    sphere_radius: float | None = None
    sphere_centre_z: float | None = None  # default: the radius (resting on the plane)

    @cached_property
    def stacked(self) -> tuple[np.ndarray, list[slice]]:
        """Every piece's and hole's (bottom, top) vertices in one (n, 3) array, and the slice
        of each in it (posed and projected in one go per pose)."""
        arrays = [*self.pieces, *(a for hole in self.holes for a in hole)]
        if not arrays:
            return np.zeros((0, 3)), []
        ends = np.cumsum([len(a) for a in arrays]).tolist()
        return np.vstack(arrays), [slice(e - len(a), e) for a, e in zip(arrays, ends, strict=True)]

    @cached_property
    def stacked_xyz(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`stacked`'s points' x, y and z, each contiguous: a pose is then one kernel
        call (:func:`~.kernels.pose_project`)."""
        points = self.stacked[0]
        return tuple(np.ascontiguousarray(points[:, k]) for k in range(3))

    def top_faces(self) -> Body:
        """What front light shows of a shiny, flat-topped part: its top faces and the top
        openings of its holes (the walls, lit at a grazing angle, are darker than the table)."""

        def top(points: np.ndarray) -> np.ndarray:
            return points[points[:, 2] >= points[:, 2].max() - 1e-9]

        return Body(
            tuple(top(p) for p in self.pieces),
            tuple((t, t) for _, t in self.holes),
            self.sphere_radius,
            self.sphere_centre_z,
        )

    def lit_walls(
        self, nadir_mm: np.ndarray, centre: Sequence[float] | np.ndarray, theta: float
    ) -> list[Body]:
        """What front light may show of a flat-topped prism at a pose: its top face and, of
        the walls the camera sees (those facing the nadir ``nadir_mm`` (2,)), any subset
        (each wall is one flat face, lit as a whole or not at all: it is brighter than the
        table beside it, or not); its holes through (their inner walls lit) or only their
        top openings. [] for a body that is not one prism."""
        if len(self.pieces) != 1 or self.sphere_radius is not None:
            return []
        prism = self.pieces[0]
        k = len(prism) // 2
        if k > MAX_LIT_WALL_SIDES:  # a cylinder (a washer): its wall is not a few flat faces
            return []
        bottom, top = prism[:k], prism[k:]
        if not np.allclose(bottom[:, :2], top[:, :2]) or np.ptp(top[:, 2]) > 1e-9:
            return []
        c, s = math.cos(theta), math.sin(theta)
        ring = bottom[:, :2] @ np.array([[c, s], [-s, c]]) + np.asarray(centre)
        nxt = np.roll(ring, -1, axis=0)
        edge = nxt - ring
        area2 = float(np.sum(ring[:, 0] * nxt[:, 1] - nxt[:, 0] * ring[:, 1]))
        outward = np.column_stack([edge[:, 1], -edge[:, 0]]) * (1.0 if area2 > 0 else -1.0)
        seen = np.flatnonzero(
            np.einsum("ij,ij->i", outward, np.asarray(nadir_mm) - (ring + nxt) / 2) > 1e-9
        )
        walls = [
            np.vstack([bottom[[i, (i + 1) % k]], top[[i, (i + 1) % k]]]) for i in seen.tolist()
        ]
        hole_options = [tuple((t, t) for _, t in self.holes)]
        if self.holes:
            hole_options.append(self.holes)
        out = []
        for mask in range(1 << len(walls)):
            pieces = (top, *(w for j, w in enumerate(walls) if mask >> j & 1))
            out.extend(Body(pieces, holes) for holes in hole_options)
        return out

    def scaled_height(self, scale: float) -> Body:
        """The body with every height multiplied by ``scale`` (a sphere's centre raised)."""
        z = np.array([1.0, 1.0, scale])
        return Body(
            tuple(p * z for p in self.pieces),
            tuple((b * z, t * z) for b, t in self.holes),
            self.sphere_radius,
            None if self.sphere_radius is None else self.sphere_radius * scale,
        )


def _prism(outline: np.ndarray, z0: float, z1: float) -> np.ndarray:
    n = len(outline)
    return np.vstack(
        [np.column_stack([outline, np.full(n, z0)]), np.column_stack([outline, np.full(n, z1)])]
    )


def _bolt_frame(bolt):
    """A bolt's body frame: ``place(a, n, w)`` maps axial ``a`` (from the shank end), ``n``
    across the axis (up) and ``w`` sideways to the body frame's (x, y, z) (n, 3)."""
    t = bolt.axis_tilt_rad
    r = bolt.shank_diameter / 2
    mid = (bolt.length + bolt.head_height) / 2
    cos_t, sin_t = math.cos(t), math.sin(t)

    def place(a, n, w):  # a: one offset or one per point
        out = np.empty((len(n), 3))
        out[:, 0] = (a - mid) * cos_t - n * sin_t
        out[:, 1] = w
        out[:, 2] = r * cos_t + a * sin_t + n * cos_t
        return out

    return place


def bolt_lit_body(
    bolt: Part, half_angle: float, head_flats: int = 1, turn: float = 0.0, taper: float = 0.0
) -> Body:
    """What front light shows of a bolt: the band of its shank whose surface faces up within
    ``half_angle`` (rad; a lit cylinder is bright where it faces the light and as dark as the
    table on its flanks), its middle turned by ``turn`` (rad, toward the body's +y: a lamp to
    one side lights that side), and its head's flats that face up (``head_flats`` 1: the top
    flat; 2: with the slanted one beside it on the side of ``turn``, toward the lamp; 3: with
    both slanted beside it). ``taper`` (rad): the half angle is ``half_angle - taper / 2`` at
    the shank's end and ``half_angle + taper / 2`` at the head (a highlight whose strength
    changes along the shank). The band's half angle, turn and taper are the lighting's, fitted.

    Kept (``LIT_BODY_CACHE`` of them, read-only: shared): a front-lit frame's band solves ask
    for the same bodies again and again (every bolt of a size starts at the same bounds), and
    the same body keeps its stacked points (:attr:`Body.stacked`) computed once."""
    # the turn's sign too: -0.0 == 0.0, but its head is lit on the other side
    return _bolt_lit_body(bolt, half_angle, head_flats, turn, math.copysign(1.0, turn) > 0, taper)


#: How many of the front-lit bolts' lit bodies are kept (:func:`bolt_lit_body`; a diffuse-lit
#: tuning frame asks for 8941, 3418 of them different).
LIT_BODY_CACHE = 8192


@functools.lru_cache(maxsize=LIT_BODY_CACHE)
def _bolt_lit_body(
    bolt: Part, half_angle, head_flats: int, turn, lamp_on_plus_w: bool, taper=0.0
) -> Body:
    return Body(
        (_lit_band(bolt, half_angle, turn, taper), _lit_head(bolt, head_flats, lamp_on_plus_w)),
        (),
    )


def _lit_band(bolt: Part, half_angle, turn, taper=0.0) -> np.ndarray:
    """The shank's band from ``turn - half_angle`` to ``turn + half_angle`` (n, 3), read-only;
    ``taper``: the half angle ``taper / 2`` less at the shank's end, more at the head."""
    r = bolt.shank_diameter / 2
    m = max(3, int(math.ceil((half_angle + abs(taper) / 2) / 0.1)) + 1)
    # both ends' cross-sections in one array; untapered, the same angles
    sections = []
    for half in (half_angle - taper / 2, half_angle + taper / 2):
        if sections and taper == 0:
            sections.append(sections[0])
            continue
        phi = turn + _linspace(-half, half, m)
        sections.append((r * np.cos(phi), r * np.sin(phi)))
    n, w = (np.concatenate(c) for c in zip(*sections, strict=True))
    along, up, cos_t, sin_t = _band_frame(bolt, m)
    band = np.empty((2 * m, 3))  # _bolt_frame's place(), its terms without n kept
    band[:, 0] = along - n * sin_t
    band[:, 1] = w
    band[:, 2] = up + n * cos_t
    band.flags.writeable = False
    return band


@functools.lru_cache(maxsize=256)
def _band_frame(bolt: Part, m: int) -> tuple:
    """The terms of :func:`_bolt_frame`'s ``place`` that do not depend on a band's angles, for
    its ``m`` points at the shank's end then ``m`` at the head: ``(a - mid) cos t`` and
    ``r cos t + a sin t`` (read-only), and ``cos t``, ``sin t``."""
    t = bolt.axis_tilt_rad
    r = bolt.shank_diameter / 2
    mid = (bolt.length + bolt.head_height) / 2
    cos_t, sin_t = math.cos(t), math.sin(t)
    a = np.repeat((0.0, bolt.length), m)
    along, up = (a - mid) * cos_t, r * cos_t + a * sin_t
    along.flags.writeable = up.flags.writeable = False
    return along, up, cos_t, sin_t


def _linspace(start: float, stop: float, m: int) -> np.ndarray:
    """``np.linspace(start, stop, m)`` (m >= 2) to the bit, its steps without its checks."""
    y = np.arange(m, dtype=np.float64) * ((stop - start) / (m - 1))
    y += start
    y[-1] = stop
    return y


#: The directions (rad from up, toward the body's +y) a bolt head's top flat and its two
#: slanted flats beside it face, and their vertices in :func:`_flats_head`'s hexagon (1-2 the
#: top flat, 0-1 the slanted flat on the +w side, 2-3 on the -w side).
HEAD_FLAT_TURNS = (0.0, math.pi / 3, -math.pi / 3)
_HEAD_FLAT_VERTICES = ((1, 2), (0, 1), (2, 3))


def lamp_lit_flats(half_angle: float, turn: float) -> tuple[int, ...]:
    """The head's flats (indices into :data:`HEAD_FLAT_TURNS`) whose normal is within
    ``half_angle`` of ``turn``: lit as the shank's band is (:func:`bolt_lamp_body`)."""
    return tuple(k for k, psi in enumerate(HEAD_FLAT_TURNS) if abs(psi - turn) <= half_angle)


@functools.lru_cache(maxsize=LIT_BODY_CACHE)
def bolt_lamp_body(bolt: Part, half_angle: float, turn: float) -> Body:
    """What one lamp to the side of a bolt shows of it: where its metal faces the lamp's
    direction in the shank's cross-section (``turn``, rad from up toward the body's +y) within
    ``half_angle`` (where its brightness, the lamp's cosine there, crosses the table's): the
    shank's band about ``turn`` (the part of it beyond the camera's limb is hidden, and its
    projection falls inside the outline: the band ends at the limb by itself) and the head's
    flats that face the lamp within the same angle (the same metal, the same cosine:
    :func:`lamp_lit_flats`; none lit: the band alone, one piece, which does not say which end
    is the head). Kept as :func:`bolt_lit_body`'s are (read-only)."""
    band, flats = _lit_band(bolt, half_angle, turn), lamp_lit_flats(half_angle, turn)
    return Body((band, _flats_head(bolt, flats)) if flats else (band,), ())


@functools.lru_cache(maxsize=LIT_BODY_CACHE)
def bolt_shadowed_body(
    bolt: Part, half_angle: float, turn: float, gap: float, flats: tuple[int, ...]
) -> Body:
    """A bolt under a point lamp beyond its head: the head's shadow falls across the shank's
    lit band next to it, so the band (as :func:`bolt_lamp_body`'s, about ``turn`` within
    ``half_angle``) ends ``gap`` mm short of the head, and the head shows its ``flats``
    (indices into :data:`HEAD_FLAT_TURNS`). Kept as :func:`bolt_lit_body`'s are (read-only)."""
    place = _bolt_frame(bolt)
    r = bolt.shank_diameter / 2
    m = max(3, int(math.ceil(half_angle / 0.1)) + 1)
    phi = turn + np.linspace(-half_angle, half_angle, m)
    band = np.vstack([place(a, r * np.cos(phi), r * np.sin(phi)) for a in (0.0, bolt.length - gap)])
    band.flags.writeable = False
    return Body((band, _flats_head(bolt, flats)), ())


@functools.lru_cache(maxsize=256)
def _flats_head(bolt: Part, flats: tuple[int, ...]) -> np.ndarray:
    """The head's ``flats`` (indices into :data:`HEAD_FLAT_TURNS`) as one piece (n, 3),
    read-only."""
    place = _bolt_frame(bolt)
    length, k, af = bolt.length, bolt.head_height, bolt.head_across_flats
    hexagon = regular_polygon(6, af / math.sqrt(3))  # (w, n): vertices at n = 0, +-af/2
    corners = hexagon[sorted({v for f in flats for v in _HEAD_FLAT_VERTICES[f]})]
    head = np.vstack([place(a, corners[:, 1], corners[:, 0]) for a in (length, length + k)])
    head.flags.writeable = False
    return head


@functools.lru_cache(maxsize=256)
def _lit_head(bolt: Part, head_flats: int, lamp_on_plus_w: bool) -> np.ndarray:
    """:func:`bolt_lit_body`'s head (the same for every band): its flats that face up (n, 3)
    (read-only: shared)."""
    toward_lamp = (0, 1) if lamp_on_plus_w else (0, 2)
    return _flats_head(bolt, {1: (0,), 2: toward_lamp, 3: (0, 1, 2)}[head_flats])


def _bolt_body(bolt) -> Body:
    r, length, k, af = (
        bolt.shank_diameter / 2,
        bolt.length,
        bolt.head_height,
        bolt.head_across_flats,
    )
    place = _bolt_frame(bolt)
    ring = regular_polygon(CIRCLE_SIDES // 2, r)  # (w, n)
    shank = np.vstack([place(np.full(len(ring), a), ring[:, 1], ring[:, 0]) for a in (0.0, length)])
    hexagon = regular_polygon(6, af / math.sqrt(3))  # (w, n): flats at n = +-af/2
    head = np.vstack(
        [place(np.full(6, a), hexagon[:, 1], hexagon[:, 0]) for a in (length, length + k)]
    )
    return Body((shank, head), ())


def body_of(part: Part) -> Body:
    """The part's nominal body (see the module docstring for its frame)."""
    kind = part.kind
    if kind == "bolt":
        return _bolt_body(part)
    if kind == "nut":
        hole = hole_polygon("circle", part.hole_diameter)
        return Body(
            (_prism(hole_polygon("hexagon", part.across_flats), 0.0, part.thickness),),
            (
                (
                    _prism(hole, 0.0, 0.0)[: len(hole)],
                    _prism(hole, part.thickness, part.thickness)[: len(hole)],
                ),
            ),
        )
    if kind == "washer":
        hole = hole_polygon("circle", part.inner_diameter)
        return Body(
            (_prism(hole_polygon("circle", part.outer_diameter), 0.0, part.thickness),),
            (
                (
                    _prism(hole, 0.0, 0.0)[: len(hole)],
                    _prism(hole, part.thickness, part.thickness)[: len(hole)],
                ),
            ),
        )
    if kind == "solid":
        if part.shape == "sphere":
            return Body((), (), sphere_radius=part.size / 2)
        outline = hole_polygon(SOLID_OUTLINE[part.shape], part.size)
        return Body((_prism(outline, 0.0, part.height),), ())
    if kind == "plate":
        L, W, T = part.length, part.width, part.thickness
        rect = np.array([[L / 2, W / 2], [-L / 2, W / 2], [-L / 2, -W / 2], [L / 2, -W / 2]])
        holes = []
        for hole, centre in zip(part.holes, part.hole_centres(), strict=True):
            outline = hole_polygon(hole.shape, hole.size) + centre
            n = len(outline)
            holes.append(
                (np.column_stack([outline, np.zeros(n)]), np.column_stack([outline, np.full(n, T)]))
            )
        return Body((_prism(rect, 0.0, T),), tuple(holes))
    raise ValueError(f"unknown part kind {kind!r}")


@dataclass(frozen=True, eq=False)
class Silhouette:
    """A predicted silhouette on the plane: outer convex pieces and hole polygons (mm)."""

    pieces: tuple[np.ndarray, ...]
    holes: tuple[np.ndarray, ...]


def _pose(points: np.ndarray, centre, theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    out = points.copy()
    out[:, 0] = points[:, 0] * c - points[:, 1] * s + centre[0]
    out[:, 1] = points[:, 0] * s + points[:, 1] * c + centre[1]
    return out


def _hull(points_2d: np.ndarray) -> np.ndarray:
    return _hull32(points_2d.astype(np.float32)).astype(np.float64)


def _hull32(points_2d: np.ndarray) -> np.ndarray:
    return cv2.convexHull(points_2d).reshape(-1, 2)


def sphere_limb(s: np.ndarray, r: float, eye_mm: np.ndarray) -> np.ndarray:
    """The circle (``CIRCLE_SIDES`` points, (n, 3) mm, in a fixed order) where the cone from the
    camera centre ``eye_mm`` touches the sphere of centre ``s`` and radius ``r``: its outline."""
    axis = eye_mm - s
    dist = float(np.linalg.norm(axis))
    axis /= dist
    ring_centre = s + axis * (r * r / dist)
    rho = r * math.sqrt(1.0 - (r / dist) ** 2)
    e1 = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    a = 2 * np.pi * np.arange(CIRCLE_SIDES) / CIRCLE_SIDES
    return ring_centre + rho * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)


def silhouette(
    body: Body,
    centre: Sequence[float] | np.ndarray,
    theta: float,
    project: Projector | None,
    holes: bool = True,
) -> Silhouette:
    """The body at pose (``centre`` (2,) mm, ``theta`` rad) as ``project`` maps it to the plane.

    ``project`` maps (n, 3) mm (plane frame, z up) to (n, 2) mm on the plane; None means
    orthographic (the footprint). ``holes`` False: the outer pieces only (no holes; a fit's
    iterations need only those), :func:`silhouette_holes` gives them at the same pose, to the
    bit.
    """
    if body.sphere_radius is not None:
        r = body.sphere_radius
        s = np.array(
            [centre[0], centre[1], r if body.sphere_centre_z is None else body.sphere_centre_z]
        )
        if project is None:
            return Silhouette((regular_polygon(CIRCLE_SIDES, r) + s[:2],), ())
        return Silhouette((_hull(project(sphere_limb(s, r, project.centre_mm))),), ())
    points, where = body.stacked
    n = len(body.pieces)
    stop = where[n - 1].stop if n and not holes else len(points)
    flat32 = _flat32(body, centre, theta, project, slice(0, stop))
    pieces = tuple(_hull32(flat32[w]).astype(np.float64) for w in where[:n])
    return Silhouette(pieces, _hole_polygons(flat32, where[n:]) if holes else ())


def silhouette_area(
    body: Body, centre: Sequence[float] | np.ndarray, theta: float, project: Projector | None
) -> float:
    """The area (mm^2) of :func:`silhouette`'s pieces' union (holes not taken out), to the bit
    (:func:`~.shape.union_area`), the pieces' hulls handed on in float32 (their float64 copies
    hold the same values): a front-lit bolt's band is solved for its area, thousands a frame."""
    if body.sphere_radius is not None or not body.pieces:
        return union_area(silhouette(body, centre, theta, project).pieces)
    where = body.stacked[1]
    n = len(body.pieces)
    flat32 = _flat32(body, centre, theta, project, slice(0, where[n - 1].stop))
    return union_area([_hull32(flat32[w]) for w in where[:n]])


def silhouette_holes(
    body: Body, centre: Sequence[float] | np.ndarray, theta: float, project: Projector | None
) -> tuple[np.ndarray, ...]:
    """:func:`silhouette`'s holes alone (the hole openings posed, not the pieces), the same to
    the bit."""
    if not body.holes or body.sphere_radius is not None:
        return ()
    where = body.stacked[1][len(body.pieces) :]
    start = where[0].start
    flat32 = _flat32(body, centre, theta, project, slice(start, None))
    return _hole_polygons(flat32, [slice(w.start - start, w.stop - start) for w in where])


def _flat32(body: Body, centre, theta: float, project: Projector | None, part: slice):
    """The body's stacked points ``part`` posed and projected, (m, 2) float32 (the hulls are
    taken in float32, ``cv2.convexHull``); each point's the same whatever the slice."""
    if project is None:
        return _pose(body.stacked[0][part], centre, theta)[:, :2].astype(np.float32)
    x, y, z = (a[part] for a in body.stacked_xyz)  # posed and projected in one go
    c, s = math.cos(theta), math.sin(theta)
    return kernels.pose_project(
        x, y, z, float(centre[0]), float(centre[1]), c, s, project.centre_mm
    )


def _hole_polygons(flat32: np.ndarray, where: Sequence[slice]) -> tuple[np.ndarray, ...]:
    """Each through hole's (bottom, top) openings' hulls intersected (light passes only where
    both let it); an empty (0, 2) where they do not overlap."""
    holes = []
    for k in range(len(where) // 2):
        a = _hull32(flat32[where[2 * k]])
        b = _hull32(flat32[where[2 * k + 1]])
        area, inter = cv2.intersectConvexConvex(a, b)
        holes.append(
            np.zeros((0, 2))
            if inter is None or area <= 0
            else inter.reshape(-1, 2).astype(np.float64)
        )
    return tuple(holes)


@dataclass(frozen=True, eq=False)
class Projector:
    """Central projection from a camera centre (3,) mm (plane frame, z up) onto z = 0."""

    centre_mm: np.ndarray

    def __call__(self, points_mm: np.ndarray) -> np.ndarray:
        c = self.centre_mm
        scale = c[2] / (c[2] - points_mm[:, 2])
        return c[:2] + (points_mm[:, :2] - c[:2]) * scale[:, None]

    def posed(
        self, points: np.ndarray, centre: Sequence[float] | np.ndarray, theta: float
    ) -> np.ndarray:
        """``self(_pose(points, centre, theta))`` (n, 2) mm, to the bit, in fewer passes."""
        c, s = math.cos(theta), math.sin(theta)
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        cam = self.centre_mm
        scale = cam[2] / (cam[2] - z)
        out = np.empty((len(points), 2))
        out[:, 0] = cam[0] + (x * c - y * s + centre[0] - cam[0]) * scale
        out[:, 1] = cam[1] + (x * s + y * c + centre[1] - cam[1]) * scale
        return out
