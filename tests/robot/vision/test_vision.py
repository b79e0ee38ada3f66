"""metro.robot.vision: geometry known answers, segmentation, and picks on rendered scenes.

The scenes are drawn by ``scene.py`` through the simulated cell's distorted camera (not through
the plane mapping the runtime uses), at known poses; each acceptance-like check has a twin that
fails on a deliberately wrong model (height correction off, a 2-D transform).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from metro.robot.parts import default_parts
from metro.robot.vision.locate import Locator, PickOptions, locate_parts
from metro.robot.vision.segment import SegmentOptions, edge_offset, find_blobs, lighting_of
from metro.robot.vision.shape import region_of
from metro.robot.vision.silhouette import Projector, body_of, regular_polygon, silhouette
from metro.robot.vision.view import PlaneView, camera_centre_from_homography
from tests.robot.vision.scene import camera_plane_view, render

TOL_EXACT = 1e-9


@pytest.fixture(scope="module")
def cell():
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell

    return simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(11))


@pytest.fixture(scope="module")
def catalogue():
    return default_parts()


# --- geometry: known answers -------------------------------------------------------------------


def test_camera_centre_from_the_homography_is_the_camera(cell):
    view = camera_plane_view(cell.camera)
    np.testing.assert_allclose(view.centre_mm, cell.camera.T_world_camera.translation, atol=1e-6)


def test_footprint_of_a_point_seen_at_height_is_exact(cell):
    view = camera_plane_view(cell.camera)
    pts = np.array([[20.0, 15.0, 10.8], [330.0, 210.0, 25.0], [175.0, 112.0, 0.0]])
    seen = view.to_plane(cell.camera.project(pts))
    np.testing.assert_allclose(view.plane_to_footprint(seen, pts[:, 2]), pts[:, :2], atol=1e-6)
    # and the projector used for predicted silhouettes is the same central projection
    np.testing.assert_allclose(Projector(view.centre_mm)(pts), seen, atol=1e-6)


def test_camera_centre_needs_the_plane_in_front():
    # a camera looking along its +z at the plane 500 mm away: it sits at z = -500 in the plane
    # frame (z = x cross y points away from it), whatever the homography's sign
    H = np.linalg.inv(np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 500.0]]))
    np.testing.assert_allclose(camera_centre_from_homography(H, (0, 0)), [0, 0, -500], atol=1e-9)
    np.testing.assert_allclose(camera_centre_from_homography(-H, (0, 0)), [0, 0, -500], atol=1e-9)


def test_region_moments_of_a_hexagon():
    hexagon = regular_polygon(6, 10.0, 0.3) + [5.0, 7.0]
    region = region_of([hexagon])
    assert region.area == pytest.approx(6 * math.sqrt(3) / 4 * 100, abs=TOL_EXACT)
    np.testing.assert_allclose(region.centroid, [5.0, 7.0], atol=TOL_EXACT)
    assert region.angle(6) == pytest.approx(0.3, abs=TOL_EXACT)
    assert region_of([hexagon[::-1]]).area == pytest.approx(region.area)  # orientation-free


def test_region_with_a_hole_and_a_heavy_end():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10.0]])
    assert region_of([square, square * 0.5 + 1], [1, -1]).area == pytest.approx(75.0)
    bolt = np.array([[0, -1], [10, -1], [10, -3], [12, -3], [12, 3], [10, 3], [10, 1], [0, 1.0]])
    assert region_of([bolt]).angle(1) == pytest.approx(0.0)  # toward the wide end (the head)
    assert region_of([-bolt]).angle(1) == pytest.approx(math.pi)


def test_bolt_body_rests_on_its_head_flat_and_shank_end(catalogue):
    bolt = catalogue.by_name["M8x40 bolt"]
    body = body_of(bolt)
    lowest = min(p[:, 2].min() for p in body.pieces)
    assert lowest == pytest.approx(0.0, abs=1e-9)  # touches the plane, nowhere below it
    shank, head = body.pieces
    assert shank[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert head[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    # the footprint centre is the axis midpoint: the tip and the head end face lie at +-half
    half = bolt.total_length / 2 * math.cos(bolt.axis_tilt_rad)
    assert shank[:, 0].min() < -half + 1.0 and head[:, 0].max() > half - 1.0


def test_through_hole_seen_obliquely_is_narrower(catalogue):
    nut = catalogue.by_name["M12 nut"]
    ortho = silhouette(body_of(nut), (175.0, 112.0), 0.0, None)
    seen = silhouette(body_of(nut), (20.0, 20.0), 0.0, Projector(np.array([175.0, 112.0, 620.0])))
    assert region_of([seen.holes[0]], powers=()).area < region_of([ortho.holes[0]], powers=()).area


def test_a_plates_holes_say_which_way_round_by_their_areas(catalogue):
    """A hole plate's circle and square (one size) lie symmetric about its centre, its triangle's
    centroid at the centre: turned half a turn, its holes' centroids are where they were, and
    the measured noise chose the turn (ring-111, diffuse-105: the plate unknown, its hole areas
    12.5-12.8 sigma off). Its holes' areas tell. Observed: the holes of either pose; the nearer
    pose is the observed one. Twin: the centroids alone (the old choice) tie."""
    from metro.robot.vision.locate import _holes_miss_mm

    body = body_of(catalogue.by_name["hole plate"])
    poses = [silhouette(body, (150.0, 110.0), t, None).holes for t in (0.3, 0.3 + math.pi)]
    regions = [[region_of([h], powers=()) for h in holes] for holes in poses]
    assert len(regions[0]) == 3
    for k in (0, 1):
        miss = [_holes_miss_mm(poses[j], regions[k]) for j in (0, 1)]
        assert miss[k] < 1e-9 and miss[1 - k] > 3.0  # mm: the circle's and the square's areas
        by_centroid = [
            sum(
                min(float(np.linalg.norm(h.centroid - o.centroid)) for o in regions[k])
                for h in regions[j]
            )
            for j in (0, 1)
        ]
        assert abs(by_centroid[0] - by_centroid[1]) < 0.01  # mm: a tie
    assert _holes_miss_mm([], regions[0]) == math.inf


def _notched_plate(locator, catalogue, centre, theta, notch=True, corner=True, longer=0.0):
    """The predicted outline of the hole plate at (centre, theta) on ``locator``'s plane, 0.2 mm
    apart, with a shadow's notch 15 mm deep and 20 mm wide into a long side towards its square
    hole and a corner cut 12 mm (a cube's shadow across it under raking light: tuning 106-108);
    ``longer`` mm added to its length (a plate that is not the catalogue's)."""
    part = catalogue.by_name["hole plate"]
    sil, _ = locator._predict(part, np.asarray(centre, float), theta)
    hull = cv2.convexHull(np.vstack(sil.pieces).astype(np.float32)).reshape(-1, 2)
    ring = np.vstack([hull, hull[:1]]).astype(np.float64)
    pts = []
    for a, b in zip(ring[:-1], ring[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / 0.2)))
        pts.append(a + (b - a) * np.arange(n)[:, None] / n)
    pts = np.vstack(pts)
    c, s = math.cos(theta), math.sin(theta)
    local = (pts - centre) @ np.array([[c, -s], [s, c]])  # the plate's frame: x along its length
    local[:, 0] += np.sign(local[:, 0]) * longer / 2
    if notch:
        inside = (local[:, 0] > 30.0) & (local[:, 0] < 50.0) & (local[:, 1] > 20.0)
        local[inside, 1] = 10.0
    if corner:
        cut = local[:, 0] - local[:, 1] - (75.0 + 25.0 - 12.0)
        local[cut > 0] -= cut[cut > 0, None] * np.array([0.5, -0.5])
    return centre + local @ np.array([[c, s], [-s, c]])


@pytest.mark.slow  # ~1 s: the locator's tables and 13 outlines
def test_a_plate_whose_holes_a_shadow_crosses_is_placed_by_its_outline(cell, catalogue):
    """A shadow across the hole plate's square hole joins it to the outside (raking tuning
    106-108: the plate unknown, its centre, the blob's centroid, 8-11 mm off, so missed): its
    outline's hull is still the plate's rectangle where its sides are seen, and gives its
    centre. Twins: the notched outline's centroid (the old centre) is > 2 mm off; a plate
    2 mm longer than the catalogue's, or one with a part touching it, is not placed."""
    view = camera_plane_view(cell.camera)
    locator = Locator(view, catalogue, PickOptions())
    sigma = 0.15  # mm: a front-lit edge's at the demo camera
    for centre, theta in (((150.0, 110.0), 0.4), ((90.0, 160.0), -1.2), ((250.0, 70.0), 2.5)):
        centre = np.array(centre)
        outline = _notched_plate(locator, catalogue, centre, theta)
        found = locator._plate_outline(outline, sigma)
        assert found is not None and found[0] == "hole plate"
        assert np.linalg.norm(found[1] - centre) < 0.2  # mm
        old = region_of([outline], powers=()).centroid  # the unknown's centre before
        assert np.linalg.norm(old - centre) > 2.0
        longer = _notched_plate(locator, catalogue, centre, theta, longer=2.0)
        assert locator._plate_outline(longer, sigma) is None
        c, s = math.cos(theta), math.sin(theta)
        touching = outline.copy()  # a 10 mm bump on its +x end (a washer against it)
        end = (outline - centre) @ np.array([c, s]) > 70.0
        touching[end] += 8.0 * np.array([c, s])
        assert locator._plate_outline(touching, sigma) is None
    whole = _notched_plate(locator, catalogue, centre, theta, notch=False, corner=False)
    assert np.linalg.norm(locator._plate_outline(whole, sigma)[1] - centre) < 0.05


# --- segmentation ------------------------------------------------------------------------------


def _disc_mask(outer=60.0, inner=20.0, centre=(100.3, 99.6)):
    """An anti-aliased ring (rendered 4x supersampled), thresholded at half cover."""
    from tests.robot.vision.scene import SS, _fill

    canvas = np.zeros((200 * SS, 200 * SS), np.uint8)
    _fill(canvas, regular_polygon(720, outer) + centre, 255)
    _fill(canvas, regular_polygon(720, inner) + centre, 0)
    cover = cv2.resize(canvas, (200, 200), interpolation=cv2.INTER_AREA)
    return np.where(cover >= 128, 255, 0).astype(np.uint8)


def test_blobs_with_holes_and_the_edge_offset():
    from metro.robot.vision.locate import _counted_area, _hole_pixels

    mask = _disc_mask()
    (blob,) = find_blobs(mask)
    assert len(blob.holes) == 1 and not blob.touches_border

    def area(p):
        return abs(region_of([p], powers=()).area)

    outer, inner = math.pi * 60**2, math.pi * 20**2
    # areas from the pixels (unbiased), shapes from the outline moved onto the edge
    # (a count of pixels along a 377 px edge varies by ~8 px^2: 3e-3 is 4 of those)
    assert _counted_area(blob.outer, hole=False) == pytest.approx(outer, rel=3e-3)
    assert _hole_pixels(blob.holes[0], mask) == pytest.approx(inner, rel=5e-3)
    assert area(edge_offset(blob.outer)) == pytest.approx(outer, rel=2e-3)
    assert area(edge_offset(blob.holes[0])) == pytest.approx(inner, rel=1e-2)
    # the twin: the traced polygon itself (boundary pixel centres) is half a pixel inside
    assert area(blob.outer.astype(float)) < outer * (1 - 0.01)


def test_grey_level_areas_are_not_quantised():
    """Back light: a washer-like ring (outer 40 px, hole 10 px in radius: a 5 mm hole is about
    20 px across) at 12 sub-pixel places, blurred and noisy as a camera sees it. Areas from
    the grey levels do not scatter with the pixel grid; the twin: the thresholded pixels'
    counts do (by 1 % of the hole's area, 0.5 % of its diameter: all a size's tolerance)."""
    from metro.robot.vision.locate import _counted_area, _grey_areas, _hole_pixels, plate_pixels
    from metro.robot.vision.segment import foreground
    from tests.robot.vision.scene import SS, _fill

    rng = np.random.default_rng(5)
    outer, inner = math.pi * 40**2, math.pi * 10**2
    grey_err, count_err = [], []
    for _ in range(12):
        centre = np.array([60.0, 60.0]) + rng.uniform(-0.5, 0.5, 2)
        canvas = np.full((120 * SS, 120 * SS), 230, np.uint8)
        _fill(canvas, regular_polygon(720, 40.0) + centre, 6)
        _fill(canvas, regular_polygon(720, 10.0) + centre, 230)
        level = cv2.resize(canvas, (120, 120), interpolation=cv2.INTER_AREA).astype(float)
        level = cv2.GaussianBlur(level, (0, 0), 0.6) + rng.normal(0.0, 1.5, level.shape)
        gray = np.clip(np.rint(level), 0, 255).astype(np.uint8)
        mask = foreground(gray, "back", SegmentOptions(lighting="back"))
        (blob,) = find_blobs(mask)
        area, (hole,), _ = _grey_areas(blob, gray, mask, plate_pixels(mask))
        grey_err.append((area / outer - 1, hole / inner - 1))
        count = (_counted_area(blob.outer, False), _hole_pixels(blob.holes[0], mask))
        count_err.append((count[0] / outer - 1, count[1] / inner - 1))
    grey_err, count_err = np.array(grey_err), np.array(count_err)
    # scatter over the sub-pixel places: the grey levels under 0.1 %, the counts over 0.5 %
    assert np.all(grey_err.std(axis=0) < [5e-4, 1e-3])
    assert count_err[:, 1].std() > 5e-3
    # and within 0.15 % (outer) and 0.6 % (hole) of the truth, the test's renderer's own
    # accuracy (fillPoly on a 4x grid places an edge to ~1/50 px; the 720-gon is 0.001 % under
    # the circle)
    assert np.all(np.abs(grey_err).max(axis=0) < [1.5e-3, 6e-3])


def test_border_blobs_and_lighting():
    mask = np.zeros((100, 100), np.uint8)
    mask[40:60, 0:20] = 255
    (blob,) = find_blobs(mask)
    assert blob.touches_border
    bright = np.full((100, 100), 220, np.uint8)
    bright[40:60, 40:60] = 20
    assert lighting_of(bright) == "back"
    assert lighting_of(255 - bright) == "front"
    # a raking lamp: a dark table (27), long shadows (3), parts brighter than the table (90):
    # its median is above Otsu's level (the split between the shadows and the lit table), but
    # the parts are brighter than it: front. The twin: by the median and Otsu's level alone,
    # back (5 of the 16 raking tuning scenes were taken for back light so)
    raking = np.full((100, 100), 27, np.uint8)
    raking[60:95, :] = 3
    raking[10:26, 10:26] = 90
    assert lighting_of(raking) == "front"
    level, _ = cv2.threshold(raking, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    assert np.median(raking[::8, ::8]) > level


def test_an_empty_front_lit_table_is_front_lit():
    # a dim table, nothing on it (the dome's 53 +- noise, its corners vignetted to 45): Otsu
    # splits the table from its corners, the median above the split; the plate's brightness
    # says front (an empty dome frame of metro's was taken for back light, phantom parts "cut by
    # the image border" found). Twin: the same frame brightened as a back-lit plate is back
    rng = np.random.default_rng(3)
    table = rng.normal(53, 2, (270, 480))
    table[:40, :] -= 8
    table = np.clip(table, 0, 255).astype(np.uint8)
    level, _ = cv2.threshold(table, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    assert np.median(table[::8, ::8]) > level  # by Otsu and the median alone: back
    assert lighting_of(table) == "front"
    assert lighting_of(table + 175) == "back"


def test_segment_options_are_checked():
    from metro.errors import InputError

    with pytest.raises(InputError, match="lighting must be one of"):
        SegmentOptions(lighting="sideways")
    with pytest.raises(InputError, match="odd number"):
        SegmentOptions(method="adaptive", block_px=20)


def _front_lit_frame(seed=3, dim_top=None):
    """A front-lit table (texture 8 %, a raking lamp's 4x fall-off across the frame, noise)
    with four grey squares 1.8x as bright as the table under them (two on its dark side, two
    on its bright side), a dim painted square (as bright as the table, but blue) and a dim
    grey one with a highlight."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    u = np.linspace(0.0, 1.0, w)[None, :]
    v = np.linspace(0.0, 1.0, h)[:, None]
    light = 30.0 * 4.0**u * (1.0 - 0.2 * (v - 0.5) ** 2)
    texture = cv2.resize(rng.normal(0.0, 1.0, (h // 24 + 2, w // 24 + 2)), (w, h))
    table = light * (1.0 + 0.08 * texture)
    frame = np.repeat(table[:, :, None], 3, axis=2)
    squares = [(60, 80), (300, 80), (60, 520), (300, 520)]
    for y, x in squares:
        frame[y : y + 60, x : x + 60] = 1.8 * light[y : y + 60, x : x + 60, None]
    y, x = 200, 300
    dim = light[y : y + 60, x : x + 60]
    frame[y : y + 60, x : x + 60] = np.stack([1.1 * dim, 0.5 * dim, 0.5 * dim], axis=2)  # BGR
    # a dimly lit metal part: its top 1.27x the table (5 spreads), a highlight 1.9x in it
    yd, xd = 380, 300
    frame[yd : yd + 60, xd : xd + 60] = 1.27 * light[yd : yd + 60, xd : xd + 60, None]
    frame[yd + 24 : yd + 36, xd + 24 : xd + 36] = (
        1.9 * light[yd + 24 : yd + 36, xd + 24 : xd + 36, None]
    )
    found = [*squares, (y, x), (yd, xd)]
    if dim_top is not None:  # a dim part with no highlight: dim_top x the table
        yt, xt = 200, 80
        frame[yt : yt + 60, xt : xt + 60] = dim_top * light[yt : yt + 60, xt : xt + 60, None]
        found.append((yt, xt))
    frame = cv2.GaussianBlur(frame, (0, 0), 0.7) + rng.normal(0.0, 2.0, frame.shape)
    image = np.clip(np.rint(frame), 0, 255).astype(np.uint8)
    return image, found, light


def _found(mask, squares):
    """Which squares a blob covers (to within 4 px: a test of finding, not of the edge's
    place), and the blobs that are no square."""
    blobs = find_blobs(mask, min_area_px=320)  # metro pick's 20 mm2 at the demo cell's 0.25 mm/px
    found, spurious = set(), 0
    for b in blobs:
        x0, y0 = b.outer.min(axis=0)
        x1, y1 = b.outer.max(axis=0)
        hit = [
            k
            for k, (y, x) in enumerate(squares)
            if max(abs(x0 - x), abs(y0 - y), abs(x1 - x - 59), abs(y1 - y - 59)) <= 4
        ]
        found.update(hit)
        spurious += not hit
    return found, spurious


def test_front_light_follows_the_lit_tables_field(monkeypatch):
    """Front light: the table's level is modelled across the frame (a smooth field fitted to
    its log, parts and shadows rejected), so a part is found on the dark and the bright side
    alike; the painted square as bright as the table is found by its colour."""
    from metro.robot.vision import segment as seg
    from metro.robot.vision.segment import foreground, gray_of, table_field

    image, squares, light = _front_lit_frame()
    gray = gray_of(image, "front")
    field_, sigma = table_field(gray)
    table = np.ones(gray.shape, bool)
    for y, x in squares:
        table[y - 3 : y + 63, x - 3 : x + 63] = False
    true = np.log(np.maximum(gray, 1.0)) - np.log(light)
    # the spread is the texture's and the noise's (its peak's width: a little under their
    # standard deviation, the texture's tails being heavier than a Gaussian's), not the 4x
    # fall-off's (log 4 = 1.39); the field follows the lamp across the frame to 8 % (its level
    # is the value channel's, the largest of three noisy ones: above the lamp's by 1.7 grey
    # levels, 5.7 % on the dark side, 1.4 % on the bright)
    assert 0.75 * np.std(true[table]) < sigma < np.std(true[table])
    off = (field_ - np.log(light))[table]
    assert 0 < off.mean() < sigma and np.percentile(off, 99) - np.percentile(off, 1) < 0.08
    options = SegmentOptions(lighting="front")
    found, spurious = _found(foreground(gray, "front", options, image), squares)
    assert found == {0, 1, 2, 3, 4, 5} and spurious == 0
    # the twins: without the colour the dim painted square is not found; without the
    # hysteresis the dim metal square is only its highlight (unless its edges are placed
    # against the table beside it, which it is many spreads above: found then too); one
    # global level for the frame (the table's mode + 6 sigma, as before the field) loses the
    # dark side
    found, _ = _found(foreground(gray, "front", options), squares)
    assert found == {0, 1, 2, 3, 5}
    monkeypatch.setattr(seg, "TABLE_LOW_SIGMAS", seg.TABLE_SIGMAS)
    found, _ = _found(foreground(gray, "front", options, image), squares)
    assert found == {0, 1, 2, 3, 4, 5}
    monkeypatch.setattr(seg, "_beside_darker_table", lambda inside, *args: inside)
    found, _ = _found(foreground(gray, "front", options, image), squares)
    assert found == {0, 1, 2, 3, 4}
    hist = np.bincount(gray.ravel(), minlength=256)
    mode = int(np.argmax(hist))
    spread = 1.4826 * np.median(np.abs(gray[gray <= mode].astype(float) - mode))
    level = mode + 6 * spread
    mask = np.where(gray > level, 255, 0).astype(np.uint8)
    found, spurious = _found(mask, squares)
    assert not {0, 1} <= found or spurious > 0


@pytest.mark.slow
def test_front_light_finds_a_dim_top_against_the_table_beside_it(monkeypatch):
    """A dim part with no highlight, its top 1.25x the table under it (between 4 and 6 of the
    field's spreads, the table's texture and noise): found by its contrast against the table
    beside it (the texture followed: that contrast's spread is the noise's, a quarter of the
    field's). The twin: without that contrast it has no seed and is not found."""
    from metro.robot.vision import segment as seg
    from metro.robot.vision.segment import foreground, gray_of, local_contrast

    image, squares, _ = _front_lit_frame(dim_top=1.25)
    gray = gray_of(image, "front")
    _, spread, _, sigma = local_contrast(gray)
    assert spread < sigma / 3
    assert seg.TABLE_LOW_SIGMAS * sigma < math.log(1.25) < seg.TABLE_SIGMAS * sigma
    options = SegmentOptions(lighting="front")
    found, spurious = _found(foreground(gray, "front", options, image), squares)
    assert found == set(range(7)) and spurious == 0

    def no_local(g):
        contrast, spread, residual, sigma = local_contrast(g)
        return np.zeros_like(contrast), spread, residual, sigma

    monkeypatch.setattr(seg, "local_contrast", no_local)
    found, _ = _found(foreground(gray, "front", options, image), squares)
    assert 6 not in found


def _dipped_table_frame(bump=0.5):
    """A front-lit table (texture 8 %, a 2x fall-off) with a smooth dip (to 0.7 of the table,
    40 px wide: the field's polynomial does not follow it) under a grey 60 x 60 px square 1.6x
    the table there (so about the field's level: under its 4 spreads), and a smooth bump of the
    table (``bump`` higher, 8 px wide: no edge) on the right."""
    rng = np.random.default_rng(4)
    h, w = 240, 480
    yy, xx = np.mgrid[0:h, 0:w]
    light = 30.0 * 2.0 ** np.linspace(0.0, 1.0, w)[None, :] * np.ones((h, 1))
    texture = cv2.resize(rng.normal(0.0, 1.0, (h // 24 + 2, w // 24 + 2)), (w, h))
    table = light * (1.0 + 0.08 * texture)
    table *= 1.0 - 0.3 * np.exp(-((yy - 120) ** 2 + (xx - 120) ** 2) / (2 * 40.0**2))
    table *= 1.0 + bump * np.exp(-((yy - 120) ** 2 + (xx - 360) ** 2) / (2 * 8.0**2))
    table[90:150, 90:150] *= 1.6
    frame = np.repeat(table[:, :, None], 3, axis=2)
    frame = cv2.GaussianBlur(frame, (0, 0), 0.7) + rng.normal(0.0, 2.0, frame.shape)
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)


@pytest.mark.slow
def test_front_light_finds_a_part_on_a_table_darker_than_the_field(monkeypatch):
    """A part whose own table is darker than the field there (a dip the field does not follow:
    a raking frame's lit washers at 2.5-3.5 field spreads): it crosses the field's levels
    almost nowhere, though it is 11 of the contrast's spreads above the table beside it; its
    edges are placed against that table instead, and it is found whole (the outline's pixel
    centres span 59 x 59 px: 3481 px2). A smooth bump of the table, as bright against its
    surroundings, is not a part: it has no edge. Twins: with the field's levels alone the
    square is a ragged 60 %; without the edge test the bump is a blob too."""
    from metro.robot.vision import segment as seg
    from metro.robot.vision.segment import foreground, gray_of, local_contrast

    image = _dipped_table_frame()
    gray = gray_of(image, "front")
    contrast, spread, residual, sigma = local_contrast(gray)
    assert residual[100:140, 100:140].mean() < seg.TABLE_LOW_SIGMAS * sigma
    assert contrast[100:140, 100:140].mean() > 2 * seg.TABLE_SIGMAS * spread
    assert contrast[118:122, 358:362].mean() > 2 * seg.TABLE_SIGMAS * spread  # the bump too
    options = SegmentOptions(lighting="front")

    def blobs():
        found = find_blobs(foreground(gray, "front", options, image), min_area_px=320)
        return [(int(b.outer[:, 0].min()), cv2.contourArea(b.outer)) for b in found]

    assert [x for x, _ in blobs()] == [90]
    assert blobs()[0][1] == pytest.approx(3481, rel=0.03)
    monkeypatch.setattr(seg, "EDGE_SIGMAS", 0.0)
    assert sorted(x for x, _ in blobs()) == [90, 347]
    monkeypatch.setattr(seg, "EDGE_SIGMAS", 6.0)
    monkeypatch.setattr(seg, "_beside_darker_table", lambda inside, *args: inside)
    assert blobs()[0][1] < 0.7 * 3481


@pytest.mark.slow
def test_front_light_finds_a_washer_in_another_parts_shadow(monkeypatch):
    """A metal washer (1.9x the table's albedo) in a raking lamp's shadow, lit by the ambient
    alone (0.17 of the lamp): a few grey levels above the shadowed table, far below the lit
    one. The shadow is a region of its own level: the washer is found against it, with its
    hole (its outline's pixel centres about a 31.5 px circle: 3117 px2, the edge a little
    inside where shadows that overlap raise the table's level). Its twin: without keeping
    the penumbra's rise out, the lit table's edge is one blob with the whole shadow. A region
    touching a painted part's pixels is left to that part's colour."""
    from metro.robot.vision import segment as seg

    rng = np.random.default_rng(6)
    h, w = 240, 480
    yy, xx = np.mgrid[0:h, 0:w]
    light = 26.0 * (1.0 - 0.3 * np.linspace(-0.5, 0.5, w))[None, :] * np.ones((h, 1))
    texture = cv2.resize(rng.normal(0.0, 1.0, (h // 24 + 2, w // 24 + 2)), (w, h))
    albedo = 1.0 + 0.12 * texture
    r = np.hypot(yy - 120, xx - 180)
    albedo[(r < 32) & (r > 17)] *= 1.9
    lamp = np.ones((h, w))
    lamp[40:200, 100:420] = 0.0
    lamp = cv2.GaussianBlur(lamp, (0, 0), 1.5)  # the penumbra
    shade = 0.17 + 0.83 * lamp
    shade[40:200, 330:420] = np.maximum(shade[40:200, 330:420] - 0.17, 0)  # two shadows
    frame = cv2.GaussianBlur(light * albedo * shade, (0, 0), 0.7) + rng.normal(0.0, 2.0, (h, w))
    gray = np.clip(np.rint(frame), 0, 255).astype(np.uint8)
    assert 3 < np.median(gray[60:180, 260:320]) < 6 < np.median(gray[120, 150:160]) < 10
    log_gray = (np.log(np.maximum(gray, 1)) - np.log(light)).astype(np.float32)
    found = np.zeros((h, w), bool)

    def blobs():
        mask = seg.in_shadow(gray, log_gray, 0.11, found).astype(np.uint8) * 255
        return find_blobs(mask, min_area_px=100)

    (washer,) = blobs()
    assert len(washer.holes) == 1
    assert cv2.contourArea(washer.outer) == pytest.approx(math.pi * 31.5**2, rel=0.1)
    assert np.hypot(*(washer.outer.mean(axis=0) - (180, 120))).max() < 1.0
    # a painted part's wall in its own shadow is left to its colour: a region touching a
    # coloured pixel is not added (the same washer, one coloured pixel at its rim)
    painted = np.zeros((h, w), bool)
    painted[120, 211] = True
    mask = seg.in_shadow(gray, log_gray, 0.11, found, painted).astype(np.uint8) * 255
    assert find_blobs(mask, min_area_px=100) == []
    monkeypatch.setattr(seg, "SHADOW_PENUMBRA_PX", 0.0)
    assert max(cv2.contourArea(b.outer) for b in blobs()) > 40000


def _wide_washer_in_shadow(outer: float, centre=(200, 130), gain=1.6, noise=0.8, seed=8):
    """A metal washer ``gain`` x the table's albedo in a raking lamp's shadow (lit by the
    ambient alone, 0.2 of the lamp: on tuning seed 102 an M12 washer in the hole plate's
    shadow, 8 grey on a 5-grey shadowed table, the lit table 22-33), its outer radius ``outer``
    px, the frame's noise ``noise`` grey levels (``seed``: its texture's and noise's); the
    frame, its log residual about the lit field and the washer's pixels."""
    rng = np.random.default_rng(seed)
    h, w = 260, 480
    yy, xx = np.mgrid[0:h, 0:w]
    light = 26.0 * np.ones((h, w))
    texture = cv2.resize(rng.normal(0.0, 1.0, (h // 24 + 2, w // 24 + 2)), (w, h))
    albedo = 1.0 + 0.12 * texture
    r = np.hypot(yy - centre[1], xx - centre[0])
    washer = (r < outer) & (r > outer / 2)
    albedo[washer] *= gain
    lamp = np.ones((h, w))
    lamp[30:230, 60:420] = 0.0
    lamp = cv2.GaussianBlur(lamp, (0, 0), 1.5)  # the penumbra
    frame = cv2.GaussianBlur(light * albedo * (0.2 + 0.8 * lamp), (0, 0), 0.7)
    frame += rng.normal(0.0, noise, (h, w))
    gray = np.clip(np.rint(frame), 0, 255).astype(np.uint8)
    log_gray = (np.log(np.maximum(gray, 1)) - np.log(light)).astype(np.float32)
    return gray, log_gray, washer


def _shadow_found(outer: float, **frame):
    """The pixels :func:`in_shadow` finds in :func:`_wide_washer_in_shadow`'s frame: the share
    of the washer's, and how many lie over 2 px from it."""
    from metro.robot.vision import segment as seg

    gray, log_gray, washer = _wide_washer_in_shadow(outer, **frame)
    found = seg.in_shadow(gray, log_gray, 0.11, np.zeros(gray.shape, bool))
    near = cv2.dilate(washer.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert len(find_blobs(found.astype(np.uint8) * 255, min_area_px=100)[0].holes) == 1
    return (found & washer).sum() / washer.sum(), int((found & ~near).sum())


@pytest.mark.slow
def test_front_light_finds_a_wide_washer_in_a_shadow_whole(monkeypatch):
    """A part in a shadow is left out of the shadow's own table whole, however wide: its rim
    steps above the table's local mean (6 px), and the region above the lowest table within
    ``SHADOW_REACH_PX`` that this step rims is its inside. A 52 px washer (an M12 washer is
    104 px across) is found with its hole, 97 % of its pixels and none beyond 2 px of it, as a
    20 px one. Twins: a region left out whatever its rim (``RIM_STEPPED`` below 0) takes
    bumps of the table's texture for parts; and before (its rim only left out) the wide
    washer's inside, averaged with itself, never stood above its own level: 1.4 % found."""
    from metro.robot.vision import segment as seg

    for outer in (20.0, 52.0):
        share, beyond = _shadow_found(outer)
        assert share > 0.97 and beyond == 0
    monkeypatch.setattr(seg, "RIM_STEPPED", -1.0)
    assert _shadow_found(20.0)[1] > 40 and _shadow_found(52.0)[1] > 20


def test_front_light_leaves_a_dim_wide_washer_out_of_its_shadows_table():
    """A washer in a shadow near the raking tuning frames' own contrast and noise (8 grey on
    the shadowed table's 5, their noise 1.55 grey a pixel, here 1.2), 70 px across: each time more
    of it is left out of the shadow's table, the table there falls and more of it steps above
    it, so the two are found again from each other (``SHADOW_ITERATIONS`` times, or until the
    parts left out stay the same), and the table is the one without the last parts left out:
    found with its hole, 96 % of its pixels, none beyond 2 px of it. Its twin, the loop as it
    was (two exclusions, the table from the one before the last; tuning seed 102's M8 washer
    in a shadow, missed): 31 % of it, not the washer."""
    from metro.robot.vision import segment as seg

    frame = dict(gain=1.5, noise=1.2, seed=9)
    share, beyond = _shadow_found(35.0, **frame)
    assert share > 0.9 and beyond == 0
    seg_iterations = seg.SHADOW_ITERATIONS
    try:
        seg.SHADOW_ITERATIONS = 2
        gray, log_gray, washer = _wide_washer_in_shadow(35.0, **frame)
        found = seg.in_shadow(gray, log_gray, 0.11, np.zeros(gray.shape, bool))
        assert (found & washer).sum() < 0.5 * washer.sum()
    finally:
        seg.SHADOW_ITERATIONS = seg_iterations


def test_front_light_sets_aside_a_washer_at_its_shadows_edge():
    """A washer in a shadow 3 px from its edge: its region, grown over the penumbra, reaches the
    lit table, so it is set aside as the lit table's edge (the first layer: not found, as
    before), and given as set aside with its hole (its pixels but those within the penumbra's
    reach of the lit table) (``in_shadow(aside=True)``'s second,
    ``foreground_layers``' second mask). Its twin, the washer in the middle of the shadow, is
    found in the first layer, nothing set aside but specks of the penumbra."""
    from metro.robot.vision import segment as seg

    for centre, first in (((200, 53), False), ((200, 130), True)):
        gray, log_gray, washer = _wide_washer_in_shadow(20.0, centre)
        found, aside = seg.in_shadow(gray, log_gray, 0.11, np.zeros(gray.shape, bool), aside=True)
        kept, other = (found, aside) if first else (aside, found)
        assert other.sum() < 20  # specks of the penumbra at most
        # (the washer's rim within the penumbra's reach of the lit table is not the shadow's)
        near = cv2.dilate(washer.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert (kept & washer).sum() > 0.85 * washer.sum() and (kept & ~near).sum() < 20
        (blob,) = find_blobs(kept.astype(np.uint8) * 255, min_area_px=100)
        assert len(blob.holes) == 1
        assert np.array_equal(
            seg.in_shadow(gray, log_gray, 0.11, np.zeros(gray.shape, bool)), found
        )


@pytest.mark.slow
def test_a_raking_lamps_field_does_not_bend_into_a_corner_of_shadows(monkeypatch):
    """A raking lamp is one direction: the lit table's level changes across the frame only by
    the sensor's gain (its gradient and vignetting) and the table's texture, so the field's
    largest over its smallest is bounded by theirs (2.5). Tuning seed 111 (raking): its lower
    right mostly shadows and parts; the full degree's fit from all samples, pulled down there
    by them, had not let go of them in its six iterations (the field 3.5 from top to bottom,
    its residuals' peak 0.137 wide; the lit table there one blob with its parts). A second fit
    starts from the samples the second degree's keeps (it cannot bend into a corner): 2.1, its
    peak 0.082 wide; the two 0.8 apart, beyond the table's spread: the narrower taken. Its
    twin: the second fit's start at the full degree too (three iterations, then three: the six
    of before)."""
    from metro.robot.vision import segment as seg
    from metro.sim import parts_scene as ps

    camera = ps.demo_camera()
    scene = ps.render_parts_scene(default_parts(), 25, camera, np.random.default_rng(111), "raking")
    gray = seg.gray_of(scene.image, "front")
    lighting = ps._lighting("raking", camera, (0.0, 0.0))
    h, w = gray.shape
    gu, gv = np.meshgrid(np.linspace(-0.5, 0.5, w), np.linspace(-0.5, 0.5, h))
    gain = (1 - lighting.vignetting * (gu**2 + gv**2) / 0.5) * (
        1 + lighting.gradient[0] * gu + lighting.gradient[1] * gv
    )
    t = lighting.texture
    bound = gain.max() / gain.min() * (1 + t) / (1 - t)
    assert 2.3 < bound < 2.6

    def ratio():
        field_, _ = seg.table_field(gray)
        return math.exp(float(field_.max() - field_.min()))

    assert ratio() < bound
    monkeypatch.setattr(seg, "FIELD_START_DEGREE", seg.FIELD_DEGREE)
    monkeypatch.setattr(seg, "FIELD_ITERATIONS", seg.FIELD_ITERATIONS // 2)
    assert ratio() > 1.3 * bound


@pytest.mark.slow
def test_front_lit_edges_are_halfway_up_their_step(monkeypatch):
    """A bright part (4x the table): its blurred step crosses the region's levels (a few of the
    table's spreads) low, a pixel outside its edge; at half its own height (within 2 px) the
    edge is where it is: the 60 x 60 px square is 3600 px to 1 %. The twin: at the region's
    levels alone it is over 4 % too big."""
    from metro.robot.vision import segment as seg
    from metro.robot.vision.segment import foreground, gray_of

    image, squares, _ = _front_lit_frame(dim_top=4.0)
    gray = gray_of(image, "front")
    options = SegmentOptions(lighting="front")

    def area():
        mask = foreground(gray, "front", options, image)
        found, spurious = _found(mask, squares)
        assert 6 in found and spurious == 0
        return int(np.count_nonzero(mask[190:270, 70:150]))

    assert area() == pytest.approx(3600, rel=0.01)
    monkeypatch.setattr(seg, "_half_step", lambda log_gray: np.zeros_like(log_gray))
    assert area() > 1.04 * 3600


def test_front_light_grows_a_faintly_coloured_wall_from_its_colour(monkeypatch):
    """A painted wall in its own shadow: as bright as the table (its value channel the table's),
    its chroma a few noise sigmas (16 % of its level: between the grown level and the seeds'),
    with a patch of stronger colour. Grown from the patch, most of its 60 x 60 px are found
    (3180); the twin, without the growth, a quarter (967)."""
    from metro.robot.vision import segment as seg
    from metro.robot.vision.segment import foreground, gray_of

    rng = np.random.default_rng(5)
    h, w = 240, 320
    light = 40.0 * 2.0 ** np.linspace(0.0, 1.0, w)[None, :] * np.ones((h, 1))
    frame = np.repeat(light[:, :, None], 3, axis=2)
    y, x = 90, 130
    wall = light[y : y + 60, x : x + 60]
    frame[y : y + 60, x : x + 60] = np.stack([wall, 0.84 * wall, 0.84 * wall], axis=2)  # BGR
    patch = wall[24:36, 24:36]
    frame[y + 24 : y + 36, x + 24 : x + 36] = np.stack([patch, 0.5 * patch, 0.5 * patch], axis=2)
    frame = cv2.GaussianBlur(frame, (0, 0), 0.7) + rng.normal(0.0, 2.0, frame.shape)
    image = np.clip(np.rint(frame), 0, 255).astype(np.uint8)
    gray = gray_of(image, "front")
    options = SegmentOptions(lighting="front")

    def found():
        return int(np.count_nonzero(foreground(gray, "front", options, image)[80:160, 120:200]))

    assert 2800 < found() <= 3700
    monkeypatch.setattr(seg, "CHROMA_LOW_FRACTION", np.float32(1.0))
    assert found() < 1500


# --- picks on rendered scenes ------------------------------------------------------------------

METAL = ("M6 nut", "M8 nut", "M12 nut", "M8 washer", "M12 washer", "M8x40 bolt", "M12x60 bolt")


def _scene(catalogue, names, seed, corners=False):
    rng = np.random.default_rng(seed)
    placed = []
    xs = [40.0, 120.0, 200.0, 280.0] if not corners else [22.0, 328.0]
    ys = [45.0, 112.0, 180.0] if not corners else [22.0, 203.0]
    slots = [(x, y) for y in ys for x in xs]
    for k, (x, y) in enumerate(slots):
        part = catalogue.by_name[names[k % len(names)]]
        jitter = rng.uniform(-4, 4, 2)
        placed.append((part, (x + jitter[0], y + jitter[1]), rng.uniform(-math.pi, math.pi)))
    return placed


def _match(results, placed):
    """Each result with the placed part nearest to it (distance, placed)."""
    out = []
    for r in results:
        d = [math.hypot(r.x_mm - c[0], r.y_mm - c[1]) for _, c, _ in placed]
        k = int(np.argmin(d))
        out.append((r, d[k], placed[k]))
    return out


def _yaw_error(r, part, theta):
    from metro.robot.vision.silhouette import symmetry_of

    n = symmetry_of(part)
    if n == 0:
        return 0.0
    period = 360.0 / n
    return (r.yaw_deg - math.degrees(theta) + period / 2) % period - period / 2


@pytest.mark.slow
def test_metal_parts_classified_and_located(cell, catalogue):
    view = camera_plane_view(cell.camera)
    locator = Locator(view, catalogue, PickOptions())
    placed = _scene(catalogue, METAL, seed=1)
    results, lighting = locate_parts(render(cell.camera, placed), locator)
    assert lighting == "back" and len(results) == len(placed)
    errors = []
    for r, d, (part, _, theta) in _match(results, placed):
        assert r.cls == part.name, r.reason
        errors.append(d)
        assert abs(_yaw_error(r, part, theta)) < 1.0
        for key, pct in r.deviation_pct.items():
            # a hole is measured from its pixels: 5 mm (20 px) holes come out ~1.4 % small here
            limit = 2.0 if key in ("hole_diameter", "inner_diameter") else 1.0
            assert abs(pct) < limit, (part.name, key, pct)
    assert max(errors) < 0.1


@pytest.mark.slow
def test_height_correction_twin(cell, catalogue):
    """At the plate's corners a 10.8 mm nut's centre is off by > 1 mm without the correction."""
    view = camera_plane_view(cell.camera)
    placed = _scene(catalogue, ("M12 nut",), seed=2, corners=True)
    image = render(cell.camera, placed)
    on = _match(locate_parts(image, Locator(view, catalogue, PickOptions()))[0], placed)
    off_locator = Locator(view, catalogue, PickOptions(height_correction=False))
    off = _match(locate_parts(image, off_locator)[0], placed)
    assert max(d for _, d, _ in on) < 0.1
    assert min(d for _, d, _ in off) > 1.0


@pytest.mark.slow
def test_a_2d_transform_cannot_correct_and_says_so(cell, catalogue, tmp_path):
    from metro.robot.transform import load_verified_transform
    from tests.robot.vision.scene import certified_transform

    vt = load_verified_transform(certified_transform(tmp_path, cell, "poly:3"))
    view = PlaneView.from_transform(vt)
    assert not view.has_camera
    placed = _scene(catalogue, ("M12 nut",), seed=3, corners=True)
    results, _ = locate_parts(render(cell.camera, placed), Locator(view, catalogue, PickOptions()))
    box = vt.document["validity_region"]["bounding_box"]
    lo, hi = np.array(box["min"]), np.array(box["max"])
    field = ((lo + hi) / 2, float(np.linalg.norm(hi - lo)))
    for _, d, (part, centre, _) in _match(results, placed):
        bound = view.parallax_bound_mm(np.array(centre), part.resting_height, field)
        assert d > 1.0 and d <= bound  # the error is there, and within the stated bound


def test_unknown_blobs_are_reported_with_the_reason(cell, catalogue):
    view = camera_plane_view(cell.camera)
    locator = Locator(view, catalogue, PickOptions())
    w, h = cell.camera.image_size
    image = np.full((h, w), 220, np.uint8)
    cv2.rectangle(image, (900, 500), (1000, 530), 30, -1)  # a bar no catalogue part is
    cv2.circle(image, (5, 300), 40, 30, -1)  # cut by the border
    results, _ = locate_parts(image, locator)
    reasons = sorted(r.reason for r in results)
    assert all(r.cls == "unknown" for r in results)
    assert any("cut by the image border" in s for s in reasons)
    assert any("matches no catalogue part" in s for s in reasons)


def test_back_lit_solids_are_unknown_not_guessed(cell, catalogue):
    """Under back light a red and a blue cube look the same: unknown, because colour decides."""
    view = camera_plane_view(cell.camera)
    placed = [(catalogue.by_name["red cube"], (175.0, 112.0), 0.2)]
    results, _ = locate_parts(render(cell.camera, placed), Locator(view, catalogue, PickOptions()))
    (r,) = results
    assert r.cls == "unknown" and "colour is not visible" in r.reason


def test_empty_scene_is_no_parts(cell, catalogue):
    view = camera_plane_view(cell.camera)
    w, h = cell.camera.image_size
    results, _ = locate_parts(
        np.full((h, w), 220, np.uint8), Locator(view, catalogue, PickOptions())
    )
    assert results == []


@pytest.mark.slow
@pytest.mark.parametrize("lighting", ["back", "diffuse", "ring", "raking", "point"])
def test_an_empty_rendered_table_is_no_parts_under_auto(cell, catalogue, lighting):
    from metro.sim.parts_scene import render_parts_scene

    view = camera_plane_view(cell.camera)
    scene = render_parts_scene(catalogue, 0, cell.camera, np.random.default_rng(5), lighting)
    results, used = locate_parts(scene.image, Locator(view, catalogue, PickOptions()))
    assert used == ("back" if lighting == "back" else "front")
    assert results == []


# --- two cameras -------------------------------------------------------------------------------


@pytest.mark.slow
def test_two_cameras_measure_the_height_and_the_3d_centre(catalogue):
    """Two DLT cameras 130 mm apart: matched by class and place, z measured, 3-D RMS < 0.3 mm."""
    from metro.robot.vision.stereo import centre_3d_height, match_views
    from metro.robot.vision.view import _dlt_to_plane
    from metro.sim.camera import SimCamera, look_at
    from metro.solvers.dlt import DLTCamera

    K = np.array([[2500.0, 0, 960], [0, 2500, 540], [0, 0, 1]])
    dist = np.array([-0.1, 0.02, 0, 0, 0])
    names = ["M12 nut", "M8 nut", "M12 washer", "M8x40 bolt", "M12x60 bolt", "M10 nut"]
    rng = np.random.default_rng(3)
    placed = [
        (catalogue.by_name[n], (60.0 + 50 * k, 80.0 + (k % 2) * 60), rng.uniform(-3, 3))
        for k, n in enumerate(names)
    ]

    def rms_3d(height_correction: bool) -> float:
        located, locators = [], []
        for eye in ([110.0, 112, 620], [240.0, 112, 620]):
            camera = SimCamera(K, dist, look_at(eye, [175.0, 112, 0]), (1920, 1080))
            dlt = DLTCamera.from_components(K, dist, camera.T_world_camera, (1920, 1080), "dlt")
            view = PlaneView(_dlt_to_plane(dlt), dlt.centre_mm, "dlt_camera", (1920, 1080))
            locator = Locator(view, catalogue, PickOptions(height_correction=height_correction))
            locators.append(locator)
            located.append(locate_parts(render(camera, placed), locator)[0])
        matches = match_views(located[0], located[1], *locators)
        errors = []
        for m in matches:
            part = located[0][m.index_a].part
            x, y = next(c for p, c, _ in placed if p is part)
            truth = np.array([x, y, centre_3d_height(part, 1.0)])
            errors.append(np.linalg.norm(m.xyz_mm - truth))
        return len(matches), math.sqrt(np.mean(np.square(errors)))

    n, rms = rms_3d(True)
    assert n == len(placed) and rms < 0.3
    # the twin: without the camera centres (height correction off) no height is measured and
    # each view's silhouette is not the footprint: most parts are not recognised, or their two
    # footprints (each off toward its own camera's side) do not match across the views
    n, _ = rms_3d(False)
    assert n < len(placed) / 2


def test_front_light_top_faces(catalogue):
    """Under front light a flat part may show only its top: the top face and its holes' tops."""
    nut = catalogue.by_name["M8 nut"]
    top = body_of(nut).top_faces()
    (piece,) = top.pieces
    assert len(piece) == 6 and np.all(piece[:, 2] == nut.thickness)
    ((bottom, upper),) = top.holes
    assert np.all(bottom[:, 2] == nut.thickness) and np.all(upper[:, 2] == nut.thickness)
    # seen from off-centre, the top alone is smaller than the silhouette (hull of foot and top)
    project = Projector(np.array([175.0, 112.0, 620.0]))
    full = silhouette(body_of(nut), (20.0, 20.0), 0.0, project)
    only_top = silhouette(top, (20.0, 20.0), 0.0, project)
    area = [region_of(list(s.pieces), powers=()).area for s in (full, only_top)]
    assert area[1] < area[0]


@pytest.mark.slow
def test_two_cameras_at_one_centre_do_not_claim_a_height(catalogue):
    """Two cameras at one place, turned 6 deg apart: a taller part is seen shifted alike in both,
    so its height cannot be measured. The catalogue height is kept and the match says so; the
    twin, the same two views 130 mm apart, measures every height."""
    from metro.robot.vision.stereo import MAX_SCALE_SIGMA, centre_3d_height, match_views
    from metro.robot.vision.view import _dlt_to_plane
    from metro.sim.camera import SimCamera, look_at
    from metro.solvers.dlt import DLTCamera

    K = np.array([[2500.0, 0, 960], [0, 2500, 540], [0, 0, 1]])
    dist = np.array([-0.1, 0.02, 0, 0, 0])
    placed = [
        (catalogue.by_name[n], xy, 0.3)
        for n, xy in (("M12 nut", (150.0, 100.0)), ("M8x40 bolt", (200.0, 130.0)))
    ]

    def matches(eyes, targets):
        located, locators = [], []
        for eye, target in zip(eyes, targets, strict=True):
            camera = SimCamera(K, dist, look_at(eye, target), (1920, 1080))
            dlt = DLTCamera.from_components(K, dist, camera.T_world_camera, (1920, 1080), "dlt")
            view = PlaneView(_dlt_to_plane(dlt), dlt.centre_mm, "dlt_camera", (1920, 1080))
            locator = Locator(view, catalogue, PickOptions())
            locators.append(locator)
            located.append(locate_parts(render(camera, placed), locator)[0])
        found = match_views(located[0], located[1], *locators)
        assert len(found) == len(placed)
        return [(m, located[0][m.index_a].part) for m in found]

    eye = [175.0, 112.0, 620.0]
    for m, part in matches([eye, eye], [[140.0, 112.0, 0.0], [210.0, 112.0, 0.0]]):
        assert not m.height_measured and m.height_scale == 1.0
        assert m.height_scale_sigma > MAX_SCALE_SIGMA
        x, y = next(c for p, c, _ in placed if p is part)
        truth = np.array([x, y, centre_3d_height(part, 1.0)])
        assert np.linalg.norm(m.xyz_mm - truth) < 0.05  # was 1 to 17 mm off
    for m, _ in matches([[110.0, 112, 620], [240.0, 112, 620]], [[175.0, 112, 0]] * 2):
        assert m.height_measured and m.height_scale_sigma < MAX_SCALE_SIGMA
        assert abs(m.height_scale - 1.0) < 0.05


def test_front_light_lit_walls(catalogue):
    """Front light: a nut's top face with any subset of the walls the camera sees (those facing
    the nadir), its hole through or only its top opening. The variants run from the top face
    alone to the whole silhouette; a wall facing away from the nadir is never one of them."""
    nut = catalogue.by_name["M8 nut"]
    nadir = np.array([175.0, 112.0])
    project = Projector(np.array([*nadir, 620.0]))
    pose = ((20.0, 20.0), 0.3)
    variants = body_of(nut).lit_walls(nadir, *pose)
    assert len(variants) == 2**3 * 2  # three of the hexagon's six walls face the nadir

    def area(body):
        return region_of(list(silhouette(body, *pose, project).pieces), powers=()).area

    areas = [area(b) for b in variants]
    full, top = area(body_of(nut)), area(body_of(nut).top_faces())
    assert min(areas) == pytest.approx(top, abs=1e-9)
    assert max(areas) == pytest.approx(full, rel=1e-9)  # all three walls: the silhouette
    assert all(top - 1e-9 <= a <= full + 1e-9 for a in areas)
    # the twin: seen from the other side of the part the other three walls are seen
    other = body_of(nut).lit_walls(np.array([-150.0, -60.0]), *pose)
    seen = {tuple(np.round(w[0], 6)) for b in variants for w in b.pieces[1:]}
    seen_other = {tuple(np.round(w[0], 6)) for b in other for w in b.pieces[1:]}
    assert len(seen) == len(seen_other) == 3 and not seen & seen_other
    # a washer's wall is a cylinder, not a few faces: no variants (its top face is tried)
    assert body_of(catalogue.by_name["M8 washer"]).lit_walls(nadir, *pose) == []


def test_front_lit_bolt_band(catalogue):
    """A front-lit bolt's lit band and head flats, seen from straight above (orthographic): the
    band is 2 r sin(half angle) wide and as long as the shank, the head's top flat af / sqrt 3
    wide (its three upper flats 2 af / sqrt 3), both as long as the head's height."""
    from metro.robot.vision.silhouette import bolt_lit_body

    bolt = catalogue.by_name["M10x50 bolt"]
    tilt = bolt.axis_tilt_rad
    for angle in (0.3, 1.0, math.pi / 2):
        for flats, head_width in ((1, 1.0), (3, 2.0)):
            band, head = silhouette(bolt_lit_body(bolt, angle, flats), (0.0, 0.0), 0.0, None).pieces
            assert np.ptp(band[:, 1]) == pytest.approx(bolt.shank_diameter * math.sin(angle))
            assert np.ptp(head[:, 1]) == pytest.approx(
                head_width * bolt.head_across_flats / math.sqrt(3)
            )
            # along the axis (x): the shank's length and the head's height, tilted
            assert band[:, 0].max() - band[:, 0].min() == pytest.approx(
                bolt.length * math.cos(tilt), abs=bolt.shank_diameter * math.sin(tilt)
            )
            assert head[:, 0].max() - head[:, 0].min() == pytest.approx(
                bolt.head_height * math.cos(tilt), abs=bolt.head_across_flats * math.sin(tilt)
            )
    # a lamp to one side: the band turned toward it by t spans r sin(t - a) .. r sin(t + a)
    r = bolt.shank_diameter / 2
    for turn in (-0.5, 0.3):
        band, _ = silhouette(bolt_lit_body(bolt, 0.4, 1, turn), (0.0, 0.0), 0.0, None).pieces
        assert band[:, 1].min() == pytest.approx(r * math.sin(turn - 0.4))
        assert band[:, 1].max() == pytest.approx(r * math.sin(turn + 0.4))
    # the top flat and the slanted one toward the lamp (+y for a turn > 0): 3 af / (2 sqrt 3)
    # wide, from the top flat's far end to the head's corner on the lamp's side (twin: the
    # other side's)
    big = bolt.head_across_flats / math.sqrt(3)
    for turn, (low, high) in ((0.3, (-big / 2, big)), (-0.3, (-big, big / 2))):
        _, head = silhouette(bolt_lit_body(bolt, 0.4, 2, turn), (0.0, 0.0), 0.0, None).pieces
        assert (head[:, 1].min(), head[:, 1].max()) == pytest.approx((low, high))
        assert head[:, 1].min() != pytest.approx(-high)
    # the band to the limb (locate._limb_body): from r cos(2 a) to r on the lamp's side
    from metro.robot.vision.locate import _limb_body

    for angle in (0.3, 0.9):
        band, _ = silhouette(_limb_body(bolt, angle, 1.0), (0.0, 0.0), 0.0, None).pieces
        assert (band[:, 1].min(), band[:, 1].max()) == pytest.approx((r * math.cos(2 * angle), r))
        band, _ = silhouette(_limb_body(bolt, angle, -1.0), (0.0, 0.0), 0.0, None).pieces
        assert (band[:, 1].min(), band[:, 1].max()) == pytest.approx((-r, -r * math.cos(2 * angle)))
    # the whole body's silhouette: the shank as wide as its diameter, the head as its corners
    shank, head = silhouette(body_of(bolt), (0.0, 0.0), 0.0, None).pieces
    assert np.ptp(shank[:, 1]) == pytest.approx(bolt.shank_diameter)
    assert np.ptp(head[:, 1]) == pytest.approx(2 * bolt.head_across_flats / math.sqrt(3))


def test_vertex_cut_is_the_blurred_corners_half_level():
    """A corner blurred by a Gaussian crosses half its step this far inside its apex, along
    its bisector (``vertex_cut``, in sigmas): checked against a finely rasterised corner
    blurred numerically, for a triangle's 60 degrees, a square's 90 and a hexagon's 120. The
    twin: at the sharp corner's apex itself the blurred level is its angle's share of the
    turn (1/6, 1/4, 1/3), not the half the threshold is at (the vertex is cut back)."""
    from metro.robot.vision.locate import vertex_cut

    step = 0.05  # sigmas per raster cell; the apex at the raster's centre, bisector along +x
    x = (np.arange(240) - 120) * step
    gx, gy = np.meshgrid(x, x)
    for angle in (60, 90, 120):
        half = math.radians(angle) / 2
        wedge = (np.abs(np.arctan2(gy, gx)) < half).astype(float)
        blurred = cv2.GaussianBlur(wedge, (0, 0), 1 / step, borderType=cv2.BORDER_CONSTANT)
        along = blurred[120, 120:]
        depth = np.interp(0.5, along, x[120:])  # the level rises along the bisector
        assert vertex_cut(angle) == pytest.approx(depth, abs=0.03)
        assert along[0] == pytest.approx(angle / 360, abs=0.01)
        assert abs(along[0] - 0.5) > 0.15
    assert vertex_cut(180) == 0.0


def test_rounded_support_cuts_each_vertex_by_its_blur():
    """A square's support function as a blurred, half-thresholded image shows it: at its
    corners' directions cut back by the 90 degree corner's cut (0.77 blur sigmas), and at
    psi off a corner by the tangent arc's ``r (cos psi / sin 45 - 1)``, ``r`` its radius
    ``cut sin 45 / (1 - sin 45)``. The twin: the sharp square's support is not cut."""
    from metro.robot.vision.locate import _rounded_support, vertex_cut
    from metro.robot.vision.shape import DIRECTIONS

    square = regular_polygon(4, 10.0 / math.sqrt(2))  # corners on the axes
    blur = 0.3
    sharp = region_of([square]).support()
    rounded = _rounded_support(square, np.zeros(2), blur)
    off = np.degrees(np.arctan2(DIRECTIONS[1], DIRECTIONS[0])) % 90
    off = np.minimum(off, 90 - off)  # the direction's angle from the nearest corner
    cut = vertex_cut(90) * blur
    radius = cut * math.sin(math.pi / 4) / (1 - math.sin(math.pi / 4))
    arc = off < 45
    expected = radius * (np.cos(np.radians(off)) / math.sin(math.pi / 4) - 1)
    # the arc is drawn with 8 chords: its support short by up to r (1 - cos(chord's half angle))
    chords = radius * (1 - math.cos(math.pi / 2 / 8 / 2))
    assert sharp[arc] - rounded[arc] == pytest.approx(expected[arc], abs=chords + 1e-9)
    corners = np.isclose(off, 0)
    assert (sharp - rounded)[corners] == pytest.approx([cut] * 4, abs=1e-9)
    assert np.all(rounded <= sharp + 1e-12)
    assert np.max(sharp - region_of([square]).support()) == 0.0
    assert not np.allclose(sharp[corners], rounded[corners], atol=0.1)


def test_camera_turn_is_the_lens_direction_in_the_shank_section():
    """A bolt 100 mm from the nadir with its axis across that direction: the lens is turned
    ``atan2(100, (H - z) cos(tilt))`` from its shank's top toward the nadir (the body's +y
    there for yaw 90 degrees, -y for -90: the twin's sign); along the direction, 0."""
    bolt = default_parts().by_name["M10x50 bolt"]
    locator = Locator.__new__(Locator)  # the method needs the camera centre alone
    locator.projector = Projector(np.array([175.0, 112.5, 620.0]))
    eye = locator.projector.centre_mm
    at = eye[:2] + [100.0, 0.0]
    expected = math.atan2(100.0, (eye[2] - bolt.resting_height / 2) * math.cos(bolt.axis_tilt_rad))
    assert locator._camera_turn(bolt, at, math.pi / 2) == pytest.approx(expected)
    assert locator._camera_turn(bolt, at, -math.pi / 2) == pytest.approx(-expected)
    assert locator._camera_turn(bolt, at, 0.0) == pytest.approx(0.0, abs=1e-12)


def test_a_bolt_lit_from_either_side_is_not_placed():
    """A bolt's band at its limb with the head's flats on that side, and its mirror image
    shifted across the axis, have the same outline for one band width (``cos^2 a = af / (4
    sqrt 3 r)``): fitted to that outline both sides fit, 4.6 mm apart, and the fit says so
    (``mirror_mm``: ``locate`` reports it ``ambiguous``, not a pose 4.6 mm off). The twins:
    bands narrower and wider than that fit one side only, at the true centre."""
    import types

    from metro.robot.vision.locate import _Fit, _limb_body
    from metro.robot.vision.shape import union_of_convex

    catalogue = default_parts()
    bolt = catalogue.by_name["M10x50 bolt"]
    view = types.SimpleNamespace(has_camera=False)  # orthographic: the footprint
    locator = Locator(view, catalogue, PickOptions(height_correction=False))
    r, big = bolt.shank_diameter / 2, bolt.head_across_flats / math.sqrt(3)
    same = math.acos(math.sqrt(big / (4 * r)))
    for angle, mirrored in ((same, True), (0.3, False), (1.2, False)):
        sil = silhouette(_limb_body(bolt, angle, 1.0), (100.0, 50.0), 0.4, None)
        obs = union_of_convex(list(sil.pieces))
        none = _Fit(bolt, None, 0.0, None, [], math.inf, "-")
        fit = locator._fit_lit_bolt(bolt, obs, 0.15, none)
        assert fit.score < 1.0
        if mirrored:
            # the mirror image shifted by r (1 + cos 2a) = the head's top flat's half width
            assert fit.mirror_mm == pytest.approx(big / 2, rel=0.02)
        else:
            assert fit.mirror_mm is None
            assert fit.centre == pytest.approx([100.0, 50.0], abs=0.01)


def test_a_lit_band_tapered_along_the_shank():
    """A band ``taper``ed: its half angle a - t / 2 at the shank's end, a + t / 2 at the head,
    so 2 r sin(a -+ t / 2) wide there (the twin: untapered, equal widths)."""
    from metro.robot.vision.silhouette import bolt_lit_body

    bolt = default_parts().by_name["M12x60 bolt"]
    r = bolt.shank_diameter / 2
    for taper in (0.1, -0.2, 0.0):
        band = bolt_lit_body(bolt, 0.5, 1, 0.2, taper).pieces[0]
        end, head = np.split(band, 2)
        assert np.ptp(end[:, 1]) == pytest.approx(2 * r * math.sin(0.5 - taper / 2) * math.cos(0.2))
        assert np.ptp(head[:, 1]) == pytest.approx(
            2 * r * math.sin(0.5 + taper / 2) * math.cos(0.2)
        )


@pytest.mark.slow
def test_a_bolts_band_tapered_along_its_shank_is_fitted(monkeypatch):
    """Under a ring light the band is wider at one end of some shanks (the specular highlight's
    strength changes along the shank with the half vector's component along the axis; on the
    ring tuning seeds an M10x50 and an M12x60 bolt, 6.4 and 8.6 sigma off the even bands): when
    no even band fits within half the acceptance, the best band is tried tapered
    (``BOLT_BAND_TAPERS``). An outline tapered by 0.1 rad either way is fitted within 1 sigma at
    its centre; the twin: with even bands only (and the lamp's band off) it is over the
    acceptance."""
    import types

    from metro.robot.vision import locate
    from metro.robot.vision.locate import ACCEPT_SIGMA, _Fit
    from metro.robot.vision.shape import union_of_convex
    from metro.robot.vision.silhouette import bolt_lit_body

    catalogue = default_parts()
    bolt = catalogue.by_name["M12x60 bolt"]
    view = types.SimpleNamespace(has_camera=False)  # orthographic: the footprint
    locator = Locator(view, catalogue, PickOptions(height_correction=False))
    none = _Fit(bolt, None, 0.0, None, [], math.inf, "-")
    for taper in (0.1, -0.1):
        sil = silhouette(bolt_lit_body(bolt, 0.55, 1, 0.0, taper), (100.0, 50.0), 0.4, None)
        obs = union_of_convex(list(sil.pieces))
        fit = locator._fit_lit_bolt(bolt, obs, 0.15, none)
        assert fit.score < 1.0
        assert fit.centre == pytest.approx([100.0, 50.0], abs=0.05)
        with monkeypatch.context() as m:
            # (the lamp's band off too: with its inset it fits this drawn outline, 2.8 sigma,
            # not the two ring-lit tuning bolts)
            m.setattr(locate, "BOLT_BAND_TAPERS", ())
            m.setattr(locate, "LAMP_TURNS", ())
            assert locator._fit_lit_bolt(bolt, obs, 0.15, none).score > ACCEPT_SIGMA


def test_the_unlit_half_tells_which_side_a_limb_bolt_is_lit_from():
    """The limb band and its mirror image have one outline, but each pose puts the shank's
    unlit half on its own side of the band: in a grey frame where the whole bolt is drawn
    (the table 60 grey levels with a noise of 2, the band 200, the rest of the bolt 5, as
    under the point lamp's ambient) ``Locator._lit_side`` keeps the pose whose unlit strip is
    dark, at the true centre. The twins: the same band on the table without its dark half
    (a synthetic band alone) stays ambiguous (None); the dark half drawn at the mirror pose
    keeps the mirror pose."""
    import types

    from metro.robot.vision.locate import _Fit, _limb_body
    from metro.robot.vision.shape import union_of_convex

    catalogue = default_parts()
    bolt = catalogue.by_name["M10x50 bolt"]
    px_per_mm = 4.0
    view = types.SimpleNamespace(has_camera=False, lookup=lambda px, size: px / px_per_mm)
    locator = Locator(view, catalogue, PickOptions(height_correction=False))
    r, big = bolt.shank_diameter / 2, bolt.head_across_flats / math.sqrt(3)
    angle = math.acos(math.sqrt(big / (4 * r)))  # the width whose mirror has the same outline
    band = silhouette(_limb_body(bolt, angle, 1.0), (100.0, 50.0), 0.4, None)
    none = _Fit(bolt, None, 0.0, None, [], math.inf, "-")
    fit = locator._fit_lit_bolt(bolt, union_of_convex(list(band.pieces)), 0.15, none)
    assert fit.mirror is not None
    true, mirror = sorted((fit, fit.mirror), key=lambda f: np.hypot(*(f.centre - [100, 50])))
    assert (
        np.hypot(*(true.centre - [100, 50])) < 0.05 < 2.0 < np.hypot(*(mirror.centre - true.centre))
    )

    def fill(image, pieces, level):
        for piece in pieces:
            cv2.fillPoly(image, [np.round(piece * px_per_mm * 16).astype(np.int32)], level, 8, 4)

    def frame(dark_at):
        rng = np.random.default_rng(7)
        gray = np.clip(rng.normal(60.0, 2.0, (400, 800)), 0, 255).astype(np.uint8)
        if dark_at is not None:
            whole = silhouette(locator.bodies[bolt.name], dark_at.centre, dark_at.theta, None)
            fill(gray, whole.pieces, 5)
        fill(gray, band.pieces, 200)
        mask = np.zeros_like(gray)
        fill(mask, band.pieces, 255)
        locator.frame_gray = gray
        return locator._lit_side(fit, find_blobs(mask)[0], mask)

    kept = frame(true)
    assert kept is not None and kept.mirror is None
    assert kept.centre == pytest.approx(true.centre)
    assert frame(None) is None
    assert frame(mirror).centre == pytest.approx(mirror.centre)


def test_a_lamp_lights_the_head_flats_its_band_angle_reaches():
    """One lamp to the side (``bolt_lamp_body``): the shank's band about the lamp's direction
    in its cross-section (``turn``) spans ``r sin(turn - a) .. r sin(turn + a)`` seen from
    above, and the head's flats lit are those whose normal (0, +-60 degrees) is within the
    same half angle ``a`` of the turn: the top flat alone, with the slanted flat toward the
    lamp, or the slanted flat alone (the lamp well to the side); none: the band alone, one
    piece. The twin: the lamp on the other side lights the other slanted flat."""
    from metro.robot.vision.silhouette import bolt_lamp_body, lamp_lit_flats

    bolt = default_parts().by_name["M10x50 bolt"]
    r, big = bolt.shank_diameter / 2, bolt.head_across_flats / math.sqrt(3)
    assert lamp_lit_flats(0.3, 0.0) == (0,)
    assert lamp_lit_flats(0.75, -0.6) == (0, 2)
    assert lamp_lit_flats(0.75, 0.6) == (0, 1)
    assert lamp_lit_flats(0.45, -0.9) == (2,)
    assert lamp_lit_flats(1.2, 0.0) == (0, 1, 2)
    for turn, half, (low, high) in (
        (-0.6, 0.75, (-big, big / 2)),  # the top flat and the -y one: to the -y corner
        (0.6, 0.75, (-big / 2, big)),
        (-0.9, 0.45, (-big, -big / 2)),  # the -y slanted flat alone
        (0.0, 0.3, (-big / 2, big / 2)),  # the top flat alone
    ):
        band, head = silhouette(bolt_lamp_body(bolt, half, turn), (0.0, 0.0), 0.0, None).pieces
        assert band[:, 1].min() == pytest.approx(r * math.sin(turn - half))
        assert band[:, 1].max() == pytest.approx(r * math.sin(turn + half))
        assert (head[:, 1].min(), head[:, 1].max()) == pytest.approx((low, high))
    _, head = silhouette(bolt_lamp_body(bolt, 0.45, 0.9), (0.0, 0.0), 0.0, None).pieces
    assert (head[:, 1].min(), head[:, 1].max()) == pytest.approx((big / 2, big))
    assert len(bolt_lamp_body(bolt, 0.2, 0.5).pieces) == 1  # 0.5 +- 0.2: no flat's normal


def test_a_bolt_lit_by_one_lamp_is_fitted_with_the_flats_it_lights():
    """A bolt lit from well to its -y side (the band turned 0.9 rad, half angle 0.45) shows its
    -y slanted head flat alone, and its outline lies inside the faces' edges (eroded by one
    edge sigma, 0.15 mm, as a threshold high on a face's blurred step puts it): fitted with the
    lamp's band (``Locator._fit_lamp_band``: the turn looked for, the flats it lights, the
    band's area the outline's plus the threshold's inset) it is within 1 sigma, at its pose to
    0.3 mm and 0.5 degrees. The twins: without the lamp's band (``LAMP_TURNS`` empty: the
    fixed bands, the limb band) it is thousands of sigmas off; with the band's area the
    outline's alone (``LAMP_INSETS`` 0) beyond the acceptance."""
    import types

    from metro.robot.vision import locate
    from metro.robot.vision.locate import ACCEPT_SIGMA, _Fit
    from metro.robot.vision.silhouette import bolt_lamp_body

    catalogue = default_parts()
    bolt = catalogue.by_name["M10x50 bolt"]
    view = types.SimpleNamespace(has_camera=False)  # orthographic: the footprint
    locator = Locator(view, catalogue, PickOptions(height_correction=False))
    centre, theta, sigma, scale = (60.0, 40.0), 0.4, 0.15, 20.0  # px per mm of the drawing
    image = np.zeros((2400, 2400), np.uint8)
    for piece in silhouette(bolt_lamp_body(bolt, 0.45, -0.9), centre, theta, None).pieces:
        hull = cv2.convexHull(piece.astype(np.float32)).reshape(-1, 2)
        cv2.fillPoly(image, [np.round(hull * scale * 16).astype(np.int32)], 255, cv2.LINE_8, 4)
    k = round(sigma * scale)
    image = cv2.erode(image, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1,) * 2))
    contours, _ = cv2.findContours(image, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    obs = region_of([contours[0].reshape(-1, 2) / scale], powers=())
    none = _Fit(bolt, None, 0.0, None, [], math.inf, "-")
    fit = locator._fit_lit_bolt(bolt, obs, sigma, none)
    assert fit.score < 1.0 and fit.mirror_mm is None
    assert fit.centre == pytest.approx(centre, abs=0.3)
    assert math.degrees(fit.theta - theta) == pytest.approx(0.0, abs=0.5)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(locate, "LAMP_TURNS", ())
        assert locator._fit_lit_bolt(bolt, obs, sigma, none).score > 100 * ACCEPT_SIGMA
    with pytest.MonkeyPatch.context() as m:
        m.setattr(locate, "LAMP_INSETS", (0.0,))
        assert locator._fit_lit_bolt(bolt, obs, sigma, none).score > ACCEPT_SIGMA


def test_set_aside_regions_take_the_place_of_unrecognised_blobs_only():
    """``locate._with_set_aside`` on a stub locator (a blob is recognised when its area is a
    recognised square's): the recognised square A keeps its blob and the region set aside beside
    it (its own unlit side, C) is not added; an unrecognised fragment B is located again with
    the shadowed piece set aside beside it (D: one blob, B and D); a region set aside on its
    own is added when at least half the least part (E), not when smaller (F). Twin: the same
    with nothing recognised: A is located again with C."""
    from types import SimpleNamespace

    from metro.robot.vision import locate as lc

    def box(m, u0, v0, u1, v1):
        m[v0:v1, u0:u1] = 255

    mask = np.zeros((200, 300), np.uint8)
    box(mask, 20, 20, 60, 60)  # A
    box(mask, 120, 20, 130, 50)  # B
    more = mask.copy()
    box(more, 60, 20, 75, 60)  # C, beside A
    box(more, 120, 50, 130, 90)  # D, B's shadowed piece
    box(more, 200, 100, 230, 130)  # E, alone, 900 px
    box(more, 250, 20, 256, 26)  # F, alone, 36 px

    def stub(recognised):
        def locate(blob, outer_mm, holes_mm, image, edges_px, mask, colour_image):
            area = float(
                (
                    mask[
                        blob.outer[:, 1].min() : blob.outer[:, 1].max() + 1,
                        blob.outer[:, 0].min() : blob.outer[:, 0].max() + 1,
                    ]
                    > 0
                ).sum()
            )
            cls = "square" if recognised(area) else "unknown"
            return SimpleNamespace(cls=cls, region_mm=SimpleNamespace(area=area))

        view = SimpleNamespace(lookup=lambda points, size: np.asarray(points, float))
        return SimpleNamespace(view=view, locate=locate, nominal_area={"least": 200.0})

    def areas(recognised):
        locator = stub(recognised)
        found = lc._locate_blobs(find_blobs(mask), mask, locator, mask, None)
        out = lc._with_set_aside(found, mask, more, mask, locator, None)
        return sorted((p.cls, p.region_mm.area) for _, p in out)

    assert areas(lambda a: a == 1600) == [
        ("square", 1600.0),
        ("unknown", 700.0),
        ("unknown", 900.0),
    ]
    assert areas(lambda a: False) == [("unknown", 700.0), ("unknown", 900.0), ("unknown", 2200.0)]


def _sphere_cap(radius, centre, lamp, beyond=0.4, n=72):
    """A sphere's lit cap seen from above: its disc's half toward the ``lamp`` direction (rad)
    and, beyond the terminator, a half ellipse of ``beyond`` times the radius (n, 2) mm."""
    u = np.array([math.cos(lamp), math.sin(lamp)])
    v = np.array([-u[1], u[0]])
    phi = 2 * np.pi * np.arange(n) / n - np.pi / 2
    along = np.where(np.cos(phi) >= 0, 1.0, beyond) * np.cos(phi)
    return np.asarray(centre) + radius * (along[:, None] * u + np.sin(phi)[:, None] * v)


def test_a_front_lit_sphere_is_fitted_by_its_lit_cap():
    """Under a lamp to one side a sphere's far side is lit by the ambient alone, darker than
    the table, and not found (on the raking tuning frames 2-20 % of its pixels): the outline is
    its limb on the lamp's side and the terminator inside the disc beyond. ``_fit_lit_cap``
    fits the limb where it is seen: a cap (the disc's half toward the lamp and half an ellipse
    of 0.4 its radius beyond, its outline 0.1 mm grown, the lit edge's offset) at its centre to
    0.1 mm (the directions just past the terminator's ends, within ``SPHERE_UNLIT_SIGMA``, are a
    little inside the limb: 0.07 mm here), within the acceptance, its size not measured.
    Twins: the whole disc's fit (``_fit``, the old model) is beyond the acceptance; the cap of a
    disc 10 % smaller is beyond it; a disc cut on two sides (no one unlit side) is not fitted."""
    import types

    from metro.robot.vision.locate import ACCEPT_SIGMA, _Fit

    catalogue = default_parts()
    sphere = catalogue.by_name["red sphere"]
    view = types.SimpleNamespace(has_camera=False)  # orthographic: the footprint
    locator = Locator(view, catalogue, PickOptions(height_correction=False))
    locator.lit_from_front = True
    r, sigma = sphere.size / 2, 0.15
    none = _Fit(sphere, None, 0.0, None, [], math.inf, "-")
    cap = region_of([_sphere_cap(r + 0.1, (100.0, 50.0), 0.7)], powers=())
    fit = locator._fit_lit_cap(sphere, cap, sigma, none)
    assert fit.cap and fit.score < 1.0
    assert fit.centre == pytest.approx([100.0, 50.0], abs=0.1)
    assert locator._sizes(fit, cap, []) == ({}, {})
    assert locator._fit(sphere, cap, [], sigma).score > ACCEPT_SIGMA  # the whole disc
    small = region_of([_sphere_cap(0.9 * r, (100.0, 50.0), 0.7)], powers=())
    assert locator._fit_lit_cap(sphere, small, sigma, none).score > ACCEPT_SIGMA
    disc = _sphere_cap(r, (100.0, 50.0), 0.7, beyond=1.0)
    band = region_of([disc[np.abs((disc - [100.0, 50.0]) @ [0.0, 1.0]) <= 0.6 * r]], powers=())
    assert locator._fit_lit_cap(sphere, band, sigma, none) is none


def test_a_front_lit_spheres_gap_off_its_centre_is_not_a_hole():
    """A sphere has no hole, but its dim side's ragged edge may enclose the table: on the raking
    tuning frames four spheres' blobs held 1-2 holes of 2-7 mm2, 0.8-1.0 of the radius from the
    centre. ``_fit_lit_cap`` takes a hole beyond ``SPHERE_GAP_OFF`` of the radius from the
    fitted centre for such a gap (a 4 mm2 gap at 0.8 r: fitted at the centre to 0.1 mm), and
    ``_areas_possible`` makes the sphere a candidate under front light whatever the holes.
    Twins: the same gap at the centre (a washer's hole is there) is not fitted; under back light
    the sphere is no candidate for a blob with a hole."""
    import types

    from metro.robot.vision.locate import _Fit

    catalogue = default_parts()
    sphere = catalogue.by_name["red sphere"]
    view = types.SimpleNamespace(has_camera=False)  # orthographic: the footprint
    locator = Locator(view, catalogue, PickOptions(height_correction=False))
    r, sigma = sphere.size / 2, 0.15
    none = _Fit(sphere, None, 0.0, None, [], math.inf, "-")
    cap = region_of([_sphere_cap(r + 0.1, (100.0, 50.0), 0.7)], powers=())

    def gap(at):
        return region_of([regular_polygon(12, 1.15) + at], powers=())

    away = np.array([100.0, 50.0]) - 0.8 * r * np.array([math.cos(0.7), math.sin(0.7)])
    fit = locator._fit_lit_cap(sphere, cap, sigma, none, [gap(away)])
    assert fit.cap and fit.score < 1.0
    assert fit.centre == pytest.approx([100.0, 50.0], abs=0.1)
    assert locator._fit_lit_cap(sphere, cap, sigma, none, [gap([100.0, 50.0])]) is none
    first = [parts[0].name for parts in locator.shapes.values()]
    disc = region_of([_sphere_cap(r, (100.0, 50.0), 0.7, beyond=1.0)], powers=())
    for front in (True, False):
        locator.lit_from_front = front
        for holes, expected in ((0, True), (1, front)):
            possible = locator._areas_possible(disc, sigma, holes).tolist()
            assert dict(zip(first, possible, strict=True))["red sphere"] is expected


def test_two_blobs_bridged_are_their_union():
    """Two blobs joined as one (``locate._bridged``, a bolt cut in two by its head's shadow):
    the bridge is traversed both ways, so the joined outline's area and its pixels counted
    (Pick's theorem) are the two blobs' sums, and its centroid their area-weighted mean. The
    twin: the gap between them filled (one blob) counts the gap's pixels too."""
    from metro.robot.vision import locate

    mask = np.zeros((60, 90), np.uint8)
    mask[10:30, 5:40] = 255
    mask[15:22, 46:80] = 255
    a, b = find_blobs(mask)
    traced = []
    for blob in (a, b):
        edges = [blob.outer.astype(np.float64)]
        traced.append((edges, edges))  # the plane's "mm" as the pixels: the map is not tested
    d = np.hypot(*(a.outer[:, None, :] - b.outer[None, :, :]).transpose(2, 0, 1))
    ia, jb = np.unravel_index(int(np.argmin(d)), d.shape)
    blob, outer_mm, holes_mm, edges_px = locate._bridged(a, b, *traced, int(ia), int(jb))
    counted = [locate._counted_area(x.outer, False) for x in (a, b)]
    assert locate._counted_area(blob.outer, False) == pytest.approx(sum(counted))
    assert int(np.count_nonzero(mask)) == pytest.approx(sum(counted))
    areas = [region_of([x.outer.astype(np.float64)], powers=()) for x in (a, b)]
    union = region_of([outer_mm], powers=())
    assert union.area == pytest.approx(areas[0].area + areas[1].area)
    mean = (areas[0].area * areas[0].centroid + areas[1].area * areas[1].centroid) / union.area
    assert np.allclose(union.centroid, mean)
    assert holes_mm == [] and len(edges_px) == 1
    mask[15:22, 40:46] = 255  # the two joined by filling the gap between them
    (closed,) = find_blobs(mask)
    assert locate._counted_area(closed.outer, False) == sum(counted) + 42
