"""The FastAPI application: routes, error mapping, middleware, worker pool lifecycle.

``uvicorn service.app:app`` serves :data:`app`, built on first access from the
``DUALGRASP_*`` environment; :func:`create_app` builds one from explicit settings.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import threading
from collections.abc import AsyncIterator
from typing import Annotated, Any, Literal

from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from starlette.responses import Response

import dualgrasp

from . import openapi as api_doc
from ._testhold import HOLD_HEADER, hold_path
from .auth import require_api_key
from .calibrations import CalibrationStore
from .errors import CLOSE_CONNECTION, problem_response
from .jobs import Job, JobKind, Reply
from .limits import check_image_header, read_grasp_body
from .log import configure_logging
from .metrics import CONTENT_TYPE as METRICS_CONTENT_TYPE
from .metrics import Metrics
from .middleware import (
    BodyLimitMiddleware,
    ProblemCORSMiddleware,
    RequestContextMiddleware,
    UploadBudget,
    limit_heap_retention,
    state,
)
from .models import GraspResponse, Health, Ready
from .params import GraspQuery, grasp_query, reject_unknown_query
from .pool import WorkerPool, worker_env
from .problems import ProblemError
from .settings import Settings
from .ui import add_ui_routes

__all__ = ["app", "begin_shutdown", "create_app"]

_HTTP_CODES = {
    400: "malformed_request",
    401: "unauthorized",
    404: "not_found",
    405: "method_not_allowed",
    413: "body_too_large",
    415: "unsupported_media_type",
}


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application; its worker pool starts with the ASGI lifespan.

    Parameters
    ----------
    settings : Settings, optional
        Read from the ``DUALGRASP_*`` environment when omitted.
    """
    settings = settings or Settings.from_env()
    configure_logging(settings.log_level)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = WorkerPool(
            settings.workers,
            queue_size=settings.queue_size,
            timeout_s=settings.timeout_s,
            startup_timeout_s=settings.startup_timeout_s,
            env=worker_env(settings.max_pixels),
            on_fatal=lambda: _give_up(app),
        )
        app.state.pool = pool
        app.state.loop = asyncio.get_running_loop()
        limit_heap_retention()
        try:
            await pool.start()
            _chain_server_signals(app)
            yield
        finally:
            # uvicorn runs this after its own graceful period: every request is answered
            # or abandoned by then, so a job still running has nobody waiting for it.
            await pool.close(grace_s=1.0)

    app = FastAPI(
        title="dualgrasp",
        version=dualgrasp.__version__,
        summary="Four frictionless grasping points for a planar part, from its picture.",
        description=api_doc.DESCRIPTION,
        lifespan=lifespan,
        # Swagger UI and ReDoc from shipped assets, not a CDN (service/ui.py).
        docs_url=None,
        redoc_url=None,
        generate_unique_id_function=api_doc.operation_id,
        # A trailing slash is a 404 problem naming the endpoint, not a bare 307.
        redirect_slashes=False,
    )
    app.state.settings = settings
    app.state.calibrations = CalibrationStore(settings.calibration_dir)
    app.state.pool = None
    app.state.fatal = False
    app.state.stopping = False
    app.state.loop = None
    app.state.uploads = UploadBudget(settings.max_body_bytes, settings.max_inflight_bytes)
    metrics = Metrics(
        lambda: app.state.pool.stats() if app.state.pool is not None else None,
        lambda: (app.state.uploads.held, app.state.uploads.max_inflight),
    )
    app.state.metrics = metrics

    _add_routes(app)
    add_ui_routes(app)
    _add_exception_handlers(app)
    app.add_middleware(
        BodyLimitMiddleware,
        budget=app.state.uploads,
        body_timeout_s=settings.body_timeout_s,
        stopping=lambda: app.state.stopping,
    )
    app.add_middleware(
        RequestContextMiddleware,
        metrics=metrics,
        routes=frozenset(getattr(r, "path", "") for r in app.routes),
    )
    if settings.cors_origins:
        # Outermost: preflights are answered before authentication, and every answer
        # (problems from the limits included) carries the headers a browser needs.
        app.add_middleware(
            ProblemCORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "POST"],
            allow_headers=["Authorization", "Content-Type", "X-Request-Id"],
            expose_headers=["X-Request-Id", "Retry-After"],
            max_age=600,
        )
    app.openapi = lambda: api_doc.build_openapi(app)  # type: ignore[method-assign]
    return app


def begin_shutdown(app: FastAPI) -> None:
    """The first moment of a stop (SIGTERM), in the event loop's thread.

    Queued requests are answered at once (503 ``shutting_down`` with ``Retry-After``), so a
    balancer or client retries them elsewhere instead of watching them time out; running
    ones go on, and any still running when ``DUALGRASP_GRACEFUL_TIMEOUT_S`` is over is
    answered the same way, so nobody gets a cut connection. ``python -m service`` calls
    this from its signal handler (:mod:`service.__main__`), and a plain uvicorn's signal
    handler is wrapped to call it too (:func:`_chain_server_signals`); the server's own
    graceful timeout is set a little longer.
    """
    pool: WorkerPool | None = app.state.pool
    if app.state.stopping:
        return
    app.state.stopping = True
    if pool is None:
        return
    pool.begin_close()
    settings: Settings = app.state.settings
    asyncio.get_running_loop().call_later(settings.graceful_timeout_s, pool.cut_running)


def _chain_server_signals(app: FastAPI) -> None:
    """Begin the shutdown at the signal itself, however the app is served.

    uvicorn installs its signal handlers (its server's ``handle_exit``) before the
    lifespan starts, and tells the app nothing until every connection is done: under a
    plain ``uvicorn service.app:app`` readiness stayed 200 after SIGTERM. So a handler
    found to be a uvicorn server's is wrapped: :func:`begin_shutdown` at once (readiness
    fails, queued requests are answered, new ``/v1`` requests get 503 ``shutting_down``),
    and uvicorn's own stop (closing the listening socket) ``DUALGRASP_DRAIN_S`` later, so
    connections opened meanwhile are answered rather than reset. A second signal goes to
    uvicorn at once (a second Ctrl-C forces the exit). Anything else (a test's event
    loop, another server) is left alone.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    try:
        import uvicorn
    except ImportError:  # pragma: no cover - uvicorn is the service's server
        return
    loop = asyncio.get_running_loop()
    drain_s: float = app.state.settings.drain_s
    for sig in (signal.SIGTERM, signal.SIGINT):
        previous = signal.getsignal(sig)
        if not isinstance(getattr(previous, "__self__", None), uvicorn.Server):
            continue

        def on_signal(signum: int, frame: Any, previous: Any = previous) -> None:
            # In the main thread, maybe in the middle of the loop's own code: hand over.
            loop.call_soon_threadsafe(_stop, app, previous, signum, frame, drain_s)

        signal.signal(sig, on_signal)


def _stop(app: FastAPI, server_exit: Any, signum: int, frame: Any, drain_s: float) -> None:
    first = not app.state.stopping
    begin_shutdown(app)
    if first and drain_s > 0:
        asyncio.get_running_loop().call_later(drain_s, server_exit, signum, frame)
    else:
        server_exit(signum, frame)


def _give_up(app: FastAPI) -> None:
    """The pool cannot start workers: stop serving; ``python -m service`` then exits 3."""
    app.state.fatal = True
    os.kill(os.getpid(), signal.SIGTERM)


def _add_routes(app: FastAPI) -> None:
    # Authentication first, then the query's names (every route: unknown or repeated
    # parameters are a 400, whatever the endpoint).
    v1 = [Depends(require_api_key), Depends(reject_unknown_query)]
    ops = [Depends(reject_unknown_query)]

    @app.post(
        "/v1/grasp",
        summary="Plan four grasping points",
        operation_id="planGrasp",
        description=api_doc.GRASP_DESCRIPTION,
        response_model=GraspResponse,
        responses=api_doc.grasp_responses("json"),
        openapi_extra=api_doc.GRASP_REQUEST_BODY,
        dependencies=v1,
        tags=["grasp"],
    )
    async def grasp(
        request: Request, query: Annotated[GraspQuery, Depends(grasp_query)]
    ) -> Response:
        return await _plan(request, query, "json")

    @app.post(
        "/v1/grasp/overlay",
        summary="Render the grasp as a PNG",
        operation_id="renderOverlay",
        description=api_doc.OVERLAY_DESCRIPTION,
        response_class=Response,
        responses=api_doc.grasp_responses("png"),
        openapi_extra=api_doc.GRASP_REQUEST_BODY,
        dependencies=v1,
        tags=["grasp"],
    )
    async def grasp_overlay(
        request: Request, query: Annotated[GraspQuery, Depends(grasp_query)]
    ) -> Response:
        return await _plan(request, query, "png")

    @app.post(
        "/v1/calibrate",
        operation_id="calibrateCamera",
        summary="Calibrate a cell from a picture of a chessboard",
        description=api_doc.CALIBRATE_DESCRIPTION,
        responses=api_doc.calibrate_responses(),
        openapi_extra=api_doc.CALIBRATE_REQUEST_BODY,
        dependencies=v1,
        tags=["calibration"],
    )
    async def calibrate(
        request: Request,
        inner_corners: Annotated[
            str,
            Query(
                description="Inner corners per row and per column, `COLSxROWS` (9x6 for a "
                "board of 10 x 7 squares)."
            ),
        ],
        square_mm: Annotated[float, Query(description="Side of a square (mm), > 0.")],
        note: Annotated[str | None, Query(description="Stored as the file's `note`.")] = None,
    ) -> Response:
        return await _calibrate(request, inner_corners, square_mm, note)

    @app.get(
        "/healthz",
        summary="The process serves and its worker pool is alive",
        operation_id="getHealth",
        dependencies=ops,
        response_model=Health,
        responses=api_doc.HEALTH_RESPONSES,
        tags=["operations"],
    )
    async def healthz(request: Request) -> Response:
        # Liveness, for container healthchecks: never 503 for being busy (an orchestrator
        # would kill a replica for its load), only for a pool that cannot heal.
        pool: WorkerPool | None = request.app.state.pool
        if pool is None or not pool.alive or request.app.state.fatal:
            raise ProblemError("not_alive", "the worker pool has given up starting workers")
        return JSONResponse({"status": "ok"})

    @app.get(
        "/readyz",
        summary="The worker pool can take work",
        operation_id="getReadiness",
        dependencies=ops,
        response_model=Ready,
        responses=api_doc.READY_RESPONSES,
        tags=["operations"],
    )
    async def readyz(request: Request) -> Response:
        pool: WorkerPool | None = request.app.state.pool
        uploads: UploadBudget = request.app.state.uploads
        stats = pool.stats() if pool is not None else None
        stopping = request.app.state.stopping
        if stats is None or stopping or not stats.can_take_work or uploads.exhausted:
            if stats is None:
                why = "the worker pool is not started"
            elif stopping or stats.closing:
                why = "the service is stopping"
            elif stats.idle + stats.busy == 0:
                why = "no worker process is alive (replacements are starting)"
            elif not stats.can_take_work:
                why = "every worker is busy and the queue is full"
            else:
                why = (
                    f"the upload budget is exhausted: {uploads.held} bytes of request bodies "
                    f"are held, {uploads.free} of DUALGRASP_MAX_INFLIGHT_BYTES="
                    f"{uploads.max_inflight} are free, less than one body of "
                    f"DUALGRASP_MAX_BODY_BYTES={uploads.limit}"
                )
            raise ProblemError(
                "not_ready",
                why,
                extra={"upload_bytes_held": uploads.held, "upload_bytes_free": uploads.free},
            )
        alive = stats.idle + stats.busy
        return JSONResponse(
            {
                "status": "ready",
                "workers": alive,
                "workers_configured": stats.size,
                "degraded": alive < stats.size,
                "busy": stats.busy,
                "waiting": stats.waiting,
                "queue_size": stats.queue_size,
                "upload_bytes_held": uploads.held,
                "upload_bytes_free": uploads.free,
            }
        )

    @app.get(
        "/metrics",
        summary="Prometheus metrics",
        operation_id="getMetrics",
        dependencies=ops,
        response_class=Response,
        responses=api_doc.METRICS_RESPONSES,
        tags=["operations"],
    )
    async def metrics(request: Request) -> Response:
        return Response(request.app.state.metrics.render(), media_type=METRICS_CONTENT_TYPE)


async def _plan(request: Request, query: GraspQuery, output: Literal["json", "png"]) -> Response:
    settings: Settings = request.app.state.settings
    pool: WorkerPool | None = request.app.state.pool
    if pool is None:
        raise ProblemError("not_ready", "the worker pool is not started")
    kind: JobKind
    try:
        body = await read_grasp_body(request)
    except ClientDisconnect:
        # Gone while uploading: nothing to answer, nothing to log as an error.
        state(request.scope)["problem_code"] = "client_closed_request"
        return Response(status_code=499)
    kind, data = body.kind, body.data
    if kind == "image":
        check_image_header(data, settings.max_pixels, settings.max_decoded_bytes)
    if body.mask is not None:
        check_image_header(body.mask, settings.max_pixels, settings.max_decoded_bytes)
    if settings.test_hold_dir:
        kind, data = _test_hold(request, settings.test_hold_dir, kind, data)
    job = Job(
        kind=kind,
        data=data,
        params=_params_kwargs(query),
        center_of_mass=query.center_of_mass,
        output=output,
        include_dual_points=query.include_dual_points,
        max_pixels=settings.max_pixels,
        max_boundary_points=settings.max_boundary_points,
        mask=body.mask,
        at=query.at,
        roi=query.roi,
        request_id=state(request.scope).get("request_id"),
    )
    reply = await _await_job(request, pool, job)
    if reply is None:
        return Response(status_code=499)
    st = state(request.scope)
    st["tested"], st["found"], st["compute_ms"] = reply.tested, reply.found, reply.compute_ms
    if not reply.ok:
        raise ProblemError(reply.code, reply.detail)
    request.app.state.metrics.observe_compute(reply.compute_ms / 1e3, reply.tested, reply.found)
    return Response(reply.content, media_type=reply.media_type)


async def _await_job(request: Request, pool: WorkerPool, job: Job) -> Reply | None:
    """The job's reply, or ``None`` when the client went away first (logged as 499)."""
    run = asyncio.ensure_future(pool.run(job))
    # Whatever happens to this request, the job's outcome is consumed (no "exception was
    # never retrieved" at shutdown).
    run.add_done_callback(_consume)
    gone = asyncio.ensure_future(_disconnected(request))
    try:
        await asyncio.wait({run, gone}, return_when=asyncio.FIRST_COMPLETED)
    except asyncio.CancelledError:
        # The server cut the request (past its graceful timeout): the job leaves the queue
        # too; a running one is stopped by the pool's close.
        run.cancel()
        raise
    finally:
        gone.cancel()
    if not run.done():
        # The client went away: leave the queue (a job already running finishes, its
        # worker is not killed for it); 499 is for the log, nobody reads it.
        run.cancel()
        state(request.scope)["problem_code"] = "client_closed_request"
        return None
    return run.result()


async def _calibrate(
    request: Request, inner_corners: str, square_mm: float, note: str | None
) -> Response:
    """``POST /v1/calibrate``: the chessboard is found in a worker, not on the event loop."""
    settings: Settings = request.app.state.settings
    pool: WorkerPool | None = request.app.state.pool
    if pool is None:
        raise ProblemError("not_ready", "the worker pool is not started")
    try:
        corners = dualgrasp.parse_inner_corners(inner_corners)
    except dualgrasp.InvalidParameterError as exc:
        raise ProblemError("invalid_parameter", exc.detail) from None
    if not (math.isfinite(square_mm) and square_mm > 0):
        raise ProblemError("invalid_parameter", "square_mm must be a finite number > 0 (mm)")
    try:
        body = await read_grasp_body(request)
    except ClientDisconnect:
        state(request.scope)["problem_code"] = "client_closed_request"
        return Response(status_code=499)
    kind, data = body.kind, body.data
    if kind != "image":
        raise ProblemError("unsupported_media_type", "send the chessboard picture as an image")
    check_image_header(data, settings.max_pixels, settings.max_decoded_bytes)
    job = Job(
        kind="chessboard",
        data=data,
        params={"inner_corners": corners, "square_mm": square_mm, "note": note},
        center_of_mass=None,
        output="json",
        include_dual_points=False,
        max_pixels=settings.max_pixels,
        max_boundary_points=settings.max_boundary_points,
        request_id=state(request.scope).get("request_id"),
    )
    reply = await _await_job(request, pool, job)
    if reply is None:
        return Response(status_code=499)
    if not reply.ok:
        raise ProblemError(reply.code, reply.detail)
    return Response(reply.content, media_type=reply.media_type)


def _test_hold(
    request: Request, directory: str, kind: JobKind, data: bytes
) -> tuple[JobKind, bytes]:
    """The tests' holding job instead of the request's (only with DUALGRASP_TEST_HOLD_DIR)."""
    token = request.headers.get(HOLD_HEADER)
    if token is None:
        return kind, data
    path = hold_path(directory, token)
    if path is None:
        raise ProblemError("malformed_request", f"bad {HOLD_HEADER} token")
    return "hold", path.encode()


def _consume(fut: asyncio.Future[Any]) -> None:
    if not fut.cancelled():
        fut.exception()


async def _disconnected(request: Request) -> None:
    """Return when the client disconnects (the body is read: the next message says so)."""
    while (await request.receive())["type"] != "http.disconnect":
        pass


def _params_kwargs(query: GraspQuery) -> dict[str, Any]:
    p = query.params
    return {name: getattr(p, name) for name in p.__dataclass_fields__}


def _add_exception_handlers(app: FastAPI) -> None:
    routes = frozenset(getattr(r, "path", "") for r in app.routes)

    def respond(request: Request, code: str, detail: str, **kw: Any) -> Response:
        state(request.scope)["problem_code"] = code
        response = problem_response(
            code,
            detail,
            instance=request.url.path,
            request_id=state(request.scope).get("request_id"),
            **kw,
        )
        if code in CLOSE_CONNECTION:
            response.headers["Connection"] = "close"
        return response

    @app.exception_handler(ProblemError)
    async def on_problem(request: Request, exc: ProblemError) -> Response:
        return respond(request, exc.code, exc.detail, extra=exc.extra)

    @app.exception_handler(RequestValidationError)
    async def on_validation(request: Request, exc: RequestValidationError) -> Response:
        errors = [
            {"parameter": str(e["loc"][-1]) if e.get("loc") else "", "message": e.get("msg", "")}
            for e in exc.errors()
        ]
        detail = "; ".join(f"{e['parameter']}: {e['message']}" for e in errors)
        return respond(request, "invalid_parameter", detail, extra={"errors": errors})

    @app.exception_handler(StarletteHTTPException)
    async def on_http(request: Request, exc: StarletteHTTPException) -> Response:
        code = _HTTP_CODES.get(exc.status_code)
        if code is None:
            code = "malformed_request" if 400 <= exc.status_code < 500 else "internal_error"
        detail = str(exc.detail)
        path = request.url.path
        if exc.status_code == 404 and path.endswith("/") and path.rstrip("/") in routes:
            # No redirect (a POST client rarely follows one): the problem names the path.
            detail = f"no endpoint {path}; the endpoint is {path.rstrip('/')} (no trailing slash)"
        response = respond(request, code, detail)
        for name, value in (exc.headers or {}).items():
            response.headers[name] = value
        return response


app: FastAPI  # built lazily by __getattr__ below
_app: FastAPI | None = None


def __getattr__(name: str) -> Any:
    # ``app`` is built on first use, so importing this module (create_app, tests) does not
    # read the environment.
    global _app
    if name == "app":
        if _app is None:
            _app = create_app()
        return _app
    raise AttributeError(name)
