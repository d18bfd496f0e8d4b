"""Issue 18: measurement, significance and the hand, each set by what it is.

- the normals' uncertainty model against the true normals of discs (every true normal
  passes through the centre);
- the probability of force closure by its definition, and its determinism;
- what the picture's own noise is (staircase, clean grey edge, sensor noise);
- the hand: no two contacts of a default grasp closer than the default separation.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import dualgrasp
from dualgrasp import PROFILE_DEFAULTS, GraspParams, plan_grasp_from_image
from dualgrasp._normals import _fit_adaptive_windows, _Outline
from dualgrasp._serialize import result_to_dict
from dualgrasp._significance import (
    CLOSURE_SAMPLES,
    MIN_CLOSURE_PROBABILITY,
    TILT_PER_NOISE,
    closure_probability,
    epsilon_lower_bound,
    look_elsewhere,
    normal_uncertainty,
)
from dualgrasp._subpixel import GREY_EDGE_NOISE, STAIRCASE_NOISE, picture_noise

from . import shapes
from .test_robust_profile import jpeg, png, render


def _disc(radius: int, kind: str) -> tuple[bytes, tuple[float, float]]:
    centre = (radius * 1.5 + 10.23, radius * 1.5 + 9.69)
    part = shapes.disc().transformed(0.0, 2 * radius, centre)
    img = part.render((int(3 * radius) + 20,) * 2, antialias=kind != "binary")
    return (jpeg(img) if kind == "jpeg" else png(img)), centre


@pytest.mark.parametrize("radius", [20, 40, 90, 250])
@pytest.mark.parametrize("kind", ["binary", "aa", "jpeg"])
def test_normal_uncertainty_is_the_true_normals_error(radius: int, kind: str) -> None:
    """The RMS angle between the fitted normals and the true ones (towards the centre)
    is what the model says of a window whose two ends the noise moves by sigma each,
    ``sqrt(2) sigma / L``, to within a factor of 2 either way; the planner's
    ``TILT_PER_NOISE`` (2) then bounds all but the smallest binary disc's."""
    data, centre = _disc(radius, kind)
    r = plan_grasp_from_image(data, GraspParams(min_quality=0.0))
    assert r.params.neighbors is not None
    outline = _Outline(r.boundary.points)
    normals, behind, ahead = _fit_adaptive_windows(outline, r.params.neighbors)
    assert np.array_equal(normals.normals, r.normals.normals)
    rel = r.boundary.points - np.array(centre)
    radial = -rel / np.linalg.norm(rel, axis=1, keepdims=True)
    n = normals.normals
    err = np.arctan2(radial[:, 0] * n[:, 1] - radial[:, 1] * n[:, 0], np.sum(radial * n, 1))
    actual = float(np.sqrt(np.mean(err**2)))
    length = (behind + ahead) * outline.spacing
    model = float(np.median(np.sqrt(2.0) * r.quality.noise_px / length))
    assert 0.5 * model <= actual <= 2.0 * model, (actual, model)
    if (kind, radius) != ("binary", 20):  # 1.9 times the model: its 8-step windows
        assert actual <= TILT_PER_NOISE / np.sqrt(2.0) * model * 1.3


def _square_grasp() -> tuple[np.ndarray, np.ndarray]:
    """Four fingers on a 20 px square about its centre, at the middle of half-edges."""
    pts = np.array([[5.0, -10.0], [-5.0, 10.0], [-10.0, 5.0], [10.0, -5.0]])
    nrm = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
    return pts, nrm


def test_closure_probability_by_its_definition() -> None:
    pts, nrm = _square_grasp()
    rho = 10 * np.sqrt(2)
    # Exact normals: a grasp in force closure always is, one that is not never is.
    assert closure_probability(pts, nrm, np.zeros(4), rho) == 1.0
    flat = np.array([[0.0, 1.0]] * 4)  # every finger pushes the same way
    assert closure_probability(pts, flat, np.full(4, 0.01), rho) == 0.0
    # A margin far above the spread survives it; the same grasp under a spread larger
    # than its margin (epsilon 1 / sqrt(12) = 0.29 of torque 5 / rho) does not always.
    assert closure_probability(pts, nrm, np.full(4, 0.02), rho) == 1.0
    assert closure_probability(pts, nrm, np.full(4, 1.0), rho) < MIN_CLOSURE_PROBABILITY
    # A disc's four contacts: torques of the order of the spread's.
    angle = np.array([0.3, 1.9, 3.4, 4.9])
    ring = np.column_stack((np.cos(angle), np.sin(angle))) * 50.0
    inward = -ring / 50.0
    tilt = np.array([0.004, -0.004, 0.004, -0.004])
    c, s = np.cos(tilt), np.sin(tilt)
    tilted = np.column_stack(
        (c * inward[:, 0] - s * inward[:, 1], s * inward[:, 0] + c * inward[:, 1])
    )
    assert closure_probability(ring, tilted, np.zeros(4), 50.0) in (0.0, 1.0)
    assert closure_probability(ring, tilted, np.full(4, 0.004), 50.0) < 0.9
    # Deterministic: seeded from the input.
    a = closure_probability(ring, tilted, np.full(4, 0.004), 50.0)
    assert a == closure_probability(ring, tilted, np.full(4, 0.004), 50.0)


def test_look_elsewhere_is_the_extreme_of_k_draws() -> None:
    """The largest of k standard normal draws: about sqrt(2 ln k) (within 25 % for the
    candidate counts of real parts)."""
    rng = np.random.default_rng(3)
    for k in (100, 1000, 3000):
        largest = np.abs(rng.standard_normal((400, k))).max(axis=1)
        assert 0.75 < look_elsewhere(k) / float(np.median(largest)) < 1.25
        # ... and by its definition, the Gaussian extreme-value bound itself.
        assert look_elsewhere(k) == pytest.approx(np.sqrt(2.0 * np.log(k)), rel=1e-12)


def _boundary_pixels(img: np.ndarray) -> np.ndarray:
    contours, _ = cv2.findContours((img > 127).astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)  # fmt: skip
    return np.asarray(max(contours, key=len)[:, 0, :], dtype=np.float64)


def test_the_picture_noise_is_the_pictures() -> None:
    part = shapes.ellipse(1.6).transformed(21.37, 200, (160.3, 159.7))
    binary = part.render((320, 320), antialias=False)
    clean = part.render((320, 320), antialias=True)
    pix = _boundary_pixels(binary)
    # (The crossings themselves are not needed for a binary picture: its staircase.)
    assert picture_noise(pix, pix, binary, 127.0) == STAIRCASE_NOISE
    # A clean grey edge: the crossing's own error, and the grey levels' rounding.
    r = plan_grasp_from_image(png(clean))
    q = r.boundary.points
    seen = picture_noise(_boundary_pixels(clean), q, clean, 127.0)
    assert GREY_EDGE_NOISE <= seen < 1.1 * GREY_EDGE_NOISE
    # Sensor noise adds, and more of it adds more.
    rng = np.random.default_rng(5)
    figures = []
    for sigma in (4.0, 12.0):
        noisy = np.clip(clean + rng.normal(0, sigma, clean.shape), 0, 255).astype(np.uint8)
        figures.append(picture_noise(_boundary_pixels(clean), q, noisy, 127.0))
    assert seen < figures[0] < figures[1]


def test_a_rough_binary_outline_is_shape_not_noise() -> None:
    """A star whose edges carry stable bumps of 0.6 px (a traced outline's detail) in a
    binary picture: its roughness is measured, but no more of it is noise than the
    pixel staircase explains, and it is grasped."""
    star = shapes.star().transformed(11.37, 360, (250.0, 250.0))
    outer = star.outer
    step = np.diff(outer, axis=0, append=outer[:1])
    normal = np.column_stack((-step[:, 1], step[:, 0]))
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    dense = []
    for i, p in enumerate(outer):
        q = outer[(i + 1) % len(outer)]
        for t in np.linspace(0, 1, 90, endpoint=False):
            along = p + t * (q - p)
            dense.append(along + 0.6 * np.sin(2 * np.pi * t * 9) * normal[i])
    mask = np.zeros((500, 500), np.uint8)
    cv2.fillPoly(mask, [np.round(np.array(dense) * 16).astype(np.int32)], 255, shift=4)
    r = plan_grasp_from_image(png(mask))
    assert r.found, r.reason
    assert dualgrasp.boundary_noise(r.boundary.points) > 2 * STAIRCASE_NOISE
    assert r.quality.noise_px == round(STAIRCASE_NOISE, 4)
    assert r.quality.closure_probability >= MIN_CLOSURE_PROBABILITY


def _closest(result: dualgrasp.GraspResult) -> float:
    pts = np.array([c.point for c in result.contacts])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    return float(d[np.triu_indices(4, 1)].min())


SEPARATION = float(PROFILE_DEFAULTS["robust"]["min_contact_distance"])  # type: ignore[arg-type]


@pytest.mark.parametrize("shape", shapes.generated_shapes(), ids=lambda s: s.name)
def test_no_two_default_contacts_closer_than_the_finger_separation(shape: shapes.Shape) -> None:
    assert float(PROFILE_DEFAULTS["robust"]["finger_width"]) <= SEPARATION  # type: ignore[arg-type]
    # (The 12-tooth gear at 60 px is not grasped: its teeth are 3.6 px high.)
    smallest = 128 if shape.name == "gear" else 60
    for size, angle, antialias in ((smallest, 7.37, False), (160, 52.37, True), (400, 0.37, True)):
        _, data = render(shape, angle, size, antialias)
        r = plan_grasp_from_image(data)
        assert r.found
        assert r.params.min_contact_distance == SEPARATION
        assert _closest(r) >= SEPARATION * (1 - 1e-9)


def test_the_operator_example_l_has_its_fingers_apart() -> None:
    """The L of the operator page (its two contacts were 8 px apart at a corner)."""
    corners = [[0, 0], [120, 0], [120, 40], [40, 40], [40, 160], [0, 160]]
    r = dualgrasp.plan_grasp_from_boundary(corners)
    # (Points exactly the separation apart, to the rounding of their coordinates, meet it.)
    assert r.found and _closest(r) >= SEPARATION * (1 - 1e-9)
    # A hand that asks for less gets less (the constraint is the hand's, not the code's).
    near = dualgrasp.plan_grasp_from_boundary(corners, GraspParams(min_contact_distance=0.0))
    assert near.found and near.params.min_contact_distance == 0.0


def test_the_same_picture_gives_the_same_answer_byte_for_byte() -> None:
    _, data = render(shapes.star(), 9.37, 200, True)
    disc, _ = _disc(40, "jpeg")
    for picture in (data, disc):
        a, b = plan_grasp_from_image(picture), plan_grasp_from_image(picture)
        da, db = result_to_dict(a), result_to_dict(b)
        da.pop("timings_ms"), db.pop("timings_ms")
        assert da == db
        assert a.quality.closure_probability == b.quality.closure_probability


def test_normal_uncertainty_is_set_by_the_window_length_in_px() -> None:
    """A tangent fitted over a window tilts by the noise over the window's length in px
    (steps times spacing): 10 steps of 2 px tilt as 20 of 1 px, half as much as 10 of
    1 px; a window of no step counts as one step; no noise, no tilt."""
    steps = np.array([10, 20, 0, 1])
    wide = normal_uncertainty(0.5, steps, 2.0)
    np.testing.assert_allclose(wide, normal_uncertainty(0.5, 2 * steps.clip(1), 1.0), rtol=1e-12)
    np.testing.assert_allclose(wide, 0.5 * normal_uncertainty(0.5, steps, 1.0), rtol=1e-12)
    assert wide[2] == wide[3]
    assert not normal_uncertainty(0.0, steps, 2.0).any()


@pytest.mark.parametrize("rho", [1.0, 10 * np.sqrt(2), 40.0])
def test_epsilon_lower_bound_without_uncertainty_is_the_grasps_epsilon(rho: float) -> None:
    """With exact normals every draw is the grasp itself: the bound is its epsilon, of the
    wrenches (n, (p x n) / rho) built here, in the torque units ``rho`` sets."""
    pts, nrm = _square_grasp()
    tau = pts[:, 0] * nrm[:, 1] - pts[:, 1] * nrm[:, 0]
    wrenches = np.column_stack((nrm, tau / rho))
    want = dualgrasp.ferrari_canny_epsilon(wrenches)
    assert want > 0
    assert epsilon_lower_bound(pts, nrm, np.zeros(4), rho) == pytest.approx(want, rel=1e-12)


def test_epsilon_lower_bound_is_the_5th_percentile_of_the_draws() -> None:
    """Under a spread of its normals the bound is the draws' lower 5 % quantile: at most
    5 % of the 256 draws (12.8) reach less, at least 5 % reach it or less."""
    from dualgrasp._closure import signed_epsilon
    from dualgrasp._significance import _draws

    pts, nrm = _square_grasp()
    rho = 10 * np.sqrt(2)
    sigma = np.full(4, 0.3)
    eps = signed_epsilon(_draws(pts, nrm, sigma, rho, CLOSURE_SAMPLES))
    assert np.all(np.isfinite(eps)) and np.ptp(eps) > 0.05  # the draws spread
    bound = epsilon_lower_bound(pts, nrm, sigma, rho)
    share = 0.05 * CLOSURE_SAMPLES
    assert np.count_nonzero(eps < bound) <= share <= np.count_nonzero(eps <= bound)
