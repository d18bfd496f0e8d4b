"""An object of nearly the table's grey under a region: told from a shade by its edge.

The surround rule takes a region's ring as the background within a share of the
region's own contrast (``_regions.SURROUND_CONTRAST``): a white label on a card a little
darker than a dark table is then "on the background", and was grasped
(``bench/bench_cards.py``: 64 labels). A shade of the table lies as far off it. What
tells them apart is the width of the carrier's edge: a card's cut is blurred by the
optics alone, as the label's own edge is; a shade's edge is a penumbra
(``_regions._edge_blur``, ``_find._refuse_enclosed``). Checked on drawn scenes of known
truth: the blur read on drawn edges, labels on cards refused as lying on them, parts in
soft shades and with their soft shadows still grasped on their drawn outline, their
grasps in force closure by an independent exact test; and a shade as sharp as a cut,
which no edge can tell from one, refused (a missed part, not a wrong grasp).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import GraspParams, GraspResult, plan_grasp_from_image
from dualgrasp._scene._regions import _edge_blur
from tests.shadow_scenes import box_iou, to_linear, to_srgb
from tests.test_scene import holds

W, H, SUPERSAMPLE = 800, 600, 4
#: A dark blue felt table (BGR), a white label, a white plate (px, whole-pixel corners).
TABLE, WHITE = (150.0, 100.0, 45.0), (240.0, 240.0, 240.0)
LABEL = np.array([[250, 220], [430, 210], [450, 360], [260, 380]], np.float64)
PLATE = np.array([[300, 230], [480, 220], [500, 360], [330, 380], [290, 300]], np.float64)
#: Drawn as a camera does: 1 px of optical blur, 1.5 grey levels of noise.
BLUR, NOISE = 1.0, 1.5


def _cover(poly: NDArray[np.float64]) -> NDArray[np.float64]:
    """The share of each pixel the polygon covers (pixel centres at integers)."""
    big = np.zeros((H * SUPERSAMPLE, W * SUPERSAMPLE), np.uint8)
    pts = np.rint(((poly + 0.5) * SUPERSAMPLE - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(big, [pts], 255, cv2.LINE_AA, shift=4)
    return np.asarray(cv2.resize(big, (W, H), interpolation=cv2.INTER_AREA), np.float64) / 255.0


def _rect(x0: float, y0: float, x1: float, y1: float) -> NDArray[np.float64]:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def _encode(linear: NDArray[np.float64], fmt: str) -> bytes:
    img = np.asarray(cv2.GaussianBlur(to_srgb(linear), (0, 0), BLUR), np.float64)
    img += np.random.default_rng(0).normal(0.0, NOISE, img.shape)
    params = [cv2.IMWRITE_JPEG_QUALITY, 90] if fmt == ".jpg" else []
    ok, buf = cv2.imencode(fmt, np.clip(np.rint(img), 0, 255).astype(np.uint8), params)
    assert ok
    return bytes(buf.tobytes())


def _paint(
    img: NDArray[np.float64], share: NDArray[np.float64], bgr: tuple[float, float, float]
) -> NDArray[np.float64]:
    colour = to_linear(np.asarray(bgr, np.float64))
    out: NDArray[np.float64] = img * (1.0 - share[..., None]) + colour * share[..., None]
    return out


def label_on_card(margin: int, light: float, fmt: str) -> bytes:
    """The white label on a card of the table's colour at ``light`` of its linear light,
    ``margin`` px wider than the label each way, sharp-edged."""
    img = np.empty((H, W, 3))
    img[:] = to_linear(np.asarray(TABLE))
    card = _cover(_rect(250 - margin, 210 - margin, 451 + margin, 381 + margin))
    img = img * (1.0 - (1.0 - light) * card)[..., None]
    return _encode(_paint(img, _cover(LABEL), WHITE), fmt)


def plate_in_shade(soft: float, mode: str, fmt: str) -> bytes:
    """The white plate under a shade of the table at 75 % of its light: one over all of
    it (``"over"``) or with its edge across it (``"half"``), or its own shadow
    (``"cast"``, moved by (12, 9) px); the shade's edge a Gaussian of ``soft`` px."""
    own = _cover(PLATE)
    if mode == "cast":
        shade = cv2.warpAffine(own, np.array([[1, 0, 12], [0, 1, 9]], np.float32), (W, H))
    else:
        shade = _cover(_rect(200, 150, 620 if mode == "over" else 400, 500))
    if soft > 0:
        shade = cv2.GaussianBlur(shade, (0, 0), soft)
    img = to_linear(np.asarray(TABLE))[None, None, :] * (1.0 - 0.25 * shade)[..., None]
    return _encode(_paint(img, own, WHITE), fmt)


def _box(poly: NDArray[np.float64]) -> tuple[int, int, int, int]:
    x0, y0 = (int(v) for v in poly.min(axis=0))
    x1, y1 = (int(v) for v in poly.max(axis=0))
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


def _off_outline(points: NDArray[np.float64], poly: NDArray[np.float64]) -> float:
    """The largest distance (px) of ``points`` to the polygon's outline."""
    out = np.full(len(points), np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ab = b - a
        t = np.clip((points - a) @ ab / float(ab @ ab), 0.0, 1.0)
        out = np.minimum(out, np.hypot(*(points - (a + t[:, None] * ab)).T))
    return float(out.max())


def _matching(result: GraspResult, poly: NDArray[np.float64]) -> list[int]:
    return [i for i, p in enumerate(result.objects) if box_iou(p.bbox, _box(poly)) > 0.85]


@pytest.mark.parametrize("blur", [1.0, 2.0, 3.0, 6.0])
def test_the_blur_of_a_drawn_edge_is_read(blur: float) -> None:
    """A disc's edge blurred by a Gaussian of ``blur`` px (supersampled, noisy): read
    within 0.3 px of the blur, the supersampling's own included."""
    big = np.zeros((1600, 1600), np.uint8)
    cv2.circle(big, (800, 800), 480, 255, -1, cv2.LINE_8)
    img = cv2.resize(big, (400, 400), interpolation=cv2.INTER_AREA).astype(np.float64)
    img = cv2.GaussianBlur(img / 255.0 * 60.0 + 100.0, (0, 0), blur)
    img += np.random.default_rng(1).normal(0.0, 1.0, img.shape)
    read = _edge_blur(img, img > 130.0)
    assert read is not None
    # The supersampled disc's own edge is about 0.3 px of blur: added in quadrature.
    assert abs(read - float(np.hypot(blur, 0.3))) <= 0.3, read


def test_a_band_narrower_than_the_probes_reads_no_blur_it_has_not() -> None:
    """Too few outline pixels: no reading."""
    img = np.full((60, 60), 100.0)
    mask = np.zeros((60, 60), bool)
    mask[30, 30:34] = True
    assert _edge_blur(img, mask) is None


@pytest.mark.parametrize("fmt", [".png", ".jpg"])
@pytest.mark.parametrize("light", [0.6, 0.75])
@pytest.mark.parametrize("margin", [20, 80])
def test_a_white_label_on_a_darker_card_is_no_part(margin: int, light: float, fmt: str) -> None:
    """The card departs from the table by less than a sixth of the label's contrast: to
    the surround rule's tolerance the label lay on the background, and was grasped.
    The card's cut edge is as sharp as the label's: it lies on the card."""
    result = plan_grasp_from_image(label_on_card(margin, light, fmt), GraspParams(objects="all"))
    at = _matching(result, LABEL)
    assert len(at) == 1
    label, own = result.objects[at[0]], result.object_results[at[0]]
    assert not own.found
    assert label.not_a_part is not None and "as sharp as its own" in label.not_a_part
    assert not any(r.found for r in result.object_results)


@pytest.mark.parametrize("fmt", [".png", ".jpg"])
@pytest.mark.parametrize(
    ("mode", "soft"), [("over", 3.0), ("over", 6.0), ("half", 3.0), ("half", 6.0), ("cast", 3.0)]
)
def test_a_part_in_a_soft_shade_is_grasped_on_its_outline(mode: str, soft: float, fmt: str) -> None:
    """A shade's edge is a penumbra, wider than the part's own: the part lies on the
    table under less light, and is grasped."""
    result = plan_grasp_from_image(plate_in_shade(soft, mode, fmt), GraspParams(objects="all"))
    at = _matching(result, PLATE)
    assert len(at) == 1, [p.bbox for p in result.objects]
    own = result.object_results[at[0]]
    assert own.found, (result.objects[at[0]].not_a_part, own.reason)
    assert holds(own)
    points = np.array([c.point for c in own.contacts], np.float64)
    assert _off_outline(points, PLATE) <= 1.5


@pytest.mark.parametrize("fmt", [".png", ".jpg"])
def test_a_shade_as_sharp_as_a_cut_is_taken_for_one(fmt: str) -> None:
    """Known cost: a shade's edge as sharp as the optics (an occluder touching the
    table) is a card to every measure of it; the part across it is refused as lying on
    it: a part missed, no wrong grasp."""
    result = plan_grasp_from_image(plate_in_shade(0.0, "over", fmt), GraspParams(objects="all"))
    assert not any(r.found for r in result.object_results)
