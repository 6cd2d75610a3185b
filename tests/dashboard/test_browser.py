"""The dashboard in a real headless Chromium: real server, real `merit dashboard`, real page.

Needs Debian's chromium at /usr/bin/chromium (Playwright's own browser download does not work
here); `.ci/run` installs it. Set MERIT_UPDATE_SCREENSHOT=1 to copy the screenshot this test
takes to docs/dashboard.png (the one the README and the docs show).
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.client import MeritClient
from dashboard.page import TITLE_CONFIDENCE, TITLE_RETURN, TITLE_SHIFT, TITLE_SLICE
from tests.conftest import REPO
from tests.dashboard._process import start_dashboard, stop_dashboard
from tests.dashboard._seed import seed_grasp_study, tell_one

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# Generous: on a loaded 2-core machine the page's first connection can take tens of seconds.
PAGE_TIMEOUT_MS = 120_000

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="no Chromium at /usr/bin/chromium: `apt-get install chromium` (.ci/run does)",
    ),
]


@pytest.fixture
def dashboard_url(merit_server) -> Iterator[str]:
    """Start `merit dashboard` on the test's server; give its URL; stop it with SIGINT."""
    url, process = start_dashboard(merit_server.url)
    yield url
    stop_dashboard(process)


def test_page_shows_the_study_and_follows_a_new_trial(merit_server, dashboard_url, tmp_path):
    playwright_api = pytest.importorskip("playwright.sync_api")
    client = MeritClient(merit_server.url, retries=0)
    rng = np.random.default_rng(0)
    # Each mode-search ask takes seconds: a few for the test, a dozen for the README's picture.
    update = os.environ.get("MERIT_UPDATE_SCREENSHOT") == "1"
    count = seed_grasp_study(client, asks=12 if update else 2, rng=rng)

    with playwright_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
        )
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 940})
            page.set_default_timeout(PAGE_TIMEOUT_MS)
            page.goto(dashboard_url)
            # Not viser's "Connected": that label shows only until the replayed panel label
            # ("Merit") replaces it, and a loaded machine can apply both in one frame, so a
            # wait for it can miss it forever (CI did, twice). The status line is the
            # dashboard's own, arrives over the websocket, and stays.
            page.get_by_text(re.compile(r"REST server \S+: reachable")).wait_for()
            page.get_by_text(f"{count} complete").wait_for()
            for title in (TITLE_RETURN, TITLE_SHIFT, TITLE_CONFIDENCE):
                page.get_by_text(title, exact=True).wait_for()
            page.get_by_role("tab", name="Merit slice").click()
            page.get_by_text(TITLE_SLICE, exact=True).wait_for()
            page.get_by_role("tab", name="Fig. 4: exploration").click()
            page.get_by_text(TITLE_RETURN, exact=True).wait_for()

            # viser warns that WebGL runs in software here; the warning is not the page.
            warning = page.get_by_text("Software WebGL rendering detected")
            if warning.count():
                page.locator(".mantine-Notification-closeButton").first.click()
            # The best trial's grasp, re-simulated in MuJoCo, plays in the scene; the picture
            # shows its controls and the legend.
            page.get_by_text(re.compile(r"Trial \d+ re-simulated in MuJoCo")).wait_for()
            page.get_by_text("3-D view: episode replay").scroll_into_view_if_needed()
            page.wait_for_timeout(1500)  # let the 3D scene draw the frames
            shot = tmp_path / "dashboard.png"
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 50_000, "the screenshot looks empty"
            if update:
                shutil.copy(shot, REPO / "docs" / "dashboard.png")

            tell_one(client, rng)
            page.get_by_text(f"{count + 1} complete").wait_for()

            # The trial table, and the CSV of what it shows, downloaded by this viewer.
            page.get_by_role("tab", name="Trials").click()
            page.get_by_text(f"{count + 1} trials shown").wait_for()
            with page.expect_download() as download:
                page.get_by_role("button", name="Download these trials (CSV)").click()
            rows = Path(download.value.path()).read_text().splitlines()
            assert rows[0].startswith("number,state,reward,x,y,z,azimuth")
            assert len(rows) == 1 + count + 1
        finally:
            browser.close()


def test_each_tab_has_its_own_study_and_a_token_page_first(start_server, sqlite_url, tmp_path):
    """Two tabs opened on two studies (`?study=`) each show their own; a token server's
    dashboard shows a sign-in page first; a foreign page's websocket gets nothing."""
    import http.server
    import threading

    from tests.app.helpers import FAST, PARAMETERS
    from tests.dashboard.test_access import TOKEN

    playwright_api = pytest.importorskip("playwright.sync_api")
    server = start_server(sqlite_url, token=TOKEN)
    client = MeritClient(server.url, token=TOKEN, retries=0)
    for name in ("first", "second"):
        client.create_study(name, PARAMETERS, settings=FAST)
    url, process = start_dashboard(server.url, "--token", TOKEN)
    # A page of another origin that opens the dashboard's websocket and notes what it got.
    (tmp_path / "index.html").write_text(
        "<script>const s = new WebSocket('" + url.replace("http://", "ws://") + "', "
        "['viser-v" + __import__("viser").__version__ + "']); window.got = 'pending';"
        "s.onmessage = () => { window.got = 'message'; };"
        "s.onclose = () => { if (window.got === 'pending') window.got = 'closed'; };</script>"
    )
    handler = lambda *a: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path))  # noqa: E731
    foreign = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=foreign.serve_forever, daemon=True).start()
    try:
        with playwright_api.sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
            )
            try:
                context = browser.new_context()
                first = context.new_page()
                first.set_default_timeout(PAGE_TIMEOUT_MS)
                first.goto(f"{url}?study=second")
                shown = first.inner_text("body")  # the sign-in page: no study named
                assert "first" not in shown and "second" not in shown, shown
                first.get_by_label("token").fill(TOKEN)
                first.get_by_role("button", name="Open").click()
                first.get_by_text(re.compile(r"Study\s+second")).wait_for()
                # A second tab in the same browser (signed in by the cookie), on another study.
                other = context.new_page()
                other.set_default_timeout(PAGE_TIMEOUT_MS)
                other.goto(f"{url}?study=first")
                other.get_by_text(re.compile(r"Study\s+first")).wait_for()
                first.wait_for_timeout(2000)  # a few polls: the first tab stays on its study
                assert first.get_by_text(re.compile(r"Study\s+second")).count() == 1
                assert first.get_by_text(re.compile(r"Study\s+first")).count() == 0

                stranger = context.new_page()
                stranger.goto(f"http://127.0.0.1:{foreign.server_address[1]}/index.html")
                stranger.wait_for_function("window.got !== 'pending'", timeout=30_000)
                assert stranger.evaluate("window.got") == "closed"
            finally:
                browser.close()
    finally:
        foreign.shutdown()
        stop_dashboard(process)


def test_a_trials_episode_replays_in_the_scene_and_any_study_gets_its_own_colours(
    merit_server, dashboard_url, tmp_path
):
    """`?trial=N` opens that trial's episode, re-simulated in MuJoCo: it plays (the arm's pose
    differs between two moments), pauses and scrubs; a study of negative returns gets colours
    on its own range, and no replay controls."""
    from sim_worker.tasks import get_task
    from sim_worker.worker import ensure_study, run_loop
    from tests.app.helpers import FAST, PARAMETERS

    playwright_api = pytest.importorskip("playwright.sync_api")
    client = MeritClient(merit_server.url, retries=0)
    task = get_task("pd")
    ensure_study(client, task, "arm", np.random.default_rng(0))
    run_loop(client, task, "arm", episodes=3, seed=5, progress=False)  # real MuJoCo episodes
    told = next(t for t in client.trials("arm") if t["number"] == 1)
    client.create_study("gym", PARAMETERS, settings=FAST)
    for x, reward in ((0.1, -250.0), (0.5, -120.0), (0.9, -3.5)):
        client.add_trial("gym", {"x": x, "y": 0.0}, reward)
    readout = re.compile(r"t = [\d.]+ s of 1\.50 s · elbow")

    with playwright_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
        )
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 940})
            page.set_default_timeout(PAGE_TIMEOUT_MS)
            page.goto(f"{dashboard_url}?study=arm&trial=1")
            caption = page.get_by_text(re.compile(r"Trial 1 re-simulated in MuJoCo"))
            caption.wait_for()
            # The told episode itself: the worker stored its seed, the return is the same.
            assert f"seed [5, {told['id']}], the told episode" in caption.inner_text()
            assert f"told return {told['reward']:.3g}, replayed {told['reward']:.3g}" in (
                caption.inner_text()
            )
            warning = page.get_by_text("Software WebGL rendering detected")
            if warning.count():
                page.locator(".mantine-Notification-closeButton").first.click()
            line = page.get_by_text(readout)
            line.wait_for()
            first = line.inner_text()
            elbow = re.compile(r"elbow ([-\d.]+) rad")
            page.screenshot(path=str(tmp_path / "a.png"))
            # It plays: a later frame has the arm elsewhere (another elbow angle) ...
            page.wait_for_function(
                "old => [...document.querySelectorAll('p')].some(p => {"
                " const m = p.innerText.match(/ s of 1\\.50 s · elbow ([-\\d.]+) rad/);"
                " return m !== null && m[1] !== old; })",
                arg=elbow.search(first).group(1),
            )
            second = line.inner_text()
            assert elbow.search(first).group(1) != elbow.search(second).group(1), (first, second)
            # ... and the scene's pixels move with it (software WebGL may lag a frame or two).
            for _ in range(10):
                page.screenshot(path=str(tmp_path / "b.png"))
                if (tmp_path / "a.png").read_bytes() != (tmp_path / "b.png").read_bytes():
                    break
                page.wait_for_timeout(500)
            assert (tmp_path / "a.png").read_bytes() != (tmp_path / "b.png").read_bytes()

            page.get_by_role("button", name="Pause").click()
            page.get_by_role("button", name="Play").wait_for()
            page.wait_for_timeout(500)  # a frame sent before the click may still be drawn
            paused = line.inner_text()
            page.wait_for_timeout(1500)
            assert line.inner_text() == paused, "a paused replay still moves"

            # A study of no known task: its own colour range, and no replay.
            other = browser.new_page(viewport={"width": 1500, "height": 940})
            other.set_default_timeout(PAGE_TIMEOUT_MS)
            other.goto(f"{dashboard_url}?study=gym")
            other.get_by_text(re.compile(r"No replay for this study")).wait_for()
            legend = other.get_by_text(re.compile(r"scaled to this study's own range"))
            assert "-250 to -3.5" in legend.inner_text()
            assert other.get_by_role("button", name="Pause").count() == 0
        finally:
            browser.close()


@pytest.mark.slow
def _page_picture(page: Any, shot: Path, update: bool) -> None:
    """Take a picture of the page as a viewer sees it (and keep it in docs/ when asked)."""
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 20_000, f"{shot.name} looks empty"
    if update:
        shutil.copy(shot, REPO / "docs" / shot.name)


def test_the_trial_table_sorts_and_pages_5000_trials_and_the_model_plots_draw(
    merit_server, dashboard_url, tmp_path
):
    """A study of 5,000 told trials: the table opens on its 200 pages, sorts by return (the
    best first, the worst on the last page) and filters; the parallel-coordinates plot and
    the contour of μ and the merit draw. MERIT_UPDATE_SCREENSHOT=1 keeps their pictures in
    docs/ (dashboard-trials.png, dashboard-importance.png, dashboard-parallel.png,
    dashboard-contour.png)."""
    from tests.app.helpers import FAST, PARAMETERS
    from tests.dashboard._seed import store_told_trials

    playwright_api = pytest.importorskip("playwright.sync_api")
    client = MeritClient(merit_server.url, retries=0, timeout=120)
    client.create_study("big", PARAMETERS, settings=FAST)
    rng = np.random.default_rng(3)
    count = 5000
    x, y = rng.uniform(0, 1, count), rng.uniform(-2, 2, count)
    # A hill at (0.3, 0.5) and a little noise: distinct returns, a contour worth looking at.
    reward = -((x - 0.3) ** 2) / 0.1 - ((y - 0.5) ** 2) / 2 + rng.normal(0, 0.05, count)
    rows = [
        ({"x": float(a), "y": float(b)}, float(r)) for a, b, r in zip(x, y, reward, strict=True)
    ]
    store_told_trials(merit_server.db_url, "big", rows)  # seconds, not minutes of POSTs
    best, worst = int(np.argmax(reward)), int(np.argmin(reward))
    pages = count // 25
    first_cell = "document.querySelector('table tr:has(td) td')?.innerText"

    with playwright_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
        )
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 940})
            page.set_default_timeout(PAGE_TIMEOUT_MS)
            page.goto(f"{dashboard_url}?study=big")
            warning = page.get_by_text("Software WebGL rendering detected")
            page.get_by_role("tab", name="Trials").click()
            page.get_by_text(f"page 1 of {pages} · {count} trials shown").wait_for()
            if warning.count():
                page.locator(".mantine-Notification-closeButton").first.click()
            rows_shown = page.locator("table tr:has(td)")
            assert rows_shown.count() == 25
            assert rows_shown.first.locator("td").first.inner_text() == str(count - 1)  # newest

            page.get_by_role("combobox", name="Order", exact=True).click()
            page.get_by_role("option", name="best first").click()
            page.wait_for_function(f"n => {first_cell} === String(n)", arg=best)
            cells = rows_shown.first.locator("td")
            assert cells.nth(2).inner_text() == f"{reward[best]:.3g}"
            update = os.environ.get("MERIT_UPDATE_SCREENSHOT") == "1"
            _page_picture(page, tmp_path / "dashboard-trials.png", update)
            page.get_by_label("Page").fill(str(pages))
            page.get_by_label("Page").press("Enter")
            page.get_by_text(f"page {pages} of {pages}").wait_for()
            page.wait_for_function(
                "n => { const r = document.querySelectorAll('table tr:has(td)');"
                " return r.length === 25 && r[24].querySelector('td').innerText === String(n); }",
                arg=worst,
            )
            page.get_by_role("combobox", name="Show", exact=True).click()
            page.get_by_role("option", name="pending").click()
            page.get_by_text("No pending trials.").wait_for()

            page.get_by_role("tab", name="Importance").click()
            page.get_by_text("relevance").first.wait_for()
            _page_picture(page, tmp_path / "dashboard-importance.png", update)
            for tab, picture in (
                ("Parallel coordinates", "dashboard-parallel.png"),
                ("Contour", "dashboard-contour.png"),
            ):
                page.get_by_role("tab", name=tab).click()
                # viser sends an image as a blob; the tab shown has one, at its full size.
                image = page.locator("img[src^='blob:']:visible")
                image.wait_for()
                page.wait_for_function(
                    "() => [...document.querySelectorAll(\"img[src^='blob:']\")]"
                    ".some(i => i.complete && i.naturalWidth > 500 && i.offsetParent !== null)"
                )
                image.scroll_into_view_if_needed()
                shot = tmp_path / picture
                image.screenshot(path=str(shot))
                assert shot.stat().st_size > 20_000, f"the {tab} tab looks empty"
                if update:
                    shutil.copy(shot, REPO / "docs" / picture)
            page.get_by_text("every other parameter held at the best trial").wait_for()
        finally:
            browser.close()
