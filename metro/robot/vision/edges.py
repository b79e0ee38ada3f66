"""Front light: a located part's pose and sizes refined against the image's edges.

Under front light the thresholded outline is the lit faces', not the body's: a face's edge is
placed where its blurred step crosses the region's level, a fraction of its contrast that
differs from face to face, and a coloured region grows by its faint fringes (the solids'
sizes 0.8-1.4 % large on the tuning seeds, a dim nut's hole 3-18 %). The geometry does not
depend on the lighting: once a part is classified and its pose roughly known, the edges of its
body are predicted where they are (its top face's outline, the bottom edges of the walls the
camera sees, its holes' top rims, all projected from the camera centre at their heights), and
each is looked for in the grey image along its normal: a blurred step's gradient peaks at the
step whatever its two levels (the lens' blur is symmetric), so the peak's sub-pixel position is
the edge. Not every predicted edge is a brightness step under every lamp (a wall lit like the
table beside it has none): an edge is used where the gradient's extremum exceeds the noise's
(``ACCEPT_NOISE`` sigmas of the gradient estimate, from the frame's measured noise,
:func:`noise_model`), with the sign its edge has elsewhere (a face's step against its neighbour
keeps its sign along the edge; a shadow's or a highlight's edge that strays into the window
does not), clear of the other predicted edges (``CLEAR_PX``: two steps' gradients overlap).

The pose (footprint centre, yaw) and one scale per dimension (each polygon's size, a plate's
length and width) are fitted by least squares to the edges found, robustly (Tukey's biweight),
re-predicting and re-measuring until the steps are small. Each dimension is measured by the
edges that bound it: a nut's across flats by its top hexagon's, its hole's diameter by its top
rim's. The refinement is kept only when every parameter is determined to better than the
targets (``MAX_SE_MM``, ``MAX_SE_RAD``, ``MAX_SE_SCALE``) by enough edges; a dimension whose
edges are not seen keeps its earlier measure, a part whose pose is not determined keeps its
earlier pose. The class is never changed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from metro.robot.vision.silhouette import (
    SOLID_OUTLINE,
    _bolt_frame,
    hole_polygon,
    sphere_limb,
    symmetry_of,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

    from metro.robot.parts import Part
    from metro.robot.vision.locate import Located
    from metro.robot.vision.silhouette import Projector
    from metro.robot.vision.view import PlaneView

__all__ = [
    "EdgeFit",
    "fit_edges",
    "noise_model",
    "refine_bolt_length",
    "refine_bolt_yaw",
    "refine_frame",
    "refine_located",
]

#: Edge samples along each predicted edge, this far apart in the image (px).
SAMPLE_SPACING_PX = 2.0
#: Each sample's profile is the mean of profiles this far to either side along the edge (px).
TANGENT_OFFSETS_PX = (-1.0, 0.0, 1.0)
#: The profile along the normal: this far either side of the prediction (px), in steps of...
SEARCH_PX = 4.0
PROFILE_STEP_PX = 0.25
#: The gradient along the normal: the difference of the profile this far apart (px).
GRADIENT_BASE_PX = 1.0
#: A sample nearer than this to another predicted edge (or a corner) is not used (px): a
#: blurred step's gradient is down to 1e-3 of its peak 2.6 blur sigmas (1.8 px) away.
CLEAR_PX = 2.5
#: A ring of more sides than this is a circle's polygon (one smooth edge).
SMOOTH_SIDES = 12
#: A step's gradient this far inside its peak (px) is below this fraction of it: with the
#: optics' 0.7 px blur and the profile's own smoothing (1 px difference, bilinear, the pixel)
#: its spread is ~0.9 px, and exp(-2^2 / (2 0.9^2)) = 0.085.
STEP_TAIL_PX = 2.0
STEP_TAIL = 0.25
#: An 8-bit sensor's clipped level (a profile reaching it is saturated there), and how near
#: a gradient's peak it may not be reached (px).
SATURATED = 254.5
CLIPPED_PX = 0.75
#: A gradient extremum is an edge when it exceeds this many sigmas of its noise.
ACCEPT_NOISE = 5.0
#: Fitting stops when the pose moves less than this (mm, rad) and the scales less than this.
STEP_MM, STEP_RAD, STEP_SCALE = 0.002, 2e-5, 2e-5
OUTER_ITERATIONS = 4
TUKEY_C = 4.685
#: A fitted parameter is kept only when its standard error is below these (the targets are
#: 0.10 mm RMS, 1 deg, 0.5 % of a size) and its edges are at least MIN_SAMPLES.
MAX_SE_MM = 0.03
MAX_SE_RAD = math.radians(0.5)
MAX_SE_SCALE = 0.0025
MIN_SAMPLES = 12
#: A scale determined only to within LOOSE_SE_SCALE replaces the outline's measure when the two
#: differ by more than LOOSE_DISAGREE of its standard errors.
#: and by at least twice the target (an outline's measure within it is kept: a small hole's
#: rim has biases its edges' scatter does not show, a few tenths of a per cent).
LOOSE_SE_SCALE = 0.01
LOOSE_DISAGREE = 4.0
LOOSE_MIN_GAP = 0.01
#: ... and the move it makes is within what the outline's fit can be off by.
MAX_MOVE_MM = 1.5
MAX_TURN_RAD = math.radians(4.0)
MAX_SCALE = 0.06


def noise_model(gray: np.ndarray) -> tuple[float, float]:
    """The frame's noise as ``sigma^2 = a + b g`` (grey levels), measured on it: the spread
    (MAD) of horizontally adjacent pixels' differences, in bins of their level, every 4th row
    (edges and texture are few of them; the MAD ignores them), fitted by least squares."""
    g = gray[::4].astype(np.float32)
    d = (g[:, 1:] - g[:, :-1]).ravel()
    level = ((g[:, 1:] + g[:, :-1]) / 2).ravel()
    edges = np.arange(0, 257, 16)
    which = np.digitize(level, edges) - 1
    xs, ys, ws = [], [], []
    for k in range(len(edges) - 1):
        sel = d[which == k]
        if len(sel) < 500:
            continue
        mad = float(np.median(np.abs(sel - np.median(sel))))
        s = 1.4826 * mad / math.sqrt(2.0)
        xs.append((edges[k] + edges[k + 1]) / 2)
        ys.append(s * s)
        ws.append(len(sel))
    if not xs:
        return 4.0, 0.0
    if len(xs) == 1:
        return ys[0], 0.0
    x, y, w = np.array(xs), np.array(ys), np.sqrt(np.array(ws, float))
    b, a = np.polyfit(x, y, 1, w=w)
    a = max(float(a), 0.25)  # a rounding's noise at least (1/sqrt(12) level)
    return a, max(float(b), 0.0)


@dataclass(frozen=True)
class _Polygon:
    """One outline of the body, in its frame: its vertices (n, 2) at yaw 0, the heights of its
    top and bottom rings, whether it is a hole, and the parameter(s) that scale it: ``scale``
    the index of its isotropic scale, or ``scale_xy`` (index along x, index along y)."""

    vertices: np.ndarray
    top: float
    hole: bool
    centre: np.ndarray
    scale: int | None = None
    scale_xy: tuple[int, int] | None = None
    sphere: bool = False  # a sphere's limb (``vertices`` unused; its radius is ``top`` / 2)


@dataclass(frozen=True)
class _Model:
    polygons: tuple[_Polygon, ...]
    size_keys: tuple[str, ...]  # the dimension each scale parameter measures
    nominal: tuple[float, ...]


def _model_of(part) -> _Model | None:
    """The edges of a flat-topped prism (nut, washer, cube, hexagonal and triangular prism,
    plate) and their size parameters; None for the others (bolts, spheres)."""
    kind = part.kind
    origin = np.zeros(2)
    if kind == "nut":
        outer = hole_polygon("hexagon", part.across_flats)
        hole = hole_polygon("circle", part.hole_diameter)
        h = part.thickness
        return _Model(
            (_Polygon(outer, h, False, origin, 0), _Polygon(hole, h, True, origin, 1)),
            ("across_flats", "hole_diameter"),
            (part.across_flats, part.hole_diameter),
        )
    if kind == "washer":
        h = part.thickness
        return _Model(
            (
                _Polygon(hole_polygon("circle", part.outer_diameter), h, False, origin, 0),
                _Polygon(hole_polygon("circle", part.inner_diameter), h, True, origin, 1),
            ),
            ("outer_diameter", "inner_diameter"),
            (part.outer_diameter, part.inner_diameter),
        )
    if kind == "solid" and part.shape in ("cube", "hex_prism", "tri_prism"):
        outline = hole_polygon(SOLID_OUTLINE[part.shape], part.size)
        return _Model((_Polygon(outline, part.height, False, origin, 0),), ("size",), (part.size,))
    if kind == "solid" and part.shape == "sphere":
        limb = _Polygon(np.zeros((0, 2)), part.size, False, origin, 0, sphere=True)
        return _Model((limb,), ("size",), (part.size,))
    if kind == "plate":
        L, W, T = part.length, part.width, part.thickness
        rect = np.array([[L / 2, W / 2], [-L / 2, W / 2], [-L / 2, -W / 2], [L / 2, -W / 2]])
        polys = [_Polygon(rect, T, False, origin, scale_xy=(0, 1))]
        keys, nominal = ["length", "width"], [L, W]
        for k, (hole, centre) in enumerate(zip(part.holes, part.hole_centres(), strict=True)):
            polys.append(
                _Polygon(hole_polygon(hole.shape, hole.size) + centre, T, True, centre, 2 + k)
            )
            keys.append(f"hole{k}")
            nominal.append(hole.size)
        return _Model(tuple(polys), tuple(keys), tuple(nominal))
    return None


def _rings(model: _Model, centre, theta: float, params: np.ndarray, project) -> list:
    """Each polygon's (top ring, bottom ring) (n, 2) on the plane at the pose moved by
    ``params`` (dx, dy, dtheta, scales...)."""
    c = (centre[0] + params[0], centre[1] + params[1])
    t = theta + params[2]
    out = []
    for poly in model.polygons:
        if poly.sphere:
            limb = _limb(poly.top / 2 * (1.0 + params[3 + poly.scale]), c, project)
            out.append((limb, limb))
            continue
        v = poly.vertices - poly.centre
        if poly.scale is not None:
            v = v * (1.0 + params[3 + poly.scale])
        else:
            i, j = poly.scale_xy
            v = v * np.array([1.0 + params[3 + i], 1.0 + params[3 + j]])
        v = v + poly.centre
        n = len(v)
        pts = np.vstack(
            [np.column_stack([v, np.full(n, poly.top)]), np.column_stack([v, np.zeros(n)])]
        )
        flat = project.posed(pts, c, t)
        out.append((flat[:n], flat[n:]))
    return out


def _limb(radius: float, centre, project) -> np.ndarray:
    """A sphere's outline on the plane (``CIRCLE_SIDES``, (n, 2), always in the same order): the
    circle where the cone from the camera centre touches it (:func:`~.silhouette.sphere_limb`,
    as :func:`~.silhouette.silhouette` has it), projected without the hull's reordering."""
    s = np.array([centre[0], centre[1], radius])
    return project(sphere_limb(s, radius, project.centre_mm))


def _orientation(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@dataclass(frozen=True)
class _Samples:
    """Edge samples: the ring (polygon index, 0 top / 1 bottom), segment index and fraction
    along it; each sample's plane point, unit outward normal (from the part's material), its
    edge's id (for the sign's consistency) and its scale parameter (or -1)."""

    poly: np.ndarray
    ring: np.ndarray
    seg: np.ndarray
    frac: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    edge_id: np.ndarray  # the face boundary it lies on (its sign is that boundary's)
    window: np.ndarray  # the search's half-width (px) for each sample
    expect: np.ndarray  # the step's sign along the outward normal where known (-1), else 0
    ramp: np.ndarray  # a sphere's limb: its shading steepens into it (checked: STEP_TAIL)
    #: the edge's curvature in the image (1/px), positive where its centre of curvature lies
    #: along the normal (a hole's rim), negative on the material's side (a disc's limb)
    curvature: np.ndarray | None = None


def _line_samples(points: np.ndarray, normal, tangent, expect: float) -> _Samples:
    """Samples at ``points`` along one straight edge (its normal and tangent the same at each),
    not of a body's polygons; ``expect``: the step's sign along ``normal``, or 0 (either)."""
    n = len(points)
    zeros = np.zeros(n, np.intp)
    return _Samples(
        poly=zeros,
        ring=zeros,
        seg=zeros,
        frac=np.zeros(n),
        point=points,
        normal=np.tile(normal, (n, 1)),
        tangent=np.tile(tangent, (n, 1)),
        edge_id=zeros,
        window=np.full(n, SEARCH_PX),
        expect=np.full(n, expect),
        ramp=np.zeros(n, bool),
        curvature=np.zeros(n),
    )


def _segments_dist(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (n, m) of each point to each segment (a, b)."""
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-18)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip((rel * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.hypot(*(points[:, None, :] - closest).transpose(2, 0, 1))


def _samples(model: _Model, rings, nadir: np.ndarray, mm_per_px: float) -> _Samples | None:
    """The edges to look for at the predicted pose: every polygon's top ring; the bottom edges of
    the outer walls that face the nadir (seen); and, for the clearance, the vertical edges of
    the seen walls and the holes' bottom rims as well (real steps too, not fitted)."""
    used = []  # (poly index, ring, segment, a, b, outward normal)
    others = []  # (a, b): further edges, for the clearance only
    for k, (poly, (top, bottom)) in enumerate(zip(model.polygons, rings, strict=True)):
        n = len(top)
        ccw = _orientation(top) > 0
        for ring_index, ring in ((0, top), (1, bottom)):
            nxt = np.roll(ring, -1, axis=0)
            edge = nxt - ring
            outward = np.column_stack([edge[:, 1], -edge[:, 0]]) * (1.0 if ccw else -1.0)
            outward /= np.maximum(np.hypot(outward[:, 0], outward[:, 1]), 1e-12)[:, None]
            if poly.hole:
                outward = -outward  # from the material into the hole
            for i in range(n):
                a, b = ring[i], nxt[i]
                if poly.sphere and ring_index == 1:
                    break  # a sphere has no walls
                mid = (a + b) / 2
                if ring_index == 0:
                    # against the table (an outer edge whose wall is hidden, a sphere's limb) a
                    # front-lit part's face is brighter: its step falls outward
                    hidden = not poly.hole and (
                        poly.sphere
                        or float(np.dot(outward[i], nadir - (bottom[i] + bottom[(i + 1) % n]) / 2))
                        <= 0
                    )
                    used.append((k, 0, i, a, b, outward[i], -1.0 if hidden else 0.0))
                    continue
                # a wall facing the nadir is seen (an outer wall whose outward normal points
                # at it; a hole's wall on its far side, whose normal into the hole points away)
                facing = float(np.dot(-outward[i] if poly.hole else outward[i], nadir - mid))
                if facing > 0 and not poly.hole:
                    used.append((k, 1, i, a, b, outward[i], 0.0))
                    others.append((ring[i], top[i]))
                    others.append((nxt[i], top[(i + 1) % n]))
                elif poly.hole and facing < 0:
                    others.append((a, b))
    if not used:
        return None
    seg_a = np.array([u[3] for u in used])
    seg_b = np.array([u[4] for u in used])
    all_a = np.vstack([seg_a, *(np.array([o[0] for o in others])[None] if others else [])])
    all_b = np.vstack([seg_b, *(np.array([o[1] for o in others])[None] if others else [])])
    all_a = all_a.reshape(-1, 2)
    all_b = all_b.reshape(-1, 2)
    rows = []
    run = {}  # (polygon, ring) -> arc length (px) sampled so far: a circle's short segments
    for e, (k, ring, i, a, b, normal, expect) in enumerate(used):
        length_px = float(np.hypot(*(b - a))) / mm_per_px
        start = run.get((k, ring), 0.0)
        run[(k, ring)] = start + length_px
        first = math.ceil(start / SAMPLE_SPACING_PX - 0.5) + 0.5
        at = np.arange(first, (start + length_px) / SAMPLE_SPACING_PX, 1.0) * SAMPLE_SPACING_PX
        # a face's step keeps its sign along a straight edge, or along 30 deg of a circle's
        group = e if len(rings[k][0]) <= SMOOTH_SIDES else (k, ring, i * 12 // len(rings[k][0]))
        for f in ((at - start) / length_px).tolist():
            rows.append((k, ring, i, f, e, normal, hash(group), expect))
    if not rows:
        return None
    poly = np.array([r[0] for r in rows])
    ring = np.array([r[1] for r in rows])
    seg = np.array([r[2] for r in rows])
    frac = np.array([r[3] for r in rows])
    edge_id = np.array([r[4] for r in rows])
    normal = np.array([r[5] for r in rows])
    group = np.array([r[6] for r in rows])
    expect = np.array([r[7] for r in rows])
    ramp = np.array([model.polygons[r[0]].sphere for r in rows])
    point = seg_a[edge_id] + frac[:, None] * (seg_b[edge_id] - seg_a[edge_id])
    curvature = _curvature(rings, poly, ring, point, normal, mm_per_px)
    tangent = np.column_stack([-normal[:, 1], normal[:, 0]])
    dist = _segments_dist(point, all_a, all_b)
    dist[np.arange(len(point)), edge_id] = np.inf  # its own edge
    # and, on a circle's polygon (one smooth edge, no corners), its ring's other segments
    ring_of = np.array([(u[0], u[1]) for u in used])
    for k, r in {tuple(x) for x in ring_of.tolist()}:
        if len(rings[k][0]) > SMOOTH_SIDES:
            on = (poly == k) & (ring == r)
            same = np.flatnonzero((ring_of[:, 0] == k) & (ring_of[:, 1] == r))
            dist[np.ix_(np.flatnonzero(on), same)] = np.inf
    nearest = dist.min(axis=1) / mm_per_px
    keep = nearest >= CLEAR_PX
    window = np.minimum(SEARCH_PX, 0.6 * nearest)
    sel = np.flatnonzero(keep)
    if len(sel) == 0:
        return None
    return _Samples(
        poly[sel],
        ring[sel],
        seg[sel],
        frac[sel],
        point[sel],
        normal[sel],
        tangent[sel],
        group[sel],
        window[sel],
        expect[sel],
        ramp[sel],
        curvature[sel],
    )


def _curvature(rings, poly, ring, point, normal, mm_per_px: float) -> np.ndarray:
    """Each sample's edge curvature in the image (1/px, signed as :class:`_Samples` has it): a
    circle's polygon (more than ``SMOOTH_SIDES`` sides) is a circle of its circumradius about
    its centre; a polygon's sides are straight (0)."""
    out = np.zeros(len(poly))
    for k, r in {(int(a), int(b)) for a, b in zip(poly.tolist(), ring.tolist(), strict=True)}:
        pts = rings[k][r]
        if len(pts) <= SMOOTH_SIDES:
            continue
        side = float(np.mean(np.hypot(*(np.roll(pts, -1, axis=0) - pts).T))) / mm_per_px
        sel = (poly == k) & (ring == r)
        toward = np.einsum("ij,ij->i", normal[sel], pts.mean(axis=0) - point[sel]) > 0
        out[sel] = np.where(toward, 1.0, -1.0) * 2.0 * math.sin(math.pi / len(pts)) / side
    return out


def _turned(s: _Samples, rings) -> _Samples:
    """The samples with their normals and tangents from their segments on ``rings`` (the
    pose moved: the edges turned), each on the same side as before."""
    a = np.empty((len(s.poly), 2))
    b = np.empty((len(s.poly), 2))
    for k in np.unique(s.poly).tolist():
        for r in (0, 1):
            sel = (s.poly == k) & (s.ring == r)
            if sel.any():
                ring = rings[k][r]
                a[sel], b[sel] = ring[s.seg[sel]], ring[(s.seg[sel] + 1) % len(ring)]
    edge = b - a
    normal = np.column_stack([edge[:, 1], -edge[:, 0]])
    normal /= np.maximum(np.hypot(normal[:, 0], normal[:, 1]), 1e-12)[:, None]
    normal[np.einsum("ij,ij->i", normal, s.normal) < 0] *= -1.0
    tangent = np.column_stack([-normal[:, 1], normal[:, 0]])
    return replace(s, normal=normal, tangent=tangent)


def _sample_points(rings, s: _Samples) -> np.ndarray:
    """The samples' plane points (n, 2) on ``rings`` (their fractions along their segments)."""
    out = np.empty((len(s.poly), 2))
    for k in np.unique(s.poly).tolist():
        for r in (0, 1):
            sel = (s.poly == k) & (s.ring == r)
            if not sel.any():
                continue
            ring = rings[k][r]
            a = ring[s.seg[sel]]
            b = ring[(s.seg[sel] + 1) % len(ring)]
            out[sel] = a + s.frac[sel, None] * (b - a)
    return out


def _float32(gray: np.ndarray) -> np.ndarray:
    """The grey image as float32 (the edge profiles' sampling type), copied only if it is not."""
    return gray if gray.dtype == np.float32 else gray.astype(np.float32)


class ImageMap:
    """Plane mm -> image px for the points near one part: a local affine inverse of the view's
    map refined by Newton steps through it (``view.lookup``)."""

    def __init__(self, view: PlaneView, size: tuple[int, int], centre_mm: np.ndarray) -> None:
        self.view, self.size = view, size
        # the map's local affine, from a small grid around the part's centre, seeded by the
        # nadir's scale (px of a mm) and refined once
        self.A = np.eye(2) / 0.25
        self.u0 = np.zeros(2)
        guess = self._affine_inverse(centre_mm)
        for _ in range(3):
            probe = guess + np.array([[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]])
            mm = view.lookup(probe, size)
            J = np.column_stack([(mm[1] - mm[0]) / 8.0, (mm[2] - mm[0]) / 8.0])  # d mm / d px
            self.A = np.linalg.inv(J)
            self.u0 = guess - self.A @ mm[0]
            guess = self._affine_inverse(centre_mm)

    def _affine_inverse(self, mm: np.ndarray) -> np.ndarray:
        return mm @ self.A.T + self.u0

    def to_image(self, mm: np.ndarray) -> np.ndarray:
        u = self._affine_inverse(mm)
        for _ in range(2):
            u = u + (mm - self.view.lookup(u, self.size)) @ self.A.T
        return u

    def to_plane(self, px: np.ndarray) -> np.ndarray:
        return self.view.lookup(px, self.size)


def _profiles(gray32: np.ndarray, u: np.ndarray, m: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Grey profiles (n, k) along the image normals ``m`` (n, 2) through ``u`` (n, 2), each the
    mean of the profiles at ``TANGENT_OFFSETS_PX`` along ``e``; bilinear."""
    s = np.arange(
        -SEARCH_PX - GRADIENT_BASE_PX, SEARCH_PX + GRADIENT_BASE_PX + 1e-9, PROFILE_STEP_PX
    )
    total = None
    for a in TANGENT_OFFSETS_PX:
        base = u + a * e
        x = (base[:, None, 0] + s[None, :] * m[:, None, 0]).astype(np.float32)
        y = (base[:, None, 1] + s[None, :] * m[:, None, 1]).astype(np.float32)
        g = cv2.remap(gray32, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        total = g if total is None else total + g
    return total / len(TANGENT_OFFSETS_PX), s


def _gradient_noise_gain() -> float:
    """The gradient estimate's noise for unit white pixel noise (its standard deviation), by
    the operator itself on a noise image: the bilinear weights and the averages, exactly."""
    rng = np.random.default_rng(0)
    noise = rng.standard_normal((200, 200)).astype(np.float32)
    n = 400
    u = rng.uniform(40, 160, (n, 2))
    ang = rng.uniform(0, 2 * np.pi, n)
    m = np.column_stack([np.cos(ang), np.sin(ang)])
    e = np.column_stack([-m[:, 1], m[:, 0]])
    g, _ = _profiles(noise, u, m, e)
    step = int(round(GRADIENT_BASE_PX / PROFILE_STEP_PX / 2))
    grad = g[:, 2 * step :] - g[:, : -2 * step]
    return float(grad.std())


_NOISE_GAIN: list[float] = []


def _curved_edge_px2() -> float:
    """How far (px) a curved step's gradient peaks inside it, toward its centre of curvature,
    per unit curvature (1/px): its blur (the optics', ``locate.FRONT_BLUR_PX``, and the pixel's
    area, 1/12 px^2) as a Gaussian of variance ``v`` puts the peak of a circle's radial gradient
    at ``R - v / (2 R)`` (the kernel's integral over the circle grows toward its centre), and
    each profile at a tangent offset ``a`` (``TANGENT_OFFSETS_PX``) meets the circle ``a^2 /
    (2 R)`` nearer its centre: ``(v + mean(a^2)) / 2``, 0.62 px^2 (measured by the operator on
    drawn discs of radius 8-20 px: 0.52-0.64). A hole of 10 px radius is otherwise measured 0.6 %
    small, a disc too."""
    from metro.robot.vision.locate import FRONT_BLUR_PX

    v = FRONT_BLUR_PX**2 + 1.0 / 12.0
    return (v + float(np.mean(np.square(TANGENT_OFFSETS_PX)))) / 2.0


def _noise_gain() -> float:
    if not _NOISE_GAIN:
        _NOISE_GAIN.append(_gradient_noise_gain())
    return _NOISE_GAIN[0]


def _find_edges(
    gray32, imap: ImageMap, s: _Samples, points: np.ndarray, noise, signed: bool = False
) -> tuple:
    """Each sample's edge displacement along its normal (mm on the plane; nan: no edge) and the
    step's sign. ``signed``: the strongest step of the sample's ``expect`` sign is looked for
    (not the strongest step, then checked for its sign)."""
    eps = 0.05
    u = imap.to_image(points)
    un = imap.to_image(points + eps * s.normal)
    ut = imap.to_image(points + eps * s.tangent)
    e = ut - u
    e /= np.hypot(e[:, 0], e[:, 1])[:, None]
    m = np.column_stack([e[:, 1], -e[:, 0]])
    flip = np.einsum("ij,ij->i", m, un - u) < 0
    m[flip] = -m[flip]
    g, positions = _profiles(gray32, u, m, e)
    step = int(round(GRADIENT_BASE_PX / PROFILE_STEP_PX / 2))
    grad = (g[:, 2 * step :] - g[:, : -2 * step]) / GRADIENT_BASE_PX
    at = positions[step:-step]
    a, b = noise
    level = np.maximum(g.max(axis=1), 0.0)
    sigma = np.sqrt(a + b * level) * _noise_gain() / GRADIENT_BASE_PX
    inside = np.abs(at)[None, :] <= s.window[:, None]
    mag = np.where(inside, np.abs(grad), -1.0)
    if signed:
        mag = np.where(np.sign(grad) == s.expect[:, None], mag, -1.0)
    peak = mag.argmax(axis=1)
    rows = np.arange(len(peak))
    value = grad[rows, peak]
    ok = (np.abs(value) >= ACCEPT_NOISE * sigma) & (peak > 0) & (peak < len(at) - 1)
    ok &= (
        inside[rows, np.clip(peak - 1, 0, None)]
        & inside[rows, np.clip(peak + 1, None, len(at) - 1)]
    )
    p = np.clip(peak, 1, len(at) - 2)
    y0, y1, y2 = (np.abs(grad[rows, p + d]) for d in (-1, 0, 1))
    # the peak of a Gaussian-shaped gradient: a parabola through the logs (exact for a Gaussian)
    l0, l1, l2 = (np.log(np.maximum(y, 1e-6)) for y in (y0, y1, y2))
    denom = l0 - 2 * l1 + l2
    off = np.where(denom < 0, 0.5 * (l0 - l2) / np.where(denom < 0, denom, -1.0), 0.0)
    ok &= np.abs(off) <= 1.0
    ok &= (s.expect == 0) | (np.sign(value) == s.expect)
    # a step clipped by the sensor's range (a saturated highlight beside it) below its midpoint
    # is cut before its gradient peaks: the peak is then where it saturates, off the edge,
    # toward the dark side (clipped above its midpoint, the peak is unharmed)
    near = np.abs(at[None, :] - at[peak][:, None]) <= CLIPPED_PX
    ok &= ~np.any(near & (g[:, step:-step] >= SATURATED), axis=1)
    # a blurred step's gradient is down to STEP_TAIL of its peak STEP_TAIL_PX inside it; a
    # shaded surface steepening into its limb keeps a gradient there: its peak is not the edge
    tail = int(round(STEP_TAIL_PX / PROFILE_STEP_PX))
    inner = np.clip(peak - tail, 0, len(at) - 1)
    ok &= ~s.ramp | (np.abs(grad[rows, inner]) < STEP_TAIL * np.abs(value))
    s_px = at[p] + np.clip(off, -1, 1) * PROFILE_STEP_PX
    if s.curvature is not None:
        s_px = s_px - _curved_edge_px2() * s.curvature
    found = imap.to_plane(u + s_px[:, None] * m)
    d = np.einsum("ij,ij->i", found - points, s.normal)
    d[~ok] = np.nan
    return d, np.sign(value)


@dataclass
class EdgeFit:
    """The refinement's result: the pose moved by (dx, dy) mm and dtheta rad, each dimension's
    scale (relative), which were determined, and the edges used."""

    centre: np.ndarray
    theta: float
    scales: dict  # size key -> relative scale (1 + e) of the determined dimensions
    #: size key -> (scale, its standard error) of the dimensions determined only to between
    #: MAX_SE_SCALE and LOOSE_SE_SCALE
    loose: dict
    pose_ok: bool
    n_edges: int
    n_samples: int
    rms_mm: float
    se: tuple = ()  # the parameters' standard errors (mm, mm, rad, scales...; inf: not fitted)


def fit_edges(
    part: Part,
    centre: Sequence[float] | np.ndarray,
    theta: float,
    gray: np.ndarray,
    view: PlaneView,
    project: Projector,
    noise: tuple[float, float],
) -> EdgeFit | None:
    """Fit ``part``'s pose (from ``centre`` (2,) mm, ``theta`` rad) and its dimensions to the
    grey image's edges (see the module docstring); None for a part without an edge model or
    with too few edges found. A fit whose pose is not determined is fitted again with the
    dimensions determined less well than the target (``MAX_SE_SCALE``) left out: their edges
    disagree among themselves (another step found on some: a shadow's line across a hole's
    lit wall) and pull the pose with them; that fit is taken if its pose is determined."""
    model = _model_of(part)
    if model is None:
        return None
    fit = _fit_edges(part, model, centre, theta, gray, view, project, noise, ())
    if fit is None or fit.pose_ok:
        return fit
    loose = tuple(
        k
        for k, key in enumerate(model.size_keys)
        if key not in fit.scales and fit.se[3 + k] < np.inf
    )
    if not loose:
        return fit
    again = _fit_edges(part, model, centre, theta, gray, view, project, noise, loose)
    return again if again is not None and again.pose_ok else fit


def _fit_edges(
    part: Part, model: _Model, centre, theta: float, gray, view, project, noise, aside_keys
) -> EdgeFit | None:
    """:func:`fit_edges` with the dimensions ``aside_keys`` (indices into the model's size
    keys) left out from the start (their edges not used, their scales not fitted)."""
    h, w = gray.shape
    imap = ImageMap(view, (w, h), np.asarray(centre, float))
    mm_per_px = math.sqrt(abs(np.linalg.det(np.linalg.inv(imap.A))))
    gray32 = _float32(gray)
    n_par = 3 + len(model.size_keys)
    params = np.zeros(n_par)
    nadir = project.centre_mm[:2]
    free = np.ones(n_par, bool)
    free[2] = symmetry_of(part) != 0  # a circle's yaw is not a parameter
    result = None
    samples = None
    aside = np.zeros(n_par, bool)  # the dimensions whose edges ran them off (left out)
    aside[[3 + k for k in aside_keys]] = True
    for _ in range(OUTER_ITERATIONS):
        rings = _rings(model, centre, theta, params, project)
        if samples is None:
            # which edges, where along them and clear of which: the body's own geometry, the
            # same at the small moves the fit makes (chosen once, at the start pose)
            samples = _samples(model, rings, nadir, mm_per_px)
            if samples is None:
                return None
        else:
            samples = _turned(samples, rings)
        points = _sample_points(rings, samples)
        d, sign = _find_edges(gray32, imap, samples, points, noise)
        good = np.isfinite(d)
        # a face's step keeps its sign along its edge: the samples against their edge's
        # majority are another step's (a shadow's, a highlight's)
        for e in np.unique(samples.edge_id[good]).tolist():
            sel = good & (samples.edge_id == e)
            if np.count_nonzero(sel) == 0:
                continue
            major = 1.0 if np.sum(sign[sel]) >= 0 else -1.0
            good &= ~(sel & (sign != major))
        # the Jacobian of each sample's normal displacement by finite differences
        J = np.zeros((len(points), n_par))
        for j in range(n_par):
            dp = np.zeros(n_par)
            dp[j] = 1e-4 if j >= 2 else 1e-3
            moved = _sample_points(_rings(model, centre, theta, params + dp, project), samples)
            J[:, j] = np.einsum("ij,ij->i", moved - points, samples.normal) / dp[j]
        # a scale whose edges were not found is not determined: kept (0)
        for k in range(len(model.size_keys)):
            col = J[:, 3 + k]
            if aside[3 + k]:
                good &= np.abs(col) <= 1e-9
            if np.count_nonzero(good & (np.abs(col) > 1e-9)) < MIN_SAMPLES:
                free[3 + k] = False
        if np.count_nonzero(good) < MIN_SAMPLES + n_par:
            return None
        Jg, dg = J[good][:, free], d[good]
        weights = np.ones(len(dg))
        delta = np.zeros(np.count_nonzero(free))
        for _ in range(6):
            sw = np.sqrt(weights)
            delta, *_ = np.linalg.lstsq(Jg * sw[:, None], dg * sw, rcond=None)
            res = dg - Jg @ delta
            scale = max(1.4826 * float(np.median(np.abs(res))), 0.02 * mm_per_px)
            u = res / (TUKEY_C * scale)
            weights = np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0)
        step = np.zeros(n_par)
        step[free] = delta
        params = params + step
        if math.hypot(params[0], params[1]) > MAX_MOVE_MM or abs(params[2]) > MAX_TURN_RAD:
            return None  # not the edges of this pose: the outline's fit stands
        runaway = np.abs(params) > MAX_SCALE
        runaway[:3] = False
        if runaway.any():
            # the edges found for a dimension ran it further off than the outline can be (a
            # shadow's edge across a small hole, the rim unseen): that dimension keeps its
            # earlier measure, its edges are left out and the pose is fitted again from where
            # this step started
            params = params - step
            params[runaway] = 0.0
            aside |= runaway
            result = None
            continue
        used = weights > 0
        res_used = res[used]
        # the residuals' variance per unit weight (the weights' sum stands for the count)
        s2 = float((weights * res * res).sum()) / max(float(weights.sum()) - len(delta), 1.0)
        try:
            cov = np.linalg.inv((Jg * weights[:, None]).T @ Jg) * s2
        except np.linalg.LinAlgError:
            return None
        result = (params.copy(), cov, int(used.sum()), len(points), free.copy(), res_used)
        if (
            abs(step[0]) < STEP_MM
            and abs(step[1]) < STEP_MM
            and abs(step[2]) < STEP_RAD
            and np.all(np.abs(step[3:]) < STEP_SCALE)
        ):
            break
    if result is None:
        return None
    params, cov, n_used, n_samples, free, res_used = result
    se = np.full(n_par, np.inf)
    se[free] = np.sqrt(np.clip(np.diag(cov), 0, None))
    pose_ok = (
        se[0] < MAX_SE_MM
        and se[1] < MAX_SE_MM
        and (se[2] < MAX_SE_RAD or not free[2])
        and math.hypot(params[0], params[1]) < MAX_MOVE_MM
        and abs(params[2]) < MAX_TURN_RAD
    )
    scales, loose = {}, {}
    for k, key in enumerate(model.size_keys):
        if free[3 + k] and se[3 + k] < LOOSE_SE_SCALE and abs(params[3 + k]) < MAX_SCALE:
            value = 1.0 + float(params[3 + k])
            (scales if se[3 + k] < MAX_SE_SCALE else loose)[key] = (value, float(se[3 + k]))
    return EdgeFit(
        centre=np.array([centre[0] + params[0], centre[1] + params[1]]),
        theta=float(theta + params[2]),
        scales={key: v for key, (v, _) in scales.items()},
        loose=loose,
        pose_ok=bool(pose_ok),
        n_edges=n_used,
        n_samples=n_samples,
        rms_mm=float(np.sqrt(np.mean(res_used**2))) if len(res_used) else float("nan"),
        se=tuple(float(v) for v in se),
    )


def refine_located(
    located: Located,
    gray: np.ndarray,
    view: PlaneView,
    project: Projector,
    noise: tuple[float, float],
) -> Located:
    """A front-lit located part with its pose and sizes from :func:`fit_edges` where they are
    determined (the rest as located); never another class. Unknown parts, bolts and spheres are
    returned as they are."""
    from metro.robot.vision.locate import _yaw_deg

    part = located.part
    if located.cls == "unknown" or part is None:
        return located
    theta = located.theta if located.theta is not None else 0.0
    fit = fit_edges(part, (located.x_mm, located.y_mm), theta, gray, view, project, noise)
    if fit is None:
        return located
    model = _model_of(part)
    sizes, deviation = dict(located.size_mm), dict(located.deviation_pct)
    holes = [dict(h) for h in located.holes]
    for key, nominal in zip(model.size_keys, model.nominal, strict=True):
        plate_hole = key.startswith("hole") and part.kind == "plate"
        k = int(key[4:]) if plate_hole else -1
        if key in fit.scales:
            value = nominal * fit.scales[key]
        elif key in fit.loose:
            # determined less well than the target asks, it still beats the outline's measure
            # when the two differ by more than LOOSE_DISAGREE of its standard errors and by
            # LOOSE_MIN_GAP (the outline's is then off by more than the edges' own error)
            scale, se = fit.loose[key]
            earlier = (
                holes[k]["size_mm"]["size"] if 0 <= k < len(holes) else sizes.get(key, math.nan)
            )
            gap = max(LOOSE_DISAGREE * se, LOOSE_MIN_GAP)
            if not abs(earlier - nominal * scale) > gap * nominal:
                continue
            value = nominal * scale
        else:
            continue
        dev = 100.0 * (value - nominal) / nominal
        if plate_hole:
            if k < len(holes):
                holes[k]["size_mm"] = {"size": value}
                holes[k]["deviation_pct"] = {"size": dev}
            continue
        if key in sizes:
            sizes[key], deviation[key] = value, dev
    out = replace(located, size_mm=sizes, deviation_pct=deviation, holes=holes)
    if fit.pose_ok:
        sym = symmetry_of(part)
        move = fit.centre - np.array([located.x_mm, located.y_mm])
        hole_sym = {"circle": 0, "triangle": 3, "square": 4}
        for hole in holes:  # a plate's holes move and turn with it
            hole["x_mm"] = float(hole["x_mm"] + move[0])
            hole["y_mm"] = float(hole["y_mm"] + move[1])
            hole["yaw_deg"] = _yaw_deg(fit.theta, hole_sym[hole["shape"]])
        out = replace(
            out,
            x_mm=float(fit.centre[0]),
            y_mm=float(fit.centre[1]),
            yaw_deg=_yaw_deg(fit.theta, sym) if sym else located.yaw_deg,
            theta=fit.theta if sym else located.theta,
            holes=holes,
        )
    return out


#: A front-lit bolt's yaw from its lit band's two long edges (:func:`refine_bolt_yaw`): the
#: stretch of the shank they are looked for on (fractions of its length from its end: clear of
#: the tip's rounding and the head's flats), the samples each edge needs (and the share of its
#: samples found), the standard error the turn must be within (the target is 1 deg: one limb's
#: line was off its shank's axis by up to 0.37 deg on the point-lit tuning seeds, over its
#: standard error), how far the two edges' turns may disagree (sigmas), and the largest turn
#: taken (the outline's fit is within a degree or so).
BAND_SPAN = (0.12, 0.85)
BAND_MIN_SAMPLES = 12
BAND_MIN_SHARE = 0.6
BAND_MAX_SE_RAD = math.radians(0.15)
BAND_DISAGREE = 4.0
BAND_MAX_TURN_RAD = math.radians(2.0)
#: A bolt whose other limb shows no step of either sign (in its own shadow, lit like the table)
#: takes its turn from one limb found over this share of its samples.
BAND_ONE_LIMB_SHARE = 0.9


def _band_turn(
    gray32, imap: ImageMap, a, b, inward, noise, sign: float
) -> tuple[float, float, float] | None:
    """The turn (rad, counter-clockwise) that lines the predicted edge ``a`` -> ``b`` (plane
    mm) up with the image's, its standard error and the share of the samples found: each
    sample's strongest step of ``sign`` (+1: brighter outward) along the outward normal (away
    from ``inward``), every ``SAMPLE_SPACING_PX``, a line fitted to their displacements along
    the edge (twice, the second time without the samples beyond 3 robust sigmas). None: too
    few samples found."""
    d = b - a
    length = float(np.hypot(*d))
    t = d / length
    normal = np.array([t[1], -t[0]])
    if np.dot(normal, inward - a) > 0:
        normal = -normal
    px = float(np.hypot(*(imap.to_image(b[None]) - imap.to_image(a[None]))[0]))
    n = max(2, int((BAND_SPAN[1] - BAND_SPAN[0]) * px / SAMPLE_SPACING_PX))
    along = np.linspace(BAND_SPAN[0], BAND_SPAN[1], n) * length
    points = a + along[:, None] * t
    s = _line_samples(points, normal, t, float(sign))
    disp, _ = _find_edges(gray32, imap, s, points, noise, signed=True)
    ok = np.isfinite(disp)
    if ok.sum() < max(BAND_MIN_SAMPLES, BAND_MIN_SHARE * n):
        return None
    x, y = along[ok] - along[ok].mean(), disp[ok]
    keep = np.ones(len(x), bool)
    for _ in range(2):
        slope, icept = np.polyfit(x[keep], y[keep], 1)
        res = y - (slope * x + icept)
        sigma = 1.4826 * float(np.median(np.abs(res[keep])))
        keep = np.abs(res) <= 3.0 * max(sigma, 1e-3)
        if keep.sum() < BAND_MIN_SAMPLES:
            return None
    slope, icept = np.polyfit(x[keep], y[keep], 1)
    res = y[keep] - (slope * x[keep] + icept)
    se = float(np.sqrt(np.sum(res**2) / max(keep.sum() - 2, 1) / np.sum(x[keep] ** 2)))
    # a turn by dtheta moves the edge's point ``along`` from its middle by dtheta * along to the
    # left of ``t``: along the outward normal that is +-dtheta * along
    left = np.array([-t[1], t[0]])
    return float(slope / np.dot(left, normal)), se, float(ok.sum()) / n


def _limb_turn(gray32, imap: ImageMap, a, b, inward, noise) -> tuple[tuple | None, bool]:
    """One limb's (turn, standard error, share found) (:func:`_band_turn`) or None, and whether
    a step of either sign was found along it. The flank beside a limb may be darker or
    brighter than the table, and under a ring light it is a dark line: the shading
    falls into it and the table rises out of it within 2 px, two steps of opposite signs, and
    the strongest step jumps between them along the limb (neither sign a clear majority). Both
    are parallel to the axis (the shank is the same all along it): each sign's strongest step is
    fitted on its own; when both are found they must agree (``BAND_DISAGREE``), and the better
    determined is kept. None: neither found, or the two disagree."""
    found = [
        t
        for t in (_band_turn(gray32, imap, a, b, inward, noise, sign) for sign in (1.0, -1.0))
        if t is not None
    ]
    if len(found) == 2:
        (t1, s1, _), (t2, s2, _) = found
        if abs(t1 - t2) > BAND_DISAGREE * math.hypot(s1, s2):
            return None, True
    return (min(found, key=lambda t: t[1]) if found else None), bool(found)


def _shank_turn(limbs) -> float | None:
    """The shank's turn from its two limbs' (:func:`_limb_turn`): their weighted mean when both
    are found and agree; one limb's when the other shows no step at all; None otherwise, or
    when it is not determined to ``BAND_MAX_SE_RAD``."""
    turns = [t for t, _ in limbs if t is not None]
    if len(turns) == 2:
        (t1, s1, _), (t2, s2, _) = turns
        if abs(t1 - t2) > BAND_DISAGREE * math.hypot(s1, s2):
            return None
        w1, w2 = 1.0 / s1**2, 1.0 / s2**2
        turn, se = (w1 * t1 + w2 * t2) / (w1 + w2), 1.0 / math.sqrt(w1 + w2)
    elif len(turns) == 1 and sum(seen for _, seen in limbs) == 1:
        # the other limb shows no step at all: this one's line alone, found all along
        turn, se, share = turns[0]
        if share < BAND_ONE_LIMB_SHARE:
            return None
    else:
        return None
    return turn if se <= BAND_MAX_SE_RAD else None


def refine_bolt_yaw(
    located: Located,
    gray: np.ndarray,
    view: PlaneView,
    project: Projector,
    noise: tuple[float, float],
) -> Located:
    """A front-lit bolt fitted with its shank's lit band (``located.body``,
    :func:`~.silhouette.bolt_lit_body`) with its yaw from the band's two long edges: they are
    straight and parallel to the axis whatever the band's width and turn (the shank is the same
    all along it), so the turn that lines each predicted edge up with the image's is the yaw's
    error, to a small fraction of a degree over 20-50 mm of edge, however far the edge lies from
    where the outline's threshold put it. A turn is taken when both edges are found above the
    noise and agree, or one is found all along the shank and the other shows no step at all (in
    the bolt's own shadow, lit like the table), and it is determined to ``BAND_MAX_SE_RAD``;
    re-predicted at the turned pose until the turn is small, the last pose whose turn passed is
    kept. The centre and the class are kept. Anything else is returned as it is."""
    from metro.robot.vision.locate import _yaw_deg

    part, body = located.part, located.body
    if located.cls == "unknown" or part is None or part.kind != "bolt" or body is None:
        return located
    if located.theta is None:
        return located
    # the shank's two limbs, from its end to the head (the camera's tangent rays touch it
    # a little off w = +-r: along the axis, parallel to it all the same)
    place, r = _bolt_frame(part), part.shank_diameter / 2
    ends3 = np.vstack(
        [place(a, np.zeros(1), np.array([w])) for w in (-r, r) for a in (0.0, part.length)]
    )
    centre = np.array([located.x_mm, located.y_mm], float)
    h, w = gray.shape[:2]
    imap = ImageMap(view, (w, h), centre)
    gray32 = _float32(gray)
    theta = start = float(located.theta)
    for _ in range(OUTER_ITERATIONS):
        ends = project.posed(ends3, centre, theta)
        middle = ends.mean(axis=0)
        limbs = [_limb_turn(gray32, imap, ends[i], ends[i + 1], middle, noise) for i in (0, 2)]
        turn = _shank_turn(limbs)
        if turn is None or abs(theta + turn - start) > BAND_MAX_TURN_RAD:
            if theta != start:
                break  # the turns taken so far each passed
            return located
        theta += turn
        if abs(turn) < STEP_RAD:
            break
    sym = symmetry_of(part)
    return replace(located, theta=theta, yaw_deg=_yaw_deg(theta, sym))


#: A front-lit bolt's length from its two ends' edges (:func:`refine_bolt_length`): the samples
#: across each end (the shank's end on its top within +-``BOLT_END_PHI`` rad of the vertical,
#: the head's top flat's far edge over ``BOLT_END_SPAN`` of its width), the share of them that
#: must find the step (one sign), and the largest move of an end taken (mm).
BOLT_END_SAMPLES = 8
BOLT_END_PHI = 0.35
BOLT_END_SPAN = 0.7
BOLT_END_SHARE = 0.6
BOLT_END_MAX_MM = 1.5


def _end_offset(gray32, imap: ImageMap, points, outward, noise) -> float | None:
    """The median displacement (mm, along ``outward``) of the step found at ``points``, the
    predicted edge of one end; None when fewer than ``BOLT_END_SHARE`` of them find it with one
    sign."""
    n = len(points)
    s = _line_samples(points, outward, np.array([-outward[1], outward[0]]), 0.0)
    d, sign = _find_edges(gray32, imap, s, points, noise)
    ok = np.isfinite(d)
    ok &= sign == (1.0 if np.sum(sign[ok]) >= 0 else -1.0)
    if ok.sum() < BOLT_END_SHARE * n:
        return None
    return float(np.median(d[ok]))


def refine_bolt_length(
    located: Located,
    gray: np.ndarray,
    view: PlaneView,
    project: Projector,
    noise: tuple[float, float],
) -> Located:
    """A front-lit bolt fitted with its lit band with its length from its two ends' edges: the
    shank's end (its top across the axis) and the head's top flat's far edge, each a step
    against the table whatever the band's width, looked for along the axis outward at the
    fitted pose (its yaw refined, :func:`refine_bolt_yaw`). Each end's displacement, through
    the plane's move of that end per mm along the axis (the parallax at its height, the axis'
    tilt), is its share of the length's error; the pose's own error along the axis moves both
    ends alike and cancels. The outline's chords put the band's ends where the threshold cuts
    their blurred, shaded steps (ring tuning seeds: 70 % of the bolts within 0.5 %). Kept only
    when both ends are found (``BOLT_END_SHARE``) and neither moves by more than
    ``BOLT_END_MAX_MM``; else returned as it is."""
    part, body = located.part, located.body
    if located.cls == "unknown" or part is None or part.kind != "bolt" or body is None:
        return located
    if located.theta is None or "length" not in located.size_mm:
        return located
    place, r = _bolt_frame(part), part.shank_diameter / 2
    length, k, af = part.length, part.head_height, part.head_across_flats
    centre = np.array([located.x_mm, located.y_mm], float)
    h, w = gray.shape[:2]
    imap = ImageMap(view, (w, h), centre)
    gray32 = _float32(gray)
    axis = np.array([math.cos(located.theta), math.sin(located.theta)])  # toward the head
    phi = np.linspace(-BOLT_END_PHI, BOLT_END_PHI, BOLT_END_SAMPLES)
    flat = np.linspace(-BOLT_END_SPAN, BOLT_END_SPAN, BOLT_END_SAMPLES) * af / (2 * math.sqrt(3))
    ends = (
        (
            0.0,
            r * np.cos(phi),
            r * np.sin(phi),
            -1.0,
        ),  # the shank's end, outward: away from the head
        (length + k, np.full(BOLT_END_SAMPLES, af / 2), flat, 1.0),  # the head's top flat
    )
    change = 0.0
    for a, n, wide, way in ends:
        points = project.posed(place(a, n, wide), centre, located.theta)
        step = 0.1  # mm along the axis: the plane's move of the end per mm, by its difference
        moved = project.posed(place(a + way * step, n, wide), centre, located.theta)
        per_mm = float(np.mean((moved - points) @ (way * axis))) / step
        d = _end_offset(gray32, imap, points, way * axis, noise)
        if d is None or abs(d) > BOLT_END_MAX_MM:
            return located
        change += d / per_mm
    value = length + change
    sizes = {**located.size_mm, "length": value}
    deviation = {**located.deviation_pct, "length": 100.0 * change / length}
    return replace(located, size_mm=sizes, deviation_pct=deviation)


def refine_frame(
    located: list[Located], gray: np.ndarray, view: PlaneView, project: Projector
) -> list[Located]:
    """:func:`refine_located` for every part of one front-lit frame (its noise measured once)."""

    def bolt(p):
        return p.part is not None and p.part.kind == "bolt" and p.body is not None

    if not any(p.cls != "unknown" and (_model_of(p.part) is not None or bolt(p)) for p in located):
        return located
    noise = noise_model(gray)
    gray32 = _float32(gray)  # once for the frame: each refine_* would copy the whole frame
    return [
        refine_bolt_length(
            refine_bolt_yaw(p, gray32, view, project, noise), gray32, view, project, noise
        )
        if bolt(p)
        else refine_located(p, gray32, view, project, noise)
        for p in located
    ]
