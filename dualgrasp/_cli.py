"""Command line: ``dualgrasp IMAGE [--json] [--overlay out.png]`` (a thin adapter), and
``dualgrasp calibrate CHESSBOARD.png --inner-corners 9x6 --square-mm 25 [--out cell.json]``.

Exit status: 0 grasp found, 1 no grasp, 2 bad input or usage. Coordinates and units as in
``docs/conventions.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._calibration import Calibration, calibration_from_dict, calibration_from_options
from ._chessboard import calibrate_chessboard, parse_inner_corners
from ._errors import DualGraspError, InvalidBoundaryError, InvalidParameterError
from ._keepout import parse_zones
from ._overlay import render_overlay
from ._planner import plan_grasp_from_boundary, plan_grasp_from_image
from ._serialize import result_to_dict
from ._types import GraspParams, GraspResult

__all__ = ["main"]

EXIT_FOUND = 0
EXIT_NO_GRASP = 1
EXIT_BAD_INPUT = 2


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit status instead of exiting (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["calibrate"]:
        return _calibrate_main(argv[1:])
    parser = _parser()
    try:
        args = parser.parse_args(argv)
        if args.image is None and args.boundary is None and args.mask is None:
            parser.error("one of the arguments IMAGE --boundary --mask is required")
        if args.boundary is not None and (args.mask, args.roi, args.at) != (None, None, None):
            parser.error("--mask, --roi and --at apply to an image, not to --boundary")
    except SystemExit as exc:  # usage errors (2) and --help / --version (0)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        result = _run(args)
    except DualGraspError as exc:
        print(f"error: {exc.code}: {exc.detail}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"error: io_error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        text = _pretty_json(result_to_dict(result, include_dual_points=args.dual_points))
    else:
        text = _summary(result)
    try:
        print(text, flush=True)
    except BrokenPipeError:  # `dualgrasp ... | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return EXIT_FOUND if result.found else EXIT_NO_GRASP


def _run(args: argparse.Namespace) -> GraspResult:
    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(GraspParams)
        if f.name != "calibration" and getattr(args, f.name) is not None
    }
    if args.keep_out is not None:
        given["keep_out"] = parse_zones(args.keep_out)
    params = GraspParams(**given, calibration=_calibration(args))
    com: list[float] | None = args.center_of_mass
    if args.boundary is not None:
        points, file_com = _read_boundary_file(Path(args.boundary))
        result = plan_grasp_from_boundary(
            points, params, center_of_mass=com if com is not None else file_com
        )
    else:
        mask = Path(args.mask).read_bytes() if args.mask is not None else None
        if args.image is None and mask is not None:
            data = mask  # a mask alone is planned as the picture
        else:
            data = sys.stdin.buffer.read() if args.image == "-" else Path(args.image).read_bytes()
        result = plan_grasp_from_image(
            data,
            params,
            center_of_mass=com,
            keep_image=args.overlay is not None,
            mask=mask,
            roi=args.roi,
            at=args.at,
        )
    if args.overlay is not None:
        Path(args.overlay).write_bytes(render_overlay(result))
    return result


# --- arguments ----------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="dualgrasp",
        description=(
            "Four frictionless grasping points for a planar part, from its image or its "
            "boundary (x = column, y = row, px; see docs/conventions.md). Exit status: "
            "0 grasp found, 1 no grasp, 2 bad input."
        ),
        epilog=(
            "subcommand: dualgrasp calibrate CHESSBOARD --inner-corners 9x6 --square-mm 25 "
            "[--out FILE.json] writes the calibration of a cell's camera from one picture of "
            "a chessboard, for --calibration FILE.json (dualgrasp calibrate --help)."
        ),
    )
    source = parser.add_mutually_exclusive_group(required=False)
    source.add_argument(
        "image", nargs="?", metavar="IMAGE", help="PNG, JPEG, BMP, TIFF or WebP file; - for stdin"
    )
    source.add_argument(
        "--boundary",
        metavar="FILE",
        help=(
            "ordered boundary instead of an image: .json (a list of [x, y], or "
            '{"boundary": [[x, y], ...], "center_of_mass": [x, y]}) or text with two '
            "columns x y per line (# starts a comment)"
        ),
    )
    parser.add_argument("--json", action="store_true", help="print the full result as JSON")
    parser.add_argument(
        "--dual-points",
        action="store_true",
        help="with --json, also list every candidate's dual point and sign",
    )
    parser.add_argument("--overlay", metavar="OUT.png", help="write the overlay PNG here")
    parser.add_argument(
        "--center-of-mass",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="override the centre of mass (px), for parts of non-uniform density",
    )
    parser.add_argument(
        "--mask",
        metavar="MASK.png",
        help="segmentation made elsewhere, of the image's size: the 1s of a 0/1 mask, else "
        "from half the range up (>= 128 in 8 bits) are part (no thresholding then); alone, "
        "without IMAGE, it is planned as the picture",
    )
    parser.add_argument(
        "--roi",
        nargs=4,
        type=int,
        metavar=("X", "Y", "W", "H"),
        help="work area (px): only this rectangle is looked at; its edge cuts parts",
    )
    parser.add_argument(
        "--at",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="plan the part at this pixel (else the nearest within 20 px)",
    )
    params = parser.add_argument_group(
        "planner parameters (GraspParams; unset ones take the profile's value)"
    )
    _add_param_options(params)
    params.add_argument(
        "--keep-out",
        dest="keep_out",
        action="append",
        default=None,
        metavar="ZONE",
        help="a keep-out zone no finger may touch, repeatable: X,Y,W,H (a rectangle) or "
        "JSON ([x, y, w, h], [[x, y], ...] a polygon, or a list of zones); px, mm with a "
        "calibration (see docs/conventions.md)",
    )
    calibration = parser.add_argument_group(
        "calibration: plan in the part's plane, in mm (at most one of --mm-per-px, "
        "--homography, --calibration; see docs/conventions.md)"
    )
    calibration.add_argument(
        "--mm-per-px", type=float, metavar="S", help="mm per px (camera looking straight down)"
    )
    calibration.add_argument(
        "--homography",
        metavar="H11,...,H33",
        help="row-major 3 x 3 matrix from pixel (x, y, 1) to the plane (X, Y, W), mm",
    )
    calibration.add_argument(
        "--camera-matrix", metavar="FX,FY,CX,CY", help="undo lens distortion first (px)"
    )
    calibration.add_argument(
        "--dist-coeffs", metavar="K1,K2,P1,P2[,K3]", help="OpenCV's distortion coefficients"
    )
    calibration.add_argument(
        "--calibration",
        metavar="FILE.json",
        help="a calibration file (the output of dualgrasp calibrate); a picture of another "
        "size than its image_size is refused",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return parser


def _add_param_options(group: argparse._ArgumentGroup) -> None:
    """One option per :class:`GraspParams` field, typed from its annotation.

    Generated so that a new parameter cannot be forgotten here; an annotation this
    function does not know raises ``TypeError`` (a test builds the parser).
    """
    hints = typing.get_type_hints(GraspParams)
    helps = _param_help()
    for f in dataclasses.fields(GraspParams):
        if f.name in ("calibration", "keep_out"):  # their own options: _calibration, below
            continue
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        help_text = helps.get(f.name, "see GraspParams")
        if default is not None:
            help_text = f"{help_text} (default: {default})"
        kind, choices = _option_kind(hints[f.name])
        if kind is bool:
            group.add_argument(
                flag,
                dest=f.name,
                action=argparse.BooleanOptionalAction,
                default=None,
                help=help_text,
            )
        elif choices is not None:
            group.add_argument(flag, dest=f.name, choices=choices, default=None, help=help_text)
        else:
            group.add_argument(
                flag,
                dest=f.name,
                type=kind,
                default=None,
                metavar=f.name.upper(),
                help=help_text,
            )


def _option_kind(annotation: Any) -> tuple[type, list[str] | None]:
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType) and len(args) == 1:
        return _option_kind(args[0])
    if origin is typing.Literal:
        return str, [str(a) for a in args]
    if annotation in (bool, int, float, str):
        return typing.cast(type, annotation), None
    raise TypeError(f"no command-line option type for GraspParams annotation {annotation!r}")


# Short help for the command line; a parameter missing here falls back to the first
# sentence of its GraspParams docstring entry.
_PARAM_HELP = {
    "profile": "paper: the paper's method as published (Appendix search); robust: "
    "sub-pixel, size-scaled normals, best-quality group, quality floor",
    "neighbors": "n of paper 3.2: neighbours in the tangent fit (n + 1 points; even, 2-200)",
    "max_fit_error": "fit error threshold e_r: points at or above it are not candidates; "
    "in px^2 with --profile paper (default 1), in degrees of bend with robust (default "
    "from the part's size)",
    "margin": "security margin in [0, 1): accept a group only if its epsilon reaches it",
    "select": "first: the first group in the d order (the Appendix); best: highest epsilon",
    "min_quality": "quality floor in [0, 1): return a grasp only if its epsilon reaches it",
    "min_contact_distance": "smallest distance between two contacts (px), e.g. finger width",
    "com_inside": "require the centre of mass inside the quadrilateral of the contacts",
    "max_span": "the hand's reach: no two contacts farther apart (px, mm with a calibration)",
    "min_region": "smallest independent contact region at every contact, as arc length "
    "(px, mm with a calibration)",
    "threshold": "fixed grey-level threshold in the image's own range; Otsu's by default",
    "invert": "object is the dark (--invert) or bright (--no-invert) class; by default "
    "the class dominating the image border is background",
}


def _param_help() -> dict[str, str]:
    doc = GraspParams.__doc__ or ""
    out: dict[str, str] = {}
    for match in re.finditer(r"^    (\w+) : [^\n]*\n((?:        [^\n]*\n?)+)", doc, re.M):
        text = re.sub(r":\w+:|`", "", " ".join(match.group(2).split()))
        out[match.group(1)] = re.split(r"(?<=[^.]\.)\s", text, maxsplit=1)[0].rstrip(".")
    out.update(_PARAM_HELP)
    return {k: v.replace("%", "%%") for k, v in out.items()}


def _calibration(args: argparse.Namespace) -> Calibration | None:
    inline = calibration_from_options(
        mm_per_px=args.mm_per_px,
        homography=args.homography,
        camera_matrix=args.camera_matrix,
        dist_coeffs=args.dist_coeffs,
    )
    if args.calibration is None:
        return inline
    if inline is not None:
        raise InvalidParameterError(
            "give one calibration form: --mm-per-px, --homography or --calibration"
        )
    path = Path(args.calibration)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InvalidParameterError(f"{path.name}: not valid JSON ({exc})") from None
    return calibration_from_dict(doc, name=path.stem)


# --- calibrate ----------------------------------------------------------------------


def _calibrate_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="dualgrasp calibrate",
        description=(
            "Homography of a chessboard's plane from one picture of it, as a calibration "
            "file (origin at the first inner corner, X along its row, mm). Lay the board "
            "where the parts lie. Exit status: 0 written, 2 board not found or bad input."
        ),
    )
    parser.add_argument("image", metavar="CHESSBOARD", help="picture of the board; - for stdin")
    parser.add_argument(
        "--inner-corners",
        required=True,
        metavar="COLSxROWS",
        help="inner corners per row and per column, e.g. 9x6 for a board of 10 x 7 squares",
    )
    parser.add_argument("--square-mm", required=True, type=float, help="side of a square (mm)")
    parser.add_argument("--note", help="a note stored in the file")
    parser.add_argument("--out", metavar="FILE.json", help="write here instead of stdout")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        data = sys.stdin.buffer.read() if args.image == "-" else Path(args.image).read_bytes()
        doc = calibrate_chessboard(
            data, parse_inner_corners(args.inner_corners), args.square_mm, note=args.note
        )
    except DualGraspError as exc:
        print(f"error: {exc.code}: {exc.detail}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"error: io_error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    text = json.dumps(doc, indent=2) + "\n"
    if args.out is not None:
        try:
            Path(args.out).write_text(text, encoding="utf-8")
        except OSError as exc:
            print(f"error: io_error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(
            f"wrote {args.out}: reprojection error {doc['reprojection_error_px']:.3f} px",
            file=sys.stderr,
        )
    else:
        print(text, end="")
    return EXIT_FOUND


# --- boundary files -----------------------------------------------------------------


def _read_boundary_file(path: Path) -> tuple[NDArray[np.float64], list[float] | None]:
    """Points (and the centre of mass, if the JSON gives one) of a boundary file."""
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix.lower() == ".json":
        return _boundary_from_json(text, path.name)
    return _boundary_from_text(text, path.name), None


def _boundary_from_json(text: str, name: str) -> tuple[NDArray[np.float64], list[float] | None]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidBoundaryError(f"{name}: not valid JSON ({exc})") from None
    com = None
    if isinstance(doc, dict):
        if "boundary" not in doc:
            raise InvalidBoundaryError(f'{name}: a JSON object needs a "boundary" member')
        com = doc.get("center_of_mass")
        doc = doc["boundary"]
        if com is not None:
            com = _pair(com, f"{name}: center_of_mass")
    if not isinstance(doc, list):
        raise InvalidBoundaryError(f"{name}: expected a list of [x, y] points")
    points = [_pair(p, f"{name}: point {i}") for i, p in enumerate(doc)]
    return np.array(points, np.float64).reshape(-1, 2), com


def _pair(value: Any, what: str) -> list[float]:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise InvalidBoundaryError(f"{what} is not a pair of numbers [x, y]")
    return [float(value[0]), float(value[1])]


def _boundary_from_text(text: str, name: str) -> NDArray[np.float64]:
    points: list[tuple[float, float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        fields = line.split("#", 1)[0].replace(",", " ").split()
        if not fields:
            continue
        try:
            if len(fields) != 2:
                raise ValueError
            points.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise InvalidBoundaryError(
                f"{name}, line {lineno}: expected two numbers x y, got {line.strip()!r}"
            ) from None
    return np.array(points, np.float64).reshape(-1, 2)


def _pretty_json(value: Any, level: int = 0) -> str:
    """Indented JSON that keeps short containers (a point, a contact) on one line."""
    flat = json.dumps(value, allow_nan=False)
    if not isinstance(value, dict | list) or not value or len(flat) + 2 * level <= 96:
        return flat
    pad = "  " * (level + 1)
    if isinstance(value, dict):
        items = [f"{pad}{json.dumps(k)}: {_pretty_json(v, level + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * level + "}"
    items = [pad + _pretty_json(v, level + 1) for v in value]
    return "[\n" + ",\n".join(items) + "\n" + "  " * level + "]"


# --- human summary ------------------------------------------------------------------


def _units(result: GraspResult) -> str:
    return "px" if result.plane is None else "mm"


def _summary(result: GraspResult) -> str:
    s = result.search
    lines = []
    if result.found:
        lines.append(
            f"grasp found: {result.condition} condition, epsilon {result.quality.epsilon:.4f} "
            f"(torque scale {result.quality.torque_scale:.2f} {_units(result)})"
        )
        for k, c in enumerate(result.contacts, start=1):
            lines.append(
                f"  contact {k}: index {c.index:>5}  point ({c.point[0]:8.2f}, {c.point[1]:8.2f})"
                f"  normal ({c.normal[0]:+.3f}, {c.normal[1]:+.3f})  sign {c.sign:+d}"
            )
    else:
        lines.append(f"no grasp: {result.reason} [{result.reason_code}]")
    if result.object is not None:
        lines.extend(_parts_summary(result))
    com = result.center_of_mass
    lines.append(f"centre of mass ({com[0]:.2f}, {com[1]:.2f})")
    if result.plane is not None:
        wx, wy = result.plane.center_of_mass
        lines.append(f"centre of mass in the plane ({wx:.2f}, {wy:.2f}) mm")
        for k, c in enumerate(result.contacts, start=1):
            if c.world_point is not None and c.world_normal is not None:
                lines.append(
                    f"  contact {k} in the plane: ({c.world_point[0]:8.2f}, "
                    f"{c.world_point[1]:8.2f}) mm  normal ({c.world_normal[0]:+.3f}, "
                    f"{c.world_normal[1]:+.3f})"
                )
    if result.boundary.orientation_reversed:
        lines.append("boundary given counter-clockwise on screen: reversed")
    lines.append(
        f"tested {s.tested} of {s.candidates} candidates ({s.tested_positive} positive, "
        f"{s.tested_negative} negative), {s.boundary_points} boundary points"
    )
    profile = getattr(result.params, "profile", None)
    total = result.timings_ms.get("total", float("nan"))
    lines.append(f"total {total:.2f} ms" + (f" (profile {profile})" if profile else ""))
    return "\n".join(lines)


def _parts_summary(result: GraspResult) -> list[str]:
    assert result.object is not None
    p = result.object
    cut = f", cut by the {' and '.join(p.cut_edges)} edge" if p.touches_border else ""
    lines = [
        f"part {p.id} of {len(result.objects)}"
        + (" (more not listed)" if result.objects_truncated else "")
        + f": bbox {list(p.bbox)}, area {p.area} px{cut}"
    ]
    for part, r in zip(result.objects, result.object_results, strict=False):
        what = f"grasp, epsilon {r.quality.epsilon:.4f}" if r.found else "no grasp"
        what += "" if r.found else f" ({r.reason_code})"
        lines.append(f"  part {part.id}: bbox {list(part.bbox)}: {what}")
    return lines


if __name__ == "__main__":  # pragma: no cover - python -m dualgrasp uses __main__.py
    raise SystemExit(main())
