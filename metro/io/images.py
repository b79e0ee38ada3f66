"""Reading images for detection: one function, one clear error per unreadable file.

Before anything is decoded, the file's header is read (PNG, JPEG, TIFF, BMP, GIF, PGM/PPM) and
its pixel count checked against a cap: a 24 KB PNG can claim 4000 x 4000 px, which detection
turns into gigabytes and minutes, and a header claiming 60000 x 60000 px would otherwise reach
OpenCV's own limit as an internal error. The cap is :data:`DEFAULT_MAX_IMAGE_PIXELS`, changed
with the environment variable ``METRO_MAX_IMAGE_PIXELS`` (or ``max_pixels=``). Whatever the
decoder says on the C-level stderr (``libpng error: ...``) is captured and becomes part of the
one error message, never a second line.
"""

from __future__ import annotations

import os
import re
import struct
import tempfile
from pathlib import Path

import numpy as np

from metro.errors import InputError

__all__ = [
    "DEFAULT_MAX_IMAGE_PIXELS",
    "MAX_PIXELS_ENV",
    "image_size",
    "max_image_pixels",
    "read_image",
]

# 12 MP (4000 x 3000): every camera in metro's examples and data sets is below 5 MP. Detection
# costs about 200 bytes of memory per pixel (bench/bench_memory.py), so 12 MP is ~2.4 GB.
DEFAULT_MAX_IMAGE_PIXELS = 12_000_000
MAX_PIXELS_ENV = "METRO_MAX_IMAGE_PIXELS"
FORMATS = "PNG, JPEG, TIFF, BMP, GIF, PGM/PPM"


def max_image_pixels() -> int:
    """The pixel cap: ``$METRO_MAX_IMAGE_PIXELS`` if set (a whole number > 0), else the default."""
    text = os.environ.get(MAX_PIXELS_ENV)
    if text is None or not text.strip():
        return DEFAULT_MAX_IMAGE_PIXELS
    try:
        value = int(text.strip().replace("_", ""))
    except ValueError:
        value = 0
    if value <= 0:
        raise InputError(
            f"environment variable {MAX_PIXELS_ENV}={text!r}: expected a whole "
            f"number of pixels > 0 (default {DEFAULT_MAX_IMAGE_PIXELS})"
        )
    return value


def _png_size(head: bytes) -> tuple[int, int]:
    if len(head) < 24 or head[12:16] != b"IHDR":
        raise ValueError("no IHDR chunk")
    return struct.unpack(">II", head[16:24])


def _gif_size(head: bytes) -> tuple[int, int]:
    if len(head) < 10:
        raise ValueError("header too short")
    return struct.unpack("<HH", head[6:10])


def _bmp_size(head: bytes) -> tuple[int, int]:
    if len(head) < 26:
        raise ValueError("header too short")
    (dib,) = struct.unpack("<I", head[14:18])
    if dib == 12:  # BITMAPCOREHEADER: 16-bit sizes
        return struct.unpack("<HH", head[18:22])
    w, h = struct.unpack("<ii", head[18:26])
    return abs(w), abs(h)  # a negative height means top-down rows


def _pnm_size(head: bytes) -> tuple[int, int]:
    text = re.sub(rb"#[^\n]*", b" ", head[2:200])
    tokens = text.split()
    if len(tokens) < 2:
        raise ValueError("header too short")
    return int(tokens[0]), int(tokens[1])


def _jpeg_size(data: bytes) -> tuple[int, int]:
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            raise ValueError("bad marker")
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            pos += 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if pos + 9 > len(data):
                break
            h, w = struct.unpack(">HH", data[pos + 5 : pos + 9])
            return w, h
        if marker == 0xDA or length < 2:
            break
        pos += 2 + length
    raise ValueError("no frame header (SOF) before the image data")


def _tiff_size(data: bytes) -> tuple[int, int]:
    e = "<" if data[:2] == b"II" else ">"
    if data[2:4] == struct.pack(e + "H", 43):  # BigTIFF
        (offset,) = struct.unpack(e + "Q", data[8:16])
        (count,) = struct.unpack(e + "Q", data[offset : offset + 8])
        entry, start, fmt = 20, offset + 8, "HHQQ"
    else:
        (offset,) = struct.unpack(e + "I", data[4:8])
        (count,) = struct.unpack(e + "H", data[offset : offset + 2])
        entry, start, fmt = 12, offset + 2, "HHII"
    sizes = {}
    for k in range(min(count, 4096)):
        at = start + k * entry
        tag, kind, _, value = struct.unpack(e + fmt, data[at : at + entry])
        if tag in (256, 257):
            if kind == 3:  # SHORT, left-justified in the value field
                (value,) = struct.unpack(e + "H", data[at + 8 : at + 10])
            sizes[tag] = value
    if 256 not in sizes or 257 not in sizes:
        raise ValueError("no ImageWidth/ImageLength tags")
    return sizes[256], sizes[257]


def image_size(data: bytes) -> tuple[str, int, int]:
    """(format, width, height) from an image file's header, without decoding it.

    Raises ``ValueError`` for an unknown format or a header that cannot be read.
    """
    readers = (
        (b"\x89PNG\r\n\x1a\n", "PNG", _png_size),
        (b"\xff\xd8", "JPEG", _jpeg_size),
        (b"II*\x00", "TIFF", _tiff_size),
        (b"MM\x00*", "TIFF", _tiff_size),
        (b"II+\x00", "TIFF", _tiff_size),
        (b"MM\x00+", "TIFF", _tiff_size),
        (b"BM", "BMP", _bmp_size),
        (b"GIF87a", "GIF", _gif_size),
        (b"GIF89a", "GIF", _gif_size),
        (b"P2", "PGM", _pnm_size),
        (b"P5", "PGM", _pnm_size),
        (b"P3", "PPM", _pnm_size),
        (b"P6", "PPM", _pnm_size),
    )
    for magic, name, reader in readers:
        if data.startswith(magic):
            try:
                width, height = reader(data)
            except (struct.error, ValueError, IndexError) as exc:
                raise ValueError(f"{name} file with an unreadable header ({exc})") from None
            return name, int(width), int(height)
    raise ValueError(f"not an image metro reads (expected {FORMATS})")


def _truncated(kind: str, data: bytes) -> bool:
    """The file ends before its format's end marker (a cut download or copy)."""
    if kind == "PNG":
        return b"IEND" not in data[-64:]
    if kind == "JPEG":
        return b"\xff\xd9" not in data[-1024:]
    return False


def _decode_capturing_stderr(buffer: np.ndarray, colour: bool = False):
    """cv2.imdecode with the C-level stderr (libpng, libjpeg, libtiff) captured, not shown."""
    import cv2

    with tempfile.TemporaryFile() as capture:
        saved = os.dup(2)
        try:
            os.dup2(capture.fileno(), 2)
            # the stored depth kept either way: a caller that needs 8 bits checks the dtype
            # (cv2's IMREAD_COLOR alone scales a 16-bit file down, silently)
            flags = (cv2.IMREAD_COLOR if colour else cv2.IMREAD_GRAYSCALE) | cv2.IMREAD_ANYDEPTH
            image = cv2.imdecode(buffer, flags)
        except cv2.error as exc:
            image, said = None, str(exc).strip().splitlines()[-1:]
        else:
            said = []
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        capture.seek(0)
        said = [*capture.read().decode("utf-8", "replace").split("\n"), *said]
    return image, " ".join(s.strip() for s in said if s.strip())


def read_image(path: str | Path, max_pixels: int | None = None, colour: bool = False) -> np.ndarray:
    """Read an image file as an 8- or 16-bit grey array (h, w), or 8- or 16-bit BGR (h, w, 3).

    Parameters
    ----------
    path : str or Path
        A PNG, JPEG, TIFF, BMP, GIF or PGM/PPM file.
    max_pixels : int, optional
        Refuse images with more pixels (default :func:`max_image_pixels`), checked in the
        header before decoding.
    colour : bool
        Decode as BGR, at the file's depth (a grey file is expanded to three equal channels).

    Raises
    ------
    InputError
        The file is missing, is not an image metro can decode, is truncated or corrupt, is
        empty, or has more pixels than the cap. The message names the file.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError("is a folder; expected an image file", path=p)
    if not p.is_file():
        raise InputError("no such image file", path=p)
    cap = max_image_pixels() if max_pixels is None else max_pixels
    data = np.fromfile(p, dtype=np.uint8)  # imdecode: no silent None on odd paths
    if data.size == 0:
        raise InputError("empty file; expected an image", path=p)
    raw = data.tobytes()
    try:
        kind, width, height = image_size(raw)
    except ValueError as exc:
        raise InputError(str(exc), path=p) from None
    if width <= 0 or height <= 0:
        raise InputError(f"corrupt {kind} header: {width}x{height} px", path=p)
    if width * height > cap:
        raise InputError(
            f"{kind} image of {width}x{height} px ({width * height / 1e6:.1f} MP) exceeds the "
            f"cap of {cap / 1e6:g} MP ({cap} px); raise it with the environment variable "
            f"{MAX_PIXELS_ENV} if the image is genuine",
            path=p,
        )
    if _truncated(kind, raw):
        raise InputError(f"truncated {kind} file (it ends before the image does)", path=p)
    img, said = _decode_capturing_stderr(data, colour)
    if img is None or img.size == 0:
        detail = f": {said}" if said else ""
        raise InputError(f"corrupt {kind} file, cannot decode it{detail}", path=p)
    if said and re.search(r"premature|corrupt|truncat|error", said, re.I):
        raise InputError(f"corrupt {kind} file: {said}", path=p)
    return img
