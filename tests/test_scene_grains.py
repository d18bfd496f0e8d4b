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

import cv2
import numpy as np
from numpy.typing import NDArray

from dualgrasp import GraspParams, GraspResult, Part, plan_grasp_from_image
from tests.test_scene import holds

SIZE = 256
#: A grain: an ellipse of this length and width (px), the photograph's grains' median.
LENGTH, WIDTH = 28.0, 8.0
SUPERSAMPLE = 8
#: Grey levels: the table under a lamp brighter at the top, as the rice photograph's.
TABLE_TOP, TABLE_BOTTOM, GRAIN = 120.0, 90.0, 200.0
NOISE = 2.0
#: Reasons of a part the hand cannot hold (``dualgrasp._reasons``).
HAND_REASONS = {"no_force_closure", "below_quality_floor", "not_significant"}
#: The robust profile's hand (2 px, 10 px, 2 px) at half its size.
HALF = {"contact_tolerance": 1.0, "min_contact_distance": 5.0, "finger_width": 1.0}

Grain = tuple[float, float, float]  # centre x, centre y (px), angle (radians)


def _grains() -> list[Grain]:
    """A 4 x 4 field of grains, each in its own 64 px cell at its own angle, none
    nearer than 14 px to another or to the frame."""
    rng = np.random.default_rng(17)
    out = []
    for row in range(4):
        for col in range(4):
            jitter = rng.uniform(-6.0, 6.0, size=2)
            out.append(
                (
                    32.0 + 64.0 * col + float(jitter[0]),
                    32.0 + 64.0 * row + float(jitter[1]),
                    float(rng.uniform(0.0, math.pi)),
                )
            )
    return out


def _outline(grain: Grain, n: int = 4096) -> NDArray[np.float64]:
    """Points (px) of a grain's true outline, ``n`` of them, about 0.02 px apart."""
    x, y, angle = grain
    t = np.linspace(0.0, math.tau, n, endpoint=False)
    u, v = 0.5 * LENGTH * np.cos(t), 0.5 * WIDTH * np.sin(t)
    c, s = math.cos(angle), math.sin(angle)
    return np.column_stack([x + c * u - s * v, y + s * u + c * v])


def outline_distance(points: NDArray[np.float64], grain: Grain) -> NDArray[np.float64]:
    """Distance (px) of each point to the grain's true outline."""
    d = np.linalg.norm(points[:, None, :] - _outline(grain)[None, :, :], axis=2)
    out: NDArray[np.float64] = d.min(axis=1)
    return out


def true_bbox(grain: Grain) -> tuple[int, int, int, int]:
    """The bounding box (px) of the pixels whose centres lie inside the grain."""
    x, y, angle = grain
    ys, xs = np.mgrid[0:SIZE, 0:SIZE].astype(np.float64)
    c, s = math.cos(angle), math.sin(angle)
    u = c * (xs - x) + s * (ys - y)
    v = -s * (xs - x) + c * (ys - y)
    rows, cols = np.nonzero((u / (0.5 * LENGTH)) ** 2 + (v / (0.5 * WIDTH)) ** 2 < 1.0)
    return int(cols.min()), int(rows.min()), int(np.ptp(cols)) + 1, int(np.ptp(rows)) + 1


@cache
def field_png() -> bytes:
    """The grains on a lamp-lit table: supersampled, area-averaged, noisy, 8-bit PNG."""
    s = SUPERSAMPLE
    cover = np.zeros((SIZE * s, SIZE * s), np.uint8)
    for x, y, angle in _grains():
        # A pixel centre at (x, y) is at ((x + 0.5) s - 0.5) in the supersampled grid.
        cv2.ellipse(
            cover,
            (round((x + 0.5) * s - 0.5), round((y + 0.5) * s - 0.5)),
            (round(0.5 * LENGTH * s), round(0.5 * WIDTH * s)),
            math.degrees(angle),
            0,
            360,
            255,
            thickness=-1,
            lineType=cv2.LINE_8,
        )
    share = cv2.resize(cover, (SIZE, SIZE), interpolation=cv2.INTER_AREA) / 255.0
    table = np.linspace(TABLE_TOP, TABLE_BOTTOM, SIZE)[:, None] * np.ones((1, SIZE))
    grey = table + share * (GRAIN - table)
    grey += np.random.default_rng(3).normal(0.0, NOISE, grey.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(grey), 0, 255).astype(np.uint8))
    assert ok
    return bytes(buf.tobytes())


def _matched(result: GraspResult) -> dict[int, tuple[Part, GraspResult]]:
    """Each drawn grain's part and own result (by its box, within 2 px), every grain
    matched once."""
    found: dict[int, tuple[Part, GraspResult]] = {}
    boxes = [np.array(true_bbox(g)) for g in _grains()]
    for part, own in zip(result.objects, result.object_results, strict=True):
        near = [i for i, box in enumerate(boxes) if np.abs(np.array(part.bbox) - box).max() <= 2]
        assert len(near) == 1, (part.bbox, part.not_a_part)
        assert near[0] not in found
        found[near[0]] = (part, own)
    return found


def test_every_grain_is_found_whole_and_refused_by_the_hand() -> None:
    result = plan_grasp_from_image(field_png(), GraspParams(objects="all"))
    found = _matched(result)
    assert sorted(found) == list(range(len(_grains())))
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
    assert sorted(found) == list(range(len(_grains())))
    assert all(own.found for _, own in found.values()), {
        i: own.reason_code for i, (_, own) in found.items()
    }
    for i, (_, own) in found.items():
        assert holds(own)
        pts = np.array([c.point for c in own.contacts])
        assert outline_distance(pts, _grains()[i]).max() <= 1.0, (i, pts)
        assert own.quality.region_epsilon >= 0.1
