"""dualgrasp: four frictionless grasping points from an image of a planar part.

The pipeline follows the paper (``../shared/paper/four-grasping-points.txt``) stage by
stage: image -> boundary -> normals -> dual points -> search -> quality. Coordinates, signs
and units are documented once, in ``docs/conventions.md``.
"""

from ._best import BestOutcome, best_grasp
from ._boundary import boundary_from_mask, boundary_from_points
from ._calibration import Calibration, calibration_from_dict, calibration_from_options
from ._chessboard import calibrate_chessboard, parse_inner_corners
from ._closure import cross_condition, group_condition, is_force_closure, polygon_condition
from ._constraints import HandConstraints
from ._dual import dual_points, torque_scale
from ._errors import (
    CalibrationImageSizeError,
    DualGraspError,
    ImageTooLargeError,
    InvalidBoundaryError,
    InvalidParameterError,
    NoChessboardError,
    NoObjectError,
    TooManyBoundaryPointsError,
    UnsupportedImageError,
)
from ._frame import PlaneFrame, boundary_to_plane
from ._image import decode_image, read_image_layout, read_image_size, segment_image
from ._normals import boundary_noise, fit_normals, fit_normals_adaptive, robust_window
from ._overlay import render_overlay
from ._planner import plan_grasp_from_boundary, plan_grasp_from_image
from ._quality import ferrari_canny_epsilon, region_epsilon
from ._search import search_grasp
from ._serialize import result_from_dict, result_to_dict
from ._subpixel import subpixel_boundary
from ._types import (
    PROFILE_DEFAULTS,
    Alternative,
    Boundary,
    Candidates,
    Contact,
    ContactRegion,
    GraspParams,
    GraspResult,
    Normals,
    Part,
    Quality,
    SearchOutcome,
    SearchStats,
)

__version__ = "0.1.0"

__all__ = [
    "PROFILE_DEFAULTS",
    "Alternative",
    "BestOutcome",
    "Boundary",
    "Calibration",
    "CalibrationImageSizeError",
    "Candidates",
    "Contact",
    "ContactRegion",
    "DualGraspError",
    "GraspParams",
    "GraspResult",
    "HandConstraints",
    "ImageTooLargeError",
    "InvalidBoundaryError",
    "InvalidParameterError",
    "NoChessboardError",
    "NoObjectError",
    "Normals",
    "Part",
    "PlaneFrame",
    "Quality",
    "SearchOutcome",
    "SearchStats",
    "TooManyBoundaryPointsError",
    "UnsupportedImageError",
    "__version__",
    "best_grasp",
    "boundary_from_mask",
    "boundary_from_points",
    "boundary_noise",
    "boundary_to_plane",
    "calibrate_chessboard",
    "calibration_from_dict",
    "calibration_from_options",
    "cross_condition",
    "decode_image",
    "dual_points",
    "ferrari_canny_epsilon",
    "fit_normals",
    "fit_normals_adaptive",
    "group_condition",
    "is_force_closure",
    "parse_inner_corners",
    "plan_grasp_from_boundary",
    "plan_grasp_from_image",
    "polygon_condition",
    "read_image_layout",
    "read_image_size",
    "region_epsilon",
    "render_overlay",
    "result_from_dict",
    "result_to_dict",
    "robust_window",
    "search_grasp",
    "segment_image",
    "subpixel_boundary",
    "torque_scale",
]
