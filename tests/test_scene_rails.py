"""A conveyor belt between side rails, as a fresh-clone trial pictured it.

Rails, belt and part are three grey levels, and one threshold of the whole picture makes
two classes of them: a dark plate touching a dark rail merged with it (its bore, the belt
seen through it, was grasped as a part), a dark plate on a grey belt between light rails
shared the belt's class (never found), an empty belt was a part cut left and right, and
a part cut by the frame was named as the belt. The truth is drawn (:mod:`tests.rails`):
the plate's outline, bore and centre of mass.
"""

from __future__ import annotations

import itertools
import re

import cv2
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams, GraspResult, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._belt import BELT_MARGIN
from tests.rails import Belt
from tests.scenes import distance_to_outline
from tests.test_scene import holds

SIZES = {"640x480": (480, 640), "1280x960": (960, 1280)}


def scaled(size: str, **kw: object) -> Belt:
    """A belt drawn at 640 x 480 px, scaled to ``size`` (lengths in 640 x 480 px)."""
    s = SIZES[size][0] / 480
    if "rail" in kw:
        kw["rail"] = round(float(kw["rail"]) * s)  # type: ignore[arg-type]
    for key in ("bore", "center_x"):
        if key in kw:
            kw[key] = float(kw[key]) * s  # type: ignore[arg-type]
    if "plate" in kw and kw["plate"] is not None:
        pw, ph = kw["plate"]  # type: ignore[misc]
        kw["plate"] = (pw * s, ph * s)
    return Belt(size=SIZES[size], **kw)  # type: ignore[arg-type]


def ident(b: Belt) -> str:
    fmt = "png" if b.quality is None else f"jpeg{b.quality}"
    return (
        f"{b.size[1]}x{b.size[0]}-rail{b.rail}@{b.rail_level:g}-belt{b.belt:g}"
        f"-plate{b.plate_level:g}-bore{b.bore:g}-gap{b.gap}-x{b.center_x}-a{b.angle:g}"
        f"-n{b.noise:g}-{fmt}" + (f"-lamp{b.lamp:g}" if b.lamp else "")
    )


def in_box(inner: tuple[int, int, int, int], outer: tuple[int, int, int, int], tol: int) -> bool:
    ix, iy, iw, ih = inner
    ox, oy, ow, oh = outer
    return (
        ix >= ox - tol and iy >= oy - tol and ix + iw <= ox + ow + tol and iy + ih <= oy + oh + tol
    )


def bore_box(b: Belt) -> tuple[int, int, int, int] | None:
    bore = b.bore_polygon()
    if bore is None:
        return None
    lo, hi = np.floor(bore.min(axis=0)), np.ceil(bore.max(axis=0))
    return int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1])


def assert_no_grasp_on_the_bore(b: Belt, result: GraspResult) -> None:
    """No part listed is the belt seen through the bore, so none is planned."""
    box = bore_box(b)
    if box is None:
        return
    for part in result.objects:
        assert not in_box(part.bbox, box, 3), (part, box)


def assert_plate_grasped(b: Belt, result: GraspResult) -> None:
    placed = b.placed()
    assert placed is not None and result.object is not None
    # (a turned plate's corner pixel may fall either side of the threshold in a JPEG)
    assert abs(np.array(result.object.bbox) - np.array(placed.bbox(b.size))).max() <= 3
    assert not result.object.touches_border
    assert result.found and holds(result), result.reason
    # The centre of mass of the plate as drawn (its bore taken out), to a px or two.
    assert np.hypot(*(np.array(result.center_of_mass) - b.center_of_mass())) <= 2.0
    pts = np.array([c.point for c in result.contacts])
    assert distance_to_outline(pts, placed.shape).max() <= 1.5


# --------------------------------------------------------------------------- 1: a dark rail
TOUCHING = [
    scaled(size, rail=rail, rail_level=rl, plate_level=pl, plate=(200.0, 140.0), bore=60.0,
           gap=gap, noise=noise, quality=q, seed=seed)
    for seed, (size, rail, (rl, pl), gap, noise, q) in enumerate(itertools.product(
        SIZES, [50, 100], [(35, 45), (55, 65), (35, 65)], [-6, 0], [0.0, 3.0], [None, 85]))
] + [  # under a lamp along the belt
    scaled(size, rail=60, rail_level=40, plate_level=55, plate=(200.0, 140.0), bore=60.0,
           gap=0, noise=3.0, lamp=lamp, quality=q)
    for size, lamp, q in itertools.product(SIZES, [0.2, 0.3], [None, 85])
]  # fmt: skip


@pytest.mark.parametrize("b", TOUCHING, ids=ident)
def test_a_plate_touching_a_dark_rail_is_never_grasped_on_its_bore(b: Belt) -> None:
    # The plate merged with the rail it touches into one region cut by the frame, and its
    # bore (the belt seen through it) was returned found: true and grasped.
    result = plan_grasp_from_image(b.encoded(), GraspParams(objects="all"))
    assert_no_grasp_on_the_bore(b, result)
    placed = b.placed()
    assert placed is not None and result.object is not None
    if result.found:
        assert_plate_grasped(b, result)
        return
    # Not separable from the rail: the plate, as far as it is told from the rail, cut.
    assert result.reason_code == "part_truncated"
    assert result.object.touches_border
    assert in_box(result.object.bbox, placed.bbox(b.size), 3)
    outer = placed.shape.outer.astype(np.float32).reshape(-1, 1, 2)
    assert cv2.pointPolygonTest(outer, result.object.center_of_mass, False) > 0
    assert result.object.area >= 0.9 * (200.0 * 140.0 - 60.0 * 60.0) * (b.size[0] / 480) ** 2
    assert not any(r.found for r in result.object_results)


# --------------------------------------------------------------------------- 2: light rails
LIGHT_RAILS = [
    scaled(size, rail=rail, rail_level=rl, belt=belt, plate_level=pl, plate=(150.0, 110.0),
           bore=bore, angle=angle, noise=noise, quality=q, seed=seed)
    for seed, (size, rail, rl, belt, pl, bore, angle, noise, q) in enumerate(itertools.product(
        SIZES, [100, 130, 150], [215], [125, 155], [45, 70], [0.0, 50.0], [17.0], [3.0],
        [None, 80]))
] + [
    scaled("640x480", rail=100, rail_level=205, belt=140, plate_level=55, plate=(150.0, 110.0),
           angle=0.0, noise=0.0),
    scaled("1280x960", rail=80, rail_level=230, belt=150, plate_level=60, plate=(150.0, 100.0),
           bore=30.0, angle=-25.0, noise=4.0, quality=90),
] + [  # under a lamp along the belt
    scaled(size, rail=100, rail_level=215, belt=130, plate_level=50, plate=(150.0, 110.0),
           bore=40.0, angle=10.0, noise=3.0, lamp=lamp, quality=q)
    for size, lamp, q in itertools.product(SIZES, [0.2, 0.3], [None, 85])
] + [  # a few px from a rail
    scaled(size, rail=100, rail_level=215, belt=130, plate_level=50, plate=(200.0, 140.0),
           gap=gap, noise=3.0, quality=q)
    for size, gap, q in itertools.product(SIZES, [3.0, 6.0], [None, 85])
]  # fmt: skip


@pytest.mark.parametrize("b", LIGHT_RAILS, ids=ident)
def test_a_dark_plate_on_a_belt_between_light_rails_is_planned(b: Belt) -> None:
    # Otsu's one threshold put the plate in the belt's class (the light rails are the
    # other): the belt, with the plate in it, was the part, cut left and right.
    result = plan_grasp_from_image(b.encoded())
    assert_plate_grasped(b, result)
    assert_no_grasp_on_the_bore(b, result)


# --------------------------------------------------------------------------- 3: empty, cut
EMPTY = [
    scaled(size, rail=rail, rail_level=rl, belt=belt, plate=None, noise=noise, quality=q,
           seed=seed)
    for seed, (size, rail, rl, belt, noise, q) in enumerate(itertools.product(
        SIZES, [50, 150], [40, 215], [125, 155], [0.0, 3.0], [None, 85]))
] + [
    # (between light rails a lamp of 0.3 was no_object before: the flattened picture is
    # all noise)
    scaled(size, rail=80, rail_level=40, belt=140, plate=None, noise=3.0, lamp=0.3, quality=85)
    for size in SIZES
]  # fmt: skip


@pytest.mark.parametrize("b", EMPTY, ids=ident)
def test_an_empty_belt_between_rails_is_no_object(b: Belt) -> None:
    # The belt itself was answered as a part cut by the left and right edges.
    with pytest.raises(dualgrasp.NoObjectError):
        plan_grasp_from_image(b.encoded(), GraspParams(objects="all", truncated="allow"))


CUT = [
    scaled(size, rail=rail, rail_level=rl, plate_level=pl, plate=(200.0, 140.0),
           center_x=20.0, noise=noise, quality=q, seed=seed)
    for seed, (size, rail, rl, pl, noise, q) in enumerate(itertools.product(
        SIZES, [50, 100], [40, 215], [50, 220], [3.0], [None, 85]))
]  # fmt: skip


@pytest.mark.parametrize("b", CUT, ids=ident)
def test_a_plate_cut_by_the_frame_on_a_railed_belt_is_the_part_named(b: Belt) -> None:
    # part_truncated was the right code, but the part it named was the belt.
    result = plan_grasp_from_image(b.encoded())
    placed = b.placed()
    assert placed is not None and result.object is not None
    assert not result.found and result.reason_code == "part_truncated"
    assert result.object.cut_edges == ("left",)
    assert in_box(result.object.bbox, placed.bbox(b.size), 3)


# --------------------------------------------------------------------------- controls
CLEAR = [
    scaled(size, rail=rail, rail_level=rl, plate_level=pl, plate=(150.0, 110.0), bore=bore,
           angle=11.0, noise=3.0, quality=q, seed=seed)
    for seed, (size, rail, rl, pl, bore, q) in enumerate(itertools.product(
        SIZES, [0, 50], [40, 215], [50, 220], [0.0, 50.0], [None, 85]))
    if rail or rl == 40
] + [
    scaled("640x480", rail=50, rail_level=40, plate_level=55, plate=(200.0, 140.0), bore=60.0,
           gap=gap, noise=3.0, seed=gap)
    for gap in (2, 3, 5)
]  # fmt: skip


@pytest.mark.parametrize("b", CLEAR, ids=ident)
def test_a_plate_clear_of_the_rails_is_planned(b: Belt) -> None:
    # Controls: a plate of the rails' level or well clear of them was planned before (but
    # for a light plate between dark rails and a dark one between light rails: defect 2).
    result = plan_grasp_from_image(b.encoded())
    assert_plate_grasped(b, result)
    assert_no_grasp_on_the_bore(b, result)


def test_a_lamp_lit_picture_with_its_polarity_given_is_segmented_as_without() -> None:
    # The background fit took the object class for the background when invert=True.
    h, w = 480, 640
    x = np.arange(w, dtype=np.float64)[None, :]
    grey = np.repeat(150.0 + 60.0 * x / w, h, axis=0)  # a lamp to the right
    grey[150:330, 200:460] = 60.0
    grey += np.random.default_rng(3).normal(0.0, 2.0, grey.shape)
    img = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    free = find_parts(img)
    given = find_parts(img, invert=True)
    assert free.flattened and given.flattened
    assert [p.bbox for p in given.parts] == [p.bbox for p in free.parts] == [(200, 150, 260, 180)]


def nearest_said(err: pytest.ExceptionInfo[dualgrasp.NoObjectError]) -> float:
    found = re.search(r"the nearest one is ([0-9.]+) px away", err.value.detail)
    assert found, err.value.detail
    return float(found.group(1))


def test_a_point_on_a_rail_is_no_part_there() -> None:
    # The parts are looked for on the belt alone: ``at`` on a rail is no part within
    # reach (no_object, with the distance), not a point outside a work area never given.
    b = scaled("640x480", rail=50, rail_level=35, plate_level=45, plate=(200.0, 140.0),
               bore=60.0, gap=0, noise=3.0)  # fmt: skip
    with pytest.raises(dualgrasp.NoObjectError) as err:
        plan_grasp_from_image(b.encoded(), at=(300.0, 20.0))
    assert "belt" in err.value.detail
    # The plate's first row told from the rail: the belt's, BELT_MARGIN inside the rail.
    assert nearest_said(err) == 50 + BELT_MARGIN - 20
    # Next to the plate, the plate.
    near = plan_grasp_from_image(b.encoded(), at=(300.0, 40.0))
    assert near.object is not None and near.object.cut_edges == ("top",)
    # In its bore, nothing: the bore is no part; the plate's pixels are ~30 px away.
    cx, cy = b.center_of_mass()
    with pytest.raises(dualgrasp.NoObjectError) as err:
        plan_grasp_from_image(b.encoded(), at=(cx, cy))
    assert abs(nearest_said(err) - 30.0) <= 1.0


def test_a_belt_in_a_work_area_keeps_the_pictures_coordinates() -> None:
    # The belt band is found within the work area: its offset is the work area's plus the
    # band's. A work area away from the origin (and not centred) moves nothing.
    b = scaled("640x480", rail=100, rail_level=205, belt=140, plate_level=55,
               plate=(150.0, 110.0), angle=0.0, noise=0.0)  # fmt: skip
    grey = b.grey()
    whole = find_parts(grey)
    placed = b.placed()
    assert placed is not None
    roi = (20, 10, 600, 460)
    scene = find_parts(grey, roi=roi)
    assert scene.roi != roi  # the belt: parts were looked for on it alone
    assert scene.roi[0] >= 20 and scene.roi[1] >= 10 + 90  # within the rails, not above
    assert [p.bbox for p in scene.parts] == [p.bbox for p in whole.parts]
    assert abs(np.array(scene.parts[0].bbox) - np.array(placed.bbox(b.size))).max() <= 1
    assert np.hypot(*(np.array(scene.parts[0].center_of_mass) - b.center_of_mass())) <= 1.0
    result = plan_grasp_from_image(b.encoded(), roi=roi)
    assert_plate_grasped(b, result)
