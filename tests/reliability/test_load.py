"""16 worker processes × 10 episodes on one study against a real `merit serve`.

Run on SQLite and, when it answers, PostgreSQL (there also with `--workers 2`: two server
processes on one study), and once more with the server killed by SIGKILL halfway and restarted
on the same database. Every run must end with exactly 160 complete trials, all distinct, every
acknowledged tell stored, no trial handed out or told twice, and no 5xx answer.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest

from app.client import MeritClient
from tests.conftest import ServerProcess
from tests.reliability.conftest import Fleet
from tests.reliability.worker_loop import CHEAP_SETTINGS, PARAMETERS

WORKERS, EPISODES = 16, 10
TOTAL = WORKERS * EPISODES
# Client retries per call in the crash run: with backoff capped at 5 s they wait about 40 s,
# more than a restart takes on a loaded 2-core machine.
CRASH_RETRIES = 12

StartServer = Callable[..., ServerProcess]


def _create_study(url: str, name: str) -> None:
    with MeritClient(url) as client:
        client.create_study(name, PARAMETERS, settings=CHEAP_SETTINGS, seed=1)


def _check_run(fleet: Fleet, trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Asserts the load contract over the workers' logs and the stored trials; gives figures."""
    events = fleet.events()
    asked = [e for e in events if e["event"] == "asked"]
    told = [e for e in events if e["event"] == "told"]
    # None handed out twice: no trial id (nor point) reached two workers, or one worker twice.
    asked_ids = Counter(e["trial_id"] for e in asked)
    assert max(asked_ids.values()) == 1, [i for i, n in asked_ids.items() if n > 1]
    assert len({tuple(sorted(e["params"].items())) for e in asked}) == len(asked)
    # None told twice, none lost: each acknowledged tell is stored, complete, with its reward.
    assert len(told) == TOTAL and len({e["trial_id"] for e in told}) == TOTAL
    stored = {t["id"]: t for t in trials}
    complete = {i for i, t in stored.items() if t["state"] == "complete"}
    assert complete == {e["trial_id"] for e in told}
    assert all(stored[e["trial_id"]]["reward"] == e["reward"] for e in told)
    assert len({tuple(sorted(t["params"].items())) for t in trials}) == len(trials)
    codes = fleet.status_codes()
    assert not {c: n for c, n in codes.items() if c >= 500}, codes
    return {"asked": len(asked), "told": len(told), "stored": len(trials), "codes": codes}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("backend", "server_workers"),
    [
        ("sqlite", 1),
        pytest.param("postgres", 2, marks=pytest.mark.postgres),
    ],
)
def test_sixteen_worker_processes_complete_exactly_160_distinct_trials(
    start_server: StartServer,
    fleet: Fleet,
    request: pytest.FixtureRequest,
    backend: str,
    server_workers: int,
) -> None:
    url = request.getfixturevalue(f"{backend}_url")
    server = start_server(url, workers=server_workers)
    _create_study(server.url, "load")
    started = time.monotonic()
    fleet.start(server.url, "load", WORKERS, EPISODES)
    assert fleet.wait() == [0] * WORKERS, fleet.errors()
    seconds = time.monotonic() - started
    with MeritClient(server.url) as client:
        trials = client.trials("load")
        counts = client.get_study("load")["counts"]
    figures = _check_run(fleet, trials)
    # Without faults nothing is left over: every trial asked was told.
    assert len(trials) == TOTAL
    assert counts == {"pending": 0, "complete": TOTAL, "failed": 0, "expired": 0}
    print(f"{backend} x{server_workers}: {TOTAL} trials in {seconds:.1f} s, {figures}")


@pytest.mark.slow
@pytest.mark.parametrize(
    "backend", ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
)
def test_a_server_killed_mid_run_and_restarted_loses_no_acknowledged_tell(
    start_server: StartServer, fleet: Fleet, request: pytest.FixtureRequest, backend: str
) -> None:
    url = request.getfixturevalue(f"{backend}_url")
    server = start_server(url)
    _create_study(server.url, "crash")
    # Episodes that take a moment, so the first workers started are not done before the last
    # ones begin: the kill must land mid-run.
    fleet.start(server.url, "crash", WORKERS, EPISODES, retries=CRASH_RETRIES, episode_seconds=0.05)
    deadline = time.monotonic() + 120
    while fleet.told_count() < TOTAL // 2:
        assert time.monotonic() < deadline, f"the run did not get halfway:\n{fleet.errors()}"
        assert all(p.poll() in (None, 0) for p in fleet.processes), fleet.errors()
        time.sleep(0.05)
    told_before_kill = fleet.told_count()
    assert told_before_kill < TOTAL, "the run ended before the kill"
    server.kill()
    assert server.process is not None and server.process.returncode == -9
    server.start()
    assert fleet.wait() == [0] * WORKERS, fleet.errors()
    with MeritClient(server.url) as client:
        trials = client.trials("crash")
        counts = client.get_study("crash")["counts"]
    figures = _check_run(fleet, trials)
    assert counts["complete"] == TOTAL and counts["failed"] == 0
    # An ask whose answer the kill swallowed leaves a pending trial nobody runs; it expires
    # with its lease. Each worker was in at most one call at the kill.
    assert TOTAL <= len(trials) <= TOTAL + WORKERS
    print(f"{backend}: killed after {told_before_kill} tells; {figures}")
