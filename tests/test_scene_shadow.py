"""A shadow is not a part: a scanner's lamp casts the shadow of a light jigsaw piece's
edge onto the sheet as a dark band along it, with a soft outer edge (a penumbra) on the
sheet's side and the piece on the other. The threshold cuts the band out as a region of
its own (the piece falls into the sheet's class); what surrounds it, the penumbra and
the piece, is no background: it is listed as no part, never planned."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._scene import find_parts
from tests.scenes import camera_png

SHEET, PIECE, SHADOW = 230.0, 190.0, 40.0
#: The penumbra's width (px): the shadow's grey level falls linearly from the sheet's
#: to its own over it (about 20 px on a 300 dpi scan, jigsaw_Pieces10.jpg).
PENUMBRA = 20


def _picture(piece: bool, seed: int) -> bytes:
    """A 640 x 480 sheet (grey 230); unless ``piece`` is False a 240 x 150 px piece (grey
    190, 40 grey levels darker) on it; along the piece's top edge a 14 px shadow band
    (grey 40) whose upper edge is a ``PENUMBRA`` px ramp. Blurred by 1 px, sensor noise
    of 3 grey levels, as PNG."""
    img = np.full((480, 640), SHEET)
    if piece:
        img[200:350, 200:440] = PIECE
    img[186:200, 200:440] = SHADOW
    img[186 - PENUMBRA : 186, 200:440] = np.linspace(SHEET, SHADOW, PENUMBRA)[:, None]
    return camera_png(img, seed)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_shadow_band_of_a_piece_is_no_part(seed: int) -> None:
    """The band's surround is the penumbra on one side and the piece (40 grey levels off
    the sheet, a fifth of the band's contrast of 190) on the other: no background."""
    r = plan_grasp_from_image(_picture(True, seed), GraspParams(objects="all"))
    assert len(r.objects) == 1
    band = r.objects[0]
    assert band.not_a_part is not None and "surrounds it" in band.not_a_part
    assert (r.object_results[0].found, r.object_results[0].reason_code) == (False, "not_a_part")


@pytest.mark.parametrize("seed", [0, 1])
def test_a_dark_bar_on_the_sheet_beside_the_piece_is_a_part(seed: int) -> None:
    """The same piece with a dark bar (grey 40, sharp edges) 40 px to its right on the
    sheet: its surround is the sheet, it is a part."""
    img = cv2.imdecode(np.frombuffer(_picture(True, seed), np.uint8), cv2.IMREAD_GRAYSCALE)
    img = img.astype(np.float64)
    img[220:330, 480:540] = SHADOW
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    scene = find_parts(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    (bar,) = [p for p in scene.parts if p.bbox[0] > 450]
    assert bar.not_a_part is None
