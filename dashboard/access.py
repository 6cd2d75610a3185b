"""Who may see the dashboard: the token of a token-protected server, from this page's own origin.

viser serves its page and its websocket on one port through the `websockets` library, and every
viewer that opens the websocket is sent the page's contents. So the check sits in front of both,
in the handshake: the `process_request` hook of `websockets.asyncio.server.serve`, which viser
does not expose; `gated` wraps it while a ViserServer starts (viser calls `serve` from the thread
it starts in its constructor, and the constructor returns once the port is bound).

- **Token.** When the REST server has a token, a request without the session cookie gets a
  login page (nothing of any study); `?token=…` with the right token answers with the cookie
  (an HMAC of the token, never the token) and sends the browser on to the same address without
  it. A websocket without the cookie is refused with a 403.
- **Origin.** A websocket whose `Origin` is not this page's own (`http://` + its Host) is refused
  with a 403, token or not: any web page open in a browser on the machine could otherwise read
  the dashboard.
- **The view asked for.** `?study=NAME&trial=N` on the page's address is kept in a short-lived
  cookie that the page's websocket carries, so that viewer opens on that study and trial.
"""

from __future__ import annotations

import hashlib
import hmac
import html
import http
import inspect
import threading
from collections.abc import Awaitable, Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

SESSION_COOKIE = "merit_dashboard"
VIEW_COOKIE = "merit_view"
VIEW_COOKIE_S = 120  # the view asked for in the address lives this long (seconds)
_VIEW_KEYS = ("study", "trial")

ProcessRequest = Callable[[Any, Request], "Response | Awaitable[Response | None] | None"]


@dataclass(frozen=True)
class View:
    """What a viewer asked to open with (`?study=…&trial=…`)."""

    study: str | None = None
    trial: int | None = None


def cookies(headers: Headers) -> dict[str, str]:
    """Gives the request's cookies by name (none when the header cannot be parsed)."""
    jar: SimpleCookie = SimpleCookie()
    try:
        for value in headers.get_all("Cookie"):
            jar.load(value)
    except CookieError:
        return {}
    return {name: morsel.value for name, morsel in jar.items()}


def view_of(headers: Headers) -> View:
    """Gives the view a websocket's request asks for, from its view cookie."""
    query = dict(parse_qsl(cookies(headers).get(VIEW_COOKIE, "")))
    trial = query.get("trial", "")
    return View(query.get("study") or None, int(trial) if trial.isdigit() else None)


class Gate:
    """The checks of one dashboard: its token (None: open) and its origin rule."""

    def __init__(self, token: str | None) -> None:
        self.token = token
        self._session = (
            None
            if token is None
            else hmac.new(token.encode(), b"merit-dashboard-session", hashlib.sha256).hexdigest()
        )

    def _signed_in(self, request: Request) -> bool:
        if self._session is None:
            return True
        return hmac.compare_digest(cookies(request.headers).get(SESSION_COOKIE, ""), self._session)

    def wrap(self, inner: ProcessRequest | None) -> ProcessRequest:
        """Gives `process_request` with the checks in front of `inner` (viser's file server)."""

        async def process_request(connection: Any, request: Request) -> Response | None:
            if request.headers.get("Upgrade", "").lower() == "websocket":
                return self._websocket(request)
            refused = self._page(request)
            if refused is not None:
                return refused
            answer = inner(connection, request) if inner is not None else None
            if inspect.isawaitable(answer):
                answer = await answer
            return self._with_view_cookie(request, answer)

        return process_request

    def _websocket(self, request: Request) -> Response | None:
        origin = request.headers.get("Origin")
        host = request.headers.get("Host", "")
        if origin is not None and origin not in (f"http://{host}", f"https://{host}"):
            return _text(http.HTTPStatus.FORBIDDEN, "this dashboard only serves its own page")
        if not self._signed_in(request):
            return _text(http.HTTPStatus.FORBIDDEN, "sign in on the dashboard's page first")
        return None

    def _page(self, request: Request) -> Response | None:
        """Gives the answer to a page request that is not signed in, None when it may go on."""
        if self._signed_in(request):
            return None
        parts = urlsplit(request.path)
        query = parse_qsl(parts.query, keep_blank_values=True)
        given = dict(query).get("token")
        rest = [(k, v) for k, v in query if k != "token"]
        assert self.token is not None and self._session is not None
        if given is not None and hmac.compare_digest(given.encode(), self.token.encode()):
            target = parts.path + (f"?{urlencode(rest)}" if rest else "")
            headers = Headers()
            headers["Location"] = target
            headers["Set-Cookie"] = (
                f"{SESSION_COOKIE}={self._session}; Path=/; HttpOnly; SameSite=Strict"
            )
            headers["Content-Length"] = "0"
            return Response(http.HTTPStatus.SEE_OTHER, "See Other", headers, b"")
        return _login_page(rest, wrong=given is not None)

    def _with_view_cookie(self, request: Request, answer: Response | None) -> Response | None:
        """Adds the view cookie to the page's answer when its address asks for a view."""
        query = dict(parse_qsl(urlsplit(request.path).query))
        view = {k: query[k] for k in _VIEW_KEYS if query.get(k)}
        if answer is None or not view:
            return answer
        answer.headers["Set-Cookie"] = (
            f'{VIEW_COOKIE}="{urlencode(view)}"; Path=/; Max-Age={VIEW_COOKIE_S}; SameSite=Strict'
        )
        return answer


def _text(status: http.HTTPStatus, text: str) -> Response:
    body = text.encode()
    headers = Headers()
    headers["Content-Type"] = "text/plain; charset=utf-8"
    headers["Content-Length"] = str(len(body))
    return Response(status, status.phrase, headers, body)


def _login_page(query: list[tuple[str, str]], wrong: bool) -> Response:
    """Gives the page that asks for the token (and keeps the rest of the address's query)."""
    hidden = "".join(
        f'<input type="hidden" name="{html.escape(k)}" value="{html.escape(v)}">' for k, v in query
    )
    note = "<p class='wrong'>That token is not the server's.</p>" if wrong else ""
    body = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Merit dashboard: sign in</title>
<style>body{{font-family:sans-serif;max-width:28em;margin:4em auto}}.wrong{{color:#b00}}</style>
</head><body><h1>Merit dashboard</h1>
<p>The REST server behind this dashboard needs a token. Enter the one it was started with
(<code>merit serve --token</code> or <code>MERIT_TOKEN</code>).</p>{note}
<form method="get"><input type="password" name="token" autofocus size="30" aria-label="token">
{hidden}<button type="submit">Open</button></form></body></html>""".encode()
    headers = Headers()
    headers["Content-Type"] = "text/html; charset=utf-8"
    headers["Content-Length"] = str(len(body))
    headers["Cache-Control"] = "no-store"
    return Response(http.HTTPStatus.UNAUTHORIZED, "Unauthorized", headers, body)


# websockets' own serve; the gate being installed by `gated`, if any.
_SERVE = websockets.asyncio.server.serve
_installing: Gate | None = None
_install_lock = threading.Lock()


def _serve(*args: Any, process_request: ProcessRequest | None = None, **kwargs: Any) -> Any:
    gate = _installing
    if gate is not None:
        process_request = gate.wrap(process_request)
    return _SERVE(*args, process_request=process_request, **kwargs)


@contextmanager
def gated(gate: Gate) -> Iterator[None]:
    """Puts `gate` in front of every websockets server started inside the block (the
    ViserServer made there); one block at a time."""
    global _installing
    with _install_lock:
        websockets.asyncio.server.serve = _serve  # type: ignore[assignment,misc]
        _installing = gate
        try:
            yield
        finally:
            _installing = None
