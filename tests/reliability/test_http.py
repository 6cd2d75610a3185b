"""HTTP's own rules on a real server: HEAD, OPTIONS and Allow on every path of the API, a 500 that
leaves the kept-alive connection usable, strict JSON types, a lean study list, and worker
processes that stop with a SIGKILLed supervisor."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
import uvicorn

from app.db import upgrade_database
from app.main import create_app
from app.settings import ServerSettings
from tests.conftest import REPO, ServerProcess, free_port

PARAMETERS = [{"name": "x", "low": 0.0, "high": 1.0}]
FAST = {"fit_max_points": 20, "max_starts": 2, "n_initial": 2}


def _concrete(path: str) -> str:
    """Gives an OpenAPI path with its placeholders filled in (study `s`, trial 1)."""
    return path.replace("{name}", "s").replace("{trial_id}", "1")


def test_every_path_answers_options_head_and_wrong_methods_with_its_full_allow(
    merit_server: ServerProcess,
) -> None:
    base = merit_server.url
    httpx.post(
        f"{base}/v1/studies", json={"name": "s", "parameters": PARAMETERS}
    ).raise_for_status()
    httpx.post(f"{base}/v1/studies/s/ask").raise_for_status()
    document = httpx.get(f"{base}/openapi.json").json()
    with httpx.Client(base_url=base) as client:
        for path, operations in document["paths"].items():
            url = _concrete(path)
            documented = {m.upper() for m in operations}
            options = client.options(url)
            assert options.status_code == 204, (path, options.text)
            allow = {m.strip() for m in options.headers["allow"].split(",")}
            expected = documented | {"OPTIONS"} | ({"HEAD"} if "GET" in documented else set())
            assert allow == expected, path
            wrong = client.request("PUT", url)
            if "PUT" not in documented:
                assert wrong.status_code == 405, path
                assert wrong.headers["allow"] == options.headers["allow"], path
                assert "PUT is not allowed" in wrong.json()["detail"]
            if "GET" in documented:
                got, head = client.get(url), client.head(url)
                assert head.status_code == got.status_code, path
                assert head.content == b""
                assert head.headers["content-type"] == got.headers["content-type"]


class _BoomError(RuntimeError):
    pass


@pytest.fixture
def server_with_a_bug(tmp_path: Path) -> Iterator[str]:
    """Gives the URL of the app under uvicorn (in this process) with one more route that
    raises, as a bug in Merit would."""
    url = f"sqlite:///{tmp_path / 'merit.db'}"
    upgrade_database(url)
    app = create_app(ServerSettings(db=url, model_process=False, freeze_gc=False))

    @app.get("/v1/boom", include_in_schema=False)
    def boom() -> None:
        raise _BoomError("a bug")

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="critical"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(timeout=10)


def _exchange(sock: socket.socket, request: bytes) -> bytes:
    """Sends one HTTP/1.1 request and gives the whole answer (headers and Content-Length body)."""
    sock.sendall(request)
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            return data
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    length = next(
        int(line.split(b":", 1)[1])
        for line in head.split(b"\r\n")
        if line.lower().startswith(b"content-length:")
    )
    while len(body) < length:
        chunk = sock.recv(65536)
        if not chunk:
            break
        body += chunk
    return head + b"\r\n\r\n" + body


def test_a_500_keeps_the_connection_for_the_next_request(server_with_a_bug: str) -> None:
    port = int(server_with_a_bug.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        first = _exchange(sock, b"GET /v1/boom HTTP/1.1\r\nHost: x\r\n\r\n")
        assert first.startswith(b"HTTP/1.1 500"), first[:200]
        assert b"a bug in Merit: _BoomError: a bug" in first
        second = _exchange(sock, b"GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n")
        assert second.startswith(b"HTTP/1.1 200"), second[:200]
        assert second.endswith(b'{"status":"ok"}')


def test_numbers_booleans_and_strings_are_not_taken_for_one_another(
    merit_server: ServerProcess,
) -> None:
    base = merit_server.url
    httpx.post(
        f"{base}/v1/studies", json={"name": "s", "parameters": PARAMETERS, "settings": FAST}
    ).raise_for_status()
    trial = httpx.post(f"{base}/v1/studies/s/ask").json()["trial_id"]
    for reward in (True, "0.5", [0.5]):
        answer = httpx.post(f"{base}/v1/studies/s/trials/{trial}/tell", json={"reward": reward})
        assert answer.status_code == 422, reward
        assert "reward" in answer.json()["detail"]
    refused = [
        {"name": "t", "parameters": [{"name": "x", "low": "0", "high": 1}]},
        {"name": "t", "parameters": PARAMETERS, "seed": "3"},
        {"name": "t", "parameters": PARAMETERS, "seed": 3.0},
        {"name": "t", "parameters": PARAMETERS, "initial_points": [{"x": True}]},
    ]
    for body in refused:
        assert httpx.post(f"{base}/v1/studies", json=body).status_code == 422, body
    fail = httpx.post(f"{base}/v1/studies/s/trials/{trial}/fail", json={"retry": "yes"})
    assert fail.status_code == 422
    # An integer is a number: told as 1, stored as 1.0; the study is untouched by the refusals.
    told = httpx.post(f"{base}/v1/studies/s/trials/{trial}/tell", json={"reward": 1})
    assert told.status_code == 200 and told.json()["reward"] == 1.0
    assert httpx.get(f"{base}/v1/studies").json()[0]["counts"]["complete"] == 1


def test_the_study_list_leaves_out_metadata_and_model_unless_asked(
    merit_server: ServerProcess,
) -> None:
    base = merit_server.url
    metadata = {"blob": "x" * 500_000}
    httpx.post(
        f"{base}/v1/studies",
        json={"name": "s", "parameters": PARAMETERS, "settings": FAST, "metadata": metadata},
    ).raise_for_status()
    httpx.post(f"{base}/v1/studies/s/trials", json={"params": {"x": 0.5}, "reward": 1.0})
    lean = httpx.get(f"{base}/v1/studies")
    assert len(lean.content) < 5_000
    (study,) = lean.json()
    assert study["metadata"] is None and study["model"] is None
    assert study["counts"]["complete"] == 1 and study["best"]["reward"] == 1.0
    (full,) = httpx.get(f"{base}/v1/studies", params={"full": "true"}).json()
    assert full["metadata"] == metadata and full["model"] is not None


def test_an_ask_says_whether_its_mode_search_ran_to_the_end(merit_server: ServerProcess) -> None:
    base = merit_server.url
    for name, settings in (("quick", FAST), ("cut", {**FAST, "search_seconds": 1e-9})):
        httpx.post(
            f"{base}/v1/studies",
            json={"name": name, "parameters": PARAMETERS, "settings": settings},
        ).raise_for_status()
        for x, reward in ((0.2, 0.1), (0.5, 0.9), (0.8, 0.3)):
            httpx.post(
                f"{base}/v1/studies/{name}/trials", json={"params": {"x": x}, "reward": reward}
            ).raise_for_status()
    assert httpx.post(f"{base}/v1/studies/quick/ask").json()["complete"] is True
    cut = httpx.post(f"{base}/v1/studies/cut/ask").json()
    assert cut["complete"] is False and 0.0 <= cut["params"]["x"] <= 1.0


def test_lease_seconds_beyond_the_stated_range_are_refused(
    merit_server: ServerProcess, tmp_path: Path
) -> None:
    base = merit_server.url
    for lease in (1e12, 1e308, 0, -1, True):
        body = {"name": "s", "parameters": PARAMETERS, "settings": {"lease_seconds": lease}}
        answer = httpx.post(f"{base}/v1/studies", json=body)
        assert answer.status_code == 422, lease
        assert "lease_seconds" in answer.json()["detail"]
    longest = {"name": "s", "parameters": PARAMETERS, "settings": {"lease_seconds": 1e8}}
    httpx.post(f"{base}/v1/studies", json=longest).raise_for_status()
    assert httpx.post(f"{base}/v1/studies/s/ask").status_code == 200
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    for flag in ("1e12", "inf", "nan", "0"):
        command = [sys.executable, "-m", "app.cli", "serve", "--db", f"sqlite:///{tmp_path}/x.db"]
        done = subprocess.run(
            [*command, "--lease-seconds", flag], capture_output=True, text=True, env=env, timeout=60
        )
        assert done.returncode == 2, (flag, done.stderr)
        assert "--lease-seconds (or MERIT_LEASE_SECONDS) must be above 0 and at most 1e+08" in (
            done.stderr
        )


def _children(pid: int) -> set[int]:
    """Gives every descendant of the process, read from /proc."""
    found: set[int] = set()
    todo = [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                kids = {int(k) for k in (task / "children").read_text().split()}
            except OSError:
                continue
            todo += sorted(kids - found)
            found |= kids
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_workers_and_model_processes_stop_when_the_supervisor_is_killed(
    start_server: Callable[..., ServerProcess], sqlite_url: str
) -> None:
    server = start_server(sqlite_url, workers=2, model_processes=2)
    # Four model processes start at once beside the workers: the first asks may take seconds.
    client = httpx.Client(base_url=server.url, timeout=120)
    client.post("/v1/studies", json={"name": "s", "parameters": PARAMETERS, "settings": FAST})
    for _ in range(4):  # asks reach both workers, which start their model processes
        client.post("/v1/studies/s/ask").raise_for_status()
    client.close()
    assert server.process is not None
    supervisor = server.process.pid
    deadline = time.monotonic() + 30
    while len(_children(supervisor)) < 6 and time.monotonic() < deadline:
        time.sleep(0.2)  # two workers, and two model processes each
    descendants = _children(supervisor)
    assert len(descendants) >= 6, descendants
    os.kill(supervisor, signal.SIGKILL)  # the supervisor alone, as an OOM killer would
    server.process.wait(timeout=10)
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in descendants) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in descendants), [p for p in descendants if _alive(p)]
    with socket.socket() as probe:  # the port is free: a new server can bind it
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind(("127.0.0.1", server.port))
