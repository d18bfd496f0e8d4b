"""A part and its cast shadow in one region: the shadow is split off (``_scene._shadow``).

A part lying on the table casts a soft shadow beside it; where the shadow is darker than
the threshold it is one region with the part, and planned as one its contacts push on
the table along the shadow's outer edge and its centre of mass is off. In colour, the
shadow is the table under less light and the part is of its own colour: the region is
split, the part planned on its own outline (checked against the drawn polygon, with an
independent exact force-closure test at the drawn outline's normals), the shadow
listed as no part. Where colour cannot tell (a grey part on a grey table), or what
looks like a shadow is no shadow the part casts (a face of the table's hue), nothing is
split."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, GraspResult, decode_image, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._shadow import _cast_by
from tests.reference import exact_force_closure
from tests.shadow_scenes import (
    ShadowPart,
    ShadowScene,
    box_iou,
    cover,
    distance_to,
    encode,
    true_bbox,
    true_center,
)

SPLIT = "a cast shadow split off"
WOOD = (80.0, 130.0, 180.0)
FELT = (70.0, 140.0, 60.0)
GREY = (150.0, 150.0, 150.0)
YELLOW = (90.0, 200.0, 220.0)


def _scene(
    table: tuple[float, float, float], part: ShadowPart, jpeg: int | None, seed: int
) -> ShadowScene:
    """One part in an 800 x 600 picture, its shadow 14 px down and right, a third of
    the light left in it, a penumbra of 3 px."""
    return ShadowScene(
        parts=(part,),
        table=table,
        shadow_offset=(10.0, 10.0),
        shadow_light=0.35,
        penumbra_px=3.0,
        noise=2.0,
        jpeg=jpeg,
        seed=seed,
    )


SPUR = pytest.mark.xfail(
    strict=True,
    reason="known limit: the tip of the shadow's penumbra beyond the moved outline stays "
    "with the part, a spur at its corner that a contact may take (docs/scenes.md)",
)
CASES = [
    pytest.param(
        WOOD, ShadowPart("rect", 220, (400.0, 300.0), 20.0, (200.0, 60.0, 30.0)), 90, 0, id="wood"
    ),
    pytest.param(
        WOOD, ShadowPart("rect", 220, (400.0, 300.0), 20.0, (200.0, 60.0, 30.0)), 90, 1, id="wood-1"
    ),
    pytest.param(
        FELT,
        ShadowPart("L", 200, (380.0, 290.0), 200.0, (60.0, 40.0, 200.0)),
        None,
        0,
        id="felt-png",
    ),
    pytest.param(
        FELT,
        ShadowPart("L", 200, (380.0, 290.0), 200.0, (60.0, 40.0, 200.0)),
        None,
        1,
        id="felt-png-1",
        marks=SPUR,
    ),
    pytest.param(
        WOOD, ShadowPart("bore", 230, (410.0, 300.0), 110.0, (60.0, 150.0, 40.0)), 75, 0, id="bore"
    ),
    pytest.param(
        WOOD,
        ShadowPart("bore", 230, (410.0, 300.0), 110.0, (60.0, 150.0, 40.0)),
        75,
        1,
        id="bore-1",
    ),
]


def _grasped(result: GraspResult, scene: ShadowScene) -> int:
    """The index of the returned part whose centre of mass is nearest the drawn one's."""
    cx, cy = true_center(scene, scene.parts[0])
    return min(
        range(len(result.objects)),
        key=lambda i: math.hypot(
            result.objects[i].center_of_mass[0] - cx, result.objects[i].center_of_mass[1] - cy
        ),
    )


@pytest.mark.parametrize(("table", "part", "jpeg", "seed"), CASES)
def test_a_part_and_its_shadow_in_one_region_are_split(
    table: tuple[float, float, float], part: ShadowPart, jpeg: int | None, seed: int
) -> None:
    scene = _scene(table, part, jpeg, seed)
    data = encode(scene)
    cx, cy = true_center(scene, part)
    # The premise: the grey threshold takes the part and its shadow as one region.
    grey = find_parts(decode_image(data))
    merged = min(
        grey.parts, key=lambda p: math.hypot(p.center_of_mass[0] - cx, p.center_of_mass[1] - cy)
    )
    assert math.hypot(merged.center_of_mass[0] - cx, merged.center_of_mass[1] - cy) > 4.0
    result = plan_grasp_from_image(data, GraspParams(objects="all"))
    i = _grasped(result, scene)
    found, answer = result.objects[i], result.object_results[i]
    assert answer.found
    # Within 3 px (bench.bench_shadow_corpus's right): the blend along the part's edge
    # against its shadow, a JPEG's chroma bleeding 2 to 4 px, stays with the part.
    assert math.hypot(found.center_of_mass[0] - cx, found.center_of_mass[1] - cy) < 3.0
    assert box_iou(found.bbox, true_bbox(scene, part)) >= 0.9
    assert any(p.not_a_part is not None and SPLIT in p.not_a_part for p in result.objects)
    # On the part's own outline, and in force closure there (the drawn normals about the
    # drawn centre of mass, decided exactly): a grasp that holds the part, not its shadow.
    points = np.array([c.point for c in answer.contacts])
    near = distance_to(points, part)
    assert np.all(near[:, 0] <= 2.5)  # the blur's and a JPEG's blend: 2 px, and rounding
    inward = -near[:, 1:]
    torque = (points[:, 0] - cx) * inward[:, 1] - (points[:, 1] - cy) * inward[:, 0]
    assert exact_force_closure(np.column_stack((inward, torque / 100.0)))


@pytest.mark.parametrize(
    ("table", "colour"),
    [(GREY, (60.0, 60.0, 60.0)), (WOOD, (60.0, 60.0, 60.0)), (GREY, (40.0, 40.0, 170.0))],
    ids=["grey-on-grey", "grey-on-wood", "red-on-grey"],
)
def test_where_colour_cannot_tell_nothing_is_split(
    table: tuple[float, float, float], colour: tuple[float, float, float]
) -> None:
    """A dark grey part: on a grey table its shadow is of its colour; on a coloured one,
    a real shadow's umbra, lit by the room's light alone, is near neutral too (the
    photographs' coins on a blue-lit sheet). A red part on a grey table: the blend along
    its edge runs from its colour to the shadow's neutral at every lightness, and the
    split was measured 2.5 to 4.6 px off. The region is left as the grey threshold made
    it (documented limits)."""
    part = ShadowPart("triangle", 220, (400.0, 300.0), 70.0, colour)
    data = encode(_scene(table, part, 90, 0))
    grey = find_parts(decode_image(data))
    result = plan_grasp_from_image(data, GraspParams(objects="all"))
    assert not any(p.not_a_part is not None and SPLIT in p.not_a_part for p in result.objects)
    assert sorted(p.bbox for p in result.objects) == sorted(p.bbox for p in grey.parts)


@pytest.mark.xfail(
    strict=True,
    reason="known limit: a face of the table's hue under less light beside a part is, to "
    "colour and to the offset, its shadow; only its sharp outer edge (no penumbra) tells, "
    "which is not measured (docs/scenes.md)",
)
def test_a_face_of_the_tables_hue_is_no_shadow() -> None:
    """A plate on a yellow table, no shadow: its left three quarters light blue, its
    right quarter dark yellow, the table's colour under a third of its light. That face
    is of a shadow's colour and lies where a shadow could (within the plate's inscribed
    radius), but it is no shadow: it should not be split off."""
    img = np.empty((600, 800, 3))
    img[:] = YELLOW
    lin = ((np.array(YELLOW) / 255.0 + 0.055) / 1.055) ** 2.4 * 0.33
    dark = 255.0 * (1.055 * lin ** (1 / 2.4) - 0.055)
    img[200:400, 200:500] = (230.0, 170.0, 120.0)  # light blue
    img[200:400, 500:600] = dark
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + np.random.default_rng(0).normal(0, 2.0, img.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    result = plan_grasp_from_image(buf.tobytes(), GraspParams(objects="all"))
    assert not any(p.not_a_part is not None and SPLIT in p.not_a_part for p in result.objects)


@pytest.mark.parametrize(("dy", "dx"), [(4, 6), (-4, -6), (5, -3)])
def test_the_shadow_is_what_one_offset_of_the_part_covers(dy: int, dx: int) -> None:
    """A square part, its shadow the square moved by (dx, dy) px (the lamp on any side),
    and a band of a shadow's colour on another side (8 x 20 px), which no offset
    explains with it: the shadow alone is explained."""
    body = np.zeros((120, 120), bool)
    body[30:90, 30:90] = True
    moved = np.zeros_like(body)
    moved[30 + dy : 90 + dy, 30 + dx : 90 + dx] = True
    band = np.zeros_like(body)
    if dy > 0:
        band[22:30, 40:60] = True  # above
    else:
        band[90:98, 40:60] = True  # below
    shadow = moved & ~body
    assert np.array_equal(_cast_by(body, shadow | band), shadow)


def test_no_offset_beyond_the_parts_inscribed_radius() -> None:
    """A 20 px wide bar and a patch 18 to 30 px beside it: the bar's inscribed radius is
    10 px, and a flat part's shadow lies no farther (a lamp above 45 degrees): the
    patch, which an offset of 30 px would cover, is none of its shadow."""
    body = np.zeros((100, 100), bool)
    body[20:80, 40:60] = True
    patch = np.zeros_like(body)
    patch[20:80, 78:90] = True
    assert not _cast_by(body, patch).any()


def test_two_touching_parts_with_their_shadows_are_touching_parts() -> None:
    """Two plates of near colours touching, in one region with their shadows: the
    shadows are split off, the plates stay together and are refused as touching parts,
    never grasped as one, and neither is listed as a shadow (a guard: the split must not
    take a part for the other's shadow)."""
    left = ShadowPart("rect", 200, (300.0, 300.0), 0.0, (200.0, 60.0, 30.0))
    right = ShadowPart("rect", 160, (480.0, 300.0), 59.0, (170.0, 80.0, 50.0))
    scene = ShadowScene(
        parts=(left, right),
        table=WOOD,
        shadow_offset=(10.0, 10.0),
        shadow_light=0.35,
        penumbra_px=3.0,
        noise=2.0,
        jpeg=90,
        seed=0,
    )
    result = plan_grasp_from_image(encode(scene), GraspParams(objects="all"))
    assert not any(r.found for r in result.object_results)
    codes = [r.reason_code for r in result.object_results]
    assert "parts_touching" in codes
    shadows = [p for p in result.objects if p.not_a_part is not None and SPLIT in p.not_a_part]
    assert shadows
    # A shadow band's box is much a plate's, its area not: each piece a fraction of one.
    smaller = min(float(cover(scene, part).sum()) for part in (left, right))
    assert all(p.area < 0.5 * smaller for p in shadows)
