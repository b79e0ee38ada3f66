"""A small seeded version of the pick acceptance study (bench/pick_study.py), on metro.sim's
ray-cast scenes through the demo cell's camera and its certified ``camera`` transform.

Back light, metal parts: every part recognised, centre error RMS <= 0.10 mm and max <= 0.30 mm,
yaw within 1 deg, bolt head side right, sizes within 0.5 % (from the grey levels; the twin: from
the thresholded pixels they are not). The twin: tall parts in the plate's
corner, with the height correction off, are not recognised or more than 1 mm off. The seeds are
not those the code was tuned on.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from bench.pick_study import demo_transform, match, yaw_error
from metro.robot.parts import default_parts
from metro.robot.vision.locate import Locator, PickOptions, locate_parts
from metro.robot.vision.view import PlaneView

SEED = 7100
CORNER_MM = 110.0  # the corner scene's parts are at least this far from the nadir
METAL = (
    "M6x30 bolt", "M8x25 bolt", "M8x40 bolt", "M10x50 bolt", "M12x60 bolt", "M6 nut", "M8 nut",
    "M10 nut", "M12 nut", "M6 washer", "M8 washer", "M10 washer", "M12 washer",
)  # fmt: skip


@pytest.fixture(scope="module")
def scene_and_view():
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    scene = render_parts_scene(
        catalogue, list(METAL), demo_camera(), np.random.default_rng(SEED), "back"
    )
    return catalogue, scene, PlaneView.from_transform(demo_transform())


@pytest.mark.slow
def test_back_lit_metal_parts_meet_the_acceptance(scene_and_view):
    catalogue, scene, view = scene_and_view
    located, lighting = locate_parts(scene.image, Locator(view, catalogue, PickOptions()))
    assert lighting == "back"
    matched = match(located, scene.truth)
    errors = []
    for truth, pick, dist in matched:
        assert pick is not None and pick.cls == truth.name, (truth.name, pick and pick.reason)
        errors.append(dist)
        e = yaw_error(pick, truth, catalogue)
        if e is not None:
            assert abs(e) <= 1.0, (truth.name, e)  # a bolt's head side included: |e| < 90
        for key, pct in pick.deviation_pct.items():
            assert abs(pct) <= 0.5, (truth.name, key, pct)
    assert math.sqrt(np.mean(np.square(errors))) <= 0.10
    assert max(errors) <= 0.30


@pytest.mark.slow
def test_sizes_from_thresholded_pixels_miss_the_half_percent(scene_and_view, monkeypatch):
    """The twin of the sizes: counted pixels and chords of the thresholded outline instead of
    the grey levels (a small hole's or a shank's size then scatters with the pixel grid)."""
    from metro.robot.vision import locate

    catalogue, scene, view = scene_and_view
    monkeypatch.setattr(locate, "_grey_areas", lambda *args: None)
    located, _ = locate_parts(scene.image, Locator(view, catalogue, PickOptions()))
    worst = max(
        abs(pct)
        for truth, pick, _ in match(located, scene.truth)
        if pick is not None and pick.cls == truth.name
        for pct in pick.deviation_pct.values()
    )
    assert worst > 0.5


@pytest.mark.slow
def test_height_correction_off_is_off_by_over_a_millimetre_at_the_edge(scene_and_view):
    """Tall parts in the plate's corner: the height correction is what puts them right."""
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue, _, view = scene_and_view
    corner = render_parts_scene(
        catalogue,
        ["M12 nut", "M10 nut", "M8x40 bolt"],
        demo_camera(),
        np.random.default_rng(SEED + 1),
        "back",
        region_mm=(0.0, 0.0, 100.0, 80.0),
    )
    for correction in (True, False):
        locator = Locator(view, catalogue, PickOptions(height_correction=correction))
        located, _ = locate_parts(corner.image, locator)
        matched = match(located, corner.truth, within_mm=20.0)
        assert all(np.hypot(*(t.centre_mm - view.nadir_mm)) > CORNER_MM for t, _, _ in matched)
        if correction:
            assert all(p is not None and p.cls == t.name and d <= 0.3 for t, p, d in matched)
        else:  # off: not recognised (the silhouette is not the footprint), or over 1 mm off
            assert all(p is None or p.cls != t.name or d > 1.0 for t, p, d in matched)


@pytest.mark.slow
def test_front_lit_solids_are_found_by_their_colour(scene_and_view, monkeypatch):
    """Ring light, the catalogue's 16 coloured solids: a solid's walls facing away from the
    lamps are dim but keep their colour; segmented on brightness or chroma, 14 of the 16 are
    recognised (none with a wrong class; the other two unknown). The twin: on brightness alone
    (even grown by hysteresis) the dim walls are partly lost and fewer are recognised."""
    from metro.robot.vision import segment as seg
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue, _, view = scene_and_view
    names = [p.name for p in catalogue.parts if p.kind == "solid"]
    scene = render_parts_scene(
        catalogue, names, demo_camera(), np.random.default_rng(SEED + 2), "ring"
    )
    locator = Locator(view, catalogue, PickOptions())

    def right():
        located, lighting = locate_parts(scene.image, locator)
        assert lighting == "front"
        matched = match(located, scene.truth)
        assert all(p is None or p.cls in (t.name, "unknown") for t, p, _ in matched)
        return sum(p is not None and p.cls == t.name for t, p, _ in matched)

    with_colour = right()
    assert len(names) == 16 and with_colour >= 14
    monkeypatch.setattr(seg, "chroma_of", lambda image: np.zeros(image.shape[:2], np.uint8))
    assert right() < with_colour


BOLTS = ("M6x30 bolt", "M8x25 bolt", "M8x40 bolt", "M10x50 bolt", "M12x60 bolt")


@pytest.fixture(scope="module")
def front_lit_bolts():
    """Under the dome (diffuse light): the catalogue's five bolts twice, two nuts, four
    solids."""
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    names = [*BOLTS, *BOLTS, "M8 nut", "M12 nut", "red cube", "blue hexagonal prism"]
    names += ["green triangular prism", "yellow cube"]
    scene = render_parts_scene(
        catalogue, names, demo_camera(), np.random.default_rng(SEED + 3), "diffuse"
    )
    return catalogue, scene, PlaneView.from_transform(demo_transform())


def _classes(scene, locator):
    located, lighting = locate_parts(scene.image, locator)
    assert lighting == "front"
    return [(t.name, None if p is None else p.cls) for t, p, _ in match(located, scene.truth)]


@pytest.mark.slow
def test_front_lit_bolts_are_recognised_by_their_lit_band(front_lit_bolts, monkeypatch):
    """A front-lit bolt shows the lit band of its shank and its head's upper flats (its flanks
    are as dark as the table): fitted as that, with the band's width solved from the area,
    8 of the 10 bolts are recognised, the other parts too, none wrongly (unknown at worst).
    The twins: without the band model no bolt is recognised; with a catalogue that lacks the
    M10x50 bolt, neither M10x50 is taken for another bolt."""
    from metro.robot.vision.locate import Locator as _Locator

    catalogue, scene, view = front_lit_bolts
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert all(c in (name, "unknown") for name, c in found), found
    right_bolts = sum(name == c for name, c in found if name in BOLTS)
    assert right_bolts >= 8
    assert all(name == c for name, c in found if name not in BOLTS)
    lacking = replace(catalogue, parts=tuple(p for p in catalogue.parts if p.name != "M10x50 bolt"))
    found = _classes(scene, Locator(view, lacking, PickOptions()))
    assert [c for name, c in found if name == "M10x50 bolt"] == ["unknown", "unknown"]
    assert all(c in (name, "unknown") for name, c in found if name != "M10x50 bolt")
    monkeypatch.setattr(_Locator, "_fit_lit_bolt", lambda self, part, obs, sigma, best: best)
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert not any(name == c for name, c in found if name in BOLTS)


@pytest.mark.slow
def test_front_light_edge_noise(front_lit_bolts, monkeypatch):
    """Under front light an outline lies anywhere on its face's blurred step (the threshold is
    a different fraction of each face's contrast): with that spread in the edge noise every
    part of the scene is recognised or unknown, most recognised. The twin: with the back
    light's edge noise (the pixel grid's alone) fewer are. (The lamp's band, for bolts none
    of whose bands fits, off: it would fit some of the twin's near misses.)"""
    from metro.robot.vision import locate

    catalogue, scene, view = front_lit_bolts
    monkeypatch.setattr(locate, "LAMP_TURNS", ())
    monkeypatch.setattr(locate, "BOLT_BAND_TAPERS", ())  # and the tapered band, the same
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    right = sum(name == c for name, c in found)
    assert right >= 14
    monkeypatch.setattr(locate, "FRONT_EDGE_SIGMA_PX", locate.EDGE_SIGMA_PX)
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert all(c in (name, "unknown") for name, c in found)
    assert sum(name == c for name, c in found) < right - 4


@pytest.fixture(scope="module")
def point_lit_bolts():
    """Under one lamp to the side (point light): the catalogue's five bolts twice, two nuts."""
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    names = [*BOLTS, *BOLTS, "M8 nut", "M12 nut"]
    scene = render_parts_scene(
        catalogue, names, demo_camera(), np.random.default_rng(SEED + 5), "point"
    )
    return catalogue, scene, PlaneView.from_transform(demo_transform())


@pytest.mark.slow
def test_bolts_lit_from_one_side(point_lit_bolts, monkeypatch):
    """Under one lamp to the side (point light) a bolt's lit band is not on top of its shank
    but turned toward the lamp: fitted with its turn, 3 of the 10 bolts are recognised (the
    others unknown, none wrong). The twin: with the band on top only, none is. (The limb band
    and the lamp's band off: their own tests.)"""
    from metro.robot.vision import locate

    catalogue, scene, view = point_lit_bolts
    monkeypatch.setattr(locate, "BOLT_LIMB_SIDES", ())
    monkeypatch.setattr(locate, "LAMP_TURNS", ())
    monkeypatch.setattr(locate, "BOLT_BAND_TAPERS", ())  # and the tapered band, the same
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert all(c in (name, "unknown") for name, c in found), found
    assert sum(name == c for name, c in found if name in BOLTS) >= 3
    monkeypatch.setattr(locate, "BOLT_BAND_TURNS", (0.0,))
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert not any(name == c for name, c in found if name in BOLTS)


@pytest.mark.slow
def test_bolts_lit_to_their_limb(point_lit_bolts, monkeypatch):
    """A lamp further off the vertical than the lit level's angle lights a bolt's shank from
    its limb on the lamp's side to where it turns away, and its head's top flat with the
    slanted one on that side (``_limb_body``): with that model 7 of the 10 bolts are
    recognised, each within 1 mm of its centre, the nuts too, none wrongly; of the three bolts
    whose mirror image (lit from the other side, 3-4 mm across) fits too, two are placed by
    their unlit half seen in the image (``Locator._lit_side``), one is unknown. The twins:
    without the unlit half's check (DARK_SIDE_SIGMA huge) 5 bolts; without the limb band 3 are
    recognised; without the mirror's check (MIRROR_SIGMA 0) some bolt is placed over 2 mm off;
    with a catalogue that lacks the M10x50 bolt, neither M10x50 is taken for another part.
    (The lamp's band off, ``LAMP_TURNS`` empty: :func:`test_bolts_lit_by_one_lamp`.)"""
    from metro.robot.vision import locate

    catalogue, scene, view = point_lit_bolts
    monkeypatch.setattr(locate, "LAMP_TURNS", ())
    monkeypatch.setattr(locate, "BOLT_BAND_TAPERS", ())  # and the tapered band, the same

    def found(cat=catalogue):
        located, _ = locate_parts(scene.image, Locator(view, cat, PickOptions()))
        return [(t.name, p and p.cls, d) for t, p, d in match(located, scene.truth)]

    picks = found()
    assert all(c in (name, "unknown") for name, c, _ in picks), picks
    assert sum(name == c for name, c, _ in picks if name in BOLTS) >= 7
    assert all(d < 1.0 for name, c, d in picks if name == c)
    assert all(name == c for name, c, _ in picks if name not in BOLTS)
    with monkeypatch.context() as m:
        m.setattr(locate, "DARK_SIDE_SIGMA", 1e9)
        assert sum(name == c for name, c, _ in found() if name in BOLTS) == 5
    lacking = replace(catalogue, parts=tuple(p for p in catalogue.parts if p.name != "M10x50 bolt"))
    picks = found(lacking)
    assert [c for name, c, _ in picks if name == "M10x50 bolt"] == ["unknown", "unknown"]
    assert all(c in (name, "unknown") for name, c, _ in picks if name != "M10x50 bolt")
    monkeypatch.setattr(locate, "MIRROR_SIGMA", 0.0)
    assert max(d for name, c, d in found() if name == c) > 2.0
    monkeypatch.setattr(locate, "BOLT_LIMB_SIDES", ())
    assert sum(name == c for name, c, _ in found() if name in BOLTS) <= 3


@pytest.mark.slow
def test_bolts_lit_by_one_lamp(point_lit_bolts, monkeypatch):
    """Under one lamp to the side a bolt's metal is brighter than the table where it faces the
    lamp within some angle: its shank's band about the lamp's direction in its cross-section,
    to the limb or not, and the head's flats within the same angle of it
    (``Locator._fit_lamp_band``, tried when no other band fits), its outline inside the faces'
    edges by up to the threshold's inset: with it 8 of the 10 bolts are recognised (one more
    than the limb band's), each within 1 mm of its centre, none wrongly, the nuts too. The
    twins: without it (``LAMP_TURNS`` empty) 7; with the band's area the outline's alone
    (``LAMP_INSETS`` 0) 7."""
    from metro.robot.vision import locate

    catalogue, scene, view = point_lit_bolts

    def found():
        located, _ = locate_parts(scene.image, Locator(view, catalogue, PickOptions()))
        return [(t.name, p and p.cls, d) for t, p, d in match(located, scene.truth)]

    picks = found()
    assert all(c in (name, "unknown") for name, c, _ in picks), picks
    assert sum(name == c for name, c, _ in picks if name in BOLTS) >= 8
    assert all(d < 1.0 for name, c, d in picks if name == c)
    assert all(name == c for name, c, _ in picks if name not in BOLTS)
    with monkeypatch.context() as m:
        m.setattr(locate, "LAMP_TURNS", ())
        assert sum(name == c for name, c, _ in found() if name in BOLTS) == 7
    monkeypatch.setattr(locate, "LAMP_INSETS", (0.0,))
    assert sum(name == c for name, c, _ in found() if name in BOLTS) == 7


@pytest.mark.slow
def test_ring_lit_bolts_band_faces_the_lens(monkeypatch):
    """Under a ring light round the lens a bolt's shank is brightest where it faces the lens:
    its lit band is turned toward the camera (``Locator._camera_turn``, from the transform's
    camera centre). With that turn tried all 10 bolts of a ring-lit scene are recognised, the
    nuts too, none wrongly. The twin: with the fixed turns alone (and the lamp's band and the
    tapered band off) one is not."""
    from metro.robot.vision import locate
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    names = [*BOLTS, *BOLTS, "M8 nut", "M12 nut"]
    scene = render_parts_scene(
        catalogue, names, demo_camera(), np.random.default_rng(SEED + 5), "ring"
    )
    view = PlaneView.from_transform(demo_transform())
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert all(name == c for name, c in found), found
    monkeypatch.setattr(locate, "BOLT_TURN_TO_CAMERA", False)
    monkeypatch.setattr(locate, "LAMP_TURNS", ())  # (the lamp's band fits that one too)
    monkeypatch.setattr(locate, "BOLT_BAND_TAPERS", ())  # (and the tapered band)
    found = _classes(scene, Locator(view, catalogue, PickOptions()))
    assert all(c in (name, "unknown") for name, c in found), found
    assert sum(name == c for name, c in found if name in BOLTS) == 9


def _sixteen_scores(name: str, seed: int, lighting: str):
    """Sixteen of the solid ``name`` rendered under ``lighting`` with a catalogue holding no
    other solid (so it is told without its colour): a function picking them afresh (a test
    patches a model's constant between calls) that returns their scores, infinite where
    unknown, and asserts none is missed or another class."""
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    one = replace(
        catalogue, parts=tuple(p for p in catalogue.parts if p.kind != "solid" or p.name == name)
    )
    scene = render_parts_scene(
        one, [name] * 16, demo_camera(), np.random.default_rng(seed), lighting
    )
    view = PlaneView.from_transform(demo_transform())

    def scores():
        located, _ = locate_parts(scene.image, Locator(view, one, PickOptions()))
        found = match(located, scene.truth)
        assert all(p is not None and p.cls in (name, "unknown") for _, p, _ in found)
        return [p.score if p.cls == name else math.inf for _, p, _ in found]

    return scores


@pytest.mark.slow
def test_back_lit_triangle_tips_are_rounded_by_the_blur(monkeypatch):
    """A back-lit triangular prism's 60 degree vertices, blurred by the lens and thresholded at
    half the step, are cut back 1.28 blur sigmas (``locate.vertex_cut``): with its predicted
    silhouette's vertices rounded so, every one of 16 (one colour in the catalogue, so told
    without it) is recognised within 1.5 sigma. The twins: the sharp polygon (no blur) scores
    some over 3 sigma (on the study's seeds a few over the acceptance's 6: unknown); a blur
    twice the camera's over-rounds them (some over 2 sigma)."""
    from metro.robot.vision import locate

    solids = [p for p in default_parts().parts if p.kind == "solid"]
    scores = _sixteen_scores(next(p.name for p in solids if p.shape == "tri_prism"), 7120, "back")
    blur = locate.BACK_BLUR_PX
    assert max(scores()) < 1.5
    monkeypatch.setattr(locate, "BACK_BLUR_PX", 0.0)
    assert max(scores()) > 3.0
    monkeypatch.setattr(locate, "BACK_BLUR_PX", 2 * blur)
    assert max(scores()) > 2.0


@pytest.mark.slow
def test_front_lit_triangle_tips_are_rounded_by_the_blur(monkeypatch):
    """Under the point lamp a triangular prism's outline is a blurred step thresholded too: with
    its predicted outline's vertices rounded by the front blur (``FRONT_VERTEX_BLUR_PX``) all
    16 of one colour (told by it from the others) are recognised within 3.5 sigma. The twin:
    the sharp polygon scores one over 5 (on the point tuning seeds two over the acceptance's 6:
    unknown)."""
    from metro.robot.vision import locate

    solids = [p for p in default_parts().parts if p.kind == "solid"]
    name = next(p.name for p in solids if p.shape == "tri_prism" and p.colour == "green")
    scores = _sixteen_scores(name, 7121, "point")
    assert max(scores()) < 3.5
    monkeypatch.setattr(locate, "FRONT_VERTEX_BLUR_PX", 0.0)
    assert max(scores()) > 5.0


@pytest.mark.slow
def test_front_lit_bolt_lengths(front_lit_bolts, monkeypatch):
    """A front-lit bolt's length from chords along its axis through its lit band (the edge fit
    off): within 1 % of nominal for every recognised bolt of the scene; from its two ends' edges
    (``edges.refine_bolt_length``, the edge fit on) within 0.5 %. The twin: the chords on lines
    about the footprint's axis (a quarter of the band's width either side) miss the narrow band
    where it is seen shifted by its height, and some length is over 5 % off."""
    from metro.robot.vision import locate

    catalogue, scene, view = front_lit_bolts

    def lengths(edge_fit=False):
        options = PickOptions(edge_fit=edge_fit)
        located, _ = locate_parts(scene.image, Locator(view, catalogue, options))
        return [
            p.deviation_pct["length"]
            for t, p, _ in match(located, scene.truth)
            if p is not None and p.cls == t.name and t.kind == "bolt"
        ]

    right = lengths()
    assert len(right) >= 8 and max(abs(v) for v in right) <= 1.0
    edged = lengths(edge_fit=True)
    assert len(edged) >= 8 and max(abs(v) for v in edged) <= 0.5

    band_offsets = locate._band_offsets

    def about_axis(band, centre, across):
        off = band_offsets(band, centre, across)
        return off - off[1]

    monkeypatch.setattr(locate, "_band_offsets", about_axis)
    assert max(abs(v) for v in lengths()) > 5.0


#: Point tuning bolts (seeds 100, 106, 108, 111, 112) whose head's shadow cuts them in two.
CUT_BOLTS = [
    ("M10x50 bolt", 202.7, 117.9, 178.5),
    ("M8x25 bolt", 231.2, 160.0, -124.1),
    ("M8x25 bolt", 309.2, 188.6, -136.6),
    ("M12x60 bolt", 245.0, 71.2, -150.3),
    ("M10x50 bolt", 309.5, 113.9, -112.2),
]


@pytest.mark.slow
def test_bolts_cut_in_two_by_their_heads_shadow(monkeypatch):
    """Under the point lamp, five bolts lying with their head toward the lamp: its shadow falls
    across the shank's first millimetres, and each is two blobs, the band and the head (each
    a fragment far from the bolt's centre: missed). Joined (``locate._joined_bolts``), at least
    four are one part each, within 2 mm of the centre, none of a wrong class. The twins: the
    join off, none is (two fragments each); the catalogue's bolts 8 mm longer (a wrong model),
    none is joined (its fits' poses do not hold both pieces or reach the shank's end)."""
    from metro.robot.vision import locate
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    scene = render_parts_scene(
        catalogue, CUT_BOLTS, demo_camera(), np.random.default_rng(7130), "point"
    )
    view = PlaneView.from_transform(demo_transform())

    def whole(parts):
        located, _ = locate_parts(scene.image, Locator(view, parts, PickOptions()))
        assert all(p.cls in ("unknown", *BOLTS) for p in located)
        for t, p, _ in match(located, scene.truth, within_mm=40.0):
            assert p is None or p.cls in (t.name, "unknown")
        near = [
            [p for p in located if math.dist((p.x_mm, p.y_mm), t.centre_mm) < 2.0]
            for t in scene.truth
        ]
        return sum(len(n) == 1 for n in near)

    assert whole(catalogue) >= 4
    longer = replace(
        catalogue,
        parts=tuple(
            replace(p, length=p.length + 8.0) if p.kind == "bolt" else p for p in catalogue.parts
        ),
    )
    assert whole(longer) == 0
    monkeypatch.setattr(locate, "JOIN_BOLTS", False)
    assert whole(catalogue) == 0
