"""The dashboard's copy of a study's trials against a real `merit serve`: read whole once, then
only what may have changed, and always equal to the server's list."""

from __future__ import annotations

import time
from typing import Any

from app.client import MeritClient
from app.client.models import Trial
from dashboard.source import TrialLog, connect

PARAMETERS = [{"name": "x", "low": 0.0, "high": 1.0}]


def test_the_log_follows_new_told_expired_and_late_told_trials(merit_server) -> None:
    client = MeritClient(merit_server.url, retries=0)
    client.create_study("s", PARAMETERS, settings={"n_initial": 8, "lease_seconds": 0.5})
    source = connect(merit_server.url)
    asked: list[int | None] = []
    trials = source.trials

    def spy(study: str, state: str | None = None, after: int | None = None) -> Any:
        asked.append(after)
        return trials(study, state=state, after=after)

    source.trials = spy  # type: ignore[method-assign]
    log = TrialLog("s")

    def same_as_the_server() -> bool:
        listed = [Trial.model_validate(t) for t in client.trials("s")]
        return list(log.trials) == listed

    assert not log.update(source) and log.trials == () and asked == [None]
    client.add_trial("s", {"x": 0.1}, 0.2)
    client.add_trial("s", {"x": 0.2}, 0.3)
    pending = client.ask("s")  # number 2
    assert log.update(source) and same_as_the_server() and log.version == 1
    assert [t.state for t in log.trials] == ["complete", "complete", "pending"]
    assert asked[-1] == -1  # after the highest number held: none yet
    assert not log.update(source) and log.version == 1  # nothing changed
    assert asked[-1] == 1  # below the lowest pending trial, which may change

    client.tell("s", pending["trial_id"], 0.5)
    stale = client.ask("s")  # number 3, left to expire
    assert log.update(source) and same_as_the_server() and log.complete == 3
    time.sleep(0.6)
    told = client.ask("s")  # number 4
    client.tell("s", told["trial_id"], 0.4)
    assert log.update(source) and same_as_the_server()
    assert [t.state for t in log.trials][3:] == ["expired", "complete"]
    # The expired trial is told late: the answer after 4 lacks it, so it is read again.
    client.tell("s", stale["trial_id"], 0.9)
    asked.clear()
    assert log.update(source) and same_as_the_server() and log.complete == 5
    assert asked == [4, 2]
    source.close()
    client.close()


def test_a_trial_read_again_equals_the_one_kept_whatever_was_asked_of_it() -> None:
    # The log tells a changed trial by ==: `told`, worked out once and kept, must not count.
    row = {"id": 1, "number": 0, "state": "complete", "reward": 0.5, "params": {"x": 0.1}}
    kept = Trial.model_validate(row)
    assert kept.told
    assert kept == Trial.model_validate(row)
    assert kept != Trial.model_validate({**row, "reward": 0.6})
