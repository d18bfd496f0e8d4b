"""A part whose own contrast varies along its outline (a key's highlights beside its
shaded blade) stands out whole: an outline pixel whose step is the threshold's whole
distance from the background lies on an edge (``_light._sure_step``), whatever its
region's brightest edge steps. That a threshold crossing a lamp's smooth light is still
no edge is ``tests/test_scene_evidence.py``'s glare tray (an L cut by its glare)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image
from dualgrasp._scene import _light


def _lit_key(seed: int) -> tuple[bytes, tuple[int, int, int, int]]:
    """A 640 x 480 dark table (grey 50) under a lamp (a 30-level slope from left to
    right: flattened), noise sigma 3, with a bright "key": a 200 x 60 px shank 80 grey
    levels above the table with a 120 x 120 px bow 200 above it (a highlight), as PNG,
    and the key's box (x, y, w, h)."""
    h, w = 480, 640
    img = np.full((h, w), 50.0) + np.linspace(0.0, 30.0, w)[None, :]
    img[210:270, 160:360] += 80.0  # the shank, in shade
    img[180:300, 360:480] += 200.0  # the bow, a highlight
    img += np.random.default_rng(seed).normal(0.0, 3.0, img.shape)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes(), (160, 180, 320, 120)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_part_whose_contrast_varies_along_its_outline_is_a_part(seed: int) -> None:
    data, (x, y, w, h) = _lit_key(seed)
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    parts = [p for p in r.objects if p.not_a_part is None]
    assert len(parts) == 1
    bx, by, bw, bh = parts[0].bbox
    assert abs(bx - x) <= 2 and abs(by - y) <= 2 and abs(bw - w) <= 3 and abs(bh - h) <= 3
    assert parts[0].edge_share is not None and parts[0].edge_share >= 0.96


def test_without_sure_edges_the_relative_rule_refuses_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same key with the sure step switched off: its shank's edge steps by less than
    half its bow's, and the whole picture is refused (the test above can fail)."""
    data, _ = _lit_key(0)
    monkeypatch.setattr(_light, "SURE_EDGE", float("inf"))
    with pytest.raises(NoObjectError):
        plan_grasp_from_image(data, GraspParams(objects="all"))
