"""Where each picked part goes: its class's bin, or a matching hole of a plate in the scene.

The dissertation's second system sorted coloured solids and assembled them into the holes of an
assembly plate (sphere into a circle, cube into a square, triangular prism into a triangle). metro
does the same: a solid goes into a hole of a plate seen in the same image when the hole has its
shape (:data:`HOLE_FOR`), is larger than the solid by at most :data:`MAX_CLEARANCE_MM` (the
hole's *measured* size against the solid's catalogue size; a hole smaller than the solid is not
forced) and is still free; of several, the tightest fit. Triangles and squares must also be
turned: the hole's yaw says how (its vertex / side normal, the same convention as a solid's yaw),
modulo the symmetry. A solid no hole takes (a hexagonal prism: the plate has no hexagonal hole;
or every fitting hole taken) goes to its bin, the reason kept. Every other part goes to the first
bin that takes it.

A bins file (TOML, ``--bins``)::

    [[bin]]
    name = "nuts"
    xyz_mm = [60.0, -60.0, 40.0]   # the bin's centre (x, y) and the TCP's drop height, world mm
    kinds = ["nut"]                 # and/or classes = ["M8 nut"], colours = ["red"]
    inner_mm = [44.0, 44.0]         # optional: inner sides along world x, y (default 44, 44)
    spot_mm = 40.0                  # optional: the drop spots' pitch (default: one, the centre)

A bin takes a part when each criterion it gives matches (kind, catalogue class, colour); the
first bin in file order that takes a part is its bin.

Drop spots: a bin with ``spot_mm`` is a grid of cells that size inside its inner area (as many
as fit along x and along y, the grid centred), and the k-th part a plan puts into the bin is let
go over the k-th cell's centre (:meth:`Bin.drop_mm`; first the row nearest the plate, y the
highest, along +x): each part's footprint clear of the walls and of the other spots when the
pitch is at least the footprint's largest width (a bin takes a part at any yaw). When there are
more parts than spots the count wraps around: the next part is let go over the first spot again,
onto what lies there (a second layer), as a bin of one spot always does; the place says which
spot and which round (``spot``, ``spots``, ``round``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Container, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from metro.errors import InputError

if TYPE_CHECKING:
    from metro.robot.parts import Catalogue, Part, Solid

__all__ = [
    "BIN_INNER_MM",
    "Bin",
    "DEFAULT_BINS",
    "HOLE_FOR",
    "MAX_CLEARANCE_MM",
    "bin_for",
    "fitting_hole",
    "load_bins",
    "plate_holes",
]

#: The hole shape each solid goes into (a hexagonal prism has none on the dissertation's plate).
HOLE_FOR = {"sphere": "circle", "cube": "square", "tri_prism": "triangle"}
#: A hole may be larger than the solid by at most this (mm): a looser one is another part's hole.
MAX_CLEARANCE_MM = 3.0
#: The period (deg) of a hole's yaw: a triangle 120, a square 90; a circle has none.
HOLE_PERIOD_DEG = {"circle": None, "triangle": 120.0, "square": 90.0}

_BIN_KEYS = ("name", "xyz_mm", "kinds", "classes", "colours", "inner_mm", "spot_mm")
#: A bin's inner sides (mm) unless its file gives them.
BIN_INNER_MM = 44.0
_KINDS = ("bolt", "nut", "washer", "solid", "plate")


@dataclass(frozen=True)
class Bin:
    """A place parts are dropped: its centre and drop height (world mm), which parts it takes,
    its inner sides (world x, y, mm) and the pitch of its drop spots (None: one, the centre)."""

    name: str
    xyz_mm: tuple[float, float, float]
    kinds: tuple[str, ...] = ()
    classes: tuple[str, ...] = ()
    colours: tuple[str, ...] = ()
    inner_mm: tuple[float, float] = (BIN_INNER_MM, BIN_INNER_MM)
    spot_mm: float | None = None

    def spots_mm(self) -> tuple[tuple[float, float], ...]:
        """The drop spots (x, y, world mm) in the order they are filled (module docstring)."""
        if self.spot_mm is None:
            return ((self.xyz_mm[0], self.xyz_mm[1]),)
        n = [max(1, math.floor(side / self.spot_mm + 1e-9)) for side in self.inner_mm]
        offsets = [[(i - (m - 1) / 2) * self.spot_mm for i in range(m)] for m in n]
        return tuple(
            (self.xyz_mm[0] + dx, self.xyz_mm[1] + dy)
            for dy in reversed(offsets[1])
            for dx in offsets[0]
        )

    def drop_mm(self, k: int) -> tuple[tuple[float, float, float], int, int]:
        """Where the ``k``-th part (from 0) put into the bin is let go (world mm), its spot
        (from 1) and round (from 1): the spots wrap around when there are more parts."""
        spots = self.spots_mm()
        x, y = spots[k % len(spots)]
        return (x, y, self.xyz_mm[2]), k % len(spots) + 1, k // len(spots) + 1

    def takes(self, part: Part) -> bool:
        """True when each criterion the bin gives matches ``part`` (a catalogue part)."""
        return (
            (not self.kinds or part.kind in self.kinds)
            and (not self.classes or part.name in self.classes)
            and (not self.colours or getattr(part, "colour", None) in self.colours)
        )

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "xyz_mm": list(self.xyz_mm),
            "kinds": list(self.kinds),
            "classes": list(self.classes),
            "colours": list(self.colours),
            "inner_mm": list(self.inner_mm),
            "spot_mm": self.spot_mm,
        }


def _row_of_bins(y_mm: float, z_mm: float, x0_mm: float, pitch_mm: float, specs) -> tuple:
    out = []
    for k, (name, criteria) in enumerate(specs):
        depth = criteria.get("inner_mm", (BIN_INNER_MM, BIN_INNER_MM))[1]
        # the bin's near wall where a one-spot bin's is: deeper bins reach away from the plate
        y = y_mm - (depth - BIN_INNER_MM) / 2
        out.append(Bin(name, (x0_mm + k * pitch_mm, y, z_mm), **criteria))
    return tuple(out)


#: The default solids' bins: one 40 mm spot wide (a 25 mm cube at any yaw is 35.4 mm across,
#: a triangular or hexagonal prism 28.9 mm), five deep.
SOLIDS_BIN = {"kinds": ("solid",), "inner_mm": (BIN_INNER_MM, 200.0), "spot_mm": 40.0}

#: metro's default bins: the dissertation's sorting (metal parts by kind, solids by colour), in a
#: row in front of the work plane's near edge, 50 mm apart, their near walls 38 mm from it, let go
#: of with the TCP 40 mm above the plane. The metal parts' bins (44 mm) have one spot (they lie
#: flat on each other; a 60 mm bolt is longer than the bin); the solids' (44 x 200 mm) five, the
#: first at world y = -58 mm (a one-spot bin's centre: -60), then 40 mm apart away from the
#: plate. Give a cell's own with ``--bins``.
DEFAULT_BINS = _row_of_bins(
    -60.0,
    40.0,
    25.0,
    50.0,
    (
        ("bolts", {"kinds": ("bolt",)}),
        ("nuts", {"kinds": ("nut",)}),
        ("washers", {"kinds": ("washer",)}),
        ("red solids", {**SOLIDS_BIN, "colours": ("red",)}),
        ("green solids", {**SOLIDS_BIN, "colours": ("green",)}),
        ("blue solids", {**SOLIDS_BIN, "colours": ("blue",)}),
        ("yellow solids", {**SOLIDS_BIN, "colours": ("yellow",)}),
    ),
)


def bin_for(part: Part, bins: Iterable[Bin]) -> Bin | None:
    """The first bin that takes ``part``, or None."""
    return next((b for b in bins if b.takes(part)), None)


def plate_holes(rows: list[dict], catalogue: Catalogue) -> list[dict]:
    """Every hole of every plate among ``rows`` (picks.json part rows of one image).

    Each: ``plate`` (the plate's id), ``index`` (0-based, catalogue order), ``shape``,
    ``x_mm``, ``y_mm``, ``yaw_deg`` (None for a circle), ``size_mm`` (measured).
    """
    out = []
    for row in rows:
        part = catalogue.by_name.get(row["class"])
        if part is None or part.kind != "plate" or not row.get("holes"):
            continue
        for k, hole in enumerate(row["holes"]):
            out.append(
                {
                    "plate": row["id"],
                    "index": k,
                    "shape": hole["shape"],
                    "x_mm": hole["x_mm"],
                    "y_mm": hole["y_mm"],
                    "yaw_deg": hole["yaw_deg"],
                    "size_mm": hole["size_mm"]["size"],
                }
            )
    return out


def fitting_hole(
    part: Solid, holes: list[dict], taken: Container[tuple[str, int]]
) -> tuple[dict | None, str | None]:
    """The free hole ``part`` (a solid) fits tightest, or None and why none fits.

    ``taken`` holds ``(plate, index)`` of the holes already filled.
    """
    if not holes:
        return None, None
    shape = HOLE_FOR.get(part.shape)
    if shape is None:
        return None, f"no hole takes a {part.shape.replace('_', ' ')}: the plate has none"
    same = [h for h in holes if h["shape"] == shape]
    if not same:
        return None, f"no {shape} hole in the scene's plate(s)"
    fits = [h for h in same if 0.0 < h["size_mm"] - part.size <= MAX_CLEARANCE_MM]
    if not fits:
        sizes = ", ".join(f"{h['size_mm']:.2f}" for h in same)
        return None, (
            f"no {shape} hole fits a {part.size:g} mm {part.shape.replace('_', ' ')} (holes of "
            f"{sizes} mm; a fit needs 0 < clearance <= {MAX_CLEARANCE_MM:g} mm)"
        )
    free = [h for h in fits if (h["plate"], h["index"]) not in taken]
    if not free:
        return None, f"every {shape} hole that fits is already filled"
    return min(free, key=lambda h: h["size_mm"] - part.size), None


# --- the bins file ----------------------------------------------------------------------------


def _strings(value, key: str, where: str, fail) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        fail(f"{where}: {key} must be a list of names")
    return tuple(value)


def parse_bins(text: str, path: str | Path, catalogue: Catalogue | None = None) -> tuple[Bin, ...]:
    """Read bins from TOML ``text`` (format in the module docstring); ``path`` for messages.

    With ``catalogue``, a class no catalogue part has is refused (a typo sorts nothing).
    """
    from metro.robot.parts import _key_line, _table_lines

    path = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path=path) from None
    starts = _table_lines(text, "bin")

    def fail(message, index=None, key=None):
        line = None
        if index is not None and index < len(starts):
            line = starts[index] if key is None else _key_line(text, starts[index], key)
        raise InputError(message, path=path, line=line)

    unknown = sorted(set(data) - {"bin"})
    if unknown:
        fail(f"unknown key {unknown[0]!r} (expected [[bin]] tables)")
    tables = data.get("bin")
    if not isinstance(tables, list) or not tables:
        fail("no bins: expected at least one [[bin]] table")
    bins: list[Bin] = []
    for i, table in enumerate(tables):
        where = f"bin {i + 1}"
        for key in table:
            if key not in _BIN_KEYS:
                fail(f"{where}: unknown key {key!r} (expected {', '.join(_BIN_KEYS)})", i, key)
        name = table.get("name")
        if not isinstance(name, str) or not name.strip() or len(name) > 80:
            fail(f"{where}: needs a name (one line, at most 80 characters)", i, "name")
        if any(ord(c) < 32 or ord(c) == 127 for c in name):
            fail(f"{where}: name must be one line of printable characters", i, "name")
        where = f"bin {name!r}"
        if any(b.name == name for b in bins):
            fail(f"duplicate bin name {name!r}", i, "name")
        xyz = table.get("xyz_mm")
        ok = (
            isinstance(xyz, list)
            and len(xyz) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in xyz)
            and all(math.isfinite(v) for v in xyz)
        )
        if not ok:
            fail(f"{where}: xyz_mm must be [x, y, z], three finite numbers in mm", i, "xyz_mm")
        criteria = {}
        for key in ("kinds", "classes", "colours"):
            if key in table:
                criteria[key] = _strings(
                    table[key], key, where, lambda m, k=key, i=i: fail(m, i, k)
                )
        if not criteria:
            fail(f"{where}: give kinds, classes or colours: which parts it takes", i)
        bad_kind = [k for k in criteria.get("kinds", ()) if k not in _KINDS]
        if bad_kind:
            fail(
                f"{where}: unknown kind {bad_kind[0]!r} (expected {', '.join(_KINDS)})",
                i,
                "kinds",
            )
        if catalogue is not None:
            bad = [c for c in criteria.get("classes", ()) if c not in catalogue.by_name]
            if bad:
                fail(f"{where}: no part {bad[0]!r} in the parts catalogue", i, "classes")
            bad = [c for c in criteria.get("colours", ()) if c not in catalogue.colours]
            if bad:
                fail(f"{where}: unknown colour {bad[0]!r}", i, "colours")
        geometry = {}
        if "inner_mm" in table:
            inner = table["inner_mm"]
            ok = (
                isinstance(inner, list)
                and len(inner) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in inner)
                and all(math.isfinite(v) and v > 0 for v in inner)
            )
            if not ok:
                fail(f"{where}: inner_mm must be [x, y], two positive numbers in mm", i, "inner_mm")
            geometry["inner_mm"] = tuple(float(v) for v in inner)
        if "spot_mm" in table:
            spot = table["spot_mm"]
            inner = geometry.get("inner_mm", (BIN_INNER_MM, BIN_INNER_MM))
            ok = isinstance(spot, int | float) and not isinstance(spot, bool)
            if not ok or not math.isfinite(spot) or not 0 < spot <= min(inner):
                fail(
                    f"{where}: spot_mm must be a number of mm, > 0 and at most the bin's inner "
                    f"sides ({inner[0]:g} x {inner[1]:g} mm)",
                    i,
                    "spot_mm",
                )
            geometry["spot_mm"] = float(spot)
        bins.append(Bin(name, tuple(float(v) for v in xyz), **criteria, **geometry))
    return tuple(bins)


def load_bins(path: str | Path, catalogue: Catalogue | None = None) -> tuple[Bin, ...]:
    """Read a bins file (TOML); refuses bad files naming the file, the line and the key."""
    from metro.io.text import read_text

    return parse_bins(read_text(path, "bins file (TOML)"), path, catalogue)
