"""Stage 1a: image bytes -> grey image -> binary object mask (paper section 3.1).

See ``docs/conventions.md`` for coordinates.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from ._errors import (
    ImageTooLargeError,
    InvalidParameterError,
    NoObjectError,
    UnsupportedImageError,
)

__all__ = [
    "alpha_hides",
    "colour_varies",
    "decode_image",
    "decode_picture",
    "exif_orientation",
    "otsu_threshold",
    "read_image_layout",
    "read_image_size",
    "segment_image",
]

# Pixels per call of cv2.calcHist: below 2^24, so its float32 counts stay exact.
_HIST_SLAB = 1 << 23
# Interleaved histograms of an 8-bit image (_histogram_by_columns).
_PHASES = 4

_PNG = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers: C0-CF except DHT (C4), JPG (C8) and DAC (CC).
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# Markers without a length field: TEM, RSTn, SOI.
_JPEG_STANDALONE = frozenset({0x01, 0xD8, *range(0xD0, 0xD8)})
_Order = Literal["little", "big"]
_FORMATS = ("PNG", "JPEG", "BMP", "TIFF", "WebP")


def _format_of(data: bytes) -> str | None:
    """The format named by the file signature, or ``None``."""
    if data.startswith(_PNG):
        return "PNG"
    if data.startswith(b"\xff\xd8\xff"):
        return "JPEG"
    if data.startswith(b"BM"):
        return "BMP"
    if data[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "TIFF"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "WebP"
    return None


def _u(data: bytes, start: int, size: int, order: _Order = "big") -> int | None:
    """Unsigned integer of ``size`` bytes at ``start``, ``None`` past the end."""
    if start < 0 or start + size > len(data):
        return None
    return int.from_bytes(data[start : start + size], order)


def _positive(width: int | None, height: int | None) -> tuple[int, int] | None:
    if width is None or height is None or width <= 0 or height <= 0:
        return None
    return width, height


def _png_size(data: bytes) -> tuple[int, int] | None:
    if data[12:16] != b"IHDR":
        return None
    return _positive(_u(data, 16, 4), _u(data, 20, 4))


def _jpeg_segments(data: bytes) -> Iterator[tuple[int, int, int]]:
    """``(marker, offset, length)`` of each marker segment of a JPEG before its first scan:
    ``data[offset]`` is the segment's 0xFF, ``length`` its own (the two length bytes
    included). Ends at the start of scan or the end of image, at a byte that is no
    marker, or at a length that cannot be (a damaged file)."""
    i = 2
    # Every step advances by at least two bytes: the loop ends with the data.
    while i + 1 < len(data):
        if data[i] != 0xFF:
            return
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte before a marker
            i += 1
            continue
        if marker in _JPEG_STANDALONE:
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # end of image, or start of scan
            return
        length = _u(data, i + 2, 2)
        if length is None or length < 2:
            return
        yield marker, i, length
        i += 2 + length


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    for marker, i, _ in _jpeg_segments(data):
        if marker in _JPEG_SOF:
            # A height of 0 is defined later by a DNL marker: not measurable up front.
            return _positive(_u(data, i + 7, 2), _u(data, i + 5, 2))
    return None


def exif_orientation(data: bytes) -> int:
    """The EXIF orientation (tag 0x0112 of the first IFD, 1 to 8) of a JPEG; 1 when absent,
    damaged, or another format.

    Phones store a picture as the sensor read it and record in this tag how a viewer
    must turn it (1: as stored; 2: mirrored left-right; 3: turned 180 degrees; 4:
    mirrored top-bottom; 5: transposed; 6: turned 90 degrees clockwise; 7: transverse;
    8: turned 90 degrees counter-clockwise; the EXIF 2.3 / TIFF 6.0 definitions). Only
    the APP1 segments before the first scan are read.
    """
    try:
        raw = _as_bytes(data)
    except UnsupportedImageError:
        return 1
    if _format_of(raw) != "JPEG":
        return 1
    for marker, i, length in _jpeg_segments(raw):
        if marker == 0xE1 and raw[i + 4 : i + 10] == b"Exif\x00\x00":
            return _tiff_orientation(raw[i + 10 : i + 2 + length])
    return 1


def _tiff_orientation(tiff: bytes) -> int:
    """The orientation tag of a TIFF structure's first IFD (an EXIF block); 1 if none."""
    order: _Order
    if tiff[:4] == b"II*\x00":
        order = "little"
    elif tiff[:4] == b"MM\x00*":
        order = "big"
    else:
        return 1
    ifd = _u(tiff, 4, 4, order)
    count = None if ifd is None else _u(tiff, ifd, 2, order)
    if ifd is None or count is None:
        return 1
    for k in range(count):
        entry = ifd + 2 + 12 * k
        tag = _u(tiff, entry, 2, order)
        if tag is None:
            return 1
        if tag == 0x0112:
            value = _u(tiff, entry + 8, 2, order)  # a SHORT, left-justified in the field
            return value if value is not None and 1 <= value <= 8 else 1
    return 1


def _as_displayed(image: NDArray[np.generic], orientation: int) -> NDArray[np.generic]:
    """The decoded picture (rows, columns[, channels]) turned as a viewer shows it
    (:func:`exif_orientation`); the picture itself for 1."""
    turned = {
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: a.swapaxes(0, 1),
        6: lambda a: np.rot90(a, -1),  # clockwise
        7: lambda a: a[::-1, ::-1].swapaxes(0, 1),
        8: lambda a: np.rot90(a, 1),  # counter-clockwise
    }.get(orientation)
    return image if turned is None else np.ascontiguousarray(turned(image))


def _bmp_size(data: bytes) -> tuple[int, int] | None:
    header = _u(data, 14, 4, "little")
    if header is None:
        return None
    if header == 12:  # BITMAPCOREHEADER: 16-bit unsigned sizes
        return _positive(_u(data, 18, 2, "little"), _u(data, 20, 2, "little"))
    width = _u(data, 18, 4, "little")
    height = _u(data, 22, 4, "little")
    if width is None or height is None:
        return None
    # Signed 32-bit; a negative height means rows stored top-down.
    width = width - (1 << 32) if width >= 1 << 31 else width
    height = height - (1 << 32) if height >= 1 << 31 else height
    return _positive(width, abs(height))


def _tiff_size(data: bytes) -> tuple[int, int] | None:
    order: _Order = "little" if data[:2] == b"II" else "big"
    big = _u(data, 2, 2, order) == 43  # BigTIFF: 8-byte offsets and counts
    if big:
        ifd = _u(data, 8, 8, order)
        count_size, entry_size, value_size = 8, 20, 8
    else:
        ifd = _u(data, 4, 4, order)
        count_size, entry_size, value_size = 2, 12, 4
    if ifd is None:
        return None
    count = _u(data, ifd, count_size, order)
    if count is None:
        return None
    # Never walk past the data, whatever the declared count.
    count = min(count, max(0, (len(data) - ifd - count_size) // entry_size))
    found: dict[int, int] = {}
    for k in range(count):
        entry = ifd + count_size + k * entry_size
        tag = _u(data, entry, 2, order)
        kind = _u(data, entry + 2, 2, order)
        if tag not in (256, 257) or kind is None:
            continue
        value_at = entry + (12 if big else 8)  # after tag, type and count
        # Values are left-justified in the value field, in the file's byte order.
        width_of = {3: 2, 4: 4, 16: 8}.get(kind)
        if width_of is None or width_of > value_size:
            return None
        value = _u(data, value_at, width_of, order)
        if value is None:
            return None
        found[tag] = value
        if len(found) == 2:
            break
    return _positive(found.get(256), found.get(257))


def _webp_size(data: bytes) -> tuple[int, int] | None:
    chunk = data[12:16]
    if chunk == b"VP8X":
        w, h = _u(data, 24, 3, "little"), _u(data, 27, 3, "little")
        return None if w is None or h is None else (w + 1, h + 1)
    if chunk == b"VP8L":
        if data[20:21] != b"\x2f":
            return None
        bits = _u(data, 21, 4, "little")
        if bits is None:
            return None
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 ":
        if data[23:26] != b"\x9d\x01\x2a":
            return None
        w, h = _u(data, 26, 2, "little"), _u(data, 28, 2, "little")
        return None if w is None or h is None else _positive(w & 0x3FFF, h & 0x3FFF)
    return None


_SIZE_READERS = {
    "PNG": _png_size,
    "JPEG": _jpeg_size,
    "BMP": _bmp_size,
    "TIFF": _tiff_size,
    "WebP": _webp_size,
}


def _as_bytes(data: object) -> bytes:
    if isinstance(data, bytes):
        return data
    if isinstance(data, bytearray | memoryview):
        return bytes(data)
    raise UnsupportedImageError(f"expected the image as bytes, got {type(data).__name__}")


def read_image_size(data: bytes) -> tuple[int, int] | None:
    """Return ``(width, height)`` declared by the image header, without decoding.

    Recognises PNG (IHDR), JPEG (the first SOFn frame header), BMP (core and info
    headers), TIFF (tags 256 and 257 of the first IFD, either byte order, classic or
    BigTIFF) and WebP (VP8, VP8L and VP8X) by their signature. Only the header bytes are
    read, so a small file declaring a huge picture is measured at no cost.

    Parameters
    ----------
    data : bytes
        The encoded image (bytes-like).

    Returns
    -------
    (int, int) or None
        Width and height in px; ``None`` when the format is not recognised or the header
        cannot be read (the caller then decides; decoding will fail cleanly).
    """
    try:
        raw = _as_bytes(data)
    except UnsupportedImageError:
        return None
    fmt = _format_of(raw)
    return None if fmt is None else _SIZE_READERS[fmt](raw)


def read_image_layout(data: bytes) -> tuple[int, int, int, int] | None:
    """Return ``(width, height, channels, bytes_per_channel)`` from the image header.

    What OpenCV will allocate to decode the picture is ``width * height * channels *
    bytes_per_channel`` bytes, known here before anything is decoded: a small file can
    declare a huge picture (a 301 KB PNG of 6300 x 6300 16-bit RGBA decodes to 318 MB).
    Read as :func:`read_image_size` reads the size, plus: PNG's bit depth and colour type
    (a palette decodes to 3 channels), JPEG's frame precision and component count, BMP's
    bits per pixel (32: 4 channels, else 3), TIFF's SamplesPerPixel and BitsPerSample
    (tags 277, 258; TIFF's defaults 1 and 1), WebP's chunk (VP8X and VP8L may carry
    alpha: 4 channels, VP8: 3). A depth above 8 bits is 2 bytes (above 16, 4).

    Returns
    -------
    (int, int, int, int) or None
        ``None`` when the size cannot be read (as :func:`read_image_size`); unreadable
        depth fields count as the largest the format allows.
    """
    size = read_image_size(data)
    if size is None:
        return None
    raw = _as_bytes(data)
    fmt = _format_of(raw)
    channels, bits = _LAYOUT_READERS[fmt](raw) if fmt is not None else (4, 16)
    depth = 1 if bits <= 8 else 2 if bits <= 16 else 4
    return size[0], size[1], channels, depth


def _png_layout(data: bytes) -> tuple[int, int]:
    bits, colour = _u(data, 24, 1), _u(data, 25, 1)
    channels = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}.get(colour if colour is not None else -1, 4)
    return channels, bits if bits is not None else 16


def _jpeg_layout(data: bytes) -> tuple[int, int]:
    for marker, i, _ in _jpeg_segments(data):
        if marker in _JPEG_SOF:
            bits, components = _u(data, i + 4, 1), _u(data, i + 9, 1)
            return components or 4, bits if bits is not None else 16
    return 4, 16


def _bmp_layout(data: bytes) -> tuple[int, int]:
    header = _u(data, 14, 4, "little")
    bpp = _u(data, 24 if header == 12 else 28, 2, "little")
    return (4 if bpp is None or bpp >= 32 else 3), 8


def _tiff_layout(data: bytes) -> tuple[int, int]:
    order: _Order = "little" if data[:2] == b"II" else "big"
    big = _u(data, 2, 2, order) == 43
    count_size, entry_size, value_size = (8, 20, 8) if big else (2, 12, 4)
    ifd = _u(data, 8, 8, order) if big else _u(data, 4, 4, order)
    count = None if ifd is None else _u(data, ifd, count_size, order)
    if ifd is None or count is None:
        return 4, 32
    count = min(count, max(0, (len(data) - ifd - count_size) // entry_size))
    samples, bits = 1, 1  # TIFF's defaults
    for k in range(count):
        entry = ifd + count_size + k * entry_size
        tag = _u(data, entry, 2, order)
        kind = _u(data, entry + 2, 2, order)
        if tag not in (258, 277) or kind is None:
            continue
        n = _u(data, entry + 4, value_size, order) or 1
        width_of = {3: 2, 4: 4, 16: 8}.get(kind)
        if width_of is None:
            return 4, 32
        value_at = entry + (12 if big else 8)
        if n * width_of > value_size:  # the values are elsewhere: the field is an offset
            offset = _u(data, value_at, value_size, order)
            value_at = offset if offset is not None else -1
        value = _u(data, value_at, width_of, order)
        if value is None:
            return 4, 32
        if tag == 277:
            samples = value
        else:
            bits = value
    return max(1, samples), bits


def _webp_layout(data: bytes) -> tuple[int, int]:
    return (3 if data[12:16] == b"VP8 " else 4), 8


_LAYOUT_READERS = {
    "PNG": _png_layout,
    "JPEG": _jpeg_layout,
    "BMP": _bmp_layout,
    "TIFF": _tiff_layout,
    "WebP": _webp_layout,
}


def _decoded(data: bytes, max_pixels: int | None) -> tuple[NDArray[np.generic], str]:
    """The picture as decoded (its channels kept) and displayed, and its format."""
    raw = _as_bytes(data)
    if max_pixels is not None and (
        isinstance(max_pixels, bool) or not isinstance(max_pixels, int) or max_pixels <= 0
    ):
        raise InvalidParameterError("max_pixels must be a positive integer")
    if not raw:
        raise UnsupportedImageError("the image is empty (0 bytes)")
    fmt = _format_of(raw)
    if fmt is None:
        raise UnsupportedImageError(
            "not a supported image: expected " + ", ".join(_FORMATS) + " (by signature)"
        )
    size = _SIZE_READERS[fmt](raw)
    if max_pixels is not None:
        if size is None:
            raise UnsupportedImageError(
                f"cannot read the image size from the {fmt} header (truncated or damaged)"
            )
        _check_pixels(size[0], size[1], max_pixels)
    try:
        image = cv2.imdecode(np.frombuffer(raw, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise UnsupportedImageError(f"the {fmt} image could not be decoded") from exc
    if image is None or image.size == 0:
        raise UnsupportedImageError(f"the {fmt} image could not be decoded")
    if max_pixels is not None:
        # The decoder is the authority: a header that understated the size is caught too.
        _check_pixels(int(image.shape[1]), int(image.shape[0]), max_pixels)
    # IMREAD_UNCHANGED keeps the stored orientation (OpenCV applies the EXIF tag only
    # with the colour or grey flags, which would also drop the alpha channel and 16-bit
    # depth): the tag is applied here, as every viewer does.
    return _as_displayed(image, exif_orientation(raw)), fmt


def decode_image(data: bytes, *, max_pixels: int | None = None) -> NDArray[np.generic]:
    """Decode PNG, JPEG, BMP, TIFF or WebP bytes to a 2-D grey image (uint8 or uint16).

    Parameters
    ----------
    data : bytes
        The encoded image: grey or colour, with or without alpha, 8 or 16 bits per
        channel. Other formats OpenCV could read are refused (a smaller attack surface).
    max_pixels : int, optional
        Refuse an image whose header declares more than ``width * height`` pixels. This
        is checked from the header *before* decoding, so a decompression bomb costs
        nothing; an image whose size cannot be read from its header is then refused too.
        Without it only OpenCV's own limit applies (``CV_IO_MAX_IMAGE_PIXELS``, 2^30 by
        default).

    Returns
    -------
    (height, width) uint8 or uint16 array
        As displayed: a JPEG's EXIF orientation is applied (:func:`exif_orientation`),
        so that coordinates are those of the picture every viewer shows. Colour is
        converted with OpenCV's BGR -> grey weights. Alpha is composited over a
        backdrop that contrasts with the opaque content (black behind bright content,
        white behind dark), so that a cut-out on a transparent background segments as
        the object; a fully opaque alpha channel is ignored.

    Raises
    ------
    UnsupportedImageError
        Empty bytes, not one of the five formats, a bit depth other than 8 or 16, or
        the decoder failed.
    ImageTooLargeError
        More pixels than ``max_pixels``.
    InvalidParameterError
        ``max_pixels`` is not a positive integer.
    """
    return _to_grey(*_decoded(data, max_pixels))


def decode_picture(
    data: bytes, *, max_pixels: int | None = None
) -> tuple[NDArray[np.generic], NDArray[np.generic] | None]:
    """:func:`decode_image`'s grey image, and the picture in colour when it is one.

    Returns
    -------
    grey : (height, width) uint8 or uint16 array
        As :func:`decode_image`.
    colour : (height, width, 3) uint8 or uint16 array or None
        The BGR picture as displayed, for a colour picture whose alpha (if any) is fully
        opaque; ``None`` otherwise (grey, grey and alpha, or transparent pixels, whose
        colour is no one's).

    Raises
    ------
    As :func:`decode_image`.
    """
    image, fmt = _decoded(data, max_pixels)
    grey = _to_grey(image, fmt)
    colour: NDArray[np.generic] | None = None
    if image.ndim == 3 and image.shape[2] in (3, 4):
        top = 255 if image.dtype == np.uint8 else 65535
        if image.shape[2] == 3:
            colour = image
        elif bool(np.all(image[:, :, 3] == top)):
            colour = image[:, :, :3]
    return grey, colour


def colour_varies(data: bytes, roi: tuple[int, int, int, int] | None = None) -> bool:
    """Whether an encoded colour picture's colour varies within ``roi`` (x, y, w, h).

    For a reason only (it decodes the picture again): a picture whose grey conversion
    is uniform may still hold a part of another colour. ``False`` for a grey picture or
    one that does not decode.
    """
    image = _decoded_channels(data, roi)
    if image is None or image.shape[2] < 3:
        return False
    flat = image[:, :, :3].reshape(-1, 3)
    return bool(flat.size) and bool(np.any(flat != flat[0]))


def alpha_hides(data: bytes, roi: tuple[int, int, int, int] | None = None) -> bool:
    """Whether an encoded picture's alpha channel is zero (fully transparent) over all of
    ``roi`` (x, y, w, h): its composite is then the backdrop alone, whatever the colour
    channels hold. ``False`` without an alpha channel or when it does not decode; for a
    reason only (it decodes the picture again)."""
    image = _decoded_channels(data, roi)
    if image is None or image.shape[2] not in (2, 4):
        return False
    return bool(image[:, :, -1].size) and not bool(np.any(image[:, :, -1]))


def _decoded_channels(
    data: bytes, roi: tuple[int, int, int, int] | None
) -> NDArray[np.generic] | None:
    """The picture with its channels (h, w, c) as decoded, within ``roi``; None for a
    one-channel picture or one that does not decode."""
    try:
        image = cv2.imdecode(np.frombuffer(_as_bytes(data), dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except (cv2.error, UnsupportedImageError):
        return None
    if image is None or image.ndim != 3:
        return None
    shown = _as_displayed(np.asarray(image), exif_orientation(data))
    if roi is not None:
        x, y, w, h = roi
        shown = shown[y : y + h, x : x + w]
    return shown


def _check_pixels(width: int, height: int, max_pixels: int) -> None:
    if width * height > max_pixels:
        raise ImageTooLargeError(
            f"the image declares {width} x {height} = {width * height} pixels, "
            f"more than the {max_pixels} allowed"
        )


def _to_grey(image: NDArray[np.generic], fmt: str) -> NDArray[np.generic]:
    if image.dtype not in (np.uint8, np.uint16):
        raise UnsupportedImageError(
            f"unsupported bit depth in the {fmt} image ({image.dtype}): 8 or 16 bits per "
            "channel are supported"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    if image.ndim != 3 or image.shape[2] not in (2, 3, 4):
        raise UnsupportedImageError(f"unsupported channel layout {image.shape} in the {fmt} image")
    channels = image.shape[2]
    alpha: NDArray[np.generic] | None = None
    if channels == 2:  # grey + alpha
        grey, alpha = image[:, :, 0], image[:, :, 1]
    elif channels == 3:
        grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2GRAY)
    else:
        grey = cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]), cv2.COLOR_BGR2GRAY)
        alpha = image[:, :, 3]
    top = 255.0 if image.dtype == np.uint8 else 65535.0
    if alpha is None or np.all(alpha == top):
        return np.ascontiguousarray(grey)
    a = alpha.astype(np.float64) / top
    g = grey.astype(np.float64)
    weight = float(a.sum())
    bright = weight > 0 and float((g * a).sum()) / weight >= top / 2
    backdrop = 0.0 if bright else top
    out = np.rint(g * a + backdrop * (1.0 - a))
    return np.ascontiguousarray(out.astype(image.dtype))


def _histogram(image: NDArray[np.generic], levels: int) -> NDArray[np.float64]:
    """Exact count of each grey level (float64), in one pass of OpenCV per slab of rows.

    ``cv2.calcHist`` counts in float32, exact below 2^24 per level: slabs of at most
    ``_HIST_SLAB`` pixels keep it exact, and their sum is taken in float64. (``np.bincount``
    is 10x slower: it first widens every pixel to a 64-bit index.)
    """
    img = np.ascontiguousarray(image)
    if img.ndim != 2:
        return np.bincount(img.ravel(), minlength=levels).astype(np.float64)
    if img.dtype == np.uint8 and levels == 256 and _mostly_runs(img):
        return _histogram_by_columns(img)
    hist = np.zeros(levels, dtype=np.float64)
    rows = max(1, _HIST_SLAB // max(1, img.shape[1]))
    for top in range(0, img.shape[0], rows):
        slab = img[top : top + rows]
        part = cv2.calcHist([slab], [0], None, [levels], [0, levels])
        hist += part.ravel().astype(np.float64)
    return hist


def _mostly_runs(img: NDArray[np.generic]) -> bool:
    """Whether most pixels repeat their left neighbour's level, judged on a few rows
    (a rendered or clean picture: yes; a photograph's noise: no)."""
    h, w = img.shape
    if w < 2:
        return False
    rows = img[:: max(1, h // 8)]
    same = int(np.count_nonzero(rows[:, 1:] == rows[:, :-1]))
    return bool(2 * same > rows.shape[0] * (w - 1))


def _histogram_by_columns(img: NDArray[np.uint8]) -> NDArray[np.float64]:
    """:func:`_histogram` of an 8-bit image, counted as four interleaved histograms.

    In a picture of parts, neighbouring pixels mostly share a level, and counting them
    one after the other increments one count again and again, each increment waiting
    for the last (about 2 ns a pixel). Tagged with their column modulo 4 (as 16-bit
    levels ``v + 256 * (x % 4)``), neighbours land in four different counts; the four
    histograms add up to the same exact integers, in less than half the time. (Not
    worth the tagging where neighbours differ, in a photograph's noise:
    :func:`_mostly_runs`.)
    """
    h, w = img.shape
    tags = ((np.arange(w) % _PHASES) * 256).astype(np.uint16)
    joint = np.zeros(256 * _PHASES, dtype=np.float64)
    rows = max(1, _HIST_SLAB // max(1, w))
    for top in range(0, h, rows):
        tagged = img[top : top + rows].astype(np.uint16)
        tagged += tags
        part = cv2.calcHist([tagged], [0], None, [256 * _PHASES], [0, 256 * _PHASES])
        joint += part.ravel().astype(np.float64)
    hist: NDArray[np.float64] = joint.reshape(_PHASES, 256).sum(axis=0)
    return hist


def _otsu(image: NDArray[np.generic]) -> int:
    """Otsu's threshold ``t``: the bright class is ``image > t``.

    Computed on the full histogram of the image's own range (256 or 65536 levels), for 8
    and 16 bits alike; of equally good thresholds the lowest is taken, as OpenCV does.
    """
    levels = 256 if image.dtype == np.uint8 else 65536
    hist = _histogram(image, levels)
    values = np.arange(levels, dtype=np.float64)
    count = np.cumsum(hist)
    mass = np.cumsum(hist * values)
    total, total_mass = count[-1], mass[-1]
    dark = count[:-1]
    bright = total - dark
    with np.errstate(divide="ignore", invalid="ignore"):
        # Between-class variance times total^2: (mu_T * w0 - mu(t))^2 / (w0 * w1).
        score = (total_mass * dark - total * mass[:-1]) ** 2 / (dark * bright)
    score[(dark == 0) | (bright == 0)] = -1.0
    return int(np.argmax(score))


def otsu_threshold(image: NDArray[np.generic]) -> int:
    """Otsu's threshold ``t`` of a 2-D uint8 or uint16 grey image (bright class ``> t``).

    The threshold :func:`segment_image` uses when given none; a caller that needs it
    again (the sub-pixel stage) computes it once and passes it to both.
    """
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise InvalidParameterError(
            f"expected a 2-D uint8 or uint16 grey image, got {img.dtype} of shape {img.shape}"
        )
    return _otsu(img)


def segment_image(
    image: NDArray[np.generic], *, threshold: int | None = None, invert: bool | None = None
) -> NDArray[np.bool_]:
    """Binary mask of the object class (Otsu or fixed threshold, polarity from the border).

    Parameters
    ----------
    image : (height, width) uint8, uint16 or bool array
        A grey image, e.g. from :func:`decode_image`.
    threshold : int, optional
        Grey level ``t`` in the image's own range (0-255 or 0-65535): the bright class is
        ``image > t``. ``None`` selects Otsu's threshold (computed in numpy on the full
        histogram, for 16-bit images too).
    invert : bool, optional
        ``None``: the class holding most of the image border pixels (first and last rows
        and columns) is the background; on a tie, the class holding most of the image;
        on a second tie, the dark class. ``False``: the bright class is the object.
        ``True``: the dark class is the object.

    Returns
    -------
    (height, width) bool array
        True on the object class.

    Raises
    ------
    NoObjectError
        The image is uniform, or the object class is empty.
    InvalidParameterError
        Not a 2-D grey image, or ``threshold`` outside the image's range.
    """
    img = np.asarray(image)
    if img.dtype == np.bool_:
        img = img.astype(np.uint8)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise InvalidParameterError(
            f"expected a 2-D uint8 or uint16 grey image, got {img.dtype} of shape {img.shape}"
        )
    if img.size == 0:
        raise NoObjectError("the image has no pixels")
    if invert is not None and not isinstance(invert, bool | np.bool_):
        raise InvalidParameterError("invert must be True, False or None")
    top = int(np.iinfo(img.dtype).max)
    lo, hi = int(img.min()), int(img.max())
    if lo == hi:
        raise NoObjectError(f"the image is uniform (every pixel has grey level {lo})")
    if threshold is None:
        t = _otsu(img)
    else:
        if isinstance(threshold, bool) or not isinstance(threshold, int | np.integer):
            raise InvalidParameterError("threshold must be an integer or None")
        t = int(threshold)
        if not 0 <= t <= top:
            raise InvalidParameterError(
                f"threshold {t} is outside the image's range 0-{top} ({img.dtype})"
            )
    bright = img > t
    if invert is None:
        invert = _bright_is_background(bright)
    obj = ~bright if invert else bright
    if not obj.any():
        which = "dark" if invert else "bright"
        raise NoObjectError(
            f"no object: no pixel is in the {which} class (threshold {t}, grey levels {lo} to {hi})"
        )
    return obj


def _bright_is_background(bright: NDArray[np.bool_]) -> bool:
    # The border pixels only (first and last rows and columns, each pixel once).
    h, w = bright.shape
    rows = bright[[0, h - 1]] if h > 1 else bright[:1]
    inner = bright[1 : h - 1]
    cols = inner[:, [0, w - 1]] if w > 1 else inner[:, :1]
    on_border = int(np.count_nonzero(rows)) + int(np.count_nonzero(cols))
    n_border = rows.size + cols.size
    if 2 * on_border != n_border:
        return 2 * on_border > n_border
    return 2 * int(np.count_nonzero(bright)) > bright.size
