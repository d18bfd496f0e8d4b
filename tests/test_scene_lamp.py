"""Low-contrast parts under a lamp, with sensor noise: found whole, or refused; never a
grasp on a piece of a part (or of the lamp's light).

A fresh-clone trial found lamp-lit plates only partly segmented - the threshold cut
through the part where the lamp's light changes - and grasped, their centre of mass tens
of pixels off. The scenes (``tests/lamp_scenes.py``) are drawn with their truth: the
centre of mass of the drawn cover.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualgrasp import NoObjectError, decode_image, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._regions import EDGE_FLOOR, MAX_FLAT_SHARE, _flat_share

from .lamp_scenes import LampScene, cover, encode, light, true_center

#: A grasp's centre of mass within this of the drawn part's (px): the sub-pixel outline
#: of a whole part is well within it; a piece of a part is 4 to 400 px off.
COM_TOLERANCE_PX = 3.0


def _spot(**kw: object) -> LampScene:
    return LampScene(lamp="spot", lamp_width=0.22, **kw)  # type: ignore[arg-type]


#: Scenes the planner grasped on a piece before (centre of mass 4 to 420 px off): a part
#: cut where the lamp's light changes, a part with a lobe of the lamp's light, a hole of
#: the lamp's light, the light alone.
CUT_BY_THE_LAMP = [
    _spot(
        shape="rect",
        size_px=198,
        table=157.0,
        contrast=-20.0,
        lamp_levels=28.0,
        lamp_at=(0.51, 0.86),
        angle_deg=45.5,
        noise=5.0,
        offset=(45.0, 28.0),
        seed=223,
    ),
    _spot(
        shape="L",
        size_px=214,
        width=800,
        height=600,
        table=100.0,
        contrast=25.0,
        lamp_levels=58.0,
        lamp_at=(0.61, 0.32),
        angle_deg=42.2,
        noise=5.0,
        jpeg=75,
        offset=(37.0, 36.0),
        seed=183,
    ),
    _spot(
        shape="holes",
        size_px=319,
        width=800,
        height=600,
        table=178.0,
        contrast=30.0,
        lamp_levels=39.0,
        lamp_at=(0.75, 0.48),
        angle_deg=3.8,
        noise=5.0,
        jpeg=75,
        offset=(-11.0, 56.0),
        seed=65,
    ),
    _spot(
        shape="holes",
        size_px=384,
        table=103.0,
        contrast=15.0,
        lamp_levels=70.0,
        lamp_at=(0.45, 0.48),
        angle_deg=49.3,
        noise=1.0,
        offset=(-55.0, -23.0),
        seed=222,
    ),
    _spot(
        shape="rect",
        size_px=310,
        table=95.0,
        contrast=-10.0,
        lamp_levels=26.0,
        lamp_at=(0.82, 0.82),
        angle_deg=10.7,
        noise=1.0,
        offset=(45.0, 46.0),
        seed=238,
    ),
    _spot(
        shape="holes",
        size_px=243,
        width=1024,
        height=768,
        table=123.0,
        contrast=20.0,
        lamp_levels=58.0,
        lamp_at=(0.8, 0.41),
        angle_deg=65.3,
        noise=1.0,
        offset=(1.0, 66.0),
        seed=54,
    ),
    _spot(
        shape="rect",
        size_px=148,
        width=1024,
        height=768,
        table=159.0,
        contrast=-20.0,
        lamp_levels=78.0,
        lamp_at=(0.84, 0.23),
        angle_deg=0.4,
        noise=3.0,
        jpeg=75,
        offset=(119.0, -50.0),
        seed=194,
    ),
    _spot(
        shape="L",
        size_px=367,
        width=800,
        height=600,
        table=94.0,
        contrast=20.0,
        lamp_levels=41.0,
        lamp_at=(0.45, 0.61),
        angle_deg=25.5,
        noise=0.0,
        jpeg=90,
        offset=(-87.0, -43.0),
        seed=52,
    ),
    _spot(
        shape="holes",
        size_px=115,
        table=161.0,
        contrast=15.0,
        lamp_levels=69.0,
        lamp_at=(0.48, 0.57),
        angle_deg=72.4,
        noise=3.0,
        jpeg=75,
        offset=(-35.0, -38.0),
        seed=99,
    ),
    _spot(
        shape="L",
        size_px=397,
        width=1280,
        height=960,
        table=89.0,
        contrast=20.0,
        lamp_levels=50.0,
        lamp_at=(0.67, 0.47),
        angle_deg=25.3,
        noise=1.0,
        offset=(-33.0, -26.0),
        seed=121,
    ),
    _spot(
        shape="L",
        size_px=299,
        width=1280,
        height=960,
        table=83.0,
        contrast=20.0,
        lamp_levels=73.0,
        lamp_at=(0.31, 0.87),
        angle_deg=63.6,
        noise=3.0,
        offset=(-181.0, 45.0),
        seed=252,
    ),
    # The lamp lights the part too (its contrast grows with the light).
    _spot(
        shape="holes",
        size_px=180,
        width=800,
        height=600,
        table=123.0,
        contrast=-20.0,
        lamp_levels=64.0,
        lamp_at=(0.37, 0.86),
        angle_deg=73.7,
        noise=3.0,
        offset=(36.0, -44.0),
        seed=24,
        reflect=True,
    ),
    _spot(
        shape="rect",
        size_px=325,
        width=800,
        height=600,
        table=129.0,
        contrast=-12.0,
        lamp_levels=63.0,
        lamp_at=(0.47, 0.87),
        angle_deg=86.7,
        noise=3.0,
        offset=(47.0, 45.0),
        seed=185,
        reflect=True,
    ),
]

#: Discs: no frictionless grasp holds one; two were "grasped" on a piece before.
DISCS = [
    _spot(
        shape="disc",
        size_px=400,
        width=1024,
        height=768,
        table=125.0,
        contrast=-40.0,
        lamp_levels=70.0,
        lamp_at=(0.76, 0.68),
        angle_deg=63.3,
        noise=1.0,
        jpeg=75,
        offset=(6.0, -49.0),
        seed=100,
    ),
    _spot(
        shape="disc",
        size_px=218,
        width=1600,
        height=1200,
        table=86.0,
        contrast=-25.0,
        lamp_levels=26.0,
        lamp_at=(0.14, 0.27),
        angle_deg=32.9,
        noise=0.0,
        jpeg=75,
        offset=(-174.0, 116.0),
        seed=30,
    ),
    LampScene(
        shape="disc",
        size_px=263,
        width=800,
        height=600,
        table=124.0,
        contrast=10.0,
        lamp="none",
        angle_deg=18.8,
        noise=5.0,
        jpeg=90,
        offset=(-48.0, -19.0),
        seed=146,
    ),
]

#: Parts found whole under a lamp, low contrast and noise (flattened, smoothed or both):
#: they stay found, their centre of mass right.
FOUND_WHOLE = [
    LampScene(
        shape="rect",
        size_px=188,
        table=137.0,
        contrast=-10.0,
        lamp="gradient",
        lamp_levels=42.0,
        lamp_at=(-0.09, 0.17),
        angle_deg=40.4,
        noise=3.0,
        jpeg=75,
        offset=(65.0, 22.0),
        seed=11,
    ),
    _spot(
        shape="L",
        size_px=263,
        width=1600,
        height=1200,
        table=117.0,
        contrast=12.0,
        lamp_levels=57.0,
        lamp_at=(0.5, 0.89),
        angle_deg=82.5,
        noise=8.0,
        jpeg=75,
        offset=(-41.0, 118.0),
        seed=165,
    ),
    LampScene(
        shape="holes",
        size_px=213,
        width=1024,
        height=768,
        table=81.0,
        contrast=-12.0,
        lamp="gradient",
        lamp_levels=50.0,
        lamp_at=(-0.79, 0.42),
        angle_deg=40.8,
        noise=5.0,
        offset=(-91.0, 69.0),
        seed=135,
    ),
    LampScene(
        shape="L",
        size_px=400,
        width=1280,
        height=960,
        table=174.0,
        contrast=12.0,
        lamp="gradient",
        lamp_levels=68.0,
        lamp_at=(0.16, -0.26),
        angle_deg=80.2,
        noise=0.0,
        jpeg=90,
        offset=(-147.0, 5.0),
        seed=61,
    ),
    LampScene(
        shape="holes",
        size_px=329,
        width=1600,
        height=1200,
        table=152.0,
        contrast=25.0,
        lamp="gradient",
        lamp_levels=68.0,
        lamp_at=(0.11, -0.15),
        angle_deg=15.0,
        noise=1.0,
        offset=(200.0, 85.0),
        seed=42,
    ),
    _spot(
        shape="rect",
        size_px=384,
        table=81.0,
        contrast=-30.0,
        lamp_levels=22.0,
        lamp_at=(0.22, 0.67),
        angle_deg=15.7,
        noise=5.0,
        offset=(-43.0, -35.0),
        seed=21,
    ),
    _spot(
        shape="holes",
        size_px=333,
        width=1600,
        height=1200,
        table=140.0,
        contrast=-30.0,
        lamp_levels=53.0,
        lamp_at=(0.42, 0.62),
        angle_deg=38.9,
        noise=8.0,
        jpeg=75,
        offset=(125.0, -101.0),
        seed=40,
        reflect=True,
    ),
    _spot(
        shape="rect",
        size_px=269,
        width=800,
        height=600,
        table=123.0,
        contrast=-40.0,
        lamp_levels=72.0,
        lamp_at=(0.67, 0.14),
        angle_deg=27.6,
        noise=3.0,
        jpeg=90,
        offset=(13.0, -18.0),
        seed=44,
        reflect=True,
    ),
    # A noisy part's pinholes (specks of the background class inside it) are no outline.
    LampScene(
        shape="rect",
        size_px=400,
        width=1600,
        height=1200,
        table=156.0,
        contrast=-10.0,
        lamp="spot",
        lamp_levels=73.0,
        lamp_at=(0.42, 0.33),
        lamp_width=0.43,
        angle_deg=39.5,
        noise=6.0,
        jpeg=90,
        offset=(25.0, 18.0),
        seed=1071,
    ),
]


#: The trial's case: 400 px plates 10-12 grey levels off a noisy table (sensor sigma 6-8)
#: under a lamp. Refused before ("no part stands out": the plate, a third of the picture,
#: inflated the noise read from all samples five times); found whole now (and grasped,
#: or refused for its outline's noise).
LOW_CONTRAST_PLATES = [
    LampScene(
        shape="holes",
        size_px=400,
        width=1024,
        height=768,
        table=104.0,
        contrast=-12.0,
        lamp="spot",
        lamp_levels=20.0,
        lamp_at=(0.15, 0.15),
        lamp_width=0.35,
        angle_deg=44.4,
        noise=7.0,
        jpeg=90,
        offset=(-91.0, -29.0),
        seed=1038,
    ),
    LampScene(
        shape="holes",
        size_px=400,
        width=800,
        height=600,
        table=115.0,
        contrast=9.0,
        lamp="spot",
        lamp_levels=72.0,
        lamp_at=(0.48, 0.17),
        lamp_width=0.5,
        angle_deg=85.2,
        noise=5.0,
        jpeg=75,
        offset=(7.0, 25.0),
        seed=1010,
    ),
    LampScene(
        shape="rect",
        size_px=400,
        width=1024,
        height=768,
        table=91.0,
        contrast=-12.0,
        lamp="spot",
        lamp_levels=38.0,
        lamp_at=(0.7, 0.85),
        lamp_width=0.48,
        angle_deg=70.9,
        noise=6.0,
        jpeg=75,
        offset=(-23.0, -8.0),
        seed=1045,
    ),
    LampScene(
        shape="rect",
        size_px=400,
        width=800,
        height=600,
        table=110.0,
        contrast=12.0,
        lamp="gradient",
        lamp_levels=35.0,
        lamp_at=(-0.32, 0.77),
        angle_deg=30.1,
        noise=5.0,
        jpeg=75,
        offset=(-50.0, 30.0),
        seed=1081,
    ),
    LampScene(
        shape="L",
        size_px=400,
        width=1024,
        height=768,
        table=111.0,
        contrast=-12.0,
        lamp="gradient",
        lamp_levels=78.0,
        lamp_at=(-0.95, -0.73),
        angle_deg=37.2,
        noise=8.0,
        jpeg=75,
        offset=(-42.0, 19.0),
        seed=1092,
    ),
    LampScene(
        shape="rect",
        size_px=400,
        width=800,
        height=600,
        table=145.0,
        contrast=11.0,
        lamp="gradient",
        lamp_levels=20.0,
        lamp_at=(-0.96, 0.4),
        angle_deg=37.2,
        noise=6.0,
        jpeg=75,
        offset=(13.0, -25.0),
        seed=1116,
    ),
]

#: Empty tables under a lamp, noisy: the noise read from neighbouring samples lowers the
#: cut, and the lamp's light and the noise then cross it; no such region is a part.
EMPTY_TABLES = [
    LampScene(
        shape="rect",
        size_px=0,
        table=159.0,
        contrast=0.0,
        lamp="spot",
        lamp_levels=57.0,
        lamp_at=(0.29, 0.5),
        noise=8.0,
        jpeg=90,
        seed=12,
    ),
    LampScene(
        shape="rect",
        size_px=0,
        table=124.0,
        contrast=0.0,
        lamp="spot",
        lamp_levels=24.0,
        lamp_at=(0.44, 0.88),
        lamp_width=0.33,
        noise=8.0,
        jpeg=90,
        seed=51,
    ),
    LampScene(
        shape="rect",
        size_px=0,
        width=1280,
        height=960,
        table=100.0,
        contrast=0.0,
        lamp="gradient",
        lamp_levels=60.0,
        lamp_at=(0.7, 0.3),
        noise=5.0,
        jpeg=75,
        seed=3,
    ),
]


def _outcome(scene: LampScene) -> tuple[bool, float, str]:
    """Found, the centre of mass's distance from the truth (px), and the refusal's code
    and reason."""
    try:
        result = plan_grasp_from_image(encode(scene))
    except NoObjectError as exc:
        return False, math.nan, f"no_object: {exc}"
    cx, cy = true_center(scene)
    off = math.hypot(result.center_of_mass[0] - cx, result.center_of_mass[1] - cy)
    return result.found, off, f"{result.reason_code}: {result.reason}"


@pytest.mark.parametrize("scene", CUT_BY_THE_LAMP, ids=lambda s: s.name)
def test_a_lamp_lit_part_is_grasped_whole_or_refused(scene: LampScene) -> None:
    found, off, why = _outcome(scene)
    if found:
        assert off <= COM_TOLERANCE_PX, f"grasped {off:.1f} px off the part's centre of mass"
    else:
        # The honest refusal: no part stands out (whole) from the background.
        assert why.startswith("no_object") and "stands out" in why, why


@pytest.mark.parametrize("scene", DISCS, ids=lambda s: s.name)
def test_a_lamp_lit_disc_is_never_grasped(scene: LampScene) -> None:
    found, off, why = _outcome(scene)
    assert not found, f"a disc grasped ({off:.1f} px off its centre of mass)"
    assert why.split(":")[0] in {
        "no_object",
        "not_significant",
        "below_quality_floor",
        "no_force_closure",
    }, why


@pytest.mark.parametrize("scene", FOUND_WHOLE, ids=lambda s: s.name)
def test_a_part_found_whole_under_a_lamp_stays_found(scene: LampScene) -> None:
    found, off, why = _outcome(scene)
    assert found, why
    assert off <= COM_TOLERANCE_PX


def test_an_outline_across_flat_picture_is_no_part_outline() -> None:
    """The check itself, on the drawn part's own mask (no segmentation): whole, its
    outline lies on edges all round; cut in two by a straight line, a good share of it
    crosses flat picture; the outline of the lamp's brighter half lies on no edge."""
    scene = LampScene(
        shape="rect",
        size_px=200,
        table=120.0,
        contrast=15.0,
        lamp="spot",
        lamp_levels=40.0,
        lamp_at=(0.2, 0.25),
        noise=3.0,
        angle_deg=20.0,
        offset=(120.0, 60.0),
        seed=5,
    )
    grey = decode_image(encode(scene))
    inside = cover(scene) >= 0.5
    w = inside.shape[1]
    half = inside & (np.arange(w)[None, :] < w // 2 + 120)
    lit = light(scene) > 0.5 * scene.lamp_levels  # the spot's brighter half, no part
    assert not (lit & inside).any()

    def share(mask: np.ndarray) -> float:
        labels = mask.astype(np.int32)
        ys, xs = np.nonzero(mask)
        stats = np.zeros((2, 5), dtype=np.int32)
        stats[1] = (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1, xs.size)
        return _flat_share(grey, labels, stats, 1, 1000, EDGE_FLOOR)

    assert share(inside) == 0.0
    assert share(half) > 2 * MAX_FLAT_SHARE
    assert share(lit) > 2 * MAX_FLAT_SHARE


def test_only_the_parts_that_stand_out_whole_are_parts() -> None:
    """The scene stage itself: every part it finds on the lamp-cut scenes is the drawn
    part, its centre of mass right (the pieces are no parts)."""
    for scene in CUT_BY_THE_LAMP:
        try:
            parts = find_parts(decode_image(encode(scene))).parts
        except NoObjectError:
            continue
        cx, cy = true_center(scene)
        for part in parts:
            if part.touches_border:
                continue
            off = math.hypot(part.center_of_mass[0] - cx, part.center_of_mass[1] - cy)
            assert off <= COM_TOLERANCE_PX, f"{scene.name}: part {part.id} {off:.1f} px off"


@pytest.mark.parametrize("scene", LOW_CONTRAST_PLATES, ids=lambda s: s.name)
def test_a_big_low_contrast_plate_under_a_lamp_is_found_whole(scene: LampScene) -> None:
    parts = find_parts(decode_image(encode(scene))).parts
    cx, cy = true_center(scene)
    drawn = float(cover(scene).sum())
    (part,) = [p for p in parts if not p.touches_border and p.not_a_part is None]
    assert math.hypot(part.center_of_mass[0] - cx, part.center_of_mass[1] - cy) <= 2.0
    assert abs(part.area - drawn) <= 0.03 * drawn
    # Planned: a grasp on it, or a refusal (its outline's closure not significant, or
    # below the floor), never for want of a part.
    found, off, why = _outcome(scene)
    assert off <= COM_TOLERANCE_PX, why
    assert found or why.startswith(("not_significant", "below_quality_floor")), why


@pytest.mark.parametrize("scene", EMPTY_TABLES, ids=lambda s: s.name)
def test_an_empty_lamp_lit_table_has_no_part(scene: LampScene) -> None:
    with pytest.raises(NoObjectError, match="stands out"):
        find_parts(decode_image(encode(scene)))


def test_a_plate_filling_its_work_area_is_not_grasped_on_a_speck() -> None:
    """A work area about the part: it holds as much part as table, and the samples'
    median is no background level then; what the scene finds is the part or nothing."""
    scene = FOUND_WHOLE[1]
    cx, cy = true_center(scene)
    half = int(0.75 * scene.size_px)
    x0, y0 = int(cx) - half, int(cy) - half
    try:
        result = plan_grasp_from_image(encode(scene), roi=(x0, y0, 2 * half, 2 * half))
    except NoObjectError:
        return
    off = math.hypot(result.center_of_mass[0] - cx, result.center_of_mass[1] - cy)
    assert not result.found or off <= COM_TOLERANCE_PX, f"grasped {off:.1f} px off"


def _glare_tray(seed: int) -> tuple[bytes, dict[str, tuple[float, float]]]:
    """A fresh-clone trial's tray: 1280 x 960, table 130 under a gradient of 100 grey
    levels left to right and 30 top to bottom that does not light the parts (glare), dark
    parts of grey 40, noise 6, JPEG 70; the parts' true centres of mass by name."""
    import cv2

    h, w, ss = 960, 1280, 8
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    table = 130 + 100 * (xx / w - 0.5) + 30 * (yy / h - 0.5)

    def turned(pts: list[tuple[float, float]], cx: float, cy: float, size: float, deg: float):
        a = math.radians(deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return (np.array(pts) - 0.5) @ rot.T * size + (cx, cy)

    t = 0.35
    outlines = {
        "L": [turned([(0, 0), (1, 0), (1, t), (t, t), (t, 1), (0, 1)], 250, 220, 260, 10)],
        "plate": [turned([(0, 0), (1, 0), (1, 0.6), (0, 0.6)], 700, 250, 300, -8)],
        "triangle": [turned([(0.5, 0), (1, 0.87), (0, 0.87)], 1080, 260, 220, 5)],
        "slot": [turned([(0, 0.3), (1, 0.3), (1, 0.66), (0, 0.66)], 660, 700, 220, 30)],
    }
    fine = np.zeros((h * ss, w * ss), np.uint8)
    centres = {}
    for name, polys in outlines.items():
        part = np.zeros_like(fine)
        cv2.fillPoly(part, [np.round((p + 0.5) * ss - 0.5).astype(np.int32) for p in polys], 1)
        ys, xs = np.nonzero(part)
        centres[name] = ((xs.mean() + 0.5) / ss - 0.5, (ys.mean() + 0.5) / ss - 0.5)
        fine |= part
    cover_ = cv2.resize(fine.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    img = table * (1 - cover_) + 40 * cover_
    img += np.random.default_rng(seed).normal(0, 6, img.shape)
    ok, buf = cv2.imencode(".jpg", np.clip(np.round(img), 0, 255).astype(np.uint8),
                           [cv2.IMWRITE_JPEG_QUALITY, 70])  # fmt: skip
    assert ok
    return buf.tobytes(), centres


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_glare_never_gets_a_part_grasped_off_its_centre(seed: int) -> None:
    """Under glare a dark part on the dim side nearly reaches the table's level once
    flattened, and the threshold may cut it: every part grasped has its own centre of
    mass (3 px), every one refused is refused, none is grasped on a piece."""
    from dualgrasp import GraspParams

    data, centres = _glare_tray(seed)
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    grasped = 0
    for part, result in zip(r.objects, r.object_results, strict=True):
        if not result.found:
            continue
        grasped += 1
        off = min(math.dist(result.center_of_mass, c) for c in centres.values())
        assert off < 3.0, (part.bbox, off)
    assert grasped >= 2  # the parts on the lit side are found whole
