"""The belt between rails (``dualgrasp._scene._belt``) on its own: ``_belt_band`` on
segmentations drawn exactly (a region of the objects' class spanning the work area, rails
of the other class), each rule at its boundary, in either orientation."""

from __future__ import annotations

import numpy as np
import pytest

from dualgrasp._scene._belt import BELT_MARGIN, BELT_REACH, RAIL_EDGE, _belt_band, _on_the_belt
from dualgrasp._scene._regions import _regions

H, W = 60, 80
LIMIT = 16


def _band(objects: np.ndarray) -> tuple[int, int, int, int] | None:
    return _belt_band(*_regions(objects, LIMIT), LIMIT)


def _across(top: int, bottom: int) -> np.ndarray:
    """A belt from left to right over rows ``top`` to ``bottom - 1`` (the rails beyond,
    of the other class), with a 10 x 10 px part on it (a hole of the belt's class)."""
    objects = np.zeros((H, W), bool)
    objects[top:bottom, :] = True
    mid = (top + bottom) // 2
    objects[mid - 5 : mid + 5, 35:45] = False
    return objects


@pytest.mark.parametrize("turned", [False, True])
def test_a_belt_must_be_narrower_than_the_work_area_by_its_margins(turned: bool) -> None:
    """A region reaching two opposite edges is a belt when its extent across is less than
    the work area's less ``2 * BELT_MARGIN`` px: with rails of 2 px it is, with rails of
    1 and 2 px (the work area's less 3 px) too, with a rail of one px on each side (an
    extent of exactly the work area's less 2 px) it is not: no room for the margins.
    Across (rails above and below) and along (rails left and right, the picture
    turned)."""
    assert BELT_MARGIN == 1
    for top, bottom, band in [
        (2, H - 2, (0, 3, W, H - 6)),
        (1, H - 2, (0, 2, W, H - 5)),  # a rail of 1 px and one of 2: room for both margins
        (1, H - 1, None),
    ]:
        objects = _across(top, bottom)
        if turned:
            objects = np.ascontiguousarray(objects.T)
            band = None if band is None else (band[1], band[0], band[3], band[2])
        assert _band(objects) == band, (top, bottom)


def test_a_belt_meets_each_edge_along_a_third_of_its_width_at_least() -> None:
    """A region spanning the work area along a chord is a large part cut by the frame, not
    a belt: at the right edge, or the left, the belt (30 rows high) is cut to
    ``30 / BELT_REACH`` = 10 rows, still a belt; to 9 rows, no belt."""
    assert BELT_REACH == 3
    for edge in (0, W - 1):
        for reach, band in [(10, (0, 16, W, 28)), (9, None)]:
            objects = _across(15, 45)
            objects[15 + reach : 45, edge] = False
            assert _band(objects) == band, (edge, reach)


def test_a_belt_band_holds_three_px_at_least() -> None:
    """A belt 5 rows high leaves a band of 3 rows inside its margins: a belt; 4 rows
    leave 2: none; likewise a belt 5 or 4 columns wide from top to bottom. A belt from the
    second row (a rail of one px above) is one too."""
    assert _band(np.pad(np.ones((5, W), bool), ((20, H - 25), (0, 0)))) == (0, 21, W, 3)
    assert _band(np.pad(np.ones((4, W), bool), ((20, H - 24), (0, 0)))) is None
    assert _band(_across(1, H - 3)) == (0, 2, W, H - 6)
    # turned: a belt 5 columns wide, from top to bottom
    assert _band(np.pad(np.ones((H, 5), bool), ((0, 0), (20, W - 25)))) == (21, 0, 3, H)
    assert _band(np.pad(np.ones((H, 4), bool), ((0, 0), (20, W - 24)))) is None


def test_a_belt_holds_every_other_part() -> None:
    """Every other region must lie within the belt's box: one in a part's opening down to
    the belt's last row (its box ending where the belt's does) is; one on the lower rail,
    apart from the belt, is not, and there is no band (the belt is not all there is to
    look at)."""
    objects = np.zeros((H, W), bool)
    objects[15:45, :] = True  # the belt, rows 15 to 44
    objects[30:45, 30:51] = False  # a part's opening, down to the rail
    objects[35:45, 35:46] = True  # a region in it, to the belt's last row
    assert _band(objects) == (0, 16, W, 28)
    objects[50:55, 60:70] = True  # a region on the rail
    assert _band(objects) is None


def test_a_region_within_rail_edge_px_of_a_rail_is_the_rails_edge() -> None:
    """On the belt alone, a dark streak along either rail reaching ``RAIL_EDGE`` px into
    the belt is the rail's edge (blur, JPEG ringing), dropped; one px deeper it is kept,
    as the part in the middle is."""
    assert RAIL_EDGE == 8
    rng = np.random.default_rng(0)
    for depth, kept in [(RAIL_EDGE, 1), (RAIL_EDGE + 1, 3)]:
        belt = np.clip(200 + rng.normal(0, 2, (60, 200)), 0, 255).astype(np.uint8)
        belt[0:depth, 20:60] = 60  # the streak along the upper rail
        belt[60 - depth : 60, 150:190] = 60  # and one along the lower rail
        belt[25:40, 90:130] = 60  # the part
        *_, (_, _, stats, _, found) = _on_the_belt(belt, (0, 0, 200, 60), LIMIT)
        assert len(found) == kept, depth
        assert any(int(stats[k, 1]) == 25 for k in found)


def _on_a_belt_of(objects: np.ndarray, limit: int = LIMIT) -> bool:
    from dualgrasp._scene._belt import _on_a_belt

    _, labels, stats, _, kept = _regions(objects, limit)
    return _on_a_belt(labels, stats, kept, limit)


def test_the_border_class_is_a_belt_when_a_spanning_region_has_a_part_sized_hole() -> None:
    """A region reaching the left and the right edge with a hole fully in view is the
    belt (the real part its hole) when the hole has ``limit`` px or more: 100 px with
    ``limit`` 100, not with 101; likewise from top to bottom. A region reaching only
    the left and top edges, or none (a plate with a bore), is no belt."""
    objects = np.zeros((H, W), bool)
    objects[15:45, :] = True
    objects[25:35, 35:45] = False  # the part: a 10 x 10 px hole
    assert _on_a_belt_of(objects, 100)
    assert not _on_a_belt_of(objects, 101)
    assert _on_a_belt_of(np.ascontiguousarray(objects.T), 100)  # from top to bottom
    plate = np.zeros((H, W), bool)
    plate[15:45, 10:70] = True  # fully in view: a plate with a bore, no belt
    plate[25:35, 35:45] = False
    assert not _on_a_belt_of(plate, 100)
    corner = objects.copy()
    corner[:, W - 10 :] = False
    corner[0:15, 0:10] = True  # up to the top edge, no longer to the right one
    assert not _on_a_belt_of(corner, 100)


def _band_picture(belt: float, part: float, seed: int) -> np.ndarray:
    """A 60 x 200 px band sampled every 8 px (``FLAT_STEP``: 8 rows of 25 samples): the
    belt at grey ``belt`` (noise 4 grey levels) over rows 32 to 59, half the samples; a
    part at ``part`` (noise 1, a closer fit) above it, but for a strip of 40 columns at
    grey 120 (a label, of neither level): 40 % of the samples."""
    rng = np.random.default_rng(seed)
    img = belt + rng.normal(0.0, 4.0, (60, 200))
    img[:32] = part + rng.normal(0.0, 1.0, (32, 200))
    img[:32, :40] = 120.0
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_belt_is_the_class_whose_fit_takes_in_half_the_band(seed: int) -> None:
    """Of the two classes' background fits, one taking in half the band or more (the
    belt is most of it) is the belt's, even when the other (a part's, 40 %) fits closer:
    a dark belt (grey 60) under a smooth bright part (grey 180) is dark, a bright belt
    under a smooth dark part bright."""
    from dualgrasp._scene._belt import _belt_is_bright

    assert not _belt_is_bright(_band_picture(60.0, 180.0, seed))
    assert _belt_is_bright(_band_picture(180.0, 60.0, seed))
