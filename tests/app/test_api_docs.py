"""The API's own docs: `/` leads to them, and Swagger UI and ReDoc come from the server's own
files, so they render with no network beyond the server (checked in headless Chromium)."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import urlparse

import httpx
import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
PAGE_TIMEOUT_MS = 60_000
# ReDoc's sidebar footer shows Redocly's logo from its CDN, as an image that hides itself when
# it cannot load; nothing else of either page may come from beyond the server.
HIDES_WHEN_OFFLINE = {"https://cdn.redoc.ly/redoc/logo-mini.svg"}


def test_root_redirects_to_the_docs(api: httpx.Client) -> None:
    answer = api.get("/", follow_redirects=False)
    assert answer.status_code in (302, 307)
    assert answer.headers["location"] == "/docs"
    assert api.get("/").status_code == 200  # followed: the Swagger page


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_docs_pages_load_only_the_servers_own_files(api: httpx.Client, page: str) -> None:
    html = api.get(page)
    assert html.status_code == 200
    text = html.text
    assert "cdn." not in text and "googleapis" not in text, text
    assets = [part.split('"', 1)[0] for part in text.split('"/static/docs/')[1:]]
    assert assets, "the page names none of the server's static files"
    for asset in assets:
        served = api.get(f"/static/docs/{asset}")
        assert served.status_code == 200 and len(served.content) > 100, asset


@pytest.mark.browser
@pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason="no Chromium at /usr/bin/chromium: `apt-get install chromium` (.ci/run does)",
)
@pytest.mark.parametrize(
    ("page", "shows"),
    [("/docs", ".opblock-summary-path"), ("/redoc", "[data-section-id^='operation']")],
)
def test_the_docs_render_the_endpoints_offline(merit_server, page: str, shows: str) -> None:
    playwright_api = pytest.importorskip("playwright.sync_api")
    blocked: list[str] = []

    def only_the_server(route) -> None:  # type: ignore[no-untyped-def]
        if urlparse(route.request.url).hostname == "127.0.0.1":
            route.continue_()
        else:
            blocked.append(route.request.url)
            route.abort()

    with playwright_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
        )
        try:
            context = browser.new_context()
            context.route("**/*", only_the_server)
            tab = context.new_page()
            tab.set_default_timeout(PAGE_TIMEOUT_MS)
            tab.goto(merit_server.url + page)
            tab.locator(shows).first.wait_for()
            text = tab.locator("body").inner_text()
        finally:
            browser.close()
    for path in (
        "/v1/studies",
        "/v1/studies/{name}/ask",
        "/v1/studies/{name}/trials/{trial_id}/tell",
    ):
        assert path in text, f"{page} does not show {path}"
    beyond = [url for url in blocked if url not in HIDES_WHEN_OFFLINE]
    assert not beyond, f"{page} asked for files beyond the server: {beyond}"
