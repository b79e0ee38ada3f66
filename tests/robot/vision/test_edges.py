"""The front-light edge fit (:mod:`metro.robot.vision.edges`) on synthetic images whose edges are
known exactly: a straight-down pinhole camera 620 mm over a point off the image (so the walls
facing it are seen), faces drawn with 16x16 supersampling (each pixel its faces' coverage), the
lens' blur and read plus shot noise. Each check has a twin that fails: a part 2 % larger than
the catalogue's is measured 2 % large; a part whose contrast is under the noise gives no fit.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from metro.robot.parts import default_parts
from metro.robot.vision import edges
from metro.robot.vision.locate import Located
from metro.robot.vision.silhouette import Body, Projector, hole_polygon, silhouette
from metro.robot.vision.view import PlaneView

H_MM = 620.0
F_PX = 2500.0  # 0.248 mm a pixel, the demo cell's scale
NADIR_PX = (-300.0, -200.0)  # the point under the camera, off the image: walls are seen
SIZE = (200, 170)  # (w, h) px: 50 x 42 mm
SUPER = 16
TABLE, TOP, WALL, INNER = 40.0, 150.0, 75.0, 60.0


def _view() -> PlaneView:
    cx, cy = NADIR_PX

    def to_plane(px):
        px = np.asarray(px, float)
        return np.column_stack([(px[:, 0] - cx) * H_MM / F_PX, (px[:, 1] - cy) * H_MM / F_PX])

    return PlaneView(to_plane, np.array([0.0, 0.0, H_MM]), "camera", SIZE)


def _to_px(mm: np.ndarray) -> np.ndarray:
    return mm * F_PX / H_MM + np.array(NADIR_PX)


def _project(points3: np.ndarray) -> np.ndarray:
    """(n, 3) mm -> where the camera sees them on the plane (mm)."""
    return Projector(np.array([0.0, 0.0, H_MM]))(points3)


def _fill(canvas: np.ndarray, polygon_mm: np.ndarray, value: float) -> None:
    px = _to_px(polygon_mm)
    hi = ((px + 0.5) * SUPER - 0.5) * 16  # cv2.fillPoly with 4 fractional bits
    cv2.fillPoly(canvas, [np.round(hi).astype(np.int32).reshape(-1, 1, 2)], value, shift=4)


def _camera_image(canvas: np.ndarray, seed: int) -> np.ndarray:
    """A supersampled drawing as the camera sees it: averaged to ``SIZE``, blurred 0.7 px, with
    noise growing with the level (sigma 2-2.8 grey), 8 bits."""
    image = cv2.resize(canvas, SIZE, interpolation=cv2.INTER_AREA)
    image = cv2.GaussianBlur(image, (0, 0), 0.7)
    rng = np.random.default_rng(seed)
    sigma = np.sqrt(4.0 + 4.0 * np.maximum(image, 0) / 255.0)
    return np.clip(np.rint(image + sigma * rng.standard_normal(image.shape)), 0, 255).astype(
        np.uint8
    )


def _render(
    outline: np.ndarray,
    height: float,
    centre,
    theta: float,
    hole: np.ndarray | None = None,
    top=TOP,
    wall=WALL,
    seed=0,
    shadow=False,
) -> np.ndarray:
    """A prism over ``outline`` (body frame, mm), ``height`` tall, at the pose, with a through
    ``hole``: the table, the walls facing the nadir, the top face, the hole (its far wall, then
    the table where its openings overlap), blurred 0.7 px, noisy, 8 bits."""
    c, s = math.cos(theta), math.sin(theta)
    R = np.array([[c, -s], [s, c]])
    ring = outline @ R.T + centre
    w, h = SIZE
    canvas = np.full((h * SUPER, w * SUPER), TABLE, np.float32)
    if shadow:  # a shadow on the table beside the part, away from the nadir
        away = np.asarray(centre) / np.linalg.norm(centre)
        hull = cv2.convexHull(np.vstack([ring, ring + 4.0 * away]).astype(np.float32))
        _fill(canvas, hull.reshape(-1, 2).astype(np.float64), TABLE * 0.5)
    top3 = np.column_stack([ring, np.full(len(ring), height)])
    bottom3 = np.column_stack([ring, np.zeros(len(ring))])
    top_px, bottom = _project(top3), _project(bottom3)
    for i in range(len(ring)):
        j = (i + 1) % len(ring)
        _fill(canvas, np.array([bottom[i], bottom[j], top_px[j], top_px[i]]), wall)
    _fill(canvas, top_px, top)
    if hole is not None:
        hr = hole @ R.T + centre
        h_top = _project(np.column_stack([hr, np.full(len(hr), height)]))
        h_bottom = hr
        _fill(canvas, h_top, INNER)
        area, inter = cv2.intersectConvexConvex(
            h_top.astype(np.float32), h_bottom.astype(np.float32)
        )
        _fill(canvas, inter.reshape(-1, 2).astype(np.float64), TABLE)
    return _camera_image(canvas, seed)


def _part(name):
    return default_parts().by_name[name]


CENTRE = np.array([99.0, 70.0])  # mm: about 120 mm from the nadir
THETA = math.radians(17.0)


def _fit(part, image, start=(0.4, -0.3), turn_deg=1.5):
    return edges.fit_edges(
        part,
        CENTRE + np.array(start),
        THETA + math.radians(turn_deg),
        image,
        _view(),
        Projector(np.array([0.0, 0.0, H_MM])),
        edges.noise_model(image),
    )


def _cube_image(scale=1.0, **kw):
    cube = _part("red cube")
    return cube, _render(
        hole_polygon("square", cube.size * scale), cube.height, CENTRE, THETA, **kw
    )


def test_a_cube_is_found_where_it_is_and_its_size_measured():
    cube, image = _cube_image()
    fit = _fit(cube, image)
    assert fit is not None and fit.pose_ok
    assert np.hypot(*(fit.centre - CENTRE)) < 0.02
    assert abs(math.degrees(fit.theta - THETA)) < 0.05
    assert abs(fit.scales["size"] - 1.0) < 0.001  # within 0.1 % (the target: 0.5 %)


def test_twin_a_cube_2_percent_larger_is_measured_2_percent_large():
    cube, image = _cube_image(scale=1.02)
    fit = _fit(cube, image)
    assert fit is not None
    assert abs(fit.scales["size"] - 1.02) < 0.001  # it fails the 0.5 % check, as it must


def test_a_wall_lit_like_the_table_and_a_shadow_beside_the_part_do_not_move_it():
    # the seen walls' bottom edges are no step (the wall at the table's level): not used; a
    # shadow on the table on the far side: the top face's edge against it is still the edge
    cube, image = _cube_image(wall=TABLE, shadow=True, seed=3)
    fit = _fit(cube, image)
    assert fit is not None and fit.pose_ok
    assert np.hypot(*(fit.centre - CENTRE)) < 0.02
    assert abs(fit.scales["size"] - 1.0) < 0.001


def test_twin_a_part_under_the_noise_gives_no_fit():
    cube, image = _cube_image(top=TABLE + 2.0, wall=TABLE + 1.0)
    fit = _fit(cube, image)
    assert fit is None or (not fit.pose_ok and not fit.scales)


def test_a_nuts_across_flats_and_hole_from_their_own_edges():
    nut, image = _nut_image(1.0, 1.0)
    fit = _fit(nut, image, turn_deg=-2.0)
    assert fit is not None and fit.pose_ok
    assert np.hypot(*(fit.centre - CENTRE)) < 0.02
    assert abs(math.degrees(fit.theta - THETA)) < 0.1
    assert abs(fit.scales["across_flats"] - 1.0) < 0.002
    assert abs(fit.scales["hole_diameter"] - 1.0) < 0.003
    # twin: a hole 3 % large (the nut's outside nominal) is measured so, the flats are not
    image = _render(
        hole_polygon("hexagon", nut.across_flats),
        nut.thickness,
        CENTRE,
        THETA,
        hole=hole_polygon("circle", nut.hole_diameter * 1.03),
    )
    fit = _fit(nut, image, turn_deg=-2.0)
    assert abs(fit.scales["hole_diameter"] - 1.03) < 0.003
    assert abs(fit.scales["across_flats"] - 1.0) < 0.002


def _nut_image(flats_scale: float, hole_scale: float):
    nut = _part("M12 nut")
    outline = hole_polygon("hexagon", nut.across_flats * flats_scale)
    hole = hole_polygon("circle", nut.hole_diameter * hole_scale)
    return nut, _render(outline, nut.thickness, CENTRE, THETA, hole=hole)


def test_a_hole_whose_edges_run_its_size_off_is_set_aside_and_the_pose_still_fitted():
    # a hole rim 12 % out (another edge found for it: beyond any outline's error): the hole
    # keeps its earlier measure, the pose and the flats come from the outer edges
    nut, image = _nut_image(1.0, 1.12)
    fit = _fit(nut, image, turn_deg=-2.0)
    assert fit is not None and fit.pose_ok
    assert np.hypot(*(fit.centre - CENTRE)) < 0.02
    assert abs(math.degrees(fit.theta - THETA)) < 0.1
    assert abs(fit.scales["across_flats"] - 1.0) < 0.002
    assert "hole_diameter" not in fit.scales and "hole_diameter" not in fit.loose


def test_twin_a_nut_whose_every_dimension_is_off_gives_no_pose_and_no_size():
    # the flats 12 % out as well: what is left is not this nut's edges
    nut, image = _nut_image(1.12, 1.12)
    fit = _fit(nut, image, turn_deg=-2.0)
    assert fit is None or (not fit.pose_ok and not fit.scales)


def test_the_noise_is_measured():
    rng = np.random.default_rng(5)
    level = np.repeat(np.linspace(20, 230, 300)[None, :], 400, axis=0)
    sigma = np.sqrt(4.0 + 0.05 * level)
    image = np.clip(np.rint(level + sigma * rng.standard_normal(level.shape)), 0, 255)
    a, b = edges.noise_model(image.astype(np.uint8))
    mid = 4.0 + 0.05 * 125
    assert abs((a + b * 125) / mid - 1) < 0.1
    assert abs(b / 0.05 - 1) < 0.3


def _located(part, x, y, theta, sizes):
    return Located(
        cls=part.name,
        kind=part.kind,
        colour=getattr(part, "colour", None),
        x_mm=x,
        y_mm=y,
        yaw_deg=math.degrees(theta),
        size_mm=dict(sizes),
        deviation_pct={k: 0.0 for k in sizes},
        px=(0.0, 0.0),
        reason=None,
        theta=theta,
        part=part,
    )


def test_refine_keeps_the_class_and_moves_the_pose_and_sizes():
    cube, image = _cube_image()
    start = _located(cube, CENTRE[0] + 0.4, CENTRE[1] - 0.3, THETA + 0.02, {"size": 25.4})
    noise = edges.noise_model(image)
    out = edges.refine_located(start, image, _view(), Projector(np.array([0, 0, H_MM])), noise)
    assert out.cls == start.cls and out.part is cube
    assert math.hypot(out.x_mm - CENTRE[0], out.y_mm - CENTRE[1]) < 0.02
    assert abs(out.size_mm["size"] - cube.size) < 0.025
    assert abs(out.deviation_pct["size"]) < 0.1
    # an unknown part, or a part without an edge model (a bolt), is returned as it is
    bolt = _part("M8x40 bolt")
    b = _located(bolt, *CENTRE, THETA, {"length": 40.3})
    assert edges.refine_located(b, image, _view(), Projector(np.array([0, 0, H_MM])), noise) is b


@pytest.mark.parametrize("seed", [11, 12])
def test_twin_a_start_far_off_is_not_refined_into_another_pose(seed):
    # 5 mm off: the edges near the prediction are not the part's; the fit must not wander
    cube, image = _cube_image(seed=seed)
    fit = _fit(cube, image, start=(5.0, 0.0))
    assert fit is None or not fit.pose_ok or np.hypot(*(fit.centre - CENTRE)) < 0.05


def _sphere_image(level: float, scale: float = 1.0) -> tuple:
    sphere = _part("red sphere")
    r = sphere.size / 2 * scale
    body = Body((), (), sphere_radius=r)
    limb = silhouette(body, CENTRE, 0.0, Projector(np.array([0.0, 0.0, H_MM]))).pieces[0]
    w, h = SIZE
    canvas = np.full((h * SUPER, w * SUPER), TABLE, np.float32)
    _fill(canvas, limb, level)
    image = cv2.GaussianBlur(cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA), (0, 0), 0.7)
    noisy = image + 2.0 * np.random.default_rng(7).standard_normal(image.shape)
    return sphere, np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def test_a_spheres_limb_gives_its_diameter_and_centre():
    sphere, image = _sphere_image(140.0)
    fit = _fit(sphere, image, turn_deg=0.0)
    assert fit is not None and fit.pose_ok
    assert np.hypot(*(fit.centre - CENTRE)) < 0.02
    assert abs(fit.scales["size"] - 1.0) < 0.001
    # twin: a sphere 2 % large is measured so
    sphere, image = _sphere_image(140.0, scale=1.02)
    assert abs(_fit(sphere, image, turn_deg=0.0).scales["size"] - 1.02) < 0.001


def test_twin_a_limb_darker_than_the_table_is_not_taken_for_its_edge():
    # a ring light leaves a sphere's limb dark (lit at a right angle): its step has the wrong
    # sign for a face against the table, and is not used
    sphere, image = _sphere_image(15.0)
    fit = _fit(sphere, image, turn_deg=0.0)
    assert fit is None or not fit.scales


def test_a_loosely_determined_size_replaces_only_an_outline_measure_clearly_off(monkeypatch):
    # a small hole's rim gives its scale to 0.4 % (over the 0.25 % a kept size needs): it
    # replaces the outline's measure when they disagree by over 4 of its errors and 1 %, and
    # its twin: an outline's measure 0.6 % off is kept
    nut = _part("M6 nut")

    def fake_fit(*args, **kwargs):
        return edges.EdgeFit(
            centre=CENTRE,
            theta=THETA,
            scales={"across_flats": 1.001},
            loose={"hole_diameter": (1.003, 0.004)},
            pose_ok=True,
            n_edges=50,
            n_samples=60,
            rms_mm=0.03,
        )

    monkeypatch.setattr(edges, "fit_edges", fake_fit)
    project = Projector(np.array([0.0, 0.0, H_MM]))
    image = np.zeros((SIZE[1], SIZE[0]), np.uint8)
    for earlier, replaced in ((1.10, True), (1.006, False)):
        sizes = {"across_flats": 10.3, "hole_diameter": nut.hole_diameter * earlier}
        start = _located(nut, *CENTRE, THETA, sizes)
        out = edges.refine_located(start, image, _view(), project, (4.0, 0.0))
        assert out.size_mm["across_flats"] == pytest.approx(nut.across_flats * 1.001)
        expect = nut.hole_diameter * (1.003 if replaced else earlier)
        assert out.size_mm["hole_diameter"] == pytest.approx(expect)


def _bolt_image(theta: float, both_limbs: bool = True, seed: int = 0, lit_to: float = 1.0):
    """An M8x25 bolt's shank lit (its projected outline between its limbs at TOP, over the
    table), its head unlit; ``both_limbs`` False: only the half on its -w side is lit (the
    other limb lit like the table: no step there); ``lit_to``: lit from its end to this share
    of its length only."""
    from metro.robot.vision.silhouette import _bolt_frame

    bolt = _part("M8x25 bolt")
    place, r, length = _bolt_frame(bolt), bolt.shank_diameter / 2, bolt.length
    one = np.ones(1)
    n, w = (0.0, r) if both_limbs else (r, 0.0)  # the +w limb, or the shank's top line
    limb = np.vstack([place(a, 0 * one, -r * one) for a in (0.0, lit_to * length)])
    other = np.vstack([place(a, n * one, w * one) for a in (lit_to * length, 0.0)])
    quad = Projector(np.array([0.0, 0.0, H_MM])).posed(np.vstack([limb, other]), CENTRE, theta)
    w, h = SIZE
    canvas = np.full((h * SUPER, w * SUPER), TABLE, np.float32)
    _fill(canvas, quad, TOP)
    return bolt, _camera_image(canvas, seed)


def _bolt_refined(
    image_theta: float, start_theta: float, both_limbs: bool = True, lit_to: float = 1.0
):
    from dataclasses import replace

    from metro.robot.vision.silhouette import bolt_lit_body

    bolt, image = _bolt_image(image_theta, both_limbs, lit_to=lit_to)
    located = replace(_located(bolt, *CENTRE, start_theta, {}), body=bolt_lit_body(bolt, 0.8))
    project = Projector(np.array([0.0, 0.0, H_MM]))
    out = edges.refine_bolt_yaw(located, image, _view(), project, edges.noise_model(image))
    return located, out


def test_a_front_lit_bolts_yaw_from_its_shanks_two_limbs():
    located, out = _bolt_refined(THETA, THETA + math.radians(0.8))
    assert abs(math.degrees(out.theta - THETA)) < 0.05
    assert abs(out.yaw_deg - math.degrees(THETA)) < 0.05
    assert (out.cls, out.x_mm, out.y_mm) == (located.cls, located.x_mm, located.y_mm)


def test_twin_a_shank_seen_1_5_deg_off_the_truth_is_measured_1_5_deg_off():
    _, out = _bolt_refined(THETA + math.radians(1.5), THETA + math.radians(0.8))
    assert abs(math.degrees(out.theta - THETA) - 1.5) < 0.05


def test_a_bolt_with_one_limb_lit_like_the_table_takes_its_yaw_from_the_other():
    # the other limb in the bolt's own shadow shows no step of either sign: the one limb found
    # all along the shank gives the turn
    located, out = _bolt_refined(THETA, THETA + math.radians(0.8), both_limbs=False)
    assert abs(math.degrees(out.theta - THETA)) < 0.05
    assert (out.cls, out.x_mm, out.y_mm) == (located.cls, located.x_mm, located.y_mm)


def test_twin_one_limb_found_over_part_of_the_shank_leaves_the_yaw_as_fitted():
    # lit over 70 % of its length: the limb found over 79 % of its samples, not all along
    located, out = _bolt_refined(THETA, THETA + math.radians(0.8), both_limbs=False, lit_to=0.7)
    assert out is located


def test_a_bolts_yaw_keeps_the_last_turn_that_passed(monkeypatch):
    # re-predicted at the turned pose, a limb lost: the turns taken before it stand
    from dataclasses import replace

    from metro.robot.vision.silhouette import bolt_lit_body

    bolt, image = _bolt_image(THETA)
    located = replace(_located(bolt, *CENTRE, THETA, {}), body=bolt_lit_body(bolt, 0.8))
    project = Projector(np.array([0.0, 0.0, H_MM]))
    noise = edges.noise_model(image)
    for turns, expect in (([0.004, None], THETA + 0.004), ([None], None)):
        answers = iter(turns)
        monkeypatch.setattr(edges, "_shank_turn", lambda limbs, a=answers: next(a))
        out = edges.refine_bolt_yaw(located, image, _view(), project, noise)
        # twin: a first turn that does not pass leaves the yaw as fitted
        assert out is located if expect is None else out.theta == pytest.approx(expect)


def _dark_limbs_image(theta: float, taper_mm: float = 0.0, seed: int = 1):
    """An M8x25 bolt's shank as a ring light shows it: its flanks as lit as the table but a
    dark line along each limb (0.5 mm wide, the shading falling into the limb and the table
    rising out of it: two steps of opposite signs and equal height); ``taper_mm``: each dark
    line widens by that much toward the head (its inner step turned from the limb)."""
    from metro.robot.vision.silhouette import _bolt_frame

    bolt = _part("M8x25 bolt")
    place, r, length = _bolt_frame(bolt), bolt.shank_diameter / 2, bolt.length
    one = np.ones(1)
    project = Projector(np.array([0.0, 0.0, H_MM]))
    w, h = SIZE
    canvas = np.full((h * SUPER, w * SUPER), 60.0, np.float32)
    for side in (-1.0, 1.0):
        inner = (r - 0.5, r - 0.5 - taper_mm)
        strip = np.vstack(
            [place(0.0, 0 * one, side * r * one), place(length, 0 * one, side * r * one)]
            + [place(a, 0 * one, side * q * one) for a, q in ((length, inner[1]), (0.0, inner[0]))]
        )
        _fill(canvas, project.posed(strip, CENTRE, theta), 20.0)
    image = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)
    image = cv2.GaussianBlur(image, (0, 0), 0.7)
    rng = np.random.default_rng(seed)
    noisy = np.clip(np.rint(image + 2.5 * rng.standard_normal(image.shape)), 0, 255)
    return bolt, noisy.astype(np.uint8)


def _dark_limbs_refined(taper_mm: float):
    from dataclasses import replace

    from metro.robot.vision.silhouette import bolt_lit_body

    bolt, image = _dark_limbs_image(THETA, taper_mm)
    start = THETA + math.radians(0.8)
    located = replace(_located(bolt, *CENTRE, start, {}), body=bolt_lit_body(bolt, 0.8))
    project = Projector(np.array([0.0, 0.0, H_MM]))
    out = edges.refine_bolt_yaw(located, image, _view(), project, edges.noise_model(image))
    return located, out


def test_a_limb_seen_as_a_dark_line_gives_the_yaw_by_each_steps_sign():
    # the strongest step along each limb jumps between the dark line's falling and rising
    # sides (neither a clear majority); each sign's strongest step, fitted on its own, is a
    # line parallel to the axis
    located, out = _dark_limbs_refined(0.0)
    assert abs(math.degrees(out.theta - THETA)) < 0.05
    assert (out.cls, out.x_mm, out.y_mm) == (located.cls, located.x_mm, located.y_mm)


def test_twin_a_dark_line_whose_two_sides_are_not_parallel_leaves_the_yaw_as_fitted():
    # its inner side turned 1.1 deg from the limb: the two signs' turns disagree, not used
    located, out = _dark_limbs_refined(0.5)
    assert out is located


def _bolt_ends_image(length_scale: float, seed: int = 2):
    """An M8x25 bolt's lit band on the top of its shank (+-0.6 rad) and its head's top flat
    (drawn at their heights), the shank ``length_scale`` times the catalogue's (its end where
    it is, the head moved along the axis), over the table."""
    from metro.robot.vision.silhouette import _bolt_frame

    bolt = _part("M8x25 bolt")
    place, r = _bolt_frame(bolt), bolt.shank_diameter / 2
    length, k, af = bolt.length * length_scale, bolt.head_height, bolt.head_across_flats
    project = Projector(np.array([0.0, 0.0, H_MM]))
    phi = np.linspace(-0.6, 0.6, 13)
    band = np.vstack([place(a, r * np.cos(phi), r * np.sin(phi)) for a in (0.0, length)])
    flat = np.array([-1.0, 1.0]) * af / (2 * math.sqrt(3))
    head = np.vstack([place(a, np.full(2, af / 2), flat) for a in (length, length + k)])
    w, h = SIZE
    canvas = np.full((h * SUPER, w * SUPER), TABLE, np.float32)
    for piece in (band, head):
        hull = cv2.convexHull(project.posed(piece, CENTRE, THETA).astype(np.float32))
        _fill(canvas, hull.reshape(-1, 2).astype(np.float64), TOP)
    return bolt, _camera_image(canvas, seed)


def _bolt_length_refined(length_scale: float, start_mm: float = 0.3):
    from dataclasses import replace

    from metro.robot.vision.silhouette import bolt_lit_body

    bolt, image = _bolt_ends_image(length_scale)
    # the outline's pose 0.3 mm off along the axis, its length 1 % short
    at = CENTRE + start_mm * np.array([math.cos(THETA), math.sin(THETA)])
    located = replace(
        _located(bolt, *at, THETA, {"length": bolt.length * 0.99}), body=bolt_lit_body(bolt, 0.6)
    )
    project = Projector(np.array([0.0, 0.0, H_MM]))
    out = edges.refine_bolt_length(located, image, _view(), project, edges.noise_model(image))
    return bolt, located, out


def test_a_front_lit_bolts_length_from_its_two_ends_edges():
    # the pose's error along the axis moves both ends alike: it cancels (the ends of this
    # drawing are found 0.04 and 0.02 mm out, 0.24 % of 25 mm, under the 0.5 % target; on
    # the ring tuning seeds every bolt within 0.27 %)
    bolt, located, out = _bolt_length_refined(1.0)
    assert out.size_mm["length"] == pytest.approx(bolt.length, rel=0.003)
    assert abs(out.deviation_pct["length"]) < 0.3
    assert (out.cls, out.x_mm, out.y_mm, out.theta) == (
        located.cls,
        located.x_mm,
        located.y_mm,
        located.theta,
    )


def test_twin_a_bolt_drawn_1_percent_long_is_measured_1_percent_long():
    bolt, _, out = _bolt_length_refined(1.01)
    assert out.deviation_pct["length"] == pytest.approx(1.0, abs=0.3)
    # and a bolt whose head's end shows no step (lit like the table) keeps the outline's measure
    bolt, image = _bolt_ends_image(1.0)
    from dataclasses import replace

    from metro.robot.vision.silhouette import bolt_lit_body

    located = replace(
        _located(bolt, *CENTRE, THETA, {"length": bolt.length * 0.99}),
        body=bolt_lit_body(bolt, 0.6),
    )
    flat = np.full_like(image, int(TABLE))
    out = edges.refine_bolt_length(
        located, flat, _view(), Projector(np.array([0.0, 0.0, H_MM])), (4.0, 0.0)
    )
    assert out is located


def _disc_image(radius_px: float, hole: bool) -> tuple[np.ndarray, np.ndarray]:
    """A disc of ``radius_px`` (a hole: dark in a bright face; else bright on the table), drawn
    exactly (each pixel's coverage from 16x16 sub-pixels), blurred 0.7 px, without noise; and
    its centre (mm)."""
    w, h = SIZE
    centre_px = np.array([100.3, 85.2])
    inside, outside = (TABLE, TOP) if hole else (TOP, TABLE)
    image = np.full((h, w), outside, np.float32)
    # the pixels within 25 px of the centre, from their sub-pixels (the rest are outside)
    x0, y0, n = 75, 60, 50
    yy, xx = np.mgrid[0 : n * SUPER, 0 : n * SUPER]
    r = np.hypot(
        x0 + (xx + 0.5) / SUPER - 0.5 - centre_px[0], y0 + (yy + 0.5) / SUPER - 0.5 - centre_px[1]
    )
    window = np.where(r < radius_px, inside, outside).astype(np.float32)
    image[y0 : y0 + n, x0 : x0 + n] = cv2.resize(window, (n, n), interpolation=cv2.INTER_AREA)
    return cv2.GaussianBlur(image, (0, 0), 0.7), _view().lookup(centre_px[None], SIZE)[0]


def _disc_radius_px(radius_px: float, hole: bool, curved: bool = True) -> float:
    """The disc's radius (px) as the edges found around it at its drawn circle put it."""
    image, centre = _disc_image(radius_px, hole)
    mm_px = H_MM / F_PX
    ang = np.linspace(0.0, 2 * np.pi, 60, endpoint=False)
    radial = np.column_stack([np.cos(ang), np.sin(ang)])
    points = centre + radius_px * mm_px * radial
    normal = -radial if hole else radial  # from the material outward
    s = edges._line_samples(points, np.zeros(2), np.zeros(2), 0.0)
    curvature = np.full(len(points), (1.0 if hole else -1.0) / radius_px)
    s = replace(
        s,
        normal=normal,
        tangent=np.column_stack([-normal[:, 1], normal[:, 0]]),
        curvature=curvature if curved else np.zeros(len(points)),
    )
    imap = edges.ImageMap(_view(), SIZE, centre)
    d, _ = edges._find_edges(image, imap, s, points, (0.01, 0.0))
    assert np.isfinite(d).all()
    return radius_px + float(np.mean(-d if hole else d)) / mm_px


@pytest.mark.parametrize("hole", [True, False])
def test_a_curved_edge_is_found_on_its_circle(hole):
    # an M6 nut's hole is 10 px across at the demo cell's scale: its blurred rim's gradient peaks
    # 0.06 px inside it (0.6 % of its radius) and each profile beside the sample meets it nearer
    # its centre; the curvature's correction puts it back (a disc's edge the same)
    for radius in (8.0, 10.0, 13.0, 20.0):
        assert abs(_disc_radius_px(radius, hole) - radius) < 0.012


@pytest.mark.parametrize("hole", [True, False])
def test_twin_a_curved_edge_taken_for_a_straight_one_is_found_inside_its_circle(hole):
    assert _disc_radius_px(10.0, hole, curved=False) - 10.0 < -0.04
    assert _disc_radius_px(8.0, hole, curved=False) - 8.0 < -0.06


def test_a_pose_a_loose_dimension_spoils_is_fitted_again_without_it(monkeypatch):
    # an M6 nut's hole rim partly another step (a shadow's line across its lit wall): the hole
    # determined only loosely and the pose with it not; fitted again without the hole, the pose
    # is (raking tuning seed 111: the outline's yaw, 1.78 deg off, kept otherwise)
    nut, image = _nut_image(1.0, 1.0)
    real = edges._fit_edges
    calls = []

    def spoiled(part, model, centre, theta, gray, view, project, noise, aside_keys):
        calls.append(aside_keys)
        fit = real(part, model, centre, theta, gray, view, project, noise, aside_keys)
        if aside_keys:
            return fit
        se = (*fit.se[:4], 0.008)
        return replace(fit, pose_ok=False, scales={"across_flats": 1.0}, loose={}, se=se)

    monkeypatch.setattr(edges, "_fit_edges", spoiled)
    fit = _fit(nut, image, turn_deg=-2.0)
    assert calls == [(), (1,)]
    assert fit.pose_ok and "hole_diameter" not in fit.scales and "hole_diameter" not in fit.loose
    assert abs(math.degrees(fit.theta - THETA)) < 0.1


def test_twin_a_pose_not_determined_without_the_loose_dimension_either_is_not_taken(monkeypatch):
    nut, image = _nut_image(1.0, 1.0)
    real = edges._fit_edges

    def spoiled(part, model, centre, theta, gray, view, project, noise, aside_keys):
        fit = real(part, model, centre, theta, gray, view, project, noise, aside_keys)
        se = (*fit.se[:4], 0.01)
        return replace(fit, pose_ok=False, scales={"across_flats": 1.0}, loose={}, se=se)

    monkeypatch.setattr(edges, "_fit_edges", spoiled)
    fit = _fit(nut, image, turn_deg=-2.0)
    assert not fit.pose_ok and fit.se[4] == 0.01  # the first fit's, as it was
