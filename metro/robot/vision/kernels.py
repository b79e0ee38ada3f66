"""Compiled kernels of the pick core's per-blob geometry (numba, plain arrays in and out).

A back-lit frame's 30 blobs cost some 25 000 Python-level calls: each candidate's fit poses its
body, takes its pieces' hulls and their union's moments, four times, and every step of those is
a dozen numpy calls on a few dozen points, each costing more than its points. These kernels do
such a step in one call: the same formulas, one loop over the points. The region's sums
(:func:`region_moments`, :func:`edge_moment`, :func:`skew`) and the support function's
products run in another order than numpy's (pairwise, BLAS): numpy's to rounding (a few units
of the last place), not to the bit; the others do numpy's operations in its order, to the bit
(``tests/robot/vision/test_fast_paths.py`` checks each against the numpy code).

Compiled on first use and cached (``cache=True``: in ``__pycache__`` beside this file, reused by
every later process while this file is unchanged).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "chord_widths",
    "coverage_values",
    "edge_moment",
    "grey_histograms",
    "pose_project",
    "region_area",
    "region_moments",
    "skew",
    "strip_values",
    "support",
]


@njit(cache=True)
def _signed_edges(points: np.ndarray, ends: np.ndarray, signs: np.ndarray) -> tuple:
    """The polygons' edges (starts ``z``, ends ``b``, complex) with repeated vertices dropped,
    each edge's weight (its polygon's sign, times -1 for a clockwise polygon), their count ``m``
    (the arrays' first ``m`` entries hold them) and the kept vertices' sum: the first step of
    :func:`region_moments` and :func:`region_area`."""
    n = points.shape[0]
    z = np.empty(n, np.complex128)
    b = np.empty(n, np.complex128)
    weight = np.empty(n)
    m = 0
    start = 0
    total = 0j
    for k in range(len(ends)):
        end = ends[k]
        first = m
        for i in range(start, end):
            j = i + 1 if i + 1 < end else start
            if points[i, 0] != points[j, 0] or points[i, 1] != points[j, 1]:
                z[m] = complex(points[i, 0], points[i, 1])
                m += 1
        twice = 0.0
        for i in range(first, m):
            nxt = z[i + 1] if i + 1 < m else z[first]
            b[i] = nxt
            twice += z[i].real * nxt.imag - z[i].imag * nxt.real
        w = signs[k] if twice >= 0 else -signs[k]
        for i in range(first, m):
            weight[i] = w
            total += z[i]
        start = end
    return z, b, weight, m, total


@njit(cache=True)
def region_moments(points: np.ndarray, ends: np.ndarray, signs: np.ndarray, top: int) -> tuple:
    """The signed polygons' edges about the region's centroid and its integrals.

    ``points`` (n, 2) float64 mm: the polygons one after the other, polygon ``k`` ending (not
    inclusive) at ``ends[k]``, counted with ``signs[k]`` (each polygon's own area positive,
    whichever way it runs); a vertex equal to the next is dropped. Returns the edges' starts
    and ends (complex, relative to the centroid), each edge's weight (its polygon's sign, times
    -1 for a clockwise polygon), the area (<= 0: no region), the centroid (complex) and the
    integrals of ``(z - centroid)^n dA`` for n = 0..``top`` (entry 0 unused), by the
    triangle fan about the origin (``integral z^n dA = 2 S sum_k a^k b^(n-k) / ((n+1)(n+2))``).
    """
    z, b, weight, m, total = _signed_edges(points, ends, signs)
    z, b, weight = z[:m], b[:m], weight[:m]
    moments = np.zeros(top + 1, np.complex128)
    if m == 0:
        return z, b, weight, 0.0, 0j, moments
    origin = total / m
    s2 = np.empty(m)
    area2 = 0.0
    first_moment = 0j
    for i in range(m):
        z[i] -= origin
        b[i] -= origin
        s2[i] = (z[i].real * b[i].imag - z[i].imag * b[i].real) * weight[i]
        area2 += s2[i]
        first_moment += s2[i] * (z[i] + b[i])
    area = area2 / 2
    if area <= 0:
        return z, b, weight, area, origin, moments
    shift = first_moment / 6 / area
    for i in range(m):
        z[i] -= shift
        b[i] -= shift
        if top >= 1:  # the fan about the centroid now
            zi, bi = z[i], b[i]
            w = (zi.real * bi.imag - zi.imag * bi.real) * weight[i] / (zi - bi)
            zk, bk = zi, bi
            for p in range(1, top + 1):
                zk = zk * zi
                bk = bk * bi
                moments[p] += w * (zk - bk)
    for p in range(1, top + 1):
        moments[p] /= (p + 1) * (p + 2)
    return z, b, weight, area, origin + shift, moments


@njit(cache=True)
def region_area(points: np.ndarray, ends: np.ndarray, signs: np.ndarray) -> float:
    """:func:`region_moments`' area alone, its operations in its order (to the bit), without
    its edges and integrals: a front-lit bolt's band is solved for its area, thousands of
    unions of a few dozen points a frame, whose arrays cost more to hand back than the sums."""
    z, b, weight, m, total = _signed_edges(points, ends, signs)
    if m == 0:
        return 0.0
    origin = total / m
    area2 = 0.0
    for i in range(m):
        zi = z[i] - origin
        bi = b[i] - origin
        area2 += (zi.real * bi.imag - zi.imag * bi.real) * weight[i]
    return area2 / 2


@njit(cache=True)
def edge_moment(z: np.ndarray, b: np.ndarray, weight: np.ndarray, power: int) -> complex:
    """The integral of ``z^power dA`` (complex) over edges (:func:`region_moments`' first three
    results): its fan triangles' sums, as there."""
    out = 0j
    for i in range(len(z)):
        zi, bi = z[i], b[i]
        s2 = (zi.real * bi.imag - zi.imag * bi.real) * weight[i]
        w = s2 / (zi - bi)
        zk, bk = zi, bi
        for _ in range(power):
            zk = zk * zi
            bk = bk * bi
        out += w * (zk - bk)
    return out / ((power + 1) * (power + 2))


@njit(cache=True)
def skew(z: np.ndarray, b: np.ndarray, weight: np.ndarray, cos_a: float, sin_a: float) -> float:
    """The third moment along the axis (cos_a, sin_a) of the edges' region, up to a positive
    factor: ``sum S (xa^3 + xa^2 xb + xa xb^2 + xb^3)`` over the fan triangles, ``xa``, ``xb``
    the edge's ends along the axis (only its sign is used)."""
    out = 0.0
    for i in range(len(z)):
        # rotated by -axis: x along it, y across
        za = z[i] * complex(cos_a, -sin_a)
        zb = b[i] * complex(cos_a, -sin_a)
        s2 = (za.real * zb.imag - za.imag * zb.real) * weight[i]
        xa, xb = za.real, zb.real
        out += s2 * ((xa * xa + xb * xb) * (xa + xb))
    return out


@njit(cache=True)
def support(points: np.ndarray, cx: float, cy: float, directions: np.ndarray) -> np.ndarray:
    """The support function (k,) of ``points`` (n, 2) about (cx, cy) at ``directions`` (2, k)."""
    k = directions.shape[1]
    out = np.full(k, -np.inf)
    for i in range(points.shape[0]):
        x, y = points[i, 0] - cx, points[i, 1] - cy
        for j in range(k):
            h = x * directions[0, j] + y * directions[1, j]
            if h > out[j]:
                out[j] = h
    return out


@njit(cache=True)
def pose_project(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    cx: float,
    cy: float,
    cos_t: float,
    sin_t: float,
    camera: np.ndarray,
) -> np.ndarray:
    """Body points (x, y, z) mm at the footprint pose (cx, cy; yaw cos_t, sin_t) seen from
    ``camera`` (3,) mm, plane frame, and mapped onto the plane: (n, 2) float32 (the hulls are
    taken in float32)."""
    n = len(x)
    out = np.empty((n, 2), np.float32)
    ox, oy, h = camera[0], camera[1], camera[2]
    sx, sy = cx - ox, cy - oy
    for i in range(n):
        scale = h / (h - z[i])
        out[i, 0] = (x[i] * cos_t - y[i] * sin_t + sx) * scale + ox
        out[i, 1] = (x[i] * sin_t + y[i] * cos_t + sy) * scale + oy
    return out


@njit(cache=True)
def chord_widths(
    points: np.ndarray,
    ends: np.ndarray,
    cx: float,
    cy: float,
    cos_t: float,
    sin_t: float,
    at: np.ndarray,
) -> np.ndarray:
    """Widths across direction (cos_t, sin_t) of a union of convex polygons' cuts at offsets
    ``at`` along it from (cx, cy): from the first crossing to the last (NaN where a line
    crosses fewer than two edges). ``points``/``ends`` as :func:`region_moments`'."""
    out = np.empty(len(at))
    for q in range(len(at)):
        a = at[q]
        high, low, count = -np.inf, np.inf, 0
        start = 0
        for k in range(len(ends)):
            end = ends[k]
            for i in range(start, end):
                j = i + 1 if i + 1 < end else start
                rx, ry = points[i, 0] - cx, points[i, 1] - cy
                nx, ny = points[j, 0] - cx, points[j, 1] - cy
                x, y = rx * cos_t + ry * sin_t, -rx * sin_t + ry * cos_t
                xn, yn = nx * cos_t + ny * sin_t, -nx * sin_t + ny * cos_t
                if (x - a) * (xn - a) < 0:
                    ys = y + (a - x) / (xn - x) * (yn - y)
                    high = max(high, ys)
                    low = min(low, ys)
                    count += 1
            start = end
        out[q] = high - low if count >= 2 else np.nan
    return out


@njit(cache=True)
def strip_values(
    near: np.ndarray,
    values: np.ndarray,
    origin: tuple,
    affine: tuple,
    cuts: tuple,
    tables: tuple,
    centre: tuple,
    axis: tuple,
) -> np.ndarray:
    """The coverage ``values`` (float32, of the ``near`` pixels (bool (h, w)) row by row) of the
    pixels whose offset along ``axis`` from ``centre`` (mm on the plane) is within the strip
    ``cuts`` = (a0, a1, exact_mm), a0 <= offset < a1, in their order; 0-valued ones left out.

    A pixel (u, v) = (column, row) + ``origin`` (px) is at the offset ``o + gu u + gv v``
    (``affine`` = (o, gu, gv): the plane's map over a box is nearly affine); within ``exact_mm``
    of a cut it is mapped exactly instead: the bilinear table of :meth:`.view.PlaneView.lookup`
    (``tables`` = (x table, y table (rows, cols), step px)), the same operations."""
    x0, y0 = origin
    o, gu, gv = affine
    a0, a1, exact_mm = cuts
    tx, ty, step = tables
    cx, cy = centre
    ax_x, ax_y = axis
    rows, cols = tx.shape
    out = np.empty(len(values), np.float32)
    k = 0
    m = 0
    h, w = near.shape
    for r in range(h):
        for c in range(w):
            if not near[r, c]:
                continue
            value = values[k]
            k += 1
            if value == 0:
                continue
            u, v = float(c + x0), float(r + y0)
            along = o + gu * u + gv * v
            if abs(along - a0) < exact_mm or abs(along - a1) < exact_mm:
                fx, fy = u / step + 1.0, v / step + 1.0
                ix = min(max(int(fx), 0), cols - 2)
                iy = min(max(int(fy), 0), rows - 2)
                dx, dy = fx - ix, fy - iy
                ex, ey = 1 - dx, 1 - dy
                px = (tx[iy, ix] * ex + tx[iy, ix + 1] * dx) * ey + (
                    tx[iy + 1, ix] * ex + tx[iy + 1, ix + 1] * dx
                ) * dy
                py = (ty[iy, ix] * ex + ty[iy, ix + 1] * dx) * ey + (
                    ty[iy + 1, ix] * ex + ty[iy + 1, ix + 1] * dx
                ) * dy
                along = (px - cx) * ax_x + (py - cy) * ax_y
            if a0 <= along < a1:
                out[m] = value
                m += 1
    return out[:m]


@njit(cache=True)
def grey_histograms(
    gray: np.ndarray, ring: np.ndarray, eroded: np.ndarray, filled: np.ndarray
) -> tuple:
    """Two histograms (256 counts each, int64) of a box's grey levels (uint8 (h, w)) in one
    pass: of the pixels where ``ring`` is nonzero (the plate's), and of those where both
    ``eroded`` and ``filled`` are (the part's, well inside its outline); all (h, w) uint8."""
    plate = np.zeros(256, np.int64)
    part = np.zeros(256, np.int64)
    h, w = gray.shape
    for r in range(h):
        for c in range(w):
            g = gray[r, c]
            if ring[r, c] != 0:
                plate[g] += 1
            if eroded[r, c] != 0 and filled[r, c] != 0:
                part[g] += 1
    return plate, part


@njit(cache=True)
def coverage_values(gray: np.ndarray, pixels: np.ndarray, plate: float, part: float) -> np.ndarray:
    """``(plate - g) / (plate - part)`` in float32 (numpy's operations on a float32 array with
    Python floats) of the grey levels ``gray`` (uint8 (h, w)) where ``pixels`` (bool (h, w)),
    row by row."""
    out = np.empty(gray.size, np.float32)
    top = np.float32(plate)
    span = np.float32(plate - part)
    m = 0
    h, w = gray.shape
    for r in range(h):
        for c in range(w):
            if pixels[r, c]:
                out[m] = (top - np.float32(gray[r, c])) / span
                m += 1
    return out[:m]
