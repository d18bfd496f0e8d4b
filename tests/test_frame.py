"""Planning in the part's plane: calibrations, the frame stage, world fields, finger width.

The scenes (``tests/plate_scenes.py``) are plates of known shape in mm photographed by a camera
tilted 35 degrees; every grasp is judged on the true plate (its true edges, normals and
centre of mass), independently of the planner.
"""

from __future__ import annotations

import dataclasses
import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import dualgrasp as dg
from dualgrasp._cli import main
from tests import plate_scenes as scenes

H = scenes.picture_to_plane()
H_CAMERA = scenes.camera_homography()


@cache
def picture(name: str, k1: float = 0.0) -> bytes:
    return scenes.render(_plate(name), k1=k1)


def _plate(name: str) -> scenes.Plate:
    return {p().name: p() for p in scenes.PLATES}[name]


def true_epsilon(plate: scenes.Plate, points: list[tuple[float, float]]) -> float:
    """Epsilon of contacts at ``points`` (mm) on the true plate: its edges' normals, its
    centroid, its own torque scale."""
    c = plate.centroid()
    rho = float(np.max(np.hypot(*(plate.densified() - c).T)))
    rows = []
    for q in points:
        _, p, n = plate.nearest(np.asarray(q, dtype=np.float64))
        r = p - c
        rows.append((n[0], n[1], (r[0] * n[1] - r[1] * n[0]) / rho))
    return dg.ferrari_canny_epsilon(np.array(rows))


def reference_epsilon(plate: scenes.Plate, scale: float) -> float:
    """Planning directly on the true plate's boundary, at the picture's resolution."""
    ref = dg.plan_grasp_from_boundary(
        plate.densified(scale) / scale,
        dg.GraspParams(calibration=dg.Calibration(mm_per_px=scale)),
    )
    assert ref.found
    return true_epsilon(plate, [c.world_point for c in ref.contacts])  # type: ignore[misc]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


@pytest.mark.parametrize("name", ["L", "triangle", "gear"])
def test_tilted_scene_is_planned_on_the_true_plate(name: str) -> None:
    plate = _plate(name)
    result = dg.plan_grasp_from_image(
        picture(name), dg.GraspParams(calibration=dg.Calibration(homography=H))
    )
    assert result.found and result.plane is not None
    for c in result.contacts:
        assert c.world_point is not None and c.world_normal is not None
        dist, _, normal = plate.nearest(np.array(c.world_point))
        assert dist < 1.0
        assert _angle_deg(normal, np.array(c.world_normal)) < 4.0
        # The pixel fields stay in the picture: the contact lies on the plate's picture.
        on_picture = scenes.apply(H_CAMERA, np.array([c.world_point]))[0]
        assert np.hypot(*(np.array(c.point) - on_picture)) < 1e-6
    com = np.array(result.plane.center_of_mass)
    assert np.hypot(*(com - plate.centroid())) < 0.5
    eps = true_epsilon(plate, [c.world_point for c in result.contacts])  # type: ignore[misc]
    assert eps >= 0.9 * reference_epsilon(plate, result.plane.scale)
    doc = dg.result_to_dict(result)
    assert doc["frame"] == "world" and doc["units"] == "mm"
    assert doc["center_of_mass_world"] == [float(com[0]), float(com[1])]
    assert all("world" in c for c in doc["contacts"])


def test_planning_the_distorted_picture_gives_a_worse_grasp() -> None:
    """Without the homography the planner sees the perspective picture's shape."""
    ratios = []
    for plate in (p() for p in scenes.PLATES):
        img = picture(plate.name)
        flat = dg.plan_grasp_from_image(img)
        tilted = dg.plan_grasp_from_image(
            img, dg.GraspParams(calibration=dg.Calibration(homography=H))
        )
        mapped = scenes.apply(np.linalg.inv(H_CAMERA), np.array([c.point for c in flat.contacts]))
        e_flat = true_epsilon(plate, [tuple(p) for p in mapped])
        e_plane = true_epsilon(plate, [c.world_point for c in tilted.contacts])  # type: ignore[misc]
        print(
            f"{plate.name}: epsilon on the true plate {e_plane:.4f} with the homography, "
            f"{e_flat:.4f} without"
        )
        assert e_flat <= e_plane + 1e-9
        ratios.append(e_flat / e_plane)
    assert float(np.mean(ratios)) < 0.97


def test_mm_per_px_is_the_same_grasp_with_every_length_scaled() -> None:
    s = 0.2
    img = picture("L")
    plain = dg.plan_grasp_from_image(img)
    scaled = dg.plan_grasp_from_image(img, dg.GraspParams(calibration=dg.Calibration(mm_per_px=s)))
    assert [c.index for c in plain.contacts] == [c.index for c in scaled.contacts]
    assert [c.point for c in plain.contacts] == [c.point for c in scaled.contacts]
    for a, b in zip(plain.contacts, scaled.contacts, strict=True):
        assert b.world_point == pytest.approx((a.point[0] * s, a.point[1] * s), rel=1e-12)
        assert b.world_normal == a.normal and b.normal == a.normal
        assert b.dual == pytest.approx((a.dual[0] / s, a.dual[1] / s), rel=1e-12)
    assert scaled.quality.epsilon == plain.quality.epsilon
    assert scaled.quality.torque_scale == pytest.approx(plain.quality.torque_scale * s)
    assert plain.params.contact_tolerance is not None
    assert scaled.params.contact_tolerance == pytest.approx(
        plain.params.contact_tolerance * s, abs=1e-4
    )
    assert scaled.plane is not None
    assert scaled.plane.center_of_mass == pytest.approx(
        (plain.center_of_mass[0] * s, plain.center_of_mass[1] * s)
    )
    # A length given in mm is the same constraint as that length / s given in px.
    px = dg.plan_grasp_from_image(img, dg.GraspParams(min_contact_distance=300.0))
    mm = dg.plan_grasp_from_image(
        img,
        dg.GraspParams(min_contact_distance=300.0 * s, calibration=dg.Calibration(mm_per_px=s)),
    )
    assert [c.index for c in px.contacts] == [c.index for c in mm.contacts]
    assert mm.params.min_contact_distance == 300.0 * s


def test_barrel_distortion_is_undone_by_the_camera_model() -> None:
    cal = dg.Calibration(
        homography=H, camera_matrix=scenes.CAMERA, dist_coeffs=(-0.2, 0.0, 0.0, 0.0)
    )
    for plate in (p() for p in scenes.PLATES):
        result = dg.plan_grasp_from_image(
            picture(plate.name, -0.2), dg.GraspParams(calibration=cal)
        )
        assert result.found
        for c in result.contacts:
            assert plate.nearest(np.array(c.world_point))[0] < 1.5
            # Mapped back through the distortion: on the distorted picture of the plate.
            seen = scenes.distort(scenes.apply(H_CAMERA, np.array([c.world_point])), -0.2)[0]
            assert np.hypot(*(np.array(c.point) - seen)) < 1e-3


def test_chessboard_calibration_recovers_the_homography(tmp_path: Path) -> None:
    png = scenes.render_chessboard(origin=(-80.0, -50.0))
    doc = dg.calibrate_chessboard(png, (9, 6), 20.0)
    assert doc["reprojection_error_px"] < 0.5
    cal = dg.calibration_from_dict(doc)
    for plate in (p() for p in scenes.PLATES):
        pts = plate.densified()
        seen = scenes.apply(H_CAMERA, pts)
        # The board's frame: origin at its first inner corner, (-80, -50) on the table.
        err = np.hypot(*(cal.to_plane(seen) + np.array([-80.0, -50.0]) - pts).T)
        assert err.max() < 0.5
    board = tmp_path / "board.png"
    board.write_bytes(png)
    out = tmp_path / "cell-3.json"
    assert (
        main(
            [
                "calibrate",
                str(board),
                "--inner-corners",
                "9x6",
                "--square-mm",
                "20",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads(out.read_text())["homography"] == doc["homography"]
    part = tmp_path / "part.png"
    part.write_bytes(picture("L"))
    assert main([str(part), "--calibration", str(out)]) == 0


def test_a_picture_without_a_board_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(dg.NoChessboardError):
        dg.calibrate_chessboard(picture("L"), (9, 6), 20.0)
    path = tmp_path / "part.png"
    path.write_bytes(picture("L"))
    assert main(["calibrate", str(path), "--inner-corners", "9x6", "--square-mm", "20"]) == 2
    assert "no_chessboard" in capsys.readouterr().err
    assert main(["calibrate", str(path), "--inner-corners", "9by6", "--square-mm", "20"]) == 2


@pytest.mark.parametrize("corners", ["2x6", "9x2", "101x6", "0x0"])
def test_board_sizes_the_board_search_cannot_take_are_parameter_errors(corners: str) -> None:
    # OpenCV's search raises its own error below 3 x 3 (once a 500 of /v1/calibrate).
    with pytest.raises(dg.InvalidParameterError, match="inner_corners"):
        dg.calibrate_chessboard(picture("L"), dg.parse_inner_corners(corners), 20.0)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"homography": "1,2,3,2,4,6,0,0,1"}, "singular"),
        ({"homography": "1,0,0,0,1,0,0,0"}, "9 numbers"),
        ({"homography": "1,0,0,0,nan,0,0,0,1"}, "finite"),
        ({"homography": "1,0,0,0,1,x,0,0,1"}, "comma-separated"),
        ({"mm_per_px": "0"}, "mm_per_px"),
        ({"mm_per_px": "inf"}, "mm_per_px"),
        ({"mm_per_px": 0.1, "homography": "1,0,0,0,1,0,0,0,1"}, "one calibration form"),
        ({"camera_matrix": "1,1,0,0", "dist_coeffs": "0,0,0,0"}, "give one of those"),
        ({"mm_per_px": 1, "camera_matrix": "1,1,0,0"}, "together"),
        ({"mm_per_px": 1, "camera_matrix": "0,1,0,0", "dist_coeffs": "0,0,0,0"}, "fx"),
        ({"mm_per_px": 1, "camera_matrix": "1,1,0,0", "dist_coeffs": "0,0,0"}, "dist_coeffs"),
    ],
)
def test_invalid_calibrations_name_their_parameter(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(dg.InvalidParameterError, match=words):
        dg.calibration_from_options(**kwargs)  # type: ignore[arg-type]


def test_a_homography_through_the_horizon_is_refused() -> None:
    # W = 1 - x / 50 vanishes inside the square.
    cal = dg.Calibration(homography=(1, 0, 0, 0, 1, 0, -0.02, 0, 1))
    square = [(x, 0) for x in range(0, 100, 5)] + [(100, y) for y in range(0, 100, 5)]
    square += [(x, 100) for x in range(100, 0, -5)] + [(0, y) for y in range(100, 0, -5)]
    with pytest.raises(dg.InvalidParameterError, match="horizon"):
        dg.plan_grasp_from_boundary(np.array(square, float), dg.GraspParams(calibration=cal))


def test_a_result_is_reproduced_from_its_params() -> None:
    img = picture("triangle")
    first = dg.plan_grasp_from_image(
        img, dg.GraspParams(calibration=dg.Calibration(homography=H, name="cell-3"))
    )
    again = dg.plan_grasp_from_image(img, first.params)
    strip = lambda r: {k: v for k, v in dg.result_to_dict(r).items() if k != "timings_ms"}  # noqa: E731
    assert strip(first) == strip(again)
    # ... and from its JSON, as a log holds it.
    logged = json.loads(json.dumps(dg.result_to_dict(first)))["params"]
    params = dg.GraspParams(
        **{**logged, "calibration": dg.calibration_from_dict(logged["calibration"])}
    )
    assert strip(dg.plan_grasp_from_image(img, params))["contacts"] == strip(first)["contacts"]
    assert params.calibration is not None and params.calibration.name == "cell-3"


def test_a_mirroring_calibration_keeps_the_object_on_the_right() -> None:
    img = picture("L")
    mirror = (0.2, 0, 0, 0, -0.2, 240, 0, 0, 1)  # Y up: the plane is the picture mirrored
    result = dg.plan_grasp_from_image(
        img, dg.GraspParams(calibration=dg.Calibration(homography=mirror))
    )
    plain = dg.plan_grasp_from_image(img, dg.GraspParams(calibration=dg.Calibration(mm_per_px=0.2)))
    assert result.found and result.plane is not None
    assert result.plane.boundary.area > 0
    assert result.quality.epsilon == pytest.approx(plain.quality.epsilon, rel=0.05)


@pytest.mark.parametrize("width", [0.0, 6.0])
def test_finger_width_keeps_contacts_off_corners_and_apart(width: float) -> None:
    plate = _plate("L")
    result = dg.plan_grasp_from_image(
        picture("L"),
        dg.GraspParams(calibration=dg.Calibration(homography=H), finger_width=width),
    )
    assert result.found
    pts = [np.array(c.world_point) for c in result.contacts]
    corners = plate.outline
    near_corner = min(float(np.min(np.hypot(*(corners - p).T))) for p in pts)
    apart = min(float(np.hypot(*(a - b))) for i, a in enumerate(pts) for b in pts[i + 1 :])
    if width:
        assert near_corner >= width and apart >= width
        assert result.params.contact_tolerance is not None
        assert result.params.contact_tolerance >= width
        assert result.params.finger_width == width


def test_a_tolerance_below_the_finger_width_is_the_width() -> None:
    """A fingertip lands anywhere on its width: a smaller contact tolerance asked for is
    raised to it, in the search, the quality and the result's params alike."""
    img = picture("L")
    wide = dg.plan_grasp_from_image(img, dg.GraspParams(finger_width=12.0))
    asked = dg.plan_grasp_from_image(img, dg.GraspParams(finger_width=12.0, contact_tolerance=2))
    assert asked.params.contact_tolerance == 12.0
    assert [c.index for c in asked.contacts] == [c.index for c in wide.contacts]
    assert asked.quality.region_epsilon == wide.quality.region_epsilon
    # A larger tolerance than the width is kept as given.
    larger = dg.plan_grasp_from_image(img, dg.GraspParams(finger_width=4.0, contact_tolerance=9))
    assert larger.params.contact_tolerance == 9.0


@pytest.mark.parametrize(
    "calibration",
    [dg.Calibration(mm_per_px=0.5), dg.Calibration(homography=(0.5, 0, 0, 0, 0.5, 0, 0, 0, 1))],
    ids=["mm_per_px", "homography"],
)
def test_a_tolerance_below_the_finger_width_is_the_width_in_mm_too(
    calibration: dg.Calibration,
) -> None:
    """In the plane (mm) as in the picture: the result's params report the tolerance the
    search used, raised to the finger width; a larger one as given."""
    img = picture("L")
    asked = dg.GraspParams(finger_width=6.0, contact_tolerance=1.0, calibration=calibration)
    result = dg.plan_grasp_from_image(img, asked)
    assert (result.params.contact_tolerance, result.params.finger_width) == (6.0, 6.0)
    larger = dataclasses.replace(asked, finger_width=2.0, contact_tolerance=4.5)
    result = dg.plan_grasp_from_image(img, larger)
    assert (result.params.contact_tolerance, result.params.finger_width) == (4.5, 2.0)


def test_finger_width_is_validated() -> None:
    for bad in (-1.0, float("nan"), True):
        with pytest.raises(dg.InvalidParameterError, match="finger_width"):
            dg.GraspParams(finger_width=bad)  # type: ignore[arg-type]


def test_the_overlay_draws_a_calibrated_grasp_on_the_picture() -> None:
    result = dg.plan_grasp_from_image(
        picture("gear"), dg.GraspParams(calibration=dg.Calibration(homography=H)), keep_image=True
    )
    png = dg.render_overlay(result)
    assert png.startswith(b"\x89PNG")
    # The boundary drawn is the picture's: every point on the gear's picture.
    plate = _plate("gear")
    back = scenes.apply(np.linalg.inv(H_CAMERA), result.boundary.points)
    assert max(plate.nearest(p)[0] for p in back[::25]) < 0.5


def test_params_field_calibration_is_typed() -> None:
    with pytest.raises(dg.InvalidParameterError, match="calibration"):
        dg.GraspParams(calibration={"mm_per_px": 1})  # type: ignore[arg-type]
    assert "calibration" in [f.name for f in dataclasses.fields(dg.GraspParams)]


def _area_centroid(p: np.ndarray) -> tuple[float, np.ndarray]:
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    c = x * yn - xn * y
    a = 0.5 * c.sum()
    return abs(float(a)), np.array([((x + xn) * c).sum(), ((y + yn) * c).sum()]) / (6 * a)


def test_the_centre_of_mass_of_a_plate_with_a_hole_is_the_true_one() -> None:
    plate = _plate("L")
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    hole = np.column_stack((-30 + 12 * np.cos(t), 15 + 12 * np.sin(t)))
    (a_outer, c_outer), (a_hole, c_hole) = _area_centroid(plate.outline), _area_centroid(hole)
    true = (a_outer * c_outer - a_hole * c_hole) / (a_outer - a_hole)
    assert np.hypot(*(true - c_outer)) > 2.5  # the hole matters
    png = scenes.render(plate, holes=(hole,))
    result = dg.plan_grasp_from_image(png, dg.GraspParams(calibration=dg.Calibration(homography=H)))
    assert result.plane is not None
    assert np.hypot(*(np.array(result.plane.center_of_mass) - true)) < 0.2
    assert result.plane.boundary.area == pytest.approx(a_outer - a_hole, rel=0.01)


def test_an_overridden_centre_of_mass_is_a_point_seen_in_the_picture() -> None:
    seen = scenes.apply(H_CAMERA, np.array([[10.0, -5.0]]))[0]
    result = dg.plan_grasp_from_image(
        picture("L"),
        dg.GraspParams(calibration=dg.Calibration(homography=H)),
        center_of_mass=(float(seen[0]), float(seen[1])),
    )
    assert result.plane is not None
    assert result.plane.center_of_mass == pytest.approx((10.0, -5.0), abs=1e-6)
    assert result.center_of_mass == pytest.approx(tuple(seen), abs=1e-6)


def test_cli_calibration_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    part = tmp_path / "part.png"
    part.write_bytes(picture("triangle"))
    h = ",".join(map(repr, H))
    assert main([str(part), "--homography", h, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["frame"] == "world" and doc["params"]["calibration"]["homography"] == list(H)
    plate = _plate("triangle")
    assert all(plate.nearest(np.array(c["world"]["point"]))[0] < 1.0 for c in doc["contacts"])
    assert main([str(part), "--mm-per-px", "0.2"]) == 0
    assert "in the plane" in capsys.readouterr().out
    cell = tmp_path / "cell.json"
    cell.write_text(json.dumps({"mm_per_px": 0.2}))
    for bad in (
        ["--mm-per-px", "0.2", "--homography", h],
        ["--mm-per-px", "0.2", "--calibration", str(cell)],
        ["--homography", "1,2,3,2,4,6,0,0,1"],
        ["--homography", "1,0,0,0,1,0,0,0"],
        ["--mm-per-px", "nan"],
    ):
        assert main([str(part), *bad]) == 2
        assert "invalid_parameter" in capsys.readouterr().err


def test_any_homography_gives_a_result_or_a_parameter_error() -> None:
    """Random invertible matrices: an answer, or 422-type refusal, never another error."""
    rng = np.random.default_rng(7)
    png = picture("triangle")
    outcomes = set()
    for _ in range(12):
        h = tuple(float(v) for v in rng.normal(size=9))
        try:
            result = dg.plan_grasp_from_image(
                png, dg.GraspParams(calibration=dg.Calibration(homography=h))
            )
        except dg.InvalidParameterError as exc:
            outcomes.add("refused")
            assert "homography" in exc.detail or "calibration" in exc.detail
            continue
        outcomes.add("answered")
        json.dumps(dg.result_to_dict(result), allow_nan=False)
    assert outcomes == {"refused", "answered"}


# ------------------------------------- the frame stage under maps that expose each step
# An affine map with different x and y scales and a shear: each axis of the Jacobian, the
# normal's length and the flags' resampling give another answer when any is wrong. Under
# an affine map centroids map to centroids and areas scale by |det A|: exact references.
A_SHEAR = np.array([[0.21, 0.06], [-0.02, 0.37]])  # mm per px, det 0.0789
T_SHEAR = np.array([3.0, -2.0])
H_SHEAR = (*A_SHEAR[0], T_SHEAR[0], *A_SHEAR[1], T_SHEAR[1], 0.0, 0.0, 1.0)


def _plate_px() -> dg.Boundary:
    """A 120 x 80 px rectangle sampled at every px, away from the origin."""
    top = [(x, 40.0) for x in np.arange(30.0, 150.0)]
    right = [(150.0, y) for y in np.arange(40.0, 120.0)]
    bottom = [(x, 120.0) for x in np.arange(150.0, 30.0, -1.0)]
    left = [(30.0, y) for y in np.arange(120.0, 40.0, -1.0)]
    return dg.boundary_from_points(np.array(top + right + bottom + left))


@pytest.mark.parametrize("area_share", [0.995, 0.9], ids=["pixel count", "with holes"])
def test_the_centre_of_mass_maps_as_a_point_under_an_anisotropic_sheared_map(
    area_share: float,
) -> None:
    # The part's pixels' centre is off the outline's (a bore, or the pixel count): 0.995 of
    # the area goes through the Jacobian (a swapped column moves it by a mm), 0.9 through
    # the holes' lump.
    b = _plate_px()
    offset = np.array([4.0, -3.0])
    given = dataclasses.replace(
        b, center_of_mass=b.center_of_mass + offset, area=b.area * area_share
    )
    planned, frame = dg.boundary_to_plane(given, dg.Calibration(homography=H_SHEAR))
    true_com = A_SHEAR @ given.center_of_mass + T_SHEAR
    assert np.hypot(*(np.array(frame.center_of_mass) - true_com)) < 1e-6
    true_area = given.area * abs(float(np.linalg.det(A_SHEAR)))
    assert frame.boundary.area == pytest.approx(true_area, rel=1e-9)
    # planning units: the mean footprint of a pixel
    assert frame.scale == pytest.approx(np.sqrt(abs(float(np.linalg.det(A_SHEAR)))), rel=1e-9)
    np.testing.assert_allclose(planned.center_of_mass * frame.scale, true_com, atol=1e-6)
    # In planning units the area is the picture's again: the plane's over a footprint's.
    assert planned.area == pytest.approx(given.area, rel=1e-9)


def test_contact_normals_in_the_picture_are_unit_and_the_planes_mapped_back() -> None:
    result = dg.plan_grasp_from_boundary(
        _plate_px().points, dg.GraspParams(calibration=dg.Calibration(homography=H_SHEAR))
    )
    assert result.found and result.plane is not None
    inverse = np.linalg.inv(A_SHEAR)
    for c in result.contacts:
        n = np.array(c.normal)
        assert np.hypot(*n) == pytest.approx(1.0, abs=1e-9)
        assert c.world_normal is not None
        assert np.hypot(*c.world_normal) == pytest.approx(1.0, abs=1e-9)
        # a push along world_normal, seen in the picture
        seen = inverse @ np.array(c.world_normal)
        np.testing.assert_allclose(n, seen / np.hypot(*seen), atol=1e-6)


#: The same map mirrored (x to -x): the boundary is reversed to keep the object on the right.
H_MIRRORED = (-A_SHEAR[0, 0], -A_SHEAR[0, 1], T_SHEAR[0], *A_SHEAR[1], T_SHEAR[1], 0.0, 0.0, 1.0)


@pytest.mark.parametrize("h", [H_SHEAR, H_MIRRORED], ids=["sheared", "mirrored"])
def test_frame_flags_follow_the_nearest_source_point_when_resampled(
    h: tuple[float, ...],
) -> None:
    b = _plate_px()
    m = len(b.points)
    flags = np.zeros(m, bool)
    flags[17:61] = True  # along the top side, mid-side to mid-side
    flags[203:251] = True  # and along the bottom one
    cal = dg.Calibration(homography=h)
    planned, frame = dg.boundary_to_plane(dataclasses.replace(b, on_frame=flags), cal)
    assert planned.on_frame is not None and len(planned.on_frame) == m
    source = cal.to_plane(b.points)  # mm, the picture's points mapped
    resampled = planned.points * frame.scale
    assert np.abs(resampled - source).max() > 0.05  # the resampling moved them
    gaps = resampled[:, None, :] - source[None, :, :]
    nearest = np.argmin(np.hypot(gaps[..., 0], gaps[..., 1]), axis=1)
    np.testing.assert_array_equal(planned.on_frame, flags[nearest])


def test_contact_regions_end_on_the_picture_boundary_under_a_sheared_map() -> None:
    """Each contact region's end points (px) are the picture's boundary points at its end
    indices, x and y each in place, however the plane's map shears; its arc positions and
    its length are all in mm (the length is the arc from start to end)."""
    result = dg.plan_grasp_from_boundary(
        _plate_px().points,
        dg.GraspParams(calibration=dg.Calibration(homography=H_SHEAR), contact_regions=True),
    )
    assert result.found and result.contacts
    for c in result.contacts:
        assert c.region is not None
        for index, point in (
            (c.region.start_index, c.region.start_point),
            (c.region.end_index, c.region.end_point),
        ):
            assert point == tuple(result.boundary.points[index])
    unwrapped = [c.region for c in result.contacts if c.region and c.region.end > c.region.start]
    assert unwrapped
    for region in unwrapped:
        assert region.length == pytest.approx(region.end - region.start, rel=1e-9)


def test_the_area_centroid_is_the_polygons_not_its_points_mean() -> None:
    """The shoelace area and centroid of a 4 x 2 rectangle whose points crowd on its
    bottom and left sides: the centroid is the rectangle's centre (2, 1), not the mean of
    its points (11/7, 5/7), in both coordinates."""
    from dualgrasp._frame import _area_centroid

    pts = np.array([[0, 0], [1, 0], [2, 0], [4, 0], [4, 2], [0, 2], [0, 1]], dtype=np.float64)
    area, centroid = _area_centroid(pts)
    assert abs(area) == pytest.approx(8.0, rel=1e-12)
    np.testing.assert_allclose(centroid, [2.0, 1.0], rtol=0, atol=1e-12)
    assert np.abs(pts.mean(axis=0) - centroid).min() > 0.2  # the mean is elsewhere


def test_a_mirroring_map_of_a_part_under_a_square_mm_keeps_the_object_on_the_right() -> None:
    """However small the part in the plane (0.24 mm^2 here: 120 x 80 px at 5 um a px),
    a mirroring map is told by its area's sign and the outline reversed."""
    from dualgrasp._frame import _area_centroid

    s = 0.005
    mirror = dg.Calibration(homography=(s, 0.0, 0.0, 0.0, -s, 1.0, 0.0, 0.0, 1.0))
    planned, frame = dg.boundary_to_plane(_plate_px(), mirror)
    assert frame.boundary.area == pytest.approx(120 * 80 * s * s, rel=1e-9)
    assert _area_centroid(frame.boundary.points)[0] > 0  # the object on the right
    assert _area_centroid(planned.points)[0] > 0


def test_a_part_whose_area_in_the_plane_is_0_is_a_degenerate_shape() -> None:
    """A part of positive area in the picture whose mapped area comes out 0 (1e-320 px^2
    at 1 um a px underflows) is refused as a degenerate shape, not told a pixel covers
    0 mm (the scale check's message, which would be wrong: the calibration's is 1 um)."""
    side = 1e-160
    pts = np.array([[0.0, 0.0], [0.0, side], [side, side], [side, 0.0]])
    b = dg.boundary_from_points(pts)
    assert b.area > 0
    s = 1e-3
    with pytest.raises(dg.InvalidParameterError, match="degenerate shape"):
        dg.boundary_to_plane(b, dg.Calibration(homography=(s, 0, 0, 0, s, 0, 0, 0, 1)))


def test_a_boundary_of_no_area_in_the_picture_is_a_degenerate_shape() -> None:
    """A Boundary built by hand on collinear points (boundary_from_points refuses them),
    mapped by a perspective map whose rounding leaves its area a little off 0 in the
    plane: refused as a degenerate shape, for its area of 0 in the picture."""
    from dualgrasp._frame import _area_centroid

    pts = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.3, 3.3], [7.1, 7.1], [2.9, 2.9]])
    pts = pts * 13.7 + 5.0
    cal = dg.Calibration(homography=(*H_SHEAR[:6], 1e-4, 2e-4, 1.0))
    assert _area_centroid(pts)[0] == 0.0 and _area_centroid(cal.to_plane(pts))[0] != 0.0
    flat = dg.Boundary(points=pts, center_of_mass=pts.mean(axis=0), area=0.0)
    with pytest.raises(dg.InvalidParameterError, match="degenerate shape"):
        dg.boundary_to_plane(flat, cal)


def test_the_next_best_grasps_torque_scale_is_in_mm_as_the_grasps() -> None:
    """Under a calibration every alternative's torque scale is the part's in mm, the
    grasp's own (one part, one radius)."""
    result = dg.plan_grasp_from_boundary(
        _plate_px().points,
        dg.GraspParams(calibration=dg.Calibration(homography=H_SHEAR), alternatives=2),
    )
    assert result.found and result.alternatives
    for a in result.alternatives:
        assert a.quality.torque_scale == pytest.approx(result.quality.torque_scale, rel=1e-12)


def test_frame_flags_on_the_closing_segment_follow_its_nearer_end() -> None:
    """A resampled point on the outline's closing segment (last point back to the first)
    takes the flag of the nearer of its two ends, the first point past its middle: the
    segments of a mapped outline differ in length, and its closing one may be long.

    The outline's segments are 1, 1, 1, 4 and 5 long (12 in all), so twelve points
    resampled along it lie at arc lengths 0 to 11: 0 to 3 on points 0 to 3; 4 and 5 on
    the 4-long segment (3 to 7) up to its middle (a point at the middle keeps the start),
    point 3; 6 past it, point 4; 7 to 9 on the closing segment (7 to 12) up to its
    middle, point 4; 10 and 11 past it, point 0.
    """
    from dualgrasp._frame import _carry_flags

    src = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    dst = np.zeros((12, 2))  # only their number counts: they are evenly spaced along src
    nearer = [0, 1, 2, 3, 3, 3, 4, 4, 4, 4, 0, 0]
    for k in range(len(src)):
        flags = np.arange(len(src)) == k
        np.testing.assert_array_equal(_carry_flags(src, dst, flags), np.array(nearer) == k)


def test_the_lengths_a_profile_filled_in_are_reported_in_mm_to_1e_4() -> None:
    """With a calibration, every length the profile sized from the part (none given) is
    the px value times the scale, rounded to 1e-4 mm, in the result's params."""
    img = picture("L")
    s = 0.1234567
    px = dg.plan_grasp_from_image(img)
    mm = dg.plan_grasp_from_image(img, dg.GraspParams(calibration=dg.Calibration(mm_per_px=s)))
    checked = 0
    for name in ("contact_tolerance", "min_contact_distance", "finger_width"):
        v_px, v_mm = getattr(px.params, name), getattr(mm.params, name)
        if v_px is None or v_px == 0:
            continue
        want = round(v_px * s, 4)
        if name == "contact_tolerance":
            want = max(want, round(px.params.finger_width * s, 4))
        assert v_mm == want, name
        checked += 1
    assert checked >= 2
