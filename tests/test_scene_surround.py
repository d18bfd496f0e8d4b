"""A region is a part only when what surrounds it is the background: marks that lie on
another object (letters on a key, print on a card) are listed as no part, never planned;
a part on the background, with a bore that shows the background, is planned as before."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._scene import find_parts
from tests.rails import Belt
from tests.scenes import camera_png

MARKS_X = (180, 280, 380)


def _marks(carrier: float | None, seed: int = 0) -> bytes:
    """A 640 x 480 table (grey 200), three dark bars (grey 40, 60 x 120 px) and, unless
    ``carrier`` is None, a 360 x 240 plate of grey ``carrier`` under them; blurred by
    1 px, sensor noise of 3 grey levels, as PNG."""
    img = np.full((480, 640), 200.0)
    if carrier is not None:
        img[120:360, 140:500] = carrier
    for x in MARKS_X:
        img[180:300, x : x + 60] = 40.0
    return camera_png(img, seed)


@pytest.mark.parametrize("seed", [0, 1])
def test_marks_on_an_object_are_no_part(seed: int) -> None:
    """Otsu's threshold puts the plate (grey 150, the table 200) in the table's class:
    the bars are regions of their own, whose surround is the plate, 50 grey levels off
    the table (more than a quarter of the bars' contrast, and than the noise)."""
    r = plan_grasp_from_image(_marks(150.0, seed), GraspParams(objects="all"))
    bars = [p for p in r.objects if p.bbox[1] < 200 and p.bbox[3] > 100]
    assert len(bars) == 3
    for part, result in zip(r.objects, r.object_results, strict=True):
        if part in bars:
            assert part.not_a_part is not None and "surrounds it" in part.not_a_part
            assert (result.found, result.reason_code) == (False, "not_a_part")
    assert not any(g.found for g in r.object_results)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_same_marks_on_the_background_are_parts(seed: int) -> None:
    r = plan_grasp_from_image(_marks(None, seed), GraspParams(objects="all"))
    assert len(r.objects) == 3
    assert all(p.not_a_part is None for p in r.objects)
    assert all(g.found for g in r.object_results)


def test_a_part_on_a_tile_a_little_off_the_table_is_a_part() -> None:
    """A tray (a sheet) under the bars, 15 grey levels off the table: within a quarter
    of the bars' contrast (160), their background there."""
    r = plan_grasp_from_image(_marks(185.0), GraspParams(objects="all"))
    assert len(r.objects) == 3
    assert all(p.not_a_part is None for p in r.objects)


def test_a_plate_with_a_bore_is_a_part_and_its_bore_a_hole() -> None:
    """The bore shows the table: the ring inside it is background, the plate is a part
    (the bore no region of its own)."""
    img = np.full((480, 640), 200.0)
    img[140:340, 200:440] = 60.0
    cv2.circle(img, (320, 240), 40, 200.0, -1)
    png = np.frombuffer(camera_png(img, 0), np.uint8)
    scene = find_parts(cv2.imdecode(png, cv2.IMREAD_GRAYSCALE))
    assert len(scene.parts) == 1 and scene.parts[0].not_a_part is None
    r = plan_grasp_from_image(png.tobytes())
    assert r.found and r.object is not None
    cx, cy = r.center_of_mass
    assert abs(cx - 319.5) < 1.0 and abs(cy - 239.5) < 1.0


@pytest.mark.parametrize("bore", [0.0, 50.0])
def test_a_plate_on_a_belt_between_light_rails_lies_on_its_background(bore: float) -> None:
    """The border is mostly the rails (grey 205) and the belt (155) is off them, with an
    edge along each rail: but it reaches the frame, so it is background, not a carrier."""
    b = Belt(rail=50, rail_level=205.0, belt=155.0, plate_level=45.0, bore=bore, noise=3.0)
    r = plan_grasp_from_image(b.encoded())
    assert r.object is not None and r.object.not_a_part is None
    assert r.found and r.reason_code is None


def test_nonzero_is_numpys() -> None:
    """The regions' pixel lists (``_nonzero``, from OpenCV) are ``np.nonzero``'s: the
    same indices in the same order, on masks dense and sparse, strided and empty."""
    from dualgrasp._scene._regions import _nonzero

    rng = np.random.default_rng(7)
    for density in (0.0, 0.01, 0.5, 1.0):
        mask = (rng.random((97, 131)) < density).view(np.uint8)
        for view in (mask, mask[::2, ::3], mask[5:50, 7:9]):
            got = _nonzero(view)
            want = np.nonzero(view)
            assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


@pytest.mark.parametrize("carrier", [None, 150.0, 185.0])
def test_surround_share_enough_is_a_lower_bound_with_the_same_verdict(
    carrier: float | None,
) -> None:
    """Asked only whether the share reaches a value, the ring's share within the fit's
    own tolerance is returned when it does (a lower bound of the share); the verdict
    is the full share's either way."""
    from dualgrasp._image import decode_image
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import MIN_SURROUND_SHARE, _regions, _surround_share

    img = decode_image(_marks(carrier))
    _, labels, stats, _, kept = _regions(img < 100, 500)
    model = _background_residual(img, True)
    assert model is not None and kept
    for k in kept:
        full = _surround_share(img, labels, stats, k, model)
        for enough in (0.0, 0.3, MIN_SURROUND_SHARE, 0.9, 1.0):
            least = _surround_share(img, labels, stats, k, model, enough)
            assert full is not None and least is not None
            assert least <= full
            assert (least >= enough) == (full >= enough)
            if least < enough:
                assert least == full


@pytest.mark.parametrize("carrier", [None, 150.0])
def test_a_recent_background_fit_is_the_fit_made_anew(carrier: float | None) -> None:
    """The surround rule's fit from the border may reuse the segmentation's when it
    starts from the same background samples: the same coefficients and tolerance as a
    fit made with nothing kept, and the kept arrays cannot be changed by a caller."""
    from dualgrasp._image import _otsu, decode_image
    from dualgrasp._scene import _light

    img = decode_image(_marks(carrier))
    find_parts(img)  # leaves its fits behind
    kept = _light._background_residual(img, True)
    _light._forget_fits()
    fresh = _light._background_residual(img, True)
    assert kept is not None and fresh is not None
    assert np.array_equal(kept[0], fresh[0]) and kept[2] == fresh[2]
    fit = _light._fit_background(img, True, _otsu(img), from_border=True)
    assert fit is not None and not fit[0].flags.writeable and not fit[2].flags.writeable
    # A new picture forgets the last one's fits.
    find_parts(decode_image(_marks(185.0)))
    assert all(
        k[3] != img[:: k[2], :: k[2]].astype(np.float64).tobytes() for k in _light._RECENT_FITS
    )
