"""The real `merit serve` under uvicorn: restart after SIGKILL, tokens, several processes."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import pytest

from sim_worker.client import MeritAPIError, MeritClient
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
        client.create_study("shared", PARAMETERS, settings={**FAST, "n_initial": 8})
    answers: list[dict[str, Any]] = []
    lock = threading.Lock()

    def work(url: str) -> None:
        with MeritClient(url) as client:
            for _ in range(4):
                asked = client.ask("shared")
                with lock:
                    answers.append(asked)

    threads = [threading.Thread(target=work, args=(s.url,)) for s in servers for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(answers) == 16
    assert len({a["trial_id"] for a in answers}) == 16
    points = {tuple(sorted(a["params"].items())) for a in answers}
    assert len(points) == 16
    with MeritClient(servers[1].url) as client:
        assert client.get_study("shared")["counts"]["pending"] == 16
