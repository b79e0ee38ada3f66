"""metro.io.images: sizes read from headers (no decoding), the pixel cap, truncated files."""

import cv2
import numpy as np
import pytest

from metro.errors import InputError
from metro.io.images import DEFAULT_MAX_IMAGE_PIXELS, MAX_PIXELS_ENV, image_size, read_image

FORMATS = [
    (".png", "PNG"),
    (".jpg", "JPEG"),
    (".tif", "TIFF"),
    (".bmp", "BMP"),
    (".pgm", "PGM"),
    (".ppm", "PPM"),
]


@pytest.mark.parametrize(("suffix", "kind"), FORMATS)
@pytest.mark.parametrize("shape", [(37, 53), (480, 640), (1, 70000)])
def test_header_size_matches_opencv(suffix, kind, shape):
    img = np.zeros((*shape, 3) if kind == "PPM" else shape, np.uint8)
    if suffix == ".jpg" and shape[1] > 65500:
        pytest.skip("JPEG sizes are at most 65535")
    ok, data = cv2.imencode(suffix, img)
    assert ok
    assert image_size(data.tobytes()) == (kind, shape[1], shape[0])


def test_sixteen_bit_tiff_and_png(tmp_path):
    img = np.arange(20 * 30, dtype=np.uint16).reshape(20, 30) * 97
    for suffix in (".png", ".tif"):
        path = tmp_path / f"a{suffix}"
        cv2.imwrite(str(path), img)
        got = read_image(path)
        assert got.dtype == np.uint16 and np.array_equal(got, img)


def test_cap_refuses_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "big.png"
    cv2.imwrite(str(path), np.zeros((100, 200), np.uint8))
    assert read_image(path, max_pixels=20_000).shape == (100, 200)
    with pytest.raises(InputError, match=r"big.png: PNG image of 200x100 px .* exceeds"):
        read_image(path, max_pixels=19_999)
    monkeypatch.setenv(MAX_PIXELS_ENV, "19999")
    with pytest.raises(InputError, match=MAX_PIXELS_ENV):
        read_image(path)
    monkeypatch.setenv(MAX_PIXELS_ENV, "-5")
    with pytest.raises(InputError, match="expected a whole number"):
        read_image(path)
    monkeypatch.delenv(MAX_PIXELS_ENV)
    assert DEFAULT_MAX_IMAGE_PIXELS >= 4000 * 3000  # a 12 MP camera is read by default


@pytest.mark.parametrize("suffix", [".png", ".jpg"])
def test_truncated_file_is_refused(tmp_path, suffix):
    img = np.random.default_rng(0).integers(0, 255, (64, 64), dtype=np.uint8)
    ok, data = cv2.imencode(suffix, img)
    path = tmp_path / f"cut{suffix}"
    path.write_bytes(data.tobytes()[: len(data) // 2])
    with pytest.raises(InputError, match=rf"cut{suffix}: truncated"):
        read_image(path)


@pytest.mark.parametrize(
    "data",
    [
        b"GIF89a",
        b"\x89PNG\r\n\x1a\n",
        b"II*\x00\xff\xff\xff\xff",
        b"\xff\xd8\xff\xc0",
        b"BM",
        b"P5 12",
    ],
)
def test_unreadable_headers_name_the_file(tmp_path, data):
    path = tmp_path / "h.img"
    path.write_bytes(data)
    with pytest.raises(InputError, match=r"h.img: .*(header|truncated|corrupt)"):
        read_image(path)
