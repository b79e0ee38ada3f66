"""Find, classify, measure and locate catalogue parts in one image, in plane mm.

The measurement model: the outline the camera sees, mapped onto the plane through the verified
transform, is the silhouette of the part's body at its pose (:mod:`.silhouette`). For each
catalogue part that could be the blob (same number of holes, area within the parallax's reach),
the pose (footprint centre, yaw) is found by matching the predicted silhouette's centroid and
orientation to the observed ones (a fixed-point iteration: the offset between a silhouette's
centroid and the footprint centre changes slowly with the pose), then the two are compared:
area, shape (the support function about the centroid) and holes. The tolerances come from the
edge noise: a thresholded edge is located to ``EDGE_SIGMA_PX`` (the standard deviation of a
position rounded to the pixel grid, 1/sqrt(12) px) times the local scale (mm per px); an area is
then known to perimeter x that, a support function to that. The best candidate within
``ACCEPT_SIGMA`` of them is the class; none: ``unknown``, with the reason; two within it that
only colour tells apart, colour not seen: ``unknown``.

With the height correction off (or a 2-D transform) the silhouette is the footprint itself.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np

from metro.errors import InputError
from metro.robot.vision import kernels
from metro.robot.vision import segment as seg
from metro.robot.vision.edges import ImageMap, refine_frame
from metro.robot.vision.shape import (
    DIRECTIONS,
    N_DIRECTIONS,
    Region,
    convex_union_terms,
    region_of,
    union_area,
    union_of_convex,
)
from metro.robot.vision.silhouette import (
    Projector,
    body_of,
    bolt_lamp_body,
    bolt_lit_body,
    bolt_shadowed_body,
    silhouette,
    silhouette_area,
    silhouette_holes,
    symmetry_of,
)
from metro.robot.vision.view import TABLE_STEP_PX

if TYPE_CHECKING:
    from metro.robot.parts import Catalogue
    from metro.robot.vision.view import PlaneView

__all__ = ["ACCEPT_SIGMA", "EDGE_SIGMA_PX", "Located", "PickOptions", "locate_parts"]

EDGE_SIGMA_PX = 1.0 / math.sqrt(12.0)
ACCEPT_SIGMA = 6.0
#: Under front light an outline is where a shaded face's contrast against the table crosses the
#: threshold, at a fraction of that contrast that differs from face to face (a bright face's
#: edge low on its blurred step, a dim one's high): anywhere within the step's 10-90 % rise,
#: +-1.28 blur sigmas of the face's edge, a spread of 2.56 sigma_b / sqrt(12) on top of the
#: pixel grid's; with the optics' blur (``FRONT_BLUR_PX``, the demo cell's camera) 0.59 px.
FRONT_BLUR_PX = 0.7
#: Under back light: the optics' blur of the demo cell's camera there with the pixel's own
#: area (a box of variance 1/12 px^2), as one Gaussian (px): a silhouette's vertex blurred by
#: it and thresholded at half the step is rounded (:func:`_rounded_support`).
BACK_BLUR_PX = math.hypot(0.6, EDGE_SIGMA_PX)
FRONT_EDGE_SIGMA_PX = math.hypot(EDGE_SIGMA_PX, 2 * 1.2816 * FRONT_BLUR_PX / math.sqrt(12))
#: Under front light a prism's outline is a blurred step thresholded too (where it crosses the
#: table's level): its vertices are rounded as the back-lit ones are (:func:`_rounded_support`),
#: by the front-lit optics' blur with the pixel's own area (px). A triangular prism's 60 degree
#: tips were the front-lit solids' worst shape scores (point tuning seeds 3.9-7.1 sigma with
#: the sharp polygon: the two green ones on seed 110 unknown).
FRONT_VERTEX_BLUR_PX = math.hypot(FRONT_BLUR_PX, EDGE_SIGMA_PX)
MAX_ITERATIONS = 4
CONVERGED_MM = 0.05  # a step this small changes the predicted offset by < 0.001 mm
CONVERGED_RAD = 0.002
MIN_HOLE_AREA_MM2 = 2.0
AMBIGUOUS_CHI2 = 9.0
#: Kinds whose front-lit outline may be their top face (flat tops, vertical walls).
FRONT_TOP_KINDS = ("nut", "washer", "solid", "plate")
#: Independent directions of the 36 at which support functions are compared: at 10 degree steps
#: a polygon's (or a pixel outline's) extreme point is shared by about three neighbours.
SHAPE_DOF = 12
#: The narrowest lit band (half angle, rad) a front-lit bolt's shank is fitted with.
BOLT_MIN_HALF_ANGLE = 0.15
#: The turns (rad) of the lit band's middle a front-lit bolt is fitted with, 0 first.
BOLT_BAND_TURNS = (0.0, -0.35, 0.35, -0.7, 0.7)
#: The sides (toward the body's -y, +y) a front-lit bolt's band reaching its limb is tried on
#: (one lamp well to a side, :func:`_limb_body`), when no band of ``BOLT_BAND_TURNS`` fits.
BOLT_LIMB_SIDES = (-1.0, 1.0)
BOLT_TURN_TO_CAMERA = True
#: Front light, a sphere whose whole disc does not fit: its lit cap. A direction whose observed
#: support is this many edge sigmas inside the predicted limb is on its unlit side (the Lambert
#: shading falls to the ambient at the terminator, below the table beside it) ...
SPHERE_UNLIT_SIGMA = 3.0
#: ... and the limb (the directions not so) must hold at least this share of the directions, the
#: unlit side one run of them: a lamp above the table lights at least the half of the disc on
#: its side. The cap's area is at least this share of the disc's too (``Locator._areas_possible``).
SPHERE_LIMB_SHARE = 0.5
#: ... and a hole of its blob a gap of the mask (the dim side's ragged edge) when it lies this
#: share of the radius or more from the centre (a washer's or a nut's hole is at its centre).
SPHERE_GAP_OFF = 0.5
#: The tapers (rad, :func:`~.silhouette.bolt_lit_body`) a front-lit bolt's band is tried with
#: at its best turn and head when no band of even width fits within half the acceptance: the
#: first both ways, the others the way that fitted better (on the ring tuning seeds' two
#: tapered bands 0.06 fitted best, 0.03 and 0.1 within 2.4 sigma) ...
BOLT_BAND_TAPERS = (0.05, 0.1)
#: ... and only when that band is within this many acceptances (a taper moves the band's ends
#: by a few per cent of its width: a band far off is another part's outline).
BOLT_TAPER_WITHIN = 3.0
#: A bolt's band at its limb is placed only when the fit of its mirror image (lit from the
#: other side, 3-5 mm across) is beyond this many times the acceptance: the limb model's own
#: errors reach 8 sigma on a true pose while its mirror may fit within 1 (docs/lighting.md).
MIRROR_SIGMA = 2.0
#: Front light: a recognised part's blob keeps this reach (px) about it when the regions set
#: aside in shadows are added (:func:`_with_set_aside`): the closing's (3 x 3, three times),
#: so none of them is closed onto it.
CLAIMED_REACH_PX = 3
#: ... and a blob of those regions alone (no blob of the first foreground in it) is kept when
#: its area is at least this share of the catalogue's least part's nominal area.
SET_ASIDE_LEAST = 0.5
#: ... unless the grey image shows which side is unlit (:meth:`Locator._lit_side`): a pose's
#: unlit strip this many table spreads (per pixel, not of the mean: the texture is correlated)
#: below the table beside it, of at least ``DARK_SIDE_MIN_PX`` pixels each.
DARK_SIDE_SIGMA = 3.0
DARK_SIDE_MIN_PX = 50
#: A bolt none of whose bands above fits within the acceptance: the lamp's direction in its
#: shank's cross-section (the band's middle, rad toward the body's +y) is looked for at these
#: turns, the band's half angle and the head's flats lit by the same angle about it
#: (:func:`~.silhouette.bolt_lamp_body`).
LAMP_TURNS = tuple(round(0.2 * k, 1) for k in range(-6, 7))
#: ... with the band's area the observed one plus these fractions of the most a threshold
#: puts a face's edge inside it: its level anywhere within the blurred step's 10-90 % rise,
#: up to 1.28 blur sigmas in (a face dimmer than the region's mean has its edge high on its
#: step; measured on the point tuning seeds, the bands that fit at the true pose were 0.9-1.9
#: of the area's sigmas larger than the outline), so the band's width is the shape's, not the
#: inset area's. The area's miss stays in the score.
LAMP_INSETS = (0.0, 0.5, 1.0)
FRONT_INSET_PX = 1.2816 * FRONT_BLUR_PX
#: The band's half angle is solved until its area is the observed one to this fraction (the
#: area's own noise, the perimeter times the edge noise, is ~5 % of a bolt's).
BAND_AREA_TOLERANCE = 1e-3
PRESELECT_SIGMA = 1.25 * ACCEPT_SIGMA  # the area hardly moves with the pose: not this part
PRESELECT_START = 2.0  # at the start pose (not fitted yet): this many times looser
#: A fit's shape score exceeds ACCEPT_SIGMA once the root mean square of its support functions'
#: difference (less its mean) exceeds this many edge sigmas...
SHAPE_RMS_SIGMA = math.sqrt((SHAPE_DOF + ACCEPT_SIGMA * math.sqrt(2 * SHAPE_DOF)) / SHAPE_DOF)
#: ... which it does once the observed widths' range (max - min over the directions' axes)
#: differs from the predicted one's by this many: that root mean square is at least the
#: difference over 2 sqrt(N_DIRECTIONS) (:meth:`Locator._hopeless`).
WIDTH_RANGE_SIGMA = 2 * math.sqrt(N_DIRECTIONS) * SHAPE_RMS_SIGMA
#: Float32 hulls and float64 bounds: the slack (mm, relative) the bounds are given for rounding.
BOUND_SLACK_MM = 1e-3
BOUND_SLACK = 1e-5
#: Front light: two unknown blobs whose outlines come within this many mm of each other on the
#: plane are tried as one bolt whose head's shadow falls across its shank (a point lamp beyond
#: the head: the shank's lit band cut off the head's flats; :func:`_joined_bolts`). The head
#: rises above the shank's top by ``head_across_flats - shank_diameter`` at most (the
#: catalogue's bolts: 4-6 mm), and a lamp 45 degrees up or higher casts that no further along
#: the shank; the thresholds' insets add a pixel either side.
JOIN_GAP_MM = 6.0
JOIN_BOLTS = True
#: A joined pair no bolt fits within the acceptance: the band ended this many mm short of the
#: head (its shadow) and the head's top flat alone or with the slanted flat toward the lamp
#: (:func:`~.silhouette.bolt_shadowed_body`), at each of ``LAMP_TURNS``.
SHADOW_GAPS_MM = (1.0, 2.0, 3.0)
#: ...whose best such fit's pose holds both blobs in the bolt's whole silhouette there (of the
#: shank's blob, the one nearer the shank's end, at most ``CUT_OUTSIDE_SHARE`` of its outline
#: more than ``CUT_INSIDE_SIGMA`` edge sigmas outside it; of the head's, the fringe of its dim
#: far flat seen against its own shadow hanging on it, at most ``CUT_HEAD_OUTSIDE_SHARE``) and
#: whose union reaches the shank's end within ``CUT_END_MM``: one part, a bolt the model cannot
#: fit, reported once, ``unknown``, at that fit's centre.
CUT_INSIDE_SIGMA = 3.0
CUT_OUTSIDE_SHARE = 0.3
CUT_HEAD_OUTSIDE_SHARE = 0.5
CUT_END_MM = 1.5
#: A separate colour frame (front-lit, same camera, scene unmoved): the share of a blob's
#: (eroded) pixels that must be of one catalogue colour, and the most of the ring just outside
#: it (the table there by the back light) that may be of that colour. Either fails: the colour
#: frame does not show this blob where the back-lit frame does (another scene, or moved).
COLOUR_SHARE_MIN = 0.8
COLOUR_RING_MAX = 0.2
#: The end of the reason of a blob whose colour frame does not show it where it is.
COLOUR_FRAME_ASTRAY = "is it of this scene, unmoved?"


@dataclass(frozen=True)
class PickOptions:
    """What ``metro pick`` does to one frame (see :class:`~.segment.SegmentOptions`)."""

    segment: seg.SegmentOptions = field(default_factory=seg.SegmentOptions)
    min_area_mm2: float = 20.0
    height_correction: bool = True
    #: Front light with a camera model: refine each recognised part's pose and sizes against the
    #: image's edges (:mod:`.edges`); off, the outline's fit stands.
    edge_fit: bool = True


@dataclass
class Located:
    """One blob: what it is, where, how it lies, how big (mm, deg), or why it is unknown."""

    cls: str
    kind: str | None
    colour: str | None
    x_mm: float
    y_mm: float
    yaw_deg: float | None
    size_mm: dict
    deviation_pct: dict
    px: tuple[float, float]
    reason: str | None
    score: float | None = None
    holes: list = field(default_factory=list)
    height_mm: float | None = None
    first_point_mm: tuple[float, float] | None = None
    yaw_scan_deg: float | None = None
    region_mm: Region | None = None
    outline_px: np.ndarray | None = None
    theta: float | None = None
    part: object = None
    body: object = None  # the body whose outline was fitted (None: the part's silhouette)


def _holes_miss_mm(predicted, observed) -> float:
    """How far predicted hole polygons (mm) miss the observed hole regions: the sum over the
    predicted of the nearest observed one's miss, the hypotenuse of its centroid's offset and
    its area's (per mm of the predicted hole's perimeter, as the fit's hole area error); inf
    without holes."""
    if not predicted or not observed:
        return math.inf
    total = 0.0
    for poly in predicted:
        h = region_of([poly], powers=())
        p_h = cv2.arcLength(poly.astype(np.float32), True)
        total += min(
            math.hypot(_norm(h.centroid - o.centroid), abs(h.area - o.area) / p_h) for o in observed
        )
    return total


def _norm(v: np.ndarray) -> float:
    """``float(np.linalg.norm(v))`` of a real vector to the bit (its own steps: the square root
    of ``v.dot(v)``), without its checks' overhead."""
    return math.sqrt(float(v.dot(v)))


def _wrap(angle: float, period: float) -> float:
    return (angle + period / 2) % period - period / 2


def _yaw_deg(theta: float | None, symmetry: int) -> float | None:
    if theta is None or symmetry == 0:
        return None
    period = 360.0 / symmetry
    deg = math.degrees(theta) % period
    if deg > period / 2:
        deg -= period
    if symmetry == 1 and deg <= -180.0:
        deg += 360.0
    return 0.0 if deg == 0 else deg  # no -0.0


def _colour_name(bgr, colours) -> str | None:
    pixel = np.uint8([[bgr]])
    h, s, v = cv2.cvtColor(pixel, cv2.COLOR_BGR2HSV_FULL)[0, 0]
    h_deg, s1, v1 = float(h) * 360.0 / 256.0, float(s) / 255.0, float(v) / 255.0
    for name, rng in colours.items():
        if bool(np.all(rng.contains(h_deg, s1, v1))):
            return name
    return None


#: The moments a silhouette's orientation needs, by its symmetry (:meth:`Region.angle`).
_POWERS = {0: (), 1: (2,), 2: (2,), 3: (3,), 4: (4,), 6: (6,)}


@dataclass
class _Fit:
    part: object
    centre: np.ndarray
    theta: float
    pred: Region | None  # None: rejected by its area before the pose was fitted
    holes_pred: list
    score: float
    why: str
    body: object = None  # the body whose outline was fitted (None: the part's silhouette)
    mirror_mm: float | None = None  # a lit-band bolt fitting lit from either side: poses apart
    mirror: object = None  # that bolt's fit lit from the other side (a _Fit)
    cap: bool = False  # a front-lit sphere fitted by its lit cap's limb (its size not measured)


def _chord_widths(polygon: np.ndarray, centre, theta: float, at: np.ndarray) -> np.ndarray:
    """Widths (across direction ``theta``) of a polygon's cuts at along-axis offsets ``at``."""
    return _union_chords([polygon], centre, theta, at)


def _union_chords(pieces, centre, theta: float, at) -> np.ndarray:
    """Chord widths of a union of overlapping convex pieces (first to last crossing)."""
    points = pieces[0] if len(pieces) == 1 else np.concatenate(pieces)
    ends = np.cumsum([len(p) for p in pieces])
    x, y = (float(v) for v in centre)
    at = np.asarray(at, dtype=np.float64)
    return kernels.chord_widths(
        np.ascontiguousarray(points, dtype=np.float64),
        ends,
        x,
        y,
        math.cos(theta),
        math.sin(theta),
        at,
    )


class Locator:
    """Classifies and locates blobs against one catalogue, through one view of the plane."""

    def __init__(self, view: PlaneView, catalogue: Catalogue, options: PickOptions) -> None:
        self.view = view
        self.catalogue = catalogue
        self.options = options
        self.projector = (
            Projector(view.centre_mm) if (view.has_camera and options.height_correction) else None
        )
        self.bodies = {p.name: body_of(p) for p in catalogue.parts}
        # under front light a part whose walls are lit at a grazing angle shows only its top
        # faces: both outlines are tried there (FRONT_TOP_KINDS)
        self.front_bodies = {
            p.name: self.bodies[p.name].top_faces()
            for p in catalogue.parts
            if p.kind in FRONT_TOP_KINDS and not (p.kind == "solid" and p.shape == "sphere")
        }
        self.lit_from_front = False  # set per frame by locate_parts
        self.frame_gray = None  # the frame's grey image (set per frame by locate_parts)
        self._band_memo = {}  # a bolt's band areas and fits at poses (:meth:`_band_fit`)
        self.nominal_area = {}
        self.nominal_perimeter = {}
        for p in catalogue.parts:
            sil = silhouette(self.bodies[p.name], (0.0, 0.0), 0.0, None)
            self.nominal_area[p.name] = union_of_convex(list(sil.pieces), ()).area
            hull = cv2.convexHull(np.vstack(sil.pieces).astype(np.float32))
            self.nominal_perimeter[p.name] = cv2.arcLength(hull, True)
        # parts that differ only by colour have one body: fitted once, told apart by colour
        self.shapes: dict[tuple, list] = {}
        self._keys = {p.name: _geometry_key(p) for p in catalogue.parts}
        for p in catalogue.parts:
            key = self._keys[p.name]
            self.shapes.setdefault(key, []).append(p)
        first = [parts[0] for parts in self.shapes.values()]
        # under front light a bolt may show only its lit band and head flats: its area there
        # down to that of its narrowest band (BOLT_MIN_HALF_ANGLE) with the head's top flat
        self._front_low_area = np.array(
            [
                _area_of(silhouette(bolt_lit_body(p, BOLT_MIN_HALF_ANGLE), (0, 0), 0.0, None))
                if p.kind == "bolt"
                else SPHERE_LIMB_SHARE * self.nominal_area[p.name]
                if p.kind == "solid" and p.shape == "sphere"
                else self.nominal_area[p.name]
                for p in first
            ]
        )
        # under front light a sphere's blob may hold gaps of its unlit side (Locator._fit_lit_cap)
        self._front_spheres = np.array([p.kind == "solid" and p.shape == "sphere" for p in first])
        # what bounds a vertical prism's silhouette wherever its fit ends (Locator._hopeless)
        self._prism_bounds = {
            self._keys[p.name]: _prism_bounds(p, self.bodies[p.name]) for p in first
        }
        self._shape_table = (
            np.array([self.nominal_area[p.name] for p in first]),
            np.array([self.nominal_perimeter[p.name] for p in first]),
            np.array([float(p.resting_height) for p in first]),
            np.array([_n_holes(p) for p in first]),
        )

    def _areas_possible(self, obs: Region, sigma_mm: float, n_holes: int) -> np.ndarray:
        """:meth:`_area_possible` for every shape at once (and the number of holes)."""
        a, perimeter, height, holes = self._shape_table
        slack = ACCEPT_SIGMA * perimeter * sigma_mm
        high = a
        if self.projector is not None:
            k = self.view.height_mm / (self.view.height_mm - height)
            r = _norm(obs.centroid - self.view.nadir_mm)
            high = k * k * a + k * (k - 1) * r * perimeter
        low = self._front_low_area if self.lit_from_front else a
        same = holes == n_holes
        if self.lit_from_front:
            same = same | self._front_spheres
        return same & (low - slack <= obs.area) & (obs.area <= high + slack)

    def _worth_fitting(self, shapes: list, obs: Region, obs_holes, sigma_mm: float) -> list:
        """The shapes whose fit may come within ``ACCEPT_SIGMA`` (:meth:`_hopeless` sets the
        others aside; under front light every one: a lit face is not the whole body)."""
        if self.lit_from_front:
            return shapes
        bounds = self._prism_bounds
        r = None  # the blob's distance from the nadir, once for all its candidates
        if self.projector is not None:
            r = _norm(obs.centroid - self.view.nadir_mm)
        return [
            parts
            for parts in shapes
            if not self._hopeless(bounds[self._keys[parts[0].name]], obs, obs_holes, sigma_mm, r)
        ]

    def _hopeless(self, bounds, obs: Region, obs_holes, sigma_mm: float, r=None) -> bool:
        """Is the score of a vertical prism's fit (:meth:`_fit`) above ``ACCEPT_SIGMA``
        wherever the fit ends, without fitting it? (``bounds``: :func:`_prism_bounds`; None:
        not a vertical prism, never set aside; ``r``: the observed centroid's distance from the
        nadir, if known.)

        Every point of the body, at height ``z`` over its footprint's point ``p``, is seen at
        ``p + (k(z) - 1) (p - N)`` (``N`` the nadir, ``k(z) = H / (H - z)``, at most ``k`` at
        the top): within a segment ``(k - 1) (c - N)`` (``c`` the footprint centre) and a disc
        of ``(k - 1) R`` of it (``R`` the body's reach from ``c``). So the predicted centroid is
        within ``k R + (k - 1) |c - N|`` of ``c``, each fit step puts ``c`` that far from the
        observed centroid (``r`` from ``N``), and from the start (nearer ``N`` than ``r``) no
        step takes it further from ``N`` than ``x = (r + k R) / (2 - k)``. The silhouette holds
        the footprint (its bottom face): each of its widths is at least the footprint's (its
        least ``w``) and at most the footprint's diameter ``D`` plus ``(k - 1) (x + 2 R)``.

        - Shape: with ``d`` the support functions' difference less its mean at the
          ``N_DIRECTIONS`` directions, a width's difference is two of ``d``'s plus twice its
          mean, so ``sum d^2`` is at least a quarter of the range of the widths' differences
          squared, which is at least the difference of the two widths' ranges. An observed
          range beyond the prediction's largest by ``WIDTH_RANGE_SIGMA`` edge sigmas is a
          shape score above ``ACCEPT_SIGMA``.
        - Hole (one): the predicted hole is within its bottom opening (light passes where both
          openings let it), so its area and perimeter are at most the opening's: an observed
          hole larger than that by ``ACCEPT_SIGMA`` perimeter sigmas is a hole score above it.
        """
        if bounds is None:
            return False
        spread, reach, top, hole_area, hole_perimeter, cut = bounds
        # a back-lit solid's predicted vertices are rounded (_rounded_support): each support
        # value down by at most its deepest vertex cut (and the arcs' nine points short of
        # their arc by under 1/64 of it), each width by twice that
        grow = 2.0 * 1.02 * cut * BACK_BLUR_PX * sigma_mm / EDGE_SIGMA_PX
        if self.projector is not None:
            k = self.view.height_mm / (self.view.height_mm - top)
            if r is None:
                r = _norm(obs.centroid - self.view.nadir_mm)
            x = (r + k * reach) / (2.0 - k)
            grow += (k - 1.0) * (x + 2.0 * reach)
        beyond = obs.width_range() - (spread + grow) * (1 + BOUND_SLACK)
        if beyond > WIDTH_RANGE_SIGMA * sigma_mm + BOUND_SLACK_MM:
            return True
        if hole_area is not None and len(obs_holes) == 1:
            excess = obs_holes[0].area - hole_area * (1 + BOUND_SLACK) - BOUND_SLACK_MM
            if excess > ACCEPT_SIGMA * sigma_mm * hole_perimeter * (1 + BOUND_SLACK):
                return True
        return False

    def _area_possible(self, part, obs: Region, sigma_mm: float) -> bool:
        """Can this part's silhouette have the observed area anywhere on the plane?

        Between its footprint's area and that of the hull of the footprint and its top seen
        from the camera at the observed place (magnified by ``k = H / (H - h)`` and shifted by
        ``(k - 1) r``, ``r`` the distance from the nadir): ``k^2 A + k (k - 1) r P``, with
        ``ACCEPT_SIGMA`` of edge noise either side.
        """
        a = self.nominal_area[part.name]
        perimeter = self.nominal_perimeter[part.name]
        slack = ACCEPT_SIGMA * perimeter * sigma_mm
        high = a
        if self.projector is not None:
            k = self.view.height_mm / (self.view.height_mm - part.resting_height)
            r = _norm(obs.centroid - self.view.nadir_mm)
            high = k * k * a + k * (k - 1) * r * perimeter
        return a - slack <= obs.area <= high + slack

    # --- one candidate -------------------------------------------------------------------
    def _predict(self, part, centre, theta, body=None):
        body = self.bodies[part.name] if body is None else body
        sil = silhouette(body, centre, theta, self.projector)
        return sil, union_of_convex(list(sil.pieces), _POWERS[symmetry_of(part)])

    def centre_at_height(self, located: Located, scale: float) -> np.ndarray:
        """The footprint centre (2,) mm of a located part were it ``scale`` times as tall.

        The same fixed-point fit as the pose, from the pose found, with the body's heights
        scaled: two cameras see a part's top shifted differently, and the height at which
        their centres agree is the part's measured height (:mod:`.stereo`).
        """
        part, obs = located.part, located.region_mm
        body = (located.body or self.bodies[part.name]).scaled_height(scale)
        sym = symmetry_of(part)
        centre = np.array([located.x_mm, located.y_mm])
        theta = located.theta or 0.0
        for _ in range(MAX_ITERATIONS):
            _, pred = self._predict(part, centre, theta, body)
            step = obs.centroid - pred.centroid
            centre = centre + step
            if sym:
                theta += _wrap(obs.angle(sym) - pred.angle(sym), 2 * math.pi / sym)
            if np.hypot(*step) < CONVERGED_MM / 10:
                break
        return centre

    def _start(self, part, obs: Region) -> tuple[np.ndarray, float]:
        """Initial pose: the centroid brought down from half the part's height; the angle seen."""
        centre = obs.centroid.copy()
        if self.projector is not None:  # view.plane_to_footprint of one point
            nadir, height = self.view.nadir_mm, self.view.height_mm
            centre = nadir + (centre - nadir) * ((height - part.resting_height / 2) / height)
        return centre, obs.angle(symmetry_of(part)) or 0.0

    def _fit(self, part, obs: Region, obs_holes, sigma_mm: float, body=None) -> _Fit:
        sym = symmetry_of(part)
        centre, theta = self._start(part, obs)
        obs_angle = obs.angle(sym)
        shift = np.zeros(2)
        powers = _POWERS[sym]
        body_fitted = self.bodies[part.name] if body is None else body
        for k in range(MAX_ITERATIONS):
            posed = centre, theta  # the pose of the last prediction (its holes: after the fit)
            sil = silhouette(body_fitted, centre, theta, self.projector, holes=False)
            pred = region_of(*convex_union_terms(sil.pieces), powers)
            if k < 2:  # far off in area: not this part (the pose is not fitted yet: looser)
                area = pred.area
                rough = abs(obs.area - area) / (2 * math.sqrt(math.pi * area) * sigma_mm)
                # the start pose of a tall part at the field's edge may be off (its yaw taken
                # from a silhouette that is not its footprint) and its area with it: a 25 mm cube
                # there was 7.5-8.5 off at the start, under 1 when fitted: one step before a
                # near miss is rejected
                if rough > PRESELECT_SIGMA * (PRESELECT_START if k == 0 else 1.0):
                    return _Fit(part, centre, theta, None, [], rough, "area", body)
            step = obs.centroid - pred.centroid
            turn = _wrap(obs_angle - pred.angle(sym), 2 * math.pi / sym) if sym else 0.0
            centre = centre + step
            theta += turn
            if np.hypot(*step) < CONVERGED_MM and abs(turn) < CONVERGED_RAD:
                shift = step  # the last prediction, moved by the last (tiny) step, is final
                break
        if part.kind == "plate":  # the holes say which way round (axis found mod 180)
            # by centroids and areas: the centroids alone do not tell a plate whose holes lie
            # symmetric about its centre (a circle and a square of one size at its two ends)
            best = None
            for t in (theta, theta + math.pi):
                s2, p2 = self._predict(part, centre, t, body)
                err = _holes_miss_mm([h for h in s2.holes if len(h) >= 3], obs_holes)
                if best is None or err < best[0]:
                    best = (err, t, s2, p2)
            _, theta, sil, pred = best
            shift = np.zeros(2)
            hole_polys = sil.holes
        else:
            hole_polys = silhouette_holes(body_fitted, *posed, self.projector)
        hull = np.vstack(sil.pieces)
        perimeter = cv2.arcLength(cv2.convexHull(hull.astype(np.float32)), True)
        e_area = abs(obs.area - pred.area) / (perimeter * sigma_mm)
        if self.lit_from_front and part.kind == "solid" and sym:
            # a front-lit prism's outline (its top face and lit walls: their union's hull) is
            # blurred and thresholded too: its vertices rounded by the front blur
            blur_mm = FRONT_VERTEX_BLUR_PX * sigma_mm / FRONT_EDGE_SIGMA_PX
            whole = cv2.convexHull(hull.astype(np.float32)).reshape(-1, 2).astype(np.float64)
            dh = obs.support() - _rounded_support(whole, pred.centroid, blur_mm)
        elif self.lit_from_front or part.kind != "solid" or not sym or len(sil.pieces) != 1:
            dh = obs.support() - pred.support()
        else:  # a back-lit prism's vertices, blurred and thresholded, are rounded
            blur_mm = BACK_BLUR_PX * sigma_mm / EDGE_SIGMA_PX
            dh = obs.support() - _rounded_support(sil.pieces[0], pred.centroid, blur_mm)
        # the shape as a chi-square over the support function's directions, as a normal deviate
        # (neighbouring directions share their extreme point: SHAPE_DOF independent ones)
        dh -= dh.sum() / len(dh)  # dh.mean() to the bit, without its overhead
        chi2 = SHAPE_DOF * (math.sqrt(float((dh * dh).sum()) / len(dh)) / sigma_mm) ** 2
        e_shape = max(0.0, (chi2 - SHAPE_DOF) / math.sqrt(2 * SHAPE_DOF))
        worst, why = max((e_area, "area"), (e_shape, "shape"))
        holes_pred = [region_of([h + shift], powers=()) for h in hole_polys if len(h) >= 3]
        if len(holes_pred) != len(obs_holes):
            return _Fit(part, centre, theta, pred, holes_pred, math.inf, "holes", body)
        used = set()
        for hp, poly in zip(holes_pred, hole_polys, strict=True):
            k = min(
                (i for i in range(len(obs_holes)) if i not in used),
                key=lambda i: _norm(obs_holes[i].centroid - hp.centroid),
            )
            used.add(k)
            ho = obs_holes[k]
            p_h = cv2.arcLength(poly.astype(np.float32), True)
            e_hole = abs(ho.area - hp.area) / (p_h * sigma_mm)
            off = _norm(ho.centroid - hp.centroid) / sigma_mm
            worst, why = max((worst, why), (e_hole, "hole area"), (off, "hole position"))
        return _Fit(part, centre, theta, pred, holes_pred, worst, why, body)

    def _fit_lit_walls(self, part, obs: Region, obs_holes, sigma_mm: float, best: _Fit) -> _Fit:
        """Front light: the best of ``best`` (the silhouette's fit) and the fits of the part's
        top face with each subset of the walls the camera sees (:meth:`Body.lit_walls`; the
        top face alone without a camera model)."""
        if self.projector is None:
            variants = [self.front_bodies[part.name]]
        else:
            centre, theta = self._start(part, obs)
            variants = self.bodies[part.name].lit_walls(self.view.nadir_mm, centre, theta)
            variants = variants or [self.front_bodies[part.name]]
        for body in variants:
            f = self._fit(part, obs, obs_holes, sigma_mm, body)
            if f.score < best.score:
                best = f
        return best

    def _fit_lit_bolt(self, part, obs: Region, sigma_mm: float, best: _Fit) -> _Fit:
        """Front light: the best of ``best`` and the fits of the bolt's lit band and head flats
        (:func:`~.silhouette.bolt_lit_body`), the band's half angle solved so that the
        predicted area is the observed one (at the start, then at the fitted pose); its turn
        (a lamp to one side) 0 first, then the others of ``BOLT_BAND_TURNS`` while no fit is
        within half the acceptance."""
        self._band_memo = {}  # this blob's and part's (kept for the call only)
        centre, theta = self._start(part, obs)
        turns = BOLT_BAND_TURNS
        if self.projector is not None and BOLT_TURN_TO_CAMERA:
            turns = (*turns, self._camera_turn(part, centre, theta))
        band_turn, band_score = None, math.inf  # the best band's turn and head
        for turn in turns:
            if turn and best.score <= ACCEPT_SIGMA / 2:
                break
            for flats in (1, 3):
                body_at = functools.partial(bolt_lit_body, part, head_flats=flats, turn=turn)
                bounds = _band_bounds(turn)
                f = self._band_fit(part, obs, sigma_mm, obs.area, (centre, theta), body_at, bounds)
                if f.score < band_score:
                    band_turn, band_score = (turn, flats), f.score
                if f.score < best.score:
                    best = f
        if best.score <= ACCEPT_SIGMA / 2:
            return best
        if band_score <= BOLT_TAPER_WITHIN * ACCEPT_SIGMA:
            # a highlight whose strength changes along the shank (under a ring light its half
            # vector's component along the axis changes with the view along it): the band
            # tapered, at the best band's turn and head
            best = self._fit_tapered_band(part, obs, sigma_mm, best, *band_turn)
        sides = []
        for side in BOLT_LIMB_SIDES:
            body_at = functools.partial(_limb_body, part, side=side)
            bounds = _band_bounds(side, limb=True)
            sides.append(
                self._band_fit(part, obs, sigma_mm, obs.area, (centre, theta), body_at, bounds)
            )
        # the band at one limb and the head's flats on that side, or the mirror image shifted
        # across the axis: for one band width (cos^2 a = af / (4 sqrt 3 r)) the two outlines
        # are the same, and near it the model's own errors (not the noise) decide which fits
        # better (a mirror pose 4 mm off at 0.6 sigma, the true one at 3.1; or at 5.7 and 8.1).
        # One within the acceptance and its mirror not far beyond it (MIRROR_SIGMA), poses
        # apart by more than the noise allows: which side is lit (where it lies) is not seen
        first, other = sorted(sides, key=lambda f: f.score) if len(sides) == 2 else (best, best)
        marked = _lit_from_either_side(first, other, sigma_mm)
        if marked is not None:
            sides = [marked]
        for f in sides:
            if f.score < best.score:
                best = f
        if best.score > ACCEPT_SIGMA:
            best = self._fit_lamp_band(part, obs, sigma_mm, best)
        return best

    def _fit_tapered_band(self, part, obs, sigma_mm: float, best: _Fit, turn, flats) -> _Fit:
        """The best of ``best`` and the fits of the band at ``turn`` with the head's ``flats``
        tapered (:func:`~.silhouette.bolt_lit_body`) by ``BOLT_BAND_TAPERS``: the first both
        ways, the others the way that fitted better; its half angle solved for the area."""
        centre, theta = self._start(part, obs)
        tapered = {}
        for k, size in enumerate(BOLT_BAND_TAPERS):
            ways = (1.0, -1.0) if k == 0 else (min(tapered, key=lambda w: tapered[w]),)
            for way in ways:
                taper = way * size
                body_at = functools.partial(
                    bolt_lit_body, part, head_flats=flats, turn=turn, taper=taper
                )
                bounds = _band_bounds(turn, taper=taper)
                f = self._band_fit(part, obs, sigma_mm, obs.area, (centre, theta), body_at, bounds)
                tapered[way] = min(tapered.get(way, math.inf), f.score)
                if f.score < best.score:
                    best = f
        return best

    def _fit_lamp_band(self, part, obs: Region, sigma_mm: float, best: _Fit) -> _Fit:
        """Front light, a bolt none of whose bands fits: the best of ``best`` and the fits of
        the band a lamp to one side lights (:func:`~.silhouette.bolt_lamp_body`) at each of
        ``LAMP_TURNS``, its half angle solved for the observed area plus each of
        ``LAMP_INSETS`` of the threshold's inset along the outline. As the limb band's: a best
        fit on one side of up (turn) within the acceptance whose best on the other side is
        within ``MIRROR_SIGMA`` of it, the two poses apart beyond the noise, is marked as lit
        from either side (:meth:`_lit_side` may tell). A band that lights no head flat is not
        fitted (it does not say which end is the head)."""
        centre, theta = self._start(part, obs)
        hull = cv2.convexHull(obs.polygons[0].astype(np.float32))
        inset_mm = FRONT_INSET_PX * sigma_mm / FRONT_EDGE_SIGMA_PX
        perimeter = cv2.arcLength(hull, True)
        sides = {}  # the best fit with the lamp toward -y, +y (turn 0: both)
        for turn in LAMP_TURNS:
            for inset in LAMP_INSETS:
                area = obs.area + inset * inset_mm * perimeter
                body_at = functools.partial(bolt_lamp_body, part, turn=turn)
                bounds = _band_bounds(turn, lamp=True)
                f = self._band_fit(
                    part, obs, sigma_mm, area, (centre, theta), body_at, bounds, needs_flat=True
                )
                if f is None:
                    continue
                for side in (-1.0, 1.0) if turn == 0 else (math.copysign(1.0, turn),):
                    if side not in sides or f.score < sides[side].score:
                        sides[side] = f
        if not sides:
            return best
        ranked = sorted(sides.values(), key=lambda f: f.score)
        first, other = ranked[0], ranked[-1]  # one side only: the same fit, no mirror
        first = _lit_from_either_side(first, other, sigma_mm) or first
        return first if first.score < best.score else best

    def _fit_lit_cap(self, part, obs: Region, sigma_mm: float, best: _Fit, obs_holes=()) -> _Fit:
        """Front light: the better of ``best`` and the fit of a sphere's lit cap by its limb.

        A lamp to one side lights the sphere's half toward it; beyond the terminator it is lit
        by the ambient alone, darker than the table beside it, and not found: the outline is
        the limb on the lit side and, on the other, a curve inside the disc. So the predicted
        limb (the whole silhouette, :func:`~.silhouette.silhouette`) is fitted to the observed
        support function (about a fixed origin) over the directions where the two agree within
        ``SPHERE_UNLIT_SIGMA`` edge sigmas, by least squares in the centre and an offset of
        the outline along its normals (a support value moves by ``d . step + offset``: the
        lit limb's edge, its step bright and steep, may lie off the model's by a pixel, and
        one side alone cannot tell that from the centre); the other directions are the unlit
        side. At least ``SPHERE_LIMB_SHARE`` of the directions must be limb, the rest one run.
        The score: the limb directions' chi-square as in :meth:`_fit` (its degrees of freedom
        their share of ``SHAPE_DOF``) and the offset in edge sigmas (a whole disc's area test:
        its area off by the perimeter times the offset). The diameter is then not measured
        (``_Fit.cap``). A sphere has no hole: a hole of the blob (``obs_holes``) is a gap of
        the mask (the dim side's ragged edge enclosing the table) when it lies beyond
        ``SPHERE_GAP_OFF`` of the radius from the centre (a washer's or a nut's hole is at its
        centre); a hole nearer, and the blob is not this cap."""
        body = self.bodies[part.name]
        origin = obs.centroid
        h_obs = ((obs.polygons[0] - origin) @ DIRECTIONS).max(axis=0)
        centre, offset = obs.centroid.copy(), 0.0
        columns = np.column_stack([DIRECTIONS.T, np.ones(N_DIRECTIONS)])

        def residual(centre, offset):
            limb_poly = silhouette(body, centre, 0.0, self.projector).pieces[0]
            dh = h_obs - ((limb_poly - origin) @ DIRECTIONS).max(axis=0) - offset
            return limb_poly, dh, dh > -SPHERE_UNLIT_SIGMA * sigma_mm

        # the start: the centroid lies toward the lamp; moved toward the deepest miss (the
        # unlit side) until the limb opposite it is the observed outline there
        _, dh, _ = residual(centre, offset)
        deepest = int(np.argmin(dh))
        centre = centre - dh[(deepest + N_DIRECTIONS // 2) % N_DIRECTIONS] * DIRECTIONS[:, deepest]
        for _ in range(2 * MAX_ITERATIONS):
            _, dh, limb = residual(centre, offset)
            if limb.sum() < 4:
                return best
            step = np.linalg.lstsq(columns[limb], dh[limb], rcond=None)[0]
            centre, offset = centre + step[:2], offset + float(step[2])
            if np.hypot(*step[:2]) < CONVERGED_MM / 10 and abs(step[2]) < CONVERGED_MM / 10:
                break
        limb_poly, dh, limb = residual(centre, offset)
        k = int(limb.sum())
        runs = int(np.count_nonzero(limb != np.roll(limb, 1)))  # changes around the circle
        if k < SPHERE_LIMB_SHARE * N_DIRECTIONS or runs > 2:
            return best
        radius = float(np.mean(np.hypot(*(limb_poly - limb_poly.mean(axis=0)).T)))
        for hole in obs_holes:
            off = hole.centroid - centre
            if np.hypot(*off) < SPHERE_GAP_OFF * radius:
                return best
        dof = SHAPE_DOF * k / N_DIRECTIONS
        chi2 = dof * (math.sqrt(float((dh[limb] ** 2).mean())) / sigma_mm) ** 2
        e_shape = max(0.0, (chi2 - dof) / math.sqrt(2 * dof))
        worst, why = max((abs(offset) / sigma_mm, "limb offset"), (e_shape, "limb"))
        if worst >= best.score:
            return best
        pred = region_of([limb_poly], powers=())
        return _Fit(part, centre, 0.0, pred, [], worst, why, cap=True)

    def _camera_turn(self, part, centre, theta: float) -> float:
        """The turn (rad, toward the body's +y) of the direction from a bolt's axis midpoint
        to the camera, in the shank's cross-section: where a lamp at the lens (a ring light)
        lights the shank brightest (its surface facing the lens, and the lamps around it)."""
        tilt = part.axis_tilt_rad
        c, s = math.cos(theta), math.sin(theta)
        up = np.array([-math.sin(tilt) * c, -math.sin(tilt) * s, math.cos(tilt)])
        side = np.array([-s, c, 0.0])
        mid = np.array([centre[0], centre[1], part.resting_height / 2])
        to = self.projector.centre_mm - mid
        return math.atan2(float(to @ side), float(to @ up))

    def _band_fit(
        self, part, obs, sigma_mm: float, area, start, body_at, bounds, needs_flat=False
    ) -> _Fit | None:
        """The fit of the band ``body_at(half_angle)`` gives, its half angle solved
        (:meth:`_band_angle`) for ``area`` at the ``start`` pose, then again at the fitted pose
        (fitted again only if it moved: else the same body, the same fit). ``needs_flat``: a
        body that lights no head flat is not fitted (None: it does not say which end is the
        head). A body's fit is kept (``_band_memo``, as :meth:`_band_angle`'s areas: the
        same body, observation and part give the same fit): the lamp band's insets and a band
        whose angle stops at its bound ask for it again."""
        angle = self._band_angle(body_at, bounds, area, *start)
        body = body_at(angle)
        if needs_flat and len(body.pieces) < 2:
            return None
        f = self._band_body_fit(part, obs, sigma_mm, body)
        again = self._band_angle(body_at, bounds, area, f.centre, f.theta, angle)
        if again == angle:
            return f
        body = body_at(again)
        if needs_flat and len(body.pieces) < 2:
            return None
        return self._band_body_fit(part, obs, sigma_mm, body)

    def _band_body_fit(self, part, obs, sigma_mm: float, body) -> _Fit:
        """``self._fit`` of a band's body (no holes), kept in ``_band_memo``."""
        key = ("fit", body, obs, part, sigma_mm)  # the objects: kept alive with their fit
        f = self._band_memo.get(key)
        if f is None:
            f = self._fit(part, obs, [], sigma_mm, body)
            self._band_memo[key] = f
        return f

    def _band_angle(self, body_at, bounds, area, centre, theta, start=None) -> float:
        """The half angle (rad) within ``bounds`` (:func:`_band_bounds`) of the band
        ``body_at(half_angle)`` gives whose predicted area at the pose is ``area`` (secant
        steps; area grows with the angle). A body's area at a pose is kept (``_band_memo``,
        reset by each :meth:`_fit_lit_bolt`: its bands' searches start at the same pose and
        bounds, and a point-lit frame's solves ask for a third of their areas again)."""
        lo, hi = bounds
        pose = float(centre[0]), float(centre[1]), float(theta)

        def area_at(angle):
            body = body_at(angle)  # kept (lru_cache): the same object for the same band
            key = (body, *pose)  # the body itself: kept alive with its area
            area = self._band_memo.get(key)
            if area is None:
                area = silhouette_area(body, centre, theta, self.projector)
                self._band_memo[key] = area
            return area

        a0 = lo if start is None else max(lo, start - 0.1)
        a1 = hi if start is None else min(hi, start + 0.1)
        f0, f1 = area_at(a0) - area, area_at(a1) - area
        for _ in range(6):
            if f1 == f0:
                break
            a2 = min(hi, max(lo, a1 - f1 * (a1 - a0) / (f1 - f0)))
            a0, f0 = a1, f1
            a1, f1 = a2, area_at(a2) - area
            if abs(a1 - a0) < 1e-3 or abs(f1) < BAND_AREA_TOLERANCE * area:
                break
        return a1

    # --- one blob --------------------------------------------------------------------------
    def locate(
        self,
        blob: seg.Blob,
        outer_mm: np.ndarray,
        holes_mm: Sequence[np.ndarray],
        image: np.ndarray,
        edges_px: Sequence[np.ndarray],
        mask: np.ndarray,
        colour_image: np.ndarray | None = None,
    ) -> Located | None:
        """One blob: ``outer_mm``/``holes_mm`` its contours on the plane, ``edges_px`` the same
        contours in the image (moved onto the edge), outer first. ``colour_image``: a separate
        frame the colour is read from (see :func:`locate_parts`)."""
        obs = region_of([outer_mm], powers=())  # its moments as the candidates need them
        jacobian = obs.area / _shoelace(edges_px[0])  # local mm^2 per px^2
        scale_mm_per_px = math.sqrt(jacobian)
        grey = None
        if self.frame_gray is not None and not self.lit_from_front and not blob.touches_border:
            grey = _grey_areas(blob, self.frame_gray, mask)
        coverage = None
        if grey is None:
            outer_px = _counted_area(blob.outer, False)
            holes_px = [_hole_pixels(h, mask) for h in blob.holes]
        else:
            outer_px, holes_px, coverage = grey
        obs = replace(obs, area=outer_px * jacobian)
        # the mean pixel (mean(axis=0) to the bit: the integer sums are exact in float64)
        px = tuple(float(v) / len(blob.outer) for v in blob.outer.sum(axis=0).tolist())
        if obs.area < self.options.min_area_mm2:
            return None
        obs_holes, obs_holes_all = [], []
        for h in holes_mm:
            r = region_of([h], powers=())
            r = replace(r, area=holes_px[len(obs_holes_all)] * jacobian)
            obs_holes_all.append(r)
            if r.area >= MIN_HOLE_AREA_MM2:
                obs_holes.append(r)
        base = dict(
            kind=None,
            colour=None,
            x_mm=float(obs.centroid[0]),
            y_mm=float(obs.centroid[1]),
            yaw_deg=None,
            size_mm={},
            deviation_pct={},
            px=px,
            region_mm=obs,
            outline_px=blob.outer,
        )
        if blob.touches_border:
            return Located(cls="unknown", reason="cut by the image border", **base)
        sigma = (FRONT_EDGE_SIGMA_PX if self.lit_from_front else EDGE_SIGMA_PX) * scale_mm_per_px
        possible = self._areas_possible(obs, sigma, len(obs_holes))
        shapes = [
            parts for parts, ok in zip(self.shapes.values(), possible.tolist(), strict=True) if ok
        ]
        keep = self._worth_fitting(shapes, obs, obs_holes, sigma)
        colour = None
        fits = self._fits(keep, obs, obs_holes, sigma)
        fits_ok = [f for f in fits if f.score <= ACCEPT_SIGMA]
        if not fits_ok and len(keep) < len(shapes):
            # those set aside are not accepted either, but the nearest of all names the reason
            fits = self._fits(shapes, obs, obs_holes, sigma)
        if not fits_ok:
            if fits:
                near = fits[0]
                reason = (
                    f"matches no catalogue part (nearest {near.part.name}: {near.why} off by "
                    f"{near.score:.1f} sigma)"
                )
            else:
                biggest = max(self.nominal_area.values())
                reason = (
                    "touching or overlapping parts"
                    if obs.area > 1.5 * biggest or len(obs_holes) > 3
                    else "matches no catalogue part"
                ) + f" (area {obs.area:.0f} mm2, {len(obs_holes)} hole(s))"
            # front light: a shadow across a plate's hole (back light casts none: unchanged)
            plate = self._plate_outline(outer_mm, sigma) if self.lit_from_front else None
            if plate is not None:  # its holes do not match: placed by its outline
                name, centre = plate
                reason += f"; the outline of a {name}, its holes not all seen"
                base = {**base, "x_mm": float(centre[0]), "y_mm": float(centre[1])}
            return Located(cls="unknown", reason=reason, **{**base, "colour": colour})
        # colour decides between solids of the same shape (measured only when it can matter)
        solids = [f for f in fits_ok if f.part.kind == "solid"]
        unseen = (
            f"a {solids[0].part.shape}: its colour is not visible (back light?)" if solids else ""
        )
        if solids and colour_image is not None:
            colour, unseen = self._colour_of_frame(blob, colour_image, mask)
            unseen = f"a {solids[0].part.shape}: {unseen}" if colour is None else ""
        elif solids and image.ndim == 3:
            colour = self._colour(blob, image)
        if solids and len({f.part.colour for f in solids}) > 1 or (solids and colour is not None):
            if colour is None:
                return Located(cls="unknown", reason=unseen, **base)
            same = [f for f in fits_ok if f.part.kind != "solid" or f.part.colour == colour]
            if not same:
                return Located(
                    cls="unknown",
                    reason=f"a {solids[0].part.shape} of colour {colour}: not in the catalogue",
                    **{**base, "colour": colour},
                )
            fits_ok = same
        # two different bodies both within the noise, neither clearly the better: the camera
        # cannot tell them apart here (the scores are in sigma: a difference of squares under
        # AMBIGUOUS_CHI2 is a likelihood ratio under e^(AMBIGUOUS_CHI2 / 2))
        shapes_ok = {}
        for f in fits_ok:
            shapes_ok.setdefault(self._keys[f.part.name], f)
        ranked = list(shapes_ok.values())
        if len(ranked) > 1 and ranked[1].score ** 2 - ranked[0].score ** 2 < AMBIGUOUS_CHI2:
            first, second = ranked[:2]
            return Located(
                cls="unknown",
                reason=(
                    f"ambiguous: {first.part.name} ({first.score:.1f} sigma) or "
                    f"{second.part.name} ({second.score:.1f} sigma)"
                ),
                **{**base, "colour": colour},
            )
        best = fits_ok[0]
        if best.mirror_mm is not None:
            lit = self._lit_side(best, blob, mask)
            if lit is not None and lit.score <= ACCEPT_SIGMA:
                best = lit
        if best.mirror_mm is not None:
            return Located(
                cls="unknown",
                reason=(
                    f"ambiguous: {best.part.name} lit from either side ({best.score:.1f} sigma; "
                    f"the two poses {best.mirror_mm:.1f} mm apart)"
                ),
                **{**base, "colour": colour},
            )
        return self._result(best, obs, obs_holes, blob, colour, base, coverage, jacobian)

    def _plate_outline(self, outer_mm: np.ndarray, sigma_mm: float):
        """A plate's (name, footprint centre) from a blob's outer outline alone, or None.

        A shadow across a plate's hole joins it to the outside or splits it (raking light):
        the holes no longer match, but the outline's hull is still the plate's rectangle where
        its sides are seen. Its axis: the hull's edges that lie within PLATE_AXIS_DEG of the
        least-area rectangle's (a corner cut by a shadow leaves a slanted edge, left out);
        its centre: the hull's mid-extent along both axes, against the same of the predicted
        silhouette (so the top's parallax cancels). Accepted only when both extents are the
        plate's within PLATE_EXTENT_SIGMA edge sigmas, no outline point lies beyond the
        predicted silhouette by that much (nothing else in the blob) and the outline runs on
        the predicted rectangle's sides for PLATE_SIDES_SEEN of their length.
        """
        plates = [p for p in self.catalogue.parts if p.kind == "plate"]
        if not plates or len(outer_mm) < 8:
            return None
        hull = cv2.convexHull(outer_mm.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        (_, _), (w, h), ang = cv2.minAreaRect(hull.astype(np.float32))
        theta0 = math.radians(ang) + (math.pi / 2 if h > w else 0.0)
        edges = np.roll(hull, -1, axis=0) - hull
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        phi = np.arctan2(edges[:, 1], edges[:, 0])
        off = (phi - theta0 + math.pi / 4) % (math.pi / 2) - math.pi / 4
        keep = np.abs(off) < math.radians(PLATE_AXIS_DEG)
        if lengths[keep].sum() <= 0:
            return None
        theta = (
            theta0
            + float(
                np.arctan2(
                    (lengths[keep] * np.sin(4 * off[keep])).sum(),
                    (lengths[keep] * np.cos(4 * off[keep])).sum(),
                )
            )
            / 4
        )
        axes = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
        tol = PLATE_EXTENT_SIGMA * sigma_mm
        for part in plates:
            centre = hull.mean(axis=0)
            for _ in range(2):
                sil, _ = self._predict(part, centre, theta)
                ph = np.vstack(sil.pieces)
                po, pp = hull @ axes.T, ph @ axes.T
                ext_o = po.max(axis=0) - po.min(axis=0)
                ext_p = pp.max(axis=0) - pp.min(axis=0)
                mid_o = (po.max(axis=0) + po.min(axis=0)) / 2
                mid_p = (pp.max(axis=0) + pp.min(axis=0)) / 2
                centre = centre + (mid_o - mid_p) @ axes
            if np.any(np.abs(ext_o - ext_p) > tol):
                continue
            sil, _ = self._predict(part, centre, theta)
            pred = cv2.convexHull(np.vstack(sil.pieces).astype(np.float32))
            d_out = np.array(
                [cv2.pointPolygonTest(pred, (float(x), float(y)), True) for x, y in outer_mm]
            )
            if d_out.min() < -tol:  # some of the blob beyond the plate: not the plate alone
                continue
            seen = np.abs(d_out) <= tol
            steps = np.hypot(*(np.roll(outer_mm, -1, axis=0) - outer_mm).T)
            perimeter = cv2.arcLength(pred, True)
            if (steps * (seen & np.roll(seen, -1))).sum() < PLATE_SIDES_SEEN * perimeter:
                continue
            return part.name, centre
        return None

    def shadow_cut_bolt(
        self,
        blob: seg.Blob,
        outer_mm: np.ndarray,
        edges_px: Sequence[np.ndarray],
        pieces_mm: Sequence[np.ndarray],
    ) -> Located | None:
        """Two blobs joined (``blob``, its outline ``outer_mm`` on the plane and ``edges_px``
        in the image; ``pieces_mm``: each blob's own outline) that no part fits: one
        ``unknown`` part when they are a bolt cut in two by its head's shadow, else None.

        Each bolt is fitted with its band ended short of the head
        (:func:`~.silhouette.bolt_shadowed_body`, ``SHADOW_GAPS_MM``; the head's top flat alone
        or with the slanted flat toward the lamp) at each of ``LAMP_TURNS``, the band's half
        angle solved for the union's area (:meth:`_band_fit`). The best fit's pose is a bolt's
        when both blobs lie in that bolt's whole silhouette there (``CUT_INSIDE_SIGMA``: at
        most ``CUT_OUTSIDE_SHARE`` of the shank's blob's outline outside, of the head's
        ``CUT_HEAD_OUTSIDE_SHARE``) and the union reaches the shank's end within ``CUT_END_MM``
        (the head's end may be in a shadow): the part is reported at that centre, unknown (its
        shape, the fringe of the head's far flat seen against its own shadow, is not the
        model's), with the nearest bolt and its score in the reason."""
        obs = region_of([outer_mm], powers=())
        jacobian = obs.area / _shoelace(edges_px[0])
        obs = replace(obs, area=_counted_area(blob.outer, False) * jacobian)
        sigma = FRONT_EDGE_SIGMA_PX * math.sqrt(jacobian)
        best = None
        for parts in self.shapes.values():
            part = parts[0]
            if part.kind != "bolt":
                continue
            start = self._start(part, obs)
            for turn in LAMP_TURNS:
                flats = ((0,), (0, 1), (0, 2))
                for gap in SHADOW_GAPS_MM:
                    for lit in flats:
                        body_at = functools.partial(
                            bolt_shadowed_body, part, turn=turn, gap=gap, flats=lit
                        )
                        bounds = _band_bounds(turn, lamp=True)
                        f = self._band_fit(part, obs, sigma, obs.area, start, body_at, bounds)
                        if f.pred is not None and (best is None or f.score < best.score):
                            best = f
        if best is None:
            return None
        whole = silhouette(self.bodies[best.part.name], best.centre, best.theta, self.projector)
        hulls = [cv2.convexHull(np.asarray(p, np.float32)) for p in whole.pieces]
        axis = np.array([math.cos(best.theta), math.sin(best.theta)])
        shank_first = sorted(pieces_mm, key=lambda piece: float((piece @ axis).min()))
        shares = (CUT_OUTSIDE_SHARE, CUT_HEAD_OUTSIDE_SHARE)
        for piece, share in zip(shank_first, shares, strict=True):
            inside = np.full(len(piece), -np.inf)  # signed distance (mm) into the nearest piece
            for hull in hulls:
                d = [cv2.pointPolygonTest(hull, (float(x), float(y)), True) for x, y in piece]
                inside = np.maximum(inside, d)
            if np.mean(inside < -CUT_INSIDE_SIGMA * sigma) > share:
                return None
        end = float((outer_mm @ axis).min() - (np.vstack(whole.pieces) @ axis).min())
        if abs(end) > CUT_END_MM:
            return None
        px = tuple(float(v) / len(blob.outer) for v in blob.outer.sum(axis=0).tolist())
        return Located(
            cls="unknown",
            kind=None,
            colour=None,
            x_mm=float(best.centre[0]),
            y_mm=float(best.centre[1]),
            yaw_deg=None,
            size_mm={},
            deviation_pct={},
            px=px,
            reason=(
                f"a bolt cut in two by a shadow: two blobs (nearest {best.part.name}, its band "
                f"shadowed: {best.why} off by {best.score:.1f} sigma)"
            ),
            region_mm=obs,
            outline_px=blob.outer,
        )

    def _lit_side(self, fit: _Fit, blob, mask) -> _Fit | None:
        """Of a limb-band bolt's two poses lit from either side (``fit`` and ``fit.mirror``,
        the same outline), the one whose unlit half is seen in the grey image, or None.

        Each pose puts the unlit half of the shank (and the head's far flats) on its own side
        of the band: those pixels of its whole silhouette that are not the blob (nor any
        foreground, 2 px off it). Under a lamp to one side they are lit by the ambient alone,
        far darker than the lit table the other pose puts there: a pose is kept when its strip's
        median grey is ``DARK_SIDE_SIGMA`` of the table's spread (that strip's pixels: its
        texture and the frame's noise, measured) below the median of the other pose's strip
        (under this pose, the table beside the band). Neither so (both strips table, or both
        dark: a shadow or another part beside it): None (the bolt stays ambiguous)."""
        if self.frame_gray is None or fit.mirror is None:
            return None
        strips = [self._unlit_strip(f, blob, mask) for f in (fit, fit.mirror)]
        if min(len(v) for v in strips) < DARK_SIDE_MIN_PX:
            return None
        levels = [float(np.median(v)) for v in strips]
        spreads = [
            max(1.4826 * float(np.median(np.abs(v - m))), 0.5)
            for v, m in zip(strips, levels, strict=True)
        ]
        for k, f in enumerate((fit, fit.mirror)):
            if levels[k] < levels[1 - k] - DARK_SIDE_SIGMA * spreads[1 - k]:
                return replace(f, part=fit.part, mirror_mm=None, mirror=None)
        return None

    def _unlit_strip(self, fit: _Fit, blob, mask) -> np.ndarray:
        """The grey values (float64) of the pixels of the part's whole silhouette at ``fit``'s
        pose (eroded by a pixel) that are not foreground (nor within 2 px of it)."""
        gray = self.frame_gray
        h, w = gray.shape
        imap = ImageMap(self.view, (w, h), fit.centre)
        x, y, bw, bh = cv2.boundingRect(blob.outer.reshape(-1, 1, 2))
        pad = 40  # px: a bolt's unlit half is at most its shank's diameter beyond the band
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + bw + pad, w), min(y + bh + pad, h)
        near = cv2.dilate((mask[y0:y1, x0:x1] > 0).astype(np.uint8), seg._KERNEL, iterations=2)
        whole = silhouette(self.bodies[fit.part.name], fit.centre, fit.theta, self.projector)
        inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
        for piece in whole.pieces:
            px = imap.to_image(np.asarray(piece, np.float64)) - [x0, y0]
            cv2.fillPoly(inside, [np.round(px * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
        inside = cv2.erode(inside, seg._KERNEL, iterations=1)
        return gray[y0:y1, x0:x1][(inside > 0) & (near == 0)].astype(np.float64)

    def _fits(self, shapes: list, obs: Region, obs_holes, sigma: float) -> list[_Fit]:
        """Every part of ``shapes`` fitted (the parts of one body once), best first."""
        fits = []
        for parts in shapes:
            f = self._fit(parts[0], obs, obs_holes, sigma)
            if self.lit_from_front and parts[0].name in self.front_bodies:
                f = self._fit_lit_walls(parts[0], obs, obs_holes, sigma, f)
            if self.lit_from_front and parts[0].kind == "bolt":
                f = self._fit_lit_bolt(parts[0], obs, sigma, f)
            if self.lit_from_front and f.score > ACCEPT_SIGMA:
                if parts[0].kind == "solid" and parts[0].shape == "sphere":
                    f = self._fit_lit_cap(parts[0], obs, sigma, f, obs_holes)
            fits.extend(f if p is f.part else replace(f, part=p) for p in parts)
        fits.sort(key=lambda f: f.score)
        return fits

    def _colour(self, blob, image) -> str | None:
        x, y, w, h = cv2.boundingRect(blob.outer.reshape(-1, 1, 2))
        roi = image[y : y + h, x : x + w]
        mask = np.zeros((h, w), np.uint8)
        cv2.drawContours(mask, [blob.outer.reshape(-1, 1, 2) - [x, y]], -1, 255, -1)
        mask = cv2.erode(mask, seg._KERNEL, iterations=3)
        if not mask.any():
            return None
        mean = cv2.mean(roi, mask)[:3]
        return _colour_name([int(round(v)) for v in mean], self.catalogue.colours)

    def _colour_of_frame(self, blob, colour_image, mask) -> tuple[str | None, str]:
        """A blob's colour read from a separate colour frame: (the colour, "") when one catalogue
        colour holds ``COLOUR_SHARE_MIN`` of its eroded pixels and at most ``COLOUR_RING_MAX`` of
        the table's pixels in a ring 3-6 px outside it; else (None, why)."""
        outline = blob.outer.reshape(-1, 1, 2)
        x, y, w, h = cv2.boundingRect(outline)
        pad = 7
        h_img, w_img = mask.shape
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + w + pad, w_img), min(y + h + pad, h_img)
        inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(inside, [outline - [x0, y0]], -1, 255, -1)
        core = cv2.erode(inside, seg._KERNEL, iterations=3).astype(bool)
        grown = cv2.dilate(inside, seg._KERNEL, iterations=6).astype(bool)
        near = cv2.dilate(inside, seg._KERNEL, iterations=3).astype(bool)
        ring = grown & ~near & (mask[y0:y1, x0:x1] == 0)  # the table, by the back light
        if not core.any():
            return None, "too small to read its colour"
        hsv = cv2.cvtColor(np.ascontiguousarray(colour_image[y0:y1, x0:x1]), cv2.COLOR_BGR2HSV_FULL)
        h_deg = hsv[..., 0] * (360.0 / 256.0)
        s1, v1 = hsv[..., 1] / 255.0, hsv[..., 2] / 255.0
        best, share, ring_share = None, 0.0, 0.0
        for name, rng in self.catalogue.colours.items():
            hit = rng.contains(h_deg, s1, v1)
            if hit[core].mean() > share:
                best, share = name, float(hit[core].mean())
                ring_share = float(hit[ring].mean()) if ring.any() else 0.0
        if best is None or share < COLOUR_SHARE_MIN:
            seen = f"{share:.0%} {best}" if best else "no catalogue colour"
            return None, (
                f"the colour frame shows {seen} there (under {COLOUR_SHARE_MIN:.0%}): "
                + COLOUR_FRAME_ASTRAY
            )
        if ring_share > COLOUR_RING_MAX:
            return None, (
                f"the colour frame shows {best} beyond its outline ({ring_share:.0%} of the table "
                f"around it): {COLOUR_FRAME_ASTRAY}"
            )
        return best, ""

    def _result(
        self, fit: _Fit, obs: Region, obs_holes, blob, colour, base, coverage=None, jacobian=1.0
    ) -> Located:
        part = fit.part
        sym = symmetry_of(part)
        sizes, nominal = self._sizes(fit, obs, obs_holes, coverage, jacobian)
        deviation = {k: 100.0 * (sizes[k] - nominal[k]) / nominal[k] for k in sizes}
        out = Located(
            cls=part.name,
            kind=part.kind,
            colour=getattr(part, "colour", None) if part.kind == "solid" else None,
            x_mm=float(fit.centre[0]),
            y_mm=float(fit.centre[1]),
            yaw_deg=_yaw_deg(fit.theta, sym),
            size_mm=sizes,
            deviation_pct=deviation,
            px=base["px"],
            reason=None,
            score=float(fit.score),
            height_mm=float(part.resting_height),
            region_mm=obs,
            outline_px=blob.outer,
            theta=None if sym == 0 else fit.theta,
            part=part,
            body=fit.body,
        )
        if part.kind == "plate":
            out.holes = self._plate_holes(fit, obs_holes)
        if part.kind == "solid" and part.shape == "tri_prism":
            self._first_point(out, blob, fit)
        return out

    def _sizes(
        self, fit: _Fit, obs: Region, obs_holes, coverage=None, jacobian=1.0
    ) -> tuple[dict, dict]:
        """Measured dimensions: nominal x (observed / predicted) of the same estimator.

        With the grey-level ``coverage`` (back light) a bolt's shank diameter is its area
        between two cuts across the axis over their distance (observed and predicted), not
        chords of the thresholded outline."""
        part = fit.part

        def by_area(nom, a_obs, a_pred):
            return nom * math.sqrt(a_obs / a_pred)

        hole_pairs = []
        for hp in fit.holes_pred:
            ho = min(obs_holes, key=lambda o, hp=hp: _norm(o.centroid - hp.centroid))
            hole_pairs.append((ho, hp))
        if part.kind == "bolt":
            # the length along the axis (chords across the lines at -r/2, 0, r/2 off the axis),
            # the shank's width across it at three places along the shank
            side = np.array([-0.25, 0.0, 0.25]) * part.shank_diameter
            pieces = [p for p, s in zip(fit.pred.polygons, fit.pred.signs, strict=True) if s > 0]
            across = fit.theta + math.pi / 2
            if fit.body is not None:  # front light, the lit band: chords within it
                side = _band_offsets(pieces[0], fit.centre, across)
            len_o = _chord_widths(obs.polygons[0], fit.centre, across, side)
            len_p = _union_chords(pieces, fit.centre, across, side)
            if fit.body is not None:
                # the band's width was fitted to the area: the shank's diameter is not measured
                length = part.length + float(np.nanmean(len_o - len_p))
                return {"length": length}, {"length": part.length}
            mid = part.total_length / 2 * math.cos(part.axis_tilt_rad)
            at = np.array(
                [-mid + f * part.length * math.cos(part.axis_tilt_rad) for f in (0.3, 0.45, 0.6)]
            )
            if coverage is not None:
                a0, a1 = (
                    -mid + f * part.length * math.cos(part.axis_tilt_rad) for f in SHANK_STRIP
                )
                width = self._strip_width(coverage, jacobian, pieces[0], fit, a0, a1)
            else:
                w_o = _chord_widths(obs.polygons[0], fit.centre, fit.theta, at)
                w_p = _chord_widths(pieces[0], fit.centre, fit.theta, at)
                width = float(np.nanmean(w_o - w_p))
            sizes = {
                "length": part.length + float(np.nanmean(len_o - len_p)),
                "shank_diameter": part.shank_diameter + width,
            }
            return sizes, {"length": part.length, "shank_diameter": part.shank_diameter}
        if part.kind == "nut":
            ((ho, hp),) = hole_pairs
            nominal = {"across_flats": part.across_flats, "hole_diameter": part.hole_diameter}
            return {
                "across_flats": by_area(part.across_flats, obs.area, fit.pred.area),
                "hole_diameter": by_area(part.hole_diameter, ho.area, hp.area),
            }, nominal
        if part.kind == "washer":
            ((ho, hp),) = hole_pairs
            nominal = {"outer_diameter": part.outer_diameter, "inner_diameter": part.inner_diameter}
            return {
                "outer_diameter": by_area(part.outer_diameter, obs.area, fit.pred.area),
                "inner_diameter": by_area(part.inner_diameter, ho.area, hp.area),
            }, nominal
        if part.kind == "solid" and fit.cap:  # the unlit side not seen: not by the area
            return {}, {}
        if part.kind == "solid":
            return {"size": by_area(part.size, obs.area, fit.pred.area)}, {"size": part.size}
        lo_o, hi_o = obs.extent(fit.theta)
        lo_p, hi_p = fit.pred.extent(fit.theta)
        wlo_o, whi_o = obs.extent(fit.theta + math.pi / 2)
        wlo_p, whi_p = fit.pred.extent(fit.theta + math.pi / 2)
        return {
            "length": part.length + (hi_o - lo_o) - (hi_p - lo_p),
            "width": part.width + (whi_o - wlo_o) - (whi_p - wlo_p),
        }, {"length": part.length, "width": part.width}

    def _strip_width(self, coverage, jacobian, piece, fit: _Fit, a0: float, a1: float) -> float:
        """Observed minus predicted mean width (mm) of a strip across the axis between the
        along-axis offsets ``a0`` < ``a1`` (mm from the fitted centre): the grey-level area in
        the strip (pixel centres mapped onto the plane, each pixel ``jacobian`` mm^2) and the
        predicted piece's, over the strip's length."""
        c, s = math.cos(fit.theta), math.sin(fit.theta)
        h, w = self.frame_gray.shape
        # the plane's map over a part is nearly affine (a pixel's along-axis offset within 0.14 mm
        # over the largest box, measured), taken at the box's centre; pixels within
        # STRIP_EXACT_MM of a cut are mapped exactly below
        ch, cw = coverage.gray.shape
        x0, y0 = coverage.origin
        p0 = np.array([x0 + cw / 2, y0 + ch / 2])
        mm = self.view.lookup(np.array([p0, p0 + [8.0, 0.0], p0 + [0.0, 8.0]]), (w, h))
        # the along-axis offset of a covered pixel (u, v): o + gu u + gv v (only the covered
        # pixels count, the others are 0)
        axis = np.array([c, s])
        gu, gv = (mm[1] - mm[0]) @ axis / 8.0, (mm[2] - mm[0]) @ axis / 8.0
        o = (mm[0] - fit.centre) @ axis - gu * p0[0] - gv * p0[1]
        # near the cuts (where the affine map may put a pixel on the wrong side) exactly
        _, tx, ty = self.view.tables((w, h))
        inside = kernels.strip_values(
            coverage.near,
            coverage.near_values,
            (int(x0), int(y0)),
            (float(o), float(gu), float(gv)),
            (float(a0), float(a1), STRIP_EXACT_MM),
            (tx, ty, float(TABLE_STEP_PX)),
            (float(fit.centre[0]), float(fit.centre[1])),
            (c, s),
        )
        observed = float(inside.sum()) * jacobian
        big = 1e3
        strip = np.array([[a0, -big], [a1, -big], [a1, big], [a0, big]])
        strip = fit.centre + strip @ np.array([[c, s], [-s, c]])
        area, _ = cv2.intersectConvexConvex(piece.astype(np.float32), strip.astype(np.float32))
        return (observed - float(area)) / (a1 - a0)

    def _plate_holes(self, fit: _Fit, obs_holes) -> list[dict]:
        part = fit.part
        out = []
        c, s = math.cos(fit.theta), math.sin(fit.theta)
        for hole, centre, hp in zip(part.holes, part.hole_centres(), fit.holes_pred, strict=True):
            ho = min(obs_holes, key=lambda o, hp=hp: _norm(o.centroid - hp.centroid))
            size = hole.size * math.sqrt(ho.area / hp.area)
            # the hole's footprint centre: the plate's pose applied to its place in the plate
            x = fit.centre[0] + centre[0] * c - centre[1] * s
            y = fit.centre[1] + centre[0] * s + centre[1] * c
            sym = {"circle": 0, "triangle": 3, "square": 4}[hole.shape]
            out.append(
                {
                    "shape": hole.shape,
                    "x_mm": float(x + (ho.centroid[0] - hp.centroid[0])),
                    "y_mm": float(y + (ho.centroid[1] - hp.centroid[1])),
                    "yaw_deg": _yaw_deg(fit.theta, sym),
                    "size_mm": {"size": size},
                    "deviation_pct": {"size": 100.0 * (size - hole.size) / hole.size},
                }
            )
        return out

    def _first_point(self, out: Located, blob, fit: _Fit) -> None:
        """The dissertation's scan line: the first outline pixel met scanning rows from the top."""
        pts = blob.outer
        row = pts[:, 1].min()
        first = pts[pts[:, 1] == row]
        first = first[np.argmin(first[:, 0])].astype(np.float64)
        p = self.view.to_plane(first[None, :])[0]
        if self.projector is not None:
            # a vertex seen on the far side from the nadir is the top face's
            away = np.dot(p - fit.centre, fit.centre - self.view.nadir_mm) > 0
            if away:
                p = self.view.plane_to_footprint(p[None, :], fit.part.height)[0]
        out.first_point_mm = (float(p[0]), float(p[1]))
        out.yaw_scan_deg = _yaw_deg(math.atan2(p[1] - fit.centre[1], p[0] - fit.centre[0]), 3)


@functools.lru_cache(maxsize=256)
def vertex_cut(interior_deg: int) -> float:
    """How far (in blur sigmas) the half-level edge of a blurred corner lies inside its apex,
    along its bisector: the corner (interior angle ``interior_deg``) is the intersection of
    two half-planes, and a Gaussian blur of it is, at a point, the probability that a normal
    deviate about the point lies in both: a bivariate normal's CDF at ``(a, a)``, ``a`` the
    point's distance to either boundary, correlation ``r = -cos(angle)`` (the half-planes'
    normals' product), by Plackett's identity ``Phi(a)^2 + 1 / (2 pi) integral_0^asin(r)
    exp(-a^2 / (1 + sin t)) dt``; the edge is where that is 1/2 (bisected). 0 for a straight
    edge; 1.28 for 60 degrees (a triangle's vertex: its apex only 1/6 up), 0.77 for 90, 0.45
    for 120."""
    half = math.radians(interior_deg) / 2
    if half >= math.pi / 2 - 1e-9:
        return 0.0
    end = math.asin(-math.cos(2 * half))
    nodes, weights = np.polynomial.legendre.leggauss(32)
    t = (nodes + 1) / 2 * end
    w = weights * end / 2 / (2 * math.pi)
    lift = 1 / (1 + np.sin(t))

    def level(x: float) -> float:
        a = x * math.sin(half)
        phi = 0.5 * (1 + math.erf(a / math.sqrt(2)))
        return phi * phi + float(np.dot(w, np.exp(-a * a * lift)))

    lo, hi = 0.0, 10.0
    for _ in range(50):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if level(mid) < 0.5 else (lo, mid)
    return (lo + hi) / 2


def _rounded_support(hull: np.ndarray, centre: np.ndarray, blur_mm: float) -> np.ndarray:
    """The support function (:data:`~.shape.DIRECTIONS`) about ``centre`` of a convex polygon
    ``hull`` (m, 2) mm as a blurred image thresholded at half its step shows it: each vertex
    rounded by the arc tangent to its two edges that is cut back along the bisector by
    :func:`vertex_cut` blur sigmas (``blur_mm``): radius ``cut sin(b) / (1 - sin(b))``, ``b``
    the vertex's half angle (no larger than half the shorter adjacent edge allows)."""
    from metro.robot.vision.shape import DIRECTIONS

    poly = hull if _shoelace(hull) > 0 else hull[::-1]
    prev, nxt = np.roll(poly, 1, axis=0), np.roll(poly, -1, axis=0)
    e_in, e_out = poly - prev, nxt - poly
    len_in, len_out = np.hypot(*e_in.T), np.hypot(*e_out.T)
    n_in = np.column_stack([e_in[:, 1], -e_in[:, 0]]) / len_in[:, None]  # outward (ccw)
    n_out = np.column_stack([e_out[:, 1], -e_out[:, 0]]) / len_out[:, None]
    cos_turn = np.clip(np.einsum("ij,ij->i", n_in, n_out), -1.0, 1.0)
    half = (math.pi - np.arccos(cos_turn)) / 2  # half the interior angle
    cut = np.array([vertex_cut(int(round(math.degrees(2 * b)))) for b in half]) * blur_mm
    sin_b = np.sin(half)
    radius = np.where(sin_b < 1 - 1e-9, cut * sin_b / np.maximum(1 - sin_b, 1e-9), 0.0)
    radius = np.minimum(radius, np.minimum(len_in, len_out) / 2 * np.tan(half))
    points = [poly]
    for k in range(len(poly)):
        if radius[k] <= 0:
            continue
        # the arc's centre: the vertex moved in along the bisector by radius / sin(b)
        m = (n_in[k] + n_out[k]) / (1 + cos_turn[k])
        a0, a1 = math.atan2(n_in[k, 1], n_in[k, 0]), math.atan2(n_out[k, 1], n_out[k, 0])
        a = a0 + np.linspace(0.0, 1.0, 9) * ((a1 - a0) % (2 * math.pi))
        arc = poly[k] - radius[k] * m + radius[k] * np.column_stack([np.cos(a), np.sin(a)])
        points.append(arc)
    pts = np.vstack(points)
    # the vertices themselves are cut off: only the arcs' and the cut vertices' neighbours
    keep = np.ones(len(pts), bool)
    keep[: len(poly)] = radius <= 0
    return ((pts[keep] - centre) @ DIRECTIONS).max(axis=0)


def _lit_from_either_side(first: _Fit, other: _Fit, sigma_mm: float) -> _Fit | None:
    """``first`` marked as lit from either side (its ``mirror``, :meth:`Locator._lit_side` may
    tell) when it is within the acceptance, its best fit lit from the other side (``other``)
    is within ``MIRROR_SIGMA`` of it and their poses lie apart by more than the noise allows;
    else None."""
    if first.score <= ACCEPT_SIGMA and other.score <= MIRROR_SIGMA * ACCEPT_SIGMA:
        apart = _norm(first.centre - other.centre)
        if apart > ACCEPT_SIGMA * sigma_mm:
            return replace(first, mirror_mm=apart, mirror=other)
    return None


def _band_bounds(turn: float, limb=False, lamp=False, taper=0.0) -> tuple[float, float]:
    """A lit band's half angle's bounds (rad): the band within the shank's upper half at its
    ``turn`` (``limb``: to the limb on the side of ``turn``'s sign, :func:`_limb_body`;
    ``lamp``: about ``turn``, up to the shank's far side, :func:`~.silhouette.bolt_lamp_body`),
    at both ends when ``taper``ed."""
    lo, hi = BOLT_MIN_HALF_ANGLE, math.pi / 2 - (0.0 if limb else abs(turn))
    if lamp:
        hi = math.pi - abs(turn)
    if taper:
        lo, hi = lo + abs(taper) / 2, hi - abs(taper) / 2
    return lo, hi


def _limb_body(bolt, half_angle: float, side: float):
    """A bolt under one lamp well to the side of it (``side`` +1: toward the body's +y, -1
    toward -y): a surface is lit where its normal is within some angle of the lamp's direction,
    and with the lamp more than that angle off the vertical, the lit band of its shank runs
    from the limb on the lamp's side (the last of the shank the camera sees there) to where it
    turns from the lamp past the lit level (its half angle ``half_angle``: the band turned by
    ``pi / 2 - half_angle``); of the head's flats the top one and the slanted one on the lamp's
    side face the lamp within that angle (the far slanted flat faces away from it: dark)."""
    return bolt_lit_body(bolt, half_angle, 2, math.copysign(math.pi / 2 - half_angle, side))


def _band_offsets(band: np.ndarray, centre: np.ndarray, across: float) -> np.ndarray:
    """Offsets (mm, along ``across`` from ``centre``) of the lines a front-lit bolt's length is
    measured on: a quarter of its predicted lit band's width either side of its middle and the
    middle (the band is narrow, off the axis when turned, and seen shifted from the
    footprint's axis by its height: lines about the axis may miss it)."""
    off = (band - centre) @ np.array([math.cos(across), math.sin(across)])
    lo, hi = float(off.min()), float(off.max())
    return (lo + hi) / 2 + np.array([-0.25, 0.0, 0.25]) * (hi - lo)


def _area_of(sil) -> float:
    """The area (mm^2) of a predicted silhouette (its pieces' union, holes not taken out)."""
    return union_area(sil.pieces)


def _shoelace(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(
        float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]) + x[-1] * y[0] - x[0] * y[-1])
    )


def _counted_area(contour: np.ndarray, hole: bool) -> float:
    """The pixels a traced contour encloses (px^2), by Pick's theorem.

    A thresholded pixel is foreground when its centre lies inside the part, so the count of
    foreground pixels is an unbiased estimate of the area (the polygon through the boundary
    pixels' centres is not: it leaves out half of them). The polygon has every boundary pixel
    as a vertex (``B`` of them, its lattice points on the boundary) and ``I`` inside:
    ``area = I + B / 2 - 1``. A blob has ``I + B`` pixels; a hole (traced along the foreground
    around it) ``I``.
    """
    area = _shoelace(contour.astype(np.float64))
    n = len(contour)
    return area - n / 2 + 1 if hole else area + n / 2 + 1


#: Grey-level areas: the blurred edge is summed over this many px either side of the outline;
#: a plate found by its outline alone (Locator._plate_outline): the hull's edges within this
#: of its axis, the extents within this many edge sigmas, its sides seen for this fraction
PLATE_AXIS_DEG = 10.0
PLATE_EXTENT_SIGMA = 5.0
PLATE_SIDES_SEEN = 0.6

#: the plate's level is taken at least GREY_RING_PX[0] px from any part within
#: GREY_RING_PX[1] px of the blob's box, the part's from inside.
GREY_REACH_PX = 3
GREY_RING_PX = (4, 8)  # px: the plate's level is read this far from any part, in the box
GREY_MIN_CONTRAST = 40.0  # grey levels between plate and part, below which pixels are counted
#: A bolt's shank diameter (grey levels) from its area between these fractions of its length
#: from the shank end (clear of the tilted end face and of the head).
SHANK_STRIP = (0.15, 0.8)
STRIP_EXACT_MM = 1.0  # pixels this near a cut are mapped exactly (the affine map's error < it)


def _grey_areas(blob, gray: np.ndarray, mask: np.ndarray, plate_px: np.ndarray | None = None):
    """Back light: a blob's area (its outer outline filled, px^2) and its holes' areas from the
    grey levels, not from the thresholded pixels; None where the levels are not clear.

    Each pixel's part coverage is ``(plate - g) / (plate - part)``, the plate's level the median
    of the ``plate_px`` (the frame's pixels clear of every part, :func:`plate_pixels`; None:
    found in the blob's box alone, the same pixels) in the blob's box (its own vignetting), the
    part's the median inside it. The blur
    of the lens and the sensor spreads an edge but keeps its integral, so the sum of the
    coverages over the outline and a few px either side is the area, without the pixel grid's
    quantisation (a thresholded count scatters by about perimeter / 6 px^2: 0.7 % of a 5 mm
    hole, the whole of the 0.5 % a size must meet). The coverage is not clipped at 0 and 1:
    the noise then averages out instead of biasing the sum.
    """
    pad = GREY_RING_PX[1] + 1
    x, y, w, h = cv2.boundingRect(blob.outer.reshape(-1, 1, 2))
    x0, y0 = x - pad, y - pad
    x1, y1 = x + w + pad, y + h + pad
    height, width = gray.shape
    if x0 < 0 or y0 < 0 or x1 > width or y1 > height:
        return None
    g8 = gray[y0:y1, x0:x1]
    filled = _filled(blob.outer, g8.shape, (x0, y0))
    disc = _disc(GREY_REACH_PX)
    # the box's pixels of the plate, clear of every part; the part's, well inside it
    if plate_px is None:
        ring = _box_plate_pixels(mask, (x0, y0, x1, y1))
    else:
        ring = plate_px[y0:y1, x0:x1].view(np.uint8)
    eroded = cv2.erode(mask[y0:y1, x0:x1], disc)
    plate_hist, part_hist = kernels.grey_histograms(g8, ring, eroded, filled)
    if plate_hist.sum() < 20 or part_hist.sum() < 20:
        return None
    plate = _median_of_histogram(plate_hist)
    part = _median_of_histogram(part_hist)
    if plate - part < GREY_MIN_CONTRAST:
        return None
    coverage = _Coverage(g8, plate, part, cv2.dilate(filled, disc) > 0, (x0, y0))
    area = float(coverage.near_values.sum())
    holes = []
    for contour in blob.holes:
        # in a box of its own, its bounding box grown by the reach (inside the blob's box): the
        # same pixels, row by row, as in the blob's box, for a fraction of the box's pixels
        hx, hy, hw, hh = cv2.boundingRect(contour.reshape(-1, 1, 2))
        corner = (hx - GREY_REACH_PX, hy - GREY_REACH_PX)
        inside = _filled(contour, (hh + 2 * GREY_REACH_PX, hw + 2 * GREY_REACH_PX), corner)
        reach = cv2.dilate(inside, disc) > 0
        holes.append(float((1.0 - coverage.at(reach, (corner[0] - x0, corner[1] - y0))).sum()))
    return area + sum(holes), holes, coverage


def _filled(contour: np.ndarray, shape: tuple[int, int], corner: tuple[int, int]) -> np.ndarray:
    """A traced contour (n, 2) px filled (1, uint8) in the box of ``shape`` (h, w) whose corner
    is at ``corner`` (x, y) px: the pixels ``cv2.drawContours(..., -1)`` fills."""
    out = np.zeros(shape, np.uint8)
    cv2.fillPoly(out, [contour.reshape(-1, 1, 2)], 1, offset=(-corner[0], -corner[1]))
    return out


@functools.cache
def _disc(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


@functools.cache
def _square(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_RECT, (2 * radius + 1, 2 * radius + 1))


def _median_of_histogram(hist: np.ndarray) -> float:
    """``np.median`` of uint8 values from their histogram (256 counts, any shape; no sort):
    the middle one, or the mean of the two middle ones."""
    cum = np.cumsum(hist.ravel())
    n = int(cum[-1])
    low, high = np.searchsorted(cum, ((n - 1) // 2, n // 2), side="right").tolist()
    return (low + high) / 2


def plate_pixels(mask: np.ndarray) -> np.ndarray:
    """Back light: the pixels at least ``GREY_RING_PX[0]`` px (chessboard) from every part's
    (bool), where the plate's own level is read (one dilation per frame)."""
    return cv2.dilate(mask, _square(GREY_RING_PX[0])) == 0


def _box_plate_pixels(mask: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """:func:`plate_pixels` in the box (x0, y0, x1, y1) only (uint8 0/1): the dilation of the
    box grown by its reach (clipped to the frame) gives the same pixels as the frame's."""
    x0, y0, x1, y1 = box
    r = GREY_RING_PX[0]
    height, width = mask.shape
    gx0, gy0 = max(x0 - r, 0), max(y0 - r, 0)
    grown = mask[gy0 : min(y1 + r, height), gx0 : min(x1 + r, width)]
    near = cv2.dilate(grown, _square(r))
    return (near[y0 - gy0 : y1 - gy0, x0 - gx0 : x1 - gx0] == 0).view(np.uint8)


@dataclass(frozen=True, eq=False)
class _Coverage:
    """A blob's grey-level part coverage ``(plate - g) / (plate - part)`` in its box (0 beyond
    the reach): the box's grey levels, the two levels, the pixels within its reach (bool) and
    the box's corner in the frame (px). Computed for the pixels within reach only."""

    gray: np.ndarray
    plate: float
    part: float
    near: np.ndarray
    origin: tuple[int, int]

    def at(self, pixels: np.ndarray, corner: tuple[int, int] = (0, 0)) -> np.ndarray:
        """The coverage (float32) of the box's ``pixels`` (bool mask), row by row; ``corner``:
        the mask covers the part of the box from there (x, y px in the box)."""
        (x, y), (h, w) = corner, pixels.shape
        return kernels.coverage_values(
            self.gray[y : y + h, x : x + w], pixels, self.plate, self.part
        )

    @functools.cached_property
    def near_values(self) -> np.ndarray:
        """The coverage of the pixels within reach, row by row."""
        return self.at(self.near)


def _hole_pixels(contour: np.ndarray, mask: np.ndarray) -> int:
    """The background pixels inside a hole's traced contour (its area, px^2, unbiased).

    A hole is a 4-connected background region traced along the 8-connected foreground around
    it; where that trace steps diagonally it cuts off hole pixels, so the pixels are counted.
    """
    x, y, w, h = cv2.boundingRect(contour.reshape(-1, 1, 2))
    inside = np.zeros((h, w), np.uint8)
    cv2.drawContours(inside, [contour.reshape(-1, 1, 2) - [x, y]], -1, 1, -1)
    return int(np.count_nonzero(inside & (mask[y : y + h, x : x + w] == 0)))


class _PrismBounds(NamedTuple):
    """What bounds a vertical prism's predicted silhouette anywhere (:meth:`Locator._hopeless`)."""

    spread: float  # its footprint's widths' range: diameter less least width (mm)
    reach: float  # its body's farthest point from its footprint centre (mm)
    top: float  # its height (mm)
    hole_area: float | None  # with one hole: that hole's bottom opening's area (mm^2)
    hole_perimeter: float | None  # ... and perimeter (mm)
    cut: float  # a back-lit solid's deepest vertex rounding (blur sigmas, :func:`vertex_cut`)


def _prism_bounds(part, body) -> _PrismBounds | None:
    """:class:`_PrismBounds` of a vertical prism (nut, washer, solid but the sphere, plate);
    None for other bodies (a bolt's tilted pieces, a sphere)."""
    if part.kind not in ("nut", "washer", "solid", "plate") or body.sphere_radius is not None:
        return None
    (prism,) = body.pieces
    footprint = cv2.convexHull(prism[:, :2].astype(np.float32)).reshape(-1, 2).astype(np.float64)
    diameter = float(np.max(np.linalg.norm(footprint[:, None] - footprint[None], axis=2)))
    edges = np.roll(footprint, -1, axis=0) - footprint
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.hypot(*edges.T)[:, None]
    across = footprint @ normals.T
    least = float(np.min(across.max(axis=0) - across.min(axis=0)))  # at an edge's normal
    points, _ = body.stacked
    reach = float(np.max(np.hypot(points[:, 0], points[:, 1])))
    top = float(points[:, 2].max())
    hole_area = hole_perimeter = None
    if len(body.holes) == 1:
        opening = body.holes[0][0][:, :2]
        hole_area = _shoelace(opening)
        hole_perimeter = float(np.sum(np.hypot(*(np.roll(opening, -1, axis=0) - opening).T)))
    cut = 0.0
    if part.kind == "solid":  # its sharpest vertex (the silhouette's are no sharper), a degree less
        a, b = edges, np.roll(edges, -1, axis=0)
        turn = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))
        sharpest = 180.0 - math.degrees(float(np.max(np.abs(turn))))
        cut = vertex_cut(max(1, math.floor(sharpest) - 1))
    return _PrismBounds(diameter - least, reach, top, hole_area, hole_perimeter, cut)


def _geometry_key(part) -> tuple:
    """What decides a part's body (everything but its name and colour)."""
    d = {k: v for k, v in vars(part).items() if k not in ("name", "colour")}
    return tuple(sorted((k, repr(v)) for k, v in d.items()))


def _n_holes(part) -> int:
    if part.kind in ("nut", "washer"):
        return 1
    if part.kind == "plate":
        return len(part.holes)
    return 0


def locate_parts(
    image: np.ndarray, locator: Locator, colour_image: np.ndarray | None = None
) -> tuple[list[Located], str]:
    """Segment one frame and locate every blob; returns (parts, the lighting used).

    ``colour_image`` (h, w, 3) uint8 BGR, optional: a second exposure of the same unmoved scene
    by the same camera, front-lit, for colour; the geometry is ``image``'s (back light: the
    silhouette) and each solid's colour is read from ``colour_image`` inside its outline
    (``COLOUR_SHARE_MIN``, ``COLOUR_RING_MAX``: a blob the colour frame does not show where
    ``image`` does is ``unknown``, with the reason).
    """
    if colour_image is not None:
        expected = (*image.shape[:2], 3)
        if colour_image.shape != expected or colour_image.dtype != np.uint8:
            # another size crashed in OpenCV or read the wrong pixels; grey or float, wrong hues
            raise InputError(
                f"colour_image is {colour_image.shape} {colour_image.dtype}: expected "
                f"{expected} uint8 (BGR), the image's size"
            )
    options = locator.options.segment
    lighting = options.lighting
    gray = seg.gray_of(image, "back" if lighting == "auto" else lighting)
    if lighting == "auto":
        lighting = seg.lighting_of(gray)
        if lighting == "front":
            gray = seg.gray_of(image, "front")
    mask, more = seg.foreground_layers(gray, lighting, options, image)
    locator.lit_from_front = lighting == "front"
    locator.frame_gray = gray
    blobs = seg.find_blobs(mask)
    found = _locate_blobs(blobs, image, locator, mask, colour_image)
    if more is not None:
        found = _with_set_aside(found, mask, more, image, locator, colour_image)
    if lighting == "front" and locator.projector is not None and JOIN_BOLTS:
        found = _joined_bolts(found, image, locator, mask, colour_image)
    out = [located for _, located in found if located is not None]
    if lighting == "front" and locator.projector is not None and locator.options.edge_fit:
        out = refine_frame(out, gray, locator.view, locator.projector)
    return out, lighting


def _locate_blobs(blobs, image, locator: Locator, mask, colour_image) -> list:
    """Each blob with what :meth:`Locator.locate` makes of it (None: dropped), in order."""
    if not blobs:
        return []
    traced = [c for b in blobs for c in (b.outer, *b.holes)]
    cuts = np.cumsum([len(c) for c in traced])[:-1]
    edges = seg.edge_offsets(traced)
    contours = np.split(edges, cuts)
    h, w = image.shape[:2]
    mapped = np.split(locator.view.lookup(edges, (w, h)), cuts)
    out = []
    k = 0
    for b in blobs:
        outer_mm = mapped[k]
        holes_mm = mapped[k + 1 : k + 1 + len(b.holes)]
        k += 1 + len(b.holes)
        edges_px = contours[k - 1 - len(b.holes) : k]
        located = locator.locate(b, outer_mm, holes_mm, image, edges_px, mask, colour_image)
        out.append((b, located))
    return out


def _with_set_aside(found: list, mask, more, image, locator: Locator, colour_image) -> list:
    """Front light: the blobs of ``more`` (the foreground with the shadowed regions
    :func:`metro.robot.vision.segment.in_shadow` set aside as the lit table's edge), away from
    the recognised parts of ``mask``, where they differ from ``mask``'s blobs, located in
    their place: a part in another's shadow near its edge is found, and a part a shadow
    crosses is one blob, its lit piece and its shadowed one, not pieces each far from its
    centre. A recognised part keeps its blob, and a region set aside that touches one is its
    own unlit side (a bolt's shank below its lit band, a head's far flat), not added."""
    claimed = np.zeros(mask.shape, np.uint8)
    for b, located in found:
        if located is not None and located.cls != "unknown":
            cv2.drawContours(claimed, [b.outer.reshape(-1, 1, 2)], -1, 1, thickness=cv2.FILLED)
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * CLAIMED_REACH_PX + 1,) * 2)
    claimed = cv2.dilate(claimed, reach) > 0
    free = (more > 0) & ~claimed
    n, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)
    if n < 2:
        return found
    pixels_free = np.bincount(labels.ravel(), minlength=n)
    pixels_mask = np.bincount(labels[mask > 0], minlength=n)
    beside = np.zeros(n, bool)
    beside[
        np.unique(labels[cv2.dilate(claimed.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0])
    ] = True
    have = np.zeros(n, bool)
    for b, located in found:
        if located is None or located.cls == "unknown":
            have[labels[b.outer[0, 1], b.outer[0, 0]]] = True
    changed = (pixels_free > pixels_mask) & (have | ~beside)
    changed[0] = False
    if not changed.any():
        return found
    kept = [
        (b, located)
        for b, located in found
        if (located is not None and located.cls != "unknown")
        or not changed[labels[b.outer[0, 1], b.outer[0, 0]]]
    ]
    wider_mask = np.where(changed[labels], np.uint8(255), np.uint8(0))
    wider = seg.find_blobs(wider_mask)
    located = _locate_blobs(wider, image, locator, np.maximum(mask, wider_mask), colour_image)
    # a region with no part of mask's in it is a whole part or nothing: the unlit side of a
    # part set aside beyond the reach (a head's far flat) is smaller than the least part
    least = SET_ASIDE_LEAST * min(locator.nominal_area.values())
    return kept + [
        (b, p)
        for b, p in located
        if p is not None
        and (have[labels[b.outer[0, 1], b.outer[0, 0]]] or p.region_mm.area >= least)
    ]


def _joined_bolts(found: list, image, locator: Locator, mask, colour_image) -> list:
    """Front light: pairs of ``found``'s unknown blobs within ``JOIN_GAP_MM`` of each other on
    the plane, nearest first, each located as one blob (:func:`_bridged`: the two outlines as
    one polygon, so its area, moments and support function are the union's). A point lamp
    beyond a bolt's head puts the head's shadow across the shank: the lit band and the head's
    flats apart. A pair whose union is recognised as a bolt, with every test a single blob's
    fit passes, replaces its two blobs; else a pair that is a bolt cut so by its outline
    (:meth:`Locator.shadow_cut_bolt`) is one ``unknown`` part at that bolt's centre. Each blob
    is joined once at most; the others stay."""
    open_ = [
        k
        for k, (b, p) in enumerate(found)
        if p is not None and p.cls == "unknown" and not b.touches_border
    ]
    if len(open_) < 2:
        return found
    h, w = image.shape[:2]
    traced = {}  # each open blob's contours moved onto the edge (px) and mapped (mm)
    for k in open_:
        b = found[k][0]
        contours = (b.outer, *b.holes)
        edges = seg.edge_offsets(contours)
        cuts = np.cumsum([len(c) for c in contours])[:-1]
        traced[k] = (np.split(edges, cuts), np.split(locator.view.lookup(edges, (w, h)), cuts))
    pairs = []
    for n, i in enumerate(open_):
        for j in open_[n + 1 :]:
            a, b = traced[i][1][0], traced[j][1][0]
            lo = np.maximum(a.min(axis=0), b.min(axis=0))
            hi = np.minimum(a.max(axis=0), b.max(axis=0))
            if np.any(lo - hi > JOIN_GAP_MM):  # the boxes alone are further apart
                continue
            d = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
            ia, jb = np.unravel_index(int(np.argmin(d)), d.shape)
            if d[ia, jb] <= JOIN_GAP_MM:
                pairs.append((float(d[ia, jb]), i, j, int(ia), int(jb)))
    used, joined = set(), []
    for _, i, j, ia, jb in sorted(pairs):
        if i in used or j in used:
            continue
        blob, outer_mm, holes_mm, edges_px = _bridged(
            found[i][0], found[j][0], traced[i], traced[j], ia, jb
        )
        located = locator.locate(blob, outer_mm, holes_mm, image, edges_px, mask, colour_image)
        if located is None or located.cls == "unknown" or located.kind != "bolt":
            located = locator.shadow_cut_bolt(
                blob, outer_mm, edges_px, (traced[i][1][0], traced[j][1][0])
            )
        if located is not None:
            used.update((i, j))
            joined.append((blob, located))
    if not joined:
        return found
    return [f for k, f in enumerate(found) if k not in used] + joined


def _bridged(a: seg.Blob, b: seg.Blob, traced_a, traced_b, ia: int, jb: int):
    """Two blobs as one: ``a``'s outer contour to its point ``ia``, across to ``b``'s point
    ``jb``, around ``b`` and back (the bridge traversed both ways: its area and moments cancel,
    the pixels counted by Pick's theorem are the two blobs', :func:`_counted_area`), the holes
    of both; for the traced contours (px), their edges (px) and their map onto the plane (mm)
    alike. Returns the blob, its outer outline (mm), its holes (mm) and its edges (px)."""

    def bridge(pa, pb):
        return np.concatenate((pa[: ia + 1], pb[jb:], pb[: jb + 1], pa[ia:]))

    (edges_a, mm_a), (edges_b, mm_b) = traced_a, traced_b
    blob = seg.Blob(bridge(a.outer, b.outer), (*a.holes, *b.holes), False)
    edges_px = [bridge(edges_a[0], edges_b[0]), *edges_a[1:], *edges_b[1:]]
    return blob, bridge(mm_a[0], mm_b[0]), [*mm_a[1:], *mm_b[1:]], edges_px
