"""The token on a real `merit serve`: every endpoint but health refuses a missing or wrong one
(401) and takes the right one, the token never shows in the server's output, and an empty
MERIT_TOKEN (what docker-compose passes when none is set) means no token."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.conftest import REPO, free_port
from tests.reliability.worker_loop import PARAMETERS

TOKEN = "tok-9f2c7e51-never-in-logs"
ENDPOINTS = [
    ("GET", "/v1/studies", None),
    ("POST", "/v1/studies", {"name": "other", "parameters": PARAMETERS}),
    ("GET", "/v1/studies/a", None),
    ("POST", "/v1/studies/a/ask", {}),
    ("POST", "/v1/studies/a/predict", {"points": [{"x": 0.5, "y": 0.0}]}),
    ("GET", "/v1/studies/a/trials", None),
    ("POST", "/v1/studies/a/trials", {"params": {"x": 0.5, "y": 0.0}, "reward": 0.5}),
    ("POST", "/v1/studies/a/trials/1/heartbeat", None),
    ("POST", "/v1/studies/a/trials/1/tell", {"reward": 0.5}),
    ("POST", "/v1/studies/a/trials/2/fail", {"reason": "r"}),
]
# The token sent where the server must not take it (nor echo it).
MISPLACED = [
    {"X-Token": TOKEN},
    {"Authorization": f"Token {TOKEN}"},
    {"Authorization": f"Basic {TOKEN}"},
    {"Authorization": f"Bearer {TOKEN}x"},
    {"Cookie": f"token={TOKEN}"},
]


def _serve(db: str, log: Path, env_token: str | None, *args: str) -> subprocess.Popen[bytes]:
    """Starts `merit serve` at debug log level with output to `log`; gives it once it answers."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
    env["PYTHONPATH"] = str(REPO)
    if env_token is not None:
        env["MERIT_TOKEN"] = env_token
    command = [sys.executable, "-m", "app.cli", "serve", "--db", db, "--port", str(port)]
    with log.open("ab") as out:
        process = subprocess.Popen(
            [*command, "--log-level", "debug", *args],
            env=env,
            cwd=log.parent,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    process.url = f"http://127.0.0.1:{port}"  # type: ignore[attr-defined]
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert process.poll() is None, log.read_text()
        try:
            if httpx.get(f"{process.url}/v1/health", timeout=1).status_code == 200:  # type: ignore[attr-defined]
                return process
        except httpx.TransportError:
            time.sleep(0.1)
    process.kill()
    raise AssertionError(f"merit serve did not start:\n{log.read_text()}")


@pytest.fixture
def guarded(tmp_path: Path, sqlite_url: str) -> Iterator[tuple[str, Path]]:
    """Gives the URL of a server started with --token TOKEN and the file of its output."""
    log = tmp_path / "serve.log"
    process = _serve(sqlite_url, log, None, "--token", TOKEN)
    yield process.url, log  # type: ignore[attr-defined]
    process.terminate()
    process.wait(timeout=20)


def test_every_endpoint_but_health_needs_the_token_which_never_reaches_the_logs(
    guarded: tuple[str, Path],
) -> None:
    url, log = guarded
    right = {"Authorization": f"Bearer {TOKEN}"}
    with httpx.Client(base_url=url, timeout=30) as http:
        assert http.get("/v1/health").status_code == 200
        created = http.post(
            "/v1/studies", json={"name": "a", "parameters": PARAMETERS}, headers=right
        )
        assert created.status_code == 201
        for _ in range(2):
            assert http.post("/v1/studies/a/ask", json={}, headers=right).status_code == 200
        for method, path, body in ENDPOINTS:
            for headers in [{}, *MISPLACED]:
                refused = http.request(method, path, json=body, headers=headers)
                assert refused.status_code == 401, (method, path, headers, refused.text)
                assert TOKEN not in refused.text
            accepted = http.request(method, path, json=body, headers=right)
            assert accepted.status_code < 300, (method, path, accepted.text)
            assert TOKEN not in accepted.text
        # An error answer (a 404 and a 422) does not echo the token either.
        assert http.get("/v1/studies/nope", headers=right).status_code == 404
        assert http.post("/v1/studies/a/ask", json={"x": TOKEN}, headers=right).status_code == 422
    time.sleep(0.5)  # let the access log reach the file
    output = log.read_text(errors="replace")
    assert '"GET /v1/studies HTTP/1.1" 401' in output, output[-2000:]
    assert '"POST /v1/studies/a/trials/1/tell HTTP/1.1" 200' in output
    assert TOKEN not in output


def test_an_empty_merit_token_means_no_token(tmp_path: Path, sqlite_url: str) -> None:
    log = tmp_path / "serve.log"
    process = _serve(sqlite_url, log, "")
    try:
        answer = httpx.get(f"{process.url}/v1/studies", timeout=30)  # type: ignore[attr-defined]
        assert answer.status_code == 200 and answer.json() == []
        assert "no token" in log.read_text()
    finally:
        process.terminate()
        process.wait(timeout=20)
