"""Holes that are a part's own face: a highlight or a shadow the threshold cut out of a
part is filled, a hole that shows the surround stays a hole, and a region with a hole
that shows another object (a sheet under a knife) is left as it was
(``dualgrasp/_scene/_find.py``: ``_fill_shaded_holes``; docs/scenes.md)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image
from dualgrasp._image import decode_picture
from dualgrasp._scene import find_parts

#: Drawn this many times the size and averaged down: anti-aliased edges.
SUPERSAMPLE = 4
H, W = 480, 640
#: The plate: (x, y, w, h) px; its bore: centre and radius (px).
PLATE = (170, 160, 300, 160)
BORE = ((250.0, 240.0), 22.0)


def _linear(bgr: np.ndarray) -> np.ndarray:
    v = np.asarray(bgr, dtype=np.float64) / 255.0
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _encode(linear: np.ndarray) -> np.ndarray:
    v = np.clip(linear, 0.0, 1.0)
    return 255.0 * np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def _grid() -> tuple[np.ndarray, np.ndarray]:
    s = SUPERSAMPLE
    yy, xx = np.mgrid[0 : H * s, 0 : W * s]
    return (xx + 0.5) / s, (yy + 0.5) / s


def _picture(big: np.ndarray, seed: int, lamp: tuple[float, float] = (0.8, 1.1)) -> bytes:
    """The supersampled linear-light BGR picture averaged down, lit by a lamp from the
    right (the light rising from ``lamp[0]`` to ``lamp[1]`` across: the picture is
    flattened), encoded to sRGB with sensor noise of 2 levels, as PNG."""
    small = cv2.resize(big, (W, H), interpolation=cv2.INTER_AREA)
    small *= np.linspace(*lamp, W)[None, :, None]
    img = _encode(small) + np.random.default_rng(seed).normal(0.0, 2.0, (H, W, 3))
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes()


def _plate(
    seed: int = 0,
    highlight: bool = True,
    shift: float = 0.0,
    fade: bool = False,
    companion: bool = False,
) -> tuple[bytes, np.ndarray]:
    """A blue steel plate (BGR 90, 60, 40) with a round bore on a warm table (BGR 90,
    170, 200), and a highlight on it: its light times up to 7 (a Gaussian patch of
    sigma 18 px at 380, 250), bright enough to cross the threshold, with a soft outline;
    all drawn ``shift`` px to the left, the plate's right end fading into the table when
    ``fade``, and a plain dark square at (40, 380) too when ``companion``. Returns the
    picture and the plate's mask (supersampled)."""
    xx, yy = _grid()
    xx = xx + shift  # the plate drawn ``shift`` px to the left
    x, y, w, h = PLATE
    (cx, cy), r = BORE
    plate = (xx >= x) & (xx < x + w) & (yy >= y) & (yy < y + h)
    plate &= (xx - cx) ** 2 + (yy - cy) ** 2 > r * r
    big = np.empty((*xx.shape, 3))
    big[:] = _linear((90, 170, 200))
    gain = 1.0 + (6.0 * np.exp(-((xx - 380) ** 2 + (yy - 250) ** 2) / (2 * 18.0**2)))
    if not highlight:
        gain[:] = 1.0
    big[plate] = _linear((90, 60, 40))[None, :] * gain[plate][:, None]
    if fade:
        # Its right end fades into the table over its last 60 px: no edge there.
        t = np.clip((xx - (x + w - 60)) / 60.0, 0.0, 1.0)[plate][:, None]
        big[plate] = (1 - t) * big[plate] + t * _linear((90, 170, 200))[None, :]
    if companion:
        # A plain dark square far from it: a part, so that the scene has one.
        square = (xx - shift >= 40) & (xx - shift < 100) & (yy >= 380) & (yy < 440)
        big[square] = _linear((90, 60, 40))
    return _picture(big, seed), plate


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_highlight_cut_out_of_a_part_is_filled(seed: int) -> None:
    """The highlight falls into the table's class of the threshold, a hole whose outline
    runs across the plate's face; the plate was refused for it (its outline off the
    edges along 10 %). It is the plate's colour under more light: filled, the plate is a
    part, its area and centre of mass the drawn plate's (pixel centres at integer
    coordinates), the bore (the table seen through it) still a hole, and it is grasped."""
    data, plate = _plate(seed)
    grey, colour = decode_picture(data)
    scene = find_parts(grey, colour=colour)
    assert scene.flattened
    # The scenario holds: the highlight is of the table's class.
    table = scene.edges[40, 40] > scene.level
    assert (scene.edges[250, 380] > scene.level) == table
    parts = [p for p in scene.parts if p.not_a_part is None]
    assert len(parts) == 1
    part = parts[0]
    assert part.area == pytest.approx(plate.sum() / SUPERSAMPLE**2, rel=0.01)  # no bore
    ys, xs = np.nonzero(plate)
    com = ((xs.mean() + 0.5) / SUPERSAMPLE - 0.5, (ys.mean() + 0.5) / SUPERSAMPLE - 0.5)
    assert np.hypot(part.center_of_mass[0] - com[0], part.center_of_mass[1] - com[1]) < 0.25
    # Where the highlight was, the plate's label; in the bore, the table's.
    assert scene.labels[250, 380] == scene.label_of[part.id]
    assert scene.labels[240, 250] != scene.label_of[part.id]
    assert plan_grasp_from_image(data, GraspParams()).found


@pytest.mark.parametrize(("shift", "fade"), [(200.0, False), (0.0, True)])
def test_a_region_cut_or_off_the_edges_keeps_its_holes(shift: float, fade: bool) -> None:
    """Only a region fully in view whose outer outline lies on edges all round has its
    holes judged: the plate cut by the frame (drawn 200 px to the left), or fading into
    the table at one end, stays no part with its highlight still a hole."""
    data, _ = _plate(0, shift=shift, fade=fade, companion=True)
    grey, colour = decode_picture(data)
    scene = find_parts(grey, colour=colour)
    at = (250, int(380 - shift))  # the highlight's centre (row, column)
    plate = scene.labels[at[0], at[1] - 60]  # the plate's face beside it
    assert plate != 0
    assert scene.labels[at] != plate  # not filled
    part = next(p for p in scene.parts if scene.label_of[p.id] == plate)
    assert part.not_a_part is not None


def test_in_grey_a_highlight_as_light_as_the_table_is_not_filled() -> None:
    """Without colour a highlight of the table's grey is a bore as far as the picture
    says: nothing is filled and the plate stays no part (its outline off the edges)."""
    data, _ = _plate(0)
    grey, _ = decode_picture(data)
    with pytest.raises(NoObjectError, match="on no edge"):
        find_parts(grey)


def test_without_the_highlight_the_same_part() -> None:
    """The same plate without its highlight: found directly, the same area to a pixel
    row's worth (the fill gives back what the threshold took)."""
    found = []
    for highlight in (True, False):
        grey, colour = decode_picture(_plate(0, highlight=highlight)[0])
        found.append([p for p in find_parts(grey, colour=colour).parts if p.not_a_part is None])
    assert len(found[0]) == len(found[1]) == 1
    assert abs(found[0][0].area - found[1][0].area) <= PLATE[2]


def _card(seed: int = 0, knife: bool = True) -> bytes:
    """A light blue card (BGR 230, 200, 150) 360 x 240 px at (140, 120) on a brown table
    (BGR 60, 110, 140), a soft shadow on it (its light times 0.15 at its middle, a
    Gaussian of sigma 28 px at 420, 290: a hole of the table's class with an outline on
    no edge), and, when ``knife``, a red knife (BGR 30, 40, 200) 80 x 20 px at (200,
    180), of the table's class too."""
    xx, yy = _grid()
    big = np.empty((*xx.shape, 3))
    big[:] = _linear((60, 110, 140))
    card = (xx >= 140) & (xx < 500) & (yy >= 120) & (yy < 360)
    shade = 1.0 - 0.85 * np.exp(-((xx - 420) ** 2 + (yy - 290) ** 2) / (2 * 28.0**2))
    big[card] = _linear((230, 200, 150))[None, :] * shade[card][:, None]
    if knife:
        blade = (xx >= 200) & (xx < 280) & (yy >= 180) & (yy < 200)
        big[blade] = _linear((30, 40, 200))
    return _picture(big, seed, lamp=(0.6, 1.2))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_region_whose_hole_shows_another_object_is_left_as_it_was(seed: int) -> None:
    """The card's shadow is its own colour under less light, the knife's hole neither
    the table's colour nor the card's: the card carries the knife and stays no part, for
    its outline (the shadow not filled); without the knife the card, its shadow filled,
    is a part, the card's whole area."""
    grey, colour = decode_picture(_card(seed))
    # The card is the only region: refused, the picture holds no part.
    with pytest.raises(NoObjectError, match="on no edge") as info:
        find_parts(grey, colour=colour)
    found = re.search(r"largest \((\d+) px\)", str(info.value))
    assert found is not None
    area = int(found.group(1))
    assert area < 360 * 240 - 80 * 20 - 1000  # the shadow is still a hole
    grey, colour = decode_picture(_card(seed, knife=False))
    parts = [p for p in find_parts(grey, colour=colour).parts if p.not_a_part is None]
    assert len(parts) == 1 and parts[0].area == pytest.approx(360 * 240, rel=0.01)
