"""Why a result has no grasp: the ``reason_code`` and the text of a ``found: false`` result.

The planner (:mod:`dualgrasp._planner`) counts where the boundary points went and what the
search saw; this module turns those counts into a code and a text that say only what is
true of the part, with lengths in the unit of the answer (mm with a calibration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._scene import FRAME_MARGIN
from ._significance import CLOSURE_SAMPLES, MIN_CLOSURE_PROBABILITY
from ._types import PROFILE_DEFAULTS, Boundary, Candidates, GraspParams, Normals, ReasonCode

__all__ = ["Counts", "no_grasp_reason"]


@dataclass(frozen=True, slots=True)
class Counts:
    """Where the boundary points went, for a reason whose numbers are true."""

    boundary_points: int
    passed_fit: int  # fit error below the threshold
    region_removed: int  # then removed by the contact-region rule
    ruled: int  # candidates left by the rule
    retried: bool  # searched again without the rule
    cands: Candidates  # the candidates of the search that gave the answer
    noise: float
    on_frame: int = 0  # passed the fit but lie on the picture's frame (no surface)
    retry_candidates: int = 0  # candidates of the search again without the rule
    retry_group: bool = False  # that search found a group in force closure


# A part is measured round when half its normals' lines pass within a tenth of its radius
# rho of the centre of mass (the robust profile's floor: contacts whose torques |tau| /
# rho are below it give no grasp that reaches it) and 80 % within a quarter: a disc, a
# coin seen at a slant, an ellipse of axis ratio below about 1.15, but not a gear whose
# flanks (a third of its outline, pushing across the centre) give torque.
_ROUND_MEDIAN = float(PROFILE_DEFAULTS["robust"]["min_quality"])  # type: ignore[arg-type]
_ROUND_SHARE = 0.8
_ROUND_MAX_SHARE = 0.25


def _measured_round(boundary: Boundary, normals: Normals) -> tuple[bool, float]:
    """Whether the part is round, by its normals' lines and the centre of mass, and how
    far (px) half of them pass from it."""
    rel = boundary.points - boundary.center_of_mass
    n = normals.normals
    miss = np.abs(rel[:, 0] * n[:, 1] - rel[:, 1] * n[:, 0])  # |tau|: line to centre, px
    if miss.size == 0:
        return False, 0.0
    half, most = (float(v) for v in np.quantile(miss, [0.5, _ROUND_SHARE]))
    rho = float(np.sqrt(np.max(np.einsum("ij,ij->i", rel, rel))))
    return half <= _ROUND_MEDIAN * rho and most <= _ROUND_MAX_SHARE * rho, half


def _sparse(boundary: Boundary) -> bool:
    """Whether a boundary given as points is sparser than one point per pixel."""
    if boundary.image_shape is not None:
        return False
    steps = np.diff(boundary.points, axis=0, append=boundary.points[:1])
    return bool(np.median(np.hypot(steps[:, 0], steps[:, 1])) > 1.5)


def no_grasp_reason(
    counts: Counts,
    params: GraspParams,
    had_group: bool,
    epsilon: float,
    boundary: Boundary,
    normals: Normals,
    *,
    unit: str = "px",
    scale: float = 1.0,
    exhausted: bool = False,
    nominal: float = 0.0,
    significance: float = 1.0,
    normal_sigma_deg: float = 0.0,
) -> tuple[ReasonCode, str]:
    """The code and the text of a ``found: false`` result; lengths in ``unit``, the
    planning units times ``scale`` (mm with a calibration, ``dualgrasp._frame``).
    ``epsilon`` is the best group's region epsilon, ``nominal`` the best epsilon at exact
    contacts the search saw, ``significance`` the group's probability of force closure
    under its normals' uncertainty (``normal_sigma_deg``, the largest of the four)."""
    k = len(counts.cands)
    tolerance = (params.contact_tolerance or 0.0) * scale
    where = (
        f"{counts.boundary_points - counts.passed_fit} of the {counts.boundary_points} "
        f"boundary points have a tangent fit error of {params.max_fit_error:g} or more"
    )
    if counts.on_frame:
        where += f", {counts.on_frame} lie on the frame of the picture (no surface)"
    if counts.cands.at_infinity:
        where += f", {counts.cands.at_infinity} have a normal through the centre of mass"
    if counts.region_removed:
        where += (
            f", {counts.region_removed} more lie within {tolerance:.3g} {unit} of one "
            f"(contact-region rule); {counts.ruled} candidates remain"
        )
        if counts.retried:
            where += f", {counts.retry_candidates} when searched again without the rule"
    else:
        where += f"; {k} candidates remain"
    regions = (
        f" with each finger anywhere within {tolerance:.3g} {unit} of its contact"
        if tolerance
        else ""
    )
    if counts.ruled < 4 or k < 4:
        # The rule-free retry is a second chance for fine features, not the answer's
        # cause: too few candidates under the rule is what stopped the search.
        text = f"{where}: four are needed"
        if counts.region_removed and counts.ruled < 4:
            some = f"all but {counts.ruled} of" if counts.ruled else "all"
            text += (
                f"; the part's features are too small for its contact regions: {some} the "
                f"points that fit a tangent lie within {tolerance:.3g} {unit} of a corner"
            )
            if counts.retried and counts.retry_candidates >= 4:
                text += (
                    f", and without the rule the best group reaches epsilon {epsilon:.4g}"
                    f"{regions}, below min_quality={params.min_quality:g}"
                    if had_group and counts.retry_group
                    else ", and without the rule no four are in force closure"
                )
                if had_group and counts.retry_group and nominal >= (params.min_quality or 0.0):
                    text += (
                        f" (at exact contacts four points reach epsilon {nominal:.4g}: a "
                        "hand that places its fingers more precisely can pass a smaller "
                        "contact_tolerance)"
                    )
        if params.profile == "paper" and _sparse(boundary):
            text += (
                "; the paper profile takes the points as given, one per boundary pixel (a "
                "polygon's vertices alone fit no tangent): give every boundary pixel, or use "
                "the robust profile, which resamples a sparse boundary"
            )
        return "no_candidates", text
    if had_group:
        noise = (
            f", from a boundary noise of {counts.noise * scale:.3g} {unit}"
            if counts.noise > 0
            else ""
        )
        round_, reach = _measured_round(boundary, normals)
        is_round = (
            f": the part is round (half its normals pass within {reach * scale:.3g} {unit} "
            f"of the centre of mass, 80 % within a quarter of its radius), and a round part "
            "has no frictionless form closure, a nearly round one none with a margin"
        )
        rest = (
            f"outline away from the frame ({counts.on_frame} of its boundary points lie "
            f"within {FRAME_MARGIN:g} px of the frame of the picture, where an edge cannot "
            "be told from a cut) "
            if counts.on_frame
            else "part "
        )
        if significance < MIN_CLOSURE_PROBABILITY:
            # The closure is the picture's noise, not the part's (docs/robust.md,
            # "Significance"): whatever its epsilon, it is no grasp to rely on.
            text = (
                f"the best grasp found (epsilon {nominal:.4g} at its contacts) does not survive "
                f"the uncertainty of its normals: turned within it (up to "
                f"{normal_sigma_deg:.2g} degrees{noise}), {significance * 100:.1f} % of "
                f"{CLOSURE_SAMPLES} draws stay in force closure, below the "
                f"{MIN_CLOSURE_PROBABILITY * 100:.0f} % a grasp needs"
            )
            if round_:
                text += is_round
            else:
                text += (
                    f", so the {rest}shows no frictionless form closure the picture can vouch for"
                )
                if counts.on_frame:
                    text += "; a picture with the part further from the frame may"
            return "not_significant", f"{text} ({where})"
        text = (
            f"the best grasp found reaches epsilon {epsilon:.4g}{regions}, below the quality "
            f"floor min_quality={params.min_quality:g}"
        )
        if round_:
            text += is_round
        elif tolerance and nominal >= (params.min_quality or 0.0) > 0:
            # The grasp holds at its exact contacts: what it lacks is room for the
            # fingers, not evidence of closure (fine teeth narrower than the regions).
            text += (
                f": at exact contacts four points reach epsilon {nominal:.4g}, so the "
                "features a grasp would use are narrower than the contact regions; a "
                "hand that places its fingers more precisely can pass a smaller "
                "contact_tolerance"
            )
        else:
            text += f": no four contacts on the {rest}hold the part at that margin"
        if counts.on_frame and not round_:
            # Part of the outline is no surface (within FRAME_MARGIN of the frame: a cut,
            # or an edge that cannot be told from one): the missing side may be that one.
            text += "; a picture with the part further from the frame may"
        return "below_quality_floor", f"{text} ({where})"
    constraints = []
    if params.margin > 0:
        constraints.append(f"epsilon >= {params.margin:g}")
    if params.min_contact_distance:
        constraints.append(
            f"contacts at least {params.min_contact_distance * scale:g} {unit} apart"
        )
    if params.com_inside:
        constraints.append("the centre of mass inside the contacts")
    extra = f" with {', '.join(constraints)}" if constraints else ""
    if exhausted:
        # The Appendix scan's work bound (dualgrasp._search): no verdict on the rest.
        text = (
            f'the search stopped at its work bound (docs/robust.md, "Bounded work") '
            f"before it found four of the {k} candidate points in force closure{extra}; "
            "select=best searches a bounded subsample instead"
        )
        return "search_exhausted", f"{text} ({where})"
    text = f"no four of the {k} candidate points are in force closure{extra}"
    return "no_force_closure", f"{text} ({where})"
