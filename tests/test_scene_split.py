"""Touching parts are refused as one: two convex parts of one shade that touch through a
narrow neck are one region of the threshold; it is listed with ``reason_code``
``parts_touching``, never planned. One part with a waist (a screw's head and shank, a
T) is a part."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._split import _touching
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


def test_the_distance_transform_is_monotone_in_the_background() -> None:
    """The premise of ``_touching``'s cheap bound on the thinner piece's width: OpenCV's
    ``DIST_L2`` 5 x 5 transform of a sub-mask is at most the mask's at every pixel."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        mask = (cv2.GaussianBlur(rng.random((90, 120)), (0, 0), 4.0) > 0.5).astype(np.uint8)
        sub = mask & (rng.random(mask.shape) > 0.02).astype(np.uint8)
        whole = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
        part = cv2.distanceTransform(sub, cv2.DIST_L2, 5)
        assert np.all(part <= whole)


def _touching_reference(mask: np.ndarray, min_piece: int) -> tuple[float, float] | None:
    """``_touching`` as first written (every cut labelled with bincount, every pair of
    big pieces' outlines, hulls and distance transforms computed): the answers of the
    faster one must be these."""
    import itertools

    from dualgrasp._scene._split import MAX_DEFECTS, MAX_NECK, MIN_DEFECT_DEPTH, MIN_SOLIDITY

    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if len(contours) != 1 or len(contours[0]) < 8:
        return None
    outline = contours[0]
    points = outline.reshape(-1, 2)
    hull = cv2.convexHull(outline, returnPoints=False)
    if hull is None or len(hull) < 4:
        return None
    try:
        found = np.asarray(cv2.convexityDefects(outline, hull), np.int64).reshape(-1, 4)
    except (cv2.error, TypeError):
        return None
    deep = found[found[:, 3] / 256.0 >= MIN_DEFECT_DEPTH]
    if len(deep) < 2:
        return None
    deep = deep[np.argsort(-deep[:, 3], kind="stable")[:MAX_DEFECTS]]
    far = points[deep[:, 2]].astype(np.float64)
    width = 2.0 * float(cv2.distanceTransform(mask, cv2.DIST_L2, 5).max())
    for i, j in itertools.combinations(range(len(far)), 2):
        neck = float(np.hypot(*(far[i] - far[j])))
        if neck >= MAX_NECK * width:
            continue
        cut = mask.copy()
        a = (int(far[i, 0]), int(far[i, 1]))
        b = (int(far[j, 0]), int(far[j, 1]))
        cv2.line(cut, a, b, 0, 2)
        n, labels = cv2.connectedComponents(cut, connectivity=4)
        if n < 3:
            continue
        area = np.bincount(labels.ravel(), minlength=n)
        big = [k for k in range(1, n) if area[k] >= min_piece]
        if len(big) != 2:
            continue
        thinner = np.inf
        convex = True
        for k in big:
            piece = (labels == k).view(np.uint8)
            rim, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            hull_area = cv2.contourArea(cv2.convexHull(np.vstack(rim)))
            if hull_area <= 0 or area[k] < MIN_SOLIDITY * hull_area:
                convex = False
                break
            thinner = min(thinner, 2.0 * float(cv2.distanceTransform(piece, cv2.DIST_L2, 5).max()))
        if convex and neck < MAX_NECK * thinner:
            return neck, float(thinner)
    return None


def test_touching_answers_as_its_reference() -> None:
    """Pairs of ellipses, touching, overlapping or apart, and L, T and cross shapes: the
    faster ``_touching`` answers each as the plain one."""
    rng = np.random.default_rng(3)
    masks = []
    for _ in range(40):
        img = np.zeros((160, 200), np.uint8)
        for _ in range(int(rng.integers(1, 4))):
            centre = (int(rng.integers(40, 160)), int(rng.integers(40, 120)))
            axes = (int(rng.integers(8, 45)), int(rng.integers(8, 45)))
            cv2.ellipse(img, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        for _ in range(int(rng.integers(0, 3))):
            x, y = int(rng.integers(10, 150)), int(rng.integers(10, 110))
            cv2.rectangle(img, (x, y), (x + int(rng.integers(5, 60)), y + 8), 1, -1)
        if rng.random() < 0.3:  # holes of a pixel: blocks of two diagonal pixels alone
            img &= (rng.random(img.shape) > 0.01).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(img, connectivity=8)
        for k in range(1, n):
            x, y, w, h, _ = (int(v) for v in stats[k])
            window = labels[max(y - 1, 0) : y + h + 1, max(x - 1, 0) : x + w + 1] == k
            masks.append(np.ascontiguousarray(window.view(np.uint8)))
    found = 0
    for mask in masks:
        want = _touching_reference(mask, 60)
        assert _touching(mask, 60) == want
        found += want is not None
    assert 0 < found < len(masks)


def test_without_diagonal_pairs_4_and_8_connected_pieces_agree() -> None:
    """The premise of ``_touching``'s 8-connected labelling: a mask with no 2 x 2 block of
    two diagonal pixels alone has the same pieces in either connectivity."""
    from dualgrasp._scene._split import _diagonal_pair

    rng = np.random.default_rng(11)
    seen = {False: 0, True: 0}
    for _ in range(60):
        mask = (cv2.GaussianBlur(rng.random((60, 80)), (0, 0), 2.0) > 0.5).astype(np.uint8)
        if rng.random() < 0.5:
            mask &= (rng.random(mask.shape) > 0.05).astype(np.uint8)
        _, four = cv2.connectedComponents(mask, connectivity=4)
        _, eight = cv2.connectedComponents(mask, connectivity=8)
        pairs = {(int(a), int(b)) for a, b in zip(four.ravel(), eight.ravel(), strict=True)}
        same = len(pairs) == len({a for a, _ in pairs}) == len({b for _, b in pairs})
        diagonal = _diagonal_pair(mask)
        seen[diagonal] += 1
        if not diagonal:
            assert same
    assert seen[False] > 0 and seen[True] > 0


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


def test_a_piece_of_exactly_min_piece_px_counts() -> None:
    """Two touching discs cut along the chord between the outline's two deepest
    concavities (2 px wide, pieces 4-connected, as documented): with ``min_piece`` the
    smaller piece's area they touch, with one px more they do not."""
    mask = np.zeros((200, 300), np.uint8)
    cv2.circle(mask, (100, 100), 40, 1, -1)
    cv2.circle(mask, (173, 100), 34, 1, -1)
    outline = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
    defects = cv2.convexityDefects(outline, cv2.convexHull(outline, returnPoints=False))
    deepest = defects.reshape(-1, 4)[np.argsort(-defects.reshape(-1, 4)[:, 3])[:2]]
    a, b = (tuple(int(v) for v in outline[k, 0]) for k in deepest[:, 2])
    cut = mask.copy()
    cv2.line(cut, a, b, 0, 2)
    _, labels = cv2.connectedComponents(cut, connectivity=4)
    smaller = int(np.sort(np.bincount(labels.ravel())[1:])[-2])
    assert smaller > 100
    assert _touching(mask, smaller) is not None
    assert _touching(mask, smaller + 1) is None


def test_a_cut_leaving_diagonal_pairs_is_labelled_4_connected(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Smooth random blobs without a 2 x 2 block of two diagonal pixels alone:
    a chord's 2 px line ending on the outline can leave such a block beside it, and the
    cut's pieces are then labelled 4-connected (``_touching``'s check of the blocks the
    line changed). The answers are the plain reference's, and such a cut is met."""
    import dualgrasp._scene._split as split

    checked = split._diagonal_pair
    near_pairs = 0

    def counting(mask: np.ndarray) -> bool:
        nonlocal near_pairs
        found = checked(mask)
        near_pairs += found and mask is not region
        return found

    monkeypatch.setattr(split, "_diagonal_pair", counting)
    rng = np.random.default_rng(5)
    for _ in range(16):
        blobs = cv2.GaussianBlur(rng.random((90, 120)), (0, 0), float(rng.uniform(2, 5))) > 0.5
        n, labels, stats, _ = cv2.connectedComponentsWithStats(blobs.view(np.uint8))
        for k in range(1, n):
            x, y, w, h, area = (int(v) for v in stats[k])
            region = np.pad((labels[y : y + h, x : x + w] == k).view(np.uint8), 1)
            if area < 100 or checked(region):
                continue  # a speck, or a region with such a block of its own
            for min_piece in (20, 60):
                assert _touching(region, min_piece) == _touching_reference(region, min_piece)
    assert near_pairs > 0


@pytest.mark.parametrize(
    ("radii", "depths", "sizes", "count"),
    [((40, 130), (1.5, 5.0), (3, 14), 16), ((150, 260), (0.5, 2.0), (4, 9), 2)],
)
def test_shallow_bites_out_of_a_long_outline_are_one_part(
    radii: tuple[int, int], depths: tuple[float, float], sizes: tuple[int, int], count: int
) -> None:
    """Discs (radius in ``radii`` px) with two to four small bites out of their rim: an
    outline of up to 1,500 points whose concavities are a few px deep. Each is one part,
    answered as the plain reference (the chord's ends, indices of the outline, pick the
    piece ``_cut_off`` fills: a depth taken for an index runs off the outline)."""
    rng = np.random.default_rng(9)
    for _ in range(count):
        r = int(rng.integers(*radii))
        mask = np.zeros((2 * r + 20, 2 * r + 20), np.uint8)
        cv2.circle(mask, (r + 10, r + 10), r, 1, -1)
        for _ in range(int(rng.integers(2, 5))):
            a, depth = rng.uniform(0, 2 * np.pi), rng.uniform(*depths)
            x = r + 10 + (r + rng.uniform(2, 10)) * np.cos(a)
            y = r + 10 + (r + rng.uniform(2, 10)) * np.sin(a)
            cv2.circle(mask, (int(x), int(y)), int(rng.integers(*sizes)) + int(depth), 0, -1)
        assert _touching(mask, 20) is None
        assert _touching_reference(mask, 20) is None


def test_a_piece_of_exactly_min_solidity_is_convex() -> None:
    """``MIN_SOLIDITY`` is inclusive: a 51 x 51 px square with a 28 x 12 px chip out of
    its top edge, touching a disc of radius 30 px, is cut into the disc and a piece of
    2250 px whose hull holds 2500 px^2 (solidity 0.9 exactly): convex, so the two are
    refused as touching."""
    mask = np.zeros((240, 280), np.uint8)
    mask[70:121, 60:111] = 1
    mask[70:82, 80:108] = 0
    cv2.circle(mask, (140, 95), 30, 1, -1)
    assert _touching(mask, 100) == (14.0, 40.0)
