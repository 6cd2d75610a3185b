"""The real `merit serve` under uvicorn: restart after SIGKILL, tokens, several processes."""

from __future__ import annotations

import os
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from app.client import MeritAPIError, MeritClient
from tests.app.helpers import FAST, PARAMETERS, reward_of
from tests.conftest import ServerProcess

StartServer = Callable[..., ServerProcess]


def test_every_acknowledged_trial_survives_a_sigkill(
    start_server: StartServer, sqlite_url: str
) -> None:
    server = start_server(sqlite_url)
    acknowledged: dict[int, float] = {}
    with MeritClient(server.url, retries=0) as client:
        client.create_study("crash", PARAMETERS, settings={**FAST, "n_initial": 3})
        for _ in range(6):
            asked = client.ask("crash", worker="w")
            trial = client.tell("crash", asked["trial_id"], reward_of(asked["params"]))
            acknowledged[trial["id"]] = trial["reward"]
        pending = client.ask("crash")["trial_id"]
    server.kill()
    assert server.process is not None and server.process.returncode == -9
    server.start()
    with MeritClient(server.url, retries=0) as client:
        trials = {t["id"]: t for t in client.trials("crash")}
        assert {i: trials[i]["reward"] for i in acknowledged} == acknowledged
        assert all(trials[i]["state"] == "complete" for i in acknowledged)
        assert trials[pending]["state"] == "pending"
        # The restarted server goes on where it stopped.
        assert client.ask("crash")["trial_id"] > pending


def test_the_token_is_enforced_by_the_real_server(
    start_server: StartServer, sqlite_url: str
) -> None:
    server = start_server(sqlite_url, token="t0k")
    with MeritClient(server.url, retries=0) as anonymous:
        assert anonymous.health() == {"status": "ok"}
        with pytest.raises(MeritAPIError) as refused:
            anonymous.studies()
        assert refused.value.status_code == 401
    with MeritClient(server.url, token="t0k", retries=0) as client:
        assert client.studies() == []


def test_two_server_processes_on_one_database_never_hand_out_a_trial_twice(
    start_server: StartServer, db_url: str
) -> None:
    """Asks serialised across processes: each one commits only what it computed knowing all."""
    servers = [start_server(db_url, model_process=False) for _ in range(2)]
    with MeritClient(servers[0].url) as client:
        client.create_study("shared", PARAMETERS, settings={**FAST, "n_initial": 6})
    answers: list[dict[str, Any]] = []
    lock = threading.Lock()

    def work(url: str) -> None:
        with MeritClient(url) as client:
            for _ in range(3):
                asked = client.ask("shared")
                with lock:
                    answers.append(asked)

    threads = [threading.Thread(target=work, args=(s.url,)) for s in servers for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(answers) == 12
    assert len({a["trial_id"] for a in answers}) == 12
    points = {tuple(sorted(a["params"].items())) for a in answers}
    assert len(points) == 12
    with MeritClient(servers[1].url) as client:
        assert client.get_study("shared")["counts"]["pending"] == 12


def _children(pid: int) -> set[int]:
    found = subprocess.run(
        ["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True, check=False
    )
    return {int(p) for p in found.stdout.split()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    return state != "Z"  # a zombie is dead, only not yet reaped by init


def test_the_model_process_ends_with_a_killed_server(
    start_server: StartServer, sqlite_url: str
) -> None:
    server = start_server(sqlite_url)
    with MeritClient(server.url, retries=0) as client:
        client.create_study("m", PARAMETERS, settings={**FAST, "n_initial": 1})
        client.add_trial("m", {"x": 0.3, "y": 0.0}, 0.2)
        client.ask("m")  # the model process runs by now
    assert server.process is not None
    children = _children(server.process.pid)
    assert children, "the server started no model process"
    deadline = time.monotonic() + 30
    while not set().union(*map(_children, children)) and time.monotonic() < deadline:
        time.sleep(0.2)
    fitters = set().union(*map(_children, children))
    assert fitters, "the model process started no fitting process"
    children |= fitters
    # Only the server itself, as when an operator or the OOM killer kills one process.
    server.process.kill()
    server.process.wait(timeout=10)
    deadline = time.monotonic() + 15
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(c) for c in children)


def test_the_model_process_starts_with_the_server_not_with_the_first_ask(
    start_server: StartServer, sqlite_url: str
) -> None:
    server = start_server(sqlite_url)
    assert server.process is not None
    deadline = time.monotonic() + 30
    while not _children(server.process.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _children(server.process.pid), "no model process before any ask"


def _niceness(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[16])


def test_refits_run_in_a_lower_priority_process_and_land(
    start_server: StartServer, sqlite_url: str
) -> None:
    server = start_server(sqlite_url)
    with MeritClient(server.url, retries=0) as client:
        client.create_study("f", PARAMETERS, settings={"n_initial": 2}, seed=3)
        for _ in range(6):
            asked = client.ask("f")
            client.tell("f", asked["trial_id"], reward_of(asked["params"]))
        # Up to 32 told trials a fit follows every tell; each lands after its ask.
        deadline = time.monotonic() + 60
        while client.get_study("f")["model"]["fitted_trials"] != 6:
            assert time.monotonic() < deadline, "the refit on 6 trials never landed"
            time.sleep(0.05)
    assert server.process is not None
    (model,) = _spawned(server.process.pid)
    (fitter,) = _spawned(model)
    assert _niceness(fitter) == min(_niceness(model) + 10, 19)


def _spawned(pid: int) -> set[int]:
    """Gives the children that multiprocessing spawned as workers (not its resource tracker)."""
    return {c for c in _children(pid) if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()}


def test_a_server_freezes_what_start_up_made_out_of_the_collectors_sight(
    migrated_db_url: str,
) -> None:
    import gc

    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import ServerSettings

    gc.unfreeze()
    try:
        with TestClient(create_app(ServerSettings(db=migrated_db_url, model_process=False))) as api:
            assert api.get("/v1/health").status_code == 200
            assert gc.get_freeze_count() > 10_000  # the modules, app and ORM machinery
    finally:
        gc.unfreeze()
    with TestClient(
        create_app(ServerSettings(db=migrated_db_url, model_process=False, freeze_gc=False))
    ):
        assert gc.get_freeze_count() == 0
