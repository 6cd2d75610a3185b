"""A cap on request bodies, so one client cannot fill the database or the server's memory.

Without it a 50 MB `metadata` or `info` was parsed, stored and then sent back with every
`GET /v1/studies`. The cap answers 413 with a JSON sentence, like every other error.
"""

from __future__ import annotations

from fastapi import HTTPException, status
from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

# Far above any real request: a study of 1,000 parameters is about 50 kB, and predicting the
# largest allowed batch (10,000 points) in 8 dimensions about 2 MB.
MAX_BODY_BYTES = 8 * 1024 * 1024


def too_large_message(limit: int) -> str:
    """Gives the sentence of a 413 answer."""
    return (
        f"the request body is larger than {limit / 2**20:g} MB ({limit} bytes); send less: "
        "keep info and metadata small and split large predictions into several requests"
    )


class BodyLimit:
    """Answers 413 to a request whose body (declared or streamed) exceeds the limit."""

    def __init__(self, app: ASGIApp, max_bytes: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length", b"")
        if declared.isdigit() and int(declared) > self.max_bytes:
            answer = JSONResponse(
                {"detail": too_large_message(self.max_bytes)},
                status_code=status.HTTP_413_CONTENT_TOO_LARGE,
            )
            await answer(scope, receive, send)
            return
        received = 0

        async def counted() -> Message:
            # A chunked body declares no length: count what arrives.
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    # FastAPI re-raises an HTTPException met while reading the body.
                    raise HTTPException(
                        status.HTTP_413_CONTENT_TOO_LARGE, too_large_message(self.max_bytes)
                    )
            return message

        await self.app(scope, counted, send)
