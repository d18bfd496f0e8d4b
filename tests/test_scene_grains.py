"""Grains at the scale of the photographs' rice: found as parts, refused by the hand.

The 72 rice grains of the development corpus (``rice_matlab.png``, 256 x 256 px) are 8 px
wide and 28 px long, and none is grasped with the defaults (``docs/scenes.md``, "The
rice grains"): the robust profile's hand (contacts 10 px apart, each finger within 2 px
of its contact) is larger than they are. Checked here on a drawn field of such grains,
of known outline, that it is the hand and not the scene stage that refuses them: every
grain is found whole, listed as a part, and refused for its grasp (a hand reason, never
``not_a_part``); the same hand at half its size, as on a picture twice as fine, grasps
every one, on its drawn outline, each grasp in force closure by an independent exact
test.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from dualgrasp import GraspParams, GraspResult, Part, plan_grasp_from_image
from tests import shapes
from tests.scenes import Placed, distance_to_outline, encode_png, render
from tests.test_scene import holds

SIZE = 256
#: A grain: an ellipse of this length and width (px), the photograph's grains' median.
LENGTH, WIDTH = 28.0, 8.0
#: Grey levels: the table under a lamp brighter at the top, as the rice photograph's.
TABLE_TOP, TABLE_BOTTOM, GRAIN = 120.0, 90.0, 200.0
NOISE = 2.0
#: Reasons of a part the hand cannot hold (``dualgrasp._reasons``).
HAND_REASONS = {"no_force_closure", "below_quality_floor", "not_significant"}
#: The robust profile's hand (2 px, 10 px, 2 px) at half its size.
HALF = {"contact_tolerance": 1.0, "min_contact_distance": 5.0, "finger_width": 1.0}


@cache
def grains() -> tuple[Placed, ...]:
    """A 4 x 4 field of grains, each in its own 64 px cell at its own angle, none
    nearer than 14 px to another or to the frame."""
    rng = np.random.default_rng(17)
    out = []
    for row in range(4):
        for col in range(4):
            jitter = rng.uniform(-6.0, 6.0, size=2)
            centre = (32.0 + 64.0 * col + float(jitter[0]), 32.0 + 64.0 * row + float(jitter[1]))
            angle = math.degrees(float(rng.uniform(0.0, math.pi)))
            outline = shapes.ellipse(LENGTH / WIDTH).transformed(angle, LENGTH, centre)
            out.append(Placed(f"grain {len(out)}", outline))
    return tuple(out)


@cache
def field_png() -> bytes:
    """The grains on a lamp-lit table: supersampled, area-averaged, noisy, 8-bit PNG."""
    share = render(list(grains()), (SIZE, SIZE), supersample=8) / 255.0
    table = np.linspace(TABLE_TOP, TABLE_BOTTOM, SIZE)[:, None] * np.ones((1, SIZE))
    grey = table + share * (GRAIN - table)
    grey += np.random.default_rng(3).normal(0.0, NOISE, grey.shape)
    return encode_png(np.clip(np.rint(grey), 0, 255).astype(np.uint8))


def _matched(result: GraspResult) -> dict[int, tuple[Part, GraspResult]]:
    """Each drawn grain's part and own result (by its box, within 2 px), every grain
    matched once."""
    found: dict[int, tuple[Part, GraspResult]] = {}
    boxes = [np.array(g.bbox((SIZE, SIZE))) for g in grains()]
    for part, own in zip(result.objects, result.object_results, strict=True):
        near = [i for i, box in enumerate(boxes) if np.abs(np.array(part.bbox) - box).max() <= 2]
        assert len(near) == 1, (part.bbox, part.not_a_part)
        assert near[0] not in found
        found[near[0]] = (part, own)
    return found


def test_every_grain_is_found_whole_and_refused_by_the_hand() -> None:
    result = plan_grasp_from_image(field_png(), GraspParams(objects="all"))
    found = _matched(result)
    assert sorted(found) == list(range(len(grains())))
    for part, own in found.values():
        assert part.not_a_part is None, part.not_a_part
        assert not part.touches_border
        assert not own.found
        assert own.reason_code in HAND_REASONS, own.reason


def test_a_hand_half_the_size_grasps_them_on_their_outline() -> None:
    result = plan_grasp_from_image(field_png(), GraspParams(objects="all", **HALF))
    found = _matched(result)
    # Every one: an ellipse's normals turn all along it (on the photograph, whose grains
    # are blunter and some touch, 43 of the 66 found whole; docs/scenes.md).
    assert sorted(found) == list(range(len(grains())))
    assert all(own.found for _, own in found.values()), {
        i: own.reason_code for i, (_, own) in found.items()
    }
    for i, (_, own) in found.items():
        assert holds(own)
        pts = np.array([c.point for c in own.contacts])
        assert distance_to_outline(pts, grains()[i].shape).max() <= 1.0, (i, pts)
        assert own.quality.region_epsilon >= 0.1
