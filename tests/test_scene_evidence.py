"""Every region is judged on its own evidence and listed: a region that is no part is
named with what failed (``not_a_part``), never planned, and never vetoes the parts beside
it; every part carries its evidence (``edge_share``, ``edge_contrast``)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, decode_image, plan_grasp_from_image
from dualgrasp._serialize import result_from_dict, result_to_dict
from tests.test_scene_lamp import _glare_tray


def _plain(contrast: float, noise: float, seed: int = 0) -> bytes:
    """An evenly lit 640 x 480 table (grey 140) with a 160 x 120 px rectangle
    ``contrast`` grey levels darker, Gaussian noise of ``noise`` grey levels, as PNG."""
    img = np.full((480, 640), 140.0)
    img[180:300, 240:400] -= contrast
    img += np.random.default_rng(seed).normal(0.0, noise, img.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("seed", [0, 1])
def test_a_region_that_is_no_part_is_listed_with_what_failed(seed: int) -> None:
    """The glare tray: the L's lit arm is cut off by the threshold (its outline crosses
    flat picture); the L is listed as no part, after the three parts, which are planned."""
    data, centres = _glare_tray(seed)
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    refused = [(p, g) for p, g in zip(r.objects, r.object_results, strict=True) if p.not_a_part]
    assert len(refused) == 1
    part, result = refused[0]
    assert math.dist(part.center_of_mass, centres["L"]) > 3.0  # a piece of the L
    assert part.bbox[0] < 200 and part.bbox[1] < 150
    assert "no edge" in part.not_a_part
    assert part.edge_share is not None and part.edge_share < 0.96
    assert (result.found, result.reason_code) == (False, "not_a_part")
    assert result.reason is not None and f"region {part.id} is no part" in result.reason
    # The parts come first: planned up to max_objects, the region that is none last.
    assert [p.not_a_part is None for p in r.objects] == [True, True, True, False]
    assert r.object is not None and r.object.not_a_part is None
    parts = [p for p in r.objects if p.not_a_part is None]
    assert all(p.edge_share == 1.0 for p in parts)
    # at= on it says what it is, not that the nearest part is far away.
    x, y = part.center_of_mass
    hit = plan_grasp_from_image(data, at=(round(x), round(y)))
    assert hit.object is not None and hit.object.id == part.id
    assert (hit.found, hit.reason_code) == (False, "not_a_part")
    # Cut to three, the three parts are what is listed.
    three = plan_grasp_from_image(data, GraspParams(objects="all", max_objects=3))
    assert [p.not_a_part for p in three.objects] == [None, None, None]
    assert three.objects_truncated


@pytest.mark.parametrize(("contrast", "noise"), [(40.0, 4.0), (60.0, 3.0), (30.0, 6.0)])
def test_a_part_carries_its_edge_contrast_in_noise_units(contrast: float, noise: float) -> None:
    r = plan_grasp_from_image(_plain(contrast, noise))
    part = r.object
    assert part is not None and part.not_a_part is None
    assert part.edge_share is not None and part.edge_share >= 0.99
    assert part.edge_contrast is not None
    # The step's 90th percentile sits a little above the contrast (the bands' means
    # carry a fraction of the noise); the noise is measured, not given.
    assert 0.9 * contrast / noise <= part.edge_contrast <= 1.3 * contrast / noise


def test_the_evidence_survives_the_json_round_trip() -> None:
    data, _ = _glare_tray(0)
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    back = result_from_dict(result_to_dict(r))
    assert [(p.not_a_part, p.edge_share, p.edge_contrast) for p in back.objects] == [
        (p.not_a_part, p.edge_share, p.edge_contrast) for p in r.objects
    ]
    assert [g.reason_code for g in back.object_results] == [g.reason_code for g in r.object_results]


def test_a_mask_is_its_own_evidence() -> None:
    """A mask's outline lies on the mask's own edges, which have no noise: planned alone
    or as the picture, the same answer."""
    data = _plain(40.0, 4.0)
    mask = (decode_image(data) < 120).astype(np.uint8) * 255
    ok, png = cv2.imencode(".png", mask)
    assert ok
    given = plan_grasp_from_image(data, mask=png.tobytes())
    assert given.object is not None
    assert (given.object.edge_share, given.object.edge_contrast) == (1.0, None)
    alone = plan_grasp_from_image(png.tobytes())
    assert alone.object == given.object


def test_a_given_threshold_is_judged_on_the_same_evidence() -> None:
    r = plan_grasp_from_image(_plain(40.0, 4.0), GraspParams(threshold=120))
    assert r.object is not None and r.object.not_a_part is None
    assert r.object.edge_share is not None and r.object.edge_share >= 0.99
    assert r.object.edge_contrast is not None and 9.0 <= r.object.edge_contrast <= 13.0
