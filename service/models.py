"""Pydantic models of the wire format: the OpenAPI schema and the tests' strict check.

Responses are serialised by :mod:`service.jobs` (in the workers, deterministically);
these models describe that output and must agree with it, which the tests verify by
validating real responses with ``extra="forbid"``. Coordinates and units: see
``docs/conventions.md``.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, Literal, get_type_hints

from pydantic import BaseModel, ConfigDict, Field, create_model

from dualgrasp import Quality, SearchStats
from dualgrasp._types import ReasonCode

from .params import grasp_params_fields, numpydoc_section

__all__ = [
    "AlternativeModel",
    "BoundaryRequest",
    "ContactModel",
    "DualPointModel",
    "GraspParamsModel",
    "GraspResponse",
    "Health",
    "PartEntryModel",
    "PartModel",
    "Problem",
    "QualityModel",
    "Ready",
    "RegionModel",
    "SearchModel",
    "WorldContactModel",
]

Point = tuple[float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class WorldContactModel(_Strict):
    """A contact in the part's plane (with a calibration)."""

    point: Point = Field(description="Contact point [X, Y] in the plane (mm).")
    normal: Point = Field(description="Unit inward normal [nx, ny] in the plane.")


class RegionModel(_Strict):
    """A contact's independent region: any four points, one in each of the
    four regions, are in force closure with epsilon at least `params.min_quality`."""

    start: float = Field(
        description="Arc position of its first point along the boundary from point 0 "
        "(px; mm with a calibration, as `units` says)."
    )
    end: float = Field(description="Arc position of its last point (px or mm).")
    length: float = Field(
        ge=0, description="Arc length from start to end along the boundary (px or mm)."
    )
    start_index: int = Field(ge=0, description="Boundary index of its first point.")
    end_index: int = Field(
        ge=0, description="Boundary index of its last point (below start_index through 0)."
    )
    start_point: Point = Field(description="Its first point [x, y] (px).")
    end_point: Point = Field(description="Its last point [x, y] (px).")


class ContactModel(_Strict):
    """One finger: where it touches and how it pushes."""

    index: int = Field(description="Index of the contact in the boundary.")
    point: Point = Field(description="Contact point [x, y] (px, image coordinates).")
    normal: Point = Field(
        description="Unit inward normal [nx, ny]: the finger's push (as seen in the picture; "
        "see `world.normal` for the plane's)."
    )
    dual: Point = Field(
        description="Dual point [u, v] of the force (1/px; 1/mm with a calibration, "
        "computed in the part's plane)."
    )
    sign: Literal[-1, 1] = Field(description="Sign of the torque about the centre of mass.")
    world: WorldContactModel | None = Field(
        default=None,
        description="With a calibration: the contact and its normal in the part's plane (mm).",
    )
    region: RegionModel | None = Field(
        default=None,
        description="The contact's independent region: the stretch of boundary its finger "
        "may land anywhere on.",
    )


def dataclass_model(
    cls: type, name: str, doc: str, descriptions: dict[str, str]
) -> type[BaseModel]:
    """A strict model with the fields of a library dataclass, so that a field added there
    is part of the schema at once. Descriptions: the dataclass's numpydoc ``Attributes``,
    else ``descriptions``."""
    hints = get_type_hints(cls)
    documented = numpydoc_section(cls.__doc__ or "", "Attributes")
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else ...
        text = documented.get(f.name) or descriptions.get(f.name)
        fields[f.name] = (hints[f.name], Field(default, description=text))
    return create_model(name, __config__=ConfigDict(extra="forbid"), __doc__=doc, **fields)


QualityModel = dataclass_model(
    Quality,
    "QualityModel",
    "Ferrari-Canny quality of the grasp.",
    {
        "epsilon": "Radius of the largest origin-centred ball in the convex hull of the four "
        "wrenches (dimensionless); 0 when no grasp.",
        "torque_scale": "rho: the largest distance from the centre of mass to the boundary (px).",
    },
)

SearchModel = dataclass_model(
    SearchStats,
    "SearchModel",
    "The counts the paper reports, plus the sizes of the problem.",
    {
        "tested": "Candidates examined (the prefix of the search order).",
        "tested_positive": "Of them, with a positive torque sign.",
        "tested_negative": "Of them, with a negative torque sign.",
        "candidates": "Boundary points whose tangent fit passed the threshold.",
        "boundary_points": "Points of the boundary.",
    },
)


class DualPointModel(_Strict):
    """One candidate in the dual force space."""

    index: int = Field(description="Boundary index.")
    point: Point = Field(description="Boundary point [x, y] (px).")
    dual: Point = Field(description="Dual point [u, v] (1/px).")
    sign: Literal[-1, 1] = Field(description="Torque sign.")


def _params_model() -> type[BaseModel]:
    fields: dict[str, Any] = {
        name: (typ, Field(description=doc or None))
        for name, typ, _default, doc in grasp_params_fields()
    }
    return create_model(
        "GraspParamsModel",
        __config__=ConfigDict(extra="forbid"),
        __doc__="The effective planner parameters (defaults filled in).",
        **fields,
    )


GraspParamsModel = _params_model()


class PartModel(_Strict):
    """One part of the picture (a connected region of the segmentation)."""

    id: int = Field(description="Position among the parts: top to bottom, then left to right.")
    bbox: tuple[int, int, int, int] = Field(description="Bounding box [x, y, w, h] (px).")
    area: int = Field(description="Pixel count (px^2), holes excluded.")
    center_of_mass: Point = Field(
        description="Centre of the part's pixels [x, y] (px); of the visible region only when cut."
    )
    touches_border: bool = Field(description="The frame (or the work area's edge) cuts the part.")
    cut_edges: list[Literal["left", "top", "right", "bottom"]] = Field(
        description="The edges that cut it; empty when it is fully in view."
    )
    note: str | None = Field(description="For a cut part, what that means for its grasp.")
    not_a_part: str | None = Field(
        default=None,
        description="Why this region of the segmentation is no part (what failed); null for "
        "a part. Such a region is listed, never planned (reason_code `not_a_part`).",
    )
    edge_share: float | None = Field(
        default=None,
        description="Share (0 to 1) of the region's outline on an edge of the picture it was "
        "segmented in (a given mask's own); null when not measured (its outline all on the "
        "frame).",
    )
    edge_contrast: float | None = Field(
        default=None,
        description="The step across the region's outline in units of the picture's noise "
        "(its standard deviation); null when not measured or the picture has no noise.",
    )


class PartEntryModel(PartModel):
    """A part of ``objects``; with ``objects=all`` also its own grasp (top-level shapes)."""

    found: bool | None = Field(default=None, description="With objects=all: a grasp was found.")
    condition: Literal["polygon", "cross"] | None = Field(default=None)
    contacts: list[ContactModel] | None = Field(default=None)
    planned_center_of_mass: Point | None = Field(
        default=None,
        description="With objects=all: the centre of mass [x, y] (px) this part's grasp was "
        "planned about, as the top-level `center_of_mass` is the planned part's (with a "
        "calibration the plane's centre of mass mapped back: under perspective several px "
        "from `center_of_mass`, the mean of the part's pixels).",
    )
    center_of_mass_world: Point | None = Field(
        default=None,
        description="With objects=all and a calibration: this part's centre of mass [X, Y] "
        "in the part's plane (mm); null otherwise.",
    )
    frame: Literal["image", "world"] | None = Field(
        default=None, description="With objects=all: as the top-level `frame`."
    )
    units: Literal["px", "mm"] | None = Field(
        default=None, description="With objects=all: as the top-level `units`."
    )
    quality: QualityModel | None = Field(default=None)  # type: ignore[valid-type]
    search: SearchModel | None = Field(default=None)  # type: ignore[valid-type]
    reason: str | None = Field(default=None)
    reason_code: ReasonCode | None = Field(default=None)


# Next best grasps
class AlternativeModel(_Strict):
    """A next best grasp (``alternatives``): the same fields as the answer's own grasp."""

    condition: Literal["polygon", "cross"] = Field(
        description="Which condition of paper section 2.2 the group satisfies."
    )
    contacts: list[ContactModel] = Field(description="Four contacts.")
    quality: QualityModel  # type: ignore[valid-type]


class GraspResponse(_Strict):
    """The planner's answer. ``found: false`` is an answer too, with ``contacts: []``."""

    found: bool = Field(description="Four contacts in force closure were found.")
    condition: Literal["polygon", "cross"] | None = Field(
        description="Which condition of paper section 2.2 the group satisfies; null if none."
    )
    reason: str | None = Field(description="Why no grasp was found; null when found.")
    reason_code: ReasonCode | None = Field(
        description="Stable code of `reason` (docs/scenes.md, Reason codes); null when found."
    )
    contacts: list[ContactModel] = Field(description="Four contacts, or none.")
    center_of_mass: Point = Field(description="Centre of mass [x, y] used (px).")
    center_of_mass_world: Point | None = Field(
        default=None,
        description="With a calibration: the centre of mass [X, Y] in the part's plane (mm), "
        "the area centroid of the part's true shape; null otherwise.",
    )
    frame: Literal["image", "world"] = Field(
        default="image",
        description="`world` when a calibration was given (the grasp was planned in the "
        "part's plane), else `image`.",
    )
    units: Literal["px", "mm"] = Field(
        default="px",
        description="Unit of the lengths among `params`, of `quality.torque_scale` and of "
        "the `world` fields (the inverse for `dual`): `mm` with a calibration.",
    )
    orientation_reversed: bool = Field(
        description="The given boundary ran the other way and was reversed (see conventions)."
    )
    quality: QualityModel  # type: ignore[valid-type]
    search: SearchModel  # type: ignore[valid-type]
    params: GraspParamsModel  # type: ignore[valid-type]
    timings_ms: dict[str, float] = Field(
        description="Wall time of each library stage and their `total` (ms). The only "
        "member that varies between identical requests."
    )
    object: PartModel | None = Field(
        description="The planned part; null for a boundary given as points."
    )
    objects: list[PartEntryModel] = Field(
        description="Every part of the picture in id order (at most max_objects); with "
        "objects=all each with its own grasp. Empty for a boundary given as points."
    )
    objects_truncated: bool = Field(
        description="The picture has more parts than max_objects; the first ones are listed."
    )
    exif_orientation: int | None = Field(
        default=None,
        ge=1,
        le=8,
        description="The EXIF orientation applied to the picture on decoding (1: as stored; "
        "a phone JPEG's tag, as every viewer applies it): every coordinate is the displayed "
        "picture's. Null for a boundary given as points.",
    )
    # The next best grasps.
    alternatives: list[AlternativeModel] | None = Field(
        default=None,
        description="With alternatives=K (1-8): up to K next best grasps, best first, each "
        "differing from the grasp and from those before it by at least one contact farther "
        "than the contact tolerance, each meeting all the grasp meets. Absent otherwise.",
    )
    dual_points: list[DualPointModel] | None = Field(
        default=None,
        description="Every candidate in search order; present only with include_dual_points=true.",
    )


#: A keep-out zone's coordinate and extent (px or mm), as the library bounds them.
_Coord = Annotated[float, Field(ge=-1e7, le=1e7)]
_Extent = Annotated[float, Field(gt=0, le=1e7)]
_Rectangle = tuple[_Coord, _Coord, _Extent, _Extent]
_Polygon = Annotated[list[tuple[_Coord, _Coord]], Field(min_length=3, max_length=256)]


class BoundaryRequest(_Strict):
    """A boundary given as points (the ``application/json`` body)."""

    boundary: list[Point] = Field(
        description="Ordered [x, y] points (px) of a closed boundary, in either orientation "
        "(at least 3, e.g. a polygon's vertices, at most DUALGRASP_MAX_BOUNDARY_POINTS)."
    )
    center_of_mass: Point | None = Field(
        default=None,
        description="Override of the centre of mass (px); area centroid if omitted. More "
        "than the part's size outside the boundary's bounding box: 422 `invalid_parameter`.",
    )
    keep_out: list[_Rectangle | _Polygon] | None = Field(
        default=None,
        max_length=64,
        description="Keep-out zones, as the `keep_out` query parameter (px, mm with a "
        "calibration): rectangles [x, y, w, h] (w, h > 0) and simple polygons [[x, y], ...] "
        "of 3 to 256 vertices, at most 64; given here or in the query, not both.",
    )


class Problem(BaseModel):
    """An RFC 9457 problem document."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(description="URI naming the problem type: urn:dualgrasp:problem:<code>.")
    title: str = Field(description="The HTTP status phrase.")
    status: int = Field(description="The HTTP status code.")
    detail: str = Field(description="What went wrong with this request.")
    code: str = Field(description="Stable machine-readable code (table in docs/api.md, Errors).")
    instance: str | None = Field(default=None, description="The request path.")
    request_id: str | None = Field(default=None, description="Echo of X-Request-ID.")
    errors: list[dict[str, Any]] | None = Field(
        default=None, description="Per-parameter messages, for invalid_parameter."
    )


class Health(_Strict):
    """The process serves."""

    status: Literal["ok"]


class Ready(_Strict):
    """The worker pool can take work."""

    status: Literal["ready"]
    workers: int = Field(description="Live worker processes.")
    workers_configured: int = Field(description="DUALGRASP_WORKERS (as resolved).")
    degraded: bool = Field(
        description="Fewer workers are alive than configured (replacements are starting): "
        "still ready, with less capacity."
    )
    busy: int = Field(description="Workers computing a request.")
    waiting: int = Field(description="Requests waiting for a worker.")
    queue_size: int = Field(description="DUALGRASP_QUEUE_SIZE.")
    upload_bytes_held: int = Field(
        description="Request-body bytes held now (received, or waiting for their answer)."
    )
    upload_bytes_free: int = Field(
        description="DUALGRASP_MAX_INFLIGHT_BYTES minus the bytes held; below one "
        "DUALGRASP_MAX_BODY_BYTES the service is not ready (503 `not_ready`)."
    )
