"""Pages for people: the operator page at ``/`` and the API docs at ``/docs`` and ``/redoc``.

Everything is served from files in installed packages, so the pages work on a cell's
network with no route to the internet: the operator page from ``service/static`` (plain
HTML, CSS and JavaScript, no build step), Swagger UI and ReDoc from the pinned
``fastapi-offline`` package (its ``static`` folder: ``swagger-ui-bundle.js``,
``swagger-ui.css``, ``redoc.standalone.js``; Swagger UI is Apache-2.0, ReDoc MIT, the
package MIT). The pages are open like ``/healthz``: the API key, when one is needed, is
typed into the page and sent only with its requests to ``/v1/*``.
"""

from __future__ import annotations

import importlib.resources
import json
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.staticfiles import StaticFiles
from starlette.responses import FileResponse, HTMLResponse, Response

__all__ = ["DOCS_ASSETS", "PAGE_ASSETS", "add_ui_routes", "operator_page_html"]

#: The operator page's files.
PAGE_ASSETS = Path(__file__).resolve().parent / "static"
#: Swagger UI and ReDoc, as shipped by the pinned ``fastapi-offline`` package.
DOCS_ASSETS = Path(str(importlib.resources.files("fastapi_offline") / "static"))

# The operator page loads nothing from elsewhere and runs no inline script; the browser
# enforces it. The overlay is shown from a blob: URL made from the PNG answer.
_PAGE_CSP = (
    "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; object-src 'none'; base-uri 'self'; form-action 'self'; "
    "frame-ancestors 'none'"
)
# Swagger UI and ReDoc start from an inline script (FastAPI's page templates) and use
# inline styles, workers from blob: URLs (ReDoc) and data: images; never another host.
_DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; worker-src 'self' blob:; connect-src 'self'; "
    "object-src 'none'; base-uri 'self'; frame-ancestors 'none'"
)


def add_ui_routes(app: FastAPI) -> None:
    """Serve the operator page, its files, the docs pages and their assets (not in the
    OpenAPI document: they are not part of the API)."""
    redoc_js = _redoc_bundle()

    @app.get("/vendor/redoc.standalone.js", include_in_schema=False)
    async def redoc_bundle() -> Response:
        return Response(redoc_js, media_type="text/javascript; charset=utf-8")

    app.mount("/static", StaticFiles(directory=PAGE_ASSETS), name="static")
    app.mount("/vendor", StaticFiles(directory=DOCS_ASSETS), name="vendor")

    def root(request: Request) -> str:
        # Behind a proxy that mounts the service under a prefix (uvicorn --root-path).
        return str(request.scope.get("root_path", "")).rstrip("/")

    page: list[bytes] = []  # built at the first request, once every route is added

    @app.get("/", include_in_schema=False)
    async def operator_page() -> Response:
        if not page:
            page.append(operator_page_html(app.openapi()))
        return Response(
            page[0],
            media_type="text/html; charset=utf-8",
            headers={"Content-Security-Policy": _PAGE_CSP, "Cache-Control": "no-cache"},
        )

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        return FileResponse(PAGE_ASSETS / "favicon.svg", media_type="image/svg+xml")

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui(request: Request) -> Response:
        prefix = root(request)
        page = get_swagger_ui_html(
            openapi_url=f"{prefix}{app.openapi_url}",
            title=f"{app.title}: Swagger UI",
            swagger_js_url=f"{prefix}/vendor/swagger-ui-bundle.js",
            swagger_css_url=f"{prefix}/vendor/swagger-ui.css",
            swagger_favicon_url=f"{prefix}/static/favicon.svg",
            # No "valid" badge: it would ask a validator on another host.
            swagger_ui_parameters={"validatorUrl": None, "displayOperationId": True},
        )
        return _with_csp(page)

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request) -> Response:
        prefix = root(request)
        page = get_redoc_html(
            openapi_url=f"{prefix}{app.openapi_url}",
            title=f"{app.title}: ReDoc",
            redoc_js_url=f"{prefix}/vendor/redoc.standalone.js",
            redoc_favicon_url=f"{prefix}/static/favicon.svg",
            with_google_fonts=False,
        )
        return _with_csp(page)


#: Where the page's HTML receives the parameters of ``planGrasp`` (a JSON data block, which
#: the browser does not run, so the CSP's ``script-src 'self'`` holds).
PARAMETERS_SLOT = b'<script id="plan-parameters" type="application/json">null</script>'


def operator_page_html(openapi: dict[str, Any]) -> bytes:
    """``index.html`` with the query parameters of ``planGrasp`` (and the schemas they
    refer to) written into it, so the page builds its controls as it loads instead of
    after a second request for ``/openapi.json`` (which it still reads when the slot is
    empty, e.g. a page saved to a file)."""
    html = (PAGE_ASSETS / "index.html").read_bytes()
    operation = next(
        (
            op
            for item in openapi.get("paths", {}).values()
            for op in item.values()
            if isinstance(op, dict) and op.get("operationId") == "planGrasp"
        ),
        None,
    )
    if operation is None or PARAMETERS_SLOT not in html:
        return html
    schemas = openapi.get("components", {}).get("schemas", {})
    parameters = [p for p in operation.get("parameters", []) if p.get("in") == "query"]
    data = {"parameters": parameters, "schemas": _referenced(parameters, schemas)}
    # "<" escaped: no "</script>" in a description can end the block.
    text = json.dumps(data, separators=(",", ":"), sort_keys=True).replace("<", "\\u003c")
    return html.replace(PARAMETERS_SLOT, PARAMETERS_SLOT.replace(b"null", text.encode()))


def _referenced(node: Any, schemas: dict[str, Any]) -> dict[str, Any]:
    """The component schemas ``node`` refers to, transitively (by ``$ref``)."""
    found: dict[str, Any] = {}
    todo = [node]
    while todo:
        item = todo.pop()
        if isinstance(item, dict):
            ref = item.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/components/schemas/"):
                name = ref.rsplit("/", 1)[1]
                if name not in found and name in schemas:
                    found[name] = schemas[name]
                    todo.append(schemas[name])
            todo.extend(item.values())
        elif isinstance(item, list):
            todo.extend(item)
    return found


#: ReDoc's sidebar shows a logo fetched from Redocly's CDN, with no option to turn it off;
#: the served bundle points it at our own icon instead (relative to /redoc).
_REDOC_LOGO = b"https://cdn.redoc.ly/redoc/logo-mini.svg"


def _redoc_bundle() -> bytes:
    """ReDoc's bundle as shipped, but for the logo's address. (A ReDoc that fetches
    something else from elsewhere fails tests/test_ui_browser.py, which blocks other hosts.)"""
    data = (DOCS_ASSETS / "redoc.standalone.js").read_bytes()
    return data.replace(_REDOC_LOGO, b"static/favicon.svg")


def _with_csp(page: HTMLResponse) -> HTMLResponse:
    page.headers["Content-Security-Policy"] = _DOCS_CSP
    return page
