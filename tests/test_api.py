"""The exported API is pinned: a name added or removed here is a deliberate change."""

from __future__ import annotations

import dualgrasp

EXPORTED = {
    # pipeline
    "plan_grasp_from_image",
    "plan_grasp_from_boundary",
    "render_overlay",
    "result_to_dict",
    # stages, in the order data flows
    "read_image_size",
    "decode_image",
    "segment_image",
    "boundary_from_mask",
    "boundary_from_points",
    "subpixel_boundary",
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
    "Quality",
    "SearchStats",
    # errors
    "DualGraspError",
    "InvalidParameterError",
    "UnsupportedImageError",
    "ImageTooLargeError",
    "NoObjectError",
    "InvalidBoundaryError",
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
    }
    for cls, code in codes.items():
        assert issubclass(cls, dualgrasp.DualGraspError)
        assert issubclass(cls, ValueError)
        assert cls.code == code
