"""Draw what pick found onto its image: outlines, classes, centres, yaw arrows (PNG-ready BGR)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from metro.robot.vision.locate import Located
    from metro.robot.vision.view import PlaneView

__all__ = ["draw_overlay", "place_labels", "printable"]

KNOWN = (60, 200, 60)
UNKNOWN = (40, 40, 230)
NOT_PICKABLE = (0, 170, 255)
#: What moving a label one ring further from its part costs, as a share of its area covering
#: other parts (:func:`place_labels`).
RING_COST = 0.35


def printable(text: str, limit: int = 40) -> str:
    """Text safe to draw with OpenCV's Hershey fonts (ASCII letters only; anything else is '?')."""
    out = "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text))
    return out if len(out) <= limit else out[: limit - 3] + "..."


def draw_overlay(
    image: np.ndarray, rows: list[dict], located: Sequence[Located], view: PlaneView
) -> np.ndarray:
    """A BGR copy of ``image`` with each located part drawn; ``rows`` are the picks.json parts."""
    canvas = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    h, w = canvas.shape[:2]
    scale = max(0.4, w / 2400)
    for row, loc in zip(rows, located, strict=True):
        colour = _colour(row)
        cv2.polylines(canvas, [loc.outline_px.reshape(-1, 1, 2).astype(np.int32)], True, colour, 2)
        u, v = (int(round(c)) for c in row["px"])
        cv2.drawMarker(canvas, (u, v), colour, cv2.MARKER_CROSS, 14, 2)
        if loc.theta is not None:
            # the yaw arrow: the plane direction mapped into the image by the local Jacobian
            p0 = np.array([[float(u), float(v)]])
            J = np.empty((2, 2))
            for axis in range(2):
                d = np.zeros((1, 2))
                d[0, axis] = 2.0
                J[:, axis] = ((view.lookup(p0 + d, (w, h)) - view.lookup(p0 - d, (w, h))) / 4.0)[0]
            direction = np.linalg.solve(J, [math.cos(loc.theta), math.sin(loc.theta)])
            direction /= np.linalg.norm(direction)
            tip = (int(round(u + 40 * direction[0])), int(round(v + 40 * direction[1])))
            cv2.arrowedLine(canvas, (u, v), tip, colour, 2, tipLength=0.3)
    labels = [_label(row) for row in rows]
    thickness = 4  # the dark halo's: what the label covers
    sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness) for t in labels]
    boxes = [_box(loc.outline_px) for loc in located]
    centres = [tuple(int(round(c)) for c in row["px"]) for row in rows]
    parts = np.zeros((h, w), np.uint8)
    cv2.fillPoly(parts, [np.round(loc.outline_px).astype(np.int32) for loc in located], 1)
    gap = int(6 * scale)
    corners = place_labels(
        [(tw, th + base) for (tw, th), base in sizes], boxes, centres, parts, gap=gap
    )
    for row, text, (x, y), ((tw, th), base), box, (u, v) in zip(
        rows, labels, corners, sizes, boxes, centres, strict=True
    ):
        colour = _colour(row)
        rect = (x, y, x + tw, y + th + base)
        if _distance(rect, box) > gap + 1:  # moved away from its part: a leader says whose
            near = (min(max(u, x), x + tw), min(max(v, y), y + th + base))
            cv2.line(canvas, (u, v), near, colour, 1, cv2.LINE_AA)
        for ink, width in (((0, 0, 0), thickness), (colour, 1)):
            cv2.putText(
                canvas, text, (x, y + th), cv2.FONT_HERSHEY_SIMPLEX, scale, ink, width, cv2.LINE_AA
            )
    return canvas


def _colour(row: dict) -> tuple[int, int, int]:
    return UNKNOWN if row["class"] == "unknown" else KNOWN if row["pickable"] else NOT_PICKABLE


def _label(row: dict) -> str:
    label = f"{row['id']} {row['class']}"
    if row["yaw_deg"] is not None:
        label += f" {row['yaw_deg']:.1f}deg"
    return printable(label)


def _box(outline_px: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of an outline, pixels."""
    x0, y0 = np.floor(outline_px.min(axis=0)).astype(int)
    x1, y1 = np.ceil(outline_px.max(axis=0)).astype(int)
    return int(x0), int(y0), int(x1), int(y1)


def place_labels(
    sizes: Sequence[tuple[int, int]],
    boxes: Sequence[tuple[int, int, int, int]],
    centres: Sequence[tuple[int, int]],
    parts: np.ndarray,
    gap: int = 6,
) -> list[tuple[int, int]]:
    """The top-left corner of each label (``sizes``: width, height), placed in turn where it
    covers the least of the labels placed before it, the parts (``parts``: the image's mask,
    non-zero where a part is) and the image's outside: beside its own part's box (x0, y0, x1,
    y1) first (right, left, above, below), then further out. Crowded scenes overlapped their
    labels when each was drawn at its centre. The parts' pixels count, not their boxes: a
    slanted bolt's box is mostly table."""
    h, w = parts.shape
    covered = cv2.integral((parts != 0).astype(np.uint8))  # covered[y, x]: part pixels above-left
    placed: list[tuple[int, int, int, int]] = []
    corners = []
    for (tw, th), (x0, y0, x1, y1), (u, v) in zip(sizes, boxes, centres, strict=True):
        candidates = []
        for ring in range(4):  # 0: touching the part's box, then one label height further out
            d = gap + ring * (th + gap)
            candidates += [
                (x1 + d, v - th // 2),  # right
                (x0 - d - tw, v - th // 2),  # left
                (u - tw // 2, y0 - d - th),  # above
                (u - tw // 2, y1 + d),  # below
                (x1 + d, y0 - d - th),  # the four corners
                (x0 - d - tw, y0 - d - th),
                (x1 + d, y1 + d),
                (x0 - d - tw, y1 + d),
            ]
        # each ring out costs as much as covering RING_COST of the label's area with parts: a
        # label stays near its part unless that hides much of another (long leaders cross); its
        # own part is never under a candidate (they lie outside its box)
        costs = [
            _cost((x, y, x + tw, y + th), placed, covered) + RING_COST * tw * th * (i // 8)
            for i, (x, y) in enumerate(candidates)
        ]
        best = candidates[int(np.argmin(costs))]  # the first of the cheapest: the nearest place
        corners.append(best)
        placed.append((best[0], best[1], best[0] + tw, best[1] + th))
    return corners


def _cost(
    rect: tuple[int, int, int, int],
    labels: Sequence[tuple[int, int, int, int]],
    covered: np.ndarray,
) -> float:
    """What a label at ``rect`` hides: off the image is worst, another label next, a part's pixel
    least (``covered``: the parts mask's integral image)."""
    h, w = covered.shape[0] - 1, covered.shape[1] - 1
    area = (rect[2] - rect[0]) * (rect[3] - rect[1])
    x0, y0 = min(max(rect[0], 0), w), min(max(rect[1], 0), h)
    x1, y1 = min(max(rect[2], 0), w), min(max(rect[3], 0), h)
    inside = (x1 - x0) * (y1 - y0)
    parts = covered[y1, x1] - covered[y0, x1] - covered[y1, x0] + covered[y0, x0]
    return 100.0 * (area - inside) + 10.0 * sum(_overlap(rect, r) for r in labels) + float(parts)


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> int:
    """The area two rectangles (x0, y0, x1, y1) share."""
    dx = min(a[2], b[2]) - max(a[0], b[0])
    dy = min(a[3], b[3]) - max(a[1], b[1])
    return max(dx, 0) * max(dy, 0)


def _distance(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    """The gap between two rectangles (x0, y0, x1, y1); 0 where they touch or overlap."""
    dx = max(b[0] - a[2], a[0] - b[2], 0)
    dy = max(b[1] - a[3], a[1] - b[3], 0)
    return math.hypot(dx, dy)
