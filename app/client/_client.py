"""MeritClient: every endpoint of the REST API as a method.

Connection errors are retried (tenacity) with exponential backoff (every call is safe to
repeat: a tell of the same reward is idempotent on the server; a repeated ask at worst leaves
one extra pending trial, which expires with its lease). Error answers become `MeritAPIError`
with the server's message; a server that never answers, `ServerUnreachableError`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any
from urllib.parse import quote

import httpx
from tenacity import (
    RetryCallState,
    Retrying,
    retry_if_exception,
    retry_if_result,
    stop_after_attempt,
    wait_exponential,
)

# Answers a proxy or a restarting server gives for a moment; retried like connection errors.
RETRY_STATUS = frozenset({502, 503, 504})
BACKOFF_START_S = 0.2
BACKOFF_MAX_S = 5.0


class MeritAPIError(Exception):
    """An error answer of the server: its HTTP status and the sentence it explained it with."""

    def __init__(self, status_code: int, message: str) -> None:
        super().__init__(f"{status_code}: {message}")
        self.status_code = status_code
        self.message = message


class ServerUnreachableError(httpx.TransportError):
    """The server did not answer, after the retries (not running, restarting, a wrong URL)."""


def _message(response: httpx.Response) -> str:
    """Gives the server's explanation in an error answer (`detail`), or the raw text."""
    try:
        body = response.json()
    except ValueError:
        return response.text.strip() or response.reason_phrase
    if isinstance(body, dict) and isinstance(body.get("detail"), str):
        return str(body["detail"])
    return str(body)


def _segment(name: str) -> str:
    """Gives a study name as one path segment (names are URL-safe; this keeps it so)."""
    return quote(name, safe="")


def _finite(value: float, what: str) -> float:
    """Gives the value as a float, or raises ValueError when it is NaN or infinite."""
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{what} must be a finite number, got {number}; fail the trial instead")
    return number


class MeritClient:
    """Gives access to one Merit server: studies, ask/tell, trials and predictions.

    `retries`: how often a connection error (or a 502/503/504) is retried, after waits of
    `backoff` seconds doubling up to 5 s (0: at once). `connect_timeout`: how long connecting
    may take (default: `timeout`). `retry_timeouts`: whether an answer that takes longer than
    `timeout` is retried too; if not, it is a MeritAPIError 504 (a busy server is slow, not
    unreachable).
    """

    def __init__(
        self,
        server: str = "http://127.0.0.1:8000",
        token: str | None = None,
        timeout: float = 30.0,
        retries: int = 5,
        *,
        backoff: float = BACKOFF_START_S,
        connect_timeout: float | None = None,
        retry_timeouts: bool = True,
    ) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.server = server.rstrip("/")
        self.retries = retries
        self.backoff = backoff
        self.retry_timeouts = retry_timeouts
        limits = httpx.Timeout(
            timeout, connect=timeout if connect_timeout is None else connect_timeout
        )
        self._http = httpx.Client(base_url=self.server, headers=headers, timeout=limits)

    def close(self) -> None:
        """Closes the connection pool."""
        self._http.close()

    def __enter__(self) -> MeritClient:
        return self

    def __exit__(
        self,
        _type: type[BaseException] | None,
        _value: BaseException | None,
        _traceback: TracebackType | None,
    ) -> None:
        self.close()

    def _retried(self, error: BaseException) -> bool:
        """Tells whether a request that raised `error` is sent again."""
        if isinstance(error, httpx.ReadTimeout) and not self.retry_timeouts:
            return False
        return isinstance(error, httpx.TransportError)

    def _gave_up(self, state: RetryCallState) -> httpx.Response:
        """Gives the last answer once the retries are spent, or raises why there is none."""
        assert state.outcome is not None
        error = state.outcome.exception()
        if error is None:
            response: httpx.Response = state.outcome.result()
            return response
        unreachable = ServerUnreachableError(str(error), request=getattr(error, "_request", None))
        unreachable.add_note(
            f"Merit server {self.server} unreachable after {self.retries} retries; "
            "is `merit serve` running there?"
        )
        raise unreachable from error

    def _request(self, method: str, path: str, json: Any = None, **params: Any) -> Any:
        """Gives the decoded answer; retries connection errors, raises MeritAPIError on 4xx/5xx."""
        query = {k: v for k, v in params.items() if v is not None}
        retrying = Retrying(
            stop=stop_after_attempt(self.retries + 1),
            wait=wait_exponential(multiplier=self.backoff, max=BACKOFF_MAX_S),
            retry=retry_if_exception(self._retried)
            | retry_if_result(lambda r: r.status_code in RETRY_STATUS),
            retry_error_callback=self._gave_up,
            reraise=True,
        )
        try:
            response: httpx.Response = retrying(
                self._http.request, method, path, json=json, params=query or None
            )
        except httpx.ReadTimeout as error:  # not retried (retry_timeouts=False)
            raise MeritAPIError(
                504, f"no answer to {method} {path} in time (busy or stuck)"
            ) from error
        if response.status_code >= 400:
            raise MeritAPIError(response.status_code, _message(response))
        if response.status_code == 204 or not response.content:
            return None
        if response.headers.get("content-type", "").startswith("application/json"):
            return response.json()
        return response.text

    # ---- studies -------------------------------------------------------------------------

    def health(self) -> dict[str, Any]:
        """Gives `{"status": "ok"}` when the server is up."""
        answer: dict[str, Any] = self._request("GET", "/v1/health")
        return answer

    def settings(self) -> dict[str, Any]:
        """Gives every key a study's settings take (type, default, bounds, meaning), the
        presets and the version of the defaults (`GET /v1/settings`)."""
        answer: dict[str, Any] = self._request("GET", "/v1/settings")
        return answer

    def studies(self, full: bool = False) -> list[dict[str, Any]]:
        """Gives every study with its counts and best trial (`full`: with its metadata and
        model too, as `get_study` gives them)."""
        answer: list[dict[str, Any]] = self._request(
            "GET", "/v1/studies", full="true" if full else None
        )
        return answer

    def get_study(self, name: str) -> dict[str, Any]:
        """Gives one study with its counts, best trial and model."""
        answer: dict[str, Any] = self._request("GET", f"/v1/studies/{_segment(name)}")
        return answer

    def create_study(
        self,
        name: str,
        parameters: Sequence[Mapping[str, Any]],
        settings: Mapping[str, Any] | None = None,
        initial_points: Sequence[Mapping[str, Any]] | None = None,
        metadata: Mapping[str, Any] | None = None,
        seed: int | None = None,
        direction: str = "maximize",
    ) -> dict[str, Any]:
        """Creates a study (parameters: [{"name", "low", "high"}]) and gives it; `direction`
        "minimize" for a cost."""
        body: dict[str, Any] = {"name": name, "parameters": [dict(p) for p in parameters]}
        if direction != "maximize":
            body["direction"] = direction
        if settings is not None:
            body["settings"] = dict(settings)
        if initial_points is not None:
            body["initial_points"] = [dict(p) for p in initial_points]
        if metadata is not None:
            body["metadata"] = dict(metadata)
        if seed is not None:
            body["seed"] = seed
        answer: dict[str, Any] = self._request("POST", "/v1/studies", json=body)
        return answer

    # ---- trials --------------------------------------------------------------------------

    def ask(self, study: str, worker: str | None = None) -> dict[str, Any]:
        """Gives the next trial to run: trial_id, params, mean, std, merit, ..."""
        answer: dict[str, Any] = self._request(
            "POST", f"/v1/studies/{_segment(study)}/ask", json={"worker": worker}
        )
        return answer

    def tell(
        self,
        study: str,
        trial_id: int,
        reward: float,
        info: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """Stores the trial's reward and gives the completed trial (safe to repeat).

        ValueError, before anything is sent, when the reward is NaN or infinite.
        """
        body: dict[str, Any] = {"reward": _finite(reward, "reward")}
        if info is not None:
            body["info"] = dict(info)
        answer: dict[str, Any] = self._request(
            "POST", f"/v1/studies/{_segment(study)}/trials/{trial_id}/tell", json=body
        )
        return answer

    def fail(
        self, study: str, trial_id: int, reason: str | None = None, retry: bool = False
    ) -> dict[str, Any]:
        """Marks the trial failed and gives it: the model counts the failure at its point, or,
        with `retry`, releases the point to be tried again (until it has failed twice)."""
        answer: dict[str, Any] = self._request(
            "POST",
            f"/v1/studies/{_segment(study)}/trials/{trial_id}/fail",
            json={"reason": reason, "retry": retry},
        )
        return answer

    def delete_study(self, study: str) -> None:
        """Deletes the study and every trial of it."""
        self._request("DELETE", f"/v1/studies/{_segment(study)}")

    def recommendation(self, study: str) -> dict[str, Any]:
        """Gives the point to deploy: the told trial of the best posterior mean, with μ ± σ."""
        answer: dict[str, Any] = self._request(
            "GET", f"/v1/studies/{_segment(study)}/recommendation"
        )
        return answer

    def heartbeat(self, study: str, trial_id: int) -> dict[str, Any]:
        """Extends the trial's lease and gives it."""
        answer: dict[str, Any] = self._request(
            "POST", f"/v1/studies/{_segment(study)}/trials/{trial_id}/heartbeat"
        )
        return answer

    def add_trial(
        self,
        study: str,
        params: Mapping[str, Any],
        reward: float,
        info: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """Stores a completed trial run elsewhere (a demonstration) and gives it."""
        body: dict[str, Any] = {"params": dict(params), "reward": _finite(reward, "reward")}
        if info is not None:
            body["info"] = dict(info)
        answer: dict[str, Any] = self._request(
            "POST", f"/v1/studies/{_segment(study)}/trials", json=body
        )
        return answer

    def trials(
        self, study: str, state: str | None = None, after: int | None = None
    ) -> list[dict[str, Any]]:
        """Gives the study's trials in id order (only those in `state` when given; `after`:
        only those numbered above it, and the pending or expired ones at or below it)."""
        answer: list[dict[str, Any]] = self._request(
            "GET", f"/v1/studies/{_segment(study)}/trials", state=state, after=after
        )
        return answer

    def trials_csv(self, study: str) -> str:
        """Gives the study's trials as CSV text."""
        answer: str = self._request("GET", f"/v1/studies/{_segment(study)}/trials", format="csv")
        return answer

    def predict(self, study: str, points: Sequence[Mapping[str, Any]]) -> list[dict[str, float]]:
        """Gives the model's {"mean", "std", "merit"} at each point, in order."""
        answer = self._request(
            "POST",
            f"/v1/studies/{_segment(study)}/predict",
            json={"points": [dict(p) for p in points]},
        )
        predictions: list[dict[str, float]] = answer["predictions"]
        return predictions
