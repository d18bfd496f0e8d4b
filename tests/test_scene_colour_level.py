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
    """The map converts a window at once; it is, bit for bit, each pixel's
    ``light_departure`` (``lab_of`` one pixel at a time) over the tolerance."""
    rng = np.random.default_rng(5)
    picture = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    models = background_models(picture, np.zeros((30, 40), np.bool_))
    assert models is not None
    light = models[1]
    rows, cols = np.mgrid[0:30, 0:40]
    each = light_departure(lab_of(picture, rows.ravel(), cols.ravel()), light)
    expected = (each / light.tolerance).reshape(30, 40).astype(np.float32)
    assert np.array_equal(departure_map(picture, light), expected)
    wide = (picture.astype(np.uint16) * 257).astype(np.uint16)  # the same colours in 16 bits
    assert np.allclose(departure_map(wide, light), expected, atol=1e-3)
