"""The colour level: parts that are not the table under any light (``_scene._departure``).

One grey threshold makes two classes and one polarity: a dark part beside a light one on
a mid-grey table is in the table's class, and a part of the table's grey is in no class
at all. The colour level thresholds each pixel's departure from the table's colour under
its own light, which a shade or a shadow of the table does not change, and adds the
regions the grey level has no part at, judged by the grey level's own rules. Checked
here on drawn scenes of known truth (``tests.shadow_scenes``): the parts found whole, on
their drawn outline, their grasps in force closure by an independent exact test at the
drawn normals; a shade, a mark on a part and a neutral table add nothing; the level is
off wherever the caller fixed the segmentation.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import GraspParams, GraspResult, decode_image, plan_grasp_from_image
from dualgrasp._image import decode_picture
from dualgrasp._scene import find_parts
from dualgrasp._scene._colour import background_models, lab_of, light_departure
from dualgrasp._scene._departure import DEPARTURE, departure_map
from tests.reference import exact_force_closure
from tests.shadow_scenes import (
    ShadowPart,
    ShadowScene,
    box_iou,
    distance_to,
    encode,
    true_bbox,
    true_center,
)

WOOD = (80.0, 130.0, 180.0)
BLUE = (170.0, 110.0, 50.0)
GREY = (150.0, 150.0, 150.0)
NO_COLOUR_LEVEL = "dualgrasp._scene._find._colour_level"


def _two_parts(table: tuple[float, float, float], jpeg: int | None, seed: int) -> ShadowScene:
    """A dark green plate with a bore and a light yellow bar on a wooden table, each
    casting a soft shadow: one grey threshold takes one of them with the table."""
    return ShadowScene(
        parts=(
            ShadowPart("bore", 220, (250.0, 300.0), 30.0, (51.0, 65.0, 41.0)),
            ShadowPart("rect", 200, (560.0, 300.0), 110.0, (94.0, 209.0, 251.0)),
        ),
        table=table,
        shadow_offset=(9.0, 7.0),
        shadow_light=0.45,
        penumbra_px=3.0,
        noise=2.0,
        jpeg=jpeg,
        seed=seed,
    )


def _answer_for(result: GraspResult, scene: ShadowScene, part: ShadowPart) -> int:
    cx, cy = true_center(scene, part)
    return min(
        range(len(result.objects)),
        key=lambda i: math.hypot(
            result.objects[i].center_of_mass[0] - cx, result.objects[i].center_of_mass[1] - cy
        ),
    )


def _holds(result: GraspResult, i: int, scene: ShadowScene, part: ShadowPart) -> None:
    """The answer ``i`` is the drawn part, whole, and its grasp holds it."""
    cx, cy = true_center(scene, part)
    found, answer = result.objects[i], result.object_results[i]
    assert found.not_a_part is None and answer.found
    assert box_iou(found.bbox, true_bbox(scene, part)) >= 0.9
    assert math.hypot(found.center_of_mass[0] - cx, found.center_of_mass[1] - cy) < 2.0
    # Its outline is the part's: every boundary point within 2 px of the drawn one, half
    # of them within 0.75 px (the camera's blur of 1 px; a JPEG keeps the colour at half
    # the resolution, 4:2:0, and the departure is read from it).
    assert answer.boundary is not None
    off = distance_to(np.asarray(answer.boundary.points), part)[:, 0]
    assert float(np.max(off)) <= 2.0 and float(np.median(off)) <= 0.75
    points = np.array([c.point for c in answer.contacts])
    near = distance_to(points, part)
    inward = -near[:, 1:]
    torque = (points[:, 0] - cx) * inward[:, 1] - (points[:, 1] - cy) * inward[:, 0]
    assert exact_force_closure(np.column_stack((inward, torque / 100.0)))


@pytest.mark.parametrize(("jpeg", "seed"), [(None, 0), (90, 1), (75, 2)])
def test_a_dark_part_beside_a_light_one_are_both_grasped(
    jpeg: int | None, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = _two_parts(WOOD, jpeg, seed)
    data = encode(scene)
    result = plan_grasp_from_image(data, GraspParams(objects="all"))
    for part in scene.parts:
        _holds(result, _answer_for(result, scene, part), scene, part)
    # The premise: the grey level alone finds one of the two whole, not both.
    monkeypatch.setattr(NO_COLOUR_LEVEL, lambda *args: None)
    grey = plan_grasp_from_image(data, GraspParams(objects="all"))
    whole = [
        any(
            o.not_a_part is None and box_iou(o.bbox, true_bbox(scene, part)) >= 0.9
            for o in grey.objects
        )
        for part in scene.parts
    ]
    assert whole.count(True) == 1


def test_the_colour_level_parts_have_their_own_layer() -> None:
    """A colour-level part's edges are read in its departure map at its own level, the
    grey level's parts' in the grey picture at its threshold (``Scene.edges_of``)."""
    data = encode(_two_parts(WOOD, None, 0))
    grey, colour = decode_picture(data)
    scene = find_parts(grey, colour=colour)
    layers = [scene.layer_of[p.id] for p in scene.parts if p.not_a_part is None]
    assert sorted(layers)[0] == 0 and sorted(layers)[-1] >= 1
    for part in scene.parts:
        edges, level = scene.edges_of(part)
        if scene.layer_of[part.id]:
            assert edges.dtype == np.uint16 and level > 100.0 * DEPARTURE - 1.0
        else:
            assert edges is scene.edges and level == scene.level


def test_a_shade_of_the_table_is_no_part() -> None:
    """A blue table under a lamp's fall-off and the soft shadow of something out of
    view (a third of the light left): darker stretches of the table's colour, with
    edges, but the table under less light; nothing is a part."""
    h, w = 600, 800
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    light = 1.0 - 0.4 * (xx / w) ** 2
    band = 0.5 * (1.0 + np.tanh((yy - 0.55 * h) / 4.0))  # a penumbra of a few px
    light *= 1.0 - 0.67 * band * (xx > 0.3 * w)
    lin = ((np.array(BLUE) / 255.0 + 0.055) / 1.055) ** 2.4
    img = lin[None, None, :] * light[:, :, None]
    srgb = np.where(img <= 0.0031308, 12.92 * img, 1.055 * img ** (1 / 2.4) - 0.055) * 255.0
    srgb += np.random.default_rng(3).normal(0.0, 1.5, srgb.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(srgb), 0, 255).astype(np.uint8))
    assert ok
    grey, colour = decode_picture(buf.tobytes())
    assert colour is not None
    try:
        scene = find_parts(grey, colour=colour)
    except Exception as exc:  # no part at all is right too
        assert type(exc).__name__ == "NoObjectError"
        return
    assert not any(scene.layer_of)
    assert all(p.not_a_part is not None or p.touches_border for p in scene.parts)


def test_the_departure_map_is_blind_to_the_tables_light() -> None:
    """The table's colour under a third to all of its light departs by less than its
    tolerance; other hues of the same grey depart by many."""
    lin = ((np.array(WOOD) / 255.0 + 0.055) / 1.055) ** 2.4
    shades = np.linspace(0.3, 1.0, 64)
    table = np.tile(lin, (64, 64, 1)) * shades[None, :, None]
    table = np.where(table <= 0.0031308, 12.92 * table, 1.055 * table ** (1 / 2.4) - 0.055)
    picture = np.clip(np.rint(table * 255.0), 0, 255).astype(np.uint8)
    models = background_models(picture[:, -8:], np.zeros((64, 8), np.bool_))
    assert models is not None
    light = models[1]
    assert float(departure_map(picture, light).max()) <= 1.0
    other = np.zeros((8, 8, 3), np.uint8)
    other[:] = (150, 140, 100)  # blue-grey, near the wood's grey
    assert float(departure_map(other, light).min()) > 3.0 * DEPARTURE


def test_a_mark_on_a_part_adds_no_part() -> None:
    """A red label on a dark grey plate on a wooden table: the grey level finds the
    plate; the label departs from the table too, but lies on the plate (within
    ``APART`` px of a grey-level part): one part, the plate."""
    plate = ShadowPart("rect", 300, (400.0, 300.0), 0.0, (60.0, 60.0, 60.0))
    scene = ShadowScene(parts=(plate,), table=WOOD, shadow_offset=(0.0, 0.0), jpeg=None)
    img = cv2.imdecode(np.frombuffer(encode(scene), np.uint8), cv2.IMREAD_COLOR)
    img[270:330, 360:440] = (40, 40, 200)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    grey, colour = decode_picture(buf.tobytes())
    found = find_parts(grey, colour=colour)
    parts = [p for p in found.parts if p.not_a_part is None]
    assert len(parts) == 1 and not any(found.layer_of)
    assert box_iou(parts[0].bbox, true_bbox(scene, plate)) >= 0.95


def test_on_a_neutral_table_a_neutral_part_is_the_grey_levels() -> None:
    """A black bar on a grey table: no colour departs from a neutral table's under some
    light, so the colour level adds nothing; the grey level finds the bar."""
    bar = ShadowPart("rect", 260, (400.0, 300.0), 15.0, (30.0, 30.0, 30.0))
    scene = ShadowScene(parts=(bar,), table=GREY, shadow_offset=(8.0, 6.0), jpeg=90)
    grey, colour = decode_picture(encode(scene))
    found = find_parts(grey, colour=colour)
    assert not any(found.layer_of)
    assert any(
        p.not_a_part is None and box_iou(p.bbox, true_bbox(scene, bar)) >= 0.8 for p in found.parts
    )


@pytest.mark.parametrize("given", ["threshold", "invert", "mask", "grey"])
def test_the_colour_level_is_off_where_the_segmentation_is_given(given: str) -> None:
    """With a threshold, a polarity or a mask given, or a grey picture, the parts are
    the grey level's as asked: no colour-level part."""
    data = encode(_two_parts(WOOD, None, 0))
    grey, colour = decode_picture(data)
    kwargs: dict[str, object] = {"colour": colour}
    if given == "threshold":
        kwargs["threshold"] = 100
    elif given == "invert":
        kwargs["invert"] = True
    elif given == "mask":
        kwargs["mask"] = (grey < 100).astype(np.uint8)
    else:
        kwargs["colour"] = None
    found = find_parts(decode_image(data), **kwargs)  # type: ignore[arg-type]
    assert not any(found.layer_of)
    assert len(found.layers) == 1


def test_the_colour_level_is_deterministic() -> None:
    data = encode(_two_parts(WOOD, 90, 4))
    first = plan_grasp_from_image(data, GraspParams(objects="all"))
    again = plan_grasp_from_image(data, GraspParams(objects="all"))
    assert first.objects == again.objects
    assert [r.contacts for r in first.object_results] == [r.contacts for r in again.object_results]


def test_the_departure_map_is_the_departure_of_each_pixels_colour() -> None:
    """The map converts a window at once and writes the departure out in float32; it
    is each pixel's ``light_departure`` (``lab_of`` one pixel at a time, float64) over
    the tolerance, within a millionth of a tolerance."""
    rng = np.random.default_rng(5)
    picture = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    models = background_models(picture, np.zeros((30, 40), np.bool_))
    assert models is not None
    light = models[1]
    rows, cols = np.mgrid[0:30, 0:40]
    each = light_departure(lab_of(picture, rows.ravel(), cols.ravel()), light)
    expected = (each / light.tolerance).reshape(30, 40).astype(np.float32)
    assert np.allclose(departure_map(picture, light), expected, rtol=0.0, atol=1e-6)
    wide = (picture.astype(np.uint16) * 257).astype(np.uint16)  # the same colours in 16 bits
    assert np.allclose(departure_map(wide, light), expected, atol=1e-3)


def test_a_mark_on_a_part_the_grey_level_cannot_see_lies_on_it() -> None:
    """A blue plate of the wooden table's grey, a red mark of that grey on it behind a
    2 px line of the table's colour: the picture is one grey, and the colour level finds
    two regions. The mark's surround (3 to 8 px out) is the plate, not the table: it is
    no part; the plate is the one part, the mark's place a hole in it."""
    img = np.empty((600, 800, 3), np.uint8)
    img[:] = WOOD  # grey 139, as are the plate and the mark (OpenCV's weights)
    img[150:450, 200:600] = (220, 155, 77)
    img[248:352, 348:452] = WOOD
    img[250:350, 350:450] = (70, 105, 233)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    grey, colour = decode_picture(buf.tobytes())
    assert int(grey.min()) == int(grey.max()) == 139
    found = find_parts(grey, colour=colour)
    (plate,) = found.parts
    assert plate.not_a_part is None and found.layer_of == (1,)
    assert plate.bbox == (200, 150, 400, 300)
    assert plate.area == 400 * 300 - 104 * 104


def test_parts_the_grey_level_refused_as_touching_stay_refused() -> None:
    """Two red discs touching on a wooden table: the grey level refuses their one region
    as touching parts; the colour level sees the same region, covered by that refused
    one: the grey level's verdict stands, nothing is grasped as one part."""
    img = np.empty((600, 800, 3))
    img[:] = WOOD
    for cx in (330, 470):
        cv2.circle(img, (cx, 300), 75, (40.0, 40.0, 200.0), -1, lineType=cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    data = buf.tobytes()
    grey, colour = decode_picture(data)
    found = find_parts(grey, colour=colour)
    assert not any(found.layer_of)
    (pair,) = found.parts
    assert pair.not_a_part is not None and pair.not_a_part.startswith("touching parts")
    result = plan_grasp_from_image(data, GraspParams(objects="all"))
    assert not any(r.found for r in result.object_results)


def test_two_parts_of_other_hues_touching_are_not_one_part() -> None:
    """A red and a green square sharing an edge on a wooden table: to the departure
    they are one region (neither is the table), a rectangle no shape rule splits. A
    region of two colours is no colour-level part; the grey level's answer stands, and
    nothing is grasped as one part."""
    img = np.empty((480, 640, 3), np.uint8)
    img[:] = WOOD
    img[180:300, 190:310] = (70, 105, 233)  # of the table's grey (139)
    img[180:300, 310:430] = (60, 180, 110)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    data = buf.tobytes()
    grey, colour = decode_picture(data)
    found = find_parts(grey, colour=colour)
    assert not any(found.layer_of)
    try:
        result = plan_grasp_from_image(data, GraspParams(objects="all"))
    except Exception as exc:  # nothing found at all is an answer too
        assert type(exc).__name__ == "NoObjectError"
        return
    for part, answer in zip(result.objects, result.object_results, strict=True):
        assert not answer.found or part.bbox[2] <= 125  # never the two as one


@pytest.mark.parametrize("width", [6, 8, 12])
def test_a_thin_parts_outline_lies_on_its_edge(width: int) -> None:
    """A bar a few px wide, of the grey table's grey: the colour level's outline lies at
    its edge's middle (half its departure, read on its middle line), not 1.5 px out."""
    box = ((320.0, 240.0), (300.0, float(width)), 25.0)
    corners = cv2.boxPoints(box)
    big = np.zeros((480 * 4, 640 * 4), np.uint8)
    cv2.fillPoly(big, [np.rint((corners + 0.5) * 4 - 0.5).astype(np.int32)], 255)
    cover = cv2.resize(big, (640, 480), interpolation=cv2.INTER_AREA).astype(np.float64) / 255
    magenta = (
        np.array((200.0, 60.0, 200.0))
        * 150.0
        / float(np.array([0.114, 0.587, 0.299]) @ (200.0, 60.0, 200.0))
    )
    img = np.array(GREY)[None, None, :] * (1 - cover[..., None]) + magenta * cover[..., None]
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    grey, colour = decode_picture(buf.tobytes())
    found = find_parts(grey, colour=colour)
    (part,) = [p for p in found.parts if found.layer_of[p.id]]
    true_area = float(cover.sum())
    assert abs(part.area - true_area) <= 0.12 * true_area


def test_a_rejected_trial_leaves_the_parts_found_after_it() -> None:
    """The colour level writes each candidate, has them judged, and takes back the
    rejected ones: only the pixels a rejected one wrote, not its whole window (where a
    part found after it, in an L's notch, lies too)."""
    from dualgrasp._scene._departure import _colour_level

    img = np.empty((480, 640, 3), np.uint8)
    img[:] = WOOD
    ell = np.array([[150, 100], [410, 100], [410, 204], [254, 204], [254, 360], [150, 360]])
    cv2.fillPoly(img, [ell.astype(np.int32)], (70, 105, 233))
    img[250:300, 300:390] = (220, 155, 77)  # in the L's notch, within its window
    labels = np.zeros(img.shape[:2], np.int32)
    stats = np.array([[0, 0, 640, 480, 640 * 480]], np.int32)
    centroids = np.array([[320.0, 240.0]])
    models = background_models(img, np.zeros(img.shape[:2], np.bool_))
    assert models is not None
    kept: list[int] = []
    judged: list[list[int]] = []

    def reject_the_first(
        labels: object, stats: object, new: list[int], taken: set[int]
    ) -> set[int]:
        judged.append(list(new))
        return {new[0]}

    out = _colour_level(
        img,
        models[1],
        labels,
        stats,
        centroids,
        kept,
        {},
        154,
        img.shape,
        (0, 0),
        reject_the_first,  # type: ignore[arg-type]
        set(),
    )
    assert out is not None and len(judged[0]) == 2
    (label,) = kept
    assert label == judged[0][1]
    assert int(out[0][label, cv2.CC_STAT_AREA]) == int(np.count_nonzero(labels == label)) > 0
    assert not np.any(labels == judged[0][0])


def test_a_region_refused_within_a_colour_part_is_taken_into_it() -> None:
    """A grey-level region listed as no part that lies within a colour part (a mark
    on it, drawn here as a refused region of 400 px inside a 120 px square) is the
    part's: it leaves the list and its pixels are the part's. One that lies half out
    of it would stay (a region shared with another, given up where they meet)."""
    from dualgrasp._scene._departure import _colour_level

    img = np.empty((480, 640, 3), np.uint8)
    img[:] = WOOD
    img[180:300, 260:380] = (70, 105, 233)
    labels = np.zeros(img.shape[:2], np.int32)
    labels[230:250, 310:330] = 1  # within the square
    labels[290:310, 100:120] = 2  # on the table, away from it
    labels[240:260, 375:395] = 3  # across its edge, a quarter of it within
    stats = np.array(
        [
            [0, 0, 640, 480, 640 * 480 - 1200],
            [310, 230, 20, 20, 400],
            [100, 290, 20, 20, 400],
            [375, 240, 20, 20, 400],
        ],
        np.int32,
    )
    centroids = np.array([[320.0, 240.0], [319.5, 239.5], [109.5, 299.5], [384.5, 249.5]])
    models = background_models(img, np.zeros(img.shape[:2], np.bool_))
    assert models is not None
    kept, refused = [1, 2, 3], {1: "a mark", 2: "a speck of dust", 3: "a shadow line"}

    def accept(labels: object, stats: object, new: list[int], taken: set[int]) -> set[int]:
        assert taken == {1}
        return set()

    out = _colour_level(
        img, models[1], labels, stats, centroids, kept, refused, 154, img.shape, (0, 0),
        accept,  # type: ignore[arg-type]
        set(),
    )  # fmt: skip
    assert out is not None
    (label,) = out[2]
    assert kept == [2, 3, label] and refused == {2: "a speck of dust", 3: "a shadow line"}
    assert not np.any(labels == 1) and np.all(labels[230:250, 310:330] == label)
    assert int(out[0][label, cv2.CC_STAT_AREA]) == int(np.count_nonzero(labels == label))
    # The one across the edge gave up what lies within the square, and is measured again.
    rest = labels == 3
    assert np.all(labels[240:260, 375:380] == label) and int(np.count_nonzero(rest)) == 300
    assert tuple(int(v) for v in out[0][3]) == (380, 240, 15, 20, 300)
    assert tuple(out[1][3]) == (387.0, 249.5)
    assert tuple(int(v) for v in out[0][2]) == (100, 290, 20, 20, 400)  # untouched


def test_a_large_picture_is_read_shrunk_and_outlined_at_full_size() -> None:
    """A 2400 x 1800 picture (the map shrunk 3 times): a red L of the green table's grey
    is found by its colour, its outline found again at full size, within 2 px of the
    drawn one."""
    h, w = 1800, 2400
    ell = np.array([[700, 500], [1500, 500], [1500, 800], [1000, 800], [1000, 1300], [700, 1300]])
    big = np.zeros((h * 4, w * 4), np.uint8)
    cv2.fillPoly(big, [(ell * 4).astype(np.int32)], 255)
    cover = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    green, red = np.array([0.0, 102.0, 0.0]), np.array([0.0, 0.0, 200.0])
    img = green * (1.0 - cover[..., None]) + red * cover[..., None]
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    grey, colour = decode_picture(buf.tobytes())
    found = find_parts(grey, colour=colour)
    (part,) = found.parts
    assert part.not_a_part is None and found.layer_of == (1,)
    assert abs(part.area - float(cover.sum())) <= 0.005 * float(cover.sum())
    x, y, bw, bh = part.bbox
    assert abs(x - 700) <= 2 and abs(y - 500) <= 2
    assert abs(x + bw - 1500) <= 2 and abs(y + bh - 1300) <= 2


@pytest.mark.parametrize(("bar", "size"), [(8, None), (16, None), (30, 40)])
def test_a_part_of_another_hue_touching_is_never_taken_in(bar: int, size: int | None) -> None:
    """A disc on a grey table with a part of a hue a quarter turn away touching it (a
    bar a few px wide, too thin for a core of its own, or a small block), all of the
    table's grey: the region is of two colours, no colour-level part; nothing reaching
    over both is ever listed as a part."""
    h, w, k = 480, 640, 4
    table = np.array(GREY)
    # Two hues a quarter turn apart, both of the table's grey: colours along the plane
    # of constant grey (OpenCV's weights) through the table's.
    weights = np.array([0.114, 0.587, 0.299])
    u = np.array([1.0, 0.0, -0.114 / 0.299])
    u /= np.linalg.norm(u)
    v = np.cross(weights / np.linalg.norm(weights), u)

    def of_the_tables_grey(turn: float) -> NDArray[np.float64]:
        out: NDArray[np.float64] = table + 60.0 * (math.cos(turn) * u + math.sin(turn) * v)
        return out

    big = np.ones((h * k, w * k, 3)) * table
    cv2.circle(big, (300 * k, 240 * k), 45 * k, of_the_tables_grey(0.0).tolist(), -1)
    along = 80 if size is None else size
    big[(240 - bar // 2) * k : (240 + bar - bar // 2) * k, 345 * k : (345 + along) * k] = (
        of_the_tables_grey(math.pi / 2.0)
    )
    img = cv2.GaussianBlur(cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA), (0, 0), 1.0)
    img += np.random.default_rng(3).normal(0.0, 2.0, img.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    grey, colour = decode_picture(buf.tobytes())
    try:
        found = find_parts(grey, colour=colour)
    except Exception as exc:  # nothing found is an answer
        assert type(exc).__name__ == "NoObjectError"
        return
    for part in found.parts:
        if part.not_a_part is None:
            assert part.bbox[0] + part.bbox[2] <= 350  # the disc alone, if anything


#: A blue label (BGR) on a card 20 px wider each way on the wooden table, and a black
#: bar beside it that takes the grey level's threshold (the grey level lists no card of
#: the table's colour, and the label is a colour-level candidate); or a cream label
#: (BGR) on a grey card on a white table (BGR).
_SKY, _CREAM, _WHITE = (220.0, 155.0, 77.0), (165.0, 200.0, 218.0), (232.0, 236.0, 238.0)
_LABEL = np.array([[260, 200], [540, 200], [560, 420], [300, 440], [250, 330]], np.int32)
_CARD = (slice(180, 461), slice(230, 581))


def _label_on(card: str) -> bytes:
    """The label on a card of a foreign colour (``"foreign"``), of the table's colour
    under more light (``"white"``) or under less (``"darker"``: 85 %, sharp-edged), or
    the cream label on a neutral grey card (85 % of the white table's light, ``"grey"``);
    blurred by 1 px, noise 1.5 levels."""
    img = np.empty((600, 800, 3), np.float64)
    img[:] = _WHITE if card == "grey" else WOOD
    if card == "foreign":
        img[_CARD] = (200.0, 215.0, 232.0)
    elif card == "white":
        img[_CARD] *= 1.08
    else:
        img[_CARD] *= 0.85
    label = np.zeros(img.shape[:2], np.uint8)
    cv2.fillPoly(label, [_LABEL], 1)
    img[label.view(np.bool_)] = _CREAM if card == "grey" else _SKY
    img[470:560, 660:740] = 35.0
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img += np.random.default_rng(0).normal(0.0, 1.5, img.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("card", ["foreign", "white", "darker", "grey"])
def test_a_label_on_a_card_is_no_part(card: str) -> None:
    """A label on a card is no part, whether the card is of a foreign colour (the grey
    level lists and refuses it), of the table's colour under more light, or under less
    (the grey level lists neither; the label is a colour-level candidate whose surround
    is the card). To colour, a sharp-edged shade of the table is the darker card: a rule
    that took such a surround for the table grasped these labels (docs/scenes.md,
    "Tried and left out, fourth session")."""
    grey, colour = decode_picture(_label_on(card))
    found = find_parts(grey, colour=colour)
    box = cv2.boundingRect(_LABEL)
    assert not [p for p in found.parts if p.not_a_part is None and box_iou(p.bbox, box) > 0.8]
