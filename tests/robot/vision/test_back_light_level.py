"""The back light's level (``segment.midpoint_level``) when the parts are few pixels.

Otsu's split needs two classes. A lone small part (an M6 washer: ~1800 of 2 million pixels) is
no class: Otsu split the plate's own shading instead (metro's back-lit plate is 197-243 with the
lens' vignetting), the plate's darker edge became one frame-wide blob cut by the border and
the part was swallowed in it; an empty plate was one part "cut by the image border". Now a
silhouette must be darker than half the plate, or there is none.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest

from metro.robot.vision import segment as seg


@functools.cache
def _plate() -> np.ndarray:
    h, w = 1080, 1920
    v, u = np.mgrid[0:h, 0:w]
    r2 = ((u - w / 2) ** 2 + (v - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    plate = 243.0 - 46.0 * r2 + np.random.default_rng(0).normal(0.0, 1.5, (h, w))
    return np.clip(np.round(plate), 0, 255).astype(np.uint8)


def _shaded_plate(discs=()):
    """A back-lit plate as metro renders it (243 at the centre, 197 at the corners, noise 1.5
    levels) with dark discs (u, v, radius px) at level 3."""
    gray = _plate().copy()
    for cu, cv, radius in discs:
        cv2.circle(gray, (cu, cv), radius, 3, -1)
    return gray


def _blobs(gray):
    mask = seg.foreground(gray, "back", seg.SegmentOptions(lighting="back"))
    return [b for b in seg.find_blobs(mask) if cv2.contourArea(b.outer.astype(np.float32)) > 50]


def _otsu_midpoint(gray):
    """The level before: the midpoint of Otsu's two classes' medians, whatever they are."""
    hist = cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel()
    level, _ = cv2.threshold(gray[::4, ::4], 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    k = int(level) + 1
    low, high = np.cumsum(hist[:k]), np.cumsum(hist[k:])
    return (np.searchsorted(low, low[-1] / 2) + k + np.searchsorted(high, high[-1] / 2)) / 2


def test_an_empty_shaded_plate_has_no_part():
    gray = _shaded_plate()
    assert seg.midpoint_level(gray) < gray.min()
    assert _blobs(gray) == []


def test_a_lone_small_part_on_a_shaded_plate_is_found_whole():
    gray = _shaded_plate([(300, 850, 24)])
    (blob,) = _blobs(gray)
    assert not blob.touches_border
    area = cv2.contourArea(blob.outer.astype(np.float32))
    assert area == pytest.approx(np.pi * 24**2, rel=0.05)
    assert 100 < seg.midpoint_level(gray) < 140  # halfway between the disc (3) and the plate


def test_twin_otsus_split_of_the_shading_swallows_the_part():
    """The level before (Otsu's classes whatever they are) on the same frame: inside the plate's
    shading, so the frame's darker edge is a blob cut by the border with the part in it."""
    gray = _shaded_plate([(300, 850, 24)])
    level = _otsu_midpoint(gray)
    assert level > 200
    _, mask = cv2.threshold(gray, level, 255, cv2.THRESH_BINARY_INV)
    assert any(b.touches_border for b in seg.find_blobs(mask))


def test_with_parts_enough_for_a_class_the_level_is_otsus_midpoint():
    """Unchanged where Otsu's dark class is the parts' (many parts: the usual scene)."""
    discs = [(200 + 160 * i, 200 + 140 * j, 40) for i in range(10) for j in range(5)]
    gray = _shaded_plate(discs)
    assert seg.midpoint_level(gray) == _otsu_midpoint(gray)
    assert len(_blobs(gray)) == len(discs)


@pytest.mark.slow
@pytest.mark.parametrize(("parts", "seed"), [([], 1), (["M6 washer"], 3), (["M6 nut"], 8)])
def test_a_rendered_back_lit_scene_of_one_small_part_or_none(parts, seed):
    """metro's own renderer: an M6 washer or nut alone is recognised (before: swallowed, the
    only part reported a frame-wide unknown cut by the border); an empty plate has no part."""
    from bench.pick_study import demo_transform
    from metro.robot.parts import default_parts
    from metro.robot.vision.locate import Locator, PickOptions, locate_parts
    from metro.robot.vision.view import PlaneView
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    scene = render_parts_scene(catalogue, parts, demo_camera(), np.random.default_rng(seed), "back")
    locator = Locator(PlaneView.from_transform(demo_transform()), catalogue, PickOptions())
    located, lighting = locate_parts(scene.image, locator)
    assert lighting == "back"
    assert [p.cls for p in located] == parts
    for p, t in zip(located, scene.truth, strict=True):
        assert np.hypot(p.x_mm - t.centre_mm[0], p.y_mm - t.centre_mm[1]) < 0.05
