"""Light (``dualgrasp._scene._light``) on its own: the background surface, the noise
estimates and the sure step, on pictures whose truth is known by construction (a
quadratic light drawn exactly, noise of a given deviation), not square, so that a
swapped axis or a shifted coordinate gives another answer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualgrasp._scene import find_parts, flatten_background
from dualgrasp._scene._light import (
    FLAT_CLIP,
    LOCAL_STEP,
    LOCAL_WINDOW,
    _background_residual,
    _curvature_sigma,
    _local_flatten,
    _neighbour_sigma,
    _sure_step,
    _surface_at,
    _two_populations,
)

H, W = 90, 160


def _lamp(noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """A quadratic light, as a float picture: 150 grey levels at the centre, rising 40
    towards the right, falling 20 towards the bottom, curved in both, with a cross term;
    plus noise of ``noise`` grey levels."""
    u = np.arange(W)[None, :] / (W - 1) - 0.5
    v = np.arange(H)[:, None] / (H - 1) - 0.5
    light = 150.0 + 40.0 * u - 20.0 * v + 30.0 * u * u + 16.0 * u * v - 24.0 * v * v
    return light + np.random.default_rng(seed).normal(0.0, noise, (H, W)) if noise else light


def test_the_background_surface_is_the_light_at_every_pixel() -> None:
    """Fitted from the border of a picture that is all background (a quadratic light,
    rounded to integer levels), the surface evaluated at any pixel is that light there
    within the rounding (half a grey level), in the picture's own coordinates."""
    light = _lamp()
    img = np.rint(light).astype(np.uint8)
    model = _background_residual(img, True)
    assert model is not None
    coef, size, _ = model
    rows, cols = np.mgrid[0:H, 0:W]
    surface = _surface_at(coef, size, rows.ravel(), cols.ravel()).reshape(H, W)
    assert np.abs(surface - light).max() <= 0.6


def test_flattening_removes_the_light_and_keeps_the_part() -> None:
    """A dark 30 x 20 px part (60 grey levels below the light) under the quadratic light
    with noise of 1.5 grey levels: flattened, every pixel is the picture less the light
    plus the light's mean (within the fit's error and the rounding), and the threshold
    separates the part."""
    picture = _lamp(1.5)
    picture[30:50, 100:130] -= 60.0
    img = np.clip(np.rint(picture), 0, 255).astype(np.uint8)
    flat, level, flattened = flatten_background(img)
    assert flattened
    part = np.zeros((H, W), bool)
    part[30:50, 100:130] = True
    want = img.astype(float) - _lamp() + float(_lamp().mean())
    assert np.abs(flat.astype(float) - want).max() <= 1.5
    assert np.array_equal(flat <= level, part)


@pytest.mark.parametrize("shape", [(3, 40), (40, 3), (12, 30)])
def test_curvature_noise_is_read_from_three_samples_across(shape: tuple[int, int]) -> None:
    """Second differences need three samples: a grid of 3 rows (or columns) of noise of
    4 grey levels on a lamp's slope reads about 4 (not 0, "no estimate")."""
    rng = np.random.default_rng(1)
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    samples = 100.0 + 3.0 * cols + 2.0 * rows + rng.normal(0.0, 4.0, shape)
    assert _curvature_sigma(samples) == pytest.approx(4.0, rel=0.25)
    assert _curvature_sigma(samples[:2, :2]) == 0.0


def test_curvature_noise_on_integer_levels_of_a_curved_light() -> None:
    """Integer levels of noise 0.3 (its spread once rounded 0.42) on a light curved by 4 grey levels
    a sample squared (second differences of 4 along rows and columns): most second
    differences are 4 exactly, their median absolute deviation 0, and the spread of those
    within a few levels of their median reads the noise (0.29 here), not 0."""
    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:40, 0:60]
    samples = np.rint(2.0 * cols * cols + 2.0 * rows * rows + rng.normal(0.0, 0.3, (40, 60)))
    assert 0.2 <= _curvature_sigma(samples) <= 0.45


def test_neighbour_noise_is_blind_to_a_lamps_slope() -> None:
    """Neighbour differences on a steep lamp (10 grey levels a sample along rows and
    down columns) with noise of 2: the noise read is 2, the slope taken out by the
    differences' median."""
    rng = np.random.default_rng(2)
    rows, cols = np.mgrid[0:40, 0:60]
    samples = 10.0 * cols + 10.0 * rows + rng.normal(0.0, 2.0, (40, 60))
    assert _neighbour_sigma(samples) == pytest.approx(2.0, rel=0.15)
    # Integer levels of noise 0.5 (a spread of 0.58 once rounded): most differences are
    # the slope exactly, the median absolute deviation is 0, and the spread of those
    # within a few levels of the slope is the noise.
    rounded = np.rint(10.0 * cols + 10.0 * rows + rng.normal(0.0, 0.5, (40, 60)))
    assert _neighbour_sigma(rounded) == pytest.approx(math.sqrt(0.25 + 1 / 12), rel=0.15)


def test_the_sure_step_is_read_from_the_background_samples_alone() -> None:
    """The threshold's distance from the background's level (the median of the samples
    every ``SURE_GRID`` px outside the objects), at least ``floor``: with a single
    background sample it is that sample's; with none, infinite."""
    picture = np.full((16, 16), 50, np.uint8)
    picture[0, 0] = 200  # the one background sample, on the grid
    objects = np.ones((16, 16), bool)
    objects[0, 0] = False
    assert _sure_step(picture, objects, 120.0, 5.0) == pytest.approx(79.5)
    assert _sure_step(picture, np.ones((16, 16), bool), 120.0, 5.0) == math.inf


def test_a_background_fit_needs_four_samples_per_unknown() -> None:
    """The surface has six unknowns, fitted from 4 background samples each at least: a
    48 x 32 px picture sampled every 8 px has 24 samples; with a dark part between them
    all 24 are background and the light is fitted; one of them dark too (23), it is
    not."""
    from dualgrasp._image import _otsu
    from dualgrasp._scene._light import _fit_background

    img = np.rint(150.0 + np.arange(48)[None, :] + 0.5 * np.arange(32)[:, None])
    img = np.broadcast_to(img, (32, 48)).astype(np.uint8).copy()
    img[9:15, 9:23] = 40  # the part, off the sampled rows and columns
    assert _fit_background(img, None, _otsu(img)) is not None
    img[16, 16] = 40  # a sample of the part
    assert _fit_background(img, None, _otsu(img)) is None


@pytest.mark.parametrize(("height", "dtype"), [(160, np.uint8), (161, np.uint8), (160, np.uint16)])
def test_a_small_part_in_noise_stands_out_of_the_smoothed_picture(
    height: int, dtype: type[np.unsignedinteger]
) -> None:
    """A 14 x 14 px part 45 grey levels dark in noise of 8 (Otsu's threshold splits the
    noise): found in the smoothed picture, where it is; also when the picture's height
    leaves one row beyond the last sampled one (161 = 20 x 8 + 1), the background read
    on the fit's own grid; and in 16 bits (the levels times 257), the smoothed picture
    in 16 bits too."""
    rng = np.random.default_rng(0)
    img = np.clip(120 + rng.normal(0, 8, (height, 200)), 0, 255)
    img[70:84, 90:104] -= 45
    scale = 257 if dtype == np.uint16 else 1
    scene = find_parts(np.rint(img * scale).astype(dtype))
    assert scene.smoothed and scene.edges.dtype == dtype
    (part,) = scene.parts
    x, y, w, h = part.bbox
    assert abs(x - 90) <= 1 and abs(y - 70) <= 1 and abs(w - 14) <= 2 and abs(h - 14) <= 2
    assert part.center_of_mass == pytest.approx((96.5, 76.5), abs=1.0)


def test_the_local_background_is_the_median_of_a_local_window_px_square() -> None:
    """The local background under a pixel is the median of the ``LOCAL_WINDOW`` px
    square around it (33 steps of ``LOCAL_STEP`` px): a part 20 grey levels darker
    filling more than half of that square (24 x 24 steps: 576 of 1089) is the
    background's level there and is flattened away; one filling less (22 x 22: 484) is
    kept. (A square of 35 steps would keep both: 576 is less than half of 1225.)"""
    assert LOCAL_WINDOW // LOCAL_STEP == 33
    h, w = 640, 672  # not square; 40 x 42 steps
    for side, kept in [(22, True), (24, False)]:
        img = np.full((h, w), 200.0, np.float32)
        top, left = h // 2 - side * LOCAL_STEP // 2, w // 2 - side * LOCAL_STEP // 2
        img[top : top + side * LOCAL_STEP, left : left + side * LOCAL_STEP] = 180.0
        out = _local_flatten(img, 200.0, 255.0)
        assert out[h // 2, w // 2] == pytest.approx(180.0 if kept else 200.0, abs=0.5), side
        assert out[5, 5] == pytest.approx(200.0, abs=0.5)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_background_tolerance_is_flat_clip_deviations_of_its_noise(seed: int) -> None:
    """A table with noise of 4 grey levels under a dark part: the background model's
    tolerance is ``FLAT_CLIP`` (3) robust deviations of the noise, about 12 grey levels
    (the robust deviation of 8-bit samples reads 3.7 to 4)."""
    rng = np.random.default_rng(seed)
    img = np.clip(150 + rng.normal(0, 4, (H, W)), 0, 255).astype(np.uint8)
    img[30:60, 50:100] = 30
    model = _background_residual(img, True)
    assert model is not None
    assert model[2] == pytest.approx(FLAT_CLIP * 4.0, rel=0.1)


def test_two_populations_take_the_borders_class_for_the_background_unless_told() -> None:
    """Otsu's split of a light table's samples (grey 200) with a dark part (60) in the
    middle: with ``invert=None`` the background is the border's class, the bright one
    (levels 200 and 60, dark parts); told ``invert=False`` (bright parts), the dark one;
    ``invert=True``, the bright one again."""
    samples = np.full((40, 60), 200, np.uint8)
    samples[15:25, 25:35] = 60
    assert _two_populations(samples, 1.0, None) == (200.0, 60.0, True)
    assert _two_populations(samples, 1.0, False) == (60.0, 200.0, False)
    assert _two_populations(samples, 1.0, True) == (200.0, 60.0, True)


def test_the_local_background_of_a_picture_narrower_than_a_step_is_its_median() -> None:
    """A work area 12 px wide and 40 high (less than ``LOCAL_STEP`` across) is shrunk to
    one column, not none: its local background is about the picture's level (within the
    2 grey levels its dark part moves the two shrunk pixels' average), flattened to
    ``base`` 150, and the part (20 grey levels darker) is kept."""
    img = np.full((40, 12), 150.0, np.float32)
    img[15:20, 4:8] = 130.0
    out = _local_flatten(img, 150.0, 255.0)
    assert out.shape == (40, 12)
    assert abs(float(out[2, 2]) - 150.0) <= 2.0
    assert float(out[2, 2]) - float(out[17, 6]) == pytest.approx(20.0, abs=1.0)


def test_the_surface_over_a_picture_is_the_surface_at_each_pixel_bit_for_bit() -> None:
    """``_surface_over`` (the background surface over a whole work area) gives, rounded
    to float32, exactly what ``_surface_at`` gives pixel by pixel: the carriers and the
    surround rule read the same surface, and no pixel at its tolerance flips."""
    from dualgrasp._scene._light import _surface_at, _surface_over

    rng = np.random.default_rng(3)
    for h, w in ((1, 1), (1, 300), (257, 3), (130, 171)):
        coef = rng.normal(0.0, 50.0, 6) + np.array([128.0, 0, 0, 0, 0, 0])
        size = np.array([h + 5.0, w + 2.0])  # fitted on a larger picture: size is its own
        rows, cols = np.mgrid[:h, :w]
        each = _surface_at(coef, size, rows.ravel(), cols.ravel()).reshape(h, w)
        assert np.array_equal(_surface_over(coef, size, (h, w)), each.astype(np.float32))
