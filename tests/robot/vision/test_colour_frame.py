"""Two exposures of one unmoved scene (issue 11): the geometry from the back-lit frame (the
silhouette), the coloured solids' colours from a front-lit (diffuse) frame of the same camera.

Rendered by ``metro.sim.parts_scene.render_lit_scenes`` (one placement, two lightings) and
picked with the demo cell's certified ``camera`` transform. Acceptance: every part recognised,
the solids by their colour. Twins: a colour frame that is not this scene's (another placement,
the same one shifted, the back-lit frame itself) leaves the solids ``unknown`` with the reason,
never a wrong class. Seeds not used while tuning.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.pick_study import demo_transform, match
from metro.robot.parts import default_parts
from metro.robot.vision.locate import Locator, PickOptions, locate_parts
from metro.robot.vision.view import PlaneView

SEED = 7110
SOLIDS = (
    "red cube", "blue cube", "green hexagonal prism", "yellow hexagonal prism",
    "red triangular prism", "green triangular prism", "blue sphere", "yellow sphere",
)  # fmt: skip
METAL = ("M8 nut", "M10 washer", "M8x40 bolt")


@pytest.fixture(scope="module")
def pair():
    from metro.sim.parts_scene import demo_camera, render_lit_scenes

    catalogue = default_parts()
    back, colour = render_lit_scenes(
        catalogue, [*SOLIDS, *METAL], demo_camera(), np.random.default_rng(SEED)
    )
    locator = Locator(PlaneView.from_transform(demo_transform()), catalogue, PickOptions())
    return catalogue, back, colour, locator


def _tally(located, truth):
    right, unknown, wrong = [], [], []
    for t, p, _d in match(located, truth):
        assert p is not None, t.name  # every part is segmented (back light)
        if p.cls == t.name:
            right.append(t.name)
        elif p.cls == "unknown":
            unknown.append((t.name, p.reason))
        else:
            wrong.append((t.name, p.cls))
    return right, unknown, wrong


@pytest.mark.slow
def test_the_colour_frame_names_every_solid(pair):
    catalogue, back, colour, locator = pair
    assert back.lighting == "back" and colour.lighting == "diffuse"
    located, lighting = locate_parts(back.image, locator, colour.image)
    assert lighting == "back"
    right, unknown, wrong = _tally(located, back.truth)
    assert sorted(right) == sorted([*SOLIDS, *METAL]), unknown
    for p in located:
        if p.kind == "solid":
            assert p.colour == catalogue.by_name[p.cls].colour


@pytest.mark.slow
def test_without_it_the_solids_are_unknown_not_guessed(pair):
    _catalogue, back, _colour, locator = pair
    right, unknown, wrong = _tally(locate_parts(back.image, locator)[0], back.truth)
    assert sorted(right) == sorted(METAL) and not wrong
    assert sorted(n for n, _ in unknown) == sorted(SOLIDS)
    assert all("its colour is not visible" in why for _, why in unknown)


def _another_scene():
    from metro.sim.parts_scene import demo_camera, render_lit_scenes

    return render_lit_scenes(
        default_parts(), [*SOLIDS, *METAL], demo_camera(), np.random.default_rng(SEED + 1)
    )[1].image


@pytest.mark.slow
@pytest.mark.parametrize(
    "frame",
    [
        pytest.param(lambda c, b: _another_scene(), id="another-scene"),
        pytest.param(lambda c, b: np.roll(c, 25, axis=1), id="shifted-25px"),
        pytest.param(lambda c, b: np.roll(c, -12, axis=0), id="shifted-12px"),
        pytest.param(lambda c, b: b, id="the-back-lit-frame"),
    ],
)
def test_a_colour_frame_of_another_scene_is_caught(pair, frame):
    """The twin: nothing silently wrong; the solids the frame does not show where the back
    light does are unknown, with the reason."""
    _catalogue, back, colour, locator = pair
    located, _ = locate_parts(back.image, locator, frame(colour.image, back.image))
    right, unknown, wrong = _tally(located, back.truth)
    assert not wrong
    assert set(METAL) <= set(right)  # the metal's geometry is the back light's
    assert len(unknown) >= 4, right
    for _name, why in unknown:
        assert "is it of this scene, unmoved?" in why, why


# --- the consistency check alone, on a drawn frame (fast) ------------------------------------


def _drawn(shift_px: int = 0, colour_bgr=(40, 40, 200), cover: float = 1.0):
    """A back-lit mask of one 60 px square blob and a colour frame: a grey table with the
    square painted (red by default) ``shift_px`` to the right, only its left ``cover`` share."""
    import cv2

    from metro.robot.vision.segment import Blob, find_blobs

    mask = np.zeros((200, 300), np.uint8)
    mask[70:130, 100:160] = 255
    (blob,) = find_blobs(mask)
    assert isinstance(blob, Blob)
    frame = np.full((200, 300, 3), 90, np.uint8)
    x0 = 100 + shift_px
    cv2.rectangle(frame, (x0, 70), (x0 + int(60 * cover) - 1, 129), colour_bgr, -1)
    return blob, frame, mask


def _colour_of(blob, frame, mask):
    from types import SimpleNamespace

    return Locator._colour_of_frame(SimpleNamespace(catalogue=default_parts()), blob, frame, mask)


def test_a_colour_frame_that_shows_the_blob_gives_its_colour():
    assert _colour_of(*_drawn()) == ("red", "")
    assert _colour_of(*_drawn(2)) == ("red", "")  # within the 3 px erosion: no matter


@pytest.mark.parametrize(
    ("frame", "why"),
    [
        pytest.param(dict(shift_px=12), "beyond its outline", id="shifted-12px"),
        pytest.param(dict(cover=0.5), "shows 5", id="half-painted"),  # 5x% red there
        pytest.param(dict(colour_bgr=(90, 90, 90)), "no catalogue colour", id="grey-table"),
    ],
)
def test_a_colour_frame_that_does_not_show_it_there_gives_none(frame, why):
    """The twin: the frame is not of this scene (or it moved): no colour, with the reason."""
    colour, reason = _colour_of(*_drawn(**frame))
    assert colour is None and why in reason and "is it of this scene, unmoved?" in reason


@pytest.fixture(scope="module")
def plate_locator():
    """The demo transform's locator and a blank back-lit plate (no blob: nothing to colour)."""
    catalogue = default_parts()
    locator = Locator(PlaneView.from_transform(demo_transform()), catalogue, PickOptions())
    return np.full((1080, 1920, 3), 230, np.uint8), locator


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        pytest.param(
            np.zeros((540, 960, 3), np.uint8),
            r"\(540, 960, 3\) uint8.*\(1080, 1920, 3\)",
            id="smaller",
        ),
        pytest.param(np.zeros((1180, 2020, 3), np.uint8), r"\(1180, 2020, 3\)", id="larger"),
        pytest.param(np.zeros((1080, 1920), np.uint8), r"\(1080, 1920\) uint8", id="grey"),
        pytest.param(np.zeros((1080, 1920, 4), np.uint8), r"\(1080, 1920, 4\)", id="four-channel"),
        pytest.param(
            np.zeros((1080, 1920, 3), np.float32), r"\(1080, 1920, 3\) float32", id="float"
        ),
    ],
)
def test_a_colour_frame_not_of_the_image_shape_is_refused(plate_locator, frame, message):
    """The API's check (the CLI's is ``read_colour_image``): a smaller frame crashed in OpenCV
    (or indexed out of the box), a larger one was silently read at the wrong pixels."""
    from metro.errors import InputError

    image, locator = plate_locator
    with pytest.raises(InputError, match=r"colour_image is " + message):
        locate_parts(image, locator, frame)


def test_a_colour_frame_of_the_image_shape_is_taken(plate_locator):
    """The twin: a BGR uint8 frame of the image's size passes the check (a blank plate: no part)."""
    image, locator = plate_locator
    assert locate_parts(image, locator, np.full_like(image, 40)) == ([], "back")
