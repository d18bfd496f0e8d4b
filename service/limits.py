"""Reading a ``/v1/grasp*`` body and the cheap checks made before any worker is used.

Three body types, chosen by ``Content-Type``: multipart (file in field ``image``), raw
image bytes (``image/*`` or ``application/octet-stream``; the format is decided from the
bytes' signature), or a JSON boundary. The byte limit is enforced while the body streams
in (:class:`service.middleware.BodyLimitMiddleware`); the pixel limit from the image
header, before anything is decoded.
"""

from __future__ import annotations

from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException
from starlette.requests import Request

from dualgrasp import DualGraspError, read_image_size

from .jobs import BodyKind
from .problems import ProblemError, code_for_library_error

__all__ = ["IMAGE_MEDIA_TYPES", "check_image_header", "read_grasp_body"]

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


async def read_grasp_body(request: Request) -> tuple[BodyKind, bytes]:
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
        return "boundary", await _nonempty(request)
    if media == "multipart/form-data":
        return "image", await _multipart_image(request)
    if media.startswith("image/") or media == "application/octet-stream":
        return "image", await _nonempty(request)
    shown = repr(media) if media else "no Content-Type"
    raise ProblemError(
        "unsupported_media_type",
        f"{shown} is not accepted; send multipart/form-data (file in field 'image'), "
        "raw image bytes (image/png, image/jpeg, image/bmp, image/tiff, image/webp, "
        "application/octet-stream) or application/json (a boundary)",
    )


async def _nonempty(request: Request) -> bytes:
    body = await request.body()
    if not body:
        raise ProblemError("empty_body", "the request has no body")
    return body


async def _multipart_image(request: Request) -> bytes:
    try:
        form = await request.form(max_files=1, max_fields=_MAX_FORM_FIELDS)
    except HTTPException as exc:  # python-multipart's parse errors, as Starlette words them
        raise ProblemError("malformed_multipart", str(exc.detail)) from None
    try:
        others = sorted({key for key, _ in form.multi_items() if key != "image"})
        if others:
            raise ProblemError(
                "unexpected_field",
                f"unexpected multipart field(s) {', '.join(map(repr, others))}: only the file "
                "field 'image' is read; parameters go in the query string",
            )
        values = form.getlist("image")
        if not values:
            raise ProblemError("missing_image", "no file in the multipart field 'image'")
        upload = values[0]
        if not isinstance(upload, UploadFile):
            raise ProblemError(
                "missing_image", "the multipart field 'image' must be a file, not a text value"
            )
        data = await upload.read()
    finally:
        await form.close()
    if not data:
        raise ProblemError("empty_body", "the file in the field 'image' is empty")
    return data


def check_image_header(data: bytes, max_pixels: int) -> None:
    """413 when the header declares more than ``max_pixels``; nothing is decoded.

    An unreadable header is let through: the worker's decoder then refuses it (415) and
    enforces the same limit itself.
    """
    try:
        size = read_image_size(data)
    except DualGraspError as exc:
        raise ProblemError(code_for_library_error(exc.code), exc.detail) from None
    if size is None:
        return
    width, height = size
    if width * height > max_pixels:
        raise ProblemError(
            "image_too_large",
            f"the image declares {width} x {height} = {width * height} pixels; "
            f"the limit is {max_pixels}",
        )
