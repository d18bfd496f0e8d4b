"""Stage 5b: is the grasp's closure the part's, or the picture's noise? (significance)

The normals of a picture are measured, not known: sensor noise, JPEG ringing and the pixel
staircase move the boundary's points by the boundary's noise ``sigma`` (px,
:func:`dualgrasp.boundary_noise`), and a fitted tangent tilts with them. A grasp is
*significant* when its force closure survives that uncertainty: its four normals are drawn
again, each turned by an angle from a normal distribution of its measured spread
(:func:`normal_uncertainty`), and the share of draws still in force closure is the
grasp's *probability of force closure* (Mahler et al. 2016, Dex-Net 1.0: "probability of
force closure" under sampled perturbations of the contacts; Weisz and Allen 2012: a
quality measure robust to the object's pose error; Kehoe et al. 2012: grasps under shape
uncertainty sampled from the sensed outline). A disc's "grasp" is the noise's: every true
normal passes through its centre, so drawn again, the torques' signs scatter and closure
holds in a fraction of the draws only.

The draws are seeded from the grasp's own wrenches (bytes of the input's numbers), so the
same request gives the same answer, byte for byte.
"""

from __future__ import annotations

import hashlib

import numpy as np
from numpy.typing import NDArray

from ._closure import signed_epsilon

__all__ = [
    "CLOSURE_SAMPLES",
    "MIN_CLOSURE_PROBABILITY",
    "TILT_PER_NOISE",
    "closure_probability",
    "epsilon_lower_bound",
    "look_elsewhere",
    "normal_uncertainty",
]

FloatArray = NDArray[np.float64]

#: A fitted tangent over a window of length ``L`` (px) whose two ends the noise moves by
#: ``sigma`` each, independently, tilts by ``sqrt(2) sigma / L`` radians; measured on
#: binary, anti-aliased and JPEG discs of radius 20-250 px (every true normal known: it
#: passes through the centre), the RMS error of the fitted normals is 0.8 to 1.7 times
#: that (``tests/test_significance.py``): 2 covers them.
TILT_PER_NOISE = 2.0
#: Draws of the four normals per grasp: the probability is then known to within about
#: 1.4 % (its standard error at 0.95).
CLOSURE_SAMPLES = 256
#: A grasp is the part's, not the noise's, when at least this share of the draws is in
#: force closure.
MIN_CLOSURE_PROBABILITY = 0.95


def normal_uncertainty(noise: float, window_steps: NDArray[np.intp], spacing: float) -> FloatArray:
    """Standard deviation (radians) of each fitted normal's direction.

    Parameters
    ----------
    noise : float
        The boundary's measured noise ``sigma`` (px).
    window_steps : (m,) intp array
        Length of each point's fit window, in steps.
    spacing : float
        Mean distance between consecutive points (px).

    Returns
    -------
    (m,) float64 array
        ``TILT_PER_NOISE * sigma / L``, ``L`` the window's length (px, at least one step).
    """
    length = np.maximum(np.asarray(window_steps, dtype=np.float64), 1.0) * spacing
    return np.asarray(TILT_PER_NOISE * max(noise, 0.0) / length, dtype=np.float64)


def look_elsewhere(candidates: int) -> float:
    """How many standard deviations the largest of ``candidates`` noise draws reaches.

    A search that picks four contacts among ``k`` candidates picks, on a part with no
    closure, the normals the noise tilted most: the largest of ``k`` independent normal
    draws is about ``sqrt(2 ln k)`` standard deviations out (the Gaussian extreme-value
    bound). Drawing the chosen normals with that many times their spread asks whether
    their closure exceeds what the noise makes of the best of ``k`` (at least 1).
    """
    return float(np.sqrt(2.0 * np.log(max(candidates, 3))))


def epsilon_lower_bound(
    points: FloatArray,
    normals: FloatArray,
    sigma: FloatArray,
    torque_scale: float,
    samples: int = CLOSURE_SAMPLES,
) -> float:
    """The epsilon the four contacts reach with 95 % confidence under their normals'
    uncertainty: the 5th percentile of the signed epsilon over draws of the normals,
    each turned by an angle from ``N(0, sigma_i^2)`` (Weisz and Allen 2012's robust
    quality, as a lower confidence bound); 0 or less outside force closure. Parameters
    as :func:`closure_probability`, seeded the same way."""
    w = _draws(points, normals, sigma, torque_scale, samples)
    eps = signed_epsilon(w)
    return float(np.quantile(np.where(np.isfinite(eps), eps, -np.inf), 0.05, method="lower"))


def closure_probability(
    points: FloatArray,
    normals: FloatArray,
    sigma: FloatArray,
    torque_scale: float,
    samples: int = CLOSURE_SAMPLES,
) -> float:
    """Share of draws of the four normals, each within its uncertainty, in force closure.

    Parameters
    ----------
    points : (4, 2) float64 array
        The contacts relative to the centre of mass (px).
    normals : (4, 2) float64 array
        Their unit inward normals.
    sigma : (4,) float64 array
        Standard deviation of each normal's direction (radians).
    torque_scale : float
        ``rho`` (px) of the wrenches (``docs/conventions.md``).
    samples : int
        Number of draws.

    Returns
    -------
    float
        In ``[0, 1]``; 1 when every ``sigma`` is 0 and the contacts are in force closure.
        Each draw turns normal ``i`` by an angle from ``N(0, sigma_i^2)`` and is in force
        closure when the four wrenches' signed epsilon
        (:func:`dualgrasp._closure.signed_epsilon`) is positive.
    """
    w = _draws(points, normals, sigma, torque_scale, samples)
    return float(np.count_nonzero(signed_epsilon(w) > 0)) / samples


def _draws(
    points: FloatArray, normals: FloatArray, sigma: FloatArray, torque_scale: float, samples: int
) -> FloatArray:
    """(samples, 4, 3) wrenches of the contacts with their normals drawn again, the
    generator seeded from the input's bytes."""
    p = np.asarray(points, dtype=np.float64).reshape(4, 2)
    n = np.asarray(normals, dtype=np.float64).reshape(4, 2)
    s = np.asarray(sigma, dtype=np.float64).reshape(4)
    seed = hashlib.sha256(b"".join(a.tobytes() for a in (p, n, s))).digest()
    rng = np.random.default_rng(int.from_bytes(seed[:8], "little"))
    turn = rng.standard_normal((samples, 4)) * s
    c, si = np.cos(turn), np.sin(turn)
    nx = c * n[:, 0] - si * n[:, 1]
    ny = si * n[:, 0] + c * n[:, 1]
    tau = p[:, 0] * ny - p[:, 1] * nx
    return np.stack((nx, ny, tau / torque_scale), axis=-1)
