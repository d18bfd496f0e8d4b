"""The operator page, Swagger UI and ReDoc in a real browser, with every other host blocked.

Headless Chromium from the system (Debian's ``chromium``), driven by Playwright's Python
package with ``executable_path``: no browser is downloaded. Without the browser the module
is skipped, loudly, unless ``DUALGRASP_REQUIRE_BROWSER`` is set (``scripts/test.sh`` sets
it when it has installed Chromium), in which case it fails. Screenshots go to
``test-artifacts/`` (git-ignored; ``DUALGRASP_ARTIFACTS`` overrides).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import cv2
import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams
from dualgrasp._overlay import picture_summary as _picture_summary
from tests.service_support import ROOT, LiveServer, ellipse_boundary, encode, start_server

KEY = "operator-key"
ARTIFACTS = Path(os.environ.get("DUALGRASP_ARTIFACTS", ROOT / "test-artifacts"))
OPERATIONS = ("planGrasp", "renderOverlay", "getHealth", "getReadiness", "getMetrics")


def _chromium() -> str | None:
    return (
        os.environ.get("DUALGRASP_CHROMIUM")
        or shutil.which("chromium")
        or shutil.which("chromium-browser")
    )


def _missing(what: str) -> None:
    if os.environ.get("DUALGRASP_REQUIRE_BROWSER"):
        pytest.fail(f"DUALGRASP_REQUIRE_BROWSER is set but {what}")
    pytest.skip(f"BROWSER TESTS SKIPPED: {what} (scripts/test.sh installs it as root)")


def l_part() -> np.ndarray:
    """An L-shaped plate, bright on a dark field (8 bit)."""
    img = np.full((300, 300), 30, np.uint8)
    outline = np.array([[60, 50], [140, 50], [140, 170], [250, 170], [250, 250], [60, 250]])
    cv2.fillPoly(img, [outline.astype(np.int32)], 220)
    return img


def disc() -> np.ndarray:
    img = np.zeros((200, 200), np.uint8)
    cv2.circle(img, (100, 100), 70, 255, -1)
    return img


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    srv = start_server(
        {"DUALGRASP_API_KEYS": KEY, "DUALGRASP_WORKERS": "2"}, tmp_path_factory.mktemp("ui")
    )
    try:
        yield srv
    finally:
        srv.stop()


class Browser:
    """One page, every request recorded, anything not for the service aborted."""

    def __init__(self, context: Any, origin: str) -> None:
        self.origin = origin
        self.requests: list[str] = []
        self.blocked: list[str] = []
        self.errors: list[str] = []
        context.route("**/*", self._route)
        self.page = context.new_page()
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.on(
            "console",
            lambda m: (
                self.errors.append(f"console {m.type}: {m.text}")
                if m.type == "error" and not self._expected(m.text)
                else None
            ),
        )

    @staticmethod
    def _expected(text: str) -> bool:
        # Chromium logs every non-2xx fetch as a console error; the page shows those on
        # purpose (the 401, 415 below), so only they are tolerated.
        return "the server responded with a status of 4" in text

    def _route(self, route: Any) -> None:
        url = route.request.url
        parts = urlsplit(url)
        if parts.scheme in ("data", "blob") or f"{parts.scheme}://{parts.netloc}" == self.origin:
            route.continue_()
        else:
            self.blocked.append(url)
            route.abort()

    def check_clean(self) -> None:
        assert self.blocked == [], f"requests to other hosts: {self.blocked}"
        others = [
            u for u in self.requests
            if not u.startswith(self.origin + "/") and not u.startswith(("data:", "blob:"))
        ]  # fmt: skip
        assert others == [], others
        assert self.errors == [], self.errors


@pytest.fixture(scope="module")
def browser_context(server: LiveServer) -> Iterator[Any]:
    exe = _chromium()
    if exe is None:
        _missing("no chromium executable")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("the playwright package is not installed")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=exe, headless=True, args=["--no-sandbox", "--disable-gpu"]
        )
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        try:
            yield context
        finally:
            context.close()
            browser.close()


@pytest.fixture
def browser(browser_context: Any, server: LiveServer) -> Iterator[Browser]:
    b = Browser(browser_context, server.url)
    try:
        yield b
    finally:
        browser_context.unroute("**/*")
        b.page.close()


def _open(b: Browser) -> Any:
    page = b.page
    page.goto(b.origin + "/")
    # Selector waits, not wait_for_function: the page's CSP forbids eval, which that uses.
    page.locator("#params-status", has_text="parameters;").wait_for()
    return page


def test_the_controls_are_there_as_the_page_loads(browser: Browser) -> None:
    """No "loading" state to catch: the service writes the parameters into the page, so
    its controls exist once the page's own script has run, before any other request."""
    page = browser.page
    page.goto(browser.origin + "/", wait_until="domcontentloaded")
    status = page.locator("#params-status").inner_text()
    assert status.endswith("parameters; empty ones take the service's defaults."), status
    for name in dualgrasp.GraspParams.__dataclass_fields__:
        assert page.locator(f"#param-{name}").count() == 1, name
    assert not [u for u in browser.requests if "openapi.json" in u], browser.requests
    browser.check_clean()


def _submit_by_keyboard(page: Any) -> None:
    page.focus("#plan")
    page.keyboard.press("Enter")


def _write(tmp: Path, name: str, data: bytes) -> Path:
    path = tmp / name
    path.write_bytes(data)
    return path


def test_l_part_shows_four_contacts_epsilon_and_the_overlay(
    browser: Browser, tmp_path: Path
) -> None:
    data = encode(l_part())
    local = dualgrasp.plan_grasp_from_image(data)
    assert local.found
    page = _open(browser)
    page.fill("#api-key", KEY)
    page.set_input_files("#image", str(_write(tmp_path, "l-part.png", data)))
    _submit_by_keyboard(page)
    page.wait_for_selector("#overlay-box:not([hidden])")
    assert page.locator("#overlay").evaluate("img => img.complete && img.naturalWidth") > 0
    rows = page.locator("table.contacts tbody tr")
    assert rows.count() == 4
    shown = [[rows.nth(i).locator("td").nth(j).inner_text() for j in (1, 2, 3)] for i in range(4)]
    expected = [[str(c.index), f"{c.point[0]:.2f}", f"{c.point[1]:.2f}"] for c in local.contacts]
    assert shown == expected
    epsilon = page.locator("dd[data-term=epsilon]").inner_text()
    assert epsilon == f"{local.quality.epsilon:.4f}"
    assert "Grasp found" in page.locator("#status").inner_text()
    assert page.locator("table.timings").count() == 1
    # The picture's parts: one, the planned one, not cut by the frame.
    parts = page.locator("table.parts tbody tr")
    assert parts.count() == 1
    assert "(planned)" in parts.nth(0).inner_text()
    page.screenshot(path=str(ARTIFACTS / "operator-page.png"), full_page=True)
    browser.check_clean()


def test_a_tray_is_summarised_and_its_overlay_comes_first(browser: Browser) -> None:
    """objects=all: the headline counts the grasped parts (not the largest part's
    verdict), and the overlay comes right under it, above the parts' tables."""
    tray = ROOT / "examples" / "tray.png"
    local = dualgrasp.plan_grasp_from_image(tray.read_bytes(), GraspParams(objects="all"))
    verdicts = [r.found for r in local.object_results]
    assert any(verdicts) and not all(verdicts)
    page = _open(browser)
    page.fill("#api-key", KEY)
    page.select_option("#param-objects", "all")
    page.set_input_files("#image", str(tray))
    page.click("#plan")
    page.wait_for_selector("#overlay-box:not([hidden])")
    headline = page.locator("#status .partial").inner_text()
    assert headline.startswith(f"{sum(verdicts)} of {len(verdicts)} parts grasped; no grasp: ")
    assert headline == _picture_summary(local)
    assert local.object is not None
    assert f"Planned part {local.object.id}: grasp" in page.locator("#status").inner_text()

    def top(selector: str) -> float:
        box = page.locator(selector).first.bounding_box()
        assert box is not None, selector
        return float(box["y"])

    status_bottom = top("#status") + page.locator("#status").bounding_box()["height"]
    assert status_bottom <= top("#overlay-box") < top("#summary") < top("table.parts")
    # Right under the headline: on the first screen, not below the parts' tables.
    assert top("#overlay-box") - status_bottom < 120
    rows = page.locator("table.parts tbody tr")
    assert rows.count() == len(local.objects)
    # The first screen, as an operator sees it: docs/operator-page.png is this picture.
    page.locator("header").scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "operator-page-tray.png"))
    browser.check_clean()


def test_disc_shows_its_no_grasp_reason(browser: Browser, tmp_path: Path) -> None:
    data = encode(disc())
    local = dualgrasp.plan_grasp_from_image(data)
    assert not local.found and local.reason
    page = _open(browser)
    page.fill("#api-key", KEY)
    page.set_input_files("#image", str(_write(tmp_path, "disc.png", data)))
    page.click("#plan")
    page.locator("#status", has_text="No grasp").wait_for()
    assert page.locator("dd[data-term=reason]").inner_text() == local.reason
    assert page.locator("table.contacts").count() == 0
    code = getattr(local, "reason_code", None)
    if code is not None:  # the field arrives with another branch
        assert page.locator("dd[data-term=reason_code]").inner_text() == code
    page.screenshot(path=str(ARTIFACTS / "operator-page-disc.png"), full_page=True)
    browser.check_clean()


def test_a_text_file_and_a_missing_key_show_the_problem_detail(
    browser: Browser, server: LiveServer, tmp_path: Path
) -> None:
    text = b"this is a note, not a picture\n"
    expected = httpx.post(
        server.url + "/v1/grasp",
        files={"image": ("notes.txt", text)},
        headers={"Authorization": f"Bearer {KEY}"},
    ).json()
    page = _open(browser)
    page.fill("#api-key", KEY)
    page.set_input_files("#image", str(_write(tmp_path, "notes.txt", text)))
    page.click("#plan")
    page.wait_for_selector("#problem:not([hidden])")
    assert page.locator("#problem code").inner_text() == expected["code"] == "unsupported_image"
    assert page.locator("#problem .detail").inner_text() == expected["detail"]
    page.screenshot(path=str(ARTIFACTS / "operator-page-problem.png"), full_page=True)
    page.fill("#api-key", "")
    page.click("#plan")
    page.locator("#problem code", has_text="unauthorized").wait_for()
    assert "Bearer" in page.locator("#problem .detail").inner_text()
    browser.check_clean()


def test_boundary_parameters_and_the_curl_command(browser: Browser, server: LiveServer) -> None:
    page = _open(browser)
    # Every planner parameter has a labelled control, built from the OpenAPI document.
    for name in dualgrasp.GraspParams.__dataclass_fields__:
        assert page.locator(f"label[for=param-{name}]").count() == 1, name
    unlabelled = page.evaluate(
        """() => [...document.querySelectorAll('input, select, textarea, button')]
             .filter(e => e.type !== 'hidden' && e.tagName !== 'BUTTON'
                          && !(e.labels && e.labels.length) && !e.getAttribute('aria-label'))
             .map(e => e.id || e.name)"""
    )
    assert unlabelled == []
    page.fill("#api-key", KEY)
    page.fill("#boundary", json.dumps(ellipse_boundary()))  # a bare list of points
    page.locator("#params-more-box summary").click()
    page.select_option("#param-profile", "paper")
    page.fill("#param-min_quality", "0.99")
    assert page.locator("input[name=source][value=boundary]").is_checked()
    _submit_by_keyboard(page)
    page.locator("#status", has_text="No grasp").wait_for()
    local = dualgrasp.plan_grasp_from_boundary(
        ellipse_boundary(), GraspParams(profile="paper", min_quality=0.99)
    )
    assert page.locator("dd[data-term=reason]").inner_text() == local.reason
    # The curl command reproduces the request.
    page.click("#copy")
    command = page.locator("#curl").input_value()
    assert "$DUALGRASP_API_KEY" in command and KEY not in command
    if shutil.which("curl") and shutil.which("sh"):
        out = subprocess.run(
            ["sh", "-c", command], capture_output=True, text=True, timeout=60, check=True,
            env={**os.environ, "DUALGRASP_API_KEY": KEY},
        )  # fmt: skip
        answer = json.loads(out.stdout)
        assert answer["reason"] == local.reason
        assert answer["params"]["min_quality"] == 0.99
    browser.check_clean()


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_docs_render_offline_and_list_the_operations(browser: Browser, path: str) -> None:
    page = browser.page
    page.goto(browser.origin + path)
    if path == "/docs":
        page.wait_for_selector(".opblock-summary", timeout=20_000)
        text = page.inner_text("body")
        for op in OPERATIONS:
            assert op in text, op
        assert "Plan four grasping points" in text
    else:
        page.wait_for_selector("[data-item-id]", timeout=30_000)
        ids = page.eval_on_selector_all(
            "[data-item-id]", "els => els.map(e => e.getAttribute('data-item-id'))"
        )
        for op in OPERATIONS:
            assert any(i.endswith("operation/" + op) for i in ids), (op, ids)
    page.screenshot(path=str(ARTIFACTS / f"{path.strip('/')}.png"))
    browser.check_clean()


def test_calibrated_contacts_are_shown_in_mm(browser: Browser, tmp_path: Path) -> None:
    """The calibration forms have controls built from the OpenAPI (`mm_per_px` here), are
    sent, and the contacts' `world` (mm) gets its columns; a `reason_code` is shown."""
    page = browser.page
    data = encode(l_part())
    local = dualgrasp.plan_grasp_from_image(
        data, dualgrasp.GraspParams(calibration=dualgrasp.Calibration(mm_per_px=0.5))
    )
    assert local.found
    _open(browser)
    assert page.locator("label[for=param-mm_per_px]").count() == 1
    page.fill("#param-mm_per_px", "0.5")
    page.fill("#api-key", KEY)
    page.set_input_files("#image", str(_write(tmp_path, "l.png", data)))
    page.click("#plan")
    page.locator("table.contacts").wait_for()
    head = page.locator("table.contacts thead").inner_text()
    assert "X mm" in head and "Y mm" in head
    # The centre of mass in the part's plane (mm), its pixel beside it.
    assert local.plane is not None and local.center_of_mass is not None
    mm = ", ".join(f"{v:.3f}" for v in local.plane.center_of_mass)
    px = ", ".join(f"{v:.2f}" for v in local.center_of_mass)
    assert page.locator("#summary dd[data-term='centre of mass']").inner_text() == (
        f"{mm} mm ({px} px)"
    )
    rows = page.locator("table.contacts tbody tr")
    assert rows.count() == 4
    for i, c in enumerate(local.contacts):
        cells = rows.nth(i).locator("td")
        assert c.world_point is not None
        assert float(cells.nth(7).inner_text()) == pytest.approx(c.world_point[0], abs=1e-3)
        assert float(cells.nth(8).inner_text()) == pytest.approx(c.world_point[1], abs=1e-3)
    page.set_input_files("#image", str(_write(tmp_path, "disc.png", encode(disc()))))
    page.click("#plan")
    page.locator("#status", has_text="No grasp").wait_for()
    assert page.locator("#summary dd[data-term=reason_code]").inner_text() == "not_significant"
    assert "[not_significant]" in page.locator("#status").inner_text()
    browser.check_clean()


def test_typed_keep_out_zones_and_the_regions_shown(browser: Browser, tmp_path: Path) -> None:
    """Zones typed as JSON reach the planner; each contact's region is in its row."""
    data = encode(l_part())
    zones = [[0, 0, 40, 40], [[150, 150], [190, 150], [170, 190]]]
    local = dualgrasp.plan_grasp_from_image(
        data,
        GraspParams(keep_out=zones, max_span=400.0, contact_regions=True),  # type: ignore[arg-type]
    )
    assert local.found
    page = _open(browser)
    page.fill("#api-key", KEY)
    page.set_input_files("#image", str(_write(tmp_path, "l-part.png", data)))
    page.fill("#param-keep_out", json.dumps(zones))
    page.fill("#param-max_span", "400")
    page.select_option("#param-contact_regions", "true")
    _submit_by_keyboard(page)
    page.wait_for_selector("#overlay-box:not([hidden])")
    rows = page.locator("table.contacts tbody tr")
    assert rows.count() == 4
    head = page.locator("table.contacts thead th").all_inner_texts()
    at = head.index("region px")
    shown = [rows.nth(i).locator("td").nth(at).inner_text() for i in range(4)]
    assert shown == [f"{c.region.length:.2f}" for c in local.contacts if c.region is not None]
    browser.check_clean()


def test_keep_out_zone_drawn_with_the_mouse(browser: Browser, tmp_path: Path) -> None:
    """A rectangle dragged on the picture becomes a keep_out zone in the picture's px."""
    data = encode(l_part())
    page = _open(browser)
    page.fill("#api-key", KEY)
    page.set_input_files("#image", str(_write(tmp_path, "l-part.png", data)))
    page.wait_for_selector("#zones-box:not([hidden])")
    canvas = page.locator("#zones-canvas")
    canvas.scroll_into_view_if_needed()
    box = canvas.bounding_box()
    assert box is not None
    width = canvas.evaluate("c => c.width")
    scale = box["width"] / width

    def at(x: float, y: float) -> tuple[float, float]:  # picture px to the page's
        return box["x"] + (x + 0.5) * scale, box["y"] + (y + 0.5) * scale

    page.mouse.move(*at(10, 12))
    page.mouse.down()
    page.mouse.move(*at(30, 20))
    page.mouse.move(*at(50, 42))
    page.mouse.up()
    zones = json.loads(page.locator("#param-keep_out").input_value())
    assert len(zones) == 1
    np.testing.assert_allclose(zones[0], [10, 12, 40, 30], atol=max(0.2, 1.0 / scale))
    _submit_by_keyboard(page)
    page.wait_for_selector("#overlay-box:not([hidden])")
    answer = json.loads(page.locator("#raw").text_content() or "")
    assert answer["params"]["keep_out"] == zones
    page.click("#zones-clear")
    assert page.locator("#param-keep_out").input_value() == ""
    browser.check_clean()
