"""HTTP's own rules around the API's routes: HEAD and OPTIONS, one Allow header per path, and a
500 that keeps the connection usable.

FastAPI answers neither HEAD nor OPTIONS on its routes, and a method a path does not take gets
the 405 of the first route that matched the path alone, whose `Allow` names that route's method
only (`Allow: POST` on `/v1/studies`, which also takes GET). And an unhandled exception reaches
Starlette's outermost middleware, which answers 500 and then re-raises, so uvicorn closes the
connection without having said `Connection: close`: a client's next request on its kept-alive
connection got no answer. This middleware sits inside that one and settles all three.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from fastapi import status
from fastapi.responses import JSONResponse, Response
from starlette.routing import Mount, Router
from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger("merit.server")


def allowed_methods(routers: Sequence[Router], path: str) -> set[str] | None:
    """Gives every method some route of the routers takes on `path`, HEAD with GET and OPTIONS
    always; None when no route has the path, or a mount (static files) serves it."""
    methods: set[str] = set()
    for router in routers:
        for route in router.routes:
            regex = getattr(route, "path_regex", None)
            if regex is None or not regex.match(path):
                continue  # an included router (its routes are in `routers`), or another path
            taken = getattr(route, "methods", None)
            if isinstance(route, Mount) or taken is None:
                return None
            methods |= set(taken)
    if not methods:
        return None
    if "GET" in methods:
        methods.add("HEAD")
    methods.add("OPTIONS")
    return methods


def allow_header(methods: set[str]) -> str:
    """Gives the methods as an `Allow` header's value, in a fixed order."""
    order = ["GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"]
    return ", ".join(sorted(methods, key=lambda m: (order.index(m) if m in order else 99, m)))


def bug_message(error: BaseException) -> str:
    """Gives the sentence of a 500 answer."""
    return f"internal error, a bug in Merit: {type(error).__name__}: {error}"


class HttpMethods:
    """Answers OPTIONS (204) and wrong methods (405) with the path's full `Allow`, serves HEAD as
    GET without the body, and turns an unhandled exception into a 500 JSON answer that leaves
    the connection open for the next request."""

    def __init__(self, app: ASGIApp, routers: Sequence[Router]) -> None:
        """`routers`: the app's own and every router it includes (whose routes carry their
        full paths)."""
        self.app = app
        self.routers = tuple(routers)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        method = scope["method"]
        allowed = allowed_methods(self.routers, scope["path"])
        if allowed is not None:
            if method == "OPTIONS":
                await Response(status_code=204, headers={"Allow": allow_header(allowed)})(
                    scope, receive, send
                )
                return
            if method not in allowed:
                answer = JSONResponse(
                    {
                        "detail": f"{method} is not allowed on {scope['path']}; "
                        f"it takes {allow_header(allowed)}"
                    },
                    status_code=status.HTTP_405_METHOD_NOT_ALLOWED,
                    headers={"Allow": allow_header(allowed)},
                )
                await answer(scope, receive, send)
                return
            if method == "HEAD":
                scope = {**scope, "method": "GET"}
                send = _without_body(send)
        started = False

        async def tracked(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracked)
        except Exception as error:
            if started:  # part of an answer is out: nothing sensible can follow it
                raise
            log.exception("unhandled error")
            await JSONResponse(
                {"detail": bug_message(error)},
                status_code=status.HTTP_500_INTERNAL_SERVER_ERROR,
            )(scope, receive, send)


def _without_body(send: Send) -> Send:
    """Gives `send` with the body of the answer dropped (its headers, Content-Length included,
    kept): the answer to HEAD."""

    async def headers_only(message: Message) -> None:
        if message["type"] == "http.response.body":
            message = {**message, "body": b""}
        await send(message)

    return headers_only
