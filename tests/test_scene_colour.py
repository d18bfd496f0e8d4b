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
    CHROMA_SAMPLES,
    MAX_FOREIGN_SHARE,
    SHADOW_CONTRAST,
    BackgroundLight,
    _off_segment,
    background_chroma,
    background_light,
    background_models,
    chroma_of,
    foreign_share,
    lab_of,
    light_departure,
    shadow_departure,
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


def _light_at(
    ref: NDArray[np.float64], lightness: float, tolerance: float = CHROMA_JND
) -> BackgroundLight:
    """The background light of a table of chroma ``ref`` at ``L*`` ``lightness``."""
    return BackgroundLight(np.asarray(ref, np.float64) / (lightness + 16.0), lightness, tolerance)


def _lightness(colour: NDArray[np.generic], row: int, col: int) -> float:
    return float(lab_of(colour, np.array([row]), np.array([col]))[0, 0])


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
    light = background_light(colour, objects)
    assert light is not None
    share = foreign_share(colour, labels, stats, 1, model, light)
    assert share == pytest.approx(expected, abs=1e-9)
    assert share > MAX_FOREIGN_SHARE
    # A region as red as what lies beside it: that is its own blend, nothing foreign.
    colour[60:140, 60:140] = (0, 0, 255)
    assert foreign_share(colour, labels, stats, 1, model, light) == 0.0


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


@pytest.mark.parametrize("edges", ["top and bottom", "left and right"])
def test_the_background_is_read_on_every_side_of_the_border(edges: str) -> None:
    """With objects along two opposite sides of the border, the background's chroma is
    that of the other two: each side's band counts."""
    h, w = 120, 160
    colour = np.full((h, w, 3), (60, 160, 90), np.uint8)  # a green table
    objects = np.zeros((h, w), bool)
    if edges == "top and bottom":
        objects[:, :20] = objects[:, -20:] = True  # the left and right bands are objects
    else:
        objects[:20, :] = objects[-20:, :] = True
    colour[objects] = (200, 40, 40)  # and blue
    model = background_chroma(colour, objects)
    assert model is not None
    green = chroma_of(colour, np.array([60]), np.array([80]))[0]
    assert np.allclose(model[0], green, atol=1e-6)


def test_chroma_of_no_pixel_is_an_empty_pair_array() -> None:
    none = np.zeros(0, np.intp)
    assert chroma_of(np.zeros((4, 4, 3), np.uint8), none, none).shape == (0, 2)


def test_no_background_on_the_border_and_no_ring() -> None:
    """A work area whose border band is all objects has no background chroma; a region
    that fills the work area has no ring."""
    colour = np.full((60, 80, 3), 128, np.uint8)
    assert background_chroma(colour, np.ones((60, 80), bool)) is None
    one = np.zeros((60, 80), bool)
    one[0, 0] = True
    assert background_chroma(colour, ~one) is not None  # one background pixel is enough
    labels = np.ones((60, 80), np.int32)
    stats = np.array([[0, 0, 0, 0, 0], [0, 0, 80, 60, 4800]], np.int32)
    model = (np.zeros(2), CHROMA_JND)
    assert foreign_share(colour, labels, stats, 1, model, _light_at(np.zeros(2), 50.0)) is None


def test_the_background_tolerance_is_the_99th_percentile_of_its_departures() -> None:
    """Against numpy on the same pixels: a table whose colour varies at random."""
    rng = np.random.default_rng(5)
    colour = np.clip(rng.normal(128, 12, (90, 120, 3)), 0, 255).astype(np.uint8)
    objects = np.zeros((90, 120), bool)
    objects[30:60, 40:80] = True
    model = background_chroma(colour, objects)
    assert model is not None
    band = np.zeros((90, 120), bool)
    b = 16
    band[:b] = band[-b:] = band[:, :b] = band[:, -b:] = True
    rows, cols = np.nonzero(band & ~objects)
    ab = chroma_of(colour, rows, cols)
    ref = np.median(ab, axis=0)
    expected = np.percentile(np.linalg.norm(ab - ref, axis=1), 99)
    assert np.allclose(model[0], ref) and model[1] == pytest.approx(expected)
    assert model[1] > 2 * CHROMA_JND  # the premise: the spread, not the floor


def test_the_regions_own_chroma_is_read_over_all_its_pixels() -> None:
    """A region of red and grey pixels in a checkerboard (its own chroma, the median
    departure, half the red's) in a ring of a colour 0.6 to 0.9 of the red's departure:
    beyond the region's own, so foreign. Read on every second pixel only (the grid of
    the red ones), the region would look as red as the ring could be its blend."""
    h, w = 120, 120
    colour = np.full((h, w, 3), 128, np.uint8)
    labels = np.zeros((h, w), np.int32)
    labels[20:100, 20:100] = 1
    stats = np.array([[0, 0, w, h, h * w - 6400], [20, 20, 80, 80, 6400]], np.int32)
    x0 = y0 = 20 - (SURROUND_BAND[1] + 1)  # the window's origin
    yy, xx = np.mgrid[0:h, 0:w]
    red = (labels == 1) & ((yy + xx) % 2 == (y0 + x0) % 2)
    colour[red] = (0, 0, 255)
    big = float(np.hypot(*chroma_of(colour, np.array([y0 + 20]), np.array([x0 + 20]))[0]))
    assert big > 50
    # A ring colour between grey and red, departing by 0.6 to 0.9 of the red's.
    for f in np.linspace(0.3, 1.0, 71):
        ring_bgr = np.array([128 * (1 - f), 128 * (1 - f), 128 + 127 * f]).astype(np.uint8)
        d = float(np.hypot(*chroma_of(ring_bgr.reshape(1, 1, 3), np.array([0]), np.array([0]))[0]))
        if 0.6 * big < d < 0.9 * big:
            break
    else:
        raise AssertionError("no ring colour found")
    ring = (labels == 0) & (np.abs(xx - 59.5) < 49) & (np.abs(yy - 59.5) < 49)
    colour[ring] = ring_bgr
    model = (np.zeros(2), CHROMA_JND)
    light = _light_at(np.zeros(2), _lightness(colour, 0, 0))
    assert foreign_share(colour, labels, stats, 1, model, light) == pytest.approx(1.0)


@pytest.mark.parametrize("bgr", [(0, 0, 255), (255, 0, 0)])
def test_a_ring_of_the_regions_own_colour_is_not_foreign_on_a_coloured_table(
    bgr: tuple[int, int, int],
) -> None:
    """Region and ring both red (or blue), the table's chroma (the model) elsewhere: the
    ring is as far from the table's chroma as the region itself, the region's own blend,
    not foreign; its departure is measured from the table's chroma, on both axes."""
    h, w = 100, 100
    colour = np.full((h, w, 3), bgr, np.uint8)
    labels = np.zeros((h, w), np.int32)
    labels[30:70, 30:70] = 1
    stats = np.array([[0, 0, w, h, h * w - 1600], [30, 30, 40, 40, 1600]], np.int32)
    red = chroma_of(colour, np.array([0]), np.array([0]))[0]
    model = (-0.5 * red, CHROMA_JND)  # a table of the opposite hue
    light = _light_at(-0.5 * red, _lightness(colour, 0, 0))
    assert foreign_share(colour, labels, stats, 1, model, light) == 0.0
    # A ring of a more saturated colour than the region is beyond its blend: foreign.
    colour[labels == 1] = tuple(60 if v == 0 else 200 for v in bgr)
    assert foreign_share(colour, labels, stats, 1, model, light) == pytest.approx(1.0)


def _square(size: int, x: int, y: int, side: int) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    labels = np.zeros((size, size), np.int32)
    labels[y : y + side, x : x + side] = 1
    stats = np.array(
        [[0, 0, size, size, size * size - side * side], [x, y, side, side, side * side]],
        np.int32,
    )
    return labels, stats


def test_the_ring_of_a_region_near_the_work_areas_corner() -> None:
    """A region 4 px from the top and left edges (not cut): its ring, clipped there, is
    read whole (the window starts at the edge, not past it)."""
    labels, stats = _square(60, 4, 4, 20)
    colour = np.full((60, 60, 3), 128, np.uint8)
    colour[labels == 0] = (0, 0, 255)  # all around it, red
    light = _light_at(np.zeros(2), 53.0)
    share = foreign_share(colour, labels, stats, 1, (np.zeros(2), CHROMA_JND), light)
    assert share == pytest.approx(1.0)


def test_a_surround_more_saturated_than_the_table_is_no_shadow() -> None:
    """A shadow or a lamp moves the table's chroma towards neutral, never beyond the
    table's own: a ring 7 % more saturated than the table along its hue (4.6 units, twice
    a just-noticeable difference) around a region of the table's colour is foreign."""
    labels, stats = _square(80, 30, 30, 20)
    colour = np.full((80, 80, 3), (50, 170, 80), np.uint8)  # the ring's green
    ring = chroma_of(colour, np.array([0]), np.array([0]))[0]
    ref = ring / 1.07  # the table, a little less saturated
    colour[labels == 1] = (54, 166, 84)  # the region, of the table's colour
    own = chroma_of(colour, np.array([40]), np.array([40]))[0]
    assert np.linalg.norm(own - ref) < 1.0 and np.linalg.norm(ring - ref) > 2 * CHROMA_JND
    light = _light_at(ref, _lightness(colour, 40, 40))  # the table: the region's colour
    share = foreign_share(colour, labels, stats, 1, (ref, CHROMA_JND), light)
    assert share == pytest.approx(1.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_shadow_of_a_light_part_is_never_grasped(seed: int) -> None:
    """A blue block of about the grey of a wood-brown table casts a soft shadow down and
    right (a darker copy of the table). The
    threshold takes the shadow as the darker class, a region of its own, and the block
    as the table's; the shadow's surround is, beside the table and its own penumbra, the
    block: of another colour, so the shadow is no part. Without the colour it is
    grasped."""
    table = (60.0, 110.0, 170.0)
    img = np.empty((480, 640, 3))
    img[:] = table
    shade = np.zeros((480, 640))
    shade[208:268, 278:378] = 1.0
    shade = cv2.GaussianBlur(shade, (0, 0), 3.0)
    img *= 1.0 - 0.45 * shade[..., None]
    img[200:260, 270:370] = (220.0, 130.0, 80.0)  # the block: grey 125, the table 122
    data = _camera(img, seed, ".jpg")
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    (shadow,) = r.objects  # the block is of the table's class
    assert shadow.bbox[0] >= 274 and shadow.bbox[1] >= 204  # the block starts at 270, 200
    assert shadow.not_a_part is not None and "another colour" in shadow.not_a_part
    assert not r.found
    grey = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), 1), cv2.COLOR_BGR2GRAY)
    plain = plan_grasp_from_image(cv2.imencode(".png", grey)[1].tobytes())
    assert plain.found  # the premise: the grey picture alone plans the shadow


def test_a_neutral_background_has_a_point_for_its_shadow_segment() -> None:
    """A background of no chroma at all (a drawn grey table): the shadow's segment is
    the point (0, 0), each chroma's distance to it its length, with no division by zero
    (a numpy warning would be a log line of the service's worker)."""
    import warnings

    ab = np.array([[3.0, 4.0], [0.0, 0.0], [-6.0, 8.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        off = _off_segment(ab, np.zeros(2))
    assert np.allclose(off, [5.0, 0.0, 10.0])


def _srgb_to_linear(v: NDArray[np.float64]) -> NDArray[np.float64]:
    c = v / 255.0
    out: NDArray[np.float64] = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return out


def _linear_to_srgb(v: NDArray[np.float64]) -> NDArray[np.float64]:
    c = np.clip(v, 0.0, 1.0)
    out: NDArray[np.float64] = 255.0 * np.where(
        c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055
    )
    return out


def _under_light(bgr: tuple[float, float, float], k: float) -> tuple[float, float, float]:
    """The sRGB colour ``bgr`` under ``k`` times the light (scaled in linear light, as a
    camera's sensor sees a shadow), still sRGB."""
    b, g, r = _linear_to_srgb(k * _srgb_to_linear(np.array(bgr, dtype=np.float64)))
    return float(b), float(g), float(r)


#: A yellow table (BGR), as under a desk lamp.
YELLOW = (60.0, 175.0, 195.0)


def _lab_exact(bgr: tuple[float, float, float]) -> NDArray[np.float64]:
    """CIE L*a*b* of one sRGB colour (0-255, not rounded), as a (1, 3) array."""
    one = np.array([[bgr]], dtype=np.float32) / np.float32(255.0)
    return cv2.cvtColor(one, cv2.COLOR_BGR2Lab).reshape(1, 3).astype(np.float64)


def _light_of(bgr: tuple[float, float, float], tolerance: float = CHROMA_JND) -> BackgroundLight:
    lab = _lab_exact(bgr)
    return _light_at(lab[0, 1:], float(lab[0, 0]), tolerance)


@pytest.mark.parametrize("k", [0.1, 0.3, 0.6, 0.9])
def test_the_table_under_less_light_is_the_tables_colour(k: float) -> None:
    """Scaled light leaves ``(a*, b*) / (L* + 16)`` as it is (the CIE formulas' cube
    root), so the table under any light departs from its colour by a rounding only,
    while a neutral grey of the same lightness departs by its chroma there."""
    light = _light_of(YELLOW)
    lab = _lab_exact(_under_light(YELLOW, k))
    assert lab[0, 0] < light.lightness  # darker, as a shadow is
    assert light_departure(lab, light)[0] < 0.5
    neutral = lab.copy()
    neutral[0, 1:] = 0.0
    expected = float(np.hypot(*light.chromaticity)) * (lab[0, 0] + 16.0)
    assert light_departure(neutral, light)[0] == pytest.approx(expected)
    assert expected > 5.0


def test_a_glare_on_the_table_departs_little_a_darker_neutral_much() -> None:
    """A glare adds the light's own (neutral) colour: brighter and towards neutral, on
    the segment from the table's chroma to neutral. Below the table's lightness the same
    chroma is no light's doing."""
    light = _light_of(YELLOW)
    ref = light.chromaticity * (light.lightness + 16.0)
    glare = np.array([[light.lightness + 10.0, 0.4 * ref[0], 0.4 * ref[1]]])
    assert light_departure(glare, light)[0] < 1e-9
    darker = glare.copy()
    darker[0, 0] = light.lightness - 10.0
    assert light_departure(darker, light)[0] > 10.0


def _shadow_scene(
    band: tuple[float, float, float], table: tuple[float, float, float] = YELLOW
) -> NDArray[np.float64]:
    """A table (yellow unless said); a dark grey 80 x 80 px square (x 400-480, y 200-280)
    inside a light grey rim 6 px wide of the table's grey (a metal part's lit bevel: the
    table's class at the threshold); beyond the rim, right and below, a band 12 px wide
    of colour ``band``: dark enough to be a region of its own, apart from the square."""
    img = np.empty((480, 640, 3))
    img[:] = table
    img[194:286, 394:486] = (_grey(table),) * 3
    img[200:280, 400:480] = DARK
    img[200:298, 486:498] = band
    img[286:298, 400:498] = band
    return img


@pytest.mark.parametrize("seed", [0, 1])
def test_a_shadow_apart_from_its_part_is_no_part(seed: int) -> None:
    """The part's cast shadow (the table under a quarter of the light) beyond its lit
    rim: the grey threshold takes it as a region of its own, which the grey picture
    alone plans; its colour is the table's under less light, a shadow, no part, while
    the part is planned."""
    data = _camera(_shadow_scene(_under_light(YELLOW, 0.25)), seed, ".jpg")
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    (band,) = [p for p in r.objects if p.bbox[2] > 90]  # the part is 80 px wide
    assert band.not_a_part is not None and "less light" in band.not_a_part
    (part,) = [p for p in r.objects if p.bbox[2] < 90]
    assert part.not_a_part is None
    result = r.object_results[r.objects.index(part)]
    assert result.found
    grey = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), 1), cv2.COLOR_BGR2GRAY)
    plain = plan_grasp_from_image(
        cv2.imencode(".png", grey)[1].tobytes(), GraspParams(objects="all")
    )
    assert any(
        p.bbox[2] > 90 and g.found for p, g in zip(plain.objects, plain.object_results, strict=True)
    )


@pytest.mark.parametrize("band", [(140.0, 40.0, 30.0), (40.0, 40.0, 40.0)], ids=["blue", "grey"])
def test_a_dark_band_of_another_colour_is_no_shadow(band: tuple[float, float, float]) -> None:
    """The same band, dark blue or dark grey: not the table's colour under any light,
    so colour does not call it a shadow (whatever else it is)."""
    r = plan_grasp_from_image(_camera(_shadow_scene(band), 0, ".jpg"), GraspParams(objects="all"))
    (found,) = [p for p in r.objects if p.bbox[2] > 90]
    assert found.not_a_part is None or "less light" not in found.not_a_part


def test_on_a_grey_table_colour_tells_no_shadow() -> None:
    """On a neutral table a shadow and a neutral part have the same chroma: no region
    is called a shadow by colour (``SHADOW_CONTRAST``)."""
    img = _shadow_scene(_under_light(TABLE, 0.25), table=TABLE)
    colour = cv2.imdecode(np.frombuffer(_camera(img, 0, ".png"), np.uint8), 1)
    grey = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    scene = find_parts(grey, colour=colour)
    assert len(scene.parts) >= 1
    assert all(p.not_a_part is None or "less light" not in p.not_a_part for p in scene.parts)
    light = background_light(colour, np.zeros(grey.shape, bool))
    assert light is not None
    labels, stats = scene.labels, np.zeros((int(scene.labels.max()) + 1, 5), np.int32)
    for k in range(1, stats.shape[0]):
        ys, xs = np.nonzero(labels == k)
        stats[k] = (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1, xs.size)
        assert shadow_departure(colour, labels, stats, k, light) is None


def test_the_backgrounds_tolerance_leaves_a_glare_out() -> None:
    """A glare spot on the border (brighter, towards neutral) is the light's doing: the
    tolerance stays the noise's, not the glare's distance from the table's colour."""
    img = np.empty((480, 640, 3))
    img[:] = YELLOW
    yy, xx = np.mgrid[0:480, 0:640]
    spot = np.exp(-((xx - 40.0) ** 2 + (yy - 40.0) ** 2) / (2 * 60.0**2))[..., None]
    plain = img.copy()
    img = (1 - 0.6 * spot) * img + 0.6 * spot * 255.0
    none = np.zeros((480, 640), bool)
    spread = []
    for picture in (plain, img):
        colour = cv2.imdecode(np.frombuffer(_camera(picture, 0, ".png"), np.uint8), 1)
        light = background_light(colour, none)
        chroma = background_chroma(colour, none)
        assert light is not None and chroma is not None
        spread.append((light.tolerance, chroma[1]))
    (noise, _), (with_glare, chroma_spread) = spread
    assert chroma_spread > 3.0 * with_glare  # the plain chroma spread takes the glare in
    assert with_glare < 1.25 * noise


@pytest.mark.parametrize("seed", [0, 1])
def test_a_grey_object_darker_than_a_coloured_table_is_no_shadow(seed: int) -> None:
    """A silver key's shaded rest beside its dark piece: a neutral block a little darker
    than a red table (both of the table's class at the threshold) against a quarter of
    a dark square's surround. A shadow of the red table keeps its chromaticity; a
    neutral grey at that lightness is no light's doing: foreign, and the square no part.
    On the segment from the table's chroma to neutral, as the rule before read a
    shadow, it passed. The colour level (``_departure``) sees block and square as one
    region, but one that holds a region refused for lying against another object: it
    cannot tell one object of two shades from two objects touching, and adds nothing."""
    red = (70.0, 90.0, 230.0)  # grey 140
    img = np.empty((480, 640, 3))
    img[:] = red
    img[180:300, 200:400] = (_grey(red) - 10.0,) * 3  # neutral, darker than the table
    img[200:280, 400:480] = DARK
    data = _camera(img, seed, ".jpg")
    grey, colour = decode_picture(data)
    assert colour is not None
    scene = find_parts(grey, colour=colour)
    (square,) = scene.parts
    assert square.not_a_part is not None and "another colour" in square.not_a_part
    assert scene.layer_of == (0,)
    # The premise: the old rule's segment holds the grey ring (a shadow's chroma there).
    light = background_light(colour, scene.labels > 0)
    assert light is not None
    ring = lab_of(colour, np.array([240]), np.array([390]))
    assert ring[0, 0] < light.lightness
    ref = light.chromaticity * (light.lightness + 16.0)
    assert _off_segment(ring[:, 1:], ref)[0] < light.tolerance
    assert light_departure(ring, light)[0] > 3 * light.tolerance


def _segment_distance(ab: NDArray[np.float64], end: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of each point to the segment from (0, 0) to ``end``, by projection."""
    t = np.clip(ab @ end / float(end @ end), 0.0, 1.0)
    return np.asarray(np.linalg.norm(ab - t[:, None] * end[None, :], axis=1))


def test_light_departure_against_its_formula() -> None:
    """Against the model written out here, on 2,000 random colours darker and brighter
    than the table: darker, the distance from the table's chromaticity times L* + 16;
    brighter, the smaller of that and the distance from the segment from the table's
    chroma (at its own lightness) to neutral."""
    light = _light_of(YELLOW)
    rng = np.random.default_rng(11)
    lab = np.column_stack(
        (rng.uniform(5.0, 95.0, 2000), rng.uniform(-60, 60, 2000), rng.uniform(-60, 80, 2000))
    )
    scaled = np.linalg.norm(lab[:, 1:] - np.outer(lab[:, 0] + 16.0, light.chromaticity), axis=1)
    ref = light.chromaticity * (light.lightness + 16.0)
    glare = _segment_distance(lab[:, 1:], ref)
    expected = np.where(lab[:, 0] > light.lightness, np.minimum(scaled, glare), scaled)
    assert np.allclose(light_departure(lab, light), expected, rtol=0, atol=1e-9)
    assert np.count_nonzero(glare < scaled) > 100  # the premise: glares where brighter


def test_at_the_tables_lightness_a_paler_colour_is_no_glare() -> None:
    """A glare brightens: a pixel exactly as light as the table, half its chroma, departs
    by that half (the scaled light's distance), not 0 (the glare's segment)."""
    light = _light_of(YELLOW)
    ref = light.chromaticity * (light.lightness + 16.0)
    pale = np.array([[light.lightness, 0.5 * ref[0], 0.5 * ref[1]]])
    assert light_departure(pale, light)[0] == pytest.approx(0.5 * float(np.hypot(*ref)))


def test_no_background_light_without_background_pixels() -> None:
    colour = np.full((60, 80, 3), (60, 175, 195), np.uint8)
    assert background_light(colour, np.ones((60, 80), bool)) is None
    assert background_models(colour, np.ones((60, 80), bool)) is None
    one = np.zeros((60, 80), bool)
    one[0, 0] = True
    light = background_light(colour, ~one)  # one background pixel is enough
    assert light is not None
    models = background_models(colour, ~one)
    assert models is not None
    assert np.array_equal(models[1].chromaticity, light.chromaticity)
    assert (models[1].lightness, models[1].tolerance) == (light.lightness, light.tolerance)
    assert light.lightness == pytest.approx(_lightness(colour, 0, 0))


def test_a_region_as_light_as_the_table_is_no_shadow() -> None:
    """A shadow is darker than the table: a region of exactly the table's colour (its
    departure 0) is none, however close its colour."""
    colour = np.full((100, 100, 3), YELLOW, np.uint8)
    labels, stats = _square(100, 40, 40, 20)
    light = background_light(colour, labels > 0)
    assert light is not None
    assert shadow_departure(colour, labels, stats, 1, light) is None
    # The same region a little darker (the table under 0.8 of the light): a shadow's.
    colour[labels == 1] = np.rint(_under_light(YELLOW, 0.8)).astype(np.uint8)
    off = shadow_departure(colour, labels, stats, 1, light)
    assert off is not None and off < light.tolerance


def test_a_region_with_no_pixel_on_the_sample_grid_is_no_shadow() -> None:
    """A one-pixel region whose area (its statistics') makes the sample grid 2 px, lying
    off that grid: no sample, no verdict (and no median of nothing)."""
    colour = np.full((100, 100, 3), _under_light(YELLOW, 0.3), np.uint8)
    colour[:10] = colour[-10:] = np.array(YELLOW, np.uint8)
    labels = np.zeros((100, 100), np.int32)
    labels[51, 51] = 1
    stats = np.array([[0, 0, 100, 100, 0], [51, 51, 1, 1, 4 * CHROMA_SAMPLES]], np.int32)
    light = background_light(colour, labels > 0)
    assert light is not None
    assert shadow_departure(colour, labels, stats, 1, light) is None


@pytest.mark.parametrize("times", [1.5, 2.0, 2.5])
def test_a_shadow_is_told_only_where_its_colour_is_far_from_neutral(times: float) -> None:
    """A region that is the table under half the light: called a shadow only when the
    table's colour at its lightness departs from neutral by more than SHADOW_CONTRAST
    (2) tolerances, so that a neutral part lies at least that far from it; at exactly
    2, not yet."""
    colour = np.full((100, 100, 3), YELLOW, np.uint8)
    labels, stats = _square(100, 40, 40, 20)
    colour[labels == 1] = np.rint(_under_light(YELLOW, 0.5)).astype(np.uint8)
    light = _light_of(YELLOW)
    inside = lab_of(colour, *np.nonzero(labels == 1))
    neutral = float(np.hypot(*light.chromaticity)) * (float(np.median(inside[:, 0])) + 16.0)
    told = BackgroundLight(light.chromaticity, light.lightness, neutral / times)
    off = shadow_departure(colour, labels, stats, 1, told)
    if times <= SHADOW_CONTRAST:
        assert off is None
    else:
        assert off is not None and off < 1.0


def test_a_ring_at_exactly_the_lights_tolerance_is_the_background_under_that_light() -> None:
    """The ring: the table under half the light (rounded to 8 bits, so a small
    departure), with the light's tolerance set to exactly that departure: within it
    (inclusive), the background under another light, not foreign; a hair tighter, foreign."""
    shade = np.rint(_under_light(YELLOW, 0.5)).astype(np.uint8)
    colour = np.full((100, 100, 3), shade, np.uint8)
    labels, stats = _square(100, 40, 40, 20)
    colour[labels == 1] = np.array(YELLOW, np.uint8)  # the region: the table's colour
    ref = chroma_of(np.array([[YELLOW]], np.uint8), np.array([0]), np.array([0]))[0]
    model = (ref, CHROMA_JND)
    base = _light_of(YELLOW)
    ring = lab_of(colour, np.array([0]), np.array([0]))
    exact = float(light_departure(ring, base)[0])
    assert 0.0 < exact < CHROMA_JND
    light = BackgroundLight(base.chromaticity, base.lightness, exact)
    assert foreign_share(colour, labels, stats, 1, model, light) == 0.0
    tighter = BackgroundLight(base.chromaticity, base.lightness, float(np.nextafter(exact, 0.0)))
    assert foreign_share(colour, labels, stats, 1, model, tighter) == pytest.approx(1.0)


def test_a_region_foreign_along_exactly_a_tenth_of_its_ring_is_a_part() -> None:
    """MAX_FOREIGN_SHARE is the most a part may have (inclusive): a square whose ring
    (the square grown by 8 px less the square grown by 3, 20 s + 220 px for a side s:
    a multiple of ten) is red along exactly a tenth of it stays a part; one red pixel
    more, and it is no part."""
    from dualgrasp._scene._find import _refuse_foreign

    side = 20
    labels, stats = _square(120, 50, 50, side)
    colour = np.full((120, 120, 3), 128, np.uint8)
    yy, xx = np.mgrid[0:120, 0:120]
    dist = np.maximum(np.maximum(50 - xx, xx - 69), np.maximum(50 - yy, yy - 69))
    ring = (dist >= SURROUND_BAND[0] + 1) & (dist <= SURROUND_BAND[1])
    rows, cols = np.nonzero(ring & (xx > 69))  # its right-hand side, raster order
    count = int(np.count_nonzero(ring))
    assert count == 20 * side + 220 and count % 10 == 0
    red = count // 10
    colour[rows[:red], cols[:red]] = (0, 0, 255)
    refused: dict[int, str] = {}
    _refuse_foreign(colour, background_models(colour, labels > 0), labels, stats, [1], refused)
    assert refused == {}
    colour[rows[red], cols[red]] = (0, 0, 255)
    _refuse_foreign(colour, background_models(colour, labels > 0), labels, stats, [1], refused)
    assert 1 in refused and "another colour" in refused[1]
