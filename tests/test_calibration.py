"""A calibration's own checks: the picture size it was made for, and the array forms of its
matrices (``dualgrasp._calibration``)."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest

import dualgrasp as dg
from dualgrasp._cli import main
from tests import plate_scenes as scenes

H = scenes.picture_to_plane()
SIZE = (scenes.WIDTH, scenes.HEIGHT)


@cache
def _full() -> bytes:
    return scenes.render(scenes.l_plate())


def _resized(width: int, height: int) -> bytes:
    img = cv2.imdecode(np.frombuffer(_full(), np.uint8), cv2.IMREAD_UNCHANGED)
    small = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    return bytes(cv2.imencode(".png", small)[1].tobytes())


def _cropped(x: int, y: int, w: int, h: int) -> bytes:
    img = cv2.imdecode(np.frombuffer(_full(), np.uint8), cv2.IMREAD_UNCHANGED)
    return bytes(cv2.imencode(".png", img[y : y + h, x : x + w].copy())[1].tobytes())


def _mask(png: bytes) -> bytes:
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    return bytes(cv2.imencode(".png", np.where(img > 125, 255, 0).astype(np.uint8))[1].tobytes())


def _sized(**extra: object) -> dg.Calibration:
    return dg.calibration_from_dict({"homography": list(H), "image_size": list(SIZE), **extra})


# --------------------------------------------------------------------------- image size


def test_a_calibration_file_keeps_the_picture_size_it_was_made_for() -> None:
    cal = _sized()
    assert cal.image_size == SIZE
    assert cal.to_dict()["image_size"] == list(SIZE)
    assert dg.calibration_from_dict(cal.to_dict()) == cal
    # Without one it is as before: any picture.
    assert dg.calibration_from_dict({"homography": list(H)}).image_size is None


@pytest.mark.parametrize(
    "picture",
    [lambda: _resized(800, 600), lambda: _cropped(100, 100, 1400, 900)],
    ids=["binned", "cropped"],
)
def test_a_picture_of_another_size_is_refused(picture: object) -> None:
    data = picture()  # type: ignore[operator]
    with pytest.raises(dg.CalibrationImageSizeError) as info:
        dg.plan_grasp_from_image(data, dg.GraspParams(calibration=_sized(name="cell-3")))
    err = info.value
    assert isinstance(err, dg.InvalidParameterError) and isinstance(err, ValueError)
    assert err.code == "calibration_image_size"
    assert "1600 x 1200" in err.detail and "cell-3" in err.detail
    h, w = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED).shape[:2]
    assert f"{w} x {h}" in err.detail
    # The same picture with a calibration that records no size is planned, as before.
    plain = dg.calibration_from_dict({"homography": list(H)})
    assert dg.plan_grasp_from_image(data, dg.GraspParams(calibration=plain)).plane is not None


def test_the_calibrated_size_is_planned_and_a_work_area_is_no_other_size() -> None:
    cal = _sized()
    whole = dg.plan_grasp_from_image(_full(), dg.GraspParams(calibration=cal))
    assert whole.found and whole.params.calibration == cal
    # A work area looks at part of the picture; the picture (its pixels) is the camera's.
    roi = dg.plan_grasp_from_image(
        _full(), dg.GraspParams(calibration=cal), roi=(300, 200, 1000, 800)
    )
    assert roi.found and roi.plane is not None and whole.plane is not None
    np.testing.assert_allclose(roi.plane.center_of_mass, whole.plane.center_of_mass, atol=0.05)


def test_a_mask_alone_is_the_picture_and_its_size_is_checked() -> None:
    cal = _sized()
    full_mask = _mask(_full())
    assert dg.plan_grasp_from_image(full_mask, dg.GraspParams(calibration=cal), mask=full_mask)
    small = _mask(_resized(800, 600))
    with pytest.raises(dg.CalibrationImageSizeError):
        dg.plan_grasp_from_image(small, dg.GraspParams(calibration=cal), mask=small)


def test_a_camera_model_file_and_a_scale_file_check_the_size_too() -> None:
    small = _resized(800, 600)
    for doc in (
        {
            "homography": list(H),
            "camera_matrix": list(scenes.CAMERA),
            "dist_coeffs": [0.0, 0.0, 0.0, 0.0],
            "image_size": list(SIZE),
        },
        {"mm_per_px": 0.2, "image_size": list(SIZE)},
    ):
        params = dg.GraspParams(calibration=dg.calibration_from_dict(doc))
        with pytest.raises(dg.CalibrationImageSizeError):
            dg.plan_grasp_from_image(small, params)


def test_chessboard_calibration_records_its_picture_size(tmp_path: Path) -> None:
    doc = dg.calibrate_chessboard(scenes.render_chessboard(), (9, 6), 20.0)
    assert doc["image_size"] == list(SIZE)
    # The keys a calibration file has always had, in the order it has always had them.
    assert list(doc) == ["homography", "reprojection_error_px", "board", "image_size", "note"]
    cal = dg.calibration_from_dict(doc)
    assert cal.image_size == SIZE
    with pytest.raises(dg.CalibrationImageSizeError):
        dg.plan_grasp_from_image(_resized(800, 600), dg.GraspParams(calibration=cal))


def test_the_cli_refuses_a_picture_of_another_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    board = tmp_path / "board.png"
    board.write_bytes(scenes.render_chessboard())
    cell = tmp_path / "cell.json"
    args = ["calibrate", str(board), "--inner-corners", "9x6", "--square-mm", "20"]
    assert main([*args, "--out", str(cell)]) == 0
    assert json.loads(cell.read_text())["image_size"] == list(SIZE)
    part = tmp_path / "part.png"
    part.write_bytes(_full())
    assert main([str(part), "--calibration", str(cell)]) == 0
    capsys.readouterr()
    part.write_bytes(_resized(800, 600))
    assert main([str(part), "--calibration", str(cell)]) == 2
    err = capsys.readouterr().err
    assert "calibration_image_size" in err and "800 x 600" in err


@pytest.mark.parametrize(
    "size", [[1600], [1600, 1200, 3], [0, 1200], [1600, -1], [1600.5, 1200], [True, 1200],
             "1600x1200", [1600, None]],
)  # fmt: skip
def test_an_invalid_image_size_is_a_parameter_error(size: object) -> None:
    with pytest.raises(dg.InvalidParameterError, match="image_size"):
        dg.calibration_from_dict({"homography": list(H), "image_size": size})


def test_a_boundary_given_as_points_has_no_picture_size_to_check() -> None:
    square = np.array([(0, 0), (100, 0), (100, 60), (0, 60)], float) + 700
    result = dg.plan_grasp_from_boundary(square, dg.GraspParams(calibration=_sized()))
    assert result.plane is not None


# --------------------------------------------------------------------------- array forms


def test_matrices_may_be_numpy_arrays_or_nested_lists() -> None:
    m = np.array(H).reshape(3, 3)
    want = dg.Calibration(homography=H)
    for form in (m, m.ravel(), m.tolist(), m.ravel().tolist(), tuple(m), list(m)):
        assert dg.Calibration(homography=form) == want  # type: ignore[arg-type]
    k = np.array([[1500.0, 0, 800], [0, 1500, 600], [0, 0, 1]])
    d5 = np.array([[-0.2, 0.01, 0.0, 0.0, 0.0]])  # cv2.calibrateCamera's shape, (1, 5)
    cam = dg.Calibration(homography=m, camera_matrix=k, dist_coeffs=d5, image_size=np.array(SIZE))
    assert cam.camera_matrix == (1500.0, 1500.0, 800.0, 600.0)
    assert cam.dist_coeffs == (-0.2, 0.01, 0.0, 0.0, 0.0)
    assert cam.image_size == SIZE and all(type(v) is int for v in cam.image_size)
    assert all(type(v) is float for v in cam.homography or ())
    assert dg.Calibration(
        mm_per_px=0.2, camera_matrix=np.array([1500, 1500, 800, 600]), dist_coeffs=np.zeros(4)
    ).camera_matrix == (1500.0, 1500.0, 800.0, 600.0)
    # The same numbers planned: the same answer.
    a = dg.plan_grasp_from_image(_full(), dg.GraspParams(calibration=want))
    b = dg.plan_grasp_from_image(_full(), dg.GraspParams(calibration=dg.Calibration(homography=m)))
    assert dg.result_to_dict(a)["contacts"] == dg.result_to_dict(b)["contacts"]
    opts = dg.calibration_from_options(homography=m, camera_matrix=k, dist_coeffs=d5)
    assert opts == dataclass_replace(cam, image_size=None)


def dataclass_replace(cal: dg.Calibration, **changes: object) -> dg.Calibration:
    import dataclasses

    return dataclasses.replace(cal, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"homography": np.eye(2)}, "9 numbers"),
        ({"homography": np.zeros((3, 3, 1)) + np.eye(3)[..., None]}, "9 numbers"),
        ({"homography": np.ones(10)}, "9 numbers"),
        ({"homography": np.full((3, 3), np.nan)}, "finite"),
        ({"homography": np.where(np.eye(3) > 0, np.inf, 0.0)}, "finite"),
        ({"homography": np.eye(3, dtype=bool)}, "finite numbers"),
        ({"homography": np.eye(3).astype(complex)}, "finite numbers"),
        ({"homography": np.array(["1"] * 9)}, "finite numbers"),
        ({"homography": [[1, 0, 0], [0, 1, 0], [0, 0, True]]}, "finite numbers"),
        ({"homography": [[1, 0, 0], [0, 1], [0, 0, 1]]}, "9 numbers"),
        ({"homography": "1,0,0,0,1,0,0,0,1"}, "9 numbers"),
        ({"homography": 1.0}, "9 numbers"),
        ({"homography": np.zeros((3, 3))}, "singular"),
        (
            {"mm_per_px": 1, "camera_matrix": np.eye(3)[:2], "dist_coeffs": np.zeros(4)},
            "camera_matrix",
        ),
        (
            {
                "mm_per_px": 1,
                "camera_matrix": [[1500, 3, 800], [0, 1500, 600], [0, 0, 1]],  # skew
                "dist_coeffs": np.zeros(4),
            },
            "camera_matrix",
        ),
        (
            {"mm_per_px": 1, "camera_matrix": np.ones(4), "dist_coeffs": np.zeros((2, 5))},
            "dist_coeffs",
        ),
        (
            {"mm_per_px": 1, "camera_matrix": np.ones(4), "dist_coeffs": np.zeros(8)},
            "dist_coeffs",
        ),
        ({"mm_per_px": 1, "image_size": np.array([1600.0, 1200.0])}, "image_size"),
    ],
)
def test_bad_arrays_are_parameter_errors(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(dg.InvalidParameterError, match=words):
        dg.Calibration(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "camera_matrix",
    [
        (0.0, 1500.0, 800.0, 600.0),
        (1500.0, 0.0, 800.0, 600.0),
        [[0.0, 0.0, 800.0], [0.0, 1500.0, 600.0], [0.0, 0.0, 1.0]],
    ],
    ids=["fx 0", "fy 0", "3 x 3 fx 0"],
)
def test_a_focal_length_of_zero_is_refused(camera_matrix: object) -> None:
    """fx and fy are px per unit of the ray's slope: 0 maps every ray to the principal
    point (no inverse), so 0 is refused as a negative one is."""
    with pytest.raises(dg.InvalidParameterError, match="fx and fy must be > 0"):
        dg.Calibration(mm_per_px=1, camera_matrix=camera_matrix, dist_coeffs=np.zeros(4))


@pytest.mark.parametrize(
    ("kwargs", "detail"),
    [
        ({"homography": np.eye(2)}, "homography must be 9 numbers (3 x 3), got 2 x 2"),
        (
            {"mm_per_px": 1, "camera_matrix": np.ones(4), "dist_coeffs": np.zeros((2, 5))},
            "dist_coeffs must be 4 or 5 numbers (1 x 4, 1 x 5, 4 x 1, 5 x 1), got 2 x 5",
        ),
    ],
)
def test_a_matrix_of_a_wrong_shape_is_told_the_counts_and_the_other_forms(
    kwargs: dict[str, object], detail: str
) -> None:
    """The message names the numbers' count (the flat form) once, then the array shapes
    the matrix may also come in, then the shape it came in."""
    with pytest.raises(dg.InvalidParameterError) as info:
        dg.Calibration(**kwargs)  # type: ignore[arg-type]
    assert info.value.detail == detail


@pytest.mark.parametrize(
    "values",
    [
        (1e103, 0, 0, 0, 1, 0, 0, 0, 1),  # issue 19: an OverflowError (500) in big**3
        (1e308, 0, 0, 0, 1e-308, 0, 0, 0, 1),
        (1, 2, 3, 2, 4, 6, 0, 0, 1),  # rank 2
        (1e15, 0, 0, 0, 1e15, 0, 0, 0, 1),  # condition number 1e15
    ],
)
def test_a_singular_homography_is_refused_with_its_numbers(values: tuple[float, ...]) -> None:
    m = np.array(values, dtype=np.float64).reshape(3, 3)
    with pytest.raises(dg.InvalidParameterError, match="singular") as info:
        dg.Calibration(homography=values)
    # The message's ratio is the matrix's own (numpy's SVD on the unscaled matrix agrees
    # wherever that does not overflow), to the three significant digits it is written with
    # (a relative rounding of at most 5e-3; a rank-2 matrix's ratio is round-off, so its
    # digits change with the machine's BLAS).
    ratio = float(info.value.detail.split("value is ")[1].split(" of")[0])
    s = np.linalg.svd(m / np.abs(m).max(), compute_uv=False)
    assert ratio == pytest.approx(s[-1] / s[0], rel=5e-3, abs=1e-300)
    assert "determinant 0" not in info.value.detail


@pytest.mark.parametrize(
    "values",
    [
        (1e12, 0, 0, 0, 1e12, 0, 0, 0, 1),  # determinant 1e24, condition 1e12: invertible
        (1e300, 0, 0, 0, 1e300, 0, 0, 0, 1e300),  # the identity, scaled (H is up to scale)
        (1e-300, 0, 0, 0, 1e-300, 0, 0, 0, 1e-300),
    ],
)
def test_an_invertible_homography_is_taken_whatever_its_scale(values: tuple[float, ...]) -> None:
    cal = dg.Calibration(homography=values)
    m = np.array(values, dtype=np.float64).reshape(3, 3)
    p = np.array([[10.0, 20.0], [300.0, 5.0]])
    # The mapping is the matrix's own, computed without overflow or underflow.
    h = m / np.abs(m).max()
    w = p @ h[2, :2] + h[2, 2]
    want = (p @ h[:2, :2].T + h[:2, 2]) / w[:, None]
    np.testing.assert_allclose(cal.to_plane(p), want, rtol=1e-12)
    np.testing.assert_allclose(cal.to_picture(cal.to_plane(p)), p, rtol=1e-9)


def test_a_huge_identity_homography_plans_like_the_identity() -> None:
    png = _full()
    big = dg.plan_grasp_from_image(
        png, dg.GraspParams(calibration=dg.Calibration(homography=np.eye(3) * 1e307))
    )
    unit = dg.plan_grasp_from_image(
        png, dg.GraspParams(calibration=dg.Calibration(homography=np.eye(3)))
    )
    assert big.found and unit.found
    assert [c.point for c in big.contacts] == [c.point for c in unit.contacts]


def _blocky_noise(side: int, block: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (side // block, side // block), dtype=np.uint8)
    return cv2.resize(small, (side, side), interpolation=cv2.INTER_NEAREST)


def test_a_large_picture_without_a_board_is_refused_with_bounded_work() -> None:
    """Issue 19: a 6000 x 6000 noise picture kept OpenCV's board search busy for minutes
    (a 504). The search runs on a copy of at most DETECT_SIDE px; noise of 6 px blocks
    stays noise there (the hardest case for the search)."""
    from dualgrasp._chessboard import DETECT_SIDE

    assert DETECT_SIDE <= 1024
    png = bytes(cv2.imencode(".png", _blocky_noise(6000, 6))[1].tobytes())
    with pytest.raises(dg.NoChessboardError):
        dg.calibrate_chessboard(png, (9, 6), 20.0)


def test_a_board_in_a_large_picture_is_found_and_refined_at_full_resolution() -> None:
    small = cv2.imdecode(np.frombuffer(scenes.render_chessboard(), np.uint8), cv2.IMREAD_GRAYSCALE)
    big = cv2.resize(small, (small.shape[1] * 3, small.shape[0] * 3), interpolation=cv2.INTER_CUBIC)
    doc_small = dg.calibrate_chessboard(scenes.render_chessboard(), (9, 6), 20.0)
    doc_big = dg.calibrate_chessboard(bytes(cv2.imencode(".png", big)[1].tobytes()), (9, 6), 20.0)
    assert doc_big["image_size"] == [small.shape[1] * 3, small.shape[0] * 3]
    assert doc_big["reprojection_error_px"] < 0.5 * 3
    cal_small = dg.calibration_from_dict(doc_small)
    cal_big = dg.calibration_from_dict(doc_big)
    # The same plane: a pixel p of the small picture is 3 p + 1 of the big one (centres).
    p = np.array([[400.0, 300.0], [800.0, 600.0], [1200.0, 900.0], [600.0, 800.0]])
    err = np.hypot(*(cal_big.to_plane(3 * p + 1) - cal_small.to_plane(p)).T)
    assert err.max() < 0.5, err  # mm


# ------------------------------------------ the chessboard (``dualgrasp._chessboard``)
# The board's corners in the picture are known (drawn through the camera): the
# calibration's own figure and its accuracy are checked against them.
BOARD = np.column_stack((np.arange(54) % 9, np.arange(54) // 9)).astype(np.float64)


@cache
def _blurred_noisy_board(sigma: float = 2.0, noise: float = 6.0) -> bytes:
    """The board out of focus (Gaussian blur, px) with sensor noise (grey levels)."""
    grey = cv2.imdecode(np.frombuffer(scenes.render_chessboard(), np.uint8), cv2.IMREAD_GRAYSCALE)
    g = cv2.GaussianBlur(grey.astype(np.float64), (0, 0), sigma)
    g += np.random.default_rng(3).normal(0.0, noise, g.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(g), 0, 255).astype(np.uint8))
    assert ok
    return bytes(buf.tobytes())


def test_a_blurred_noisy_board_is_located_to_sub_pixel_accuracy() -> None:
    # The corners are refined to sub-pixel accuracy: found only to the board search's own
    # accuracy, the corners of this board are 0.15 px off (RMS) and its reported error 0.65
    # px; refined, 0.08 px and 0.2 px.
    doc = dg.calibrate_chessboard(_blurred_noisy_board(), (9, 6), 20.0)
    cal = dg.calibration_from_dict(doc)
    truth = scenes.apply(scenes.camera_homography(), BOARD * 20.0 + np.array([-80.0, -50.0]))
    error = float(np.sqrt(np.mean(np.sum((cal.to_picture(BOARD * 20.0) - truth) ** 2, axis=1))))
    assert error < 0.11
    assert doc["reprojection_error_px"] < 0.4


def test_the_reprojection_error_is_in_pixels_whatever_the_square_size() -> None:
    # The same picture: the same corners, the same error in px; only the plane's mm scale.
    docs = [dg.calibrate_chessboard(_blurred_noisy_board(), (9, 6), s) for s in (20.0, 4.0)]
    assert docs[0]["reprojection_error_px"] > 0.01
    assert docs[0]["reprojection_error_px"] == pytest.approx(
        docs[1]["reprojection_error_px"], abs=2e-4
    )
    c20, c4 = (dg.calibration_from_dict(d) for d in docs)
    seen = np.array([[400.0, 300.0], [1200.0, 900.0]])
    np.testing.assert_allclose(c20.to_plane(seen), 5.0 * c4.to_plane(seen), rtol=1e-4, atol=1e-3)


def test_the_refinement_starts_from_the_reduced_searchs_corners_in_full_picture_pixels(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The board of 1600 x 1200 px is searched on a copy reduced to 1024 px (scale 0.64)
    and its corners mapped back by OpenCV's pixel-centre convention (x_full + 0.5 =
    (x_small + 0.5) / scale) before cornerSubPix. The start is checked against the drawn
    corners: within the search's own accuracy (RMS 0.19 px here, mean within 0.06 px per
    axis), no systematic shift. The refinement mostly hides a wrong start (a shift of
    1 / scale = 1.6 px per axis changes no corner of a sharp board by 1e-3 px, but a
    heavily blurred board's by up to 1.7 px), so the start is read where it is handed to
    OpenCV."""
    starts: list[np.ndarray] = []
    real = cv2.cornerSubPix

    def spy(image: np.ndarray, corners: np.ndarray, *args: object) -> np.ndarray:
        starts.append(np.asarray(corners, dtype=np.float64).reshape(-1, 2).copy())
        return real(image, corners, *args)

    monkeypatch.setattr(cv2, "cornerSubPix", spy)
    png = scenes.render_chessboard()
    assert max(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE).shape) > 1024
    dg.calibrate_chessboard(png, (9, 6), 20.0)
    truth = scenes.apply(scenes.camera_homography(), BOARD * 20.0 + np.array([-80.0, -50.0]))
    (start,) = starts
    offset = start - truth
    assert np.all(np.abs(offset.mean(axis=0)) < 0.3), offset.mean(axis=0)
    assert float(np.sqrt(np.mean(np.sum(offset**2, axis=1)))) < 0.5


@pytest.mark.parametrize(
    ("text", "corners"), [("3x3", (3, 3)), ("100x100", (100, 100)), ("9*6", (9, 6))]
)
def test_inner_corners_from_3_to_100_each_way_are_read(text: str, corners: tuple[int, int]) -> None:
    assert dg.parse_inner_corners(text) == corners


@pytest.mark.parametrize("text", ["2x3", "3x2", "101x3", "3x101", "9x6x2", "nine by six"])
def test_inner_corners_outside_3_to_100_are_refused(text: str) -> None:
    with pytest.raises(dg.InvalidParameterError, match="inner_corners"):
        dg.parse_inner_corners(text)


# --------------------------------------------------------------------------- lens model


def test_the_lens_model_is_opencvs_on_every_coefficient() -> None:
    """to_picture's distortion is OpenCV's model (checked against cv2.projectPoints, an
    independent implementation): every coefficient, radial and tangential, and a camera
    matrix with different x and y focal lengths and centre (an axis mixed up, a factor
    of the tangential terms off, would move the points by pixels)."""
    k = (1400.0, 1250.0, 810.0, 590.0)
    d = (-0.21, 0.04, 0.0013, -0.0009, 0.011)
    cal = dg.Calibration(mm_per_px=0.25, camera_matrix=k, dist_coeffs=d)
    plane = np.array([[12.0, 30.0], [350.0, 40.0], [60.0, 280.0], [390.0, 290.0]])
    got = cal.to_picture(plane)
    fx, fy, cx, cy = k
    ideal = plane / 0.25  # undistorted pixels
    rays = np.column_stack([(ideal[:, 0] - cx) / fx, (ideal[:, 1] - cy) / fy, np.ones(4)])
    kk = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    want, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), kk, np.array(d))
    np.testing.assert_allclose(got, want.reshape(-1, 2), atol=1e-6)
    # And back: to_plane undoes it.
    np.testing.assert_allclose(cal.to_plane(got), plane, atol=1e-6)


@pytest.mark.parametrize("shape", [(4,), (5,), (1, 4), (1, 5), (4, 1), (5, 1)])
def test_distortion_is_taken_in_every_shape_opencv_gives(shape: tuple[int, ...]) -> None:
    n = int(np.prod(shape))
    d = np.array([-0.2, 0.01, 0.001, -0.002, 0.003][:n]).reshape(shape)
    cal = dg.Calibration(mm_per_px=1.0, camera_matrix=(1000, 1000, 500, 400), dist_coeffs=d)
    assert cal.dist_coeffs == tuple(d.ravel())


def test_a_homography_squashing_one_direction_beyond_1e12_is_singular() -> None:
    """The condition is the smallest singular value over the largest (not over the
    middle one): singular values 1, 1e-8, 1e-13 are refused, 1, 1e-8, 1e-11 taken."""
    with pytest.raises(dg.InvalidParameterError, match="singular"):
        dg.Calibration(homography=np.diag([1.0, 1e-8, 1e-13]))
    dg.Calibration(homography=np.diag([1.0, 1e-8, 1e-11]))


@pytest.mark.parametrize("at", [1, 3, 6, 7, 8])  # skew, the zeros, the one
def test_a_camera_matrix_with_anything_but_opencvs_zeros_and_one_is_refused(at: int) -> None:
    k = np.array([[1500.0, 0, 800], [0, 1500, 600], [0, 0, 1]]).ravel()
    assert dg.Calibration(mm_per_px=1, camera_matrix=k.reshape(3, 3), dist_coeffs=np.zeros(4))
    k[at] += 2.0
    with pytest.raises(dg.InvalidParameterError, match="camera_matrix"):
        dg.Calibration(mm_per_px=1, camera_matrix=k.reshape(3, 3), dist_coeffs=np.zeros(4))


def test_a_matrix_of_the_wrong_shape_names_the_shape_given() -> None:
    with pytest.raises(dg.InvalidParameterError, match="got 2 x 2"):
        dg.Calibration(homography=np.eye(2))
    with pytest.raises(dg.InvalidParameterError, match="got str"):
        dg.Calibration(homography="eye")


def test_a_sixteen_bit_board_calibrates_as_its_eight_bit_reduction() -> None:
    """A 16-bit picture is brought to 8 bits as ``level // 257`` (65535 -> 255, each 8-bit
    level the 257 16-bit ones that round down to it): it calibrates number for number as
    that 8-bit picture. A dim picture (levels up to 60 * 257, an under-exposed board)
    with blur and noise, where a divisor one off moves the rounding of many levels and so
    the corners."""
    grey = cv2.imdecode(np.frombuffer(_blurred_noisy_board(), np.uint8), cv2.IMREAD_GRAYSCALE)
    dim = np.rint(grey / 255.0 * 60 * 257).astype(np.uint16)
    pngs = [cv2.imencode(".png", a)[1].tobytes() for a in (dim, (dim // 257).astype(np.uint8))]
    sixteen, eight = (dg.calibrate_chessboard(p, (9, 6), 20.0) for p in pngs)
    assert sixteen == eight


def test_a_board_calibrations_note_is_the_callers_or_says_what_board() -> None:
    png = scenes.render_chessboard()
    given = dg.calibrate_chessboard(png, (9, 6), 20.0, note="cell 3, camera B")
    assert given["note"] == "cell 3, camera B"
    default = dg.calibrate_chessboard(png, (9, 6), 20.0)
    assert default["note"].startswith("chessboard 9x6 inner corners, 20 mm squares")


@pytest.mark.parametrize("shape", [(1, 3000), (3000, 1)])
def test_a_picture_far_longer_than_wide_has_no_board_and_no_opencv_error(
    shape: tuple[int, int],
) -> None:
    """A 3000 x 1 px picture (and 1 x 3000) is reduced for the board search to 1024 px
    along its length and, its width rounding to 0, to at least 1 px across: the search
    then finds no board (a ``NoChessboardError``, the service's 422), never an OpenCV
    error on an empty copy (a 500)."""
    png = bytes(cv2.imencode(".png", np.full(shape, 128, np.uint8))[1].tobytes())
    with pytest.raises(dg.NoChessboardError):
        dg.calibrate_chessboard(png, (9, 6), 20.0)


def test_a_picture_within_the_search_size_is_searched_as_it_is(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A picture whose longer side is at most DETECT_SIDE is searched and refined as it
    is: no copy resampled at scale 1 (a copy of the picture for nothing, and its corners
    moved through float32 rounding before the refinement)."""
    from dualgrasp import _chessboard

    grey = cv2.imdecode(np.frombuffer(scenes.render_chessboard(), np.uint8), cv2.IMREAD_GRAYSCALE)
    side = _chessboard.DETECT_SIDE
    small = cv2.resize(grey, (side, side * 3 // 4), interpolation=cv2.INTER_AREA)
    png = bytes(cv2.imencode(".png", small)[1].tobytes())

    def no_resize(*args: object, **kwargs: object) -> None:
        raise AssertionError("a picture within DETECT_SIDE was resampled")

    monkeypatch.setattr(_chessboard.cv2, "resize", no_resize)
    doc = dg.calibrate_chessboard(png, (9, 6), 20.0)
    assert doc["image_size"] == [side, side * 3 // 4]


def test_a_board_calibrations_homography_is_scaled_to_a_last_entry_of_1() -> None:
    """A homography is defined up to scale; the file holds the one whose last entry is
    exactly 1 (what ``calibration_from_dict`` and a reader of the file expect). OpenCV's
    own normalisation leaves it 1 - 2^-53 for this board (first inner corner at
    -90, -45 mm: found by trying origins), which the division by it corrects; the
    plane's points are the same as with OpenCV's matrix."""
    png = scenes.render_chessboard(origin=(-90, -45))
    grey = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    doc = dg.calibrate_chessboard(png, (9, 6), 20.0)
    assert doc["homography"][8] == 1.0
    assert grey.shape[1] > 1024  # found in the reduced copy, refined in the full picture
    seen = np.array([[400.0, 300.0], [1200.0, 900.0]])
    plane = dg.calibration_from_dict(doc).to_plane(seen)
    h = np.array(doc["homography"]).reshape(3, 3) * (1.0 - 2.0**-53)
    scaled = dict(doc, homography=[float(v) for v in h.ravel()])
    np.testing.assert_allclose(dg.calibration_from_dict(scaled).to_plane(seen), plane, rtol=1e-12)
