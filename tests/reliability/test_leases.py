"""A worker killed (or frozen) mid-episode: its lease runs out, the study goes on, and a tell
that arrives after the lease is still stored."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from typing import Any

from app.client import MeritClient
from tests.conftest import ServerProcess
from tests.reliability.conftest import Fleet
from tests.reliability.worker_loop import CHEAP_SETTINGS, PARAMETERS

LEASE_SECONDS = 5.0


def _wait_for(condition: Callable[[], Any], what: str, timeout: float = 60.0) -> Any:
    """Gives the condition's first truthy value; fails saying what never happened."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"{what} did not happen in {timeout} s")


def test_a_killed_workers_trial_expires_and_a_frozen_workers_late_tell_is_stored(
    start_server: Callable[..., ServerProcess], fleet: Fleet, db_url: str
) -> None:
    server = start_server(db_url, lease_seconds=LEASE_SECONDS)
    client = MeritClient(server.url)
    client.create_study("lease", PARAMETERS, settings=CHEAP_SETTINGS)
    # Worker 0 would run its episode for two minutes, worker 1 for half the lease.
    fleet.start(server.url, "lease", 1, 1, episode_seconds=120)
    fleet.start(server.url, "lease", 1, 1, episode_seconds=LEASE_SECONDS / 2)

    def asked(index: int) -> int | None:
        return next((e["trial_id"] for e in fleet.events(index) if e["event"] == "asked"), None)

    killed_trial = _wait_for(lambda: asked(0), "worker 0's ask")
    frozen_trial = _wait_for(lambda: asked(1), "worker 1's ask")
    killed, frozen = fleet.processes
    killed.send_signal(signal.SIGKILL)
    # SIGSTOP: a worker hung mid-episode (a stuck robot, a swapped-out machine) sends nothing.
    os.kill(frozen.pid, signal.SIGSTOP)
    try:
        states = {t["id"]: t["state"] for t in client.trials("lease")}
        assert set(states) == {killed_trial, frozen_trial}
        assert "complete" not in states.values(), "worker 1 told before it could be frozen"

        def both_expired() -> bool:
            states = {t["id"]: t["state"] for t in client.trials("lease")}
            return states == {killed_trial: "expired", frozen_trial: "expired"}

        _wait_for(both_expired, "the expiry of both leases", timeout=4 * LEASE_SECONDS + 30)
        assert client.get_study("lease")["counts"]["expired"] == 2
        assert client.trials("lease", state="expired") and not client.trials("lease", "pending")

        # The study goes on without them.
        fleet.start(server.url, "lease", 1, 5)
        assert fleet.processes[2].wait(timeout=120) == 0, fleet.errors()
    finally:
        os.kill(frozen.pid, signal.SIGCONT)
    # The frozen worker wakes up long after its lease and tells: the result is kept.
    assert frozen.wait(timeout=60) == 0, fleet.errors()
    late = next(e for e in fleet.events(1) if e["event"] == "told")
    trials = {t["id"]: t for t in client.trials("lease")}
    assert trials[frozen_trial]["state"] == "complete"
    assert trials[frozen_trial]["reward"] == late["reward"]
    assert trials[killed_trial]["state"] == "expired" and trials[killed_trial]["reward"] is None
    assert client.get_study("lease")["counts"] == {
        "pending": 0,
        "complete": 6,
        "failed": 0,
        "expired": 1,
    }
    client.close()
