"""Decoding (every format, depth, colour, alpha), header sizes, and segmentation."""

from __future__ import annotations

import struct
import zlib
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from dualgrasp import (
    DualGraspError,
    ImageTooLargeError,
    InvalidParameterError,
    NoObjectError,
    UnsupportedImageError,
    _image,
    decode_image,
    read_image_layout,
    read_image_size,
    segment_image,
)

W, H = 53, 37  # deliberately not square: width and height must not be swapped


def encode(ext: str, image: NDArray[Any], *params: int) -> bytes:
    ok, buf = cv2.imencode(ext, image, list(params))
    assert ok
    return buf.tobytes()


def ramp(dtype: type = np.uint8) -> NDArray[np.generic]:
    top = np.iinfo(dtype).max
    x = np.linspace(0, top, W)
    y = np.linspace(0, 1, H)[:, None]
    return np.rint(x[None, :] * (0.25 + 0.75 * y)).astype(dtype)


def colour(dtype: type = np.uint8) -> NDArray[np.generic]:
    g = ramp(dtype).astype(np.int64)
    top = int(np.iinfo(dtype).max)
    b, r = g, top - g
    gg = np.roll(g, 7, axis=1)
    return np.dstack((b, gg, r)).astype(dtype)


def luma(bgr: NDArray[np.generic]) -> NDArray[np.float64]:
    """Rec. 601 luma, the weights of OpenCV's BGR -> grey conversion."""
    b, g, r = (bgr[..., k].astype(np.float64) for k in range(3))
    return 0.299 * r + 0.587 * g + 0.114 * b


LOSSLESS = [".png", ".bmp", ".tiff", ".webp"]


# --------------------------------------------------------------------------- decoding


@pytest.mark.parametrize("ext", LOSSLESS)
def test_lossless_grey_round_trip_is_exact(ext: str) -> None:
    grey = ramp()
    params = (cv2.IMWRITE_WEBP_QUALITY, 101) if ext == ".webp" else ()
    out = decode_image(encode(ext, grey, *params))
    assert out.dtype == np.uint8
    assert out.shape == (H, W)
    np.testing.assert_array_equal(out, grey)


@pytest.mark.parametrize("ext", LOSSLESS)
def test_colour_becomes_luma(ext: str) -> None:
    bgr = colour()
    params = (cv2.IMWRITE_WEBP_QUALITY, 101) if ext == ".webp" else ()
    out = decode_image(encode(ext, bgr, *params))
    assert out.shape == (H, W) and out.dtype == np.uint8
    assert np.max(np.abs(out.astype(np.float64) - luma(bgr))) <= 1.0


@pytest.mark.parametrize("ext", [".jpg", ".webp"])
def test_lossy_formats_decode_close_to_the_original(ext: str) -> None:
    grey = ramp()
    quality = cv2.IMWRITE_JPEG_QUALITY if ext == ".jpg" else cv2.IMWRITE_WEBP_QUALITY
    out = decode_image(encode(ext, grey, quality, 95))
    assert out.shape == (H, W) and out.dtype == np.uint8
    assert np.mean(np.abs(out.astype(float) - grey)) < 3.0


def test_progressive_jpeg_decodes() -> None:
    grey = ramp()
    data = encode(".jpg", grey, cv2.IMWRITE_JPEG_PROGRESSIVE, 1)
    assert read_image_size(data) == (W, H)
    assert np.mean(np.abs(decode_image(data).astype(float) - grey)) < 3.0


@pytest.mark.parametrize("ext", [".png", ".tiff"])
def test_sixteen_bit_grey_round_trip_is_exact(ext: str) -> None:
    grey = ramp(np.uint16)
    out = decode_image(encode(ext, grey))
    assert out.dtype == np.uint16
    np.testing.assert_array_equal(out, grey)


@pytest.mark.parametrize("ext", [".png", ".tiff"])
def test_sixteen_bit_colour_becomes_sixteen_bit_luma(ext: str) -> None:
    bgr = colour(np.uint16)
    out = decode_image(encode(ext, bgr))
    assert out.dtype == np.uint16 and out.shape == (H, W)
    # OpenCV's fixed-point weights: within 2 of 65535.
    assert np.max(np.abs(out.astype(np.float64) - luma(bgr))) <= 2.0


def cut_out(
    object_grey: int, dtype: type = np.uint8
) -> tuple[NDArray[np.generic], NDArray[np.bool_]]:
    """BGRA: a disc of ``object_grey`` on a fully transparent background of noise."""
    top = np.iinfo(dtype).max
    yy, xx = np.mgrid[:H, :W]
    disc = (xx - 26) ** 2 + (yy - 18) ** 2 <= 12**2
    rng = np.random.default_rng(3)
    bgra: NDArray[Any] = rng.integers(0, top, (H, W, 4), endpoint=True).astype(dtype)
    bgra[disc, :3] = object_grey
    bgra[..., 3] = np.where(disc, top, 0)
    return bgra, disc


@pytest.mark.parametrize(("grey", "backdrop"), [(30, 255), (220, 0)])
def test_alpha_is_composited_over_a_contrasting_backdrop(grey: int, backdrop: int) -> None:
    bgra, disc = cut_out(grey)
    out = decode_image(encode(".png", bgra))
    assert out.shape == (H, W)
    assert np.all(out[disc] == grey)
    assert np.all(out[~disc] == backdrop)
    np.testing.assert_array_equal(segment_image(out), disc)


def test_sixteen_bit_alpha() -> None:
    bgra, disc = cut_out(5000, np.uint16)
    out = decode_image(encode(".png", bgra))
    assert out.dtype == np.uint16
    assert np.all(out[disc] == 5000) and np.all(out[~disc] == 65535)


def test_half_transparent_pixels_blend() -> None:
    bgra = np.zeros((4, 4, 4), np.uint8)
    bgra[..., :3] = 200  # bright content: black backdrop
    bgra[..., 3] = 255
    bgra[0, 0, 3] = 51  # 20 % opaque
    out = decode_image(encode(".png", bgra))
    assert out[0, 0] == round(200 * 0.2)
    assert out[1, 1] == 200


def test_opaque_alpha_is_ignored() -> None:
    bgra = np.dstack((colour(), np.full((H, W), 255, np.uint8)))
    out = decode_image(encode(".png", bgra))
    assert np.max(np.abs(out.astype(np.float64) - luma(colour()))) <= 1.0


def test_float_tiff_is_refused() -> None:
    data = encode(".tiff", np.full((8, 8), 0.5, np.float32))
    with pytest.raises(UnsupportedImageError, match="bit depth"):
        decode_image(data)


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"hello, world",
        b"GIF89a\x01\x00\x01\x00\x00\x00\x00",
        b"\x89PNG\r\n\x1a\n" + b"\x00" * 40,
        b"\xff\xd8\xff\xe0" + b"\x00" * 40,
        b"BM" + b"\x00" * 60,
        b"II*\x00" + b"\xff" * 12,
        b"RIFF\x00\x00\x00\x00WEBPVP8 " + b"\x00" * 20,
        b"P5\n2 2\n255\n\x00\x00\x00\x00",  # PGM: OpenCV reads it, the service does not
    ],
)
def test_garbage_is_unsupported(data: bytes) -> None:
    with pytest.raises(UnsupportedImageError) as info:
        decode_image(data)
    assert info.value.code == "unsupported_image"
    assert isinstance(info.value, ValueError)


def test_random_bytes_and_truncations_are_unsupported() -> None:
    rng = np.random.default_rng(0)
    png = encode(".png", ramp())
    for n in (1, 8, 16, 33, 60, len(png) // 2):
        with pytest.raises(UnsupportedImageError):
            decode_image(png[:n])
    for _ in range(20):
        with pytest.raises(UnsupportedImageError):
            decode_image(rng.integers(0, 256, 200).astype(np.uint8).tobytes())


def test_not_bytes_is_unsupported() -> None:
    with pytest.raises(UnsupportedImageError):
        decode_image("not bytes")  # type: ignore[arg-type]


def test_bytearray_and_memoryview_are_accepted() -> None:
    png = encode(".png", ramp())
    np.testing.assert_array_equal(decode_image(bytearray(png)), ramp())  # type: ignore[arg-type]
    np.testing.assert_array_equal(decode_image(memoryview(png)), ramp())  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [0, -5, 1.5, True, "100"])
def test_max_pixels_must_be_a_positive_integer(bad: object) -> None:
    with pytest.raises(InvalidParameterError):
        decode_image(encode(".png", ramp()), max_pixels=bad)  # type: ignore[arg-type]


def test_max_pixels_boundary() -> None:
    png = encode(".png", ramp())
    assert decode_image(png, max_pixels=W * H).shape == (H, W)
    with pytest.raises(ImageTooLargeError) as info:
        decode_image(png, max_pixels=W * H - 1)
    assert info.value.code == "image_too_large"


def test_unreadable_size_with_a_limit_is_refused() -> None:
    png = encode(".png", ramp())
    damaged = png[:12] + b"XXXX" + png[16:]  # the IHDR chunk renamed
    with pytest.raises(UnsupportedImageError, match="size"):
        decode_image(damaged, max_pixels=10**6)


# --------------------------------------------------------------------------- header sizes


def png_chunk(kind: bytes, payload: bytes) -> bytes:
    return (
        struct.pack(">I", len(payload))
        + kind
        + payload
        + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)
    )


def bomb_png(width: int, height: int) -> bytes:
    """A valid-looking grey PNG header declaring ``width x height``, with a tiny body."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    body = zlib.compress(b"\x00" * 64, 9)
    return (
        b"\x89PNG\r\n\x1a\n"
        + png_chunk(b"IHDR", ihdr)
        + png_chunk(b"IDAT", body)
        + png_chunk(b"IEND", b"")
    )


def forbid_decoding(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the decoder must not run")

    monkeypatch.setattr(cv2, "imdecode", refuse)  # the module dualgrasp._image calls


def test_tiny_png_declaring_50000_squared_is_refused_without_decoding(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    data = bomb_png(50000, 50000)
    assert len(data) < 1024
    assert read_image_size(data) == (50000, 50000)
    forbid_decoding(monkeypatch)
    with pytest.raises(ImageTooLargeError, match="50000 x 50000"):
        decode_image(data, max_pixels=25_000_000)


@pytest.mark.parametrize(
    ("ext", "params"),
    [
        (".png", ()),
        (".jpg", ()),
        (".jpg", (cv2.IMWRITE_JPEG_PROGRESSIVE, 1)),
        (".bmp", ()),
        (".tiff", ()),
        (".webp", (cv2.IMWRITE_WEBP_QUALITY, 101)),  # VP8L
        (".webp", (cv2.IMWRITE_WEBP_QUALITY, 80)),  # VP8
    ],
)
def test_header_size_of_each_format(ext: str, params: tuple[int, ...]) -> None:
    assert read_image_size(encode(ext, colour(), *params)) == (W, H)
    assert read_image_size(encode(ext, ramp(), *params)) == (W, H)


def test_header_size_of_webp_with_alpha_vp8x() -> None:
    bgra = np.dstack((colour(), np.full((H, W), 128, np.uint8)))
    data = encode(".webp", bgra, cv2.IMWRITE_WEBP_QUALITY, 80)
    assert data[12:16] == b"VP8X"
    assert read_image_size(data) == (W, H)


def test_header_size_of_sixteen_bit_png_and_tiff() -> None:
    assert read_image_size(encode(".png", ramp(np.uint16))) == (W, H)
    assert read_image_size(encode(".tiff", ramp(np.uint16))) == (W, H)


def tiff_header(order: str, width: int, height: int, kind: int) -> bytes:
    """A minimal TIFF whose first IFD holds ImageWidth, ImageLength (SHORT or LONG)."""
    e = "<" if order == "II" else ">"
    head = order.encode() + struct.pack(e + "HI", 42, 8)
    entries = []
    for tag, value in ((256, width), (257, height)):
        # SHORT values are left-justified in the 4-byte value field.
        field = struct.pack(e + "HH", value, 0) if kind == 3 else struct.pack(e + "I", value)
        entries.append(struct.pack(e + "HHI", tag, kind, 1) + field)
    return head + struct.pack(e + "H", 2) + b"".join(entries) + struct.pack(e + "I", 0)


@pytest.mark.parametrize("order", ["II", "MM"])
@pytest.mark.parametrize("kind", [3, 4])
def test_tiff_tags_in_both_byte_orders(order: str, kind: int) -> None:
    assert read_image_size(tiff_header(order, 300, 41000 if kind == 4 else 400, kind)) == (
        300,
        41000 if kind == 4 else 400,
    )


def test_big_endian_and_bigtiff_files() -> None:
    tifffile = pytest.importorskip("tifffile")
    import io

    for kwargs in ({"byteorder": ">"}, {"bigtiff": True}):
        buf = io.BytesIO()
        tifffile.imwrite(buf, ramp(), **kwargs)
        data = buf.getvalue()
        assert read_image_size(data) == (W, H)
        np.testing.assert_array_equal(decode_image(data), ramp())


def test_bmp_core_header() -> None:
    # BITMAPCOREHEADER (12 bytes): 16-bit width and height.
    header = b"BM" + struct.pack("<IHHI", 0, 0, 0, 26) + struct.pack("<IHHHH", 12, 640, 480, 1, 24)
    assert read_image_size(header) == (640, 480)


def test_bmp_top_down_height_is_positive() -> None:
    data = bytearray(encode(".bmp", ramp()))
    height = struct.unpack_from("<i", data, 22)[0]
    struct.pack_into("<i", data, 22, -height)
    assert read_image_size(bytes(data)) == (W, H)


@pytest.mark.parametrize("ext", [".jpg", ".bmp", ".tiff", ".webp"])
def test_huge_declared_size_in_other_formats_is_refused_without_decoding(
    ext: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    params = (cv2.IMWRITE_WEBP_QUALITY, 101) if ext == ".webp" else ()
    data = bytearray(encode(ext, ramp(), *params))
    if ext == ".jpg":
        at = data.index(b"\xff\xc0")
        struct.pack_into(">HH", data, at + 5, 16000, 16000)
        want = (16000, 16000)
    elif ext == ".bmp":
        struct.pack_into("<ii", data, 18, 40000, 40000)
        want = (40000, 40000)
    elif ext == ".tiff":
        data = bytearray(tiff_header("II", 70000, 70000, 4)) + data[8:]
        want = (70000, 70000)
    else:
        bits = (16383) | (16383 << 14)
        struct.pack_into("<I", data, 21, bits | (data[24] & 0xF0) << 24)
        want = (16384, 16384)
    assert read_image_size(bytes(data)) == want
    forbid_decoding(monkeypatch)
    with pytest.raises(ImageTooLargeError):
        decode_image(bytes(data), max_pixels=10**8)


@pytest.mark.parametrize(
    "data", [b"", b"\x89PNG", b"\xff\xd8\xff\xe0\x00\x10", b"BM", b"II*\x00", b"xyz"]
)
def test_unreadable_headers_give_none(data: bytes) -> None:
    assert read_image_size(data) is None


def test_jpeg_scan_without_frame_header_gives_none() -> None:
    assert read_image_size(b"\xff\xd8\xff\xda\x00\x02" + b"\x00" * 10) is None


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_read_image_size_never_raises(data: bytes) -> None:
    size = read_image_size(data)
    assert size is None or (size[0] > 0 and size[1] > 0)


@settings(max_examples=100, deadline=None)
@given(st.binary(min_size=0, max_size=120))
def test_decode_garbage_raises_only_library_errors(tail: bytes) -> None:
    for head in (
        b"\x89PNG\r\n\x1a\n",
        b"\xff\xd8\xff",
        b"BM",
        b"II*\x00",
        b"RIFF\x00\x00\x00\x00WEBP",
    ):
        with pytest.raises(DualGraspError):
            decode_image(head + tail, max_pixels=10**6)


# --------------------------------------------------------------------------- segmentation


def blob(
    bright_object: bool, dtype: type = np.uint8
) -> tuple[NDArray[np.generic], NDArray[np.bool_]]:
    top = int(np.iinfo(dtype).max)
    yy, xx = np.mgrid[:60, :80]
    obj = ((xx - 35) / 20.0) ** 2 + ((yy - 30) / 12.0) ** 2 <= 1
    lo, hi = int(0.15 * top), int(0.8 * top)
    rng = np.random.default_rng(1)
    noise = rng.integers(-top // 20, top // 20, obj.shape)
    img = np.where(obj == bright_object, hi, lo) + noise
    return np.clip(img, 0, top).astype(dtype), obj


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("bright_object", [True, False])
def test_polarity_auto_finds_the_object(dtype: type, bright_object: bool) -> None:
    img, obj = blob(bright_object, dtype)
    np.testing.assert_array_equal(segment_image(img), obj)


@pytest.mark.parametrize("bright_object", [True, False])
def test_polarity_override(bright_object: bool) -> None:
    img, obj = blob(bright_object)
    bright = obj if bright_object else ~obj
    np.testing.assert_array_equal(segment_image(img, invert=False), bright)
    np.testing.assert_array_equal(segment_image(img, invert=True), ~bright)


def test_object_dominating_the_image_but_not_the_border() -> None:
    img = np.full((50, 50), 20, np.uint8)
    img[1:-1, 1:-1] = 200  # the object fills 92 % of the picture
    assert segment_image(img).sum() == 48 * 48


def test_border_tie_falls_back_to_the_image_majority() -> None:
    img = np.zeros((10, 10), np.uint8)
    img[:, :5] = 200  # the border is half bright, half dark; the image too ...
    img[4:7, 6:9] = 200  # ... until this small bright patch makes bright the majority
    mask = segment_image(img)
    assert not mask[0, 0] and mask[0, 9]  # bright is background, dark is the object
    assert mask.sum() == 50 - 9


def test_otsu_versus_fixed_threshold() -> None:
    img = np.zeros((30, 30), np.uint8)
    img[:, :] = 10
    img[5:25, 5:25] = 100
    img[10:20, 10:20] = 200
    middle = img >= 100
    core = img == 200
    np.testing.assert_array_equal(segment_image(img, threshold=50, invert=False), middle)
    np.testing.assert_array_equal(segment_image(img, threshold=150, invert=False), core)
    np.testing.assert_array_equal(segment_image(img, threshold=100, invert=False), core)
    np.testing.assert_array_equal(segment_image(img, threshold=99, invert=False), middle)
    otsu = segment_image(img, invert=False)
    assert otsu.sum() in (middle.sum(), core.sum())


def between_class_variance(values: NDArray[np.int64], t: int) -> float:
    dark, bright = values[values <= t], values[values > t]
    if dark.size == 0 or bright.size == 0:
        return -1.0
    w0, w1 = dark.size / values.size, bright.size / values.size
    return float(w0 * w1 * (dark.mean() - bright.mean()) ** 2)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 65535), min_size=2, max_size=40).filter(lambda v: len(set(v)) > 1))
def test_otsu_maximises_the_between_class_variance_in_16_bit(values: list[int]) -> None:
    img = np.array(values, np.uint16).reshape(1, -1)
    t = _image._otsu(img)
    v = img.ravel().astype(np.int64)
    best = max(between_class_variance(v, int(u)) for u in np.unique(v)[:-1])
    assert between_class_variance(v, t) >= best * (1 - 1e-9)
    # The lowest of equally good thresholds: the largest grey level of the dark class.
    assert t in set(v.tolist())


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 200))
def test_otsu_matches_opencv_in_8_bit(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    centres = rng.integers(0, 256, 2)
    values = np.concatenate([rng.normal(c, rng.uniform(1, 40), n) for c in centres])
    img = np.clip(values, 0, 255).astype(np.uint8).reshape(1, -1)
    if img.min() == img.max():
        return
    t_cv, _ = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    assert _image._otsu(img) == int(t_cv)


def test_otsu_separates_16_bit_levels_that_8_bit_would_merge() -> None:
    img = np.full((20, 20), 1000, np.uint16)
    img[5:15, 5:15] = 1100  # both levels fall in the same 8-bit bin (1000 // 257 = 1100 // 257)
    mask = segment_image(img)
    assert mask.sum() == 100 and mask[10, 10]


def test_uniform_image_has_no_object() -> None:
    for invert in (None, False, True):
        with pytest.raises(NoObjectError, match="uniform"):
            segment_image(np.full((10, 10), 77, np.uint8), invert=invert)


def test_empty_object_class_has_no_object() -> None:
    img, _ = blob(True)
    with pytest.raises(NoObjectError) as info:
        segment_image(img, threshold=255, invert=False)
    assert info.value.code == "no_object"
    with pytest.raises(NoObjectError):
        segment_image(img, threshold=0, invert=None)  # everything bright: all background


@pytest.mark.parametrize(
    ("image", "threshold"),
    [
        (np.zeros((4, 4, 3), np.uint8), None),
        (np.zeros((4, 4), np.float32), None),
        (np.zeros((4, 4), np.uint8), 256),
        (np.zeros((4, 4), np.uint8), -1),
        (np.zeros((4, 4), np.uint8), 1.5),
    ],
)
def test_segment_rejects_bad_arguments(image: NDArray[np.generic], threshold: object) -> None:
    image = image.copy()
    image[0, 0] = 1
    with pytest.raises(InvalidParameterError):
        segment_image(image, threshold=threshold)  # type: ignore[arg-type]


def test_sixteen_bit_threshold_range() -> None:
    img, obj = blob(True, np.uint16)
    np.testing.assert_array_equal(segment_image(img, threshold=30000, invert=False), obj)
    with pytest.raises(InvalidParameterError):
        segment_image(img, threshold=65536)


def test_decode_then_segment_every_format() -> None:
    img, obj = blob(False)
    for ext, params in [
        (".png", ()),
        (".bmp", ()),
        (".tiff", ()),
        (".jpg", (cv2.IMWRITE_JPEG_QUALITY, 98)),
        (".webp", (cv2.IMWRITE_WEBP_QUALITY, 101)),
    ]:
        mask = segment_image(decode_image(encode(ext, np.dstack((img, img, img)), *params)))
        assert np.count_nonzero(mask != obj) <= (4 if ext == ".jpg" else 0), ext


@pytest.mark.parametrize("mode", ["LA", "P", "1"])
def test_grey_alpha_palette_and_one_bit_pngs(mode: str) -> None:
    pil = pytest.importorskip("PIL.Image")
    import io

    obj = np.zeros((20, 30), bool)
    obj[5:15, 8:20] = True
    if mode == "LA":  # a dark grey everywhere, opaque only on the object
        data = np.dstack((np.full(obj.shape, 40, np.uint8), np.where(obj, 255, 0).astype(np.uint8)))
        image = pil.fromarray(data, "LA")
    elif mode == "P":
        image = pil.fromarray(obj.astype(np.uint8), "P")
        image.putpalette([10, 10, 10, 250, 200, 0] + [0] * 762)
    else:
        image = pil.fromarray(obj)
    buf = io.BytesIO()
    image.save(buf, "PNG")
    grey = decode_image(buf.getvalue())
    assert grey.ndim == 2 and grey.dtype == np.uint8
    np.testing.assert_array_equal(segment_image(grey), obj)


def _alpha(image: NDArray[Any]) -> NDArray[Any]:
    top = np.iinfo(image.dtype).max
    return np.dstack((image, np.full(image.shape[:2], top // 2, image.dtype)))


LAYOUT_CASES = [
    (".png", ramp(), ()),
    (".png", ramp(np.uint16), ()),
    (".png", colour(), ()),
    (".png", colour(np.uint16), ()),
    (".png", _alpha(colour(np.uint16)), ()),
    (".jpg", ramp(), ()),
    (".jpg", colour(), ()),
    (".bmp", ramp(), ()),
    (".bmp", colour(), ()),
    (".bmp", _alpha(colour()), ()),
    (".tiff", ramp(), ()),
    (".tiff", colour(np.uint16), ()),
    (".tiff", _alpha(colour()), ()),
    (".webp", colour(), (cv2.IMWRITE_WEBP_QUALITY, 80)),
    (".webp", colour(), (cv2.IMWRITE_WEBP_QUALITY, 101)),
    (".webp", _alpha(colour()), (cv2.IMWRITE_WEBP_QUALITY, 80)),
]


@pytest.mark.parametrize(("ext", "image", "params"), LAYOUT_CASES)
def test_header_layout_bounds_what_the_decoder_allocates(
    ext: str, image: NDArray[Any], params: tuple[int, ...]
) -> None:
    """Issue 19: the decoded size, known from the header, is never below what OpenCV's
    decoder allocates (checked by decoding); exact for PNG, TIFF and JPEG."""
    data = encode(ext, image, *params)
    layout = read_image_layout(data)
    assert layout is not None
    width, height, channels, depth = layout
    assert (width, height) == (W, H)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert width * height * channels * depth >= decoded.nbytes
    if ext in (".png", ".tiff", ".jpg"):
        assert width * height * channels * depth == decoded.nbytes, (layout, decoded.shape)


def test_layout_of_a_small_file_declaring_a_huge_deep_picture() -> None:
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(kind + body) & 0xFFFFFFFF
        return len(body).to_bytes(4, "big") + kind + body + crc.to_bytes(4, "big")

    ihdr = (6300).to_bytes(4, "big") * 2 + bytes([16, 6, 0, 0, 0])  # 16-bit RGBA
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b"")
    assert read_image_layout(png) == (6300, 6300, 4, 2)
    assert read_image_layout(b"not an image") is None


# --------------------------------------------------------------------------- header fields


def jpeg_with(marker: int, width: int, height: int, components: int = 3) -> bytes:
    """SOI, one marker segment laid out as a frame header (precision 8, the size, the
    components), EOI: a frame header only if ``marker`` is a SOFn."""
    body = struct.pack(">BHHB", 8, height, width, components) + b"\x01\x11\x00" * components
    return (
        b"\xff\xd8" + bytes([0xFF, marker]) + struct.pack(">H", 2 + len(body)) + body + b"\xff\xd9"
    )


@pytest.mark.parametrize("marker", range(0xC0, 0xD0), ids=lambda m: f"{m:02X}")
def test_every_start_of_frame_marker_and_only_those_give_the_size(marker: int) -> None:
    """C0-CF are the frame headers (baseline, extended, progressive, lossless, and their
    arithmetic-coded forms C9-CB, CD-CF) except DHT (C4), JPG (C8) and DAC (CC), which
    are tables or reserved: their bytes are no size (ITU T.81, table B.1)."""
    data = jpeg_with(marker, 300, 41, components=1)
    if marker in (0xC4, 0xC8, 0xCC):
        assert read_image_size(data) is None
        # The frame header after such a segment is the one read.
        frame = jpeg_with(0xC0, 77, 55)[2:]
        assert read_image_size(data[:-2] + frame) == (77, 55)
        assert read_image_layout(data[:-2] + frame) == (77, 55, 3, 1)
    else:
        assert read_image_size(data) == (300, 41)
        assert read_image_layout(data) == (300, 41, 1, 1)


def bigtiff_header(width: int, height: int, kind: int, order: str = "II") -> bytes:
    """A minimal BigTIFF (8-byte offsets and counts, 20-byte entries) whose first IFD
    holds ImageWidth and ImageLength as SHORT (3), LONG (4) or LONG8 (16), left-justified
    in the 8-byte value field, in either byte order."""
    e = "<" if order == "II" else ">"
    fmt = {3: "H6x", 4: "I4x", 16: "Q"}[kind]
    head = order.encode() + struct.pack(e + "HHHQ", 43, 8, 0, 16)
    entries = b"".join(
        struct.pack(e + "HHQ", tag, kind, 1) + struct.pack(e + fmt, value)
        for tag, value in ((256, width), (257, height))
    )
    return head + struct.pack(e + "Q", 2) + entries + struct.pack(e + "Q", 0)


@pytest.mark.parametrize("order", ["II", "MM"])
@pytest.mark.parametrize("kind", [3, 4, 16])
def test_bigtiff_sizes_of_every_integer_type(kind: int, order: str) -> None:
    height = 41 if kind == 3 else 70000
    assert read_image_size(bigtiff_header(300, height, kind, order)) == (300, height)


def test_an_ifd_entry_cut_short_by_the_end_of_the_data_is_not_read() -> None:
    """The declared entry count is bounded by the whole entries the data holds: a last
    entry cut after its value's first bytes (10 of its 12) is not read, so the size is
    unknown (None), not made of half an entry."""
    whole = tiff_header("II", 300, 400, 3)
    ifd_end = 8 + 2 + 2 * 12
    assert read_image_size(whole[:ifd_end]) == (300, 400)
    assert read_image_size(whole[: ifd_end - 2]) is None


@pytest.mark.parametrize("kind", [1, 5, 16])
def test_classic_tiff_sizes_of_another_type_are_not_read(kind: int) -> None:
    """BYTE (1) and RATIONAL (5) are no sizes; LONG8 (16) does not fit a classic TIFF's
    4-byte value field."""
    assert read_image_size(tiff_header("II", 300, 400, kind)) is None


def _two_level_pictures() -> list[NDArray[np.bool_]]:
    """Every two-level picture of at most 6 pixels (every shape, 1 px wide or high
    included), then random ones of every shape up to 6 x 6."""
    out = []
    for h in range(1, 7):
        for w in range(1, 6 // h + 1):
            n = h * w
            if n > 6:
                continue
            for bits in range(1, (1 << n) - 1):
                out.append(((bits >> np.arange(n)) & 1).astype(bool).reshape(h, w))
    rng = np.random.default_rng(20261223)
    for _ in range(100):
        h, w = (int(v) for v in rng.integers(1, 7, 2))
        out.append(rng.random((h, w)) < rng.uniform(0.2, 0.8))
    return [b for b in out if b.any() and not b.all()]


def test_polarity_follows_the_border_pixels_each_counted_once() -> None:
    """The automatic polarity against a direct count: the border is the first and last
    rows and columns, each pixel once (a 1-px-wide or -high picture too); the class
    holding most of it is the background, on a tie the one holding most of the picture,
    then the dark class."""
    for bright in _two_level_pictures():
        h, w = bright.shape
        border = np.zeros((h, w), bool)
        border[[0, -1], :] = True
        border[:, [0, -1]] = True
        on, n = int(bright[border].sum()), int(border.sum())
        bright_is_background = 2 * on > n if 2 * on != n else 2 * int(bright.sum()) > bright.size
        want = ~bright if bright_is_background else bright
        got = segment_image(np.where(bright, 200, 10).astype(np.uint8), threshold=100)
        np.testing.assert_array_equal(got, want, err_msg=f"{bright.astype(int)}")


@pytest.mark.parametrize(
    "image",
    [np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32), np.zeros(16, np.uint16)],
    ids=["colour", "float", "1-D"],
)
def test_otsu_threshold_refuses_what_is_no_2d_grey_image(image: NDArray[np.generic]) -> None:
    """Either fault alone (not 2-D, or not uint8/uint16) is refused, naming what it got."""
    image = image.copy()
    image.flat[0] = 1
    with pytest.raises(InvalidParameterError, match=str(image.dtype)):
        _image.otsu_threshold(image)


def tiff_layout_header(order: str, kind: int, samples: int, bits: int) -> bytes:
    """A minimal TIFF: ImageWidth 300, ImageLength 41, BitsPerSample, SamplesPerPixel,
    each one value of type SHORT (3) or LONG (4), left-justified in its value field."""
    e = "<" if order == "II" else ">"
    value = e + ("H2x" if kind == 3 else "I")
    tags = ((256, 300), (257, 41), (258, bits), (277, samples))
    entries = b"".join(struct.pack(e + "HHI", t, kind, 1) + struct.pack(value, v) for t, v in tags)
    head = order.encode() + struct.pack(e + "HI", 42, 8)
    return head + struct.pack(e + "H", len(tags)) + entries + struct.pack(e + "I", 0)


@pytest.mark.parametrize("order", ["II", "MM"])
@pytest.mark.parametrize("kind", [3, 4])
@pytest.mark.parametrize(("samples", "bits", "depth"), [(1, 8, 1), (3, 16, 2), (4, 32, 4)])
def test_tiff_layout_reads_samples_and_bits_of_either_integer_type(
    order: str, kind: int, samples: int, bits: int, depth: int
) -> None:
    data = tiff_layout_header(order, kind, samples, bits)
    assert read_image_layout(data) == (300, 41, samples, depth)


# --------------------------------------------------------------------------- colour kept


@pytest.mark.parametrize("ext", LOSSLESS)
def test_decode_picture_keeps_the_colour_beside_the_grey(ext: str) -> None:
    """The scene's colour evidence reads the picture as decoded: the same pixels as the
    BGR file holds, and the grey image decode_image gives."""
    bgr = colour()
    data = encode(ext, bgr)
    grey, kept = _image.decode_picture(data)
    assert np.array_equal(grey, decode_image(data))
    assert kept is not None and kept.shape == (H, W, 3)
    assert np.array_equal(kept, bgr)
    wide = colour(np.uint16)
    grey16, kept16 = _image.decode_picture(encode(".png", wide))
    assert kept16 is not None and kept16.dtype == np.uint16 and np.array_equal(kept16, wide)
    assert grey16.dtype == np.uint16


def test_decode_picture_has_no_colour_for_grey_or_transparent_pixels() -> None:
    assert _image.decode_picture(encode(".png", ramp()))[1] is None
    bgra = np.dstack((colour(), np.full((H, W), 255, np.uint8)))
    opaque = _image.decode_picture(encode(".png", bgra))[1]
    assert opaque is not None and np.array_equal(opaque, colour())
    bgra[0, 0, 3] = 0  # one transparent pixel: its colour is no one's
    assert _image.decode_picture(encode(".png", bgra))[1] is None


def _png_header(width: int, height: int, colour_type: int, bits: int = 8) -> bytes:
    """A PNG signature and IHDR chunk only: what the header readers look at."""
    ihdr = struct.pack(">IIBBBBB", width, height, bits, colour_type, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (
        b"\x89PNG\r\n\x1a\n"
        + struct.pack(">I", 13)
        + chunk
        + struct.pack(">I", zlib.crc32(chunk) & 0xFFFFFFFF)
    )


@pytest.mark.parametrize(("colour_type", "channels"), [(0, 1), (2, 3), (3, 3), (4, 2), (6, 4)])
def test_png_layout_by_colour_type(colour_type: int, channels: int) -> None:
    """The PNG colour types: grey 1 channel, RGB 3, palette 3 (decoded as BGR), grey and
    alpha 2, RGBA 4; 16 bits are 2 bytes a channel."""
    assert read_image_layout(_png_header(40, 30, colour_type)) == (40, 30, channels, 1)
    if colour_type != 3:  # (a palette holds 8 bits at most)
        assert read_image_layout(_png_header(40, 30, colour_type, 16)) == (40, 30, channels, 2)


@pytest.mark.parametrize(("width", "height"), [(0, 30), (40, 0), (0, 0)])
def test_a_header_of_no_pixels_has_no_size(width: int, height: int) -> None:
    assert read_image_size(_png_header(width, height, 2)) is None
    assert read_image_size(_png_header(1, 1, 2)) == (1, 1)


def test_whether_the_colour_varies_and_the_alpha_hides() -> None:
    """The two questions a no-object reason asks of the picture as decoded: a colour
    picture uniform in grey whose colour varies (a red part on a green table of one
    grey), within a roi or not, and a picture whose alpha hides all of a roi."""
    bgr = np.zeros((40, 60, 3), np.uint8)
    bgr[:] = (0, 128, 0)
    bgr[10:30, 30:50] = (0, 0, 255)
    data = encode(".png", bgr)
    assert _image.colour_varies(data)
    assert _image.colour_varies(data, (20, 5, 20, 20))  # across the red part's edge
    assert not _image.colour_varies(data, (0, 0, 20, 40))  # the green table alone
    assert not _image.colour_varies(encode(".png", ramp()))  # grey: no colour at all
    bgra = np.dstack((bgr, np.full((40, 60), 255, np.uint8)))
    bgra[:, :20, 3] = 0
    with_alpha = encode(".png", bgra)
    assert _image.alpha_hides(with_alpha, (0, 0, 20, 40))
    assert not _image.alpha_hides(with_alpha, (10, 0, 20, 40))
    assert not _image.alpha_hides(data, (0, 0, 20, 40))  # no alpha channel
