"""Asks that queue on one study's lock are answered together: one snapshot, one mode search."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from app.db import Database
from app.schemas import AskAnswer, Parameter, StudyCreate
from app.service import Service, store
from tests.app.helpers import FAST, PARAMETERS, reward_of

WAITING = 8


@pytest.fixture
def service(migrated_db_url: str) -> Iterator[Service]:
    database = Database(migrated_db_url)
    service = Service(database, lease_seconds=900.0, model_process=False)
    yield service
    service.models.close()
    database.dispose()


def _study(service: Service) -> int:
    service.create_study(
        StudyCreate(
            name="queue",
            parameters=[Parameter(**p) for p in PARAMETERS],
            settings={**FAST, "n_initial": 2},
        )
    )
    for _ in range(2):  # the design, so that the batch below is all mode search
        answer = service.ask("queue", worker="setup")
        service.tell("queue", answer.trial_id, reward_of(answer.params), None)
    with service.db.session() as session:
        return store.study_by_name(session, "queue").id


def test_queued_asks_are_served_by_one_batch_of_distinct_trials(service: Service) -> None:
    study_id = _study(service)
    sizes: list[int] = []
    batch = service.models.suggest_batch

    def recording(view: Any, data: Any, k: int) -> Any:
        sizes.append(k)
        return batch(view, data, k)

    service.models.suggest_batch = recording  # type: ignore[method-assign]
    answers: list[AskAnswer] = []
    errors: list[BaseException] = []
    guard = threading.Lock()

    def ask(index: int) -> None:
        try:
            answer = service.ask("queue", worker=f"w{index}")
            with guard:
                answers.append(answer)
        except BaseException as error:
            with guard:
                errors.append(error)

    threads = [threading.Thread(target=ask, args=(i,)) for i in range(WAITING)]
    with service.models.lock(study_id):  # as if another ask were computing
        for t in threads:
            t.start()
        deadline = time.monotonic() + 30.0
        while service.asks.queue("queue").waiting() < WAITING:
            assert time.monotonic() < deadline, "the asks never queued"
            time.sleep(0.01)
    for t in threads:
        t.join()
    assert errors == []
    assert sizes == [WAITING]  # one batch answered them all
    assert len({a.trial_id for a in answers}) == WAITING
    assert len({tuple(a.params.values()) for a in answers}) == WAITING
    trials = service.trials("queue", state="pending")
    assert sorted(t.id for t in trials) == sorted(a.trial_id for a in answers)
    assert {t.worker for t in trials} == {f"w{i}" for i in range(WAITING)}
    # Each trial carries the explanation of its own pick, not a copy of the first one's.
    assert len({a.merit for a in answers}) == WAITING


def test_a_failing_batch_fails_every_ask_in_it_and_the_next_ask_works(
    service: Service,
) -> None:
    study_id = _study(service)
    batch = service.models.suggest_batch
    calls = []

    def failing(view: Any, data: Any, k: int) -> Any:
        calls.append(k)
        if len(calls) == 1:
            raise ValueError("the model broke")
        return batch(view, data, k)

    service.models.suggest_batch = failing  # type: ignore[method-assign]
    errors: list[BaseException] = []

    def ask() -> None:
        try:
            service.ask("queue", worker=None)
        except BaseException as error:
            errors.append(error)

    threads = [threading.Thread(target=ask) for _ in range(3)]
    with service.models.lock(study_id):
        for t in threads:
            t.start()
        while service.asks.queue("queue").waiting() < 3:
            time.sleep(0.01)
    for t in threads:
        t.join()
    assert len(errors) == 3 and all("the model broke" in str(e) for e in errors)
    assert service.trials("queue", state="pending") == []  # nothing half-stored
    assert service.ask("queue", worker=None).trial_id > 0


def test_trials_running_at_once_on_a_known_optimum_are_different_points(service: Service) -> None:
    # Default settings on a noise-free bowl: after 12 trials the merit's top is one flat hill,
    # where believers alone let the later asks land a hair from a running trial (seen: three
    # of four within 1e-7). no_pending_repeats keeps every one 1e-3 widths from the others.
    service.create_study(
        StudyCreate(name="bowl", parameters=[Parameter(name="x", low=0.0, high=1.0)])
    )
    for _ in range(12):
        answer = service.ask("bowl", worker="setup")
        x = answer.params["x"]
        service.tell("bowl", answer.trial_id, -((x - 0.5) ** 2), None)
    running = [service.ask("bowl", worker=f"w{i}").params["x"] for i in range(4)]
    gaps = [abs(a - b) for i, a in enumerate(running) for b in running[:i]]
    assert min(gaps) > 1e-4, running
    assert max(abs(x - 0.5) for x in running) < 0.05  # still at the optimum
