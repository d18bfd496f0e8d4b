"""Rendering: the part, its boundary and grasp, beside the dual force space (figs. 6, 7)."""

from __future__ import annotations

from ._types import GraspResult

__all__ = ["render_overlay"]


def render_overlay(result: GraspResult) -> bytes:
    """PNG bytes: the part with contacts and inward normals, and the dual force space."""
    raise NotImplementedError
