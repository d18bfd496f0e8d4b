"""A phone JPEG's EXIF orientation is applied on decoding: every coordinate is that of
the picture as every viewer shows it, and the answer says which orientation it was."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, decode_image, plan_grasp_from_image
from dualgrasp._image import exif_orientation

#: The displayed picture: 120 x 200 px, dark, a bright 60 x 40 px block at (30, 20) and a
#: smaller one at (150, 80): no turn or mirror maps it onto itself.
H, W = 120, 200


def _displayed() -> np.ndarray:
    img = np.full((H, W), 30, np.uint8)
    img[20:60, 30:90] = 220
    img[80:100, 150:170] = 220
    return img


def _stored(shown: np.ndarray, o: int) -> np.ndarray:
    """The picture as a camera stores it for orientation ``o`` (the EXIF 2.3 table, pixel
    by pixel: where displayed pixel (r, c) was read from)."""
    h, w = shown.shape
    rs_cs = {
        1: lambda r, c: (r, c),
        2: lambda r, c: (r, w - 1 - c),
        3: lambda r, c: (h - 1 - r, w - 1 - c),
        4: lambda r, c: (h - 1 - r, c),
        5: lambda r, c: (c, r),
        6: lambda r, c: (w - 1 - c, r),
        7: lambda r, c: (w - 1 - c, h - 1 - r),
        8: lambda r, c: (c, h - 1 - r),
    }[o]
    size = (h, w) if o <= 4 else (w, h)
    stored = np.zeros(size, np.uint8)
    r, c = np.mgrid[0:h, 0:w]
    rs, cs = rs_cs(r, c)
    stored[rs, cs] = shown[r, c]
    return stored


def _exif(o: int, order: str = ">") -> bytes:
    mark = b"MM\x00*" if order == ">" else b"II*\x00"
    entry = struct.pack(order + "HHIH2x", 0x0112, 3, 1, o)
    tiff = mark + struct.pack(order + "I", 8) + struct.pack(order + "H", 1) + entry
    tiff += struct.pack(order + "I", 0)
    body = b"Exif\x00\x00" + tiff
    return b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body


def _jpeg(img: np.ndarray, app1: bytes) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 100])
    assert ok
    data = buf.tobytes()
    return data[:2] + app1 + data[2:]  # right after SOI, as cameras write it


@pytest.mark.parametrize("order", [">", "<"])
@pytest.mark.parametrize("o", range(1, 9))
def test_the_picture_is_decoded_as_displayed(o: int, order: str) -> None:
    shown = _displayed()
    data = _jpeg(_stored(shown, o), _exif(o, order))
    assert exif_orientation(data) == o
    grey = decode_image(data)
    assert grey.shape == shown.shape
    # JPEG at quality 100: a few levels; a wrong turn or mirror differs by 190 over blocks.
    assert float(np.mean(np.abs(grey.astype(float) - shown))) < 2.0


@pytest.mark.parametrize("o", [3, 6, 8])
def test_the_answer_is_in_the_displayed_picture(o: int) -> None:
    data = _jpeg(_stored(_displayed(), o), _exif(o))
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    assert r.exif_orientation == o
    assert sorted(p.bbox for p in r.objects) == [(30, 20, 60, 40), (150, 80, 20, 20)]


def test_a_damaged_or_missing_tag_is_as_stored() -> None:
    shown = _displayed()
    plain = _jpeg(shown, b"")
    assert exif_orientation(plain) == 1
    assert plan_grasp_from_image(plain).exif_orientation == 1
    cut = _exif(6)[:-12]  # the IFD entry cut short, the segment's length still claiming it
    assert exif_orientation(_jpeg(shown, cut)) == 1
    assert exif_orientation(_jpeg(shown, _exif(9))) == 1  # no such orientation
    ok, png = cv2.imencode(".png", shown)
    assert ok and exif_orientation(png.tobytes()) == 1
