"""Stage 1c: the boundary in the part's own plane (after the sub-pixel stage, before normals).

Under perspective the picture of a part is not the part: angles and lengths change and
the picture's centroid is not the centre of mass. With a :class:`Calibration` the
boundary is mapped into the plane the part lies on before anything is fitted, so the
normals, the torques, the centre of mass and the search are those of the true shape.

The stages after this one do not know whether they work in px or mm. They work in
*planning units*: the plane, scaled so that one unit is the mean footprint of one pixel
on it (``scale`` mm, the square root of the ratio of the part's areas in the plane and
in the picture). The constants that describe the picture rather than the part (the
staircase residual of a pixel chain, the few px over which anti-aliasing rounds a
corner, the 2 px floor of the contact regions: ``docs/robust.md``) so keep their meaning,
the boundary keeps its number of points and its spacing of about one step per pixel, and
with ``mm_per_px`` alone the planner sees exactly the pixel boundary. Every length given
or reported is in mm; the conversion happens here and only here
(:meth:`PlaneFrame.params_in_plane`, :func:`result_in_picture`). See
``docs/conventions.md``, "Frames and units".
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ._arrays import roll
from ._boundary import segment_lengths
from ._calibration import MAX_MM_PER_PX, MIN_MM_PER_PX, Calibration
from ._errors import InvalidParameterError
from ._subpixel import _resample

# PlaneFrame and LENGTH_PARAMETERS live with the result types, which hold a PlaneFrame.
from ._types import (
    LENGTH_PARAMETERS,
    Boundary,
    Contact,
    ContactRegion,
    GraspParams,
    GraspResult,
    PlaneFrame,
)

__all__ = ["LENGTH_PARAMETERS", "PlaneFrame", "boundary_to_plane", "result_in_picture"]

FloatArray = NDArray[np.float64]

#: Holes are taken into account when the part's area falls short of its outline's by more
#: than this share (less is the difference between a pixel count and a sub-pixel outline).
HOLE_SHARE = 0.01
#: Step (planning units) of the finite difference that maps a normal back to the picture.
_DIRECTION_STEP = 1e-3


def boundary_to_plane(
    boundary: Boundary,
    calibration: Calibration,
    *,
    center_of_mass_given: bool = False,
) -> tuple[Boundary, PlaneFrame]:
    """The boundary in the part's plane, in planning units, and the frame to map back.

    Parameters
    ----------
    boundary : Boundary
        In picture pixels, after the sub-pixel stage (``docs/robust.md``).
    calibration : Calibration
        How the camera sees the part's plane.
    center_of_mass_given : bool
        ``boundary.center_of_mass`` is the caller's override (a point seen in the picture,
        mapped as such) rather than the part's centroid.

    Returns
    -------
    boundary : Boundary
        In planning units (module docstring): the mapped points, resampled evenly along
        the arc length to the same number of points when the mapping is not a scale
        (perspective spreads the pixels of the far side apart), reversed if the mapping
        mirrors the picture (the object stays on the right); the centre of mass of the
        plate in the plane; its area.
    frame : PlaneFrame

    Raises
    ------
    InvalidParameterError
        The homography sends the boundary across the horizon of the plane.

    Notes
    -----
    The centre of mass is the area centroid of the mapped polygon, the true shape's,
    not the image of the picture's centroid. A part with holes (its area, from the pixel
    moments, more than ``HOLE_SHARE`` short of its outline's) has them removed as one lump
    of their total area at their centroid (both known from the moments), mapped with the
    local area scale there: exact for one hole to first order in its size (0.05 mm for a
    24 mm hole in the L plate of the tests, which moves the centre by 3 mm). Below that
    share, the picture's offset from the outline's centroid is mapped through the
    Jacobian. An override is a point seen in the picture and is mapped as a point.
    """
    px = np.asarray(boundary.points, dtype=np.float64)
    com_px = np.asarray(boundary.center_of_mass, dtype=np.float64)
    if calibration.mm_per_px is not None and calibration.camera_matrix is None:
        s = calibration.mm_per_px
        mm = Boundary(
            points=px * s,
            center_of_mass=com_px * s,
            area=boundary.area * s * s,
            orientation_reversed=boundary.orientation_reversed,
            image_shape=boundary.image_shape,
        )
        return boundary, PlaneFrame(calibration, s, mm, exact_scale=True)

    mapped = calibration.to_plane(px)
    area_px, centroid_px = _area_centroid(px)
    area_mm, centroid_mm = _area_centroid(mapped)
    if not (np.isfinite(area_mm) and abs(area_mm) > 0 and area_px > 0):
        raise InvalidParameterError("calibration maps the part onto a degenerate shape")
    flags = getattr(boundary, "on_frame", None)
    if area_mm < 0:  # the mapping mirrors the picture: keep the object on the right
        mapped = mapped[::-1].copy()
        area_mm = -area_mm
        flags = None if flags is None else np.asarray(flags)[::-1].copy()
    holes_px = area_px - boundary.area
    if holes_px > HOLE_SHARE * area_px:
        # Holes: the outline's region less one lump of the holes' area at their centroid
        # (both from the picture's moments), mapped with the local area scale there.
        at = (area_px * centroid_px - boundary.area * com_px) / holes_px
        jac = _jacobian(calibration, at)
        holes_mm = holes_px * abs(float(np.linalg.det(jac)))
        lump = calibration.to_plane(at[None])[0]
        com_mm = (area_mm * centroid_mm - holes_mm * lump) / (area_mm - holes_mm)
        area_mm -= holes_mm
    else:
        # No hole (a sub-pixel boundary's area differs from the pixel count by a little):
        # the picture's offset from the outline's centroid, mapped to first order.
        com_mm = centroid_mm + _jacobian(calibration, centroid_px) @ (com_px - centroid_px)
        area_mm *= boundary.area / area_px
    if center_of_mass_given:
        com_mm = calibration.to_plane(com_px[None])[0]
    scale = float(np.sqrt(area_mm / boundary.area))
    if not MIN_MM_PER_PX <= scale <= MAX_MM_PER_PX:
        raise InvalidParameterError(
            f"calibration: a pixel covers {scale:.3g} mm of the part; a camera's pixels cover "
            f"{MIN_MM_PER_PX:g} to {MAX_MM_PER_PX:g} mm (is the homography in mm?)"
        )
    m = px.shape[0]
    even = _resample(mapped, m)
    out = Boundary(
        points=np.ascontiguousarray(even, dtype=np.float64),
        center_of_mass=np.asarray(com_mm, dtype=np.float64),
        area=float(area_mm),
        orientation_reversed=boundary.orientation_reversed,
        image_shape=boundary.image_shape,
    )
    if flags is not None:
        out = replace(out, on_frame=_carry_flags(mapped, even, np.asarray(flags, bool)))
    frame = PlaneFrame(calibration, scale, out)
    planned = Boundary(
        points=out.points / scale,
        center_of_mass=out.center_of_mass / scale,
        area=out.area / scale**2,
        orientation_reversed=out.orientation_reversed,
        image_shape=out.image_shape,
    )
    if flags is not None:
        planned = replace(planned, on_frame=out.on_frame)
    return planned, frame


def result_in_picture(
    result: GraspResult, frame: PlaneFrame, user_params: GraspParams
) -> GraspResult:
    """A result planned in planning units, with pixel fields in the picture and mm ones.

    Parameters
    ----------
    result : GraspResult
        As the stages left it, in planning units.
    frame : PlaneFrame
        From :func:`boundary_to_plane`.
    user_params : GraspParams
        The parameters as given (lengths in mm), before :meth:`PlaneFrame.params_in_plane`.

    Returns
    -------
    GraspResult
        ``boundary`` (px): the planned boundary mapped back to the picture point by point
        (so ``index`` fields keep their meaning); ``center_of_mass`` (px): the plane's,
        mapped back; each contact's ``point`` and ``normal`` in the picture (the normal is
        the direction the finger pushes, as seen in the picture) and ``world_point``,
        ``world_normal`` in the plane (mm, unit); ``dual`` (1/mm), ``candidates`` and
        ``quality.torque_scale`` (mm); ``params`` with lengths in mm; ``plane`` the frame.
    """
    s = frame.scale
    planned = result.boundary
    to_px = frame.to_picture
    px_points = to_px(planned.points)
    com_px = to_px(planned.center_of_mass[None])[0]

    def in_picture(c: Contact) -> Contact:
        p = planned.points[c.index]
        n = result.normals.normals[c.index]
        if frame.exact_scale:  # a scale keeps directions
            d = n
        else:
            ends = to_px(np.array([p, p + _DIRECTION_STEP * n]))
            d = ends[1] - ends[0]
            d = d / max(float(np.hypot(d[0], d[1])), 1e-300)
        return Contact(
            index=c.index,
            point=(float(px_points[c.index, 0]), float(px_points[c.index, 1])),
            normal=(float(d[0]) + 0.0, float(d[1]) + 0.0),
            dual=(c.dual[0] / s, c.dual[1] / s),
            sign=c.sign,
            world_point=(
                float(frame.boundary.points[c.index, 0]),
                float(frame.boundary.points[c.index, 1]),
            ),
            world_normal=(float(n[0]), float(n[1])),
            region=_region_in_picture(c.region, px_points, s),
        )

    contacts = [in_picture(c) for c in result.contacts]
    # Next best grasps, mapped as the grasp is
    alternatives = tuple(
        replace(
            a,
            contacts=tuple(in_picture(c) for c in a.contacts),
            quality=replace(a.quality, torque_scale=a.quality.torque_scale * s),
        )
        for a in result.alternatives
    )
    cands = result.candidates
    candidates = replace(
        cands,
        torque=cands.torque * s,
        dual=cands.dual / s,
        d=cands.d / s,
        torque_scale=cands.torque_scale * s,
    )
    picture = replace(
        planned,
        points=px_points,
        center_of_mass=com_px,
        area=frame.boundary.area / s**2,
    )
    params = _params_in_mm(result.params, user_params, s)
    return replace(
        result,
        contacts=tuple(contacts),
        center_of_mass=(float(com_px[0]), float(com_px[1])),
        # Every figure but the torque scale is dimensionless or, the noise, in pixel
        # footprints (the planning units).
        quality=replace(result.quality, torque_scale=result.quality.torque_scale * s),
        candidates=candidates,
        boundary=picture,
        params=params,
        plane=frame,
        alternatives=alternatives,
    )


def _params_in_mm(planned: GraspParams, given: GraspParams, s: float) -> GraspParams:
    """The effective parameters with their lengths in mm: the caller's own values as
    given, the ones a profile filled in converted (rounded to 1e-4 mm)."""
    values = {}
    for name in LENGTH_PARAMETERS:
        mine = getattr(given, name)
        theirs = getattr(planned, name)
        values[name] = mine if mine is not None or theirs is None else round(theirs * s, 4)
    if planned.contact_tolerance and values["finger_width"] is not None:
        # The regions planned are at least a fingertip wide: a smaller tolerance given is
        # reported as the width, as in px (the planner raised it), and the profile's not
        # less by a rounding.
        values["contact_tolerance"] = max(values["contact_tolerance"], values["finger_width"])
    return replace(planned, calibration=given.calibration, keep_out=given.keep_out, **values)


def _region_in_picture(
    region: ContactRegion | None, px_points: FloatArray, s: float
) -> ContactRegion | None:
    """A contact region planned in planning units: arcs in mm, end points in px."""
    if region is None:
        return None
    a, b = region.start_index, region.end_index
    return replace(
        region,
        start=region.start * s,
        end=region.end * s,
        length=region.length * s,
        start_point=(float(px_points[a, 0]), float(px_points[a, 1])),
        end_point=(float(px_points[b, 0]), float(px_points[b, 1])),
    )


def _area_centroid(p: FloatArray) -> tuple[float, FloatArray]:
    """Signed shoelace area (positive with the object on the right) and area centroid."""
    o = p.mean(axis=0)
    q = p - o
    x, y = q[:, 0], q[:, 1]
    xn, yn = roll(x, -1), roll(y, -1)
    cross = x * yn - xn * y
    a = 0.5 * float(cross.sum())
    if a == 0:
        return 0.0, o
    cx = float(((x + xn) * cross).sum()) / (6.0 * a)
    cy = float(((y + yn) * cross).sum()) / (6.0 * a)
    return a, o + np.array([cx, cy])


def _jacobian(calibration: Calibration, at: FloatArray) -> FloatArray:
    """2 x 2 derivative of the pixel-to-plane mapping at ``at`` (central differences)."""
    h = 0.5
    dx, dy = np.array([h, 0.0]), np.array([0.0, h])
    probe = np.array([at + dx, at - dx, at + dy, at - dy])
    q = calibration.to_plane(probe)
    return np.column_stack(((q[0] - q[1]) / (2 * h), (q[2] - q[3]) / (2 * h)))


def _carry_flags(src: FloatArray, dst: FloatArray, flags: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Per-point flags of ``src`` carried to the resampled ``dst`` (the nearer source
    point of the segment each resampled point lies on)."""
    seg = segment_lengths(src)
    cum = np.concatenate(((0.0,), np.cumsum(seg)))
    at = np.arange(dst.shape[0]) * (cum[-1] / dst.shape[0])
    i = np.clip(np.searchsorted(cum, at, side="right") - 1, 0, src.shape[0] - 1)
    nearer_next = (at - cum[i]) > 0.5 * seg[i]
    j = np.where(nearer_next, (i + 1) % src.shape[0], i)
    return np.asarray(flags[j], dtype=np.bool_)
