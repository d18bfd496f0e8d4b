"""The cell's constraints applied to one boundary, for the planner.

What a cell controller knows that the picture does not, at the places of the pipeline
where each applies: keep-out zones take points away from the candidates before the
search (:mod:`dualgrasp._keepout`); the hand's reach is a pair constraint inside the
searches (:class:`dualgrasp.HandConstraints`); the chosen grasp gets its independent
contact regions after the quality stage (:mod:`dualgrasp._regions`), and ``min_region``
asks the search for a group whose regions are all long enough. When these constraints
are what leaves no grasp, :meth:`Cell.reason` says which.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ._boundary import arc_positions
from ._keepout import allowed_points
from ._quality import boundary_wrenches
from ._regions import RegionSpans, independent_regions
from ._types import (
    Boundary,
    Candidates,
    Contact,
    ContactRegion,
    GraspParams,
    Normals,
    ReasonCode,
    SearchOutcome,
)

__all__ = ["Cell", "with_regions"]

Group = tuple[int, int, int, int]
SearchFn = Callable[[Candidates, GraspParams], tuple[SearchOutcome, float, float]]


@dataclass
class Cell:
    """The cell's constraints on one boundary, in planning units.

    Attributes
    ----------
    boundary, normals : Boundary, Normals
    params : GraspParams
        Effective parameters (profile defaults filled in).
    floor : float
        ``min_quality``: the epsilon every tuple of the regions reaches.
    allowed : (m,) bool array or None
        Points clear of the keep-out zones; None without zones.
    eligible : (m,) bool array
        Points a finger of a region may land on: tangent fit passed, off the frame,
        allowed.
    """

    boundary: Boundary
    normals: Normals
    params: GraspParams
    floor: float
    allowed: NDArray[np.bool_] | None
    eligible: NDArray[np.bool_]
    _wrench: NDArray[np.float64] | None = None
    _wrench_scale: float = 0.0
    _spans: dict[tuple[float, ...], RegionSpans | None] | None = None
    rejected_regions: int = 0

    @classmethod
    def of(cls, boundary: Boundary, normals: Normals, params: GraspParams, floor: float) -> Cell:
        allowed = None
        assert params.finger_width is not None  # the profile's defaults are filled in
        if params.keep_out:
            allowed = allowed_points(boundary.points, params.keep_out, params.finger_width / 2)
        assert params.max_fit_error is not None
        eligible = normals.fit_error < params.max_fit_error
        if boundary.on_frame is not None:
            eligible &= ~boundary.on_frame
        if allowed is not None:
            eligible &= allowed
        return cls(boundary, normals, params, floor, allowed, eligible)

    # ------------------------------------------------------------------ keep-out

    def restrict(self, cands: Candidates) -> Candidates:
        """The candidates clear of the keep-out zones (all of them without zones)."""
        if self.allowed is None:
            return cands
        keep = np.flatnonzero(self.allowed[cands.index])
        if keep.size == len(cands):
            return cands
        return cands.subset(keep)

    def covered_share(self) -> float:
        """Share of the outline's points the zones (with the fingertip's clearance) take."""
        if self.allowed is None or self.allowed.size == 0:
            return 0.0
        return float(np.count_nonzero(~self.allowed)) / self.allowed.size

    # ------------------------------------------------------------------ regions

    def regions_of(self, index: NDArray[np.intp], torque_scale: float) -> RegionSpans | None:
        """Independent regions about four contacts (boundary indices), memoised."""
        key = (*(int(v) for v in index), float(torque_scale))
        if self._spans is None:
            self._spans = {}
        if key in self._spans:
            return self._spans[key]
        if self._wrench is None or self._wrench_scale != torque_scale:
            self._wrench = boundary_wrenches(self.boundary, self.normals, torque_scale)
            self._wrench_scale = torque_scale
        p = self.params
        # The profile's defaults are filled in before the cell is made.
        assert p.min_contact_distance is not None and p.finger_width is not None
        spans = independent_regions(
            self._wrench,
            self.boundary.points,
            self.eligible,
            np.asarray(index, dtype=np.intp),
            self.floor,
            min_distance=max(p.min_contact_distance, p.finger_width),
            max_span=p.max_span,
        )
        self._spans[key] = spans
        return spans

    def regions(self, cands: Candidates, group: Group | None) -> RegionSpans | None:
        """The chosen group's regions (positions into ``cands``)."""
        if group is None:
            return None
        return self.regions_of(cands.index[list(group)], cands.torque_scale)

    def accept(self, cands: Candidates) -> Callable[[Group], bool] | None:
        """With ``min_region``: the test that every region of a group is long enough."""
        need = self.params.min_region
        if not need:
            return None

        def long_enough(group: Group) -> bool:
            spans = self.regions(cands, group)
            ok = spans is not None and min(self.lengths(spans)) >= need
            if not ok:
                self.rejected_regions += 1
            return ok

        return long_enough

    def lengths(self, spans: RegionSpans) -> list[float]:
        arc, total = self._arcs()
        out = []
        for a, b in zip(spans.start, spans.end, strict=True):
            out.append(float((arc[b] - arc[a]) % total) if a != b else 0.0)
        return out

    def _arcs(self) -> tuple[NDArray[np.float64], float]:
        return arc_positions(self.boundary.points)

    # ------------------------------------------------------------------ reasons

    def reason(
        self, unzoned: Candidates, search: SearchFn, *, unit: str, scale: float
    ) -> tuple[ReasonCode, str] | None:
        """Which of the cell's constraints leaves no grasp, when one does; else None.

        The search is run again without the zones (the candidates before them), then
        without the reach: a grasp there that reaches the floor names the constraint.
        """
        p = self.params

        def holds(cands: Candidates, params: GraspParams) -> bool:
            outcome, region_eps, _ = search(cands, params)
            return outcome.group is not None and region_eps >= self.floor

        zoned = self.allowed is not None and not bool(np.all(self.allowed))
        share = 100.0 * self.covered_share()
        assert p.finger_width is not None
        zones = (
            f"the {len(p.keep_out)} keep-out zone{'s' if len(p.keep_out) > 1 else ''} (with "
            f"the fingertip's clearance of {p.finger_width / 2 * scale:g} {unit}) cover "
            f"{share:.1f} % of the outline"
        )
        span = "" if p.max_span is None else f"{p.max_span * scale:g} {unit}"
        if self.rejected_regions and holds(self.restrict(unzoned), p):
            # A grasp meets everything else (the search callback has no min_region test).
            return "regions_too_small", (
                f"no grasp found has an independent contact region of at least "
                f"min_region={p.min_region * scale:g} {unit} at every contact (any four "
                f"points, one per region, in force closure with epsilon >= {self.floor:g})"
            )
        if zoned and holds(unzoned, p):
            return "keep_out", f"{zones}, and no grasp is left on the rest of it"
        if p.max_span is not None and holds(self.restrict(unzoned), replace(p, max_span=None)):
            return "beyond_reach", (
                f"no grasp has its four contacts within max_span={span} of each other"
                + (f" outside the keep-out zones ({zones})" if zoned else "")
            )
        if zoned and p.max_span is not None and holds(unzoned, replace(p, max_span=None)):
            return "keep_out", (
                f"{zones}, and no grasp is left on the rest of it within max_span={span}"
            )
        return None


def with_regions(
    contacts: tuple[Contact, ...], spans: RegionSpans, boundary: Boundary
) -> tuple[Contact, ...]:
    """The contacts with their regions (arc positions in the boundary's units)."""
    arc, total = arc_positions(boundary.points)
    pts = boundary.points
    out = []
    for c, a, b in zip(contacts, spans.start, spans.end, strict=True):
        # The contacts come in the group's order; the spans in the same order.
        length = float((arc[b] - arc[a]) % total) if a != b else 0.0
        region = ContactRegion(
            start_index=int(a),
            end_index=int(b),
            start=float(arc[a]),
            end=float(arc[b]),
            length=length,
            start_point=(float(pts[a, 0]), float(pts[a, 1])),
            end_point=(float(pts[b, 0]), float(pts[b, 1])),
        )
        out.append(replace(c, region=region))
    return tuple(out)
