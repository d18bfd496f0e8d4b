"""A Python client of the dualgrasp HTTP service (``pip install "dualgrasp[client]"``).

The answer is the library's own :class:`~dualgrasp.GraspResult`, rebuilt from the JSON by
:func:`~dualgrasp.result_from_dict`, so code written against the library works on a
remote service unchanged::

    from dualgrasp.client import Client

    with Client("http://cell-7:8000", api_key=KEY) as client:
        result = client.plan(image="part.png", profile="robust")
        png = client.overlay(image="part.png")
        masked = client.plan(image="part.png", mask="part_mask.png")
        calibration = client.calibrate("board.png", inner_corners=(9, 6), square_mm=20.0)

This is the only module of ``dualgrasp`` that uses the network; it needs httpx (the
``client`` extra) and is not imported by ``import dualgrasp``.

Retries: a 503 (the service is busy, restarting a worker or stopping) and a failure to
connect are retried up to ``retries`` times, after the ``Retry-After`` the service sends
(at most ``max_retry_wait`` s) or an exponential backoff; nothing else is retried, so a
request the service refused for its content fails at once. Every failure raises
:class:`ServiceError`, with the service's problem ``code``, ``status``, ``detail`` and
``request_id``.
"""

from __future__ import annotations

import asyncio
import email.utils
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from numpy.typing import ArrayLike

from . import __version__
from ._serialize import result_from_dict
from ._types import GraspResult

__all__ = ["AsyncClient", "Client", "ImageInput", "ServiceError"]

#: A picture: a path to a file, the encoded bytes, or an image array (grey or BGR, 8 or
#: 16 bit; sent as PNG).
ImageInput = str | PathLike[str] | bytes | np.ndarray

_RETRY_STATUSES = frozenset({503})


class ServiceError(Exception):
    """The service refused the request, or could not be reached.

    Attributes
    ----------
    code : str
        The problem's stable ``code`` (see the service's error table), or
        ``"connection_error"`` when no answer came, or ``"http_<status>"`` when the answer
        was not a problem document (a proxy's error page, say).
    status : int or None
        The HTTP status; ``None`` for a connection error.
    detail : str
        What went wrong.
    request_id : str or None
        The request id the service logged (``X-Request-ID``), for its operators.
    problem : dict
        The whole problem document (empty when there was none).
    """

    def __init__(
        self,
        code: str,
        status: int | None,
        detail: str,
        request_id: str | None = None,
        problem: Mapping[str, Any] | None = None,
    ) -> None:
        self.code = code
        self.status = status
        self.detail = detail
        self.request_id = request_id
        self.problem: dict[str, Any] = dict(problem or {})
        super().__init__(f"{status or '-'} {code}: {detail}")


@dataclass(frozen=True, slots=True)
class _Request:
    path: str
    params: dict[str, str]
    files: dict[str, tuple[str, bytes, str]] | None
    content: bytes | None
    headers: dict[str, str]


def _encode_image(image: ImageInput, field: str = "image") -> tuple[str, bytes]:
    if isinstance(image, np.ndarray):
        import cv2  # the library's own dependency

        if image.dtype == np.bool_:  # a mask: True is part
            image = image.astype(np.uint8) * 255
        ok, buf = cv2.imencode(".png", image)
        if not ok:
            raise ValueError(f"cannot encode an array of shape {image.shape} as PNG")
        return f"{field}.png", buf.tobytes()
    if isinstance(image, bytes | bytearray | memoryview):
        return field, bytes(image)
    path = Path(image)
    return path.name, path.read_bytes()


def _query_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str):
        return ",".join(_query_value(v) for v in np.asarray(value).ravel().tolist())
    return str(value)


def _build(
    path: str,
    image: ImageInput | None,
    boundary: ArrayLike | None,
    center_of_mass: Sequence[float] | None,
    params: Mapping[str, Any],
    mask: ImageInput | None = None,
) -> _Request:
    if (image is None and mask is None) == (boundary is None):
        raise ValueError("give exactly one of image= (and/or mask=) and boundary=")
    if "mask" in params:  # not a query parameter: the file goes beside the image
        raise ValueError("mask is a keyword argument of its own, sent as a multipart file")
    query = {k: _query_value(v) for k, v in params.items() if v is not None and k != "keep_out"}
    zones = params.get("keep_out")
    if zones is not None and len(zones):
        # Keep-out zones: one JSON-encoded list, rectangles and polygons alike.
        query["keep_out"] = json.dumps([np.asarray(z, dtype=np.float64).tolist() for z in zones])
    headers: dict[str, str] = {}
    if boundary is None:
        if center_of_mass is not None:
            query["center_of_mass"] = _query_value(center_of_mass)
        files: dict[str, tuple[str, bytes, str]] = {}
        for field, given in (("image", image), ("mask", mask)):
            if given is not None:
                name, data = _encode_image(given, field)
                files[field] = (name, data, "application/octet-stream")
        return _Request(path, query, files, None, {})
    points = np.asarray(boundary, dtype=np.float64)
    if points.ndim != 2 or points.shape[1:] != (2,):
        raise ValueError(f"boundary must be (m, 2) points, got shape {points.shape}")
    body: dict[str, Any] = {"boundary": points.tolist()}
    if center_of_mass is not None:
        body["center_of_mass"] = [float(center_of_mass[0]), float(center_of_mass[1])]
    headers["Content-Type"] = "application/json"
    return _Request(path, query, None, json.dumps(body).encode(), headers)


def _build_calibrate(
    image: ImageInput, inner_corners: str | Sequence[int], square_mm: float, note: str | None
) -> _Request:
    if isinstance(inner_corners, str):
        corners = inner_corners
    else:
        cols, rows = (int(v) for v in inner_corners)
        corners = f"{cols}x{rows}"
    query = {"inner_corners": corners, "square_mm": _query_value(float(square_mm))}
    if note is not None:
        query["note"] = note
    name, data = _encode_image(image)
    return _Request(
        "/v1/calibrate", query, {"image": (name, data, "application/octet-stream")}, None, {}
    )


def _error(response: httpx.Response) -> ServiceError:
    request_id = response.headers.get("x-request-id")
    problem: dict[str, Any] = {}
    try:
        decoded = response.json()
        if isinstance(decoded, dict):
            problem = decoded
    except ValueError:
        pass
    if "code" in problem and "detail" in problem:
        return ServiceError(
            str(problem["code"]),
            response.status_code,
            str(problem["detail"]),
            problem.get("request_id") or request_id,
            problem,
        )
    text = response.text.strip()[:500] or response.reason_phrase
    return ServiceError(f"http_{response.status_code}", response.status_code, text, request_id)


def _retry_after(response: httpx.Response | None) -> float | None:
    """Seconds from a Retry-After header (delta-seconds or an HTTP date), if any."""
    value = response.headers.get("retry-after") if response is not None else None
    if not value:
        return None
    value = value.strip()
    if value.isdigit():
        return float(value)
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


class _Base:
    def __init__(
        self,
        base_url: str,
        api_key: str | None,
        retries: int,
        backoff: float,
        max_retry_wait: float,
    ) -> None:
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.base_url = base_url
        self.retries = retries
        self.backoff = backoff
        self.max_retry_wait = max_retry_wait
        self._headers = {"User-Agent": f"dualgrasp-client/{__version__}"}
        if api_key:
            self._headers["Authorization"] = f"Bearer {api_key}"

    def _wait(self, attempt: int, response: httpx.Response | None) -> float:
        hinted = _retry_after(response)
        wait = hinted if hinted is not None else self.backoff * 2**attempt
        return min(wait, self.max_retry_wait)

    @staticmethod
    def _send_kwargs(req: _Request) -> dict[str, Any]:
        return {
            "params": req.params,
            "files": req.files,
            "content": req.content,
            "headers": req.headers,
        }


class Client(_Base):
    """A blocking client.

    Parameters
    ----------
    base_url : str
        Where the service is, e.g. ``"http://localhost:8000"``.
    api_key : str, optional
        Sent as ``Authorization: Bearer <key>`` (needed when the service has
        ``DUALGRASP_API_KEYS``).
    timeout : float
        Seconds for connecting, sending and for the answer, each.
    retries : int
        How many times a 503 or a failure to connect is retried (0: never).
    backoff : float
        First wait (s) when the service sends no Retry-After; doubled at each retry.
    max_retry_wait : float
        Longest wait (s) before one retry, whatever Retry-After says.
    transport : httpx.BaseTransport, optional
        For tests, or to reach the service through something other than TCP.
    """

    def __init__(
        self,
        base_url: str,
        api_key: str | None = None,
        timeout: float = 30.0,
        *,
        retries: int = 3,
        backoff: float = 0.5,
        max_retry_wait: float = 30.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, api_key, retries, backoff, max_retry_wait)
        self._http = httpx.Client(
            base_url=base_url, timeout=timeout, headers=self._headers, transport=transport
        )

    def plan(
        self,
        image: ImageInput | None = None,
        *,
        boundary: ArrayLike | None = None,
        mask: ImageInput | None = None,
        center_of_mass: Sequence[float] | None = None,
        **params: Any,
    ) -> GraspResult:
        """Plan a grasp (``POST /v1/grasp``) for a picture or a boundary.

        Parameters
        ----------
        image : path, bytes or ndarray, optional
            The picture (a file, its encoded bytes, or an image array sent as PNG).
        boundary : (m, 2) array_like, optional
            Ordered ``(x, y)`` points (px) instead of a picture.
        mask : path, bytes or ndarray, optional
            A segmentation made elsewhere, of the picture's size (a one-channel PNG file
            or its bytes, or a (height, width) array, bool, uint8 or uint16; part pixels:
            ``True``, the 1s of a 0/1 mask, else from half the range up, >= 128 in 8 bits),
            sent as the multipart field ``mask`` beside ``image``: nothing is thresholded
            then. Alone (no ``image``) the mask is planned as the picture.
        center_of_mass : (2,) sequence of float, optional
            Override of the centre of mass (px).
        **params
            Query parameters: every field of :class:`~dualgrasp.GraspParams`
            (``profile="paper"``, ``min_quality=0.1``, ``keep_out=[(x, y, w, h),
            [(x, y), ...]]``, ``max_span=300``, ...) and any other the service documents
            (``include_dual_points=True``...). ``None`` values are left out.

        Returns
        -------
        GraspResult
            Rebuilt from the answer (see :func:`~dualgrasp.result_from_dict`);
            ``found`` False is a result, not an error.

        Raises
        ------
        ServiceError
            The service refused the request, or could not be reached after the retries.
        """
        req = _build("/v1/grasp", image, boundary, center_of_mass, params, mask)
        return result_from_dict(self._send(req).json())

    def overlay(
        self,
        image: ImageInput | None = None,
        *,
        boundary: ArrayLike | None = None,
        mask: ImageInput | None = None,
        center_of_mass: Sequence[float] | None = None,
        **params: Any,
    ) -> bytes:
        """The grasp drawn over the part, as PNG bytes (``POST /v1/grasp/overlay``).

        Arguments as for :meth:`plan`.
        """
        req = _build("/v1/grasp/overlay", image, boundary, center_of_mass, params, mask)
        return self._send(req).content

    def calibrate(
        self,
        image: ImageInput,
        *,
        inner_corners: str | Sequence[int],
        square_mm: float,
        note: str | None = None,
    ) -> dict[str, Any]:
        """Calibrate a cell from a picture of a chessboard (``POST /v1/calibrate``).

        Parameters
        ----------
        image : path, bytes or ndarray
            The picture of a printed chessboard lying where the parts lie.
        inner_corners : str or (cols, rows)
            Inner corners per row and per column: ``"9x6"`` or ``(9, 6)``.
        square_mm : float
            Side of a square (mm).
        note : str, optional
            Stored as the calibration's ``note``.

        Returns
        -------
        dict
            The calibration file's JSON (``homography``, ``reprojection_error_px``,
            ``board``, ``image_size``, ``note``): save it as ``NAME.json`` in the
            service's ``DUALGRASP_CALIBRATION_DIR`` and plan with ``calibration=NAME``,
            or pass it to :func:`~dualgrasp.calibration_from_dict`.

        Raises
        ------
        ServiceError
            ``no_chessboard`` when the board is not found, as for :meth:`plan`.
        """
        answer: dict[str, Any] = self._send(
            _build_calibrate(image, inner_corners, square_mm, note)
        ).json()
        return answer

    def _send(self, req: _Request) -> httpx.Response:
        attempt = 0
        while True:
            response: httpx.Response | None = None
            try:
                response = self._http.post(req.path, **self._send_kwargs(req))
            except (httpx.ConnectError, httpx.ConnectTimeout, httpx.RemoteProtocolError) as exc:
                if attempt >= self.retries:
                    raise ServiceError("connection_error", None, str(exc) or repr(exc)) from exc
            else:
                if response.status_code < 400:
                    return response
                if response.status_code not in _RETRY_STATUSES or attempt >= self.retries:
                    raise _error(response)
            time.sleep(self._wait(attempt, response))
            attempt += 1

    def close(self) -> None:
        """Close the connections."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncClient(_Base):
    """The same as :class:`Client`, for asyncio: ``await client.plan(...)``.

    Parameters are those of :class:`Client` (``transport`` an ``httpx.AsyncBaseTransport``).
    """

    def __init__(
        self,
        base_url: str,
        api_key: str | None = None,
        timeout: float = 30.0,
        *,
        retries: int = 3,
        backoff: float = 0.5,
        max_retry_wait: float = 30.0,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, api_key, retries, backoff, max_retry_wait)
        self._http = httpx.AsyncClient(
            base_url=base_url, timeout=timeout, headers=self._headers, transport=transport
        )

    async def plan(
        self,
        image: ImageInput | None = None,
        *,
        boundary: ArrayLike | None = None,
        mask: ImageInput | None = None,
        center_of_mass: Sequence[float] | None = None,
        **params: Any,
    ) -> GraspResult:
        """See :meth:`Client.plan`."""
        req = _build("/v1/grasp", image, boundary, center_of_mass, params, mask)
        return result_from_dict((await self._send(req)).json())

    async def overlay(
        self,
        image: ImageInput | None = None,
        *,
        boundary: ArrayLike | None = None,
        mask: ImageInput | None = None,
        center_of_mass: Sequence[float] | None = None,
        **params: Any,
    ) -> bytes:
        """See :meth:`Client.overlay`."""
        req = _build("/v1/grasp/overlay", image, boundary, center_of_mass, params, mask)
        return (await self._send(req)).content

    async def calibrate(
        self,
        image: ImageInput,
        *,
        inner_corners: str | Sequence[int],
        square_mm: float,
        note: str | None = None,
    ) -> dict[str, Any]:
        """See :meth:`Client.calibrate`."""
        req = _build_calibrate(image, inner_corners, square_mm, note)
        answer: dict[str, Any] = (await self._send(req)).json()
        return answer

    async def _send(self, req: _Request) -> httpx.Response:
        attempt = 0
        while True:
            response: httpx.Response | None = None
            try:
                response = await self._http.post(req.path, **self._send_kwargs(req))
            except (httpx.ConnectError, httpx.ConnectTimeout, httpx.RemoteProtocolError) as exc:
                if attempt >= self.retries:
                    raise ServiceError("connection_error", None, str(exc) or repr(exc)) from exc
            else:
                if response.status_code < 400:
                    return response
                if response.status_code not in _RETRY_STATUSES or attempt >= self.retries:
                    raise _error(response)
            await asyncio.sleep(self._wait(attempt, response))
            attempt += 1

    async def aclose(self) -> None:
        """Close the connections."""
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()
