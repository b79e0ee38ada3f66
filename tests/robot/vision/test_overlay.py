"""The overlay's labels: each beside its part, none over another label, none off the image."""

from __future__ import annotations

import itertools

import cv2
import numpy as np

from metro.robot.vision.overlay import _overlap, place_labels

IMAGE = (640, 480)


def _mask(boxes) -> np.ndarray:
    """The parts' mask of parts that fill their boxes (x0, y0, x1, y1)."""
    mask = np.zeros(IMAGE[::-1], np.uint8)
    for x0, y0, x1, y1 in boxes:
        mask[y0:y1, x0:x1] = 1
    return mask


def _crowd() -> tuple[list, list, list]:
    """Twelve 30 px parts in two tight rows (12 px apart), each with a 150x18 px label: drawn at
    their centres the labels would all overlap their neighbours'."""
    centres = [(60 + 42 * i, 200 + 42 * j) for j in range(2) for i in range(6)]
    boxes = [(u - 15, v - 15, u + 15, v + 15) for u, v in centres]
    return [(150, 18)] * len(centres), boxes, centres


def _rects(corners, sizes):
    return [(x, y, x + w, y + h) for (x, y), (w, h) in zip(corners, sizes, strict=True)]


def test_crowded_labels_cover_no_other_label_and_stay_on_the_image():
    sizes, boxes, centres = _crowd()
    rects = _rects(place_labels(sizes, boxes, centres, _mask(boxes)), sizes)
    for a, b in itertools.combinations(rects, 2):
        assert _overlap(a, b) == 0, (a, b)
    for x0, y0, x1, y1 in rects:
        assert 0 <= x0 and 0 <= y0 and x1 <= IMAGE[0] and y1 <= IMAGE[1]


def test_twin_labels_drawn_at_their_centres_overlap():
    """What the overlay did before place_labels: each label 8 px right of and above its centre."""
    sizes, _, centres = _crowd()
    rects = _rects(
        [(u + 8, v - 8 - h) for (u, v), (_, h) in zip(centres, sizes, strict=True)], sizes
    )
    assert sum(_overlap(a, b) > 0 for a, b in itertools.combinations(rects, 2)) >= 10


def test_a_lone_label_sits_right_beside_its_part():
    corner = place_labels([(100, 20)], [(300, 200, 340, 240)], [(320, 220)], _mask([]), gap=6)
    assert corner == [(346, 210)]


def test_a_part_at_the_right_edge_gets_its_label_on_its_left():
    corner = place_labels([(100, 20)], [(600, 200, 636, 240)], [(618, 220)], _mask([]), gap=6)
    assert corner == [(494, 210)]


def test_a_label_stays_beside_its_part_over_a_corner_of_anothers_box(monkeypatch):
    """Its right-hand place covers a tenth of it with a neighbour's box, every other place near
    it more: it stays there rather than go a ring out (a long leader); twin: with moving out
    free it goes."""
    from metro.robot.vision import overlay

    boxes = [(300, 200, 340, 240), (440, 212, 500, 400), (160, 150, 300, 300), (280, 100, 360, 200)]
    boxes += [(280, 240, 360, 330)]
    centres = [(320, 220), (470, 306), (230, 225), (320, 150), (320, 285)]
    sizes = [(100, 20), (1, 1), (1, 1), (1, 1), (1, 1)]
    assert place_labels(sizes, boxes, centres, _mask(boxes), gap=6)[0] == (346, 210)
    monkeypatch.setattr(overlay, "RING_COST", 0.0)
    assert place_labels(sizes, boxes, centres, _mask(boxes), gap=6)[0] != (346, 210)


def test_a_label_beside_a_slanted_neighbour_covers_its_box_not_its_pixels():
    """A slanted bolt beside the part: its box covers the label's place on the right, its
    pixels (a band from the box's bottom-left to its top-right) do not, so the label stays there;
    twin: a parts mask of boxes (the old cost) sends it elsewhere."""
    boxes = [(300, 200, 340, 240), (350, 120, 600, 330)]
    centres = [(320, 220), (475, 225)]
    sizes = [(100, 20), (1, 1)]
    mask = np.zeros(IMAGE[::-1], np.uint8)
    cv2.line(mask, (350, 330), (600, 120), 1, 16)
    right = (346, 210)
    assert not mask[210:230, 346:446].any()  # the place on the right is table
    assert place_labels(sizes, boxes, centres, mask, gap=6)[0] == right
    assert place_labels(sizes, boxes, centres, _mask(boxes), gap=6)[0] != right
