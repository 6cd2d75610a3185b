"""Tells arriving together are committed together: one transaction, each answered once durable."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from sqlalchemy import event

from app.db import Database
from app.errors import ConflictError
from app.schemas import Parameter, StudyCreate
from app.service import Service, rules
from tests.app.helpers import FAST, PARAMETERS

TELLS = 12


@pytest.fixture
def service(migrated_db_url: str) -> Iterator[Service]:
    database = Database(migrated_db_url)
    service = Service(database, lease_seconds=900.0, model_process=False)
    service.create_study(
        StudyCreate(
            name="g",
            parameters=[Parameter(**p) for p in PARAMETERS],
            settings={**FAST, "n_initial": 20},
        )
    )
    yield service
    service.models.close()
    database.dispose()


def _tell_together(service: Service, tells: list[tuple[int, float]]) -> tuple[list[Any], int]:
    """Tells all at once, queued behind a held commit; gives the outcomes and the commits."""
    commits = []
    listener: Callable[[Any], None] = lambda _connection: commits.append(1)  # noqa: E731
    event.listen(service.db.engine, "commit", listener)
    outcomes: list[Any] = [None] * len(tells)

    def tell(i: int) -> None:
        trial_id, reward = tells[i]
        try:
            outcomes[i] = service.tell("g", trial_id, reward, None)
        except Exception as error:
            outcomes[i] = error

    threads = [threading.Thread(target=tell, args=(i,)) for i in range(len(tells))]
    with service.tells.queue.lock:  # as if a group were being committed right now
        for thread in threads:
            thread.start()
        deadline = time.monotonic() + 30
        while service.tells.queue.waiting() < len(tells):
            assert time.monotonic() < deadline
            time.sleep(0.01)
    for thread in threads:
        thread.join(30)
    event.remove(service.db.engine, "commit", listener)
    return outcomes, len(commits)


def test_tells_that_queue_are_committed_in_one_transaction_and_a_refused_one_alone_fails(
    service: Service,
) -> None:
    ids = [service.ask("g", worker="w").trial_id for _ in range(TELLS)]
    service.tell("g", ids[0], 0.5, None)
    # ids[0] again with another reward: a 409 in the middle of the group.
    tells = [(ids[0], 0.9)] + [(i, 0.1 * k) for k, i in enumerate(ids[1:], start=1)]
    outcomes, commits = _tell_together(service, tells)
    assert commits == 1
    assert isinstance(outcomes[0], ConflictError)
    assert [o.reward for o in outcomes[1:]] == [0.1 * k for k in range(1, TELLS)]
    stored = {t.id: t for t in service.trials("g")}
    assert stored[ids[0]].reward == 0.5
    assert all(stored[i].state == "complete" for i in ids)


def test_a_group_whose_commit_fails_is_retried_one_tell_at_a_time(
    service: Service, monkeypatch: pytest.MonkeyPatch
) -> None:
    ids = [service.ask("g", worker="w").trial_id for _ in range(TELLS)]
    apply = rules.apply_tell

    def breaking(trial: Any, *rest: Any) -> Any:
        if trial.id == ids[3]:
            raise RuntimeError("the database broke on this one")
        return apply(trial, *rest)

    monkeypatch.setattr(rules, "apply_tell", breaking)
    outcomes, commits = _tell_together(service, [(i, 0.25) for i in ids])
    assert isinstance(outcomes[3], RuntimeError)
    assert all(o.reward == 0.25 for k, o in enumerate(outcomes) if k != 3)
    assert commits == TELLS - 1  # the failed group stored nothing; then each alone
    states = {t.id: t.state for t in service.trials("g")}
    assert states[ids[3]] == "pending"
    assert sum(s == "complete" for s in states.values()) == TELLS - 1
