"""The pages the service serves to people: self-contained, open, and out of the API.

In-process (ASGI); ``tests/test_ui_browser.py`` renders them in a real browser.
"""

from __future__ import annotations

import json
import re
from typing import Any

import httpx
import pytest

from service.app import create_app
from service.params import markdown_from_rst
from service.settings import Settings
from service.ui import PAGE_ASSETS

OPERATIONS = {
    "planGrasp": ("post", "/v1/grasp"),
    "renderOverlay": ("post", "/v1/grasp/overlay"),
    "getHealth": ("get", "/healthz"),
    "getReadiness": ("get", "/readyz"),
    "getMetrics": ("get", "/metrics"),
}
URL = re.compile(rb"(?:https?:)?//[A-Za-z0-9.-]+\.[A-Za-z]{2,}")
SVG_NAMESPACE = b"http://www.w3.org/2000/svg"  # an XML name, never fetched


@pytest.fixture(scope="module")
def app() -> Any:
    # Keys on: the pages stay open, like /healthz.
    return create_app(Settings(workers=1, api_keys=("k",)))


def _get(app: Any, path: str) -> httpx.Response:
    import asyncio

    async def run() -> httpx.Response:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://cell") as c:
            return await c.get(path)

    return asyncio.run(run())


def _assets(html: str) -> list[str]:
    return re.findall(r'(?:src|href)="([^"#]+)"', html)


@pytest.mark.parametrize("path", ["/", "/docs", "/redoc"])
def test_pages_load_only_from_this_service(app: Any, path: str) -> None:
    r = _get(app, path)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in r.headers["content-security-policy"]
    assert URL.findall(r.content) == [], "a page names another host"
    assets = [a for a in _assets(r.text) if not a.startswith(("docs", "redoc"))]
    assert assets, "no assets found: the check would prove nothing"
    for asset in assets:
        url = asset if asset.startswith("/") else "/" + asset
        got = _get(app, url)
        assert got.status_code == 200, url
        if url.endswith(".js"):
            assert "javascript" in got.headers["content-type"]


def test_the_page_and_its_files_name_no_other_host() -> None:
    files = sorted(PAGE_ASSETS.iterdir())
    assert {f.name for f in files} >= {"index.html", "app.js", "app.css", "favicon.svg"}
    for f in files:
        text = f.read_bytes().replace(SVG_NAMESPACE, b"")
        assert URL.findall(text) == [], f.name


def test_redoc_bundle_fetches_no_logo_from_its_cdn(app: Any) -> None:
    body = _get(app, "/vendor/redoc.standalone.js").content
    assert len(body) > 100_000 and b"cdn.redoc.ly" not in body
    assert _get(app, "/vendor/swagger-ui-bundle.js").status_code == 200
    assert _get(app, "/favicon.ico").headers["content-type"].startswith("image/svg+xml")


def test_every_label_names_a_control() -> None:
    html = (PAGE_ASSETS / "index.html").read_text()
    ids = set(re.findall(r'<(?:input|select|textarea)[^>]* id="([^"]+)"', html))
    labelled = set(re.findall(r'<label for="([^"]+)"', html))
    radios = len(re.findall(r'type="radio"', html))
    assert radios == 2 and len(re.findall(r"<label><input", html)) == radios
    assert ids <= labelled, ids - labelled
    assert labelled <= ids, labelled - ids


def test_operation_ids_tags_and_summaries(app: Any) -> None:
    doc = app.openapi()
    for op_id, (method, path) in OPERATIONS.items():
        op = doc["paths"][path][method]
        assert op["operationId"] == op_id
    for path, item in doc["paths"].items():
        for method, op in item.items():
            # Any operation, also one added later: a readable id, a tag and a summary.
            assert re.fullmatch(r"[a-z]+(?:[A-Z][a-z0-9]*)*", op["operationId"]), (path, method)
            assert op["tags"] and op["summary"], (path, method)
    for page in ("/", "/docs", "/redoc", "/favicon.ico"):
        assert page not in doc["paths"]


def _strings(node: Any) -> list[str]:
    if isinstance(node, dict):
        return [s for k, v in node.items() for s in ([v] if k in ("description", "summary")
                and isinstance(v, str) else _strings(v))]  # fmt: skip
    if isinstance(node, list):
        return [s for v in node for s in _strings(v)]
    return []


def test_descriptions_are_plain_markdown(app: Any) -> None:
    texts = _strings(app.openapi())
    assert len(texts) > 50
    rst = [t for t in texts if "``" in t or re.search(r":[a-z]+:`", t)]
    assert rst == []


@pytest.mark.parametrize(
    ("rst", "markdown"),
    [
        ("see :class:`Normals`.", "see `Normals`."),
        (":func:`~dualgrasp.fit_normals` and ``None``", "`dualgrasp.fit_normals` and `None`"),
        (":attr:`GraspResult.params`", "`GraspResult.params`"),
        (":py:meth:`X.y <dualgrasp.X.y>`", "`X.y`"),
        ("plain `code` stays", "plain `code` stays"),
    ],
)
def test_markdown_from_rst(rst: str, markdown: str) -> None:
    assert markdown_from_rst(rst) == markdown


def test_the_page_carries_the_parameters_it_builds_its_controls_from(app: Any) -> None:
    """The controls need no second request: "/" holds planGrasp's query parameters and
    the schemas they refer to, as the OpenAPI document has them, in a data block."""
    html = _get(app, "/").text
    found = re.search(r'<script id="plan-parameters" type="application/json">(.*?)</script>', html)
    assert found is not None
    data = json.loads(found.group(1))
    doc = app.openapi()
    query = [p for p in doc["paths"]["/v1/grasp"]["post"]["parameters"] if p["in"] == "query"]
    assert data["parameters"] == query
    refs = set(re.findall(r'"#/components/schemas/([^"]+)"', json.dumps(query)))
    assert refs <= set(data["schemas"])
    for name, schema in data["schemas"].items():
        assert schema == doc["components"]["schemas"][name]
    assert "<" not in found.group(1), "a '<' in the data could end the block"


def test_the_parameters_block_cannot_be_closed_by_a_description() -> None:
    from service.ui import operator_page_html

    op = {"operationId": "planGrasp", "parameters": [
        {"name": "x", "in": "query", "description": "</script><script>alert(1)</script>"},
    ]}  # fmt: skip
    html = operator_page_html({"paths": {"/v1/grasp": {"post": op}}}).decode()
    block = html.split('type="application/json">', 1)[1].split("</script>", 1)[0]
    assert json.loads(block)["parameters"][0]["description"].startswith("</script>")


def test_the_parameters_block_carries_the_schemas_they_refer_to_and_no_other() -> None:
    # A query parameter whose schema is a $ref (an enum, say): the page builds its control
    # from the block alone, so the block holds that schema and those it refers to in turn,
    # each once, and nothing else; a header parameter is not a control.
    from service.ui import operator_page_html

    ref = "#/components/schemas/"
    op = {"operationId": "planGrasp", "parameters": [
        {"name": "profile", "in": "query", "schema": {"$ref": ref + "Profile"}},
        {"name": "again", "in": "query", "schema": {"$ref": ref + "Profile"}},
        {"name": "x-key", "in": "header", "schema": {"$ref": ref + "Key"}},
    ]}  # fmt: skip
    schemas = {
        "Profile": {"anyOf": [{"$ref": ref + "Name"}, {"type": "null"}]},
        "Name": {"enum": ["robust", "paper"]},
        "Key": {"type": "string"},
        "Unused": {"type": "integer"},
    }
    doc = {"paths": {"/v1/grasp": {"post": op}}, "components": {"schemas": schemas}}
    html = operator_page_html(doc).decode()
    data = json.loads(html.split('type="application/json">', 1)[1].split("</script>", 1)[0])
    assert [p["name"] for p in data["parameters"]] == ["profile", "again"]
    assert data["schemas"] == {"Profile": schemas["Profile"], "Name": schemas["Name"]}


def test_without_plan_grasp_the_page_is_served_with_its_slot_empty() -> None:
    # An OpenAPI document with no planGrasp operation (an app built without the grasp
    # route): the page is index.html as it is, its data block left "null", so the page
    # reads /openapi.json itself instead of failing to be served.
    from service.ui import PARAMETERS_SLOT, operator_page_html

    html = (PAGE_ASSETS / "index.html").read_bytes()
    assert PARAMETERS_SLOT in html
    other = {"operationId": "health", "parameters": [{"name": "x", "in": "query"}]}
    assert operator_page_html({"paths": {"/healthz": {"get": other}}}) == html
    assert operator_page_html({}) == html
