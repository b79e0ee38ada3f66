"""Reading images for detection: one function, one clear error per unreadable file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from metro.errors import InputError

__all__ = ["read_image"]


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file as an 8- or 16-bit grey array (h, w).

    Raises
    ------
    InputError
        The file is missing, is not an image OpenCV can decode, or is empty.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError("no such image file", path=p)
    data = np.fromfile(p, dtype=np.uint8)  # imdecode: no silent None on odd paths
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH) if data.size else None
    if img is None or img.size == 0:
        raise InputError("not a readable image (corrupt, empty or an unknown format)", path=p)
    return img
