"""Asks: the next trials of a study, chosen knowing every trial handed out before them.

Asks on one study are serialised. Within a process a per-study lock does it, and the asks that
wait for it are served together (one snapshot, one mode search, sequential believers:
Optimizer.suggest_batch), so k queued asks cost about one. Across processes (several `uvicorn`
workers, several servers on one PostgreSQL) each batch computes its suggestions from a
snapshot, then commits them in a write transaction (SQLite `BEGIN IMMEDIATE`, PostgreSQL
`SELECT … FOR UPDATE` on the study row) only if no trial was added since the snapshot;
otherwise it computes again, and after a few conflicts computes while holding the lock. So no
two trials handed out are the same, while the write lock is held for milliseconds only and
tells never wait for a Gaussian-process fit.
"""

from __future__ import annotations

import logging
import threading
import time
from datetime import timedelta
from functools import partial

from sqlalchemy.orm import Session

from app.db import Database
from app.model_backend import Suggested
from app.model_runner import ModelRunner
from app.models import Study
from app.schemas import AskAnswer
from app.service import rules, store
from app.service.coalescer import Coalescer

# Asks that find another process's trial added meanwhile compute again this often, then
# compute under the write lock, so an ask always finishes.
OPTIMISTIC_ATTEMPTS = 3
# The most asks of one study answered by one batch (one mode search and this many believers).
MAX_ASK_BATCH = 32
log = logging.getLogger("merit.server")


class Asks:
    """Answers asks on one database with one ModelRunner."""

    def __init__(
        self, db: Database, models: ModelRunner, points: store.PointCache, lease_seconds: float
    ) -> None:
        self.db = db
        self.models = models
        self.points = points
        self.lease_seconds = lease_seconds
        self._queues: dict[int, Coalescer[str | None, AskAnswer]] = {}
        self._ids: dict[str, int] = {}
        self._guard = threading.Lock()
        self._model_seconds = 0.0  # of the last batch, for the debug log

    def ask(self, name: str, worker: str | None) -> AskAnswer:
        """Stores and gives the study's next trial: an initial point, else the best mode."""
        return self.queue(name)(worker)

    def _study_id(self, name: str) -> int:
        """Gives the study's id (studies are never renamed or deleted, so it is kept)."""
        with self._guard:
            known = self._ids.get(name)
        if known is not None:
            return known
        with self.db.session() as session:
            found = store.study_id(session, name)
        with self._guard:
            self._ids[name] = found
        return found

    def queue(self, name: str) -> Coalescer[str | None, AskAnswer]:
        """Gives the study's queue of asks; NotFoundError when there is no such study."""
        study_id = self._study_id(name)
        with self._guard:
            queue = self._queues.get(study_id)
            if queue is None:
                queue = Coalescer(
                    partial(self._serve, name), self.models.lock(study_id), MAX_ASK_BATCH
                )
                self._queues[study_id] = queue
            return queue

    def _serve(self, name: str, workers: list[str | None]) -> list[AskAnswer]:
        """Stores and gives one trial per ask of the batch (holding the study's lock)."""
        start = time.perf_counter()
        for attempt in range(OPTIMISTIC_ATTEMPTS + 1):
            answers = self._ask_once(name, workers, hold_lock=attempt == OPTIMISTIC_ATTEMPTS)
            if answers is not None:
                break
        else:
            raise AssertionError("an ask under the write lock always stores its trials")
        log.debug(
            "study %r: %d ask(s) answered in %.1f ms (%.1f ms of it in the model)",
            name,
            len(workers),
            1000.0 * (time.perf_counter() - start),
            1000.0 * self._model_seconds,
        )
        return answers

    def _ask_once(
        self, name: str, workers: list[str | None], hold_lock: bool
    ) -> list[AskAnswer] | None:
        """Gives the stored trials, or None when another process added a trial meanwhile."""
        if hold_lock:
            with self.db.session(write=True) as session:
                study = store.study_by_name(session, name, lock=True)
                data = store.trial_data(session, study, self.points, store.utc_now())
                suggestions = self.models.suggest_batch(store.view(study), data, len(workers))
                return self._store(session, study, suggestions, workers)
        with self.db.session() as session:
            study = store.study_by_name(session, name)
            view = store.view(study)
            data = store.trial_data(session, study, self.points, store.utc_now())
        began = time.perf_counter()
        suggestions = self.models.suggest_batch(view, data, len(workers))
        self._model_seconds = time.perf_counter() - began
        with self.db.session(write=True) as session:
            if store.newest_trial_id(session, study.id) != data.max_trial_id:
                return None
            return self._store(session, study, suggestions, workers)

    def _store(
        self,
        session: Session,
        study: Study,
        suggestions: list[Suggested],
        workers: list[str | None],
    ) -> list[AskAnswer]:
        now = store.utc_now()
        lease = rules.lease_seconds(study.settings, self.lease_seconds)
        trials = store.add_asked(
            session, study, suggestions, workers, now, now + timedelta(seconds=lease)
        )
        return [
            store.ask_answer(trial, suggestion.complete)
            for trial, suggestion in zip(trials, suggestions, strict=True)
        ]
