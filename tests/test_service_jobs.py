"""The worker's job, in this process: what ``run_job`` answers for each kind of job and
each shape of JSON body (the pool and the HTTP tests drive the same function through a
worker process; these check its branches directly and quickly).

Expected documents are the library's own answers on the same input.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

import dualgrasp
from dualgrasp._serialize import result_to_dict
from service.jobs import Job, Reply, parse_boundary_json, run_job
from tests.service_support import ellipse_boundary, encode, part_image, uniform_image

MAX_POINTS = 1000


def _job(kind: str, data: bytes, **kw: Any) -> Job:
    fields: dict[str, Any] = {
        "params": {}, "center_of_mass": None, "output": "json", "include_dual_points": False,
        "max_pixels": 4_000_000, "max_boundary_points": MAX_POINTS,
    }  # fmt: skip
    fields.update(kw)
    return Job(kind, data, **fields)  # type: ignore[arg-type]


def _doc(reply: Reply) -> dict[str, Any]:
    assert reply.ok, reply
    doc: dict[str, Any] = json.loads(reply.content)
    doc.pop("timings_ms")
    return doc


def _library(result: dualgrasp.GraspResult) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(json.dumps(result_to_dict(result)))
    doc.pop("timings_ms")
    return doc


BOUNDARY = ellipse_boundary()
COM = (315.0, 205.0)  # inside the ellipse, off its centre (300, 200): a grasp is found


def test_a_boundary_job_is_the_library_answer() -> None:
    reply = run_job(_job("boundary", json.dumps({"boundary": BOUNDARY}).encode()))
    expected = dualgrasp.plan_grasp_from_boundary(BOUNDARY)
    assert _doc(reply) == _library(expected)
    assert (reply.found, reply.tested) == (expected.found, expected.search.tested)


def test_an_image_job_is_the_library_answer() -> None:
    png = encode(part_image(200))
    reply = run_job(_job("image", png))
    assert _doc(reply) == _library(dualgrasp.plan_grasp_from_image(png))


def test_a_chessboard_job_without_a_board_is_no_chessboard() -> None:
    params = {"inner_corners": (9, 6), "square_mm": 25.0, "note": None}
    reply = run_job(_job("chessboard", encode(uniform_image()), params=params))
    assert (reply.ok, reply.code) == (False, "no_chessboard")


@pytest.mark.parametrize("where", ["body", "query"])
def test_the_centre_of_mass_from_the_body_or_the_query(where: str) -> None:
    body: dict[str, Any] = {"boundary": BOUNDARY}
    kw: dict[str, Any] = {}
    if where == "body":
        body["center_of_mass"] = list(COM)
    else:
        kw["center_of_mass"] = COM
    reply = run_job(_job("boundary", json.dumps(body).encode(), **kw))
    assert _doc(reply) == _library(dualgrasp.plan_grasp_from_boundary(BOUNDARY, center_of_mass=COM))


def test_the_centre_of_mass_in_both_is_refused() -> None:
    body = json.dumps({"boundary": BOUNDARY, "center_of_mass": list(COM)}).encode()
    reply = run_job(_job("boundary", body, center_of_mass=COM))
    assert (reply.ok, reply.code) == (False, "malformed_boundary")


def test_exactly_the_point_limit_is_accepted_one_more_is_413() -> None:
    square = [[float(i), 0.0] for i in range(MAX_POINTS)]  # the shape is not checked here
    points, com = parse_boundary_json(json.dumps({"boundary": square}).encode(), MAX_POINTS)
    assert len(points) == MAX_POINTS and com is None
    body = json.dumps({"boundary": [*square, [0.0, 1.0]]}).encode()
    reply = run_job(_job("boundary", body))
    assert (reply.ok, reply.code) == (False, "too_many_boundary_points")


@pytest.mark.parametrize(
    ("body", "code"),
    [
        (b"[1, 2]", "malformed_boundary"),  # not an object
        (b'{"boundary": [[0, 0]], "extra": 1}', "malformed_boundary"),
        (b'{"boundary": {"x": 0}}', "malformed_boundary"),
        (b'{"boundary": [[0, "1"]]}', "malformed_boundary"),
        (b'{"boundary": [[true, 1]]}', "malformed_boundary"),
        (b'{"boundary": [[0, 0]], "center_of_mass": [1]}', "malformed_boundary"),
        (b'{"boundary": [[NaN, 0]]}', "malformed_json"),
    ],
)
def test_a_body_of_another_shape_is_named(body: bytes, code: str) -> None:
    reply = run_job(_job("boundary", body))
    assert (reply.ok, reply.code) == (False, code), reply.detail


def test_pairs_of_ints_and_floats_are_points() -> None:
    points, com = parse_boundary_json(
        b'{"boundary": [[0, 1.5], [2.5, 3]], "center_of_mass": [1, 2]}', 8
    )
    assert points == [(0.0, 1.5), (2.5, 3.0)] and com == (1.0, 2.0)


@pytest.mark.parametrize("where", [{"at": (300.0, 200.0)}, {"roi": (0, 0, 50, 50)}])
def test_at_or_roi_with_a_boundary_is_refused(where: dict[str, Any]) -> None:
    # Either of them alone: they apply to pictures only.
    reply = run_job(_job("boundary", json.dumps({"boundary": BOUNDARY}).encode(), **where))
    assert (reply.ok, reply.code) == (False, "invalid_parameter")


def test_the_compute_time_is_the_time_the_job_took() -> None:
    # compute_ms (the access log's, the compute histogram's) is within the call's own time.
    import time

    start = time.perf_counter()
    reply = run_job(_job("boundary", json.dumps({"boundary": BOUNDARY}).encode()))
    elapsed_ms = (time.perf_counter() - start) * 1e3
    assert 0.0 < reply.compute_ms <= elapsed_ms
