"""Parts on a support: a sheet, tray or light box under the parts, of a third grey level
between the table's and the parts', falls into the parts' class of the picture's one
threshold. It is no part (its outline runs across flat picture, or along the frame), and
the parts are its holes: each judged against the support as its surround."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image
from dualgrasp._scene import find_parts

#: Drawn this many times the size and averaged down: anti-aliased edges.
SUPERSAMPLE = 4
#: The dark parts on the sheet: (x, y, w, h) px, in the sheet's picture.
PLATES = ((150, 140, 120, 70), (330, 230, 90, 110))


def _sheet(*, top: int, seed: int = 0, print_on_plate: bool = False) -> np.ndarray:
    """A 640 x 480 px dark table (grey 60) lit from the left (a lamp's slope of 30 grey
    levels across), a light sheet (grey 200) from ``top`` down to row 420 and from
    column 80 rightwards, fading into the table over its last 120 px on the right (the
    threshold crosses that ramp: no edge), two dark plates (grey 40) on the sheet; a
    light mark (grey 170) printed on the first plate when ``print_on_plate``; Gaussian
    noise of 3 grey levels."""
    s = SUPERSAMPLE
    h, w = 480, 640
    big = np.full((h * s, w * s), 60.0)
    sheet = np.zeros((h * s, w * s))
    sheet[top * s : 420 * s, 80 * s : 600 * s] = 1.0
    ramp = np.clip((600.0 - (np.arange(w * s) + 0.5) / s) / 120.0, 0.0, 1.0)
    big += 140.0 * sheet * ramp[None, :]
    for x, y, pw, ph in PLATES:
        big[y * s : (y + ph) * s, x * s : (x + pw) * s] = 40.0
    if print_on_plate:
        x, y, _, _ = PLATES[0]
        big[(y + 20) * s : (y + 40) * s, (x + 20) * s : (x + 60) * s] = 170.0
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    img += np.linspace(0.0, 30.0, w)[None, :]
    img += np.random.default_rng(seed).normal(0.0, 3.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_parts_on_a_sheet_cut_by_the_frame_are_found_on_it(seed: int) -> None:
    scene = find_parts(_sheet(top=0, seed=seed))
    parts = [p for p in scene.parts if p.not_a_part is None]
    supports = [p for p in scene.parts if p.not_a_part is not None]
    assert len(supports) == 1 and "top" in supports[0].cut_edges
    assert sorted(p.bbox for p in parts) == sorted(PLATES)
    for p in parts:
        x, y, pw, ph = p.bbox
        assert math.dist(p.center_of_mass, (x + (pw - 1) / 2, y + (ph - 1) / 2)) < 0.5
        assert p.edge_share == 1.0 and not p.cut_edges
    r = plan_grasp_from_image(_png(_sheet(top=0, seed=seed)), GraspParams(objects="all"))
    planned = {p.bbox: g for p, g in zip(r.objects, r.object_results, strict=True)}
    assert all(planned[b].found for b in PLATES)
    assert not planned[supports[0].bbox].found
    assert planned[supports[0].bbox].reason_code == "not_a_part"


def test_what_is_printed_on_a_part_on_a_sheet_is_the_part() -> None:
    scene = find_parts(_sheet(top=0, print_on_plate=True))
    parts = [p for p in scene.parts if p.not_a_part is None]
    assert sorted(p.bbox for p in parts) == sorted(PLATES)
    _, _, pw, ph = PLATES[0]
    first = next(p for p in parts if p.bbox == PLATES[0])
    assert first.area == pw * ph  # the print filled in: the plate's own area


def test_the_holes_of_a_region_in_view_are_its_own() -> None:
    """The same sheet fully in view: it may be a part cut by its light (a key's
    highlights), whose holes are a bore or print, never parts of their own."""
    with pytest.raises(NoObjectError):
        find_parts(_sheet(top=40))


def test_a_hole_of_the_support_fading_into_it_is_no_part() -> None:
    """A dark plate on the sheet whose right-hand third fades into the sheet (a ramp the
    threshold crosses: no edge there): a hole of the support, but its outline lies on no
    edge along more than MAX_FLAT_SHARE of it, so it is not given a region of its own as
    a part; the two plates with edges all round are."""
    img = _sheet(top=0).astype(np.float64)
    x0, x1, y0, y1 = 200, 320, 340, 400
    ramp = np.clip((np.arange(x0, x1) - 280.0) / 40.0, 0.0, 1.0)  # from x 280 to 320
    img[y0:y1, x0:x1] = 40.0 + (img[y0:y1, x0:x1] - 40.0) * ramp[None, :]
    scene = find_parts(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    parts = [p for p in scene.parts if p.not_a_part is None]
    assert sorted(p.bbox for p in parts) == sorted(PLATES)
