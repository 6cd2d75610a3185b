"""The dashboard's only way to the data: the REST API over HTTP (docs/INTERFACES.md).

A fast-failing connect and a single immediate retry: the page polls about once a second, so a server
that does not answer is reported as unreachable at once and simply asked again on the next poll.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import quote

import httpx


class ServerUnreachableError(Exception):
    """The server did not answer (not running, restarting, or the URL is wrong)."""


class ServerError(Exception):
    """The server answered with an error; the message is its ``detail``."""

    def __init__(self, status_code: int, message: str) -> None:
        super().__init__(f"HTTP {status_code}: {message}")
        self.status_code = status_code


class Source:
    """Reads studies, trials and predictions from one Merit server."""

    def __init__(self, url: str, token: str | None = None, timeout: float = 30.0) -> None:
        self.url = url.rstrip("/")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        # Connecting fails fast when the server is down; an answer may take long on a big
        # study (the model's refit), and that is slow, not unreachable.
        limits = httpx.Timeout(timeout, connect=2.0)
        self._http = httpx.Client(base_url=self.url + "/v1", headers=headers, timeout=limits)

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def _request(self, method: str, path: str, body: Any = None) -> Any:
        """Give the decoded JSON answer, raising ServerUnreachableError or ServerError."""
        try:
            response = self._http.request(method, path, json=body)
        except httpx.ReadTimeout as error:
            raise ServerError(
                504, f"no answer to {method} {path} in time (busy or stuck)"
            ) from error
        except httpx.TransportError:
            # Once more at once: uvicorn closes connections idle for 5 s and the pool only
            # learns it on the next use. A server that is really down fails again at once.
            try:
                response = self._http.request(method, path, json=body)
            except httpx.TransportError as error:
                raise ServerUnreachableError(f"{self.url} did not answer: {error}") from error
        if response.status_code >= 400:
            try:
                detail = response.json().get("detail", response.text)
            except ValueError:
                detail = response.text
            raise ServerError(response.status_code, str(detail))
        return response.json()

    def studies(self) -> list[dict[str, Any]]:
        """Give every study (as ``GET /v1/studies`` lists them)."""
        answer = self._request("GET", "/studies")
        # Accept both a bare list and a {"studies": [...]} envelope.
        return list(answer["studies"] if isinstance(answer, dict) else answer)

    def study(self, name: str) -> dict[str, Any]:
        """Give one study with its counts, best trial and model."""
        return dict(self._request("GET", f"/studies/{quote(name, safe='')}"))

    def trials(self, name: str) -> list[dict[str, Any]]:
        """Give every trial of a study."""
        answer = self._request("GET", f"/studies/{quote(name, safe='')}/trials")
        return list(answer["trials"] if isinstance(answer, dict) else answer)

    def predict(self, name: str, points: list[dict[str, float]]) -> list[dict[str, Any]]:
        """Give μ, σ and the merit at each point."""
        answer = self._request(
            "POST", f"/studies/{quote(name, safe='')}/predict", {"points": points}
        )
        return list(answer["predictions"])
