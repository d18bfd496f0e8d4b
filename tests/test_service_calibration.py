"""The service's calibration inputs, named calibrations reloaded on change, /v1/calibrate."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import httpx
import pytest

from service.app import create_app
from service.models import GraspResponse
from service.settings import Settings
from tests import plate_scenes as scenes

pytestmark = pytest.mark.anyio

H = ",".join(repr(v) for v in scenes.picture_to_plane())


@pytest.fixture(scope="module")
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="module")
def calibration_dir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="dualgrasp-calibrations-") as tmp:
        yield Path(tmp)


@pytest.fixture(scope="module")
async def app(anyio_backend: str, calibration_dir: Path) -> AsyncIterator[Any]:
    application = create_app(
        Settings(
            workers=1,
            max_body_bytes=20_000_000,
            timeout_s=30.0,
            calibration_dir=str(calibration_dir),
        )
    )
    async with application.router.lifespan_context(application):
        yield application


@pytest.fixture
async def client(app: Any) -> AsyncIterator[httpx.AsyncClient]:
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://dualgrasp.test") as c:
        yield c


@pytest.fixture(scope="module")
def part_png() -> bytes:
    return scenes.render(scenes.l_plate())


async def _grasp(client: httpx.AsyncClient, png: bytes, **params: str) -> httpx.Response:
    return await client.post(
        "/v1/grasp", params=params, files={"image": ("part.png", png, "image/png")}
    )


async def test_a_homography_gives_world_fields(client: httpx.AsyncClient, part_png: bytes) -> None:
    r = await _grasp(client, part_png, homography=H, finger_width="3")
    assert r.status_code == 200, r.text
    doc = r.json()
    GraspResponse.model_validate(doc)
    assert doc["frame"] == "world" and doc["units"] == "mm"
    plate = scenes.l_plate()
    for c in doc["contacts"]:
        assert plate.nearest(__import__("numpy").array(c["world"]["point"]))[0] < 1.0
    assert doc["params"]["calibration"]["homography"] == [float(v) for v in H.split(",")]
    assert doc["params"]["finger_width"] == 3.0
    plain = (await _grasp(client, part_png)).json()
    GraspResponse.model_validate(plain)
    assert plain["frame"] == "image" and plain["center_of_mass_world"] is None
    assert all("world" not in c for c in plain["contacts"])


@pytest.mark.parametrize(
    "params",
    [
        {"homography": "1,2,3,2,4,6,0,0,1"},  # singular
        {"homography": "1e103,0,0,0,1,0,0,0,1"},  # issue 19: was a 500 (OverflowError)
        {"homography": "1e308,0,0,0,1e308,0,0,0,1e-308"},
        {"homography": "1,0,0,0,1,0,0,0"},  # 8 numbers
        {"homography": "1,0,0,0,NaN,0,0,0,1"},
        {"mm_per_px": "nan"},
        {"mm_per_px": "-1"},
        {"mm_per_px": "0.1", "homography": "1,0,0,0,1,0,0,0,1"},  # two forms
        {"mm_per_px": "0.1", "calibration": "cell"},  # two forms
        {"calibration": "no-such-cell"},
        {"calibration": "../etc/passwd"},
        {"camera_matrix": "1,1,0,0", "dist_coeffs": "0,0,0,0"},  # undistort onto nothing
        {"finger_width": "-2"},
    ],
)
async def test_every_invalid_form_is_a_problem(
    client: httpx.AsyncClient, params: dict[str, str]
) -> None:
    r = await _grasp(client, b"not even an image", **params)
    assert 400 <= r.status_code < 500
    assert r.headers["content-type"].startswith("application/problem+json")
    # invalid_parameter, not unsupported_image: refused before the body was looked at,
    # so nothing reached a worker.
    assert r.json()["code"] == "invalid_parameter"
    detail = r.json()["detail"]
    assert any(name in detail for name in params), detail  # names the parameter at fault


async def test_an_unknown_name_lists_the_known_ones(
    client: httpx.AsyncClient, calibration_dir: Path
) -> None:
    (calibration_dir / "cell-1.json").write_text(json.dumps({"mm_per_px": 0.5}))
    r = await _grasp(client, b"x", calibration="cell-9")
    assert r.status_code == 422
    assert "cell-1" in r.json()["detail"] and "cell-1" in r.json()["known"]


async def test_a_calibration_file_changed_while_serving_is_used_next(
    client: httpx.AsyncClient, calibration_dir: Path, part_png: bytes
) -> None:
    path = calibration_dir / "cell-2.json"
    path.write_text(json.dumps({"mm_per_px": 0.5, "note": "first"}))
    first = (await _grasp(client, part_png, calibration="cell-2")).json()
    assert first["params"]["calibration"] == {
        "mm_per_px": 0.5,
        "homography": None,
        "camera_matrix": None,
        "dist_coeffs": None,
        "image_size": None,
        "name": "cell-2",
    }
    com = first["center_of_mass"]
    assert first["center_of_mass_world"] == pytest.approx([com[0] * 0.5, com[1] * 0.5])
    path.write_text(json.dumps({"homography": [float(v) for v in H.split(",")]}))
    st = path.stat()  # a recalibration within the same clock tick still counts
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    second = (await _grasp(client, part_png, calibration="cell-2")).json()
    assert second["params"]["calibration"]["homography"] is not None
    assert second["center_of_mass_world"] == pytest.approx(
        list(scenes.l_plate().centroid()), abs=0.5
    )
    path.write_text("{not json")
    broken = await _grasp(client, part_png, calibration="cell-2")
    assert broken.status_code == 422 and "cell-2" in broken.json()["detail"]


async def test_calibrate_endpoint(client: httpx.AsyncClient, part_png: bytes) -> None:
    board = scenes.render_chessboard()
    r = await client.post(
        "/v1/calibrate",
        params={"inner_corners": "9x6", "square_mm": "20"},
        files={"image": ("board.png", board, "image/png")},
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    assert len(doc["homography"]) == 9 and doc["reprojection_error_px"] < 0.5
    # What it returns is what a calibration file holds: usable as it is.
    cal = __import__("dualgrasp").calibration_from_dict(doc)
    assert cal.homography is not None
    none = await client.post(
        "/v1/calibrate",
        params={"inner_corners": "9x6", "square_mm": "20"},
        files={"image": ("part.png", part_png, "image/png")},
    )
    assert none.status_code == 422 and none.json()["code"] == "no_chessboard"
    bad = await client.post(
        "/v1/calibrate",
        params={"inner_corners": "nine", "square_mm": "20"},
        files={"image": ("board.png", board, "image/png")},
    )
    assert bad.status_code == 422 and bad.json()["code"] == "invalid_parameter"


async def test_the_overlay_of_a_calibrated_grasp(
    client: httpx.AsyncClient, part_png: bytes
) -> None:
    r = await client.post(
        "/v1/grasp/overlay",
        params={"homography": H},
        files={"image": ("part.png", part_png, "image/png")},
    )
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.content.startswith(b"\x89PNG")


async def test_a_homography_through_the_horizon_is_a_422(
    client: httpx.AsyncClient, part_png: bytes
) -> None:
    # W = 1 - x / 800 vanishes in the middle of the 1600 px wide picture.
    r = await _grasp(client, part_png, homography="1,0,0,0,1,0,-0.00125,0,1")
    assert r.status_code == 422 and r.json()["code"] == "invalid_parameter"
    assert "horizon" in r.json()["detail"]


def _png_resized(png: bytes, width: int, height: int, *, mask: bool = False) -> bytes:
    import cv2
    import numpy as np

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    if mask:
        img = np.where(img > 125, 255, 0).astype(np.uint8)
    return bytes(cv2.imencode(".png", img)[1].tobytes())


async def test_a_picture_of_another_size_than_the_calibrations_is_refused(
    client: httpx.AsyncClient, calibration_dir: Path, part_png: bytes
) -> None:
    board = scenes.render_chessboard()
    made = await client.post(
        "/v1/calibrate",
        params={"inner_corners": "9x6", "square_mm": "20"},
        files={"image": ("board.png", board, "image/png")},
    )
    assert made.json()["image_size"] == [scenes.WIDTH, scenes.HEIGHT]
    (calibration_dir / "cell-3.json").write_text(made.text)
    whole = await _grasp(client, part_png, calibration="cell-3")
    assert whole.status_code == 200, whole.text
    GraspResponse.model_validate(whole.json())
    assert whole.json()["params"]["calibration"]["image_size"] == [scenes.WIDTH, scenes.HEIGHT]
    # A work area is part of the same picture: planned.
    roi = await _grasp(client, part_png, calibration="cell-3", roi="300,200,1000,800")
    assert roi.status_code == 200, roi.text
    binned = _png_resized(part_png, 800, 600)
    mask = _png_resized(part_png, 800, 600, mask=True)
    for path, files in (
        ("/v1/grasp", {"image": ("part.png", binned, "image/png")}),
        ("/v1/grasp/overlay", {"image": ("part.png", binned, "image/png")}),
        ("/v1/grasp", {"mask": ("mask.png", mask, "image/png")}),  # a mask alone
    ):
        r = await client.post(path, params={"calibration": "cell-3"}, files=files)
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        problem = r.json()
        assert problem["code"] == "calibration_image_size"
        assert problem["type"] == "urn:dualgrasp:problem:calibration_image_size"
        assert "1600 x 1200" in problem["detail"] and "800 x 600" in problem["detail"]
    # A camera-model file records the size too; an inline homography has none to check.
    doc = {**made.json(), "camera_matrix": list(scenes.CAMERA), "dist_coeffs": [0, 0, 0, 0]}
    (calibration_dir / "cell-4.json").write_text(json.dumps(doc))
    r = await _grasp(client, binned, calibration="cell-4")
    assert r.status_code == 422 and r.json()["code"] == "calibration_image_size"
    inline = await _grasp(client, binned, homography=H)
    assert inline.status_code == 200, inline.text


@pytest.mark.parametrize("endpoint", ["/v1/grasp", "/v1/grasp/overlay"])
async def test_a_huge_homography_is_a_422_on_every_form(
    client: httpx.AsyncClient, calibration_dir: Path, part_png: bytes, endpoint: str
) -> None:
    """Issue 19: ``1e103`` in a homography was a 500 (OverflowError) in the query, in a
    JSON body's request and in a calibration file alike."""
    huge = "1e103,0,0,0,1,0,0,0,1"
    (calibration_dir / "huge.json").write_text(
        json.dumps({"homography": [float(v) for v in huge.split(",")]})
    )
    answers = [
        await client.post(
            endpoint, params={"homography": huge}, files={"image": ("p.png", part_png)}
        ),
        await client.post(
            endpoint, params={"homography": huge}, json={"boundary": [[0, 0], [9, 0], [9, 9]]}
        ),
        await client.post(
            endpoint, params={"calibration": "huge"}, files={"image": ("p.png", part_png)}
        ),
    ]
    for r in answers:
        assert r.status_code == 422, r.text
        assert r.headers["content-type"] == "application/problem+json"
        assert r.json()["code"] == "invalid_parameter"
        assert "singular" in r.json()["detail"] and "1e-103" in r.json()["detail"]
    assert "'huge'" in answers[2].json()["detail"]


@pytest.mark.parametrize(
    "content",
    [
        "[" * 30_000 + "]" * 30_000,  # issue 19: RecursionError, a 500
        '{"homography": ' + "[" * 20_000 + "1" + "]" * 20_000 + "}",
        '{"homography": [[[1, 0, 0]], [[0, 1, 0]], [[0, 0, 1], [1]]]}',  # ragged
        "\ufeff{}",
        '{"mm_per_px": 1e999}',
    ],
)
async def test_an_unreadable_calibration_file_is_a_422_naming_it(
    client: httpx.AsyncClient, calibration_dir: Path, part_png: bytes, content: str
) -> None:
    (calibration_dir / "broken-cell.json").write_text(content)
    r = await _grasp(client, part_png, calibration="broken-cell")
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "invalid_parameter"
    assert "'broken-cell'" in r.json()["detail"]


# ------------------------------------------------ names: no way out of their folder
# Generated from the app: every query parameter that takes a NAME (a file of a folder, as
# its description says) on every /v1/* route is tried with traversal in its plain and
# URL-encoded forms, absolute paths and NUL. Each must be a 422 naming the parameter,
# refused before the body is read, and no file outside the folder may be opened (an audit
# hook records every open of the process; a canary calibration lies just outside).
_OPENED: list[str] | None = None


def _record_opens(event: str, args: tuple[Any, ...]) -> None:
    """Every file opened to be read (the tests' own writes are not)."""
    if _OPENED is None or event != "open" or not isinstance(args[0], str | bytes | os.PathLike):
        return
    mode = args[1] if isinstance(args[1], str) else ""
    if not set(mode) & set("wax"):
        _OPENED.append(os.path.abspath(os.fsdecode(args[0])))


sys.addaudithook(_record_opens)  # inert but while a test below records (_OPENED is a list)


def _name_parameters(app: Any) -> list[tuple[str, str]]:
    """``(path, parameter)`` of every /v1/* query parameter that names a file."""
    found = [
        (path, p["name"])
        for path, ops in app.openapi()["paths"].items()
        if path.startswith("/v1/")
        for op in ops.values()
        for p in op.get("parameters", ())
        if p["in"] == "query" and "NAME" in p.get("description", "")
    ]
    assert ("/v1/grasp", "calibration") in found  # the generation finds what there is
    return found


def _traversals(outside: Path) -> list[str]:
    """Query values (as sent, already URL-encoded) that try to leave the folder."""
    absolute = quote(str(outside.with_suffix("")), safe="")
    return [
        "../outside", "..%2Foutside", "%2E%2E%2Foutside", "%2e%2e/outside", "..%5Coutside",
        "..\\\\outside", "%252E%252E%252Foutside", "cells%2F..%2F..%2Foutside", "..", ".",
        "../other/x", absolute, quote(str(outside), safe="/"), "%2Fetc%2Fpasswd",
        "inside%00", "inside%00.json", "%00", "%00..%2Foutside", "~%2Foutside", "inside%2F",
    ]  # fmt: skip


async def test_every_name_parameter_refuses_traversal_and_reads_nothing_outside(
    app: Any, client: httpx.AsyncClient, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    global _OPENED
    from service.calibrations import CalibrationStore

    cells, other = tmp_path / "cells", tmp_path / "other"
    cells.mkdir()
    other.mkdir()
    canary = {"mm_per_px": 0.5}
    (cells / "inside.json").write_text(json.dumps(canary))
    outside = tmp_path / "outside.json"
    outside.write_text(json.dumps(canary))
    (other / "x.json").write_text(json.dumps(canary))
    monkeypatch.setattr(app.state, "calibrations", CalibrationStore(str(cells)))
    headers = {"content-type": "image/png"}
    root, folder = str(tmp_path), str(cells) + os.sep
    _OPENED = []
    try:
        for path, name in _name_parameters(app):
            # The control: a name in the folder is read, and the request goes on to the
            # body (refused as no image: after the name, so nothing else differs).
            r = await client.post(f"{path}?{name}=inside", content=b"x", headers=headers)
            assert r.json()["code"] == "unsupported_image", r.text
            assert str(cells / "inside.json") in _OPENED
            for value in _traversals(outside):
                r = await client.post(f"{path}?{name}={value}", content=b"x", headers=headers)
                strays = [p for p in _OPENED if p.startswith(root) and not p.startswith(folder)]
                assert strays == [], (path, name, value)
                assert r.status_code == 422, (path, name, value, r.text)
                assert r.json()["code"] == "invalid_parameter", (value, r.text)
                assert name in r.json()["detail"]
    finally:
        _OPENED = None


def test_an_unchanged_file_is_read_once_and_a_changed_one_again(tmp_path: Path) -> None:
    global _OPENED
    from service.calibrations import CalibrationStore

    path = tmp_path / "cell.json"
    path.write_text(json.dumps({"mm_per_px": 0.5}))
    store = CalibrationStore(str(tmp_path))
    _OPENED = []
    try:
        assert store.get("cell").mm_per_px == 0.5
        assert store.get("cell").mm_per_px == 0.5
        assert _OPENED.count(str(path)) == 1  # the second lookup is the cached one
        path.write_text(json.dumps({"mm_per_px": 0.25}))
        os.utime(path, ns=(1, 2_000_000_000))  # another modification time, whatever the clock
        assert store.get("cell").mm_per_px == 0.25
        assert _OPENED.count(str(path)) == 2
    finally:
        _OPENED = None


def test_a_calibration_file_of_64_kib_is_read_and_a_larger_one_refused(tmp_path: Path) -> None:
    from service.calibrations import CalibrationStore
    from service.problems import ProblemError

    doc = json.dumps({"mm_per_px": 0.5})
    (tmp_path / "full.json").write_text(doc + " " * (64 * 1024 - len(doc)))
    (tmp_path / "over.json").write_text(doc + " " * (64 * 1024 + 1 - len(doc)))
    store = CalibrationStore(str(tmp_path))
    assert store.get("full").mm_per_px == 0.5
    with pytest.raises(ProblemError, match="over 64 KiB"):
        store.get("over")


def test_the_known_names_are_the_json_files_only(tmp_path: Path) -> None:
    # The names offered in a 422 ("known: ...") are the calibration files: not the other
    # files of the directory, nor a directory that happens to end in .json; none without
    # a directory, or with one that cannot be listed.
    from service.calibrations import CalibrationStore

    (tmp_path / "cell-b.json").write_text(json.dumps({"mm_per_px": 0.5}))
    (tmp_path / "cell-a.json").write_text(json.dumps({"mm_per_px": 0.25}))
    (tmp_path / "README.txt").write_text("calibrations of cell 7")
    (tmp_path / "old.json").mkdir()
    assert CalibrationStore(str(tmp_path)).names() == ["cell-a", "cell-b"]
    assert CalibrationStore("").names() == []
    assert CalibrationStore(str(tmp_path / "missing")).names() == []
