"""Stage 1a: image bytes -> grey image -> binary object mask (paper section 3.1).

See ``docs/conventions.md`` for coordinates.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["decode_image", "read_image_size", "segment_image"]


def read_image_size(data: bytes) -> tuple[int, int] | None:
    """Return ``(width, height)`` declared by the image header, without decoding.

    Recognises PNG, JPEG, BMP, TIFF and WebP by their signature. Returns ``None`` when
    the header cannot be read (the caller then decides; decoding will fail cleanly).
    """
    raise NotImplementedError


def decode_image(data: bytes, *, max_pixels: int | None = None) -> NDArray[np.generic]:
    """Decode PNG, JPEG, BMP, TIFF or WebP bytes to a 2-D grey image (uint8 or uint16)."""
    raise NotImplementedError


def segment_image(
    image: NDArray[np.generic], *, threshold: int | None = None, invert: bool | None = None
) -> NDArray[np.bool_]:
    """Binary mask of the object class (Otsu or fixed threshold, polarity from the border)."""
    raise NotImplementedError
