"""Who sees the dashboard: a real `merit dashboard` on a real (token-protected or open) server.

The websocket handshakes are made with the `websockets` client, as a browser would send them;
tests/dashboard/test_browser.py does the same from Chromium.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator

import httpx
import pytest
import viser
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect as ws_connect

from app.client import MeritClient
from tests.app.helpers import FAST, PARAMETERS
from tests.dashboard._process import start_dashboard, stop_dashboard

TOKEN = "right-token"
PROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture
def dashboard() -> Iterator[Callable[..., str]]:
    """Gives a function that starts `merit dashboard` (server URL, options) and gives its URL;
    every one started is stopped with SIGINT afterwards."""
    started: list[subprocess.Popen[str]] = []

    def start(server_url: str, *options: str) -> str:
        url, process = start_dashboard(server_url, *options)
        started.append(process)
        return url

    yield start
    for process in started:
        stop_dashboard(process)


def _handshake(url: str, **headers: str) -> int:
    """Opens the dashboard's websocket as a browser would; gives the status (101: open)."""
    origin = headers.pop("origin", url)
    try:
        with ws_connect(
            url.replace("http://", "ws://"),
            origin=origin,  # type: ignore[arg-type]
            subprotocols=[PROTOCOL],  # type: ignore[list-item]
            additional_headers=headers,
            open_timeout=30,
        ) as socket:
            socket.recv(timeout=30)  # the page's first messages come
            return 101
    except InvalidStatus as refused:
        return refused.response.status_code


def test_a_token_server_s_dashboard_asks_for_the_token_and_refuses_other_pages(
    start_server, sqlite_url, dashboard
) -> None:
    server = start_server(sqlite_url, token=TOKEN)
    MeritClient(server.url, token=TOKEN).create_study("secret-study", PARAMETERS, settings=FAST)
    url = dashboard(server.url, "--token", TOKEN)

    # Without the token: a login page that names nothing of any study, and no websocket.
    page = httpx.get(url)
    assert page.status_code == 401 and 'name="token"' in page.text
    assert "secret-study" not in page.text
    assert _handshake(url) == 403
    wrong = httpx.get(url, params={"token": "wrong", "study": "secret-study"})
    assert wrong.status_code == 401 and "not the server's" in wrong.text
    assert _handshake(url, Cookie="merit_dashboard=forged") == 403

    # The right token: a session cookie (never the token itself), and on to the same view.
    signed = httpx.get(url, params={"token": TOKEN, "study": "secret-study"})
    assert signed.status_code == 303 and signed.headers["location"] == "/?study=secret-study"
    cookie = signed.headers["set-cookie"]
    assert TOKEN not in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    session = cookie.split(";", 1)[0]
    assert httpx.get(url, headers={"Cookie": session}).status_code == 200
    assert _handshake(url, Cookie=session) == 101
    # Another web page open in the same browser sends the cookie too, but its own Origin.
    assert _handshake(url, Cookie=session, origin="http://evil.example") == 403


def test_an_open_dashboard_still_serves_only_its_own_origin(merit_server, dashboard) -> None:
    url = dashboard(merit_server.url)
    assert httpx.get(url).status_code == 200
    assert _handshake(url) == 101
    for origin in ("http://evil.example", "http://127.0.0.1:1", "null"):
        assert _handshake(url, origin=origin) == 403, origin
