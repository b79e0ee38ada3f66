"""Features of plane regions (mm): area, centroid, orientation, support function, extents.

The same estimators run on the observed outline (an image contour mapped to the plane) and on
the silhouette predicted for a catalogue part (:mod:`metro.robot.vision.silhouette`), so a
feature's difference between the two is the measurement, whatever bias the estimator has.

A region is a list of polygons with signs (+1 adds, -1 subtracts): a bolt's shank and head
(+1, +1) and their overlap (-1). Moments are integrals over the region computed exactly by a
triangle fan (Green's theorem): for the triangle (0, a, b), a and b complex,
``integral z^n dA = 2 S sum_k a^k b^(n-k) / ((n + 1)(n + 2))`` with ``S`` its signed area.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike

from metro.robot.vision import kernels

__all__ = ["Region", "region_of", "union_of_convex"]

#: Directions (unit vectors, (2, k)) at which support functions are compared.
N_DIRECTIONS = 36
DIRECTIONS = np.stack(
    [
        np.cos(np.arange(N_DIRECTIONS) * 2 * np.pi / N_DIRECTIONS),
        np.sin(np.arange(N_DIRECTIONS) * 2 * np.pi / N_DIRECTIONS),
    ]
)


def _stacked(polygons: tuple, signs: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The polygons' vertices one after the other (n, 2) float64, where each ends and its sign,
    as the kernels take them."""
    if len(polygons) == 1:
        points = polygons[0]
        if not points.flags.c_contiguous:
            points = np.ascontiguousarray(points)
        return points, np.array((len(points),)), np.array(signs)
    ends = np.array(tuple(itertools.accumulate(len(p) for p in polygons)))
    return np.concatenate(polygons), ends, np.array(signs)


@dataclass(frozen=True, eq=False)
class Region:
    """A plane region's features (mm, rad)."""

    polygons: tuple[np.ndarray, ...]
    signs: tuple[float, ...]
    area: float
    centroid: np.ndarray
    moments: dict  # n -> integral of (z - centroid)^n dA (complex), n in (2, 3, 4, 6)
    edges: tuple  # (start, end, weight) relative to the centroid
    _cache: dict = field(default_factory=dict, repr=False)  # angles, support: computed once

    def angle(self, symmetry: int) -> float | None:
        """Orientation (rad) of an n-fold symmetric region: arg(c_n) / n; None for a circle.

        For ``symmetry`` 1 (a bolt) the axis (from the second moment) pointing away from the
        heavier end's tail (the head side: the centroid lies toward the head, the long shank
        is the tail of the distribution along the axis).
        """
        if symmetry == 0:
            return None
        if symmetry not in self._cache:
            self._cache[symmetry] = self._angle(symmetry)
        return self._cache[symmetry]

    def moment(self, n: int) -> complex:
        """The integral of ``(z - centroid)^n dA`` (complex): :attr:`moments`' entry, computed
        the first time it is asked for when :func:`region_of` was not given ``n`` (the same to
        the bit)."""
        if n not in self.moments:
            self.moments[n] = kernels.edge_moment(*self.edges, n)
        return self.moments[n]

    def _angle(self, symmetry: int) -> float:
        if symmetry in (1, 2):
            m2 = self.moment(2)
            axis = 0.5 * math.atan2(m2.imag, m2.real)
            if symmetry == 2:
                return axis
            skew = kernels.skew(*self.edges, math.cos(axis), math.sin(axis))
            return axis if skew < 0 else axis + math.pi
        c = self.moment(symmetry)
        return math.atan2(c.imag, c.real) / symmetry

    def support(self) -> np.ndarray:
        """Support function (k,) mm about the centroid at :data:`DIRECTIONS` (of the hull)."""
        if "support" not in self._cache:  # an observed region is compared with many candidates
            pts = [p for p, s in zip(self.polygons, self.signs, strict=True) if s > 0]
            pts = np.ascontiguousarray(pts[0]) if len(pts) == 1 else np.concatenate(pts)
            x, y = self.centroid.tolist()
            self._cache["support"] = kernels.support(pts, x, y, DIRECTIONS)
        return self._cache["support"]

    def width_range(self) -> float:
        """The range (max - min, mm) of the widths (opposite support values' sums) over the
        directions' axes (computed once)."""
        if "width_range" not in self._cache:
            h = self.support()
            widths = h[: N_DIRECTIONS // 2] + h[N_DIRECTIONS // 2 :]
            self._cache["width_range"] = float(widths.max() - widths.min())
        return self._cache["width_range"]

    def extent(self, theta: float) -> tuple[float, float]:
        """(min, max) of the positive polygons' points along ``theta`` from the centroid."""
        pts = np.vstack([p for p, s in zip(self.polygons, self.signs, strict=True) if s > 0])
        x = (pts - self.centroid) @ [math.cos(theta), math.sin(theta)]
        return float(x.min()), float(x.max())


def region_of(
    polygons: Iterable[ArrayLike],
    signs: Iterable[float] | None = None,
    powers: Sequence[int] = (2, 3, 4, 6),
) -> Region:
    """Features of the region ``sum(sign * polygon)``; each polygon (m, 2) mm, any orientation
    (a polygon's own area counts positive). ValueError: no area."""
    polygons = tuple(np.asarray(p, dtype=np.float64) for p in polygons)
    signs = tuple(1.0 for _ in polygons) if signs is None else tuple(signs)
    top = max(powers) if powers else 0
    z, b, weight, area, centre, integrals = kernels.region_moments(*_stacked(polygons, signs), top)
    if area <= 0:
        raise ValueError("region has no area")
    moments = {n: complex(integrals[n]) for n in powers}
    return Region(
        polygons, signs, area, np.array([centre.real, centre.imag]), moments, (z, b, weight)
    )


def union_area(pieces: Sequence[np.ndarray]) -> float:
    """``union_of_convex(pieces, ()).area`` to the bit, without the centroid's moments (a
    front-lit bolt's band is solved for its area: thousands of them a frame)."""
    polys, signs = convex_union_terms(pieces)
    polys = tuple(np.asarray(p, dtype=np.float64) for p in polys)
    area = kernels.region_area(*_stacked(polys, tuple(signs)))
    if area <= 0:
        raise ValueError("region has no area")
    return area


def union_of_convex(pieces: Sequence[np.ndarray], powers: Sequence[int] = (2, 3, 4, 6)) -> Region:
    """The region of a union of convex polygons, overlaps counted once (two pieces at most
    overlap pairwise here: a bolt's shank and head)."""
    return region_of(*convex_union_terms(pieces), powers)


def convex_union_terms(pieces: Sequence[np.ndarray]) -> tuple[list, list]:
    """The union of convex polygons as signed polygons (the pieces, +1; their pairwise
    overlaps, -1), as :func:`region_of` takes them."""
    polys, signs = list(pieces), [1.0] * len(pieces)
    for i in range(len(pieces)):
        for j in range(i + 1, len(pieces)):
            area, inter = cv2.intersectConvexConvex(
                pieces[i].astype(np.float32), pieces[j].astype(np.float32)
            )
            if inter is not None and area > 0:
                polys.append(inter.reshape(-1, 2).astype(np.float64))
                signs.append(-1.0)
    return polys, signs
