"""One unit of CPU work, as it crosses the pipe to a worker process, and its execution.

A :class:`Job` carries the raw body and the parameters; :func:`run_job` (in the worker)
parses, plans and encodes, and returns a :class:`Reply` holding the finished response
body, so the event loop only moves bytes. The document is the library's own
``result_to_dict`` (the same as the CLI's ``--json``), encoded deterministically: keys in
its fixed order, floats as Python's shortest round-trip ``repr``; only ``timings_ms``
varies between identical requests.
"""

from __future__ import annotations

import dataclasses
import json
import time
import traceback
from dataclasses import dataclass
from typing import Any, Literal

from .problems import ProblemError, code_for_library_error

__all__ = [
    "Job",
    "Reply",
    "parse_boundary_json",
    "run_job",
]

BodyKind = Literal["image", "boundary"]
#: A job's kind: a body's; ``chessboard``, a picture of a calibration board
#: (``POST /v1/calibrate``); ``hold``, the tests' holding job (service/_testhold.py).
JobKind = BodyKind | Literal["chessboard", "hold"]
Output = Literal["json", "png"]


@dataclass(frozen=True, slots=True)
class Job:
    """What a worker needs to answer one request.

    Attributes
    ----------
    kind : {"image", "boundary", "chessboard", "hold"}
        Encoded image bytes, a JSON boundary document, a picture of a chessboard to
        calibrate from (``params``: ``inner_corners``, ``square_mm``, ``note``), or the
        tests' job (:mod:`service._testhold`, ``data`` is its path).
    data : bytes
        The body (or the multipart file).
    params : dict
        Keyword arguments of :class:`dualgrasp.GraspParams`, already validated.
    center_of_mass : (x, y) or None
        Override from the query (px).
    output : {"json", "png"}
        The grasp document, or the overlay PNG.
    include_dual_points : bool
        Add every candidate's dual point and sign to the document.
    max_pixels, max_boundary_points : int
        Limits the worker enforces again (the library's own image check; the point count
        that only a parsed boundary, or a traced picture, reveals).
    mask : bytes or None
        The multipart field ``mask``: a segmentation of the image (part pixels as
        :func:`dualgrasp.find_parts` reads a mask: 0/1, else from half the range up).
    at : (x, y) or None
        Plan the part at this pixel.
    roi : (x, y, w, h) or None
        The work area (px).
    request_id : str or None
        The request's id, for the log lines written while the job runs.
    """

    kind: JobKind
    data: bytes
    params: dict[str, Any]
    center_of_mass: tuple[float, float] | None
    output: Output
    include_dual_points: bool
    max_pixels: int
    max_boundary_points: int
    mask: bytes | None = None
    at: tuple[float, float] | None = None
    roi: tuple[int, int, int, int] | None = None
    request_id: str | None = None


@dataclass(frozen=True, slots=True)
class Reply:
    """A worker's answer: a finished body, or a problem code and detail."""

    ok: bool
    content: bytes = b""
    media_type: str = "application/json"
    code: str = ""
    detail: str = ""
    found: bool | None = None
    tested: int | None = None
    compute_ms: float = 0.0
    error_trace: str | None = None


def run_job(job: Job) -> Reply:
    """Execute one job; never raises (a failure is a :class:`Reply` with a code)."""
    start = time.perf_counter()
    try:
        reply = _run(job)
    except ProblemError as exc:
        reply = Reply(ok=False, code=exc.code, detail=exc.detail)
    except ValueError as exc:
        # Library input errors are ValueErrors with a stable ``code``. A bare ValueError
        # is an input check the library missed: still the client's input, so 422, but
        # the trace is logged so the gap gets fixed.
        code = getattr(exc, "code", None)
        reply = Reply(
            ok=False,
            code=code_for_library_error(code) if isinstance(code, str) else "invalid_input",
            detail=str(exc),
            error_trace=None if isinstance(code, str) else traceback.format_exc(),
        )
    except Exception:
        reply = Reply(
            ok=False,
            code="internal_error",
            detail="unexpected error while planning",
            error_trace=traceback.format_exc(),
        )
    return dataclasses.replace(reply, compute_ms=(time.perf_counter() - start) * 1e3)


def _run(job: Job) -> Reply:
    if job.kind == "hold":
        from ._testhold import hold

        return Reply(ok=True, content=hold(job.data.decode()))
    import dualgrasp
    from dualgrasp import result_to_dict  # the CLI's --json: one wire format

    if job.kind == "chessboard":
        doc = dualgrasp.calibrate_chessboard(
            job.data,
            job.params["inner_corners"],
            job.params["square_mm"],
            max_pixels=job.max_pixels,
            note=job.params.get("note"),
        )
        return Reply(ok=True, content=encode_json(doc))
    params = dualgrasp.GraspParams(**job.params)
    if job.kind == "image":
        result = dualgrasp.plan_grasp_from_image(
            job.data,
            params,
            center_of_mass=job.center_of_mass,
            max_pixels=job.max_pixels,
            keep_image=job.output == "png",
            mask=job.mask,
            roi=job.roi,
            at=job.at,
            max_boundary_points=job.max_boundary_points,
        )
    else:
        if job.at is not None or job.roi is not None:
            raise ProblemError(
                "invalid_parameter", "at and roi apply to images only, not to a boundary"
            )
        points, com = parse_boundary_json(job.data, job.max_boundary_points)
        if com is not None and job.center_of_mass is not None:
            raise ProblemError(
                "malformed_boundary",
                "center_of_mass given both in the query and in the body; give it once",
            )
        params = _body_keep_out(job.data, params)
        result = dualgrasp.plan_grasp_from_boundary(
            points,
            params,
            center_of_mass=com if com is not None else job.center_of_mass,
            max_boundary_points=job.max_boundary_points,
        )
    if job.output == "png":
        content = dualgrasp.render_overlay(result)
        return Reply(
            ok=True,
            content=content,
            media_type="image/png",
            found=result.found,
            tested=result.search.tested,
        )
    doc = result_to_dict(result, include_dual_points=job.include_dual_points)
    return Reply(
        ok=True,
        content=encode_json(doc),
        found=result.found,
        tested=result.search.tested,
    )


def encode_json(doc: Any) -> bytes:
    """Compact, deterministic JSON; NaN or infinity is a bug, not output."""
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


def parse_boundary_json(
    data: bytes, max_points: int
) -> tuple[list[tuple[float, float]], tuple[float, float] | None]:
    """Parse ``{"boundary": [[x, y], ...], "center_of_mass": [x, y] | null}``.

    Only the document's shape is checked here (400/413); whether the points make a
    usable boundary is the library's call (422).
    """
    try:
        doc = json.loads(data, parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ProblemError("malformed_json", f"the body is not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ProblemError("malformed_boundary", "the body must be a JSON object")
    unknown = sorted(set(doc) - {"boundary", "center_of_mass", "keep_out"})
    if unknown:
        raise ProblemError(
            "malformed_boundary",
            f"unknown member(s) {', '.join(map(repr, unknown))}; expected 'boundary' and "
            "optionally 'center_of_mass' and 'keep_out' (parameters go in the query)",
        )
    if "boundary" not in doc:
        raise ProblemError("malformed_boundary", "missing member 'boundary'")
    boundary = doc["boundary"]
    if not isinstance(boundary, list):
        raise ProblemError("malformed_boundary", "'boundary' must be an array of [x, y] pairs")
    if len(boundary) > max_points:
        raise ProblemError(
            "too_many_boundary_points",
            f"{len(boundary)} boundary points; the limit is {max_points}",
        )
    points = []
    for i, p in enumerate(boundary):
        pair = _as_pair(p)
        if pair is None:
            raise ProblemError(
                "malformed_boundary", f"boundary[{i}] is not an [x, y] pair of numbers"
            )
        points.append(pair)
    com = doc.get("center_of_mass")
    com_pair = None if com is None else _as_pair(com)
    if com is not None and com_pair is None:
        raise ProblemError("malformed_boundary", "'center_of_mass' must be [x, y] or null")
    return points, com_pair


def _body_keep_out(data: bytes, params: Any) -> Any:
    """``params`` with the body's ``keep_out`` member, when it has one; a JSON
    body already parsed once by :func:`parse_boundary_json`, so valid JSON."""
    zones = json.loads(data).get("keep_out")
    if zones is None:
        return params
    if params.keep_out:
        raise ProblemError(
            "invalid_parameter", "keep_out given both in the query and in the body; give it once"
        )
    # GraspParams checks (and normalises) the zones: a bad one is 422 naming it.
    return dataclasses.replace(params, keep_out=zones)


def _as_pair(p: object) -> tuple[float, float] | None:
    """``(x, y)`` as floats, or None when ``p`` is not a two-number array."""
    if type(p) is not list or len(p) != 2:
        return None
    x, y = p
    if type(x) not in (int, float) or type(y) not in (int, float):
        return None  # bools, strings, nulls, nested arrays
    try:
        return float(x), float(y)
    except OverflowError:  # an integer literal beyond float range
        return None


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")
