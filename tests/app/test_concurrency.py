"""16 threads asking and telling at once on one study: every trial distinct, none lost."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from app.client import MeritClient
from tests.app.helpers import FAST, PARAMETERS, reward_of
from tests.conftest import ServerProcess

THREADS, ROUNDS = 16, 2


def test_sixteen_threads_get_distinct_trials_and_lose_none(
    start_server: Callable[..., ServerProcess], db_url: str
) -> None:
    server = start_server(db_url, model_process=False)
    with MeritClient(server.url) as client:
        client.create_study("busy", PARAMETERS, settings={**FAST, "n_initial": 16})
    asked: list[dict[str, Any]] = []
    told: list[dict[str, Any]] = []
    errors: list[BaseException] = []
    lock = threading.Lock()
    start = threading.Barrier(THREADS)

    def work(index: int) -> None:
        try:
            with MeritClient(server.url) as client:
                start.wait()
                for _ in range(ROUNDS):
                    answer = client.ask("busy", worker=f"w{index}")
                    params = answer["params"]
                    trial = client.tell("busy", answer["trial_id"], reward_of(params))
                    with lock:
                        asked.append(answer)
                        told.append(trial)
        except BaseException as error:
            with lock:
                errors.append(error)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(THREADS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    total = THREADS * ROUNDS
    assert len({a["trial_id"] for a in asked}) == total
    with MeritClient(server.url) as client:
        stored = client.trials("busy")
        study = client.get_study("busy")
    assert sorted(t["id"] for t in stored) == sorted(a["trial_id"] for a in asked)
    assert all(t["state"] == "complete" for t in stored)
    assert {t["id"]: t["reward"] for t in stored} == {t["id"]: t["reward"] for t in told}
    assert study["counts"] == {"pending": 0, "complete": total, "failed": 0, "expired": 0}
    # No two workers ran the same point at once: trials pending together have other points.
    for a in stored:
        for b in stored:
            overlap = a["id"] < b["id"] and b["asked_at"] < a["told_at"]
            assert not (overlap and a["params"] == b["params"]), (a, b)
