"""Touching parts are refused as one: convex parts of one shade that touch through narrow
necks, two of them or a clump of many, are one region of the threshold; it is listed with
``reason_code`` ``parts_touching``, never planned. One part with a waist (a screw's head
and shank, a T, a key, a dumbbell, an L, a jigsaw piece) is a part."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._split import _pieces, _touching
from tests.scenes import camera_png


def _encoded(img: np.ndarray, seed: int) -> bytes:
    """``img`` (grey levels, float) blurred by 1 px, with sensor noise of 3 grey levels,
    as PNG."""
    return camera_png(img, seed)


def _grains(seed: int) -> bytes:
    """Two dark grains (grey 50) on a light table (grey 200), 640 x 480: an ellipse of
    120 x 36 px lying, a second of 36 x 110 px standing, the tip of the first touching
    the side of the second."""
    img = np.full((480, 640), 200.0)
    cv2.ellipse(img, (260, 240), (60, 18), 0, 0, 360, 50.0, -1)
    cv2.ellipse(img, (338, 240), (18, 55), 0, 0, 360, 50.0, -1)
    return _encoded(img, seed)


@pytest.mark.parametrize("seed", [0, 1])
def test_two_touching_grains_are_refused_as_touching(seed: int) -> None:
    r = plan_grasp_from_image(_grains(seed), GraspParams(objects="all"))
    assert len(r.objects) == 1
    (part,) = r.objects
    assert part.not_a_part is not None and "touching" in part.not_a_part
    assert (r.object_results[0].found, r.object_results[0].reason_code) == (
        False,
        "parts_touching",
    )


@pytest.mark.parametrize("shape", ["screw", "tee", "grain"])
def test_one_part_with_a_waist_is_a_part(shape: str) -> None:
    """A screw (a 30 x 40 px head, a 180 x 16 px shank), a T (a 220 x 30 px bar, a 30 x
    110 px stem) and one grain alone: each a part, planned."""
    img = np.full((480, 640), 200.0)
    if shape == "screw":
        img[220:260, 200:230] = 50.0
        img[232:248, 230:410] = 50.0
    elif shape == "tee":
        img[160:190, 200:420] = 50.0
        img[190:300, 295:325] = 50.0
    else:
        cv2.ellipse(img, (320, 240), (60, 18), 0, 0, 360, 50.0, -1)
    scene = find_parts(cv2.imdecode(np.frombuffer(_encoded(img, 0), np.uint8), 0))
    assert len(scene.parts) == 1 and scene.parts[0].not_a_part is None


def test_the_neck_must_be_narrow_against_both_pieces() -> None:
    """The same two discs (radius 40 px): touching (a neck of a few px) they are two
    parts; overlapping by half their radius (a neck wider than half their width, a part
    shaped so), one."""
    touching = np.zeros((200, 300), np.uint8)
    cv2.circle(touching, (100, 100), 40, 1, -1)
    cv2.circle(touching, (179, 100), 40, 1, -1)
    assert _touching(touching, 100) is not None
    overlapping = np.zeros((200, 300), np.uint8)
    cv2.circle(overlapping, (100, 100), 40, 1, -1)
    cv2.circle(overlapping, (160, 100), 40, 1, -1)
    assert _touching(overlapping, 100) is None


def _square_touching_disc(chip: tuple[int, int] = (0, 0), tab: int = 0) -> np.ndarray:
    """A 60 x 60 px square (x 60 to 119, y 70 to 129) touching a disc of radius 30 px
    on its right through a neck of 14 px; ``chip`` (depth, width px) bitten out of the
    square's top edge, ``tab`` px of a 10 px wide tab sticking out of its left side."""
    mask = np.zeros((240, 260), np.uint8)
    mask[70:130, 60:120] = 1
    depth, width = chip
    mask[70 : 70 + depth, 80 : 80 + width] = 0
    mask[95:105, 60 - tab : 60] = 1
    cv2.circle(mask, (149, 100), 30, 1, -1)
    return mask


def test_a_chipped_grain_is_still_convex() -> None:
    """A piece of solidity 0.94 (a square with a 14 x 15 px chip) is convex
    (``MIN_SOLIDITY`` 0.9): touching a disc, the two are refused as touching."""
    assert _touching(_square_touching_disc(chip=(14, 15)), 100) is not None


def test_a_piece_with_a_tab_is_not_a_grain() -> None:
    """A square with a 40 px tab (solidity about 0.8, a bracket's shape) touching a disc
    is no pair of convex pieces: not refused as touching (with a 10 px tab, solidity
    above 0.9, it is)."""
    assert _touching(_square_touching_disc(tab=10), 100) is not None
    assert _touching(_square_touching_disc(tab=40), 100) is None


def test_triangles_tip_to_tip_are_touching() -> None:
    """Two triangles meeting tip to tip through a neck of 4 px (a bow tie): the outline's
    convex hull has only 4 corners, enough to look for the neck."""
    mask = np.zeros((140, 160), np.uint8)
    cv2.fillPoly(mask, [np.array([[20, 20], [20, 120], [83, 70]])], 1)
    cv2.fillPoly(mask, [np.array([[140, 20], [140, 120], [77, 70]])], 1)
    outline = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
    assert len(cv2.convexHull(outline, returnPoints=False)) == 4
    assert _touching(mask, 100) is not None


def _discs(count: int) -> list[tuple[tuple[int, int], int]]:
    """Centres and radii (px) of ``count`` touching discs (3, 5 or 8) in a 640 x 480
    picture, each overlapping its neighbours by 2 px at most: 3 in a triangle, each
    touching the other two (the gap between them a hole); 5 of radii 30 to 40 px in a
    zigzag chain; 8 as a disc of radius 40 px ringed by seven of 30 px that also touch
    one another, so that the middle one's necks are set back from the convex hull."""
    if count == 3:
        return [((250, 240), 40), ((328, 240), 40), ((289, 173), 40)]
    if count == 5:
        found = [((100, 240), 36)]
        for k, r in enumerate([30, 40, 33, 38], 1):
            (px, py), pr = found[-1]
            d, turn = pr + r - 2, 0.5 if k % 2 else -0.5
            found.append(((round(px + d * np.cos(turn)), round(py + d * np.sin(turn))), r))
        return found
    ring = [2 * np.pi * k / 7 for k in range(7)]
    return [((320, 240), 40)] + [
        ((round(320 + 68 * np.cos(a)), round(240 + 68 * np.sin(a))), 30) for a in ring
    ]


def _clump(count: int) -> np.ndarray:
    """The discs of :func:`_discs` as a mask (1 on them), or for ``count`` 4, four
    60 x 100 px rectangles in a staircase, each overlapping the next by 3 x 3 px at a
    corner."""
    mask = np.zeros((480, 640), np.uint8)
    if count == 4:
        for k in range(4):
            x, y = 60 + 97 * k, 60 + 57 * k
            mask[y : y + 60, x : x + 100] = 1
        return mask
    for centre, r in _discs(count):
        cv2.circle(mask, centre, r, 1, -1)
    return mask


@pytest.mark.parametrize("count", [3, 4, 5, 8])
def test_a_clump_of_touching_parts_is_refused_with_its_pieces_counted(count: int) -> None:
    """Clumps of 3, 5 and 8 touching discs and of 4 rectangles touching at corners, drawn
    dark on a light table (blurred, noisy, as PNG): one region, refused as touching parts
    (never planned), its pieces counted right, on the drawn mask and in the picture."""
    mask = _clump(count)
    assert cv2.connectedComponents(mask)[0] == 2  # one region
    found = _touching(mask, 500)
    assert found is not None and found.pieces == count
    assert found.neck < 0.5 * found.thinner
    img = np.where(mask > 0, 50.0, 200.0)
    r = plan_grasp_from_image(_encoded(img, count), GraspParams(objects="all"))
    (part,) = r.objects
    assert part.not_a_part is not None
    assert part.not_a_part.startswith(f"touching parts: {count} convex pieces")
    assert (r.object_results[0].found, r.object_results[0].reason_code) == (
        False,
        "parts_touching",
    )


def _waisted(shape: str) -> np.ndarray:
    """One part with a waist, as a mask (1 on it) of 300 x 400 px: ``dumbbell`` two discs
    of radius 30 px joined by a bar 20 px wide and 60 px long; ``key`` a round bow of
    radius 40 px with a hole, its blade 26 px wide and 180 px long with five teeth cut
    8 px deep; ``ell`` an L of arms 40 px wide; ``jigsaw`` a 160 px square with knobs of
    radius 22 px on necks 16 px wide on two sides and blanks of the same shape cut into
    the other two; ``knobbed`` a blade 24 px wide ending in a disc of radius 36 px (a
    pin, a lollipop)."""
    mask = np.zeros((300, 400), np.uint8)
    if shape == "dumbbell":
        cv2.circle(mask, (100, 150), 30, 1, -1)
        cv2.circle(mask, (220, 150), 30, 1, -1)
        mask[140:160, 100:220] = 1
    elif shape == "key":
        cv2.circle(mask, (70, 150), 40, 1, -1)
        cv2.circle(mask, (60, 150), 10, 0, -1)
        mask[137:163, 100:290] = 1
        for x in range(170, 290, 24):
            mask[155:163, x : x + 10] = 0
    elif shape == "ell":
        mask[40:260, 80:120] = 1
        mask[220:260, 80:320] = 1
    elif shape == "jigsaw":
        mask[70:230, 120:280] = 1
        mask[50:70, 192:208] = 1  # the top knob's neck and knob
        cv2.circle(mask, (200, 35), 22, 1, -1)
        mask[142:158, 280:300] = 1  # the right one's
        cv2.circle(mask, (315, 150), 22, 1, -1)
        mask[210:230, 188:212] = 0  # the bottom blank
        cv2.circle(mask, (200, 195), 22, 0, -1)
        mask[138:162, 120:140] = 0  # the left one
        cv2.circle(mask, (155, 150), 22, 0, -1)
    else:
        mask[138:162, 60:260] = 1
        cv2.circle(mask, (290, 150), 36, 1, -1)
    return mask


@pytest.mark.parametrize("shape", ["dumbbell", "key", "ell", "jigsaw", "knobbed"])
def test_one_part_with_a_waist_is_not_touching_parts(shape: str) -> None:
    """A dumbbell whose bar is as long as its discs are wide, a key, an L, a jigsaw piece
    with two knobs and two blanks, a pin's blade with a round end: one region each, not
    touching parts. The dumbbell's discs and a jigsaw knob stand out as pieces of their
    own (each half of the dumbbell holds half the bar, not convex; the knob's neighbour
    is the piece's body, not convex); the L's arms, the key's blade and the pin's blade
    do not (their waist is as wide as they are)."""
    mask = _waisted(shape)
    assert cv2.connectedComponents(mask)[0] == 2
    assert _touching(mask, 500) is None
    lumps = _pieces(cv2.distanceTransform(mask, cv2.DIST_L2, 5))
    assert (lumps is not None) is (shape in ("dumbbell", "jigsaw"))


def test_a_dumbbell_with_a_short_bar_is_two_parts_touching() -> None:
    """The limit of the rule, documented: two discs of radius 30 px joined by a bar 20 px
    wide are two parts touching through a neck when the bar is 20 px long (each disc
    with half of it still convex), one part when it is 60 px long (each disc's half,
    solidity below ``MIN_SOLIDITY``)."""
    for bar, touching in ((20, True), (60, False)):
        mask = np.zeros((300, 400), np.uint8)
        cv2.circle(mask, (100, 150), 30, 1, -1)
        cv2.circle(mask, (160 + bar, 150), 30, 1, -1)
        mask[140:160, 100 : 160 + bar] = 1
        assert (_touching(mask, 500) is not None) is touching


def _reference_peaks(dist: np.ndarray) -> set[tuple[int, int]]:
    """The peaks of ``dist`` that are pieces of their own, found another way: the
    distance transform's merge tree by union-find over its pixels taken highest first
    (8-connected), where each peak's *saddle* is the level at which its component first
    joins one holding a higher peak (higher: taller, ties in raster order); a peak is a
    piece when its saddle is below its level (``LEVEL_STEP ** k``, the highest at most
    ``MAX_NECK`` of its height). The highest peak is always one; none below two."""
    from dualgrasp._scene._split import LEVEL_STEP, MAX_NECK

    h, w = dist.shape
    flat = dist.ravel().astype(np.float64)
    peak = (dist >= cv2.dilate(dist, np.ones((3, 3), np.uint8))) & (dist >= 1.0 / MAX_NECK)
    peaks = sorted(np.flatnonzero(peak).tolist(), key=lambda p: (-flat[p], p))
    rank = {p: k for k, p in enumerate(peaks)}
    parent: dict[int, int] = {}
    best: dict[int, int | None] = {}

    def root(p: int) -> int:
        while parent[p] != p:
            parent[p] = parent[parent[p]]
            p = parent[p]
        return p

    saddle: dict[int, float] = {}
    for p in sorted(np.flatnonzero(flat > 0).tolist(), key=lambda q: -flat[q]):
        parent[p], best[p] = p, rank.get(p)
        y, x = divmod(p, w)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                q = (y + dy) * w + (x + dx)
                if (dy or dx) and 0 <= y + dy < h and 0 <= x + dx < w and q in parent:
                    a, b = root(p), root(q)
                    if a == b:
                        continue
                    ka, kb = best[a], best[b]
                    if ka is not None and kb is not None:
                        saddle[max(ka, kb)] = flat[p]
                    parent[b] = a
                    best[a] = kb if ka is None else ka if kb is None else min(ka, kb)
    found = {0} if peaks else set()
    for k in range(1, len(peaks)):
        level = LEVEL_STEP ** np.floor(
            np.log(MAX_NECK * flat[peaks[k]]) / np.log(LEVEL_STEP) + 1e-9
        )
        if saddle[k] < level:
            found.add(k)
    if len(found) < 2:
        return set()
    return {divmod(peaks[k], w) for k in found}


def test_the_pieces_are_those_of_the_merge_tree() -> None:
    """Clumps of random ellipses (touching, overlapping) and bars: the peaks that
    ``_pieces`` keeps (after its cheap exclusion by the distance transform's slope, and
    its labelling at levels) are exactly those of an independent union-find merge tree."""
    rng = np.random.default_rng(5)
    seen = 0
    for _ in range(24):
        mask = np.zeros((90, 120), np.uint8)
        for _ in range(int(rng.integers(2, 5))):
            centre = (int(rng.integers(20, 100)), int(rng.integers(20, 70)))
            axes = (int(rng.integers(6, 22)), int(rng.integers(6, 22)))
            cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        if rng.random() < 0.5:
            x, y = int(rng.integers(5, 80)), int(rng.integers(5, 80))
            cv2.rectangle(mask, (x, y), (x + int(rng.integers(5, 40)), y + 6), 1, -1)
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        mask = (labels == largest).view(np.uint8)  # a region: one component
        dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
        found = _pieces(dist)
        got = set() if found is None else set(found.peaks)
        assert got == _reference_peaks(dist)
        seen += bool(got)
    assert 0 < seen < 24


def test_a_piece_of_exactly_min_piece_px_counts() -> None:
    """Two touching discs of radii 40 and 34 px: with ``min_piece`` the smaller piece's
    area (as the region is shared out) they are touching parts, with one px more not."""
    from dualgrasp._scene._split import _partition

    mask = np.zeros((200, 300), np.uint8)
    cv2.circle(mask, (100, 100), 40, 1, -1)
    cv2.circle(mask, (173, 100), 34, 1, -1)
    found = _pieces(cv2.distanceTransform(mask, cv2.DIST_L2, 5))
    assert found is not None and len(found.cores) == 2
    owner = _partition(mask, found.cores, found.levels)
    smaller = int(min(np.count_nonzero(owner == 1), np.count_nonzero(owner == 2)))
    assert abs(smaller - np.pi * 34**2) < 0.05 * np.pi * 34**2  # the smaller disc
    assert _touching(mask, smaller) is not None
    assert _touching(mask, smaller + 1) is None


def test_a_piece_the_frame_cuts_is_no_part() -> None:
    """Three discs of radius 40 px in a row, touching, the first reaching the window's
    left edge: with that edge the frame, the first piece's outline is partly the frame's
    and it is no part, the other two still are (two pieces); two discs of which one is cut
    so are no touching parts."""
    mask = np.zeros((120, 300), np.uint8)
    for x in (39, 117, 195):
        cv2.circle(mask, (x, 60), 40, 1, -1)
    assert mask[:, 0].any()
    assert _touching(mask, 500) == _touching(mask, 500, (False, False, False, False))
    whole = _touching(mask, 500)
    cut = _touching(mask, 500, (True, False, False, False))
    assert whole is not None and whole.pieces == 3
    assert cut is not None and cut.pieces == 2
    assert _touching(np.ascontiguousarray(mask[:, :160]), 500, (True, False, False, False)) is None
    assert _touching(np.ascontiguousarray(mask[:, :160]), 500) is not None


def test_the_distance_transform_changes_by_at_most_chamfer_per_px() -> None:
    """The premise of ``_pieces``' cheap exclusion: OpenCV's 5 x 5 ``DIST_L2`` distance
    from a pixel to every other of a 401 x 401 square is at most ``_CHAMFER`` times the
    Euclidean one (and above it somewhere: the bound is needed)."""
    from dualgrasp._scene._split import _CHAMFER

    grid = np.ones((401, 401), np.uint8)
    grid[200, 200] = 0
    chamfer = cv2.distanceTransform(grid, cv2.DIST_L2, 5).astype(np.float64)
    yy, xx = np.mgrid[:401, :401]
    euclid = np.hypot(yy - 200.0, xx - 200.0)
    euclid[200, 200] = 1.0
    ratio = chamfer / euclid
    assert ratio.max() <= _CHAMFER
    assert ratio.max() > 1.0


def _edges(mask: np.ndarray) -> list[np.ndarray]:
    """The window's edges in ``frame``'s order: left, top, right, bottom."""
    return [mask[:, 0], mask[0], mask[:, -1], mask[-1]]


@pytest.mark.parametrize("turns", [0, 1, 2, 3])
def test_only_a_piece_on_the_frame_edge_itself_is_cut(turns: int) -> None:
    """Two touching discs of radius 40 px, turned so that the first lies at each of the
    window's four edges in turn, that edge the frame: cut by it (its pixels on the edge's
    own row or column), the pair is no touching parts; 1 px clear of it (the edge's row
    or column background, the next one the disc's), it is. A check of the row or column
    next to the edge, or of the opposite edge, gives the other answer."""
    cut = np.zeros((120, 160), np.uint8)
    clear = np.zeros((120, 162), np.uint8)
    for img, x in ((cut, 39), (clear, 41)):
        cv2.circle(img, (x, 60), 40, 1, -1)
        cv2.circle(img, (x + 78, 60), 40, 1, -1)
    cut, clear = (np.ascontiguousarray(np.rot90(m, turns)) for m in (cut, clear))
    (side,) = [i for i, edge in enumerate(_edges(cut)) if edge.any()]
    frame = tuple(i == side for i in range(4))
    assert not _edges(clear)[side].any()
    assert _touching(cut, 500) is not None  # without the frame: two convex pieces
    assert _touching(cut, 500, frame) is None  # type: ignore[arg-type]
    assert _touching(clear, 500, frame) is not None  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "owner",
    [[[1, 2]], [[1], [2]], [[1, 0], [0, 2]], [[0, 1], [2, 0]]],
    ids=["across", "down", "diagonal", "anti-diagonal"],
)
def test_pieces_meeting_in_one_direction_only_are_neighbours(owner: list[list[int]]) -> None:
    """Two pieces whose pixels meet only side by side, one above the other, on a diagonal
    or on the other diagonal (8-connected neighbours each): ``_necks`` finds the pair,
    its neck twice their ``dist`` (4 px each: 8 px)."""
    from dualgrasp._scene._split import _necks

    grid = np.pad(np.array(owner, np.int32), 2)
    dist = np.where(grid > 0, 4.0, 0.0).astype(np.float32)
    assert _necks(grid, dist) == {(1, 2): 8.0}


def test_peaks_of_equal_height_are_taken_in_raster_order() -> None:
    """Two equal squares (21 px, the same distance transform), the first in raster order
    up and to the right (row 20, column 70), the other down and to the left (row 70,
    column 20): the tie is broken in raster order, the upper one's peak first."""
    mask = np.zeros((100, 100), np.uint8)
    mask[10:31, 60:81] = 1
    mask[60:81, 10:31] = 1
    found = _pieces(cv2.distanceTransform(mask, cv2.DIST_L2, 5))
    assert found is not None and found.heights[0] == found.heights[1]
    assert found.peaks == [(20, 70), (70, 20)]


def test_a_pixel_as_near_two_cores_goes_to_the_earlier_piece() -> None:
    """A row of 5 px with one-pixel cores of level 1 at its ends, 4 px apart: the middle
    pixel is 2 levels from each (within ``REACH``) and goes to the earlier piece of the
    two (ties to the earlier, in either order); its neighbours to their nearer core's."""
    from dualgrasp._scene._split import _partition

    mask = np.zeros((5, 11), np.uint8)
    mask[2, 2:7] = 1
    first, second = np.zeros((5, 11), bool), np.zeros((5, 11), bool)
    first[2, 2] = True
    second[2, 6] = True
    owner = _partition(mask, [first, second], [1.0, 1.0])
    assert owner[2, 4] == 1  # 2 from each core: the earlier one's
    assert owner[2, 3] == 1 and owner[2, 5] == 2
    owner = _partition(mask, [second, first], [1.0, 1.0])
    assert owner[2, 4] == 1 and owner[2, 5] == 1 and owner[2, 3] == 2


def test_the_widest_neck_and_its_pairs_thinner_width_are_reported() -> None:
    """Three discs in a row, touching, radii 44, 40 and 38 px (pieces 1, 2, 3, highest
    first): pieces 1 and 2 meet in a narrow neck, 2 and 3 in a wide one. ``_touching``
    reports the widest neck of a convex pair (the later pair's, found after the narrower
    one: each neck compared with the widest so far) and that pair's thinner width, twice
    the 38 px disc's largest inscribed radius (not the 40 px disc's, nor a tenth more)."""
    from dualgrasp._scene._split import _necks, _partition

    mask = np.zeros((120, 300), np.uint8)
    cv2.circle(mask, (50, 60), 44, 1, -1)
    cv2.circle(mask, (134, 60), 40, 1, -1)
    cv2.circle(mask, (208, 60), 38, 1, -1)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    pieces = _pieces(dist)
    assert pieces is not None and len(pieces.cores) == 3
    necks = _necks(_partition(mask, pieces.cores, pieces.levels), dist)
    assert necks[(1, 2)] + 8.0 < necks[(2, 3)]
    found = _touching(mask, 500)
    assert found is not None and found.pieces == 3
    assert found.neck == necks[(2, 3)]
    assert abs(found.thinner - 76.0) <= 3.0


def test_the_thinner_width_is_the_reported_pairs_own() -> None:
    """Three discs in a row, radii 44, 40 and 30 px: the widest neck is between the first
    two (pieces 1 and 2), so the thinner width is twice the 40 px disc's largest inscribed
    radius, not the third, smallest disc's (60 px)."""
    mask = np.zeros((120, 300), np.uint8)
    cv2.circle(mask, (50, 60), 44, 1, -1)
    cv2.circle(mask, (129, 60), 40, 1, -1)
    cv2.circle(mask, (197, 60), 30, 1, -1)
    found = _touching(mask, 500)
    assert found is not None and found.pieces == 3
    assert abs(found.thinner - 80.0) <= 3.0
