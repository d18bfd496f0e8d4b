"""A region whose surround is of a foreign colour lies against another object, not on
the background alone (``dualgrasp/_scene/_colour.py``): the dark piece of a coloured
object whose grey is the table's (a key's dark bow on its brass blade, a jigsaw piece's
dark rim) is no part; a part alone, a saturated one whose colour bleeds into its ring
through JPEG's chroma subsampling, and a part beside its shadow stay parts."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._image import decode_picture
from dualgrasp._scene import find_parts
from dualgrasp._scene._colour import (
    CHROMA_JND,
    MAX_FOREIGN_SHARE,
    background_chroma,
    chroma_of,
    foreign_share,
)
from dualgrasp._scene._regions import SURROUND_BAND

#: BGR of an orange whose grey (OpenCV's 0.114 B + 0.587 G + 0.299 R) is 150, the
#: table's: the grey threshold cannot tell it from the table.
ORANGE = (40.0, 130.0, 231.0)
TABLE = (150.0, 150.0, 150.0)
DARK = (30.0, 30.0, 30.0)


def _camera(img: NDArray[np.float64], seed: int, fmt: str) -> bytes:
    """Blurred by 1 px, sensor noise of 3 grey levels per channel (seeded), as PNG or
    JPEG quality 75 (4:2:0 chroma subsampling, OpenCV's default)."""
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img += np.random.default_rng(seed).normal(0.0, 3.0, img.shape)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    params = [cv2.IMWRITE_JPEG_QUALITY, 75] if fmt == ".jpg" else []
    ok, buf = cv2.imencode(fmt, out, params)
    assert ok
    return buf.tobytes()


def _scene(body: bool, table: tuple[float, float, float] = TABLE) -> NDArray[np.float64]:
    """A 640 x 480 table; a dark 80 x 80 px square at x 400-480, y 200-280; with
    ``body``, an orange 200 x 120 px block of the table's grey against its left side
    (x 200-400, y 180-300): a quarter of the square's surround."""
    img = np.empty((480, 640, 3))
    img[:] = table
    if body:
        img[180:300, 200:400] = ORANGE
    img[200:280, 400:480] = DARK
    return img


def _grey(bgr: tuple[float, float, float]) -> float:
    b, g, r = bgr
    return 0.114 * b + 0.587 * g + 0.299 * r


def test_the_orange_is_the_tables_grey() -> None:
    # The premise of the scenes: only colour tells the block from the table.
    assert abs(_grey(ORANGE) - _grey(TABLE)) < 0.5


@pytest.mark.parametrize("fmt", [".png", ".jpg"])
@pytest.mark.parametrize("seed", [0, 1])
def test_a_dark_piece_against_an_object_of_the_tables_grey_is_no_part(fmt: str, seed: int) -> None:
    data = _camera(_scene(body=True), seed, fmt)
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    (piece,) = r.objects  # the block is the background's class: no region
    assert piece.not_a_part is not None and "another colour" in piece.not_a_part
    assert not r.found and r.reason_code == "not_a_part"
    # The grey picture alone (what the rule is not given) plans the piece.
    grey = plan_grasp_from_image(
        cv2.imencode(
            ".png", cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), 1), cv2.COLOR_BGR2GRAY)
        )[1].tobytes()
    )
    assert grey.found


@pytest.mark.parametrize("fmt", [".png", ".jpg"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_same_piece_alone_is_a_part(fmt: str, seed: int) -> None:
    r = plan_grasp_from_image(_camera(_scene(body=False), seed, fmt))
    assert r.object is not None and r.object.not_a_part is None
    assert r.found


@pytest.mark.parametrize("seed", [0, 1])
def test_a_saturated_part_alone_is_a_part_through_jpeg_chroma_bleed(seed: int) -> None:
    """An orange square on a light table: JPEG's 4:2:0 subsampling and the blur blend its
    colour into its ring, never beyond its own."""
    img = np.empty((480, 640, 3))
    img[:] = (200.0, 200.0, 200.0)
    img[180:300, 260:380] = ORANGE
    r = plan_grasp_from_image(_camera(img, seed, ".jpg"))
    assert r.object is not None and r.object.not_a_part is None
    assert r.found


@pytest.mark.parametrize("seed", [0, 1])
def test_a_part_beside_its_shadow_on_a_coloured_table_is_a_part(seed: int) -> None:
    """A cast shadow is a darker copy of the table (its colour scaled): its chroma stays
    near the table's, and the dark part beside it is no less a part."""
    green = (110.0, 170.0, 120.0)
    img = _scene(body=False, table=green)
    img[206:290, 480:490] = tuple(0.6 * c for c in green)  # the shadow, right and below
    img[280:290, 406:490] = tuple(0.6 * c for c in green)
    r = plan_grasp_from_image(_camera(img, seed, ".jpg"), GraspParams(objects="all"))
    assert r.object is not None and r.object.not_a_part is None
    assert r.found


@pytest.mark.parametrize("seed", [0, 1])
def test_a_part_of_the_tables_hue_beside_its_shadow_is_a_part(seed: int) -> None:
    """A light green part on a green table (its chroma near the table's: the part's own
    blend says little) with its shadow along two sides, half its surround: the shadow's
    chroma lies between the table's and the neutral grey, which a change of light
    gives, not another object."""
    green = (110.0, 170.0, 120.0)
    img = np.empty((480, 640, 3))
    img[:] = green
    img[200:280, 400:480] = tuple(1.35 * c for c in green)
    img[206:290, 480:490] = tuple(0.6 * c for c in green)
    img[280:290, 406:490] = tuple(0.6 * c for c in green)
    r = plan_grasp_from_image(_camera(img, seed, ".jpg"), GraspParams(objects="all"))
    assert r.object is not None and r.object.not_a_part is None
    assert r.found


def test_foreign_share_is_the_ring_beside_another_colour() -> None:
    """Against a count made here: a square region on a grey table whose right-hand ring
    (x beyond its right edge) is red, away from the border the background is read on;
    the share is the red ring pixels' share."""
    h, w = 200, 200
    labels = np.zeros((h, w), np.int32)
    labels[60:140, 60:140] = 1
    colour = np.full((h, w, 3), 128, np.uint8)
    colour[40:160, 140:160] = (0, 0, 255)  # red, beside the square's right edge
    colour[60:140, 60:140] = (128, 128, 128)  # the region, of the table's colour
    stats = np.array([[0, 0, w, h, h * w - 6400], [60, 60, 80, 80, 6400]], np.int32)
    objects = labels > 0
    model = background_chroma(colour, objects)
    assert model is not None
    ref, tolerance = model
    assert np.allclose(ref, 0.0, atol=0.5) and tolerance == pytest.approx(CHROMA_JND)
    # The ring by its definition: within SURROUND_BAND[1] px (chessboard distance) of the
    # square, not within SURROUND_BAND[0].
    yy, xx = np.mgrid[0:h, 0:w]
    dist = np.maximum(np.maximum(60 - xx, xx - 139), np.maximum(60 - yy, yy - 139))
    ring = (dist >= SURROUND_BAND[0] + 1) & (dist <= SURROUND_BAND[1])
    expected = np.count_nonzero(ring & (xx >= 140)) / np.count_nonzero(ring)
    share = foreign_share(colour, labels, stats, 1, model)
    assert share == pytest.approx(expected, abs=1e-9)
    assert share > MAX_FOREIGN_SHARE
    # A region as red as what lies beside it: that is its own blend, nothing foreign.
    colour[60:140, 60:140] = (0, 0, 255)
    assert foreign_share(colour, labels, stats, 1, model) == 0.0


def test_chroma_is_lab_a_and_b() -> None:
    pixels = np.array([[[255, 255, 255], [0, 0, 255], [255, 0, 0]]], np.uint8)
    ab = chroma_of(pixels, np.zeros(3, np.intp), np.arange(3))
    lab = cv2.cvtColor(pixels.astype(np.float32) / 255.0, cv2.COLOR_BGR2Lab)[0, :, 1:]
    assert np.allclose(ab, lab, atol=1e-4)
    assert np.allclose(ab[0], 0.0, atol=0.01)  # white has no chroma
    assert ab[1, 0] > 50 and ab[2, 1] < -50  # red: a* > 0; blue: b* < 0
    # 16 bits: the same colours.
    wide = pixels.astype(np.uint16) * 257
    assert np.allclose(chroma_of(wide, np.zeros(3, np.intp), np.arange(3)), ab, atol=1e-3)


def test_find_parts_without_the_colour_keeps_the_piece() -> None:
    data = _camera(_scene(body=True), 0, ".png")
    grey, colour = decode_picture(data)
    assert colour is not None
    assert find_parts(grey).parts[0].not_a_part is None
    assert find_parts(grey, colour=colour).parts[0].not_a_part is not None
