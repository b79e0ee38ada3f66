"""The pick core's fast paths give what the plain computation they stand for gives.

Each shortcut taken for speed (``bench/bench_pick.py``) is checked against the straightforward
code it replaces, and each check has a twin showing that it can fail: the straightforward code
done wrongly (a box dilated without its reach, an overlap counted twice) differs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import cv2
import numpy as np

from metro.robot.parts import Catalogue, default_parts
from metro.robot.vision import kernels
from metro.robot.vision import locate as locate_module
from metro.robot.vision.locate import (
    ACCEPT_SIGMA,
    GREY_REACH_PX,
    GREY_RING_PX,
    MIN_HOLE_AREA_MM2,
    STRIP_EXACT_MM,
    Locator,
    PickOptions,
    _band_bounds,
    _box_plate_pixels,
    _Coverage,
    _disc,
    _filled,
    _grey_areas,
    _union_chords,
    locate_parts,
    plate_pixels,
)
from metro.robot.vision.segment import SegmentOptions, find_blobs
from metro.robot.vision.shape import (
    DIRECTIONS,
    convex_union_terms,
    region_of,
    union_area,
    union_of_convex,
)
from metro.robot.vision.silhouette import (
    Projector,
    _linspace,
    _pose,
    body_of,
    bolt_lamp_body,
    bolt_lit_body,
    regular_polygon,
    silhouette,
    silhouette_area,
    silhouette_holes,
)
from metro.robot.vision.view import PlaneView


def _mask_of_discs(rng: np.random.Generator, shape=(120, 160), n=9) -> np.ndarray:
    mask = np.zeros(shape, np.uint8)
    for _ in range(n):
        centre = (int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0])))
        cv2.circle(mask, centre, int(rng.integers(3, 14)), 255, -1)
    return mask


def test_the_plate_pixels_of_a_box_are_the_frames():
    rng = np.random.default_rng(3)
    for _ in range(20):
        mask = _mask_of_discs(rng)
        frame = plate_pixels(mask)
        h, w = mask.shape
        for _ in range(10):  # boxes anywhere, touching the frame's edges too
            x0, y0 = int(rng.integers(0, w - 10)), int(rng.integers(0, h - 10))
            x1, y1 = int(rng.integers(x0 + 1, w + 1)), int(rng.integers(y0 + 1, h + 1))
            box = _box_plate_pixels(mask, (x0, y0, x1, y1))
            assert box.dtype == np.uint8
            assert np.array_equal(box.astype(bool), frame[y0:y1, x0:x1])


def test_twin_a_box_dilated_without_its_reach_sees_parts_outside_it_as_plate():
    mask = np.zeros((60, 60), np.uint8)
    mask[20:40, 10:20] = 255  # a part just left of the box
    x0, y0, x1, y1 = 22, 10, 50, 50
    r = GREY_RING_PX[0]
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1,) * 2)
    naive = cv2.dilate(mask[y0:y1, x0:x1], kernel) == 0
    assert not np.array_equal(naive, plate_pixels(mask)[y0:y1, x0:x1])
    assert np.array_equal(_box_plate_pixels(mask, (x0, y0, x1, y1)).astype(bool),
                          plate_pixels(mask)[y0:y1, x0:x1])  # fmt: skip


def test_grey_areas_read_the_plate_in_the_box_as_in_the_frame():
    rng = np.random.default_rng(4)
    gray = np.full((120, 160), 220, np.uint8)
    mask = _mask_of_discs(rng, n=6)
    gray[mask > 0] = 30
    gray = cv2.GaussianBlur(gray, (5, 5), 1.0)
    frame = plate_pixels(mask)
    compared = 0
    for blob in find_blobs(mask):
        a, b = _grey_areas(blob, gray, mask, frame), _grey_areas(blob, gray, mask)
        assert (a is None) == (b is None)
        if a is not None:
            assert a[:2] == b[:2] and np.array_equal(a[2].near_values, b[2].near_values)
            compared += 1
    assert compared >= 2


def _mask_of_rings(rng: np.random.Generator, shape=(160, 220), n=7) -> np.ndarray:
    """Discs, squares and turned polygons, some with holes (round, square, off-centre)."""
    mask = np.zeros(shape, np.uint8)
    for k in range(n):
        c = (int(rng.integers(15, shape[1] - 15)), int(rng.integers(15, shape[0] - 15)))
        r = int(rng.integers(6, 15))
        if k % 3 == 2:
            a = rng.uniform(0, np.pi) + np.arange(5) * 2 * np.pi / 5
            pts = np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)])
            cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], 255)
        else:
            cv2.circle(mask, c, r, 255, -1)
        if k % 2 == 0:
            off = (c[0] + int(rng.integers(-2, 3)), c[1] + int(rng.integers(-2, 3)))
            if k % 4 == 0:
                cv2.circle(mask, off, r // 2, 0, -1)
            else:
                h = r // 2
                mask[off[1] - h : off[1] + h, off[0] - h : off[0] + h] = 0
    return mask


def test_a_contour_filled_in_its_own_box_is_drawcontours_fill():
    rng = np.random.default_rng(8)
    compared = 0
    for _ in range(10):
        mask = _mask_of_rings(rng)
        for blob in find_blobs(mask):
            for contour in (blob.outer, *blob.holes):
                x, y, w, h = cv2.boundingRect(contour.reshape(-1, 1, 2))
                corner, shape = (x - 3, y - 5), (h + 9, w + 7)
                plain = np.zeros(shape, np.uint8)
                cv2.drawContours(plain, [contour.reshape(-1, 1, 2) - corner], -1, 1, -1)
                assert np.array_equal(_filled(contour, shape, corner), plain)
                # twin: the outline alone (no fill) is not it
                outline = np.zeros(shape, np.uint8)
                cv2.drawContours(outline, [contour.reshape(-1, 1, 2) - corner], -1, 1, 1)
                assert not np.array_equal(outline, plain) or w < 3 or h < 3
                compared += 1
    assert compared > 80


def _plain_hole_areas(blob, gray, coverage, origin) -> list[float]:
    """The holes' grey-level areas as first written: each hole filled and dilated in the whole
    of the blob's box."""
    x0, y0 = origin
    out = []
    for contour in blob.holes:
        inside = np.zeros(coverage.gray.shape, np.uint8)
        cv2.drawContours(inside, [contour.reshape(-1, 1, 2) - [x0, y0]], -1, 1, -1)
        reach = cv2.dilate(inside, _disc(GREY_REACH_PX)) > 0
        out.append(float((1.0 - coverage.at(reach)).sum()))
    return out


def test_a_holes_grey_area_in_its_own_box_is_the_blob_boxs_to_the_bit():
    rng = np.random.default_rng(9)
    compared = 0
    for _ in range(6):
        mask = _mask_of_rings(rng)
        gray = np.where(mask > 0, 30, 220).astype(np.uint8)
        gray = cv2.GaussianBlur(gray, (5, 5), 1.0)
        gray = cv2.add(gray, rng.integers(0, 6, gray.shape, dtype=np.uint8))  # noise
        for blob in find_blobs(mask):
            got = _grey_areas(blob, gray, mask)
            if got is None or not blob.holes:
                continue
            _, holes, coverage = got
            assert holes == _plain_hole_areas(blob, gray, coverage, coverage.origin)
            # twin: a box of the hole's bounding box alone (not grown by the reach) cuts its
            # reach off: another area
            for contour, area in zip(blob.holes, holes, strict=True):
                x, y, w, h = cv2.boundingRect(contour.reshape(-1, 1, 2))
                reach = cv2.dilate(_filled(contour, (h, w), (x, y)), _disc(GREY_REACH_PX)) > 0
                at = (x - coverage.origin[0], y - coverage.origin[1])
                assert float((1.0 - coverage.at(reach, at)).sum()) != area
            compared += len(holes)
    assert compared >= 6


def test_coverage_of_the_pixels_within_reach():
    rng = np.random.default_rng(5)
    gray = rng.integers(0, 256, (7, 9)).astype(np.uint8)
    near = rng.random(gray.shape) < 0.6
    coverage = _Coverage(gray, 200.0, 40.5, near, (100, 200))
    plain = (200.0 - gray.astype(np.float32)) / np.float32(200.0 - 40.5)
    assert coverage.near_values.dtype == np.float32
    assert np.array_equal(coverage.near_values, plain[near])
    assert not np.array_equal(coverage.at(~near), plain[near])  # twin: other pixels


def _plain_strip_area(locator, coverage, fit, a0: float, a1: float, exact_mm: float) -> float:
    """The grey-level area (px) of a bolt's shank strip as ``Locator._strip_width`` read it in
    numpy (before the kernel): every covered pixel's along-axis offset by the box's affine map,
    those within ``exact_mm`` of a cut mapped exactly by the view's lookup."""
    h, w = locator.frame_gray.shape
    ch, cw = coverage.gray.shape
    x0, y0 = coverage.origin
    p0 = np.array([x0 + cw / 2, y0 + ch / 2])
    mm = locator.view.lookup(np.array([p0, p0 + [8.0, 0.0], p0 + [0.0, 8.0]]), (w, h))
    axis = np.array([math.cos(fit.theta), math.sin(fit.theta)])
    gu, gv = (mm[1] - mm[0]) @ axis / 8.0, (mm[2] - mm[0]) @ axis / 8.0
    o = (mm[0] - fit.centre) @ axis - gu * p0[0] - gv * p0[1]
    values = coverage.near_values
    covered = values != 0
    row, col = np.divmod(np.flatnonzero(coverage.near)[covered], cw)
    u, v, cover = (col + x0).astype(np.float64), (row + y0).astype(np.float64), values[covered]
    along = o + gu * u + gv * v
    (near,) = np.nonzero((np.abs(along - a0) < exact_mm) | (np.abs(along - a1) < exact_mm))
    exact = locator.view.lookup(np.column_stack([u[near], v[near]]), (w, h))
    along[near] = (exact - fit.centre) @ axis
    return float(cover[(along >= a0) & (along < a1)].sum())


def test_the_strip_kernel_reads_the_plain_strips_pixels_to_the_bit():
    # a map onto the plane that is not affine over a box (the lens' distortion, exaggerated)
    view = PlaneView(
        lambda px: px * 0.2 + 2e-5 * (px - 900.0) ** 2, np.array([175.0, 112.6, 620.0]), "camera"
    )
    locator = Locator(view, default_parts(), PickOptions())
    locator.frame_gray = np.zeros((1080, 1920), np.uint8)
    bolt = locator.catalogue.by_name["M8x40 bolt"]
    rng = np.random.default_rng(23)
    affine_differs = 0
    for _ in range(8):
        box = (int(rng.integers(0, 1700)), int(rng.integers(0, 900)))
        gray = rng.integers(0, 256, (120, 160)).astype(np.uint8)
        near = rng.random(gray.shape) < 0.7
        coverage = _Coverage(gray, 230.0, 20.0, near, box)
        centre = view.lookup(np.array([[box[0] + 80.0, box[1] + 60.0]]), (1920, 1080))[0]
        fit = replace(
            locator._fit(bolt, *_observed(locator, bolt, centre, 0.3), 0.07), centre=centre
        )
        a0, a1 = sorted(rng.uniform(-8.0, 8.0, 2))
        piece = fit.pred.polygons[0]
        expected = _plain_strip_area(locator, coverage, fit, a0, a1, STRIP_EXACT_MM)
        width = locator._strip_width(coverage, 1.0, piece, fit, a0, a1)
        area, _ = cv2.intersectConvexConvex(*(_strip_polygons(piece, fit, a0, a1)))
        assert width == (expected - float(area)) / (a1 - a0)
        # twin: the affine map alone puts some pixels on the other side of a cut
        affine_differs += _plain_strip_area(locator, coverage, fit, a0, a1, 0.0) != expected
    assert affine_differs >= 2


def _strip_polygons(piece, fit, a0: float, a1: float):
    c, s = math.cos(fit.theta), math.sin(fit.theta)
    strip = np.array([[a0, -1e3], [a1, -1e3], [a1, 1e3], [a0, 1e3]])
    strip = fit.centre + strip @ np.array([[c, s], [-s, c]])
    return piece.astype(np.float32), strip.astype(np.float32)


def test_projected_pose_is_the_pose_projected_to_the_bit():
    rng = np.random.default_rng(6)
    project = Projector(np.array([175.0, 112.6, 620.0]))
    points = np.column_stack([rng.normal(size=(50, 2)) * 20, rng.uniform(0, 15, 50)])
    for _ in range(10):
        centre, theta = rng.uniform(-200, 400, 2), float(rng.uniform(-4, 4))
        expected = project(_pose(points, centre, theta))
        assert np.array_equal(project.posed(points, centre, theta), expected)
        # twin: the rotation's sense matters
        assert not np.allclose(project.posed(points, centre, -theta), expected)


def test_the_pose_kernel_is_the_pose_projected_to_the_bit():
    rng = np.random.default_rng(7)
    project = Projector(np.array([175.0, 112.6, 620.0]))
    points = np.column_stack([rng.normal(size=(50, 2)) * 20, rng.uniform(0, 15, 50)])
    x, y, z = (np.ascontiguousarray(points[:, k]) for k in range(3))
    for _ in range(10):
        centre, theta = rng.uniform(-200, 400, 2), float(rng.uniform(-4, 4))
        expected = project.posed(points, centre, theta).astype(np.float32)
        c, s = math.cos(theta), math.sin(theta)
        got = kernels.pose_project(x, y, z, *centre, c, s, project.centre_mm)
        assert got.dtype == np.float32 and np.array_equal(got, expected)
        # twin: the rotation's sense matters
        wrong = kernels.pose_project(x, y, z, *centre, c, -s, project.centre_mm)
        assert np.abs(wrong - expected).max() > 1e-3


def _plain_region(polygons, signs, powers=(2, 3, 4, 6), recentred=True):
    """:func:`region_of` as numpy computed it (before the kernel): area, centroid, moments,
    and the edges about the centroid (``recentred`` False: the moments' fan triangles taken
    about the vertices' mean point, not the centroid: wrong)."""
    starts, ends, weights = [], [], []
    for p, sign in zip(polygons, signs, strict=True):
        z = np.ascontiguousarray(p, dtype=np.float64).view(np.complex128)[:, 0]
        z = z[z != np.roll(z, -1)]
        b = np.roll(z, -1)
        twice = float(np.dot(z.real, b.imag) - np.dot(z.imag, b.real))
        starts.append(z)
        ends.append(b)
        weights.append(np.full(len(z), sign if twice >= 0 else -sign))
    z, b, weight = np.concatenate(starts), np.concatenate(ends), np.concatenate(weights)
    origin = z.mean()
    z, b = z - origin, b - origin
    s2 = (z.real * b.imag - z.imag * b.real) * weight
    area = float(s2.sum() / 2)
    shift = complex(np.dot(s2, z + b)) / 6 / area
    z, b = z - shift, b - shift
    if recentred:
        s2 = (z.real * b.imag - z.imag * b.real) * weight
    w = s2 / (z - b)
    moments, zk, bk = {}, z, b
    for n in range(1, max(powers) + 1):
        zk, bk = zk * z, bk * b
        if n in powers:
            moments[n] = complex(np.dot(w, zk - bk)) / ((n + 1) * (n + 2))
    return area, origin + shift, moments, (z, b, weight)


def _plain_angle(region_edges, moments, symmetry: int) -> float:
    """:meth:`Region.angle` as numpy computed it."""
    if symmetry in (1, 2):
        axis = 0.5 * math.atan2(moments[2].imag, moments[2].real)
        if symmetry == 2:
            return axis
        z, b, weight = region_edges
        rot = complex(math.cos(axis), -math.sin(axis))
        zr, br = z * rot, b * rot
        s2 = (zr.conj() * br).imag * weight
        xa, xb = zr.real, br.real
        skew = float((s2 * ((xa * xa + xb * xb) * (xa + xb))).sum())
        return axis if skew < 0 else axis + math.pi
    return math.atan2(moments[symmetry].imag, moments[symmetry].real) / symmetry


def _regions_to_compare(rng: np.random.Generator):
    """Signed polygons as the pick core asks about them: every catalogue part's silhouette
    pieces with their overlaps at random poses, a traced pixel outline (repeated points, any
    sense), a region less a hole."""
    project = Projector(np.array([175.0, 112.6, 620.0]))
    for part in default_parts().parts:
        for _ in range(3):
            pose = rng.uniform((0.0, -50.0), (350.0, 275.0)), float(rng.uniform(-3, 3))
            yield convex_union_terms(silhouette(body_of(part), *pose, project).pieces)
    for _ in range(10):
        outline = rng.normal(size=(60, 2)) * [20.0, 6.0] + [300.0, -40.0]
        polygon = outline[np.argsort(np.arctan2(*(outline - outline.mean(axis=0)).T[::-1]))]
        traced = np.repeat(np.round(polygon * 4) / 4, rng.integers(1, 3, len(polygon)), axis=0)
        yield [traced[::-1] if rng.random() < 0.5 else traced], [1.0]
        yield [traced, 0.3 * (traced - traced.mean(axis=0)) + traced.mean(axis=0)], [1.0, -1.0]


def test_the_region_kernel_is_the_plain_region_to_rounding():
    rng = np.random.default_rng(21)
    worst = 0.0
    compared = 0
    for polys, signs in _regions_to_compare(rng):
        area, centre, moments, edges = _plain_region(polys, signs)
        got = region_of(polys, signs)
        assert math.isclose(got.area, area, rel_tol=1e-13)
        assert abs(complex(*got.centroid) - centre) < 1e-12
        for n in (2, 3, 4, 6):  # to rounding of the region's own scale (near 0 for symmetries)
            scale = area ** (1 + n / 2)
            assert abs(got.moments[n] - moments[n]) <= 1e-13 * scale
            assert region_of(polys, signs, ()).moment(n) == got.moments[n]  # lazily: the same
            worst = max(worst, abs(got.moments[n] - moments[n]) / scale)
        for symmetry in (1, 2, 3, 4, 6):
            plain = _plain_angle(edges, moments, symmetry)
            assert abs(_wrapped(got.angle(symmetry) - plain)) < 1e-9
        pts = np.vstack([p for p, s in zip(polys, signs, strict=True) if s > 0])
        plain_support = ((pts - [centre.real, centre.imag]) @ DIRECTIONS).max(axis=0)
        assert np.abs(got.support() - plain_support).max() < 1e-12
        # twin: the moments' fan about the vertices' mean, not the centroid, are not these
        wrong = _plain_region(polys, signs, recentred=False)[2]
        assert max(abs(wrong[n] - moments[n]) / area ** (1 + n / 2) for n in (2, 3, 4, 6)) > 1e-10
        compared += 1
    assert compared >= 40 and worst > 0  # the sums' order is not numpy's: not always its bits


def test_the_area_kernel_is_the_region_kernels_area_to_the_bit():
    from metro.robot.vision.shape import _stacked

    rng = np.random.default_rng(22)
    overlaps = 0
    for polys, signs in _regions_to_compare(rng):
        polys = tuple(np.asarray(p, dtype=np.float64) for p in polys)
        points, ends, sign_array = _stacked(polys, tuple(signs))
        area = kernels.region_moments(points, ends, sign_array, 0)[3]
        assert kernels.region_area(points, ends, sign_array) == area
        # twin: a kernel adding every polygon (an overlap or a hole counted in) is not it
        if (sign_array < 0).any():
            assert kernels.region_area(points, ends, np.abs(sign_array)) > area + 1e-9
            overlaps += 1
    assert overlaps >= 10


def _wrapped(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _shoelace_area(polygons, signs) -> float:
    total = 0.0
    for p, sign in zip(polygons, signs, strict=True):
        x, y = p[:, 0], p[:, 1]
        total += sign * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))) / 2
    return total


def test_a_unions_area_alone_is_its_regions_to_the_bit():
    project = Projector(np.array([175.0, 112.6, 620.0]))
    rng = np.random.default_rng(12)
    bolts = [p for p in default_parts().parts if p.kind == "bolt"]
    shoelace_differs = 0
    for k in range(300):
        bolt = bolts[k % len(bolts)]
        body = bolt_lit_body(bolt, rng.uniform(0.15, 1.5), 1 + k % 3, rng.uniform(-0.7, 0.7))
        sil = silhouette(body, rng.uniform(-200, 400, 2), rng.uniform(-3, 3), project)
        area = union_of_convex(list(sil.pieces), ()).area
        assert union_area(sil.pieces) == area
        # twin: the same area by the shoelace (other roundings) is not always these bits
        shoelace_differs += _shoelace_area(*convex_union_terms(sil.pieces)) != area
    assert shoelace_differs > 0


def test_a_silhouettes_area_is_its_pieces_unions_to_the_bit():
    project = Projector(np.array([175.0, 112.6, 620.0]))
    rng = np.random.default_rng(13)
    catalogue = default_parts()
    bolts = [p for p in catalogue.parts if p.kind == "bolt"]
    bodies = [body_of(p) for p in catalogue.parts]  # spheres, holes, plates' pieces
    for k in range(60):
        bolt, half, turn = bolts[k % len(bolts)], rng.uniform(0.15, 1.5), rng.uniform(-1.2, 1.2)
        bodies.append(bolt_lit_body(bolt, half, 1 + k % 3, turn, rng.uniform(-0.1, 0.1)))
        bodies.append(bolt_lamp_body(bolt, half, turn))  # one piece when it lights no flat
    overlapped = 0
    for body in bodies:
        for where in (project, None):
            pose = rng.uniform(-200, 400, 2), float(rng.uniform(-3, 3))
            pieces = silhouette(body, *pose, where).pieces
            area = union_area(pieces)
            assert silhouette_area(body, *pose, where) == area
            # twin: the pieces' areas added (their overlap counted twice) are not the area
            overlapped += sum(union_area([p]) for p in pieces) > area + 1e-6
    assert overlapped >= 60


def test_a_silhouettes_holes_apart_are_its_holes_to_the_bit():
    catalogue = default_parts()
    for project in (Projector(np.array([175.0, 112.6, 620.0])), None):
        for part in catalogue.parts:
            body = body_of(part)
            pose = (310.0, -35.0), 0.4
            whole = silhouette(body, *pose, project)
            outer = silhouette(body, *pose, project, holes=False)
            holes = silhouette_holes(body, *pose, project)
            assert outer.holes == () and len(holes) == len(whole.holes)
            for a, b in zip(outer.pieces, whole.pieces, strict=True):
                assert np.array_equal(a, b)
            for a, b in zip(holes, whole.holes, strict=True):
                assert np.array_equal(a, b)
            if body.holes:  # twin: the holes of another pose are not these
                moved = silhouette_holes(body, (310.0, -35.0), 0.41, project)
                assert not np.array_equal(moved[0], whole.holes[0])


def _camera_view(mm_per_px: float = 0.2) -> PlaneView:
    """A view with the demo camera's centre, the image mapped onto the plane by a scale."""
    return PlaneView(lambda px: px * mm_per_px, np.array([175.0, 112.6, 620.0]), "camera")


def _observed(locator: Locator, part, centre, theta):
    """A part's predicted silhouette as an observation: its region and its holes' regions."""
    sil = silhouette(locator.bodies[part.name], centre, theta, locator.projector)
    holes = [region_of([h]) for h in sil.holes if len(h) >= 3]
    return union_of_convex(list(sil.pieces)), [h for h in holes if h.area >= MIN_HOLE_AREA_MM2]


def test_a_prism_set_aside_would_not_be_accepted_by_its_fit():
    catalogue = default_parts()
    locator = Locator(_camera_view(), catalogue, PickOptions())
    shapes = list(locator.shapes.values())
    rng = np.random.default_rng(8)
    sigma, aside = 0.072, 0
    for parts in shapes:  # each body seen somewhere on the plate, each other one tried on it
        seen = parts[0]
        obs, obs_holes = _observed(
            locator, seen, rng.uniform((0.0, -50.0), (350.0, 275.0)), float(rng.uniform(-3, 3))
        )
        keep = locator._worth_fitting(shapes, obs, obs_holes, sigma)
        assert parts in keep  # never the part itself
        for other in shapes:
            if other not in keep:
                aside += 1
                assert locator._fit(other[0], obs, obs_holes, sigma).score > ACCEPT_SIGMA
    assert aside >= 20


def test_twin_a_prism_bound_without_the_parallax_sets_aside_the_part_itself():
    catalogue = default_parts()
    locator = Locator(_camera_view(), catalogue, PickOptions())
    cube = catalogue.by_name["red cube"]
    key = locator._keys[cube.name]
    obs, holes = _observed(locator, cube, (340.0, 265.0), 0.3)  # far from the nadir: tall
    sigma = 0.072
    assert not locator._hopeless(locator._prism_bounds[key], obs, holes, sigma)
    flat = locator._prism_bounds[key]._replace(top=0.0)  # on the plane: no parallax allowed for
    assert locator._hopeless(flat, obs, holes, sigma)
    assert locator._fit(cube, obs, holes, sigma).score <= ACCEPT_SIGMA


def test_twin_a_hole_bound_without_the_edge_noise_sets_aside_the_part_itself():
    catalogue = default_parts()
    locator = Locator(_camera_view(), catalogue, PickOptions())
    washer = catalogue.by_name["M8 washer"]
    bounds = locator._prism_bounds[locator._keys[washer.name]]
    obs, (hole,) = _observed(locator, washer, (200.0, 100.0), 0.0)
    sigma = 0.072
    # the hole seen larger than its opening by half the acceptance's noise
    hole = replace(hole, area=bounds.hole_area + 0.5 * ACCEPT_SIGMA * sigma * bounds.hole_perimeter)
    assert not locator._hopeless(bounds, obs, [hole], sigma)
    assert hole.area > bounds.hole_area  # the opening's area alone would set it aside
    assert locator._fit(washer, obs, [hole], sigma).score <= ACCEPT_SIGMA


def test_a_blob_no_part_matches_names_the_nearest_of_those_set_aside_too(monkeypatch):
    catalogue = default_parts()
    no_bolts = Catalogue(tuple(p for p in catalogue.parts if p.kind != "bolt"), catalogue.colours)
    image = np.full((1080, 1920), 220, np.uint8)
    cv2.rectangle(image, (860, 520), (1060, 560), 30, -1)  # a 40 x 8 mm bar: no such part
    image = cv2.GaussianBlur(image, (0, 0), 0.8)
    options = PickOptions(segment=SegmentOptions(lighting="back"))
    locator = Locator(_camera_view(), no_bolts, options)
    aside = []
    worth = locator._worth_fitting

    def counted(shapes, *args):
        keep = worth(shapes, *args)
        aside.append(len(shapes) - len(keep))
        return keep

    monkeypatch.setattr(locator, "_worth_fitting", counted)
    (found,), _ = locate_parts(image, locator)
    plain = Locator(_camera_view(), no_bolts, options)
    monkeypatch.setattr(plain, "_worth_fitting", lambda shapes, *args: shapes)
    (expected,), _ = locate_parts(image, plain)
    assert sum(aside) >= 1 and found.cls == expected.cls == "unknown"
    assert "nearest" in expected.reason and found.reason == expected.reason


def test_a_moment_asked_for_later_is_the_eager_one_to_the_bit():
    rng = np.random.default_rng(9)
    for _ in range(5):
        outline = rng.normal(size=(40, 2)) * [20.0, 6.0] + [300.0, -40.0]
        polygon = outline[np.argsort(np.arctan2(*(outline - outline.mean(axis=0)).T[::-1]))]
        eager = region_of([polygon])
        lazy = region_of([polygon], powers=())
        assert lazy.moments == {}
        for n in (6, 2, 4, 3):
            assert lazy.moment(n) == eager.moments[n]
        for symmetry in (1, 2, 3, 4, 6):
            assert region_of([polygon], powers=()).angle(symmetry) == eager.angle(symmetry)
        assert lazy.moment(3) != lazy.moment(4)  # twin: each power its own


def _plain_lit_body(bolt, half_angle: float, head_flats: int, turn: float):
    """:func:`bolt_lit_body` as first written: every point placed by the frame's formulas."""
    t, r = bolt.axis_tilt_rad, bolt.shank_diameter / 2
    mid = (bolt.length + bolt.head_height) / 2

    def place(a, n, w):
        return np.column_stack(
            [(a - mid) * math.cos(t) - n * math.sin(t), w,
             r * math.cos(t) + a * math.sin(t) + n * math.cos(t)]
        )  # fmt: skip

    phi = turn + np.linspace(-half_angle, half_angle, max(3, math.ceil(half_angle / 0.1) + 1))
    w, n = r * np.sin(phi), r * np.cos(phi)
    band = np.vstack([place(np.full(len(phi), a), n, w) for a in (0.0, bolt.length)])
    hexagon = regular_polygon(6, bolt.head_across_flats / math.sqrt(3))
    toward = [0, 1, 2] if math.copysign(1.0, turn) > 0 else [1, 2, 3]
    top = hexagon[{1: [1, 2], 2: toward, 3: [0, 1, 2, 3]}[head_flats]]
    ends = (bolt.length, bolt.length + bolt.head_height)
    head = np.vstack([place(np.full(len(top), a), top[:, 1], top[:, 0]) for a in ends])
    return band, head


def test_a_bolts_lit_body_with_its_head_kept_is_the_plain_one_to_the_bit():
    bolts = [p for p in default_parts().parts if p.kind == "bolt"]
    for bolt in bolts:
        for half_angle in (0.15, 0.4, 0.95, 1.5):
            for flats in (1, 2, 3):
                for turn in (0.0, -0.35, 0.7):
                    band, head = bolt_lit_body(bolt, half_angle, flats, turn).pieces
                    plain = _plain_lit_body(bolt, half_angle, flats, turn)
                    assert np.array_equal(band, plain[0]) and np.array_equal(head, plain[1])
    # twin: the head lit from the other side is not this one
    (_, head), (_, other) = (bolt_lit_body(bolts[0], 0.4, 2, s).pieces for s in (0.35, -0.35))
    assert not np.array_equal(head, other)


def _plain_tapered_band(bolt, half_angle: float, turn: float, taper: float) -> np.ndarray:
    """A tapered band (:func:`bolt_lit_body`'s ``taper``) as first written: each end's
    cross-section apart, placed by the frame's formulas."""
    t, r = bolt.axis_tilt_rad, bolt.shank_diameter / 2
    mid = (bolt.length + bolt.head_height) / 2
    m = max(3, math.ceil((half_angle + abs(taper) / 2) / 0.1) + 1)
    ends = []
    for a, half in ((0.0, half_angle - taper / 2), (bolt.length, half_angle + taper / 2)):
        phi = turn + np.linspace(-half, half, m)
        n, w = r * np.cos(phi), r * np.sin(phi)
        ends.append(
            np.column_stack(
                [
                    (a - mid) * math.cos(t) - n * math.sin(t),
                    w,
                    r * math.cos(t) + a * math.sin(t) + n * math.cos(t),
                ]
            )  # fmt: skip
        )
    return np.vstack(ends)


def test_a_tapered_band_is_the_plain_one_to_the_bit():
    bolts = [p for p in default_parts().parts if p.kind == "bolt"]
    for bolt in bolts:
        for half_angle in (0.15, 0.62, 1.5):
            for turn in (0.0, -0.35, 0.7):
                for taper in (0.05, -0.1, 0.1):
                    band = bolt_lit_body(bolt, half_angle, 1, turn, taper).pieces[0]
                    assert np.array_equal(band, _plain_tapered_band(bolt, half_angle, turn, taper))
    # twin: tapered the other way (the ends' cross-sections swapped) is not this band
    band = bolt_lit_body(bolts[0], 0.62, 1, 0.35, 0.1).pieces[0]
    assert not np.array_equal(band, _plain_tapered_band(bolts[0], 0.62, 0.35, -0.1))


def test_a_bands_angles_are_linspaces_to_the_bit():
    rng = np.random.default_rng(23)
    other_rounding = 0
    for _ in range(500):
        half, m = float(rng.uniform(0.0, 1.7)), int(rng.integers(2, 20))
        expected = np.linspace(-half, half, m)
        assert np.array_equal(_linspace(-half, half, m), expected)
        # twin: the fractions of the span (another rounding) are not always these bits
        fractions = -half + (2 * half) * (np.arange(m) / (m - 1))
        other_rounding += not np.array_equal(fractions, expected)
    assert np.array_equal(_linspace(-0.0, 0.0, 4), np.linspace(-0.0, 0.0, 4))
    assert other_rounding > 0


def test_a_kept_lit_body_is_the_one_built_afresh_and_read_only():
    bolt = next(p for p in default_parts().parts if p.kind == "bolt")
    for _ in range(2):  # built, then kept: the same points both times
        for turn in (0.0, -0.0, 0.35, -0.35):
            band, head = bolt_lit_body(bolt, 0.4, 2, turn).pieces
            plain = _plain_lit_body(bolt, 0.4, 2, turn)
            assert np.array_equal(band, plain[0]) and np.array_equal(head, plain[1])
    assert bolt_lit_body(bolt, 0.4, 2, 0.35) is bolt_lit_body(bolt, 0.4, 2, 0.35)
    band, _ = bolt_lit_body(bolt, 0.4, 2, 0.35).pieces
    assert not band.flags.writeable
    # twin: -0.0 equals 0.0 (a cache keyed by the turn alone would hand one for the other),
    # but its head is lit on the other side
    (_, plus), (_, minus) = (bolt_lit_body(bolt, 0.4, 2, t).pieces for t in (0.0, -0.0))
    assert not np.array_equal(plus, minus)


def _plain_lookup(view: PlaneView, image_px: np.ndarray, size) -> np.ndarray:
    """:meth:`PlaneView.lookup` as first written: the (rows, cols, 2) table's four corners
    gathered as (n, 2) rows."""
    view.lookup(image_px[:1].astype(np.float64), size)  # the table built
    table = view._table[tuple(size)][0]
    step = 8
    f = image_px / step + 1.0
    rows, cols = table.shape[:2]
    ix = np.minimum(np.maximum(f[:, 0].astype(np.intp), 0), cols - 2)
    iy = np.minimum(np.maximum(f[:, 1].astype(np.intp), 0), rows - 2)
    ax, ay = (f[:, 0] - ix)[:, None], (f[:, 1] - iy)[:, None]
    flat = table.reshape(-1, 2)
    at = iy * cols + ix
    top = flat.take(at, axis=0) * (1 - ax) + flat.take(at + 1, axis=0) * ax
    bottom = flat.take(at + cols, axis=0) * (1 - ax) + flat.take(at + cols + 1, axis=0) * ax
    return top * (1 - ay) + bottom * ay


def _distorted_view() -> PlaneView:
    def to_plane(px):  # a lens-like map: not bilinear, so the table's cells differ
        r2 = ((px - [320.0, 240.0]) ** 2).sum(axis=1, keepdims=True)
        return (px - [320.0, 240.0]) * 0.25 * (1 + 3e-7 * r2) + [7.0, -3.0]

    return PlaneView(to_plane, np.array([0.0, 0.0, 500.0]), "camera")


def test_a_lookup_in_split_tables_and_of_a_few_points_is_the_plain_one_to_the_bit():
    rng = np.random.default_rng(11)
    view, size = _distorted_view(), (640, 480)
    points = np.column_stack([rng.uniform(-20, 660, 3000), rng.uniform(-20, 500, 3000)])
    points[:500] = np.round(points[:500])  # on the grid's lines and pixel centres too
    points[500:510] = [[-20, -20], [0, 0], [640, 480], [660, 500], [8, 8], [639, 0], [0, 479],
                       [-1, 240], [320, 481], [632, 472]]  # fmt: skip
    plain = _plain_lookup(view, points, size)
    assert np.array_equal(view.lookup(points, size), plain)  # the vectorised path
    for n in (1, 2, 3, 4):  # the one-point-at-a-time path
        for k in range(0, 600, n):
            assert np.array_equal(view.lookup(points[k : k + n], size), plain[k : k + n])
    assert view.lookup(points[:0], size).shape == (0, 2)
    # float32 and integer points are not taken the scalar way (float32 arithmetic differs)
    for kind in (np.float32, np.int32):
        few = points[:3].astype(kind)
        assert np.array_equal(view.lookup(few, size), _plain_lookup(view, few, size))


def test_twin_a_lookup_interpolated_another_way_differs_in_the_last_bits():
    rng = np.random.default_rng(11)
    view, size = _distorted_view(), (640, 480)
    points = np.column_stack([rng.uniform(0, 640, 3000), rng.uniform(0, 480, 3000)])
    plain = _plain_lookup(view, points, size)
    table = view._table[size][0]
    f = points / 8 + 1.0
    i = f.astype(np.intp)
    a = f - i
    c00, c01 = table[i[:, 1], i[:, 0]], table[i[:, 1], i[:, 0] + 1]
    c10, c11 = table[i[:, 1] + 1, i[:, 0]], table[i[:, 1] + 1, i[:, 0] + 1]
    top = c00 + (c01 - c00) * a[:, :1]  # the same interpolation, rounded otherwise
    bottom = c10 + (c11 - c10) * a[:, :1]
    other = top + (bottom - top) * a[:, 1:]
    assert np.allclose(other, plain, rtol=0, atol=1e-9)
    assert not np.array_equal(other, plain)


def _plain_union_chords(pieces, centre, theta: float, at) -> np.ndarray:
    """``locate._union_chords`` as numpy computed it (before the kernel)."""
    c, s = math.cos(theta), math.sin(theta)
    a = np.asarray(at, dtype=np.float64)[:, None]
    high, low = np.full(len(a), -np.inf), np.full(len(a), np.inf)
    count = np.zeros(len(a), np.intp)
    for poly in pieces:
        rel = poly - centre
        x, y = rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = (x - a) * (xn - a) < 0
        t = np.divide(a - x, xn - x, out=np.zeros(cross.shape), where=cross)
        ys = y + t * (yn - y)
        high = np.maximum(high, np.where(cross, ys, -np.inf).max(axis=1))
        low = np.minimum(low, np.where(cross, ys, np.inf).min(axis=1))
        count += cross.sum(axis=1)
    return np.where(count >= 2, high - low, np.nan)


def test_the_chord_kernel_is_the_plain_chords_to_the_bit():
    rng = np.random.default_rng(22)
    project = Projector(np.array([175.0, 112.6, 620.0]))
    bolts = [p for p in default_parts().parts if p.kind == "bolt"]
    for k in range(30):
        bolt = bolts[k % len(bolts)]
        centre, theta = rng.uniform((0.0, -50.0), (350.0, 275.0)), float(rng.uniform(-3, 3))
        pieces = silhouette(body_of(bolt), centre, theta, project).pieces
        at = np.array([-0.25, 0.0, 0.25, 40.0]) * bolt.shank_diameter  # the last one misses
        for across in (theta, theta + math.pi / 2):
            plain = _plain_union_chords(pieces, centre, across, at)
            got = _union_chords(pieces, centre, across, at)
            assert np.array_equal(got, plain, equal_nan=True) and np.isnan(got[-1])
        # twin: the shank's chord alone along the axis (the length) is short of the union's
        union = _union_chords(pieces, centre, theta + math.pi / 2, np.zeros(1))[0]
        shank = _union_chords(pieces[:1], centre, theta + math.pi / 2, np.zeros(1))[0]
        assert union - shank > 0.5 * bolt.head_height


def test_the_grey_histograms_are_calchists_of_the_ring_and_the_body():
    rng = np.random.default_rng(24)
    for _ in range(5):
        mask = _mask_of_rings(rng)
        gray = rng.integers(0, 256, mask.shape).astype(np.uint8)
        box = (slice(10, 140), slice(20, 200))  # views, as the blob's box is
        ring = plate_pixels(mask)[box].view(np.uint8)
        eroded = cv2.erode(mask, _disc(GREY_REACH_PX))[box]
        filled = (rng.random(mask.shape) < 0.5).astype(np.uint8)[box]
        plate, part = kernels.grey_histograms(gray[box], ring, eroded, filled)
        body = cv2.bitwise_and(eroded, filled)
        for got, m in ((plate, ring), (part, body)):
            expected = cv2.calcHist([gray[box]], [0], m, [256], [0, 256]).ravel()
            assert got.sum() > 100 and np.array_equal(got, expected)
        # twin: the part's histogram without the outline's fill is another
        unfilled = cv2.calcHist([gray[box]], [0], eroded, [256], [0, 256]).ravel()
        assert unfilled.sum() > part.sum() and not np.array_equal(part, unfilled)


class _Forgetful(dict):
    """A band memo that keeps nothing: every area and fit computed afresh."""

    def __setitem__(self, key, value) -> None:
        pass


class _Skewed(dict):
    """A band memo that keeps every area 1 % too large (a wrong memo)."""

    def __setitem__(self, key, value) -> None:
        super().__setitem__(key, value * 1.01 if isinstance(value, float) else value)


def _lamp_lit_bolt(memo):
    """A bolt's lamp band fit (:meth:`Locator._band_fit`, the lamp's body at two insets'
    areas) to its own predicted outline under a lamp, with ``memo`` as the band memo: the fits
    and how many areas were computed."""
    locator = Locator(_camera_view(), default_parts(), PickOptions())
    bolt = next(p for p in default_parts().parts if p.kind == "bolt")
    sil = silhouette(bolt_lamp_body(bolt, 0.9, 0.4), (160.0, 95.0), 0.6, locator.projector)
    obs = union_of_convex(list(sil.pieces))
    locator._band_memo = memo
    computed = []
    area_of = locate_module.silhouette_area
    locate_module.silhouette_area = lambda *a: computed.append(1) or area_of(*a)
    try:
        fits = []
        for inset in (0.0, 0.02):
            fits.append(
                locator._band_fit(
                    bolt,
                    obs,
                    0.05,
                    obs.area * (1 + inset),
                    locator._start(bolt, obs),
                    functools.partial(bolt_lamp_body, bolt, turn=0.4),
                    _band_bounds(0.4, lamp=True),
                    needs_flat=True,
                )
            )
    finally:
        locate_module.silhouette_area = area_of
    return fits, len(computed)


def test_a_band_fit_with_its_areas_and_fits_kept_is_the_one_computed_afresh_to_the_bit():
    kept, n_kept = _lamp_lit_bolt({})
    afresh, n_afresh = _lamp_lit_bolt(_Forgetful())
    for a, b in zip(kept, afresh, strict=True):
        assert np.array_equal(a.centre, b.centre) and a.theta == b.theta and a.score == b.score
    assert n_kept < n_afresh  # the second inset's search starts where the first's did
    # twin: a memo handing back areas 1 % off solves another band: another fit
    skewed, _ = _lamp_lit_bolt(_Skewed())
    assert not np.array_equal(skewed[1].centre, kept[1].centre)
