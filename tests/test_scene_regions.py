"""Regions (``dualgrasp._scene._regions``) on their own: segmentations drawn exactly, away
from the origin and not square, so that a swapped axis, an offset or a boundary moved
gives another answer. Truth is counted from the drawn pixels with numpy."""

from __future__ import annotations

import numpy as np
import pytest

from dualgrasp._scene._regions import _edge_evidence, _fill_specks, _mask_rule, _regions


def _truth(mask: np.ndarray) -> tuple[tuple[int, int, int, int, int], tuple[float, float]]:
    """Bounding box, area and centre of mass (x, y) of a mask's pixels, by numpy."""
    rows, cols = np.nonzero(mask)
    x, y = int(cols.min()), int(rows.min())
    box = (x, y, int(cols.max()) - x + 1, int(rows.max()) - y + 1, int(rows.size))
    return box, (float(cols.mean()), float(rows.mean()))


def test_regions_measure_each_region_exactly() -> None:
    """Two regions off the origin, wider than high and higher than wide, one an L (its
    centre of mass off its box's centre): boxes, areas and centres of mass as numpy
    counts them; only those of ``limit`` px or more are kept (``limit`` inclusive)."""
    objects = np.zeros((90, 120), bool)
    objects[10:20, 30:80] = True  # a 50 x 10 px bar
    objects[40:85, 90:100] = True  # an L: a 10 x 45 px stem
    objects[75:85, 100:115] = True  # and a 15 x 10 px foot
    n, labels, stats, centroids, kept = _regions(objects, 500)
    assert n == 3 and kept == [1, 2]
    for k in kept:
        box, centre = _truth(labels == k)
        assert tuple(int(v) for v in stats[k]) == box
        assert centroids[k] == pytest.approx(centre, abs=1e-12)
    assert _regions(objects, 600)[4] == [2]  # the bar has 500 px, the L 600


def test_a_0_1_mask_is_part_on_its_ones() -> None:
    """A mask holding only 0 and 1 (uint8, int32 or float) is part where it is 1; a bool
    mask where True; an 8-bit one from 128 up."""
    mask = np.zeros((20, 30), np.uint8)
    mask[5:10, 8:20] = 1
    for given in (mask, mask.astype(np.int32), mask.astype(np.float64)):
        part, rule = _mask_rule(given)
        assert np.array_equal(part, mask == 1) and "0/1" in rule
    assert np.array_equal(_mask_rule(mask.astype(bool))[0], mask == 1)
    grey = mask * 127 + 1  # 1 and 128
    assert np.array_equal(_mask_rule(grey)[0], mask == 1)


def test_fill_specks_gives_a_region_its_pinholes_and_measures_it_again() -> None:
    """A 40 x 25 px plate off the origin with two pinholes (1 and 4 px, below ``limit``)
    near one end and a bore of 36 px, exactly ``limit`` (not below it): the pinholes
    become the plate's, the bore stays a hole; its area and centre of mass are then the
    filled plate's, as numpy counts them."""
    objects = np.zeros((80, 100), bool)
    objects[30:55, 20:60] = True
    objects[33, 24] = False  # pinholes
    objects[40:42, 26:28] = False
    objects[36:42, 45:51] = False  # a bore of 36 px
    _, labels, stats, centroids, kept = _regions(objects, 36)
    (k,) = kept
    _fill_specks(labels, stats, centroids, k, 36)
    filled = objects.copy()
    filled[33, 24] = True
    filled[40:42, 26:28] = True
    assert np.array_equal(labels == k, filled)
    box, centre = _truth(filled)
    assert tuple(int(v) for v in stats[k]) == box
    assert tuple(centroids[k]) == pytest.approx(centre, abs=1e-12)


def test_a_region_continues_into_a_refused_one_by_a_single_pixel() -> None:
    """Region 2's ring (``SURROUND_BAND`` px around it, square) holds exactly one pixel of
    region 1, the tip of a diagonal line 8 px from its corner: region 1 refused, 2
    continues into it; not refused, or one px farther, it does not."""
    from dualgrasp._scene._regions import SURROUND_BAND, _continues_into

    assert SURROUND_BAND[1] == 8
    for gap, into in [(8, 1), (9, None)]:
        objects = np.zeros((80, 90), bool)
        objects[10:20, 10:20] = True  # region 2's box ends at (19, 19)
        for i in range(20):  # region 1: a diagonal line from (19 + gap, 19 + gap) on
            objects[19 + gap + i, 19 + gap + i] = True
        _, labels, stats, _, _ = _regions(objects, 1)
        line, square = int(labels[19 + gap, 19 + gap]), int(labels[10, 10])
        assert _continues_into(labels, stats, square, {line}) == (line if into else None)
        assert _continues_into(labels, stats, square, set()) is None


def test_the_surround_is_read_against_the_background_surface_where_it_lies() -> None:
    """Under a lamp (the background rising 60 grey levels from left to right), a dark
    square far from the origin lies on the background all round: the ring around it is
    the background's within the fit's tolerance (its share 1), read at the ring's own
    place on the surface."""
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import _surround_share

    rng = np.random.default_rng(0)
    h, w = 120, 200
    picture = 120.0 + 60.0 * np.arange(w)[None, :] / (w - 1) + rng.normal(0, 1.5, (h, w))
    picture[60:80, 150:175] = 30.0
    img = np.clip(picture, 0, 255).astype(np.uint8)
    model = _background_residual(img, True)
    assert model is not None
    _, labels, stats, _, kept = _regions(img < 80, 100)
    (k,) = kept
    assert _surround_share(img, labels, stats, k, model) == pytest.approx(1.0, abs=0.01)


def test_a_pixel_of_a_region_is_the_regions() -> None:
    """``_a_pixel`` finds a pixel of the region in its box, also when the box's first
    pixels are not the region's (an L whose top left is another region's and the
    background)."""
    from dualgrasp._scene._regions import _a_pixel

    objects = np.zeros((40, 50), bool)
    objects[10:30, 30:35] = True  # the L's stem
    objects[25:30, 12:30] = True  # its foot
    objects[10:14, 12:16] = True  # another region in the L's box
    _, labels, stats, _, kept = _regions(objects, 1)
    for k in kept:
        row, col = _a_pixel(labels, stats, k)
        assert labels[row, col] == k


def test_the_edge_evidence_of_a_16_bit_picture_is_the_8_bit_ones() -> None:
    """The same picture in 16 bits (levels times 257): every region's edge evidence as in
    8 bits (the share on an edge the same, the step 257 times the 8-bit one)."""

    img = np.full((80, 120), 200, np.uint8)
    img[20:50, 30:70] = 60
    img[55:70, 80:110] = 90
    objects = img < 128
    _, labels, stats, _, kept = _regions(objects, 30)
    for k in kept:
        share8, step8 = _edge_evidence(img, labels, stats, k, 30, 3.0)
        share16, step16 = _edge_evidence(
            img.astype(np.uint16) * 257, labels, stats, k, 30, 3.0 * 257
        )
        assert share16 == share8
        assert step8 is not None and step16 == pytest.approx(257 * step8)


def test_the_surround_ring_reaches_8_px_each_way_and_no_farther() -> None:
    """A dark square on a flat table, dark bars 9 px from it on its four sides (just
    beyond ``SURROUND_BAND``'s 8 px): the ring around the square, 3 to 8 px out on every
    side alike, is all the table's (share 1)."""
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import SURROUND_BAND, _surround_share

    assert SURROUND_BAND == (3, 8)
    rng = np.random.default_rng(4)
    img = np.clip(200 + rng.normal(0, 1.0, (100, 160)), 0, 255).astype(np.uint8)
    img[40:60, 60:80] = 60  # the square, x 60 to 79
    img[30:70, 45:52] = 60  # a bar ending at x 51: 9 px left of the square
    img[30:70, 88:95] = 60  # a bar from x 88: 9 px right of it
    img[25:32, 55:85] = 60  # a bar ending at y 31: 9 px above the square (y 40 to 59)
    img[68:75, 55:85] = 60  # a bar from y 68: 9 px below it
    model = _background_residual(img, True)
    assert model is not None
    _, labels, stats, _, _ = _regions(img < 128, 50)
    k = int(labels[50, 70])
    assert _surround_share(img, labels, stats, k, model) == 1.0


def test_an_outline_across_flat_picture_is_all_on_no_edge() -> None:
    """A region drawn where the picture is flat (no grey step at its outline): its edge
    step is below ``floor`` and the whole of its outline lies on no edge, a share of
    exactly 1 (``Part.edge_share`` 0); the same region drawn dark on the picture, share
    0 and its step the contrast."""

    objects = np.zeros((70, 110), bool)
    objects[20:45, 40:80] = True
    _, labels, stats, _, (k,) = _regions(objects, 30)
    flat = np.full((70, 110), 150, np.uint8)
    share, step = _edge_evidence(flat, labels, stats, k, 30, 3.0)
    assert share == 1.0 and step is not None and abs(step) < 3.0
    drawn = flat.copy()
    drawn[objects] = 50
    share, step = _edge_evidence(drawn, labels, stats, k, 30, 3.0)
    assert share == 0.0 and step == pytest.approx(100.0)


def test_the_edge_of_a_region_with_a_single_inner_band_pixel_is_read() -> None:
    """A 5 x 5 px region: its inner band (2 to 6 px inside) is its one centre pixel, in
    every outline pixel's window; the outline's step is read from it (the contrast, no
    pixel on no edge), not taken for an outline with no inside in view."""

    img = np.full((50, 70), 200, np.uint8)
    img[20:25, 31:36] = 60
    _, labels, stats, _, (k,) = _regions(img < 128, 20)
    share, step = _edge_evidence(img, labels, stats, k, 20, 3.0)
    assert share == 0.0 and step == pytest.approx(140.0)


def test_cut_edges_are_the_work_areas_edges_a_region_reaches() -> None:
    """A region reaching each edge of the work area (its box starting at column or row 0,
    ending at the last) is cut there; one pixel short of it, not."""
    from dualgrasp._scene._regions import _cut_edges

    h, w = 40, 60
    for box, cut in [
        ((0, 10, 5, 5), ["left"]),
        ((10, 0, 5, 5), ["top"]),
        ((55, 10, 5, 5), ["right"]),
        ((10, 35, 5, 5), ["bottom"]),
        ((1, 1, 58, 38), []),
        ((0, 0, 60, 40), ["left", "top", "right", "bottom"]),
    ]:
        stats = np.array([[0, 0, w, h, 0], [*box, 25]], np.int32)
        assert _cut_edges(stats, 1, w, h) == cut, box


def test_a_supports_holes_of_limit_px_are_judged_against_it() -> None:
    """A light sheet (grey 200) off the origin on a dark table, with a dark part (grey 60)
    in a 12 x 12 px hole and a pinhole of 9 px (below ``limit``): the one hole of
    ``limit`` px or more is returned, its mask placed by its origin on exactly its
    pixels, its outline all on an edge of the part's contrast (140 grey levels)."""
    from dualgrasp._scene._regions import _support_holes

    picture = np.full((70, 120), 30, np.uint8)
    picture[10:60, 20:100] = 200  # the sheet, x 20 to 99, y 10 to 59
    picture[30:42, 50:62] = 60  # the part in its hole
    picture[20:23, 80:83] = 60  # a pinhole
    _, labels, stats, _, kept = _regions(picture == 200, 50)
    (k,) = kept
    found = _support_holes(picture, labels, stats, k, 50, 3.0)
    assert len(found) == 1
    (origin, mask, share, edge) = found[0]
    rows, cols = np.nonzero(mask)
    placed = np.zeros(labels.shape, bool)
    placed[rows + int(origin[1]), cols + int(origin[0])] = True
    truth = np.zeros(labels.shape, bool)
    truth[30:42, 50:62] = True
    assert np.array_equal(placed, truth)
    assert share == 0.0 and edge == pytest.approx(140.0)
    # ``limit`` inclusive: the 144 px hole with a limit of 144 px, not 145
    assert len(_support_holes(picture, labels, stats, k, 144, 3.0)) == 1
    assert _support_holes(picture, labels, stats, k, 145, 3.0) == []


def test_an_outline_pixel_with_no_inner_band_in_view_is_not_read() -> None:
    """A bar 3 px high has no inner band (2 to 6 px inside): no outline pixel has both
    sides in view, and there is no step (``None``), rather than one of no pixels."""

    img = np.full((50, 80), 200, np.uint8)
    img[20:23, 10:60] = 60
    _, labels, stats, _, (k,) = _regions(img < 128, 20)
    assert _edge_evidence(img, labels, stats, k, 20, 3.0) == (0.0, None)


def _part_before_a_board(x: int, grey: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A dark part (grey 60, x 30-80, y 20-45) on a light table (200) whose columns from
    ``x`` on are a board of grey ``grey``: the picture, the regions' labels and
    statistics, and the part's label."""
    objects = np.zeros((70, 110), bool)
    objects[20:45, 30:80] = True
    picture = np.full((70, 110), 200, np.uint8)
    picture[:, x:] = grey
    picture[objects] = 60
    _, labels, stats, _, (k,) = _regions(objects, 30)
    return picture, labels, stats, k


def test_a_step_of_just_over_half_the_edge_step_is_an_edge() -> None:
    """A dark part (grey 60) on a light table (200) but for its right side, where the
    table is 133: that side steps by 73, 0.52 of the part's edge step (140), and is an
    edge still (below half it would be on no edge): no outline pixel on no edge."""
    picture, labels, stats, k = _part_before_a_board(80, 133)
    assert _edge_evidence(picture, labels, stats, k, 30, 3.0) == (0.0, 140.0)


def test_an_outline_within_the_frame_margin_is_the_cut() -> None:
    """Outline pixels within ``FRAME_MARGIN`` + 1 = 3 px of the work area's edge are the
    cut, not looked at: a region of the top 3 rows has its outline all on the cut (share
    0, no step); one of the top 4 rows has its lowest row looked at (its step the
    contrast)."""
    from dualgrasp._scene._regions import FRAME_MARGIN, _edge_evidence

    assert FRAME_MARGIN == 2.0
    for rows, evidence in [(3, (0.0, None)), (4, (0.0, 140.0))]:
        objects = np.zeros((40, 60), bool)
        objects[0:rows, 10:50] = True
        picture = np.where(objects, 60, 200).astype(np.uint8)
        _, labels, stats, _, (k,) = _regions(objects, 30)
        assert _edge_evidence(picture, labels, stats, k, 30, 3.0) == evidence, rows


def test_the_edge_bands_skip_the_blur_of_the_outermost_two_px() -> None:
    """A long dark part (grey 60) whose outermost two px are blurred (grey 130) on a
    light table (200): its edge steps by its full contrast, 140 (the bands begin 2 px
    from the outline, beyond the blur, above and below as left and right)."""

    objects = np.zeros((60, 340), bool)
    objects[20:40, 20:320] = True
    picture = np.full((60, 340), 200, np.uint8)
    picture[objects] = 130
    picture[22:38, 22:318] = 60
    _, labels, stats, _, (k,) = _regions(objects, 30)
    assert _edge_evidence(picture, labels, stats, k, 30, 3.0) == (0.0, 140.0)


def test_one_background_pixel_beside_an_outline_is_its_outside_in_view() -> None:
    """A dark part in the opening of another region (a tray) that leaves 2 px of table
    around it, all of its outer band (3 to 6 px out) the tray's but for one table pixel
    in a notch: the outline pixels within ``EDGE_WINDOW`` of that pixel have their
    outside in view and step by the contrast (140); the rest are not read."""

    objects = np.zeros((60, 80), bool)
    objects[12:38, 22:48] = True  # the tray, from 8 px out ...
    objects[18:32, 28:42] = False  # ... to 3 px out: 2 px of table around the part
    objects[17, 35] = False  # the notch: one table pixel 3 px above the part
    objects[20:30, 30:40] = True  # the part, 10 x 10 px
    picture = np.where(objects, 60, 200).astype(np.uint8)
    _, labels, stats, _, _ = _regions(objects, 30)
    k = int(labels[25, 35])
    assert k != int(labels[12, 22])
    assert _edge_evidence(picture, labels, stats, k, 30, 3.0) == (0.0, 140.0)


def test_the_surround_is_read_at_its_own_rows_of_the_surface() -> None:
    """Under a lamp rising 40 grey levels from left to right and 40 from top to bottom, a
    dark square far from the origin (rows 60 to 79) lies on the background all round:
    its ring is the surface's at its own rows and columns (share 1), not at rows 100 px
    off (35 grey levels off, beyond the tolerance)."""
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import _surround_share

    rng = np.random.default_rng(0)
    h, w = 120, 200
    u, v = np.arange(w)[None, :] / (w - 1), np.arange(h)[:, None] / (h - 1)
    picture = 110.0 + 40.0 * u + 40.0 * v + rng.normal(0, 1.5, (h, w))
    picture[60:80, 150:175] = 30.0
    img = np.clip(picture, 0, 255).astype(np.uint8)
    model = _background_residual(img, True)
    assert model is not None
    _, labels, stats, _, (k,) = _regions(img < 80, 100)
    assert _surround_share(img, labels, stats, k, model) == pytest.approx(1.0, abs=0.01)


def test_a_surround_asked_whether_it_reaches_a_share_is_its_share_when_short() -> None:
    """A dark square in a faint shadow (10 grey levels below the table, beyond the fit's
    tolerance of about 3, within ``SURROUND_CONTRAST`` of its contrast, 140) that covers
    most of its ring: asked whether the share reaches 0.5 or 0.99, the answer is the share
    itself (1: the shadow is within the region's own tolerance), not the lower bound read
    within the fit's tolerance alone, which falls short."""
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import _surround_share

    rng = np.random.default_rng(1)
    img = np.clip(200 + rng.normal(0, 1.0, (100, 160)), 0, 255).astype(np.uint8)
    img[35:65, 52:88] = 190  # the shadow, over the ring (3 to 8 px out) but its top
    img[40:60, 60:80] = 60  # the square
    model = _background_residual(img, True)
    assert model is not None and model[2] < 10.0
    _, labels, stats, _, (k,) = _regions(img < 128, 50)
    assert _surround_share(img, labels, stats, k, model) == 1.0
    for enough in (0.5, 0.99):
        assert _surround_share(img, labels, stats, k, model, enough) == 1.0, enough


def test_a_region_continues_only_into_a_refused_region_its_ring_meets() -> None:
    """A refused region far from the square (above and left of it: a lower label) is not
    what the square continues into, though a region that is no refusal lies in its ring:
    none."""
    from dualgrasp._scene._regions import _continues_into

    objects = np.zeros((80, 90), bool)
    objects[2:8, 2:8] = True  # the refused region, far away: label 1
    objects[30:40, 30:40] = True  # the square
    objects[30:40, 45:50] = True  # a region 5 px right of it, in its ring
    _, labels, stats, _, _ = _regions(objects, 1)
    far, square, beside = int(labels[2, 2]), int(labels[30, 30]), int(labels[30, 45])
    assert far < beside
    assert _continues_into(labels, stats, square, {far}) is None
    assert _continues_into(labels, stats, square, {far, beside}) == beside


def _square_in_a_shade(ring: int, square: np.ndarray | None = None) -> float | None:
    """The surround share of a 20 x 20 px square (grey 60, or ``square``) at x 60, y 40 on
    a flat table (grey 200, no noise: a tolerance of 1 grey level) in a shade of grey
    ``ring`` over its whole ring (3 to 8 px out)."""
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import _surround_share

    img = np.full((100, 160), 200, np.uint8)
    img[31:69, 51:89] = ring
    img[40:60, 60:80] = 60 if square is None else square
    model = _background_residual(img, True)
    assert model is not None and model[2] == 1.0
    _, labels, stats, _, (k,) = _regions(img < 128, 50)
    return _surround_share(img, labels, stats, k, model)


def test_the_surround_is_background_within_a_share_of_the_regions_contrast() -> None:
    """A ring departing from the table by ``SURROUND_CONTRAST`` (0.15) of the square's
    contrast or less is background: 20 grey levels of 140 (0.143) are, 22 (0.157) not."""
    from dualgrasp._scene._regions import SURROUND_CONTRAST

    assert SURROUND_CONTRAST == 0.15
    assert _square_in_a_shade(180) == 1.0
    assert _square_in_a_shade(178) == 0.0


def test_the_contrast_of_a_small_region_is_the_median_of_all_its_pixels() -> None:
    """A square striped at the pixel pitch (rows of grey 40 and 100, 200 px each): its
    contrast is the median of all of its pixels, 130 below the table (a tolerance of
    19.5), not that of every other row (100 or 160): a ring 18 below is background, 22
    below is not."""
    stripes = np.full((20, 20), 100, np.uint8)
    stripes[0::2] = 40
    assert _square_in_a_shade(182, stripes) == 1.0
    assert _square_in_a_shade(178, stripes) == 0.0


def test_the_share_on_no_edge_is_the_outlines_stretch_across_flat_picture() -> None:
    """A dark part (grey 60) on a light table (200) whose right part lies on a dark
    board (62, from x 65): its outline over the board steps by 2 grey levels, below half
    its edge step (140), and is on no edge; the rest is on an edge: a share of about
    55 of its 146 outline pixels (0.38: the board holds the right 15 columns of its top
    and bottom rows and its right side), give or take those whose window reaches x 65."""
    picture, labels, stats, k = _part_before_a_board(65, 62)
    share, step = _edge_evidence(picture, labels, stats, k, 30, 3.0)
    assert step == 140.0 and 0.3 < share < 0.45


def test_a_mask_of_other_values_than_0_and_1_is_no_0_1_mask() -> None:
    """A uint8 mask of 0, 1 and 2 (a label image) is an 8-bit mask, part from 128 up (no
    pixel); a float mask of 0, 0.5 and 1 is refused (no half of a float's range is a
    convention), not taken for a 0/1 mask."""
    from dualgrasp import DualGraspError

    labels = np.zeros((20, 30), np.uint8)
    labels[5:10, 8:20] = 1
    labels[12:16, 8:20] = 2
    part, rule = _mask_rule(labels)
    assert not part.any() and "128" in rule
    with pytest.raises(DualGraspError, match="float64"):
        _mask_rule(labels.astype(np.float64) / 2.0)


def test_the_edge_is_read_near_the_pictures_edge_too() -> None:
    """A dark bar 6 px wide, 7 px from the picture's left edge (its bands whole, its
    window clipped there), under a light rising 1 grey level a row: every outline
    pixel's window sums begin at the picture's first column, and its evidence is that of
    the same bar 30 px to the right (its window whole)."""

    evidence = []
    for x in (7, 37):
        objects = np.zeros((60, 80), bool)
        objects[5:55, x : x + 6] = True
        picture = (140 + np.arange(60)[:, None] + np.zeros((1, 80))).astype(np.uint8)
        picture[objects] = 60
        _, labels, stats, _, (k,) = _regions(objects, 30)
        evidence.append(_edge_evidence(picture, labels, stats, k, 30, 3.0))
    assert evidence[0] == evidence[1]
    assert evidence[0][1] is not None and evidence[0][0] == 0.0


def test_the_surround_reaches_the_pictures_first_row() -> None:
    """A dark square 4 px below the picture's top edge, its ring (3 to 8 px out) reaching
    the first row, which is dark (a fixture's edge): the ring's pixels on that row are
    read (not background), and the share is below 1; likewise in the first column."""
    from dualgrasp._scene._light import _background_residual
    from dualgrasp._scene._regions import _surround_share

    img = np.full((60, 100), 200, np.uint8)
    img[0, 20:80] = 100
    img[4:24, 40:60] = 60
    # As drawn (the first row), and turned (the first column).
    for picture, inside in ((img, (10, 50)), (np.ascontiguousarray(img.T), (50, 10))):
        model = _background_residual(picture, True)
        assert model is not None
        _, labels, stats, _, _ = _regions(picture < 80, 50)
        share = _surround_share(picture, labels, stats, int(labels[inside]), model)
        assert share is not None and 0.8 < share < 1.0


def test_the_surround_ring_of_the_outer_outline_leaves_the_holes_out() -> None:
    """A 60 x 60 px square with a 20 x 20 px hole: its ring 3 to 8 px outside the outline
    runs inside the hole too; with ``outer`` only outside the square, every ring pixel
    more than 3 and at most 8 px from it (Chebyshev: the square dilations)."""
    from dualgrasp._scene._regions import _surround_ring

    labels = np.zeros((100, 100), np.int32)
    labels[20:80, 20:80] = 1
    labels[40:60, 40:60] = 0
    stats = np.array([[0, 0, 100, 100, 0], [20, 20, 60, 60, 3200]], np.int32)
    for outer in (False, True):
        (y0, x0), _, rows, cols = _surround_ring(labels, stats, 1, outer=outer)
        y, x = rows + y0, cols + x0
        in_hole = (y >= 40) & (y < 60) & (x >= 40) & (x < 60)
        assert in_hole.any() != outer
        if outer:
            gap = np.maximum(np.maximum(20 - x, x - 79), np.maximum(20 - y, y - 79))
            assert gap.min() == 4 and gap.max() == 8


def _plate_with_a_hole(
    hole: np.ndarray, shape: tuple[int, int], box: tuple[slice, slice]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A dark plate (60, over ``box``) on a light table (200) whose region has the hole
    ``hole`` (a mask), the hole showing the plate's own grey (the threshold's artefact:
    its outline across flat picture): the picture, labels, statistics, label."""
    picture = np.full(shape, 200, np.uint8)
    picture[box] = 60
    objects = picture < 128
    objects[hole] = False
    _, labels, stats, _, (k,) = _regions(objects, 64)
    return picture, labels, stats, k


def _hole_outline(labels: np.ndarray, k: int) -> tuple[int, float]:
    """The points and the area (``cv2.contourArea``) of region ``k``'s one hole outline."""
    import cv2

    contours, tree = cv2.findContours(
        (labels == k).astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE
    )
    (hole,) = [c for c, t in zip(contours, tree[0], strict=True) if t[3] >= 0]
    return len(hole), float(cv2.contourArea(hole))


def test_a_hole_counts_from_limit_px_whatever_the_number_of_specks() -> None:
    """A plate with a hole of 8 x 8 px (its outline through the plate's pixels around it:
    ``cv2.contourArea`` 79 px, 32 points) and 300 pinholes of one pixel: with ``limit``
    79 the hole's outline counts (its stretch on no edge), with 80 it does not, nor with
    a ``limit`` above the box's area (the outer outline alone); the specks never do."""
    hole = np.zeros((120, 160), bool)
    hole[50:58, 70:78] = True
    rng = np.random.default_rng(7)
    rows, cols = rng.integers(25, 95, 300), rng.integers(35, 125, 300)
    keep = ~((rows >= 48) & (rows < 60) & (cols >= 68) & (cols < 80))
    hole[rows[keep], cols[keep]] = True  # pinholes of one pixel
    picture, labels, stats, k = _plate_with_a_hole(hole, (120, 160), np.s_[20:100, 30:130])
    counted, _ = _edge_evidence(picture, labels, stats, k, 79, 3.0)
    assert counted > 0.05
    for limit in (80, labels.size):
        share, step = _edge_evidence(picture, labels, stats, k, limit, 3.0)
        assert share == 0.0 and step == pytest.approx(140.0)


def test_a_hole_near_the_bounds_that_skip_it_still_counts() -> None:
    """The two shortcuts that spare the specks' areas are exact, not just ample. A
    diamond hole (|x - 80| + |y - 70| <= 16) encloses 578 px with 68 outline points:
    its area is within a factor 1.3 of the isoperimetric bound n^2 / (2 pi) = 736 that
    lets its area go unmeasured, and a bound twice as loose (n^2 / (4 pi) = 368) would
    skip it. A square frame 60 px wide with 12 px walls has a hole of 1367 px, above a
    quarter of its box's (59 x 59 = 3481: the box bound that reads the outer outline
    alone). Each counts from ``limit`` equal to its area, not one more."""
    yy, xx = np.mgrid[:140, :160]
    diamond = np.abs(yy - 70) + np.abs(xx - 80) <= 16
    frame = np.zeros((100, 100), bool)
    frame[32:68, 32:68] = True
    for hole, shape, box, points, area in (
        (diamond, (140, 160), np.s_[20:120, 20:140], 68, 578.0),
        (frame, (100, 100), np.s_[20:80, 20:80], 144, 1367.0),
    ):
        picture, labels, stats, k = _plate_with_a_hole(hole, shape, box)
        assert _hole_outline(labels, k) == (points, area)
        counted, _ = _edge_evidence(picture, labels, stats, k, int(area), 3.0)
        share, _ = _edge_evidence(picture, labels, stats, k, int(area) + 1, 3.0)
        assert counted > 0.1 and share == 0.0


def test_the_outer_outline_of_a_region_in_pieces_is_every_pieces() -> None:
    """A region of two pieces, a ring and a disc in its hole (one label: a region the
    colour level shrank may come apart), read on its outer outlines alone (``limit``
    above the box's area): the disc's outline is one of them, as the ring's is, and it
    lies across flat picture (the hole shows the ring's own grey), so part of the outline
    is on no edge; the ring's own outline is all on an edge."""
    yy, xx = np.mgrid[:80, :80]
    r = np.hypot(yy - 40, xx - 40)
    labels = np.zeros((80, 80), np.int32)
    labels[(r < 30) & (r >= 18)] = 1
    labels[r < 8] = 1
    picture = np.where(r < 30, 60, 200).astype(np.uint8)
    rows, cols = np.nonzero(labels == 1)
    x, y = int(cols.min()), int(rows.min())
    box = [x, y, int(cols.max()) - x + 1, int(rows.max()) - y + 1, int(rows.size)]
    stats = np.array([[0, 0, 0, 0, 0], box], np.int32)
    share, step = _edge_evidence(picture, labels, stats, 1, labels.size, 3.0)
    assert 0.1 < share < 0.5 and step == pytest.approx(140.0)


def test_a_limit_of_zero_or_below_counts_every_hole_as_one_does() -> None:
    """``limit`` 1, 0 or negative (``find_parts`` takes any ``min_area``): every hole's
    outline counts, the same evidence each time, no error."""
    hole = np.zeros((60, 80), bool)
    hole[25:35, 35:45] = True
    picture, labels, stats, k = _plate_with_a_hole(hole, (60, 80), np.s_[10:50, 15:65])
    one = _edge_evidence(picture, labels, stats, k, 1, 3.0)
    assert one[0] > 0.1
    for limit in (0, -5):
        assert _edge_evidence(picture, labels, stats, k, limit, 3.0) == one


@pytest.mark.parametrize("turned", [False, True])
def test_a_hole_filling_its_box_but_a_column_still_counts(turned: bool) -> None:
    """The box bound is the box's own: a frame of 1 px walls, 20 x 500 px (and turned,
    500 x 20), with a 13 x 13 px block inside against a long wall (where its outline has
    an inside to read), has a hole of more than (20 - 2) x (500 - 1) px, within one
    column and a row of the bound (20 - 1) x (500 - 1): from ``limit`` equal to its
    area, its outline counts."""
    objects = np.zeros((540, 60), bool)
    objects[20:520, 20:40] = True
    objects[21:519, 21:39] = False  # the frame's hole
    objects[200:213, 21:34] = True  # the block, against the left wall
    picture = np.where(objects, 60, 200).astype(np.uint8)
    picture[21:519, 21:39] = 60  # the hole shows the frame's own grey
    if turned:
        objects, picture = objects.T.copy(), picture.T.copy()
    _, labels, stats, _, (k,) = _regions(objects, 64)
    _, area = _hole_outline(labels, k)
    assert (20 - 2) * (500 - 1) < area < (20 - 1) * (500 - 1)
    counted, _ = _edge_evidence(picture, labels, stats, k, int(area), 3.0)
    share, _ = _edge_evidence(picture, labels, stats, k, int(area) + 1, 3.0)
    assert counted > 0.0 and share == 0.0
