"""Reading a ``/v1/grasp*`` body and the cheap checks made before any worker is used.

Three body types, chosen by ``Content-Type``: multipart (file in field ``image``, and
optionally a segmentation in field ``mask``, or the mask alone), raw
image bytes (``image/*`` or ``application/octet-stream``; the format is decided from the
bytes' signature), or a JSON boundary. The byte limit is enforced while the body streams
in (:class:`service.middleware.BodyLimitMiddleware`); the pixel limit from the image
header, before anything is decoded.
"""

from __future__ import annotations

from dataclasses import dataclass

from python_multipart.multipart import parse_options_header
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.types import Message

from dualgrasp import DualGraspError, read_image_layout

from .jobs import BodyKind
from .problems import ProblemError, code_for_library_error

__all__ = ["IMAGE_MEDIA_TYPES", "GraspBody", "check_image_header", "read_grasp_body"]

#: Advertised raw-body types; any other ``image/*`` is accepted too and judged by its bytes.
IMAGE_MEDIA_TYPES = (
    "image/png",
    "image/jpeg",
    "image/bmp",
    "image/tiff",
    "image/webp",
    "application/octet-stream",
)
#: Non-file multipart fields tolerated before the parser gives up (they are refused anyway,
#: with a clearer message than the parser's).
_MAX_FORM_FIELDS = 16
#: The multipart file fields read.
_FILE_FIELDS = ("image", "mask")


@dataclass(frozen=True, slots=True)
class GraspBody:
    """A read body: the image (or boundary) bytes and an optional mask."""

    kind: BodyKind
    data: bytes
    mask: bytes | None = None


async def read_grasp_body(request: Request) -> GraspBody:
    """Classify and read the body.

    Raises
    ------
    ProblemError
        415 for an unsupported Content-Type, 400 for an empty or malformed body,
        413 (from the middleware) for one over the byte limit.
    """
    media = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    ):
        return GraspBody("boundary", await _nonempty(request))
    if media == "multipart/form-data":
        image, mask = await _multipart_image(request)
        # A mask alone is planned as the picture (it is one).
        data = image if image is not None else mask
        assert data is not None  # _multipart_image requires one of the two
        return GraspBody("image", data, mask)
    if media.startswith("image/") or media == "application/octet-stream":
        return GraspBody("image", await _nonempty(request))
    if not media and _declares_no_body(request):
        # Nothing sent at all: the missing body is the mistake, not its (absent) type.
        raise ProblemError("empty_body", "the request has no body (and no Content-Type)")
    shown = repr(media) if media else "no Content-Type"
    raise ProblemError(
        "unsupported_media_type",
        f"{shown} is not accepted; send multipart/form-data (file in field 'image'), "
        "raw image bytes (image/png, image/jpeg, image/bmp, image/tiff, image/webp, "
        "application/octet-stream) or application/json (a boundary)",
    )


def _declares_no_body(request: Request) -> bool:
    """``Content-Length: 0``, or neither a length nor a transfer coding (RFC 9112, 6.3:
    a request without either has no body)."""
    length = request.headers.get("content-length")
    if length is not None:
        return length.strip() == "0"
    return "transfer-encoding" not in request.headers


async def _nonempty(request: Request) -> bytes:
    body = await read_body(request)
    if not body:
        raise ProblemError("empty_body", "the request has no body")
    return body


async def read_body(request: Request) -> bytes:
    """The whole body as one ``bytes``, its one copy counted in the upload budget.

    The body arrives in chunks (~64 KiB each), which are counted as they arrive
    (:class:`service.middleware.BodyLimitMiddleware`); joining them into the one buffer
    the worker gets needs as many bytes again for a moment, so those are taken from the
    budget too for the moment of the join (503 ``uploads_full`` if they do not fit), and
    the chunks are dropped at once. From then on the body is held once, and streamed to
    the worker from that buffer (:mod:`service.pool`).
    """
    chunks: list[bytes] = []
    async for chunk in request.stream():
        if chunk:
            chunks.append(chunk)
    if len(chunks) <= 1:
        return chunks[0] if chunks else b""  # no copy to make
    total = sum(map(len, chunks))
    budget = getattr(request.app.state, "uploads", None)
    if budget is not None and not budget.take(total):
        raise ProblemError(
            "uploads_full",
            f"request bodies of {budget.held} bytes are being received or computed; "
            f"assembling this one ({total} bytes) would pass DUALGRASP_MAX_INFLIGHT_BYTES="
            f"{budget.max_inflight}",
        )
    try:
        body = b"".join(chunks)
        chunks.clear()
    finally:
        if budget is not None:
            budget.give(total)
    return body


class _CloseDelimiter:
    """Watches a body stream for the multipart close delimiter ``--boundary--``.

    The parser (python-multipart) drops a part that the body ends inside and reports
    nothing: a body cut short after its first boundary reads as a form with no file. Only
    a body that reached its close delimiter is a whole multipart body (RFC 2046, 5.1.1).
    """

    def __init__(self, request: Request) -> None:
        _, options = parse_options_header(request.headers.get("content-type", ""))
        boundary = options.get(b"boundary", b"")
        self.close = b"--" + boundary + b"--" if boundary else b""
        self.seen = False
        self._tail = b""
        self._receive = request.receive

    async def receive(self) -> Message:
        message = await self._receive()
        if self.close and not self.seen and message.get("type") == "http.request":
            window = self._tail + message.get("body", b"")
            self.seen = self.close in window
            self._tail = window[-(len(self.close) - 1) :]
        return message


async def _multipart_image(request: Request) -> tuple[bytes | None, bytes | None]:
    """The files of the fields ``image`` and ``mask`` (at least one of them)."""
    watch = _CloseDelimiter(request)
    watched = Request(request.scope, watch.receive)
    try:
        # One file more than the fields: a field given twice gets its own message below,
        # not the parser's "too many files".
        form = await watched.form(max_files=len(_FILE_FIELDS) + 1, max_fields=_MAX_FORM_FIELDS)
    except HTTPException as exc:  # python-multipart's parse errors, as Starlette words them
        raise ProblemError("malformed_multipart", str(exc.detail)) from None
    try:
        if not watch.seen:
            raise ProblemError(
                "malformed_multipart",
                "the multipart body ends before its closing boundary "
                f"{watch.close.decode('latin-1')!r}: truncated or not multipart",
            )
        others = sorted({key for key, _ in form.multi_items() if key not in _FILE_FIELDS})
        if others:
            raise ProblemError(
                "unexpected_field",
                f"unexpected multipart field(s) {', '.join(map(repr, others))}: only the file "
                "fields 'image' and 'mask' are read; parameters go in the query string",
            )
        files: dict[str, bytes] = {}
        for name in _FILE_FIELDS:
            values = form.getlist(name)
            if not values:
                continue
            if len(values) > 1:
                raise ProblemError(
                    "malformed_multipart", f"the multipart field {name!r} is given more than once"
                )
            upload = values[0]
            if not isinstance(upload, UploadFile):
                raise ProblemError(
                    "missing_image" if name == "image" else "malformed_multipart",
                    f"the multipart field {name!r} must be a file, not a text value",
                )
            files[name] = await upload.read()
            if not files[name]:
                raise ProblemError("empty_body", f"the file in the field {name!r} is empty")
        if not files:
            raise ProblemError(
                "missing_image", "no file in the multipart field 'image' (or 'mask')"
            )
    finally:
        await form.close()
    return files.get("image"), files.get("mask")


def check_image_header(data: bytes, max_pixels: int, max_decoded_bytes: int | None = None) -> None:
    """413 when the header declares more than ``max_pixels``, or a picture that decodes
    to more than ``max_decoded_bytes`` (width x height x channels x bytes per channel);
    nothing is decoded.

    An unreadable header is let through: the worker's decoder then refuses it (415) and
    enforces the pixel limit itself.
    """
    try:
        layout = read_image_layout(data)
    except DualGraspError as exc:
        raise ProblemError(code_for_library_error(exc.code), exc.detail) from None
    if layout is None:
        return
    width, height, channels, depth = layout
    if width * height > max_pixels:
        raise ProblemError(
            "image_too_large",
            f"the image declares {width} x {height} = {width * height} pixels; "
            f"the limit is {max_pixels}",
        )
    decoded = width * height * channels * depth
    if max_decoded_bytes is not None and decoded > max_decoded_bytes:
        raise ProblemError(
            "image_too_large",
            f"the image declares {width} x {height} pixels of {channels} channel(s) of "
            f"{8 * depth} bits: {decoded} bytes decoded; the limit is "
            f"DUALGRASP_MAX_DECODED_BYTES={max_decoded_bytes}",
        )
