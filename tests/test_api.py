"""The exported API is pinned: a name added or removed here is a deliberate change."""

from __future__ import annotations

import dualgrasp

EXPORTED = {
    # pipeline
    "plan_grasp_from_image",
    "plan_grasp_from_boundary",
    "render_overlay",
    "result_to_dict",
    "result_from_dict",
    # stages, in the order data flows
    "read_image_layout",
    "read_image_size",
    "decode_image",
    "segment_image",
    "boundary_from_mask",
    "boundary_from_points",
    "subpixel_boundary",
    "boundary_to_plane",
    "fit_normals",
    "fit_normals_adaptive",
    "robust_window",
    "boundary_noise",
    "dual_points",
    "torque_scale",
    "is_force_closure",
    "group_condition",
    "polygon_condition",
    "cross_condition",
    "search_grasp",
    "best_grasp",
    "HandConstraints",
    # calibration (the part's plane)
    "Calibration",
    "calibration_from_options",
    "calibration_from_dict",
    "calibrate_chessboard",
    "parse_inner_corners",
    "PlaneFrame",
    "ferrari_canny_epsilon",
    "region_epsilon",
    # types
    "GraspParams",
    "PROFILE_DEFAULTS",
    "GraspResult",
    "Boundary",
    "Normals",
    "Candidates",
    "SearchOutcome",
    "BestOutcome",
    "Contact",
    "ContactRegion",
    "Quality",
    "Alternative",
    "SearchStats",
    "Part",
    # errors
    "DualGraspError",
    "InvalidParameterError",
    "CalibrationImageSizeError",
    "UnsupportedImageError",
    "ImageTooLargeError",
    "NoObjectError",
    "InvalidBoundaryError",
    "NoChessboardError",
    "TooManyBoundaryPointsError",
    "__version__",
}


def test_exported_names_are_pinned() -> None:
    assert set(dualgrasp.__all__) == EXPORTED
    assert len(dualgrasp.__all__) == len(EXPORTED)


def test_every_exported_name_exists_and_is_public() -> None:
    for name in dualgrasp.__all__:
        obj = getattr(dualgrasp, name)
        module = getattr(obj, "__module__", "dualgrasp")
        assert module.startswith("dualgrasp"), name


def test_errors_are_value_errors_with_stable_codes() -> None:
    codes = {
        dualgrasp.InvalidParameterError: "invalid_parameter",
        dualgrasp.UnsupportedImageError: "unsupported_image",
        dualgrasp.ImageTooLargeError: "image_too_large",
        dualgrasp.NoObjectError: "no_object",
        dualgrasp.InvalidBoundaryError: "invalid_boundary",
        dualgrasp.NoChessboardError: "no_chessboard",
        dualgrasp.TooManyBoundaryPointsError: "too_many_boundary_points",
        dualgrasp.CalibrationImageSizeError: "calibration_image_size",
    }
    for cls, code in codes.items():
        assert issubclass(cls, dualgrasp.DualGraspError)
        assert issubclass(cls, ValueError)
        assert cls.code == code
    # A calibration that does not fit the picture is a parameter error with its own code.
    assert issubclass(dualgrasp.CalibrationImageSizeError, dualgrasp.InvalidParameterError)
    # The detail is the message: what str() and a traceback show, and what the service
    # sends as a problem's detail.
    for cls in (dualgrasp.DualGraspError, *codes):
        err = cls("the part is cut by the frame")
        assert str(err) == err.detail == "the part is cut by the frame"
        assert err.args == ("the part is cut by the frame",)


def test_client_is_a_separate_module_with_a_pinned_api() -> None:
    # dualgrasp.client needs the `client` extra (httpx); `import dualgrasp` never loads it.
    import subprocess
    import sys

    import dualgrasp.client

    assert set(dualgrasp.client.__all__) == {"Client", "AsyncClient", "ServiceError", "ImageInput"}
    assert "client" not in dualgrasp.__all__
    code = (
        "import sys, dualgrasp; "
        "web = [m for m in ('httpx', 'fastapi', 'starlette', 'uvicorn') if m in sys.modules]; "
        "assert not web, web"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_only_the_client_module_imports_web_code() -> None:
    import ast
    from pathlib import Path

    web = {"httpx", "fastapi", "starlette", "uvicorn", "pydantic", "multipart"}
    for path in sorted(Path(dualgrasp.__file__).parent.glob("*.py")):
        tree = ast.parse(path.read_text())
        names = {
            alias.name.split(".")[0]
            for node in ast.walk(tree)
            if isinstance(node, ast.Import)
            for alias in node.names
        } | {
            (node.module or "").split(".")[0]
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.level == 0
        }
        if path.name != "client.py":
            assert not names & web, (path.name, names & web)


def test_the_types_import_nothing_later_in_the_pipeline() -> None:
    """``_types`` holds what every stage passes on, so it sits below all of them: it may
    import only the calibration value, the errors and the keep-out zones' validation (a
    leaf), and nothing at all under
    ``TYPE_CHECKING`` (an import hidden there is a cycle in the pipeline's order all the
    same; ``PlaneFrame`` moved here from the later ``_frame`` for that)."""
    import ast
    from pathlib import Path

    tree = ast.parse((Path(dualgrasp.__file__).parent / "_types.py").read_text())
    imported = {
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.level == 1
    }
    assert imported <= {"_calibration", "_errors", "_keepout"}, imported
    # _keepout (the zones GraspParams validates) is a leaf: it imports only the errors.
    keepout = ast.parse((Path(dualgrasp.__file__).parent / "_keepout.py").read_text())
    assert {
        node.module
        for node in ast.walk(keepout)
        if isinstance(node, ast.ImportFrom) and node.level == 1
    } <= {"_errors"}
    guarded = [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
    ]
    assert guarded == []
    assert dualgrasp.PlaneFrame.__module__ == "dualgrasp._types"
