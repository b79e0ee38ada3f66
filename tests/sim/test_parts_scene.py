"""The simulated parts scene (issue 11 section 3): its truth checked against geometry built
here from the catalogue alone, its images, determinism, placement.

The independent check: each part's silhouette is rebuilt in this file from the catalogue's
dimensions and the truth's pose (its convex pieces' outlines projected with ``SimCamera.project``,
their convex hulls rasterised; a hole's light where its projected top and bottom openings
overlap), never from the renderer's geometry, and compared with the rendered truth mask, area and
centroid. Its twins: the same check with a yaw 20 degrees off, or a bolt turned end for end,
fails.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from metro.errors import InputError
from metro.robot.parts import default_parts
from metro.sim.parts_scene import FRONT_LIGHTINGS, LIGHTINGS, demo_camera, render_parts_scene

CAT = default_parts()
# Edge pixels are sampled 4 x 4 rays: a pixel's coverage is off by at most 1/32 on average and
# the errors of a silhouette's ~1000 edge pixels largely cancel; the polygon geometry (circles
# outlined with 720 points) is exact to 1e-5. Seen: area within 2.2e-4, centroid within 0.011 px.
TOL_AREA_REL = 1e-3
TOL_CENTROID_PX = 0.02
# Masks thresholded at half coverage differ only in edge pixels near half: IoU of a 30 px wide
# shank is then > 0.99; 20 degrees of yaw or a bolt turned end for end cost over 10 %.
MIN_IOU = 0.99


@pytest.fixture(scope="module")
def camera():
    return demo_camera()


@pytest.fixture(scope="module")
def mixed(camera):
    names = [
        "M8 washer",
        "M12 washer",
        "M8 nut",
        "M12 nut",
        "M8x40 bolt",
        "M12x60 bolt",
        "red cube",
        "blue hexagonal prism",
        "green triangular prism",
        "yellow sphere",
    ]
    return render_parts_scene(CAT, names, camera, np.random.default_rng(11), "back")


def _circle(d, n=720):
    a = 2 * np.pi * np.arange(n) / n
    return d / 2 * np.column_stack([np.cos(a), np.sin(a)])


def _regular(n, circumradius, phase=0.0):
    a = phase + 2 * np.pi * np.arange(n) / n
    return circumradius * np.column_stack([np.cos(a), np.sin(a)])


def _outline(part):
    """The footprint outline (k, 2) in the part frame (x along the yaw) and its holes."""
    if part.kind == "washer":
        return _circle(part.outer_diameter), [_circle(part.inner_diameter)]
    if part.kind == "nut":
        return _regular(6, part.across_flats / math.sqrt(3)), [_circle(part.hole_diameter)]
    shape = {
        "cube": lambda s: _regular(4, s / math.sqrt(2), math.pi / 4),
        "hex_prism": lambda s: _regular(6, s / math.sqrt(3)),
        "tri_prism": lambda s: _regular(3, s / math.sqrt(3)),
    }[part.shape]
    return shape(part.size), []


def _world(pose_xy, yaw_deg, outline, z):
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    xy = outline @ np.array([[c, s], [-s, c]]) + pose_xy
    return np.column_stack([xy, np.full(len(xy), z)])


def _raster(polygons, shape, holes=()):
    """A mask of the union of ``polygons`` minus ``holes`` (float px outlines), rasterised 8 x
    8 per pixel and thresholded at half (``fillPoly`` alone grows a polygon by ~0.5 px)."""
    allpts = np.vstack(list(polygons))
    u0, v0 = np.floor(allpts.min(axis=0)).astype(int) - 2
    u1, v1 = np.ceil(allpts.max(axis=0)).astype(int) + 3
    sub = 8
    fine = np.zeros(((v1 - v0) * sub, (u1 - u0) * sub), np.uint8)

    def fill(poly, value):
        pts = ((poly - [u0, v0] + 0.5) * sub - 0.5) * 16
        cv2.fillPoly(fine, [np.round(pts).astype(np.int32)], value, shift=4)

    for poly in polygons:
        fill(poly, 255)
    for poly in holes:
        fill(poly, 0)
    cover = cv2.resize(fine, (u1 - u0, v1 - v0), interpolation=cv2.INTER_AREA)
    mask = np.zeros(shape, bool)
    mask[v0:v1, u0:u1] = cover >= 128
    return mask


def _hull_mask(camera, pieces_world, shape):
    """Union of the convex hulls of projected 3-D point sets."""
    hulls = [
        cv2.convexHull(camera.project(p).astype(np.float32)).reshape(-1, 2) for p in pieces_world
    ]
    return _raster(hulls, shape)


def _analytic(camera, truth, yaw_offset_deg=0.0):
    """Area (px), centroid (px) and a rasterised mask of a prism part's silhouette, from the
    catalogue and the truth pose: hull(top, bottom) minus overlap of the holes' openings."""
    part = CAT.by_name[truth.name]
    height = part.resting_height
    yaw = (truth.yaw_deg or 0.0) + yaw_offset_deg
    outline, holes = _outline(part)
    solid = np.vstack(
        [_world(truth.centre_mm, yaw, outline, 0.0), _world(truth.centre_mm, yaw, outline, height)]
    )
    hull = cv2.convexHull(camera.project(solid).astype(np.float32))
    m = cv2.moments(hull)
    area, mx, my = m["m00"], m["m10"], m["m01"]
    lights = []
    for hole in holes:
        top = cv2.convexHull(
            camera.project(_world(truth.centre_mm, yaw, hole, height)).astype(np.float32)
        )
        bottom = cv2.convexHull(
            camera.project(_world(truth.centre_mm, yaw, hole, 0.0)).astype(np.float32)
        )
        _, through = cv2.intersectConvexConvex(top, bottom)
        h = cv2.moments(through)
        area, mx, my = area - h["m00"], mx - h["m10"], my - h["m01"]
        lights.append(through.reshape(-1, 2))
    mask = _raster([hull.reshape(-1, 2)], camera.image_size[::-1], lights)
    return area, np.array([mx / area, my / area]), mask


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_truth_matches_silhouettes_built_from_the_catalogue(mixed, camera):
    checked = 0
    for k, truth in enumerate(mixed.truth):
        if truth.kind not in ("washer", "nut") and CAT.by_name[truth.name].kind != "solid":
            continue
        if getattr(CAT.by_name[truth.name], "shape", "") == "sphere":
            continue
        area, centroid, mask = _analytic(camera, truth)
        assert truth.area_px == pytest.approx(area, rel=TOL_AREA_REL), truth.name
        np.testing.assert_allclose(truth.px, centroid, atol=TOL_CENTROID_PX, err_msg=truth.name)
        assert _iou(mixed.labels == k + 1, mask) > MIN_IOU, truth.name
        checked += 1
    assert checked == 7


def test_wrong_yaw_twin_is_caught(mixed, camera):
    """The same check with the truth's yaw 20 degrees off fails for every polygon."""
    for k, truth in enumerate(mixed.truth):
        if truth.yaw_deg is None or truth.kind in ("bolt",):
            continue
        _, _, mask = _analytic(camera, truth, yaw_offset_deg=20.0)
        assert _iou(mixed.labels == k + 1, mask) < MIN_IOU, truth.name


def _bolt_pieces(truth, part, flip=False):
    """Shank and head of a resting bolt as 3-D point sets, from the catalogue and the truth."""
    t = math.radians(truth.tilt_deg)
    yaw = math.radians(truth.yaw_deg + (180.0 if flip else 0.0))
    axis = np.array([math.cos(t) * math.cos(yaw), math.cos(t) * math.sin(yaw), math.sin(t)])
    up = np.array([-math.sin(t) * math.cos(yaw), -math.sin(t) * math.sin(yaw), math.cos(t)])
    side = np.cross(axis, up)
    r = part.shank_diameter / 2
    start = np.array([*truth.centre_mm, 0.0]) - part.total_length / 2 * math.cos(t) * np.array(
        [math.cos(yaw), math.sin(yaw), 0.0]
    )
    start[2] = r * math.cos(t)

    def ring(profile, a):
        return start + a * axis + profile[:, :1] * up + profile[:, 1:] * side

    circle = _circle(part.shank_diameter)
    hexagon = _regular(6, part.head_across_flats / math.sqrt(3), math.pi / 2)
    shank = np.vstack([ring(circle, 0.0), ring(circle, part.length)])
    head = np.vstack([ring(hexagon, part.length), ring(hexagon, part.total_length)])
    return [shank, head], start


def test_bolt_truth_and_its_head_side_twin(mixed, camera):
    bolts = [(k, t) for k, t in enumerate(mixed.truth) if t.kind == "bolt"]
    assert len(bolts) == 2
    for k, truth in bolts:
        part = CAT.by_name[truth.name]
        assert truth.tilt_deg == pytest.approx(
            math.degrees(
                math.atan((part.head_across_flats - part.shank_diameter) / 2 / part.length)
            )
        )
        pieces, start = _bolt_pieces(truth, part)
        assert min(p[:, 2].min() for p in pieces) == pytest.approx(0.0, abs=1e-3)  # on the plane
        rendered = mixed.labels == k + 1
        mask = _hull_mask(camera, pieces, rendered.shape)
        assert _iou(rendered, mask) > MIN_IOU, truth.name
        flipped, _ = _bolt_pieces(truth, part, flip=True)
        assert _iou(rendered, _hull_mask(camera, flipped, rendered.shape)) < 0.9


def test_back_light_image_and_holes(mixed):
    img = mixed.image
    assert img.shape == (1080, 1920, 3) and img.dtype == np.uint8
    grey = img.mean(axis=2)
    background = mixed.labels == 0
    assert np.median(grey[background]) > 200
    inner = cv2.erode((mixed.labels > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert np.median(grey[inner]) < 40
    # light passes through a washer's hole: its centre, seen at mid-height, is bright
    for truth in mixed.truth:
        if truth.kind == "washer":
            u, v = np.round(truth.px).astype(int)
            assert mixed.labels[v, u] == 0 and grey[v, u] > 180


def test_no_two_silhouettes_touch(mixed):
    grown = np.ones((7, 7), np.uint8)  # 3 px clearance
    for k in range(len(mixed.truth)):
        own = (mixed.labels == k + 1).astype(np.uint8)
        near = cv2.dilate(own, grown) > 0
        others = (mixed.labels > 0) & (mixed.labels != k + 1)
        assert not np.any(near & others)


@pytest.mark.slow
def test_same_seed_same_scene_other_seed_other(camera):
    a = render_parts_scene(CAT, 4, camera, np.random.default_rng(5), "back")
    b = render_parts_scene(CAT, 4, camera, np.random.default_rng(5), "back")
    c = render_parts_scene(CAT, 4, camera, np.random.default_rng(6), "back")
    assert np.array_equal(a.image, b.image)
    assert [t.name for t in a.truth] == [t.name for t in b.truth]
    assert all(np.array_equal(x.px, y.px) for x, y in zip(a.truth, b.truth, strict=True))
    assert not np.array_equal(a.image, c.image)


@pytest.mark.slow
@pytest.mark.parametrize("lighting", FRONT_LIGHTINGS)
def test_front_light_paints_colours(lighting, camera):
    scene = render_parts_scene(
        CAT,
        ["red cube", "blue hexagonal prism", "M10 nut"],
        camera,
        np.random.default_rng(3),
        lighting,
    )
    hsv = cv2.cvtColor(scene.image, cv2.COLOR_BGR2HSV_FULL).astype(float)
    for k, truth in enumerate(scene.truth):
        own = cv2.erode((scene.labels == k + 1).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        h = hsv[..., 0][own] * 360 / 256
        s = hsv[..., 1][own] / 255
        v = hsv[..., 2][own] / 255
        if truth.colour is None:
            assert np.median(s) < 0.15  # metal is grey
            continue
        inside = CAT.colours[truth.colour].contains(h, s, v)
        assert inside.mean() > 0.5, (lighting, truth.name, inside.mean())


@pytest.mark.slow
def test_plate_truth_lists_its_holes_and_light_passes_them(camera):
    scene = render_parts_scene(CAT, ["hole plate"], camera, np.random.default_rng(8), "back")
    (truth,) = scene.truth
    assert [h.shape for h in truth.holes] == ["circle", "triangle", "square"]
    grey = scene.image.mean(axis=2)
    plate = CAT.by_name["hole plate"]
    for hole in truth.holes:
        u, v = np.round(camera.project([[*hole.centre_mm, plate.thickness / 2]])[0]).astype(int)
        assert grey[v, u] > 180 and scene.labels[v, u] == 0
    # holes in a row along the plate's yaw, the first at its start
    d = truth.holes[-1].centre_mm - truth.holes[0].centre_mm
    assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(truth.yaw_deg, abs=1e-9)


def test_bad_requests_are_refused(camera):
    with pytest.raises(InputError, match="lighting 'dark' is not one of back, diffuse"):
        render_parts_scene(CAT, 1, camera, np.random.default_rng(0), "dark")
    with pytest.raises(InputError, match="cannot place 3 parts without overlap"):
        render_parts_scene(
            CAT,
            ["M12 washer"] * 3,
            camera,
            np.random.default_rng(0),
            region_mm=(100, 100, 150, 140),
        )
    with pytest.raises(InputError, match="part 'hole plate' does not fit in the region"):
        render_parts_scene(
            CAT, ["hole plate"], camera, np.random.default_rng(0), region_mm=(0, 0, 100, 100)
        )
    with pytest.raises(InputError, match="no part named 'M7 nut'"):
        render_parts_scene(CAT, ["M7 nut"], camera, np.random.default_rng(0), "back")
    assert LIGHTINGS == ("back", *FRONT_LIGHTINGS)


def test_sphere_silhouette_is_its_tangent_cone(mixed, camera):
    """A sphere's outline is the circle where the cone from the camera centre touches it."""
    ((k, truth),) = [(k, t) for k, t in enumerate(mixed.truth) if t.name == "yellow sphere"]
    r = CAT.by_name[truth.name].size / 2
    centre = np.array([*truth.centre_mm, r])
    eye = np.asarray(camera.T_world_camera.translation)
    axis = centre - eye
    dist = np.linalg.norm(axis)
    axis /= dist
    ring_centre = centre - axis * r * r / dist
    ring_radius = r * math.sqrt(1 - (r / dist) ** 2)
    e1 = np.cross(axis, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    a = 2 * np.pi * np.arange(720) / 720
    rim = ring_centre + ring_radius * (np.outer(np.cos(a), e1) + np.outer(np.sin(a), e2))
    outline = camera.project(rim).astype(np.float32)
    m = cv2.moments(outline)
    assert truth.area_px == pytest.approx(m["m00"], rel=TOL_AREA_REL)
    np.testing.assert_allclose(
        truth.px, [m["m10"] / m["m00"], m["m01"] / m["m00"]], atol=TOL_CENTROID_PX
    )
    assert _iou(mixed.labels == k + 1, _raster([outline], mixed.labels.shape)) > MIN_IOU


@pytest.mark.slow
def test_the_same_seed_places_the_same_parts_under_every_light(camera):
    """The lighting study compares like with like: one seed, one placement, five lights."""
    scenes = [
        render_parts_scene(CAT, 3, camera, np.random.default_rng(21), light) for light in LIGHTINGS
    ]
    for scene in scenes[1:]:
        for a, b in zip(scenes[0].truth, scene.truth, strict=True):
            assert a.name == b.name
            np.testing.assert_array_equal(a.centre_mm, b.centre_mm)
            np.testing.assert_array_equal(a.px, b.px)
        assert np.array_equal(scene.labels, scenes[0].labels)


@pytest.mark.slow
def test_two_cameras_see_one_placement(camera):
    """The stereo cell's two cameras: the same parts at the same 3-D poses, each camera's own
    silhouettes, each matching its own projection of the catalogue geometry."""
    from metro.sim.parts_scene import render_stereo_parts_scene
    from metro.sim.stereo_cell import stereo_cameras

    cameras = stereo_cameras()
    names = ["M10 nut", "red cube", "green triangular prism"]
    scenes = render_stereo_parts_scene(CAT, names, cameras, np.random.default_rng(4), "diffuse")
    assert [s.image.shape for s in scenes] == [(1080, 1920, 3), (720, 1280, 3)]
    left, right = scenes
    for a, b in zip(left.truth, right.truth, strict=True):
        assert a.name == b.name and a.yaw_deg == b.yaw_deg
        np.testing.assert_array_equal(a.centre_3d_mm, b.centre_3d_mm)
        assert a.centre_3d_mm[2] == pytest.approx(CAT.by_name[a.name].resting_height / 2)
    for scene, cam in zip(scenes, cameras, strict=True):
        for k, truth in enumerate(scene.truth):
            area, centroid, mask = _analytic(cam, truth)
            assert truth.area_px == pytest.approx(area, rel=TOL_AREA_REL), (cam.name, truth.name)
            np.testing.assert_allclose(truth.px, centroid, atol=TOL_CENTROID_PX)
            assert _iou(scene.labels == k + 1, mask) > MIN_IOU


def test_parts_at_given_poses(camera):
    """A part can be put where a test needs it (e.g. at the plate's edge): its truth is that
    pose, the yaw reduced by the part's symmetry; a pose that overlaps or leaves the image is
    refused."""
    scene = render_parts_scene(
        CAT,
        [("M10x50 bolt", 30.0, 20.0, 200.0), ("M8 nut", 330.0, 205.0, 95.0), "red cube"],
        camera,
        np.random.default_rng(2),
    )
    bolt, nut, cube = scene.truth
    np.testing.assert_array_equal(bolt.centre_mm, [30.0, 20.0])
    assert bolt.yaw_deg == pytest.approx(-160.0)
    np.testing.assert_array_equal(nut.centre_mm, [330.0, 205.0])
    assert nut.yaw_deg == pytest.approx(-25.0)  # 95 - 120: hexagons repeat every 60 degrees
    assert cube.name == "red cube"
    rows = scene.truth_records()
    assert rows[0]["class"] == "M10x50 bolt" and rows[0]["x_mm"] == 30.0
    assert rows[0]["yaw_deg"] == pytest.approx(-160.0) and rows[1]["colour"] is None
    assert rows[2]["colour"] == "red" and rows[2]["z_mm"] == pytest.approx(12.5)
    with pytest.raises(InputError, match=r"part 'M8 nut' at \(35.0, 20.0, 0.0\) comes within 3 px"):
        render_parts_scene(
            CAT,
            [("M10x50 bolt", 30.0, 20.0, 0.0), ("M8 nut", 35.0, 20.0, 0.0)],
            camera,
            np.random.default_rng(2),
        )
    with pytest.raises(InputError, match="is not wholly inside the image"):
        render_parts_scene(CAT, [("M8 nut", -400.0, 0.0, 0.0)], camera, np.random.default_rng(2))


def test_camera_rays_are_the_cameras_own(camera):
    """A ray through a pixel, cut by planes at several heights, projects back onto that pixel
    with SimCamera.project (the forward model): the inverted distortion is exact to 1e-3 px."""
    from metro.sim.parts_scene import camera_rays

    rng = np.random.default_rng(0)
    u = rng.uniform(-0.5, 1919.5, 2000)
    v = rng.uniform(-0.5, 1079.5, 2000)
    origin, dirs = camera_rays(camera, u, v)
    for z in (0.0, 12.5, 60.0):
        points = origin + ((z - origin[2]) / dirs[:, 2])[:, None] * dirs
        np.testing.assert_allclose(camera.project(points), np.column_stack([u, v]), atol=1e-3)


@pytest.mark.slow
def test_one_placement_under_two_lights_shares_its_ray_casts(camera, monkeypatch):
    """``render_lit_scenes``: the back-lit scene is ``render_parts_scene``'s for the same seed,
    the diffuse one the same placement, painted; the edge rays cast once serve both lightings
    to the bit (the twin: each lighting casting its own gives the same images)."""
    import metro.sim.parts_scene as ps

    names = ["M8 nut", "red cube", "blue triangular prism", "yellow sphere"]
    back, front = ps.render_lit_scenes(CAT, names, camera, np.random.default_rng(31))
    alone = render_parts_scene(CAT, names, camera, np.random.default_rng(31), "back")
    assert (back.lighting, front.lighting) == ("back", "diffuse")
    assert np.array_equal(back.image, alone.image)
    assert np.array_equal(back.labels, front.labels)
    for a, b in zip(back.truth, front.truth, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(a.centre_mm, b.centre_mm)
    hsv = cv2.cvtColor(np.ascontiguousarray(front.image), cv2.COLOR_BGR2HSV_FULL)
    for k, t in enumerate(front.truth):
        inside = cv2.erode((front.labels == k + 1).astype(np.uint8), np.ones((7, 7), np.uint8))
        h, s, v = (hsv[..., i][inside > 0] / np.array([256 / 360, 255, 255])[i] for i in range(3))
        if t.colour is None:
            assert np.median(s) < 0.2, t.name  # metal: grey
        else:
            assert CAT.colours[t.colour].contains(h, s, v).mean() > 0.95, t.name

    render = ps._render
    monkeypatch.setattr(ps, "_render", lambda *a: render(*a[:8], None))
    back2, front2 = ps.render_lit_scenes(CAT, names, camera, np.random.default_rng(31))
    assert np.array_equal(back2.image, back.image) and np.array_equal(front2.image, front.image)


@pytest.mark.slow
def test_two_shadows_of_one_lamp_do_not_darken_the_table_below_its_ambient(camera):
    """Where the raking lamp's shadows of two cubes overlap, the table is lit by the ambient
    alone, as in either shadow alone (it was taken the lamp's light off twice: black). Its twin,
    in the same pixels: a lone shadow is far below the lit table."""

    def grey(parts):
        scene = render_parts_scene(CAT, parts, camera, np.random.default_rng(5), "raking")
        return scene.image.max(axis=2).astype(float)

    a, b = ("red cube", 100.0, 100.0, 0.0), ("red cube", 100.0, 128.0, 0.0)
    lit = grey([("M6 nut", 300.0, 20.0, 0.0)])  # the table lit, where the cubes' shadows fall
    alone_a, alone_b, both = grey([a]), grey([b]), grey([a, b])
    overlap = (alone_a < 0.6 * lit) & (alone_b < 0.6 * lit)
    assert overlap.sum() > 2000  # the two shadows overlap over a few thousand pixels
    ambient = np.median(alone_a[overlap])
    assert np.median(alone_b[overlap]) == pytest.approx(ambient, abs=1.0)
    assert ambient < 0.3 * np.median(lit[overlap])  # the twin: a shadow is dark
    assert np.median(both[overlap]) == pytest.approx(ambient, abs=1.0)
