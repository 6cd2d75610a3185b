"""The dashboard's only way to the data: the REST API over HTTP, through `app.client`
(docs/INTERFACES.md).

A fast-failing connect and a single immediate retry: the page polls about once a second, so a
server that does not answer is reported as unreachable at once and simply asked again on the
next poll; an answer that takes longer than the timeout is a 504, slow rather than unreachable.
"""

from __future__ import annotations

from app.client import MeritClient

# Connecting fails fast when the server is down; an answer may take long on a big study (the
# model's refit), and that is slow, not unreachable.
CONNECT_TIMEOUT_S = 2.0


def connect(url: str, token: str | None = None, timeout: float = 30.0) -> MeritClient:
    """Gives the dashboard's client of the server at `url`.

    Once more at once after a connection error: uvicorn closes connections idle for 5 s and the
    pool only learns it on the next use. A server that is really down fails again at once.
    """
    return MeritClient(
        url,
        token=token,
        timeout=timeout,
        retries=1,
        backoff=0.0,
        connect_timeout=CONNECT_TIMEOUT_S,
        retry_timeouts=False,
    )
