"""The command line against the library: exit codes, JSON, summary, boundary files, errors."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_boundary, plan_grasp_from_image, render_overlay
from dualgrasp._cli import _parser, main
from dualgrasp._serialize import result_to_dict


def square_png(side: int = 50, pad: int = 10) -> bytes:
    img = np.zeros((side + 2 * pad, side + 2 * pad), np.uint8)
    img[pad : pad + side, pad : pad + side] = 255
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf.tobytes())


def ellipse_boundary() -> list[list[float]]:
    """An ellipse sampled counter-clockwise on screen (the CLI must normalise it)."""
    t = np.linspace(0, 2 * np.pi, 240, endpoint=False)
    points: list[list[float]] = np.column_stack(
        (100 + 60 * np.cos(t), 80 - 35 * np.sin(t))
    ).tolist()
    return points


def without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    out = dict(doc)
    assert set(out.pop("timings_ms")) >= {"decode", "boundary", "search", "total"}
    return out


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def square(tmp_path: Path) -> Path:
    path = tmp_path / "square.png"
    path.write_bytes(square_png())
    return path


def test_json_equals_the_library_result(square: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run([str(square), "--json"], capsys)
    doc = json.loads(out)
    expected = result_to_dict(plan_grasp_from_image(square.read_bytes()))
    assert code == 0
    assert without_timings(doc) == without_timings(expected)
    assert doc["found"] is True and len(doc["contacts"]) == 4
    assert "dual_points" not in doc


def test_json_field_names_are_the_service_ones(
    square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, out, _ = run([str(square), "--json", "--dual-points"], capsys)
    doc = json.loads(out)
    assert {"found", "condition", "contacts", "center_of_mass", "quality", "search"} <= set(doc)
    assert {"timings_ms", "reason", "params", "dual_points"} <= set(doc)
    assert set(doc["contacts"][0]) == {"index", "point", "normal", "dual", "sign"}
    # A contact's independent region is there when asked for.
    _, out, _ = run([str(square), "--json", "--contact-regions"], capsys)
    contact = json.loads(out)["contacts"][0]
    assert set(contact) == {"index", "point", "normal", "dual", "sign", "region"}
    assert {"epsilon", "torque_scale"} <= set(doc["quality"])
    assert {"tested", "tested_positive", "tested_negative", "candidates", "boundary_points"} <= set(
        doc["search"]
    )
    assert set(doc["params"]) == {f.name for f in dataclasses.fields(GraspParams)}
    result = plan_grasp_from_image(square.read_bytes())
    assert len(doc["dual_points"]) == len(result.candidates)
    assert [p["index"] for p in doc["dual_points"]] == result.candidates.index.tolist()
    assert [p["sign"] for p in doc["dual_points"]] == result.candidates.sign.tolist()
    # The contacts are among the candidates, with the same dual point and sign.
    by_index = {p["index"]: p for p in doc["dual_points"]}
    for c in doc["contacts"]:
        assert by_index[c["index"]]["dual"] == c["dual"]
        assert by_index[c["index"]]["sign"] == c["sign"]


def test_human_summary_lists_the_four_contacts(
    square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = run([str(square)], capsys)
    result = plan_grasp_from_image(square.read_bytes())
    assert code == 0
    assert f"grasp found: {result.condition} condition" in out
    assert f"epsilon {result.quality.epsilon:.4f}" in out
    for k, c in enumerate(result.contacts, start=1):
        assert (
            f"  contact {k}: index {c.index:>5}  point ({c.point[0]:8.2f}, {c.point[1]:8.2f})"
            f"  normal ({c.normal[0]:+.3f}, {c.normal[1]:+.3f})  sign {c.sign:+d}"
        ) in out.splitlines()
    s = result.search
    assert f"tested {s.tested} of {s.candidates} candidates" in out
    assert f"({s.tested_positive} positive, {s.tested_negative} negative)" in out
    assert " ms" in out.splitlines()[-1]


def test_every_param_is_an_option_and_reaches_the_planner(
    square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    options = {o for a in _parser()._actions for o in a.option_strings}
    for f in dataclasses.fields(GraspParams):
        assert "--" + f.name.replace("_", "-") in options
    argv = [str(square), "--json", "--profile", "paper", "--neighbors", "6"]
    argv += ["--max-fit-error", "0.5", "--margin", "0.05", "--select", "best"]
    argv += ["--min-quality", "0.01", "--min-contact-distance", "3", "--com-inside"]
    argv += ["--threshold", "128", "--no-invert", "--center-of-mass", "30.5", "36"]
    code, out, _ = run(argv, capsys)
    doc = json.loads(out)
    given: dict[str, Any] = {
        "profile": "paper",
        "neighbors": 6,
        "max_fit_error": 0.5,
        "margin": 0.05,
        "select": "best",
        "min_quality": 0.01,
        "min_contact_distance": 3.0,
        "com_inside": True,
        "threshold": 128,
        "invert": False,
    }
    params = GraspParams(**{k: v for k, v in given.items() if k in doc["params"]})
    expected = plan_grasp_from_image(square.read_bytes(), params, center_of_mass=(30.5, 36.0))
    for name, value in given.items():
        if name in doc["params"]:
            assert doc["params"][name] == value, name
    assert doc["center_of_mass"] == [30.5, 36.0]
    assert without_timings(doc) == without_timings(result_to_dict(expected))
    assert code == (0 if expected.found else 1)


def test_invert_selects_the_other_class(square: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = run([str(square), "--json", "--invert"], capsys)
    doc = json.loads(out)
    assert doc["params"]["invert"] is True
    # The dark frame around the square is now the object: its outer boundary is longer.
    auto = plan_grasp_from_image(square.read_bytes())
    assert doc["search"]["boundary_points"] > auto.search.boundary_points


def test_no_grasp_exits_1_with_the_reason(square: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run([str(square), "--min-quality", "0.99"], capsys)
    result = plan_grasp_from_image(square.read_bytes(), GraspParams(min_quality=0.99))
    assert not result.found and result.reason
    assert code == 1
    assert out.startswith(f"no grasp: {result.reason}")
    code, out, _ = run([str(square), "--min-quality", "0.99", "--json"], capsys)
    doc = json.loads(out)
    assert code == 1 and doc["found"] is False and doc["contacts"] == []
    assert doc["reason"] == result.reason


def test_overlay_file_is_the_library_overlay(
    square: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_png = tmp_path / "out.png"
    code, _, _ = run([str(square), "--overlay", str(out_png)], capsys)
    assert code == 0
    expected = render_overlay(plan_grasp_from_image(square.read_bytes(), keep_image=True))
    assert out_png.read_bytes() == expected
    # No grasp: the overlay is still written, and the exit code still says 1.
    code, _, _ = run([str(square), "--min-quality", "0.99", "--overlay", str(out_png)], capsys)
    assert code == 1
    assert out_png.read_bytes() != expected
    assert cv2.imdecode(np.frombuffer(out_png.read_bytes(), np.uint8), cv2.IMREAD_COLOR) is not None


@pytest.mark.parametrize("fmt", ["json", "json-object", "txt", "csv"])
def test_boundary_file(fmt: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    points = ellipse_boundary()
    if fmt == "json":
        path = tmp_path / "b.json"
        path.write_text(json.dumps(points))
    elif fmt == "json-object":
        path = tmp_path / "b.json"
        path.write_text(json.dumps({"boundary": points}))
    elif fmt == "txt":
        path = tmp_path / "b.txt"
        path.write_text("# x y\n" + "\n".join(f"{x!r}\t{y!r}" for x, y in points) + "\n\n")
    else:
        path = tmp_path / "b.csv"
        path.write_text("\n".join(f"{x!r}, {y!r}" for x, y in points))
    code, out, _ = run(["--boundary", str(path), "--json"], capsys)
    expected = plan_grasp_from_boundary(points)
    doc = json.loads(out)
    assert without_timings(doc) == without_timings(result_to_dict(expected))
    assert doc["orientation_reversed"] is True
    assert code == (0 if expected.found else 1)


def test_boundary_json_centre_of_mass_and_its_override(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "b.json"
    path.write_text(json.dumps({"boundary": ellipse_boundary(), "center_of_mass": [110, 85]}))
    _, out, _ = run(["--boundary", str(path), "--json"], capsys)
    assert json.loads(out)["center_of_mass"] == [110.0, 85.0]
    _, out, _ = run(["--boundary", str(path), "--json", "--center-of-mass", "95", "78"], capsys)
    assert json.loads(out)["center_of_mass"] == [95.0, 78.0]


@pytest.mark.parametrize(
    ("name", "content", "code"),
    [
        ("bad.txt", "1 2\n3 4 5\n", "invalid_boundary"),
        ("bad.txt", "1 2\nx y\n", "invalid_boundary"),
        ("bad.json", "[[1, 2], [3]]", "invalid_boundary"),
        ("bad.json", "{not json", "invalid_boundary"),
        ("bad.json", '{"points": []}', "invalid_boundary"),
        ("short.txt", "0 0\n1 0\n0 0\n", "invalid_boundary"),  # the library: too few points
    ],
)
def test_bad_boundary_file_exits_2(
    name: str, content: str, code: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / name
    path.write_text(content)
    status, out, err = run(["--boundary", str(path)], capsys)
    assert status == 2
    assert out == ""
    assert err.startswith(f"error: {code}: ")


def test_bad_input_exits_2_with_the_library_code(
    tmp_path: Path, square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"this is not an image at all")
    status, _, err = run([str(junk)], capsys)
    assert status == 2 and err.startswith("error: unsupported_image: ")
    blank = tmp_path / "blank.png"
    blank.write_bytes(cv2.imencode(".png", np.zeros((40, 40), np.uint8))[1].tobytes())
    status, _, err = run([str(blank)], capsys)
    assert status == 2 and err.startswith("error: no_object: ")
    status, _, err = run([str(square), "--neighbors", "7"], capsys)
    assert status == 2 and err.startswith("error: invalid_parameter: ")
    status, _, err = run([str(tmp_path / "missing.png")], capsys)
    assert status == 2 and err.startswith("error: io_error: ")


@pytest.mark.parametrize(
    "argv",
    [[], ["a.png", "--boundary", "b.txt"], ["a.png", "--neighbors", "ten"], ["a.png", "--bogus"]],
)
def test_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    status, out, err = run(argv, capsys)
    assert status == 2
    assert out == "" and "usage:" in err


def test_python_dash_m_runs_the_cli(square: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "dualgrasp", str(square), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    expected = result_to_dict(plan_grasp_from_image(square.read_bytes()))
    assert without_timings(doc) == without_timings(expected)


def test_help_gives_the_unit_of_max_fit_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    start = text.rindex("--max-fit-error MAX_FIT_ERROR")  # the entry, not the usage line
    entry = text[start : text.index("--margin MARGIN", start)]
    assert "px^2" in entry and "degrees" in entry


def test_help_names_the_calibrate_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "dualgrasp calibrate CHESSBOARD --inner-corners" in text
    assert main(["calibrate", "--help"]) == 0  # and the subcommand's own help is there
    assert "--square-mm" in capsys.readouterr().out


def test_cell_constraints_options(square: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--keep-out (repeated, both forms), --max-span and --min-region reach the planner and
    come back in params."""
    argv = [str(square), "--json", "--keep-out", "0,0,20,10"]
    argv += ["--keep-out", "[[60, 60], [70, 60], [70, 70]]", "--max-span", "500"]
    argv += ["--min-region", "1.5"]
    code, out, _ = run(argv, capsys)
    doc = json.loads(out)
    zones = [[0.0, 0.0, 20.0, 10.0], [[60.0, 60.0], [70.0, 60.0], [70.0, 70.0]]]
    assert doc["params"]["keep_out"] == zones
    assert doc["params"]["max_span"] == 500.0
    assert doc["params"]["min_region"] == 1.5
    params = GraspParams(
        keep_out=((0, 0, 20, 10), ((60, 60), (70, 60), (70, 70))), max_span=500.0, min_region=1.5
    )
    expected = plan_grasp_from_image(square.read_bytes(), params)
    assert without_timings(doc) == without_timings(result_to_dict(expected))
    assert code == (0 if expected.found else 1)
    code, _, err = run([str(square), "--keep-out", "1,2,3"], capsys)
    assert code == 2
    assert "keep_out[0]" in err


def small_board_png(square: int = 24) -> bytes:
    """A flat 6 x 4 inner-corner chessboard (7 x 5 squares of ``square`` px) on a white
    margin: found and calibrated in milliseconds."""
    cols, rows = 7, 5
    img = np.full(((rows + 2) * square, (cols + 2) * square), 255, np.uint8)
    for i in range(cols):
        for j in range(rows):
            if (i + j) % 2 == 0:
                y, x = (j + 1) * square, (i + 1) * square
                img[y : y + square, x : x + square] = 0
    ok, buf = cv2.imencode(".png", cv2.GaussianBlur(img, (5, 5), 1.0))
    assert ok
    return bytes(buf.tobytes())


def test_calibrate_prints_the_librarys_calibration_as_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``dualgrasp calibrate BOARD`` (the subcommand's own arguments, after its name)
    prints calibrate_chessboard's document, as JSON indented by 2, and --out writes the
    same text."""
    from dualgrasp import calibrate_chessboard

    board = tmp_path / "board.png"
    board.write_bytes(small_board_png())
    argv = ["calibrate", str(board), "--inner-corners", "6x4", "--square-mm", "10"]
    code, out, _ = run(argv, capsys)
    assert code == 0
    doc = calibrate_chessboard(board.read_bytes(), (6, 4), 10.0)
    assert out == json.dumps(doc, indent=2) + "\n"
    target = tmp_path / "cell.json"
    assert run([*argv, "--out", str(target)], capsys)[0] == 0
    assert target.read_text(encoding="utf-8") == out


def test_the_summary_lists_each_contact_in_the_plane_numbered_from_1(
    square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = run([str(square), "--mm-per-px", "0.5"], capsys)
    assert code == 0
    from dualgrasp import Calibration

    result = plan_grasp_from_image(
        square.read_bytes(), GraspParams(calibration=Calibration(mm_per_px=0.5))
    )
    lines = [line.strip() for line in out.splitlines() if "in the plane:" in line]
    assert len(lines) == 4
    for k, (line, c) in enumerate(zip(lines, result.contacts, strict=True), start=1):
        assert c.world_point is not None and c.world_normal is not None
        assert line.startswith(f"contact {k} in the plane: ")
        assert f"{c.world_point[0]:8.2f}, {c.world_point[1]:8.2f}) mm" in line
        assert f"normal ({c.world_normal[0]:+.3f}, {c.world_normal[1]:+.3f})" in line


def test_help_gives_each_options_default_and_none_where_there_is_none(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    start = text.rindex("--max-objects MAX_OBJECTS")
    assert "(default: 64)" in text[start : start + 400]
    assert "(default: None)" not in text


def test_the_summary_says_a_counter_clockwise_boundary_was_reversed(
    tmp_path: Path, square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A boundary given counter-clockwise on screen is planned reversed, and the summary
    says so; a picture's own outline (clockwise) is not reversed, and it says nothing."""
    path = tmp_path / "b.json"
    path.write_text(json.dumps(ellipse_boundary()))
    note = "boundary given counter-clockwise on screen: reversed"
    _, out, _ = run(["--boundary", str(path)], capsys)
    assert note in out.splitlines()
    _, out, _ = run([str(square)], capsys)
    assert note not in out


def test_the_summary_lists_every_part_with_its_own_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With --objects all, the summary names the part planned among how many, then each
    part's box and its own result, as the library planned them."""
    img = np.zeros((120, 220), np.uint8)
    img[20:80, 20:80] = 255
    img[30:100, 120:200] = 255
    ok, buf = cv2.imencode(".png", img)
    assert ok
    path = tmp_path / "two.png"
    path.write_bytes(buf.tobytes())
    code, out, _ = run([str(path), "--objects", "all"], capsys)
    result = plan_grasp_from_image(path.read_bytes(), GraspParams(objects="all"))
    assert code == 0 and result.object is not None
    assert len(result.objects) == len(result.object_results) == 2
    lines = out.splitlines()
    p = result.object
    assert f"part {p.id} of 2: bbox {list(p.bbox)}, area {p.area} px" in lines
    for part, r in zip(result.objects, result.object_results, strict=True):
        assert r.found
        want = f"  part {part.id}: bbox {list(part.bbox)}: grasp, epsilon {r.quality.epsilon:.4f}"
        assert want in lines


def test_pretty_json_indents_two_spaces_a_level_and_keeps_short_containers_on_a_line() -> None:
    """--json's layout: a container that fits in 96 characters at its indent stays on one
    line, a longer one has one item a line, indented two spaces deeper than its opener."""
    from dualgrasp._cli import _pretty_json

    doc = {"point": [1.5, 2.5], "long": [list(range(20)), list(range(20, 40))]}
    text = _pretty_json(doc)
    assert json.loads(text) == doc
    # A list in a list, each too long for one line: its items four levels in.
    nested = _pretty_json({"deep": [[list(range(20)), list(range(20, 40))]]})
    assert nested.splitlines()[2:7] == [
        "    [",
        f"      {json.dumps(list(range(20)))},",
        f"      {json.dumps(list(range(20, 40)))}",
        "    ]",
        "  ]",
    ]
    assert text.splitlines() == [
        "{",
        '  "point": [1.5, 2.5],',
        '  "long": [',
        f"    {json.dumps(list(range(20)))},",  # 70 characters: fits at its indent
        f"    {json.dumps(list(range(20, 40)))}",
        "  ]",
        "}",
    ]


def test_an_option_without_a_help_of_its_own_has_its_fields_first_sentence(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--min-area has no help written in the CLI: its help is the first sentence of its
    field's entry in GraspParams' docstring, without the rest."""
    first = "Smallest part (px^2); smaller regions are specks, not parts"
    doc = " ".join((GraspParams.__doc__ or "").split())
    assert f"min_area : int or None {first}. " in doc
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"--min-area MIN_AREA {first} --max-objects" in text


def test_calibrate_a_board_file_that_cannot_be_read_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A chessboard picture that cannot be read is an io_error on stderr, exit status 2."""
    argv = ["calibrate", str(tmp_path / "missing.png"), "--inner-corners", "6x4"]
    code, out, err = run([*argv, "--square-mm", "10"], capsys)
    assert code == 2 and out == ""
    assert err.startswith("error: io_error: ") and "missing.png" in err


def test_pretty_json_counts_the_indent_in_the_96_characters_a_line_may_take() -> None:
    """A container stays on one line when its text plus its indent (two spaces a level)
    is 96 characters at most: 92 characters fit two levels in (4 spaces), 94 do not,
    and 96 fit at the top."""
    from dualgrasp._cli import _pretty_json

    fits, too_long, widest = ["x" * 88], ["x" * 90], ["x" * 92]  # 92, 94, 96 as JSON
    assert [len(json.dumps(v)) for v in (fits, too_long, widest)] == [92, 94, 96]
    assert _pretty_json(fits, 2) == json.dumps(fits)
    assert _pretty_json(too_long, 2) == "[\n" + "      " + json.dumps("x" * 90) + "\n    ]"
    assert _pretty_json(widest, 0) == json.dumps(widest)


def test_an_options_help_with_a_percent_sign_is_printed_as_written(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """argparse reads % in a help as a format: a help text holding one (a share) is
    escaped, and printed as written."""
    from dualgrasp import _cli

    monkeypatch.setitem(_cli._PARAM_HELP, "threshold", "grey level; 50 % is mid-grey")
    assert main(["--help"]) == 0
    assert "grey level; 50 % is mid-grey" in " ".join(capsys.readouterr().out.split())


def test_the_summary_gives_the_torque_scale_in_the_answers_unit(
    square: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """px without a calibration, mm with one (the torque scale is a length)."""
    _, out, _ = run([str(square)], capsys)
    assert out.splitlines()[0].endswith(" px)")
    _, out, _ = run([str(square), "--mm-per-px", "0.5"], capsys)
    assert out.splitlines()[0].endswith(" mm)")
